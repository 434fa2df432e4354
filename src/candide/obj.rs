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
    #[error("{path}: cannot read the OBJ")]
    Read {
        path: PathBuf,
        #[source]
        source: ObjReadProblem,
    },
    #[error("{path}: does not match the CANDIDE-3 vertex order: {message}")]
    Mismatch { path: PathBuf, message: String },
}

/// What kept an OBJ from being read.
#[derive(Debug, thiserror::Error)]
pub enum ObjReadProblem {
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Obj(#[from] tobj::LoadError),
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
    if head.smooth_levels == 0 {
        let _ = writeln!(
            s,
            "# facemirror CANDIDE-3 head: {} mask vertices first, in model order",
            head.n_model_vertices
        );
    } else {
        let _ = writeln!(
            s,
            "# facemirror CANDIDE-3 head, {SMOOTHED} {} steps of Loop subdivision",
            head.smooth_levels
        );
    }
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
        crate::fileio::write_atomic(path, text.as_bytes()).map_err(|source| ObjError::Write {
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

/// What the first line of a smoothed head's OBJ says, which `--mesh` refuses.
const SMOOTHED: &str = "smoothed by";

/// Replaces `model`'s neutral vertices and texture coordinates by those of an OBJ with
/// the same vertex order (one written by [`export_obj`] and edited, say): its first
/// triangles must join the model's vertices as the model's triangles do. Vertices no
/// triangle uses keep the model's position.
pub fn import_neutral_obj(model: &CandideModel, path: &Path) -> Result<CandideModel, ObjError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    // tobj opens the path itself: refuse a device or FIFO (tobj aborted on /dev/zero).
    let read = |source: ObjReadProblem| ObjError::Read {
        path: path.to_path_buf(),
        source,
    };
    crate::fileio::check_regular(path, crate::fileio::MAX_TEXT_BYTES)
        .map_err(|e| read(e.into()))?;
    let (models, _) = tobj::load_obj(path, &options).map_err(|e| read(e.into()))?;
    let mismatch = |message: String| ObjError::Mismatch {
        path: path.to_path_buf(),
        message,
    };
    let first_line = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.lines().next().map(str::to_owned))
        .unwrap_or_default();
    if first_line.starts_with('#') && first_line.contains(SMOOTHED) {
        return Err(mismatch(
            "it is a smoothed head (export-obj --smooth 1 or 2), whose vertices are not the \
             model's; edit an export made with --smooth 0"
                .into(),
        ));
    }
    let mesh = &models
        .first()
        .ok_or_else(|| mismatch("it holds no object".into()))?
        .mesh;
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
    // tobj renumbers vertices in the order the faces first use them, so the model's
    // numbering is recovered by walking both triangle lists side by side: triangle i of
    // the OBJ must join the same vertices as the model's triangle i, in either winding.
    let n = model.vertices.len();
    let mut to_model: Vec<Option<u32>> = vec![None; mesh.positions.len() / 3];
    let mut from_model: Vec<Option<u32>> = vec![None; n];
    for (i, (f, g)) in faces.iter().zip(&model.faces).enumerate() {
        let perms = [
            [0, 1, 2],
            [1, 2, 0],
            [2, 0, 1],
            [0, 2, 1],
            [2, 1, 0],
            [1, 0, 2],
        ];
        let fits = |p: &[usize; 3]| {
            (0..3).all(|k| {
                let (obj_v, model_v) = (f[k] as usize, g[p[k]]);
                match (
                    to_model.get(obj_v).copied().flatten(),
                    from_model[model_v as usize],
                ) {
                    (Some(m), _) => m == model_v,
                    (None, Some(_)) => false,
                    (None, None) => {
                        obj_v < to_model.len() && f.iter().filter(|&&w| w == f[k]).count() == 1
                    }
                }
            })
        };
        // Where several corner orders fit (new vertices), take the one nearest the model.
        let distance = |p: &[usize; 3]| -> f32 {
            (0..3)
                .map(|k| {
                    let o = f[k] as usize;
                    let q = glam::Vec3::from_slice(&mesh.positions[3 * o..3 * o + 3]);
                    q.distance(model.vertices[g[p[k]] as usize])
                })
                .sum()
        };
        let best = perms
            .iter()
            .filter(|p| fits(p))
            .min_by(|a, b| distance(a).total_cmp(&distance(b)));
        let Some(p) = best else {
            let known = f.map(|v| {
                to_model
                    .get(v as usize)
                    .copied()
                    .flatten()
                    .map_or(0, |m| m + 1)
            });
            return Err(mismatch(format!(
                "triangle {} joins vertices {:?}, the model's joins {:?}",
                i + 1,
                known,
                g.map(|v| v + 1)
            )));
        };
        for k in 0..3 {
            to_model[f[k] as usize] = Some(g[p[k]]);
            from_model[g[p[k]] as usize] = Some(f[k]);
        }
    }
    let mut out = model.clone();
    for (m, obj) in from_model.iter().enumerate() {
        let Some(obj) = obj.map(|o| o as usize) else {
            continue;
        };
        let p = &mesh.positions[3 * obj..3 * obj + 3];
        let v = glam::Vec3::new(p[0], p[1], p[2]);
        if !v.is_finite() {
            return Err(mismatch(format!("vertex {} is not finite", m + 1)));
        }
        out.vertices[m] = v;
    }
    if !mesh.texcoords.is_empty() && mesh.texcoord_indices.len() == mesh.indices.len() {
        for (corner, &obj) in mesh.indices.iter().enumerate() {
            let Some(m) = to_model.get(obj as usize).copied().flatten() else {
                continue;
            };
            let t = mesh.texcoord_indices[corner] as usize;
            if let Some(uv) = mesh.texcoords.get(2 * t..2 * t + 2) {
                out.uvs[m as usize] = glam::Vec2::new(uv[0], 1.0 - uv[1]);
                out.textured[m as usize] = true;
            }
        }
    }
    Ok(out)
}
