use crate::data::DataDirs;
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ViewArgs {}
pub fn run_viewer(_d: &DataDirs, _a: &ViewArgs) -> anyhow::Result<()> {
    Ok(())
}
