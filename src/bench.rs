use crate::data::DataDirs;
#[derive(Debug, Clone, Default, clap::Args)]
pub struct BenchArgs {}
pub fn run(_d: &DataDirs, _a: &BenchArgs) -> anyhow::Result<()> {
    Ok(())
}
