//! Headless rendering on the real adapter (lavapipe in CI): golden images, and the
//! vertex shader's deformation held to the CPU reference.

mod common;

use facemirror::candide::{vertex_normals, Params, Pose, UnitKind};
use facemirror::render::{
    Gpu, HeadRenderer, OrbitCamera, SnapshotOptions, Snapshotter, Wireframe, COLOR_FORMAT,
};
use facemirror::scene::HeadScene;
use glam::Vec3;

/// The head with CANDIDE-3's own triangles (`--smooth 0`).
fn scene() -> HeadScene {
    HeadScene::load(&common::data(), None, None).expect("the head loads")
}

/// The head as `render`, `view` and `live` draw it by default (`--smooth 2`).
fn smooth_scene() -> HeadScene {
    scene().subdivided(facemirror::candide::MAX_SUBDIVISION)
}

fn gpu() -> Gpu {
    Gpu::headless().expect("a Vulkan adapter (install mesa-vulkan-drivers for lavapipe)")
}

const SIZE: u32 = 320;

#[test]
fn golden_images() {
    golden_set(&scene(), "");
}

/// The smooth head from the same views: front, turned with an open jaw, back, wireframe.
#[test]
fn golden_images_of_the_smooth_head() {
    let scene = smooth_scene();
    assert_eq!(scene.head.smooth_levels, 2);
    golden_set(&scene, "smooth_");
}

fn golden_set(scene: &HeadScene, prefix: &str) {
    let gpu = gpu();
    let m = &scene.model;
    let snapshotter = |wireframe| {
        Snapshotter::new(
            &gpu,
            scene,
            SnapshotOptions {
                width: SIZE,
                height: SIZE,
                wireframe,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let shaded = snapshotter(Wireframe::Off);
    let wire = snapshotter(Wireframe::Overlay);
    let neutral = m.neutral_params();
    let mut expression = neutral.clone();
    expression.set(m, UnitKind::Au, "Jaw drop", 0.8).unwrap();
    expression
        .set(m, UnitKind::Au, "Outer brow raiser", 1.0)
        .unwrap();
    expression
        .set(m, UnitKind::Au, "Inner brows raiser", 0.8)
        .unwrap();
    let front = OrbitCamera::default();
    let turned = |yaw_deg| OrbitCamera { yaw_deg, ..front };
    let back = OrbitCamera {
        yaw_deg: 180.0,
        pitch_deg: 15.0,
        ..front
    };
    let cases: [(&str, &Snapshotter, &Params, OrbitCamera); 6] = [
        ("neutral_front", &shaded, &neutral, front),
        ("jaw_drop_brow_raise", &shaded, &expression, front),
        ("yaw_60", &shaded, &neutral, turned(60.0)),
        ("yaw_50_open_jaw", &shaded, &expression, turned(50.0)),
        ("wireframe", &wire, &neutral, turned(25.0)),
        ("back_of_head", &shaded, &neutral, back),
    ];
    for (name, s, p, cam) in cases {
        let img = s.frame(&gpu, p, &cam).unwrap();
        common::assert_golden(&format!("{prefix}{name}"), &img);
    }
}

/// Share of pixels that are not the background.
fn coverage(img: &image::RgbaImage) -> f64 {
    let bg = img.get_pixel(0, 0);
    img.pixels()
        .filter(|p| p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 8))
        .count() as f64
        / (img.width() * img.height()) as f64
}

#[test]
fn the_head_is_closed_from_every_side() {
    assert_closed(&scene());
}

#[test]
fn the_smooth_head_is_closed_from_every_side() {
    assert_closed(&smooth_scene());
}

/// 24 views round the head (8 yaws × 3 pitches) show no background inside its outline.
fn assert_closed(scene: &HeadScene) {
    let gpu = gpu();
    let s = Snapshotter::new(
        &gpu,
        scene,
        SnapshotOptions {
            width: 160,
            height: 160,
            msaa: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let p = scene.model.neutral_params();
    let front = s.frame(&gpu, &p, &OrbitCamera::default()).unwrap();
    let front_cover = coverage(&front);
    assert!(
        front_cover > 0.2,
        "the head covers {front_cover:.2} of the frame"
    );
    for yaw in (0..360).step_by(45) {
        for pitch in [-40.0, 0.0, 40.0] {
            let cam = OrbitCamera {
                yaw_deg: yaw as f32,
                pitch_deg: pitch,
                ..Default::default()
            };
            let img = s.frame(&gpu, &p, &cam).unwrap();
            // A hole would show the background inside the silhouette: count background
            // pixels enclosed left and right by head pixels on the same row.
            let bg = *img.get_pixel(0, 0);
            let is_bg = |x: u32, y: u32| {
                img.get_pixel(x, y)
                    .0
                    .iter()
                    .zip(bg.0)
                    .all(|(a, b)| a.abs_diff(b) <= 8)
            };
            let mut holes = 0;
            for y in 0..img.height() {
                let row: Vec<bool> = (0..img.width()).map(|x| is_bg(x, y)).collect();
                let (Some(first), Some(last)) =
                    (row.iter().position(|b| !b), row.iter().rposition(|b| !b))
                else {
                    continue;
                };
                holes += row[first..=last].iter().filter(|b| **b).count();
            }
            assert!(
                holes < 10,
                "yaw {yaw} pitch {pitch}: {holes} background pixels inside the silhouette"
            );
            assert!(
                coverage(&img) > 0.1,
                "yaw {yaw} pitch {pitch}: head barely visible"
            );
        }
    }
}

#[test]
fn gpu_deformation_equals_the_cpu_reference() {
    assert_gpu_equals_cpu(&scene());
}

/// The existing agreement test on the subdivided mesh: 16× the triangles, the same units.
#[test]
fn gpu_deformation_of_the_smooth_head_equals_the_cpu_reference() {
    let scene = smooth_scene();
    assert!(scene.head.n_vertices() > 10 * scene.model.vertices.len());
    assert_gpu_equals_cpu(&scene);
}

fn assert_gpu_equals_cpu(scene: &HeadScene) {
    let gpu = gpu();
    let renderer = HeadRenderer::new(
        &gpu,
        &scene.head,
        &scene.texture,
        scene.skin,
        COLOR_FORMAT,
        1,
    );
    let basis = &scene.head.basis;
    let mut rng = common::Rng::new(7);
    let (w, h) = (800.0f32, 600.0f32);
    for trial in 0..20 {
        let mut p = scene.model.neutral_params();
        for a in p.au.iter_mut() {
            *a = rng.range(-1.0, 1.0);
        }
        for s in p.su.iter_mut() {
            *s = if rng.range(0.0, 1.0) < 0.5 {
                rng.range(-0.5, 0.5)
            } else {
                0.0
            };
        }
        p.pose = Pose {
            rotation: Vec3::new(
                rng.range(-0.5, 0.5),
                rng.range(-1.0, 1.0),
                rng.range(-0.4, 0.4),
            ),
            translation: Vec3::new(
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
                rng.range(-0.3, 0.3),
            ),
            scale: rng.range(0.7, 1.3),
        };
        let cam = OrbitCamera {
            yaw_deg: rng.range(-60.0, 60.0),
            pitch_deg: rng.range(-30.0, 30.0),
            ..Default::default()
        };
        let view_proj = cam.view_proj(w / h);
        let model = p.pose.matrix();
        let gpu_v = renderer.deform_on_gpu(&gpu, &p, view_proj, model).unwrap();
        let cpu = basis.posed(&p, &p.pose);
        // Rotation and uniform scale keep normals' directions: rotate the local ones.
        let rot = facemirror::candide::rotation_matrix(p.pose.rotation);
        let normals: Vec<Vec3> = vertex_normals(&basis.shape(&p), &scene.head.fans)
            .into_iter()
            .map(|n| rot * n)
            .collect();
        assert_eq!(gpu_v.len(), cpu.len());
        for (i, (g, c)) in gpu_v.iter().zip(&cpu).enumerate() {
            let gw = Vec3::from_slice(&g.world[..3]);
            assert!(
                (gw - *c).length() < 1e-4,
                "trial {trial} vertex {i}: GPU {gw} CPU {c}"
            );
            let gn = Vec3::from_slice(&g.normal[..3]);
            assert!(
                gn.dot(normals[i]) > 0.9999,
                "trial {trial} vertex {i}: normal GPU {gn} CPU {}",
                normals[i]
            );
            // Pixel positions from the GPU's clip coordinates and from the CPU projection.
            let to_px = |clip: glam::Vec4| {
                glam::Vec2::new(
                    (clip.x / clip.w + 1.0) * 0.5 * w,
                    (1.0 - clip.y / clip.w) * 0.5 * h,
                )
            };
            let gpx = to_px(glam::Vec4::from_array(g.clip));
            let cpx = to_px(view_proj * c.extend(1.0));
            assert!(
                gpx.distance(cpx) < 1.0,
                "trial {trial} vertex {i}: {gpx} vs {cpx}"
            );
        }
    }
}

#[test]
fn normals_follow_the_deformation() {
    let scene = scene();
    let m = &scene.model;
    let neutral = scene.head.basis.shape(&m.neutral_params());
    let mut jaw = m.neutral_params();
    jaw.set(m, UnitKind::Au, "Jaw drop", 1.0).unwrap();
    let dropped = scene.head.basis.shape(&jaw);
    let n0 = vertex_normals(&neutral, &scene.head.fans);
    let n1 = vertex_normals(&dropped, &scene.head.fans);
    // Around the chin normals turn by several degrees; on the forehead (vertex 2) not at all.
    let jaw_unit = &m.aus[m.au_index("Jaw drop").unwrap()];
    let most = jaw_unit
        .deltas
        .iter()
        .map(|&(v, _)| n0[v as usize].dot(n1[v as usize]))
        .fold(1.0f32, f32::min);
    assert!(
        most < 0.99,
        "the jaw's normals barely turned (min cos {most})"
    );
    assert!(n0[2].dot(n1[2]) > 0.99999);
}
