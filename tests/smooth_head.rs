//! The subdivided head: its blendshapes are exactly the subdivided CANDIDE-3 ones, it
//! stays closed where the coarse head is, and the commands take `--smooth`.

mod common;

use std::collections::HashMap;

use facemirror::candide::{HeadMesh, MeshPart, Subdivision, UnitKind};

fn edge_uses(triangles: &[[u32; 3]]) -> HashMap<(u32, u32), usize> {
    let mut uses = HashMap::new();
    for &[a, b, c] in triangles {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            *uses.entry((p.min(q), p.max(q))).or_default() += 1;
        }
    }
    uses
}

#[test]
fn the_parameters_drive_the_dense_head_as_subdividing_the_deformed_coarse_one() {
    let model = common::model();
    let coarse = HeadMesh::build(&model);
    let dense = coarse.subdivided(2);
    let s = Subdivision::new(coarse.n_vertices(), &coarse.triangles, &coarse.creases, 2);
    assert_eq!(s.n_vertices(), dense.n_vertices());
    let mut rng = common::Rng::new(11);
    for _ in 0..5 {
        let mut p = model.neutral_params();
        p.au.iter_mut().for_each(|a| *a = rng.range(-1.0, 1.0));
        p.su.iter_mut().for_each(|a| *a = rng.range(-0.5, 0.5));
        let want = s.smooth(&coarse.basis.shape(&p));
        let got = dense.basis.shape(&p);
        let worst = want
            .iter()
            .zip(&got)
            .map(|(a, b)| a.distance(*b))
            .fold(0f32, f32::max);
        assert!(worst < 1e-5, "dense shape off by {worst}");
    }
    // Every unit moves the dense head: no delta was lost.
    for u in 0..dense.basis.n_units() {
        let n = dense.n_vertices();
        assert!(
            dense.basis.deltas[u * n..(u + 1) * n]
                .iter()
                .any(|d| d.length() > 1e-4),
            "unit {u} does nothing on the dense head"
        );
    }
}

#[test]
fn subdivision_adds_no_hole_and_keeps_the_borders() {
    let model = common::model();
    let coarse = HeadMesh::build(&model);
    for levels in 1..=2 {
        let dense = coarse.subdivided(levels);
        assert_eq!(
            dense.triangles.len(),
            coarse.triangles.len() * 4usize.pow(levels)
        );
        assert_eq!(
            dense.mask_triangles,
            coarse.mask_triangles * 4usize.pow(levels)
        );
        let border = |uses: &HashMap<(u32, u32), usize>| uses.values().filter(|&&u| u == 1).count();
        let (cu, du) = (edge_uses(&coarse.triangles), edge_uses(&dense.triangles));
        // Each border edge splits in two per step; no new border appears.
        assert_eq!(border(&du), border(&cu) * 2usize.pow(levels));
        assert!(
            du.values().all(|&u| u <= 2),
            "non-manifold edge at level {levels}"
        );
        // The creases (lip line, pocket rim, eyelids) are carried to the dense mesh.
        assert_eq!(
            dense.creases.len(),
            coarse.creases.len() * 2usize.pow(levels)
        );
        assert!(!coarse.creases.is_empty());
    }
}

#[test]
fn the_lip_line_stays_sharp_when_the_jaw_opens() {
    // Without creases Loop's rule rounds the lips into the mouth pocket: the vertices of
    // the lip line sink toward the pocket. With them the line only eases along itself.
    let model = common::model();
    let coarse = HeadMesh::build(&model);
    let mut p = model.neutral_params();
    p.set(&model, UnitKind::Au, "Jaw drop", 0.8).unwrap();
    let shape = coarse.basis.shape(&p);
    let lip_line: Vec<u32> = coarse
        .creases
        .iter()
        .flatten()
        .copied()
        .filter(|&v| coarse.parts[v as usize] == MeshPart::Mask && shape[v as usize].y < 0.0)
        .collect();
    assert!(
        lip_line.len() >= 8,
        "the lip line has {} vertices",
        lip_line.len()
    );
    // Old vertices keep their index in the dense mesh: how far back did they sink?
    let moved = |dense: &[glam::Vec3]| {
        lip_line
            .iter()
            .map(|&v| shape[v as usize].z - dense[v as usize].z)
            .sum::<f32>()
            / lip_line.len() as f32
    };
    let sharp = moved(&coarse.subdivided(2).basis.shape(&p));
    let rounded =
        moved(&Subdivision::new(coarse.n_vertices(), &coarse.triangles, &[], 2).smooth(&shape));
    println!("lip line sank {sharp:.4} with creases, {rounded:.4} without");
    assert!(
        sharp < 0.5 * rounded,
        "the lip line sank {sharp:.4} with creases, {rounded:.4} without"
    );
}

#[test]
fn the_commands_take_a_smoothing_level_and_refuse_others() {
    let dir = common::output_dir();
    let bin = env!("CARGO_BIN_EXE_facemirror");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let obj = |level: &str| {
        let path = dir.join(format!("smooth{level}.obj"));
        let out = run(&[
            "export-obj",
            "--smooth",
            level,
            "--out",
            path.to_str().unwrap(),
        ]);
        common::assert_success(&out);
        let text = std::fs::read_to_string(&path).unwrap();
        (path, text.lines().filter(|l| l.starts_with("f ")).count())
    };
    let (flat, flat_faces) = obj("0");
    let (smooth, smooth_faces) = obj("2");
    assert_eq!(smooth_faces, 16 * flat_faces);
    // A flat export edits back in as the neutral mesh; a smooth one is refused, saying why.
    let png = dir.join("smooth_x.png");
    let png = png.to_str().unwrap();
    common::assert_success(&run(&[
        "render",
        "--out",
        png,
        "--mesh",
        flat.to_str().unwrap(),
    ]));
    let out = run(&["render", "--out", png, "--mesh", smooth.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("smoothed head") && err.contains("--smooth 0"),
        "{err}"
    );
    for bad in ["3", "-1", "two"] {
        let out = run(&["render", "--out", png, "--smooth", bad]);
        assert_eq!(out.status.code(), Some(2), "--smooth {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("0 (CANDIDE-3's own triangles) to 2"), "{err}");
    }
}
