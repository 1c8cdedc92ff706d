//! trajaird: parses the command line and runs the subcommand (the library does the work).
use clap::{Parser, Subcommand};
use trajaird::commands;

#[derive(Parser)]
#[command(name = "trajaird", version, about = "trajair-edge: ADS-B recorder and TrajAirNet predictor")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once at start-up: the size of the largest variant (run's flags) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Decode a capture (Beast, AVR, UAT text, GDL 90) to one JSON object per message.
    Decode(commands::decode::Args),
    /// Evaluate an int8 model on TrajAir scene files with the paper's protocol.
    Eval(commands::eval::Args),
    /// Parse one METAR report and print its wind in the runway frame as JSON.
    Metar(commands::metar::Args),
    /// Export recorded data to the TrajAir dataset layout.
    Export(commands::export::Args),
    /// Synthesise a dongle byte stream (capture) from a TrajAir scene.
    Synth(commands::synth::Args),
    /// Write a capture to a serial device or pseudo-terminal at its own timing.
    Replay(commands::replay::Args),
    /// Run the appliance: record, predict, serve.
    Run(commands::run::Args),
    /// Print the site as the daemon sees it (frame, runways, filters), or why it is refused.
    Site(commands::site::Args),
    /// Stream a table's recorded rows in a time range (JSON lines or CSV).
    Query(commands::query::Args),
    /// Score predicted conflict advisories against TrajAir scene files (issue 15).
    AlertsEval(commands::alerts_eval::Args),
    /// Write one UTC day of the database as Parquet files (DIR/<table>/site=<SITE>/date=<D>/).
    Archive(commands::archive::Args),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")))
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Decode(args) => commands::decode::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Metar(args) => commands::metar::run(args),
        Command::Export(args) => commands::export::run(args),
        Command::Synth(args) => commands::synth::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::Run(args) => commands::run::run(args),
        Command::Site(args) => commands::site::run(args),
        Command::Query(args) => commands::query::run(args),
        Command::AlertsEval(args) => commands::alerts_eval::run(args),
        Command::Archive(args) => commands::archive::run(args),
    }
}
