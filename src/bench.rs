//! `facemirror bench`: one head frame against an empty frame of the same size, on the
//! same adapter, in one run, each timed from submit to GPU completion.

use std::time::Instant;

use crate::candide::UnitKind;
use crate::cli::parse_size;
use crate::data::DataDirs;
use crate::render::{Gpu, OrbitCamera, RenderError, SnapshotOptions, Snapshotter};
use crate::scene::{HeadScene, SceneError};

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Frame size.
    #[arg(long, default_value = "1280x720", value_parser = parse_size, value_name = "WxH")]
    pub size: (u32, u32),
    /// Timed frames per variant (after 5 warm-up frames).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=100000))]
    pub frames: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Render(#[from] RenderError),
}

pub use crate::summary::median;

pub fn run(data: &DataDirs, args: &BenchArgs) -> Result<(), BenchError> {
    let scene = HeadScene::load(data, None, None)?;
    let gpu = Gpu::headless()?;
    let (width, height) = args.size;
    let mut params = scene.model.neutral_params();
    let _ = params.set(&scene.model, UnitKind::Au, "Jaw drop", 0.5);
    let _ = params.set(&scene.model, UnitKind::Au, "Outer brow raiser", 0.5);
    params.pose.rotation.y = 0.3;
    let camera = OrbitCamera::default();
    let variants = [("head, 4x MSAA", 4), ("head, no MSAA", 1)];
    let mut shots = Vec::new();
    for (_, msaa) in variants {
        let options = SnapshotOptions {
            width,
            height,
            msaa,
            ..Default::default()
        };
        shots.push(Snapshotter::new(&gpu, &scene, options)?);
    }
    crate::say!("adapter: {}", gpu.describe())?;
    crate::say!(
        "frame {width}x{height}, {} frames each, interleaved, submit to completion",
        args.frames
    )?;
    for s in &shots {
        for _ in 0..5 {
            s.frame(&gpu, &params, &camera, false)?;
            s.empty_frame(&gpu)?;
        }
    }
    // times[i]: head frames of variant i; empties[i]: empty frames with its targets.
    let mut times = vec![Vec::new(); shots.len()];
    let mut empties = vec![Vec::new(); shots.len()];
    for _ in 0..args.frames {
        for (i, s) in shots.iter().enumerate() {
            let t = Instant::now();
            s.empty_frame(&gpu)?;
            empties[i].push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            s.frame(&gpu, &params, &camera, false)?;
            times[i].push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    crate::say!(
        "{:<16} {:>12} {:>13} {:>7}",
        "variant",
        "head ms",
        "empty ms",
        "ratio"
    )?;
    for (i, (name, _)) in variants.iter().enumerate() {
        let h = median(&mut times[i]);
        let e = median(&mut empties[i]);
        crate::say!("{name:<16} {h:>12.3} {e:>13.3} {:>7.2}", h / e)?;
    }
    Ok(())
}
