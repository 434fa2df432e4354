//! Criterion benchmarks of the renderer: the CPU reference deformation, and one GPU
//! frame at 1280×720 with and without MSAA against an empty frame of the same size.

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::candide::{vertex_normals, UnitKind};
use facemirror::data::DataDirs;
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;

fn benches(c: &mut Criterion) {
    let scene = HeadScene::load(&DataDirs::new(None), None, None).expect("the CANDIDE-3 model");
    let mut params = scene.model.neutral_params();
    params
        .set(&scene.model, UnitKind::Au, "Jaw drop", 0.5)
        .unwrap();
    params
        .set(&scene.model, UnitKind::Au, "Outer brow raiser", 0.5)
        .unwrap();
    c.bench_function("cpu deform + normals (head)", |b| {
        b.iter(|| {
            let shape = scene.head.basis.shape(&params);
            vertex_normals(&shape, &scene.head.fans)
        })
    });
    let Ok(gpu) = Gpu::headless() else {
        eprintln!("no GPU adapter: skipping the frame benchmarks");
        return;
    };
    let camera = OrbitCamera::default();
    let mut group = c.benchmark_group(format!("frame 1280x720 on {}", gpu.describe()));
    for msaa in [1, 4] {
        let options = SnapshotOptions {
            width: 1280,
            height: 720,
            msaa,
            ..Default::default()
        };
        let s = Snapshotter::new(&gpu, &scene, options).unwrap();
        for _ in 0..5 {
            s.draw(&gpu, &params, &camera).unwrap();
        }
        group.bench_function(format!("head msaa {msaa}"), |b| {
            b.iter(|| s.draw(&gpu, &params, &camera).unwrap())
        });
        group.bench_function(format!("empty msaa {msaa}"), |b| {
            b.iter(|| s.empty_frame(&gpu).unwrap())
        });
    }
    group.finish();
}

criterion_group! {
    name = render;
    config = Criterion::default().sample_size(30);
    targets = benches
}
criterion_main!(render);
