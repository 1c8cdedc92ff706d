//! One module per `trajaird` subcommand.
pub mod decode;
pub mod eval;
pub mod metar;
pub mod export;
pub mod synth;
pub mod replay;
pub mod run;
pub mod site;
pub mod query;
pub mod alerts_eval;
pub mod archive;
