//! `trajaird export`: export recorded data to the TrajAir dataset layout. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird export` is not implemented yet")
}
