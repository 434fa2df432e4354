//! Model parameters (pose, AU and SU weights) and their JSON form.
//!
//! The params JSON object, written by `fit` and `track --json` and read by
//! `render --params`, is
//!
//! ```json
//! {
//!   "pose": { "rotation": [0.0, 0.2, 0.0], "translation": [0.0, 0.0, 0.0], "scale": 1.0 },
//!   "au": { "Jaw drop": 0.7, "Outer brow raiser": 0.5 },
//!   "su": { "Head height": 0.1 }
//! }
//! ```
//!
//! Rotation is `[rx, ry, rz]` in radians (pitch, yaw, roll; see [`rotation_matrix`]).
//! Units are keyed by their `.wfm` names; a unit left out is 0, an unknown name is an
//! error, and other keys (image path, residual, ...) are ignored when reading.
//!
//! [`rotation_matrix`]: super::rotation_matrix

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};
use serde_json::{json, Map, Value};

use super::{deform::rotation_matrix, CandideModel};

/// Global motion: `p' = R(rotation) · scale · p + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// `[rx, ry, rz]` in radians.
    pub rotation: Vec3,
    pub translation: Vec3,
    pub scale: f32,
}

impl Default for Pose {
    fn default() -> Self {
        Pose {
            rotation: Vec3::ZERO,
            translation: Vec3::ZERO,
            scale: 1.0,
        }
    }
}

impl Pose {
    /// The 4×4 matrix of this motion.
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_translation(self.translation)
            * Mat4::from_mat3(rotation_matrix(self.rotation))
            * Mat4::from_scale(Vec3::splat(self.scale))
    }

    /// The rotation alone (used by the 3-D view, which frames the head itself).
    pub fn rotation_only(&self) -> Pose {
        Pose {
            rotation: self.rotation,
            ..Pose::default()
        }
    }
}

/// Pose plus one weight per animation unit and per shape unit, in `.wfm` order.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub pose: Pose,
    pub au: Vec<f32>,
    pub su: Vec<f32>,
}

/// Why parameters could not be read or set.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: not valid JSON")]
    Json {
        path: PathBuf,
        line: usize,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("unknown {kind} `{name}`; the model's {kind}s are: {known}")]
    UnknownUnit {
        kind: &'static str,
        name: String,
        known: String,
    },
    #[error("`{text}`: expected NAME=VALUE with a finite number, e.g. \"Jaw drop=0.7\"")]
    Assignment { text: String },
}

/// Which set of units a name refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnitKind {
    Au,
    Su,
}

impl UnitKind {
    fn label(self) -> &'static str {
        match self {
            UnitKind::Au => "AU",
            UnitKind::Su => "SU",
        }
    }
}

impl Params {
    /// Sets one unit's weight by its `.wfm` name.
    pub fn set(
        &mut self,
        model: &CandideModel,
        kind: UnitKind,
        name: &str,
        value: f32,
    ) -> Result<(), ParamsError> {
        let (index, units) = match kind {
            UnitKind::Au => (model.au_index(name), &model.aus),
            UnitKind::Su => (model.su_index(name), &model.sus),
        };
        let Some(i) = index else {
            return Err(ParamsError::UnknownUnit {
                kind: kind.label(),
                name: name.to_string(),
                known: units
                    .iter()
                    .map(|u| u.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        match kind {
            UnitKind::Au => self.au[i] = value,
            UnitKind::Su => self.su[i] = value,
        }
        Ok(())
    }

    /// Applies a command-line assignment such as `Jaw drop=0.7`.
    pub fn assign(
        &mut self,
        model: &CandideModel,
        kind: UnitKind,
        text: &str,
    ) -> Result<(), ParamsError> {
        let bad = || ParamsError::Assignment {
            text: text.to_string(),
        };
        let (name, value) = text.rsplit_once('=').ok_or_else(bad)?;
        let value: f32 = value.trim().parse().map_err(|_| bad())?;
        if !value.is_finite() {
            return Err(bad());
        }
        self.set(model, kind, name.trim(), value)
    }

    /// The params JSON object (see the module docs).
    pub fn to_json(&self, model: &CandideModel) -> Value {
        let named = |units: &[super::Unit], w: &[f32]| -> Map<String, Value> {
            units
                .iter()
                .zip(w)
                .map(|(u, &v)| (u.name.clone(), json!(v)))
                .collect()
        };
        let p = &self.pose;
        json!({
            "pose": {
                "rotation": [p.rotation.x, p.rotation.y, p.rotation.z],
                "translation": [p.translation.x, p.translation.y, p.translation.z],
                "scale": p.scale,
            },
            "au": named(&model.aus, &self.au),
            "su": named(&model.sus, &self.su),
        })
    }

    /// Reads a params object; `path` names the source in errors.
    pub fn from_json(
        model: &CandideModel,
        value: &Value,
        path: &Path,
    ) -> Result<Params, ParamsError> {
        let format = |message: String| ParamsError::Format {
            path: path.to_path_buf(),
            message,
        };
        let obj = value
            .as_object()
            .ok_or_else(|| format("expected a JSON object with `pose`, `au` and `su`".into()))?;
        let mut params = model.neutral_params();
        if let Some(pose) = obj.get("pose") {
            let pose = pose
                .as_object()
                .ok_or_else(|| format("`pose` must be an object".into()))?;
            let vec3 = |key: &str, default: Vec3| -> Result<Vec3, ParamsError> {
                match pose.get(key) {
                    None => Ok(default),
                    Some(v) => {
                        let a: Vec<f32> = v
                            .as_array()
                            .map(|a| {
                                a.iter()
                                    .filter_map(|x| x.as_f64())
                                    .map(|x| x as f32)
                                    .collect()
                            })
                            .unwrap_or_default();
                        if a.len() != 3 || a.iter().any(|x| !x.is_finite()) {
                            return Err(format(format!(
                                "`pose.{key}` must be an array of 3 numbers"
                            )));
                        }
                        Ok(Vec3::new(a[0], a[1], a[2]))
                    }
                }
            };
            params.pose.rotation = vec3("rotation", Vec3::ZERO)?;
            params.pose.translation = vec3("translation", Vec3::ZERO)?;
            if let Some(s) = pose.get("scale") {
                params.pose.scale = s
                    .as_f64()
                    .map(|s| s as f32)
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .ok_or_else(|| format("`pose.scale` must be a positive number".into()))?;
            }
        }
        for (key, kind) in [("au", UnitKind::Au), ("su", UnitKind::Su)] {
            let Some(units) = obj.get(key) else { continue };
            let units = units
                .as_object()
                .ok_or_else(|| format(format!("`{key}` must be an object of name: weight")))?;
            for (name, v) in units {
                let w = v
                    .as_f64()
                    .map(|w| w as f32)
                    .filter(|w| w.is_finite())
                    .ok_or_else(|| format(format!("`{key}.{name}` must be a number")))?;
                params
                    .set(model, kind, name, w)
                    .map_err(|e| format(e.to_string()))?;
            }
        }
        Ok(params)
    }

    /// Reads the first params object of a JSON or JSON-lines file.
    pub fn load_json(model: &CandideModel, path: &Path) -> Result<Params, ParamsError> {
        let text =
            crate::fileio::read_text(path, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
                ParamsError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        let mut stream = serde_json::Deserializer::from_str(&text).into_iter::<Value>();
        match stream.next() {
            Some(Ok(v)) => Params::from_json(model, &v, path),
            Some(Err(e)) => Err(ParamsError::Json {
                path: path.to_path_buf(),
                line: e.line(),
                source: e,
            }),
            None => Err(ParamsError::Format {
                path: path.to_path_buf(),
                message: "the file holds no JSON object".into(),
            }),
        }
    }
}

/// Parameters as a user names them: a params file (or neutral), then single units set
/// over it by name, e.g. `Jaw drop=0.7`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamSpec {
    /// A params JSON file (the first object of a JSON-lines file).
    pub file: Option<PathBuf>,
    /// `NAME=VALUE` for AUs, applied in order.
    pub au: Vec<String>,
    /// `NAME=VALUE` for SUs, applied in order.
    pub su: Vec<String>,
}

impl ParamSpec {
    /// Nothing given: the neutral face.
    pub fn is_empty(&self) -> bool {
        self.file.is_none() && self.au.is_empty() && self.su.is_empty()
    }

    /// The parameters named, read now (a file is read again on each call).
    pub fn resolve(&self, model: &CandideModel) -> Result<Params, ParamsError> {
        let mut p = match &self.file {
            Some(path) => Params::load_json(model, path)?,
            None => model.neutral_params(),
        };
        for a in &self.au {
            p.assign(model, UnitKind::Au, a)?;
        }
        for s in &self.su {
            p.assign(model, UnitKind::Su, s)?;
        }
        Ok(p)
    }
}
