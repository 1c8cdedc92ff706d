//! `trajaird decode`: a capture file to JSON lines (under construction).
#[derive(clap::Args)]
pub struct Args {
    /// Input format.
    #[arg(long)]
    pub format: String,
    /// Capture file, `-` for stdin.
    pub file: std::path::PathBuf,
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("decode is not implemented yet")
}
