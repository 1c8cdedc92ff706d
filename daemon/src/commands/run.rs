//! `trajaird run`: run the appliance: record, predict, serve. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird run` is not implemented yet")
}
