//! Which senders a command starts: the targets and formats a user asked for.

use super::{OscEncoder, OscFormat, OscSender, SendError, SendTarget, Senders, VMC_PORT};
use crate::candide::CandideModel;

/// The VMC and OSC targets, each with its format; `None`: not asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SendOptions {
    pub vmc: Option<SendTarget>,
    /// [`OscFormat::Vmc`] with the blendshape names to send.
    pub vmc_format: OscFormat,
    pub osc: Option<SendTarget>,
    /// [`OscFormat::FaceOsc`] or [`OscFormat::Native`].
    pub osc_format: OscFormat,
}

impl SendOptions {
    /// Starts a sender for each target given.
    pub fn start(&self, model: &CandideModel) -> Result<Senders, SendError> {
        self.start_senders(model, false)
    }

    /// The window's senders: VMC always (to the default target and off unless a VMC
    /// target is given, so the panel can switch it on), OSC where a target is given.
    pub fn start_for_window(&self, model: &CandideModel) -> Result<Senders, SendError> {
        self.start_senders(model, true)
    }

    fn start_senders(&self, model: &CandideModel, vmc_always: bool) -> Result<Senders, SendError> {
        let default_vmc = SendTarget {
            host: "127.0.0.1".into(),
            port: VMC_PORT,
        };
        let vmc = match &self.vmc {
            Some(t) => Some((t.clone(), true)),
            None => vmc_always.then_some((default_vmc, false)),
        };
        let osc = self.osc.clone().map(|t| (t, true));
        let mut senders = Vec::new();
        for (target, format) in [(vmc, self.vmc_format), (osc, self.osc_format)] {
            if let Some((t, enabled)) = target {
                let encoder = OscEncoder::new(format, model);
                senders.push(OscSender::start(format, encoder, t, enabled)?);
            }
        }
        Ok(Senders::new(senders))
    }
}
