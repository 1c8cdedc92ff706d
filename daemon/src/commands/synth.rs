//! `trajaird synth`: synthesise a dongle byte stream (capture) from a TrajAir scene. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird synth` is not implemented yet")
}
