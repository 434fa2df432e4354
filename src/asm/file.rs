//! The model file: a versioned little-endian binary with a header, the training
//! settings, the model's tables and a trailing FNV-1a 64 checksum of everything before it.
//!
//! Layout: `b"FMASM68\0"`, `u32` version, `u32` point count, descriptor length, mode
//! count, basis columns, stage count; the settings; the training counts; the shape model
//! (`f64`); the reference shape and update basis (`f64`); the cascades and their box
//! maps; the agreement range; the point means (`f32`); each stage's step, ridge means and
//! weights (`f32`); a `u32` 0 (version 2: where regression-tree levels, since removed,
//! were flagged); then the `u64` checksum.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};

use super::descriptor::DESCRIPTOR_LEN;
use super::model::{AsmModel, AsmSettings, BoxMap, CascadeMap, Stage};
use super::pca::ShapeModel;
use super::ridge::Ridge;

const MAGIC: &[u8; 8] = b"FMASM68\0";
/// The file version this build reads and writes.
pub const MODEL_VERSION: u32 = 2;

/// Why a model file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("{path}: cannot read the landmark model: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write the landmark model: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a facemirror landmark model (wrong magic bytes)")]
    Foreign { path: PathBuf },
    #[error(
        "{path}: landmark model version {found}, this build reads versions 1 to {MODEL_VERSION}"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: landmark model is corrupt (checksum mismatch)")]
    Checksum { path: PathBuf },
    #[error("{path}: landmark model is truncated (ends inside {what})")]
    Truncated { path: PathBuf, what: &'static str },
    #[error("{path}: landmark model is invalid: {what}")]
    Invalid { path: PathBuf, what: String },
}

/// The bytes before a file's trailing `u64` checksum, if it matches them (the caller has
/// checked that there are more than 8).
pub(super) fn sealed_body<'a>(bytes: &'a [u8], path: &Path) -> Result<&'a [u8], ModelFileError> {
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    if checksum(body) != u64::from_le_bytes(tail.try_into().expect("8 bytes")) {
        return Err(ModelFileError::Checksum {
            path: path.to_path_buf(),
        });
    }
    Ok(body)
}

/// FNV-1a, 64 bits.
fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

struct Writer(Vec<u8>);

impl Writer {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

pub(super) struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    /// A reader of `bytes` from the start; `path` names the file in errors.
    pub(super) fn new(bytes: &'a [u8], path: &'a Path) -> Reader<'a> {
        Reader { bytes, at: 0, path }
    }
    pub(super) fn at_end(&self) -> bool {
        self.at == self.bytes.len()
    }
    pub(super) fn take(&mut self, n: usize, what: &'static str) -> Result<&[u8], ModelFileError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or_else(|| ModelFileError::Truncated {
            path: self.path.to_path_buf(),
            what,
        })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    pub(super) fn u32(&mut self, what: &'static str) -> Result<u32, ModelFileError> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self, what: &'static str) -> Result<u64, ModelFileError> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }
    fn f64s(&mut self, n: usize, what: &'static str) -> Result<Vec<f64>, ModelFileError> {
        let b = self.take(n.saturating_mul(8), what)?;
        let v: Vec<f64> = b
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        self.finite(&v, what)?;
        Ok(v)
    }
    fn f64(&mut self, what: &'static str) -> Result<f64, ModelFileError> {
        Ok(self.f64s(1, what)?[0])
    }
    pub(super) fn f32s(
        &mut self,
        n: usize,
        what: &'static str,
    ) -> Result<Vec<f32>, ModelFileError> {
        let b = self.take(n.saturating_mul(4), what)?;
        let v: Vec<f32> = b
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.invalid(format!("{what} holds a non-finite number")));
        }
        Ok(v)
    }
    fn finite(&self, v: &[f64], what: &'static str) -> Result<(), ModelFileError> {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.invalid(format!("{what} holds a non-finite number")));
        }
        Ok(())
    }
    pub(super) fn invalid(&self, what: String) -> ModelFileError {
        ModelFileError::Invalid {
            path: self.path.to_path_buf(),
            what,
        }
    }
}

impl AsmModel {
    /// The model as file bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.reference.len();
        let mut w = Writer(MAGIC.to_vec());
        w.u32(MODEL_VERSION);
        for v in [
            n,
            DESCRIPTOR_LEN,
            self.shape.n_modes(),
            self.basis.ncols(),
            self.stages.len(),
        ] {
            w.u32(v as u32);
        }
        let s = &self.settings;
        w.u32(s.steps.len() as u32);
        w.f64s(&s.steps);
        w.f64s(&[s.face_width, s.variance_share]);
        w.u32(s.max_modes as u32);
        w.f64s(&[s.shape_limit, s.ridge]);
        w.u32(s.mirror as u32);
        w.u32(s.starts_per_face as u32);
        w.u32(s.track_stages as u32);
        w.u64(s.seed);
        w.u32(self.trained_faces);
        w.u32(self.trained_boxes);
        w.f64s(self.shape.mean.as_slice());
        w.f64s(&self.shape.variances);
        w.f64s(self.shape.modes.as_slice());
        w.f64s(&self.reference.concat());
        w.f64s(self.basis.as_slice());
        w.u32(self.cascades.len() as u32);
        for c in &self.cascades {
            w.u32(c.name.len() as u32);
            w.0.extend_from_slice(c.name.as_bytes());
            w.f64s(&[c.map.cx, c.map.cy, c.map.scale]);
            w.u32(c.faces);
        }
        w.f64s(&[self.agreement_good, self.agreement_bad]);
        for m in &self.point_means {
            w.f32s(m);
        }
        for st in &self.stages {
            w.f64s(&[st.step]);
            w.f32s(st.update.x_mean());
            w.f32s(st.update.y_mean());
            w.f32s(&st.update.weights());
        }
        w.u32(0);
        let sum = checksum(&w.0);
        w.u64(sum);
        w.0
    }

    /// Reads a model from file bytes; `path` names the file in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<AsmModel, ModelFileError> {
        let p = || path.to_path_buf();
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(ModelFileError::Foreign { path: p() });
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        // Version 1 is version 2 without the refiner.
        if !(1..=MODEL_VERSION).contains(&version) {
            return Err(ModelFileError::Version {
                path: p(),
                found: version,
            });
        }
        if bytes.len() < 20 {
            return Err(ModelFileError::Truncated {
                path: p(),
                what: "the header",
            });
        }
        let body = sealed_body(bytes, path)?;
        let mut r = Reader {
            bytes: body,
            at: 12,
            path,
        };
        let n = r.u32("the header")? as usize;
        let dlen = r.u32("the header")? as usize;
        let modes = r.u32("the header")? as usize;
        let cols = r.u32("the header")? as usize;
        let stages = r.u32("the header")? as usize;
        if n != 68 || dlen != DESCRIPTOR_LEN || modes > 2 * n || cols > 2 * n || stages > 64 {
            return Err(r.invalid(format!(
                "header says {n} points, descriptor {dlen}, {modes} modes, {cols} basis columns, {stages} stages"
            )));
        }
        let n_steps = r.u32("the settings")? as usize;
        if n_steps != stages {
            return Err(r.invalid(format!("{n_steps} steps for {stages} stages")));
        }
        let steps = r.f64s(n_steps, "the settings")?;
        let face_width = r.f64("the settings")?;
        let variance_share = r.f64("the settings")?;
        let max_modes = r.u32("the settings")? as usize;
        let shape_limit = r.f64("the settings")?;
        let ridge = r.f64("the settings")?;
        let mirror = r.u32("the settings")? != 0;
        let starts_per_face = r.u32("the settings")? as usize;
        let track_stages = r.u32("the settings")? as usize;
        let seed = r.u64("the settings")?;
        let settings = AsmSettings {
            steps: steps.clone(),
            face_width,
            variance_share,
            max_modes,
            shape_limit,
            ridge,
            mirror,
            starts_per_face,
            track_stages,
            seed,
        };
        let trained_faces = r.u32("the training counts")?;
        let trained_boxes = r.u32("the training counts")?;
        let mean = DVector::from_vec(r.f64s(2 * n, "the shape model")?);
        let variances = r.f64s(modes, "the shape model")?;
        let mode_m = DMatrix::from_vec(2 * n, modes, r.f64s(2 * n * modes, "the shape model")?);
        let reference: Vec<[f64; 2]> = r
            .f64s(2 * n, "the reference shape")?
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
            .collect();
        let basis = DMatrix::from_vec(2 * n, cols, r.f64s(2 * n * cols, "the update basis")?);
        let n_cascades = r.u32("the cascade list")? as usize;
        if n_cascades == 0 || n_cascades > 16 {
            return Err(r.invalid(format!("{n_cascades} cascades")));
        }
        let mut cascades = Vec::with_capacity(n_cascades);
        for _ in 0..n_cascades {
            let len = r.u32("the cascade list")? as usize;
            if len > 4096 {
                return Err(r.invalid(format!("a cascade name of {len} bytes")));
            }
            let name = String::from_utf8(r.take(len, "the cascade list")?.to_vec())
                .map_err(|_| r.invalid("a cascade name is not UTF-8".into()))?;
            let m = r.f64s(3, "the cascade list")?;
            let faces = r.u32("the cascade list")?;
            cascades.push(CascadeMap {
                name,
                map: BoxMap {
                    cx: m[0],
                    cy: m[1],
                    scale: m[2],
                },
                faces,
            });
        }
        let ag = r.f64s(2, "the agreement range")?;
        let mut point_means = Vec::with_capacity(n);
        for _ in 0..n {
            point_means.push(r.f32s(dlen, "the point means")?);
        }
        let features = n * dlen;
        let mut st = Vec::with_capacity(stages);
        for _ in 0..stages {
            let step = r.f64("a stage")?;
            let x_mean = r.f32s(features, "a stage")?;
            let y_mean = r.f32s(cols, "a stage")?;
            let weights = r.f32s(features * cols, "a stage")?;
            st.push(Stage {
                step,
                update: Ridge::new(x_mean, y_mean, weights, cols),
            });
        }
        let flag = if version >= 2 {
            r.u32("the refiner flag")?
        } else {
            0
        };
        match flag {
            0 => {}
            1 => {
                return Err(r.invalid(
                    "regression-tree levels, which this build no longer runs (retrain the model)"
                        .into(),
                ))
            }
            f => return Err(r.invalid(format!("refiner flag {f}"))),
        }
        if r.at != body.len() {
            return Err(r.invalid(format!("{} bytes after the last stage", body.len() - r.at)));
        }
        if variances.iter().any(|&v| !(v > 0.0 && v.is_finite()))
            || steps.iter().any(|&s| !(s > 0.0 && s <= 64.0))
        {
            return Err(r.invalid("a variance or step that is not positive and finite".into()));
        }
        check_ranges(&settings, &cascades).map_err(|what| r.invalid(what))?;
        let all_finite = mean
            .iter()
            .chain(mode_m.iter())
            .chain(basis.iter())
            .all(|v| v.is_finite())
            && reference.iter().flatten().all(|v| v.is_finite())
            && ag.iter().all(|v| v.is_finite())
            && point_means.iter().flatten().all(|v| v.is_finite())
            && st.iter().all(|s| {
                let u = &s.update;
                s.step.is_finite()
                    && u.x_mean()
                        .iter()
                        .chain(u.y_mean())
                        .chain(&u.weights())
                        .all(|v| v.is_finite())
            });
        if !all_finite {
            return Err(r.invalid("a value that is not finite".into()));
        }
        Ok(AsmModel {
            settings,
            shape: ShapeModel {
                mean,
                modes: mode_m,
                variances,
            },
            reference,
            basis,
            stages: st,
            cascades,
            point_means,
            agreement_good: ag[0],
            agreement_bad: ag[1],
            trained_faces,
            trained_boxes,
            cnn: None,
            photo_cnn: None,
            blend_ridge: false,
            symmetric: false,
        })
    }

    /// Loads a model file.
    pub fn load(path: &Path) -> Result<AsmModel, ModelFileError> {
        let bytes =
            crate::fileio::read_bytes(path, crate::fileio::MAX_BINARY_BYTES).map_err(|source| {
                ModelFileError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        AsmModel::from_bytes(&bytes, path)
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<(), ModelFileError> {
        crate::fileio::write_atomic(path, &self.to_bytes()).map_err(|source| {
            ModelFileError::Write {
                path: path.to_path_buf(),
                source,
            }
        })
    }
}

/// Every setting and box map within the range training can produce: a model file that
/// says otherwise would make search clamp with reversed bounds or place shapes nowhere.
/// Cascades are named, never given as paths: a model must not make us open a file.
fn check_ranges(s: &AsmSettings, cascades: &[CascadeMap]) -> Result<(), String> {
    let within = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
    if !within(s.face_width, 10.0, 1000.0) {
        return Err(format!("face width {}", s.face_width));
    }
    if !within(s.shape_limit, 0.1, 10.0) {
        return Err(format!(
            "shape limit {} (0.1 to 10 standard deviations)",
            s.shape_limit
        ));
    }
    if !within(s.variance_share, 0.0, 1.0) || !within(s.ridge, 0.0, 1e6) {
        return Err(format!(
            "variance share {} or ridge {}",
            s.variance_share, s.ridge
        ));
    }
    for c in cascades {
        if !crate::detect::NAMED_CASCADES
            .iter()
            .any(|(n, _)| *n == c.name)
        {
            return Err(format!(
                "cascade `{}` is not one of the named cascades (a model never names a file)",
                c.name.escape_debug()
            ));
        }
        let m = c.map;
        if !(within(m.cx, -2.0, 3.0) && within(m.cy, -2.0, 3.0) && within(m.scale, 1e-6, 1.0)) {
            return Err(format!("the box map of cascade `{}`", c.name));
        }
    }
    Ok(())
}

/// Where the committed model is looked for when no path is given:
/// `$FACEMIRROR_ASM`, `assets/asm68.bin` in the working directory, then beside the
/// executable (in the checkout it was built in).
pub fn default_model_paths() -> Vec<PathBuf> {
    asset_paths("FACEMIRROR_ASM", "assets/asm68.bin")
}

/// `$env` if set, then `asset` in the working directory, then beside the executable.
pub(super) fn asset_paths(env: &str, asset: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = std::env::var_os(env) {
        out.push(PathBuf::from(p));
    }
    out.push(PathBuf::from(asset));
    out.extend(crate::data::beside_executable(asset));
    out
}
