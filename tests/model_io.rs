//! Params JSON and OBJ round trips.

mod common;

use facemirror::candide::{export_obj, import_neutral_obj, HeadMesh, Params, Pose, UnitKind};
use std::path::Path;

#[test]
fn params_json_round_trips_by_name() {
    let m = common::model();
    let mut p = m.neutral_params();
    let mut rng = common::Rng::new(3);
    for a in p.au.iter_mut() {
        *a = rng.range(-1.0, 1.0);
    }
    p.su[5] = 0.25;
    p.pose = Pose {
        rotation: glam::Vec3::new(0.1, -0.2, 0.3),
        translation: glam::Vec3::new(1.0, 2.0, 3.0),
        scale: 1.5,
    };
    let json = p.to_json(&m);
    assert_eq!(json["au"]["Jaw drop"].as_f64().unwrap() as f32, p.au[3]);
    let back = Params::from_json(&m, &json, Path::new("mem.json")).unwrap();
    assert_eq!(back, p);
    // Units left out are 0, extra keys are ignored.
    let sparse = serde_json::json!({"image": "a.png", "au": {"Jaw drop": 0.7}});
    let q = Params::from_json(&m, &sparse, Path::new("mem.json")).unwrap();
    assert_eq!(q.au[3], 0.7);
    assert_eq!(q.au.iter().filter(|a| **a != 0.0).count(), 1);
    assert_eq!(q.pose, Pose::default());
}

#[test]
fn obj_export_then_import_gives_the_same_neutral_mesh() {
    let m = common::model();
    let head = HeadMesh::build(&m);
    let path = common::output_dir().join("roundtrip.obj");
    export_obj(
        &head,
        &m.neutral_params(),
        &Pose::default(),
        &path,
        Some("face.png"),
    )
    .unwrap();
    let mtl = std::fs::read_to_string(path.with_extension("mtl")).unwrap();
    assert!(mtl.contains("map_Kd face.png"));
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("v ")).count(),
        head.n_vertices()
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("vn ")).count(),
        head.n_vertices()
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("f ")).count(),
        head.triangles.len()
    );
    let back = import_neutral_obj(&m, &path).unwrap();
    for (a, b) in back.vertices.iter().zip(&m.vertices) {
        assert!((*a - *b).length() < 1e-5);
    }
    for i in 0..m.vertices.len() {
        if m.textured[i] {
            assert!((back.uvs[i] - m.uvs[i]).length() < 1e-5, "uv {i}");
        }
    }
}

#[test]
fn an_edited_obj_drives_the_head() {
    let m = common::model();
    let head = HeadMesh::build(&m);
    let mut p = m.neutral_params();
    p.set(&m, UnitKind::Su, "Head height", 0.5).unwrap();
    let path = common::output_dir().join("edited.obj");
    export_obj(&head, &p, &Pose::default(), &path, None).unwrap();
    let edited = import_neutral_obj(&m, &path).unwrap();
    // The "edit" (a taller head) is now the neutral shape.
    assert!(edited.vertices[0].y > m.vertices[0].y + 0.05);
    assert_eq!(edited.vertices[5], m.vertices[5]);
}

#[test]
fn obj_with_other_triangles_is_refused() {
    let m = common::model();
    let head = HeadMesh::build(&m);
    let path = common::output_dir().join("scrambled.obj");
    export_obj(&head, &m.neutral_params(), &Pose::default(), &path, None).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let first_face = text.lines().position(|l| l.starts_with("f ")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.swap(first_face, first_face + 1);
    std::fs::write(&path, lines.join("\n")).unwrap();
    let err = import_neutral_obj(&m, &path).unwrap_err().to_string();
    assert!(
        err.contains("does not match the CANDIDE-3 vertex order") && err.contains("joins vertices"),
        "{err}"
    );
}
