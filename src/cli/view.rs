//! `facemirror view`: the viewer's arguments, turned into [`ViewOptions`].

use std::path::PathBuf;

use facemirror::app::ViewOptions;

use super::{LookArgs, ParamArgs};

/// Options of the viewer.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub params: ParamArgs,
    #[command(flatten)]
    pub look: LookArgs,
    /// Play the AU demo even when parameters are given.
    #[arg(long)]
    pub demo: bool,
    /// Quit after drawing N frames (for tests and demos).
    #[arg(long, value_name = "N")]
    pub exit_after: Option<u64>,
    /// Save a screenshot of the window to FILE when quitting.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot_on_exit: Option<PathBuf>,
}

impl ViewArgs {
    pub fn options(&self) -> ViewOptions {
        ViewOptions {
            params: self.params.spec(),
            look: self.look.look(),
            demo: self.demo,
            exit_after: self.exit_after,
            screenshot_on_exit: self.screenshot_on_exit.clone(),
        }
    }
}
