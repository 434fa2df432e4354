//! glTF export checked by tools nobody here wrote: Khronos' glTF-Validator (npm
//! `gltf-validator`, run with node) and the `gltf` crate's importer, for the head with its
//! morph targets and for the animated performance of a tracked clip.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use facemirror::candide::{DeformBasis, HeadMesh, UnitKind};

/// Where .ci/run installs the validator (`npm install --prefix target/npm ...`).
fn validator_modules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/npm/node_modules")
}

/// The validator's report: errors, warnings, and the messages.
fn validate(path: &Path) -> (u64, u64, serde_json::Value) {
    let modules = validator_modules();
    assert!(
        modules.join("gltf-validator").exists(),
        "glTF-Validator is not installed: npm install --prefix target/npm \
         gltf-validator@2.0.0-dev.3.10 (.ci/run does)"
    );
    let out = Command::new("node")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tools/gltf_validate.js"))
        .arg(path)
        .env("NODE_PATH", &modules)
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "validator: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let issues = &report["issues"];
    (
        issues["numErrors"].as_u64().unwrap(),
        issues["numWarnings"].as_u64().unwrap(),
        issues["messages"].clone(),
    )
}

fn facemirror(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every primitive's positions after `weights`, from the file alone.
fn morphed(doc: &gltf::Document, buffers: &[gltf::buffer::Data], weights: &[f32]) -> Vec<[f32; 3]> {
    let mut out = Vec::new();
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            let mut pos: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
            for (target, w) in reader.read_morph_targets().zip(weights) {
                let (dp, _, _) = target;
                for (p, d) in pos.iter_mut().zip(dp.unwrap()) {
                    for k in 0..3 {
                        p[k] += w * d[k];
                    }
                }
            }
            out.extend(pos);
        }
    }
    out
}

#[test]
fn the_exported_head_is_valid_gltf_whose_morph_targets_are_the_aus() {
    let dir = common::output_dir();
    let glb = dir.join("gltf_head.glb");
    let out = facemirror(&[
        "export-gltf",
        "--out",
        s(&glb),
        "--su",
        "Head height=0.3",
        "--su",
        "Mouth width=-0.2",
        "--au",
        "Jaw drop=0.4",
    ]);
    common::assert_success(&out);
    let (errors, warnings, messages) = validate(&glb);
    assert_eq!((errors, warnings), (0, 0), "{messages:#}");
    // The same as .gltf + .bin, and with a texture of the user's.
    let gltf_path = dir.join("gltf head text.gltf");
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    let out = facemirror(&[
        "export-gltf",
        "--out",
        s(&gltf_path),
        "--texture",
        s(&photo),
    ]);
    common::assert_success(&out);
    assert!(gltf_path.with_extension("bin").exists());
    let (errors, warnings, messages) = validate(&gltf_path);
    assert_eq!((errors, warnings), (0, 0), "{messages:#}");

    // Read back by the gltf crate: a named target per AU (the file's 14 and the split
    // units' sides), and applying weights reproduces the CPU deformation of the head.
    let (doc, buffers, images) = gltf::import(&glb).expect("the gltf crate reads it");
    assert_eq!(images.len(), 1, "the texture is embedded");
    let model = common::model();
    let mesh = doc.meshes().next().unwrap();
    let extras: serde_json::Value =
        serde_json::from_str(mesh.extras().as_ref().unwrap().get()).unwrap();
    let names: Vec<&str> = model.aus.iter().map(|u| u.name.as_str()).collect();
    assert_eq!(extras["targetNames"], serde_json::json!(names));
    for prim in mesh.primitives() {
        assert_eq!(prim.morph_targets().count(), model.aus.len());
    }
    assert!(
        (mesh.weights().unwrap()[3] - 0.4).abs() < 1e-6,
        "Jaw drop starts at 0.4"
    );
    // export-gltf writes the smooth head by default.
    let head = HeadMesh::build(&model).subdivided(facemirror::candide::MAX_SUBDIVISION);
    let basis: &DeformBasis = &head.basis;
    let mut params = model.neutral_params();
    params
        .set(&model, UnitKind::Su, "Head height", 0.3)
        .unwrap();
    params
        .set(&model, UnitKind::Su, "Mouth width", -0.2)
        .unwrap();
    let base = basis.shape(&params);
    for (k, w) in [(3, 0.7), (4, -0.3), (6, 0.5), (11, 1.0)] {
        params.au[k] = w;
    }
    let cpu = basis.shape(&params);
    let file = morphed(&doc, &buffers, &params.au);
    let file_base = morphed(&doc, &buffers, &vec![0.0; model.aus.len()]);
    // Each split unit's two sides at one weight are the unit itself, on the smooth head.
    for pair in model.side_pairs() {
        let mut both = vec![0.0; model.aus.len()];
        let mut sides = both.clone();
        both[pair.symmetric] = 0.8;
        sides[pair.left] = 0.8;
        sides[pair.right] = 0.8;
        let (a, b) = (
            morphed(&doc, &buffers, &both),
            morphed(&doc, &buffers, &sides),
        );
        let worst = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0f32, f32::max))
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-5,
            "{}: sides differ by {worst}",
            model.aus[pair.symmetric].name
        );
    }
    let total: usize = mesh
        .primitives()
        .map(|p| p.get(&gltf::Semantic::Positions).unwrap().count())
        .sum();
    assert_eq!(file.len(), total);
    assert!(total >= head.n_vertices());
    let mut worst = 0f32;
    for (p, b) in file.iter().zip(&file_base) {
        // The head vertex with this base position (vertices on a primitive's border are
        // in both primitives).
        let err = (0..base.len())
            .filter(|&v| (base[v] - glam::Vec3::from(*b)).length() < 1e-6)
            .map(|v| (cpu[v] - glam::Vec3::from(*p)).length())
            .fold(f32::INFINITY, f32::min);
        worst = worst.max(err);
    }
    println!("worst morph error {worst:e}");
    assert!(
        worst < 1e-4,
        "applying the weights gives the CPU shape: {worst}"
    );
}

#[test]
fn a_tracked_clip_becomes_an_animation_with_its_duration_and_weights() {
    let dir = common::output_dir();
    let glb = dir.join("gltf_performance.glb");
    let csv = dir.join("gltf_performance.csv");
    let clip = common::data().find("video/talking_cap12.mp4", "").unwrap();
    let out = facemirror(&[
        "track",
        "--quiet",
        "--input",
        s(&clip),
        "--out",
        s(&csv),
        "--gltf",
        s(&glb),
    ]);
    common::assert_success(&out);
    let (errors, warnings, messages) = validate(&glb);
    assert_eq!((errors, warnings), (0, 0), "{messages:#}");

    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let (doc, buffers, _) = gltf::import(&glb).unwrap();
    let anim = doc.animations().next().expect("an animation");
    assert_eq!(anim.channels().count(), 2);
    let model = common::model();
    for ch in anim.channels() {
        let reader = ch.reader(|b| Some(&buffers[b.index()]));
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(times.len(), rows.len(), "a keyframe per frame");
        let last = rows.last().unwrap()[col("timestamp")] as f32;
        assert!(
            (times.last().unwrap() - last).abs() < 1e-3,
            "the clip's duration"
        );
        match reader.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => {
                let w: Vec<f32> = w.into_f32().collect();
                let n = model.aus.len();
                assert_eq!(w.len(), rows.len() * n);
                // A tracked frame's weights are the CSV's AUs.
                let k = rows.iter().rposition(|r| r[col("success")] == 1.0).unwrap();
                for (i, u) in model.aus.iter().enumerate() {
                    let csv = rows[k][col(&format!("au_{}", u.name.replace(' ', "_")))];
                    assert!((w[k * n + i] as f64 - csv).abs() < 2e-4, "{}", u.name);
                }
            }
            gltf::animation::util::ReadOutputs::Rotations(r) => {
                let r: Vec<[f32; 4]> = r.into_f32().collect();
                assert_eq!(r.len(), rows.len());
                let k = rows.len() / 2;
                let q = glam::Quat::from_array(r[k]);
                assert!((q.length() - 1.0).abs() < 1e-4);
                let rot = glam::Vec3::new(
                    rows[k][col("pose_rx")] as f32,
                    rows[k][col("pose_ry")] as f32,
                    rows[k][col("pose_rz")] as f32,
                );
                let expected = glam::Quat::from_mat3(&facemirror::candide::rotation_matrix(rot));
                assert!(
                    q.dot(expected).abs() > 1.0 - 1e-4,
                    "frame {k}: {q} vs {expected}"
                );
            }
            _ => panic!("unexpected channel"),
        }
    }
}

#[test]
fn bad_outputs_are_one_line_and_leave_nothing() {
    let out = facemirror(&["export-gltf", "--out", "/nonexistent/dir/head.glb"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/dir/head.glb"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let wrong = common::output_dir().join("gltf_wrong.obj");
    let out = facemirror(&["export-gltf", "--out", s(&wrong)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".glb or .gltf"));
    assert!(!wrong.exists());
}

/// The head rebuilt from the file alone (positions, texture coordinates, `_SURFACE`,
/// triangles, the AU targets and the embedded texture), for our own renderer.
fn head_from_gltf(path: &Path) -> facemirror::scene::HeadScene {
    use facemirror::candide::{skin_tone, MeshPart, VertexFans};
    let (doc, buffers, images) = gltf::import(path).unwrap();
    let model = common::model();
    let (mut base, mut uvs, mut surface, mut triangles) = (vec![], vec![], vec![], vec![]);
    let mut targets: Vec<Vec<glam::Vec3>> = vec![vec![]; model.aus.len()];
    for prim in doc.meshes().next().unwrap().primitives() {
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let offset = base.len() as u32;
        base.extend(reader.read_positions().unwrap().map(glam::Vec3::from));
        uvs.extend(
            reader
                .read_tex_coords(0)
                .unwrap()
                .into_f32()
                .map(glam::Vec2::from),
        );
        let attr = prim
            .attributes()
            .find(|(s, _)| *s == gltf::Semantic::Extras("SURFACE".into()))
            .expect("_SURFACE")
            .1;
        let view = attr.view().unwrap();
        let bytes = &buffers[view.buffer().index()][view.offset()..view.offset() + view.length()];
        surface.extend(bytes.chunks(16).map(|c| {
            let f = |k: usize| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap());
            [f(0), f(1), f(2), f(3)]
        }));
        let idx: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
        triangles.extend(
            idx.chunks(3)
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
        for (t, (dp, _, _)) in targets.iter_mut().zip(reader.read_morph_targets()) {
            t.extend(dp.unwrap().map(glam::Vec3::from));
        }
    }
    let n = base.len();
    let mut deltas: Vec<glam::Vec3> = targets.into_iter().flatten().collect();
    // The SUs are in the base already: their deltas are zero.
    deltas.extend(std::iter::repeat_n(glam::Vec3::ZERO, model.sus.len() * n));
    let image = &images[0];
    let texture = image::RgbaImage::from_raw(image.width, image.height, image.pixels.clone())
        .expect("an RGBA texture");
    let base_positions = base.clone();
    let head = HeadMesh {
        basis: DeformBasis {
            base,
            deltas,
            n_au: model.aus.len(),
            n_su: model.sus.len(),
        },
        uvs,
        surface,
        fans: VertexFans::new(n, &triangles),
        mask_triangles: 0,
        n_model_vertices: 0,
        parts: vec![MeshPart::Mask; n],
        creases: Vec::new(),
        smooth_levels: 0,
        wire_edges: Vec::new(),
        // The file carries each vertex's hair already.
        hairline: facemirror::candide::Hairline::everywhere(),
        flat: base_positions,
        triangles,
    };
    let skin = skin_tone(&model, &texture);
    facemirror::scene::HeadScene {
        model,
        head,
        texture,
        skin,
    }
}

#[test]
fn the_imported_gltf_renders_as_the_head_does() {
    use facemirror::render::{render_image, Gpu, OrbitCamera, SnapshotOptions};
    let glb = common::output_dir().join("gltf_render.glb");
    let out = facemirror(&["export-gltf", "--out", s(&glb), "--su", "Head height=0.3"]);
    common::assert_success(&out);
    let imported = head_from_gltf(&glb);
    let original = facemirror::scene::HeadScene::load(&common::data(), None, None)
        .unwrap()
        .subdivided(facemirror::candide::MAX_SUBDIVISION);
    let gpu = Gpu::headless().unwrap();
    let mut params = original.model.neutral_params();
    params
        .set(&original.model, UnitKind::Su, "Head height", 0.3)
        .unwrap();
    params
        .set(&original.model, UnitKind::Au, "Jaw drop", 0.6)
        .unwrap();
    params
        .set(&original.model, UnitKind::Au, "Outer brow raiser", 0.5)
        .unwrap();
    params.pose.rotation.y = 0.5;
    let mut from_file = params.clone();
    from_file.su.iter_mut().for_each(|s| *s = 0.0);
    let options = SnapshotOptions {
        width: 480,
        height: 480,
        ..Default::default()
    };
    let camera = OrbitCamera::default();
    let want = render_image(&gpu, &original, &params, &camera, options).unwrap();
    let got = render_image(&gpu, &imported, &from_file, &camera, options).unwrap();
    got.save(common::output_dir().join("gltf_render_imported.png"))
        .unwrap();
    want.save(common::output_dir().join("gltf_render_original.png"))
        .unwrap();
    let (mut sum, mut far) = (0u64, 0usize);
    for (a, b) in got.pixels().zip(want.pixels()) {
        let d: u64 = (0..3)
            .map(|c| (a[c] as i64 - b[c] as i64).unsigned_abs())
            .sum();
        sum += d;
        far += (d > 48) as usize;
    }
    let mean = sum as f64 / (480.0 * 480.0 * 3.0);
    let share = far as f64 / (480.0 * 480.0);
    println!(
        "imported vs original: mean {mean:.3} levels, {:.3} % of pixels far",
        100.0 * share
    );
    assert!(
        mean < 1.0 && share < 0.005,
        "mean {mean:.3}, far {share:.4}"
    );
}

#[test]
fn a_worn_face_is_embedded_as_the_texture() {
    let dir = common::output_dir();
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let (worn, painted) = (dir.join("gltf_worn.glb"), dir.join("gltf_painted.glb"));
    for (path, extra) in [(&worn, vec!["--wear", s(&photo)]), (&painted, vec![])] {
        let mut args = vec!["export-gltf", "--out", s(path)];
        args.extend(extra);
        let out = facemirror(&args);
        common::assert_success(&out);
    }
    let (errors, warnings, messages) = validate(&worn);
    assert_eq!((errors, warnings), (0, 0), "{messages:#}");
    let texture = |p: &Path| gltf::import(p).unwrap().2.remove(0);
    let (a, b) = (texture(&worn), texture(&painted));
    let changed = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .filter(|(x, y)| x.abs_diff(**y) > 24)
        .count();
    let share = changed as f64 / a.pixels.len() as f64;
    println!(
        "{:.1} % of the texture's channels from the photo",
        100.0 * share
    );
    assert!(
        share > 0.05,
        "the photo's face is in the texture: {share:.3}"
    );
    // A photo without a face: one line, nothing written.
    let grey = dir.join("gltf_grey.png");
    image::RgbImage::from_pixel(200, 200, image::Rgb([90, 90, 90]))
        .save(&grey)
        .unwrap();
    let none = dir.join("gltf_none.glb");
    let _ = std::fs::remove_file(&none);
    let out = facemirror(&["export-gltf", "--out", s(&none), "--wear", s(&grey)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no face found to wear"));
    assert!(!none.exists());
}
