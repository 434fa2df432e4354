//! Wavefront OBJ export of the deformed head and import of an edited neutral mask.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{vertex_normals, CandideModel, HeadMesh, Params, Pose};

/// Why an OBJ could not be written or used.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot read the OBJ: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: does not match the CANDIDE-3 vertex order: {message}")]
    Mismatch { path: PathBuf, message: String },
}

/// Writes the head deformed by `params` (and moved by `pose`) as `obj_path`, with
/// texture coordinates, normals, and a material library beside it naming `texture`.
pub fn export_obj(
    head: &HeadMesh,
    params: &Params,
    pose: &Pose,
    obj_path: &Path,
    texture: Option<&str>,
) -> Result<(), ObjError> {
    let positions = head.basis.posed(params, pose);
    let normals = vertex_normals(&positions, &head.fans);
    let mtl_path = obj_path.with_extension("mtl");
    let mtl_name = mtl_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# facemirror CANDIDE-3 head: {} mask vertices first, in model order",
        head.n_model_vertices
    );
    let _ = writeln!(s, "mtllib {mtl_name}\no head\nusemtl face");
    for p in &positions {
        let _ = writeln!(s, "v {:.6} {:.6} {:.6}", p.x, p.y, p.z);
    }
    // OBJ's v runs upward, the .wfm's downward.
    for uv in &head.uvs {
        let _ = writeln!(s, "vt {:.6} {:.6}", uv.x, 1.0 - uv.y);
    }
    for n in &normals {
        let _ = writeln!(s, "vn {:.6} {:.6} {:.6}", n.x, n.y, n.z);
    }
    for t in &head.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        let _ = writeln!(s, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
    }
    let write = |path: &Path, text: &str| {
        std::fs::write(path, text).map_err(|source| ObjError::Write {
            path: path.to_path_buf(),
            source,
        })
    };
    write(obj_path, &s)?;
    let mut m = String::from("newmtl face\nKd 1 1 1\nKs 0.1 0.1 0.1\nNs 20\n");
    if let Some(t) = texture {
        let _ = writeln!(m, "map_Kd {t}");
    }
    write(&mtl_path, &m)
}

/// Replaces `model`'s neutral vertices and texture coordinates by those of an OBJ with
/// the same vertex order (one written by [`export_obj`] and edited, say). The OBJ must
/// hold at least the model's vertices first, and its first triangles must be the model's.
pub fn import_neutral_obj(model: &CandideModel, path: &Path) -> Result<CandideModel, ObjError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(path, &options).map_err(|e| ObjError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mismatch = |message: String| ObjError::Mismatch {
        path: path.to_path_buf(),
        message,
    };
    let mesh = &models
        .first()
        .ok_or_else(|| mismatch("it holds no object".into()))?
        .mesh;
    let n = model.vertices.len();
    let nv = mesh.positions.len() / 3;
    if nv < n {
        return Err(mismatch(format!(
            "it has {nv} vertices, the model needs at least {n}"
        )));
    }
    let faces: Vec<[u32; 3]> = mesh
        .indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    if faces.len() < model.faces.len() {
        return Err(mismatch(format!(
            "it has {} triangles, the model has {}",
            faces.len(),
            model.faces.len()
        )));
    }
    let same = |a: [u32; 3], b: [u32; 3]| {
        let rotations = [[b[0], b[1], b[2]], [b[1], b[2], b[0]], [b[2], b[0], b[1]]];
        let mirrored = [b[0], b[2], b[1]];
        let mirrored = [
            mirrored,
            [mirrored[1], mirrored[2], mirrored[0]],
            [mirrored[2], mirrored[0], mirrored[1]],
        ];
        rotations.contains(&a) || mirrored.contains(&a)
    };
    for (i, (&f, &g)) in faces.iter().zip(&model.faces).enumerate() {
        if !same(f, g) {
            return Err(mismatch(format!(
                "triangle {} joins vertices {:?}, the model's joins {:?}",
                i + 1,
                f.map(|v| v + 1),
                g.map(|v| v + 1)
            )));
        }
    }
    let mut out = model.clone();
    for (i, v) in out.vertices.iter_mut().enumerate() {
        let p = &mesh.positions[3 * i..3 * i + 3];
        *v = glam::Vec3::new(p[0], p[1], p[2]);
        if !v.is_finite() {
            return Err(mismatch(format!("vertex {} is not finite", i + 1)));
        }
    }
    if !mesh.texcoords.is_empty() && mesh.texcoord_indices.len() == mesh.indices.len() {
        for (corner, &v) in mesh.indices.iter().enumerate() {
            let v = v as usize;
            if v < n {
                let t = mesh.texcoord_indices[corner] as usize;
                if let Some(uv) = mesh.texcoords.get(2 * t..2 * t + 2) {
                    out.uvs[v] = glam::Vec2::new(uv[0], 1.0 - uv[1]);
                    out.textured[v] = true;
                }
            }
        }
    }
    Ok(out)
}
