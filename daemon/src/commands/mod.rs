//! One module per `trajaird` subcommand.
pub mod decode;
