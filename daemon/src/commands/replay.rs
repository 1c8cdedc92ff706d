//! `trajaird replay`: write a capture to a serial device or pseudo-terminal at its own timing. (under construction).
#[derive(clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`trajaird replay` is not implemented yet")
}
