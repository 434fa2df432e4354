//! Helpers shared by the integration tests: the real data, a seeded RNG, golden images.
#![allow(dead_code)]

pub mod xvfb;

use std::path::{Path, PathBuf};

use facemirror::candide::CandideModel;
use facemirror::data::DataDirs;
use image::{Rgba, RgbaImage};

pub fn data() -> DataDirs {
    DataDirs::new(None)
}

pub fn wfm_path() -> PathBuf {
    data()
        .candide()
        .expect("the CANDIDE-3 model in ../shared/data")
}

pub fn model() -> CandideModel {
    CandideModel::load(&wfm_path()).expect("the real model parses")
}

/// xorshift64*: small, seeded, reproducible.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [lo, hi).
    /// Near-Gaussian with σ = 1: the sum of three uniforms on [−1, 1].
    pub fn near_gaussian(&mut self) -> f32 {
        (0..3).map(|_| self.range(-1.0, 1.0)).sum()
    }

    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32)
    }
}

/// A folder of one test's own under cargo's scratch space, emptied when made; removed
/// when the test passes and kept (its path printed) when it fails, to look at.
pub struct TestDir(PathBuf);

impl TestDir {
    pub fn new(name: &str) -> TestDir {
        let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join("facemirror-tests")
            .join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("the scratch folder is writable");
        TestDir(d)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for the failed test: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Where this test binary's tests write: `target/tmp/facemirror-tests/<binary>/`.
fn tests_root() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let stem = exe
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // `cli-afdf0c8184319555` → `cli`.
    let binary = stem
        .rsplit_once('-')
        .map_or(stem.as_str(), |(b, _)| b)
        .to_string();
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("facemirror-tests")
        .join(binary)
}

/// This test's own folder for what it writes: `target/tmp/facemirror-tests/<binary>/<test>`
/// (libtest runs each test on a thread named after it), so tests running at once in
/// parallel binaries never share a file. It is kept after the run, to look at when the
/// test fails; [`TestDir`] is the folder that is removed when the test passes.
pub fn output_dir() -> PathBuf {
    let test = std::thread::current()
        .name()
        .unwrap_or("unnamed")
        .replace("::", "-");
    let d = tests_root().join(test);
    std::fs::create_dir_all(&d).expect("the test's folder is writable");
    d
}

/// A folder the tests of one binary share (made once, read by many).
fn shared_dir() -> PathBuf {
    let d = tests_root().join("shared");
    std::fs::create_dir_all(&d).expect("the shared test folder is writable");
    d
}

/// Compares `actual` with `tests/golden/NAME.png`. A missing reference fails the test;
/// with `FACEMIRROR_BLESS=1` the reference is written (new, or over one that differs)
/// instead, the one way references are made. On a mismatch the actual and the
/// difference images are saved in the test's [`output_dir`] and the test fails. Lavapipe is deterministic on one machine, but
/// driver versions differ in rasterisation details, hence the tolerance: a pixel counts
/// as different past 40/255 in any channel, and at most 0.5 % may differ with a mean
/// absolute difference of at most 2/255.
pub fn assert_golden(name: &str, actual: &RgbaImage) {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.png"));
    if std::env::var_os("FACEMIRROR_BLESS").is_some_and(|v| v == "1") {
        actual.save(&golden).expect("write the golden image");
        eprintln!("wrote golden image {}", golden.display());
        return;
    }
    if !golden.exists() {
        let out = output_dir().join(format!("{name}-actual.png"));
        actual.save(&out).expect("write the actual image");
        panic!(
            "{name}: no golden image {} (the render is in {}); run the test with FACEMIRROR_BLESS=1 to write it",
            golden.display(),
            out.display()
        );
    }
    let expected = image::open(&golden)
        .expect("read the golden image")
        .to_rgba8();
    assert_eq!(
        expected.dimensions(),
        actual.dimensions(),
        "{name}: size differs from the golden image"
    );
    let mut diff = RgbaImage::new(actual.width(), actual.height());
    let (mut bad, mut sum) = (0usize, 0u64);
    for (x, y, a) in actual.enumerate_pixels() {
        let e = expected.get_pixel(x, y);
        let d: Vec<u8> = (0..3).map(|c| a[c].abs_diff(e[c])).collect();
        let m = *d.iter().max().unwrap();
        sum += d.iter().map(|&v| v as u64).sum::<u64>();
        if m > 40 {
            bad += 1;
        }
        diff.put_pixel(
            x,
            y,
            Rgba([
                d[0].saturating_mul(4),
                d[1].saturating_mul(4),
                d[2].saturating_mul(4),
                255,
            ]),
        );
    }
    let n = (actual.width() * actual.height()) as usize;
    let mean = sum as f64 / (3 * n) as f64;
    if bad * 200 > n || mean > 2.0 {
        let out = output_dir();
        actual.save(out.join(format!("{name}-actual.png"))).unwrap();
        diff.save(out.join(format!("{name}-diff.png"))).unwrap();
        panic!(
            "{name}: {bad} of {n} pixels differ from the golden image (mean difference {mean:.2}); see {}/{name}-actual.png and -diff.png",
            out.display()
        );
    }
}

/// Fails the test, with the command's standard error, unless it exited 0.
pub fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The first 30 frames of the talking clip (400×300) as `f01.png`…`f30.png` in a folder
/// NAME the binary's tests share. Extracted into a folder of its own and renamed into
/// place, so tests asking at the same time never see a half-written folder.
pub fn talking_frames(name: &str) -> PathBuf {
    // Tests of one binary run as threads: one extracts, the others wait for it, so no
    // test sees the folder half made or removed under it.
    static EXTRACTING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = EXTRACTING.lock().unwrap_or_else(|e| e.into_inner());
    let dir = shared_dir().join(name);
    let tmp = shared_dir().join(format!("{name}.{}", std::process::id()));
    for _ in 0..2 {
        if dir.join("f30.png").exists() {
            return dir;
        }
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).unwrap();
        let clip = data().find("video/talking_cap12.mp4", "").unwrap();
        let status = std::process::Command::new("ffmpeg")
            .args(["-loglevel", "error", "-y", "-i"])
            .arg(&clip)
            .args(["-frames:v", "30", "-start_number", "1"])
            .arg(tmp.join("f%02d.png"))
            .status()
            .unwrap();
        assert!(status.success(), "ffmpeg extracts the clip's frames");
        // The folder appears whole, by rename; a process that renamed first keeps its
        // copy (renaming onto a folder that has files fails) and nobody removes a
        // finished one. An unfinished one (an interrupted run) goes, and we try again.
        if std::fs::rename(&tmp, &dir).is_err() {
            let _ = std::fs::remove_dir_all(&tmp);
            if !dir.join("f30.png").exists() {
                let _ = std::fs::remove_dir_all(&dir);
            }
        }
    }
    assert!(
        dir.join("f30.png").exists(),
        "{}: frames extracted",
        dir.display()
    );
    dir
}

/// Bytes of a model file (the ASM's or the network's) sealed with the FNV-1a 64 checksum
/// they end in, so that a test's change reaches the parser instead of the checksum.
pub fn reseal(mut body: Vec<u8>) -> Vec<u8> {
    let sum = body.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    body.extend_from_slice(&sum.to_le_bytes());
    body
}

/// Pearson's correlation of two equally long series.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// The standard deviation of a series (over its length, not one less).
pub fn standard_deviation(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// One face as `tools/mediapipe_reference.py` writes it (`assets/reference/`): eye 0 is
/// the eye of iBUG points 36–41.
#[derive(Debug, Clone, Copy)]
pub struct MediaPipeFace {
    /// Iris centres, eye 0 then eye 1.
    pub iris: [[f64; 2]; 2],
    /// Eye corners: outer 0, inner 0, inner 1, outer 1.
    pub corners: [[f64; 2]; 4],
    /// Mid-lid points: upper 0, lower 0, upper 1, lower 1.
    pub lids: [[f64; 2]; 4],
}

impl MediaPipeFace {
    fn parse(face: &serde_json::Value) -> MediaPipeFace {
        let pt = |v: &serde_json::Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
        MediaPipeFace {
            iris: std::array::from_fn(|k| pt(&face["iris"][k])),
            corners: std::array::from_fn(|k| pt(&face["corners"][k])),
            lids: std::array::from_fn(|k| pt(&face["lids"][k])),
        }
    }

    /// Eye `k`'s mid-lid gap over its corner distance.
    pub fn openness(&self, k: usize) -> f64 {
        let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        d(self.lids[2 * k], self.lids[2 * k + 1]) / d(self.corners[2 * k], self.corners[2 * k + 1])
    }
}

/// The lines of `assets/reference/NAME`, each with its faces: a clip's frames in order, or
/// a folder's photos keyed by `"image"`.
pub fn mediapipe_reference(name: &str) -> Vec<(serde_json::Value, Vec<MediaPipeFace>)> {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/reference")
            .join(name),
    )
    .unwrap();
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let faces = v["faces"]
                .as_array()
                .unwrap()
                .iter()
                .map(MediaPipeFace::parse)
                .collect();
            (v, faces)
        })
        .collect()
}
