//! `trajaird eval`: evaluate an int8 model on TrajAir scene files with the paper's protocol. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird eval` is not implemented yet")
}
