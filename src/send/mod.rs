//! The tracked face sent to other programs as OSC over UDP: the VMC protocol (VSeeFace,
//! VNyan, Warudo, ...), FaceOSC's messages, or facemirror's own.
//!
//! The tracker hands each result to an [`OscSender`] through a latest-value slot; the
//! sender's own thread resolves the target, encodes one OSC bundle per frame (with the
//! `rosc` crate) and sends it. A slow or failing network therefore never holds the
//! tracker up, and what is not sent in time is replaced by the newer frame.

mod blendshapes;
mod faceosc;
mod options;
mod sender;
mod vmc;

use std::time::{Duration, Instant};

pub use blendshapes::{Blendshape, BlendshapeSet, BlendshapeTable, Drive, Side, ARKIT, VRM};
pub use faceosc::{
    address_part, faceosc_messages, faceosc_scale, native_messages, CANDIDE_PER_OBJECT_UNIT,
    GESTURES,
};
pub use options::SendOptions;
pub use sender::{OscSender, SendError, SendProblem, SendStats, SendTarget, Senders};
pub use vmc::{neck_and_head, unity_position, unity_rotation, METRES_PER_UNIT, NECK_SHARE};

use rosc::{OscBundle, OscPacket, OscTime};

use crate::candide::{CandideModel, Params};
use crate::track::{Gaze, TrackResult};

/// The VMC protocol's default port (the marionette listens there).
pub const VMC_PORT: u16 = 39539;
/// FaceOSC's default port.
pub const FACEOSC_PORT: u16 = 8338;

/// One tracked frame as the senders see it.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceFrame {
    /// Seconds since the stream's start.
    pub timestamp: f64,
    /// A face is tracked in this frame (when lost, `params` ease to neutral).
    pub tracked: bool,
    /// The SUs hold the person's calibrated shape.
    pub calibrated: bool,
    pub params: Params,
    /// The 68 points in the frame's pixels (empty before the first face).
    pub points: Vec<[f64; 2]>,
    /// The frame's width and height in pixels.
    pub image_size: (u32, u32),
    /// Where the eyes look (`None`: no iris measured on this frame).
    pub gaze: Option<Gaze>,
}

impl FaceFrame {
    pub fn new(result: &TrackResult, calibrated: bool, image_size: (u32, u32)) -> Self {
        FaceFrame {
            timestamp: result.timestamp,
            tracked: result.success,
            calibrated,
            params: result.params.clone(),
            points: result.points.clone(),
            image_size,
            gaze: result.gaze,
        }
    }
}

/// Which messages a sender makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OscFormat {
    /// The VMC protocol with these blendshape names.
    Vmc(BlendshapeSet),
    /// FaceOSC's messages.
    FaceOsc,
    /// facemirror's own `/facemirror/...` messages.
    Native,
}

impl OscFormat {
    /// The format's name as users know it.
    pub fn name(self) -> &'static str {
        match self {
            OscFormat::Vmc(_) => "VMC",
            OscFormat::FaceOsc => "FaceOSC",
            OscFormat::Native => "OSC",
        }
    }
}

/// Turns frames into OSC bundles of one format, resolved against one model.
#[derive(Debug, Clone)]
pub enum OscEncoder {
    Vmc(BlendshapeTable),
    FaceOsc,
    Native { au: Vec<String>, su: Vec<String> },
}

impl OscEncoder {
    pub fn new(format: OscFormat, model: &CandideModel) -> Self {
        let names = |units: &[crate::candide::Unit], kind: &str| -> Vec<String> {
            units
                .iter()
                .map(|u| format!("/facemirror/{kind}/{}", address_part(&u.name)))
                .collect()
        };
        match format {
            OscFormat::Vmc(set) => {
                let au: Vec<String> = model.aus.iter().map(|u| u.name.clone()).collect();
                OscEncoder::Vmc(BlendshapeTable::new(set, &au))
            }
            OscFormat::FaceOsc => OscEncoder::FaceOsc,
            OscFormat::Native => OscEncoder::Native {
                au: names(&model.aus, "au"),
                su: names(&model.sus, "su"),
            },
        }
    }

    /// The frame's messages in one bundle, to be applied at once ("immediately").
    pub fn bundle(&self, frame: &FaceFrame) -> OscPacket {
        let content = match self {
            OscEncoder::Vmc(table) => vmc::messages(frame, table),
            OscEncoder::FaceOsc => faceosc_messages(frame),
            OscEncoder::Native { au, su } => native_messages(frame, au, su),
        };
        OscPacket::Bundle(OscBundle {
            // OSC's time tag 1: "immediately".
            timetag: OscTime {
                seconds: 0,
                fractional: 1,
            },
            content,
        })
    }
}

/// Holds a file's frames to its own pace: frame `t` is due `t − t₀` seconds after the
/// first, so a receiver sees the video's rate, not the tracker's.
#[derive(Debug, Default)]
pub struct FramePacer {
    start: Option<(Instant, f64)>,
}

impl FramePacer {
    /// How long to wait before the frame at `timestamp` is due (zero when late).
    pub fn wait_for(&mut self, timestamp: f64) -> Duration {
        let (start, t0) = *self.start.get_or_insert((Instant::now(), timestamp));
        let due = start + Duration::from_secs_f64((timestamp - t0).max(0.0));
        due.saturating_duration_since(Instant::now())
    }
}
