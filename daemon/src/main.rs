//! trajaird: the trajair-edge appliance daemon and its tools.
//!
//! Each subcommand lives in its own module under `commands/`; `anyhow` is used only here at
//! the binary's edge, the library crates return typed errors.
use clap::{Parser, Subcommand};

mod commands;

#[derive(Parser)]
#[command(name = "trajaird", version, about = "trajair-edge: ADS-B recorder and TrajAirNet predictor")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Decode a capture (Beast, AVR, UAT text, GDL 90) to one JSON object per message.
    Decode(commands::decode::Args),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Decode(args) => commands::decode::run(args),
    }
}
