//! `trajaird metar`: parse one METAR report and print its wind in the runway frame as JSON. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird metar` is not implemented yet")
}
