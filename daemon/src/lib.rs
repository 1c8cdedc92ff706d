//! trajaird: the trajair-edge appliance daemon and its tools, as a library behind a thin
//! binary (`main.rs` only parses arguments).
//!
//! Data flows one way: bytes -> frames -> messages -> tracks -> scenes -> predictions ->
//! store and serve. The modules are layers, each importing only those below it (checked by
//! `tests/layers.rs`):
//!
//! | layer | modules |
//! |---|---|
//! | data | `records`, `stream`, `input_format`, `site`, `config`, `schedule`, `live`, `telemetry`, `trajair_data`, `alerts` |
//! | mechanisms | `listener`, `synth` |
//! | services | `store`, `serial`, `ingest`, `metar`, `predict`, `http`, `beast_out` |
//! | wiring | `daemon` ([`daemon::run`]) |
//! | commands | `commands` (one module per subcommand) |
//!
//! Errors are typed enums below the commands; `anyhow` only in `commands` and `daemon`.
// data
pub mod alerts;
pub mod config;
pub mod input_format;
pub mod live;
pub mod records;
pub mod schedule;
pub mod site;
pub mod stream;
pub mod telemetry;
pub mod trajair_data;
// mechanisms
pub mod listener;
pub mod synth;
// services
pub mod beast_out;
pub mod http;
pub mod ingest;
pub mod metar;
pub mod predict;
pub mod serial;
pub mod store;
// wiring
pub mod daemon;
// commands
pub mod commands;

pub use daemon::{run, Settings};
