//! `facemirror bench`: one head frame against an empty frame of the same size, on the
//! same adapter, in one run, each timed from submit to GPU completion, for every
//! smoothing level of the head and both MSAA settings.

use std::time::Instant;

use super::parse_size;
use facemirror::candide::UnitKind;
use facemirror::candide::MAX_SUBDIVISION;
use facemirror::data::DataDirs;
use facemirror::render::{Gpu, OrbitCamera, RenderError, SnapshotOptions, Snapshotter};
use facemirror::scene::{HeadScene, SceneError};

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
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Render(#[from] RenderError),
}

use facemirror::summary::median;

pub fn run(data: &DataDirs, args: &BenchArgs) -> Result<(), BenchError> {
    let coarse = HeadScene::load(data, None, None)?;
    let gpu = Gpu::headless()?;
    let (width, height) = args.size;
    let model = &coarse.model;
    let mut params = model.neutral_params();
    let _ = params.set(model, UnitKind::Au, "Jaw drop", 0.5);
    let _ = params.set(model, UnitKind::Au, "Outer brow raiser", 0.5);
    params.pose.rotation.y = 0.3;
    let camera = OrbitCamera::default();
    let mut variants = Vec::new();
    let mut shots = Vec::new();
    for level in 0..=MAX_SUBDIVISION {
        let scene = HeadScene {
            model: coarse.model.clone(),
            head: coarse.head.subdivided(level),
            texture: coarse.texture.clone(),
            skin: coarse.skin,
        };
        for msaa in [4, 1] {
            let options = SnapshotOptions {
                width,
                height,
                msaa,
                ..Default::default()
            };
            shots.push(Snapshotter::new(&gpu, &scene, options)?);
            let aa = if msaa > 1 { "4x MSAA" } else { "no MSAA" };
            variants.push((format!("smooth {level}, {aa}"), level, msaa));
        }
    }
    facemirror::say!("adapter: {}", gpu.describe())?;
    facemirror::say!(
        "frame {width}x{height}, {} frames each, interleaved, submit to completion",
        args.frames
    )?;
    for s in &shots {
        for _ in 0..5 {
            s.draw(&gpu, &params, &camera)?;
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
            s.draw(&gpu, &params, &camera)?;
            times[i].push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    facemirror::say!(
        "{:<22} {:>9} {:>9} {:>7}",
        "variant",
        "head ms",
        "empty ms",
        "ratio"
    )?;
    let mut heads = Vec::new();
    for (i, (name, _, _)) in variants.iter().enumerate() {
        let h = median(&mut times[i]);
        let e = median(&mut empties[i]);
        heads.push(h);
        facemirror::say!("{name:<22} {h:>9.3} {e:>9.3} {:>7.2}", h / e)?;
    }
    // What smoothing costs: each level's head frame over level 0's, MSAA alike.
    for (i, &(_, level, msaa)) in variants.iter().enumerate() {
        if level == 0 {
            continue;
        }
        let base = variants
            .iter()
            .position(|&(_, l, m)| l == 0 && m == msaa)
            .map_or(f64::NAN, |j| heads[j]);
        let aa = if msaa > 1 { "4x MSAA" } else { "no MSAA" };
        facemirror::say!("smooth {level} / smooth 0, {aa}: {:.2}", heads[i] / base)?;
    }
    Ok(())
}
