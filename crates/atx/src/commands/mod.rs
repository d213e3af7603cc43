//! One module per `atx` subcommand.

pub mod bound;
pub mod export;
pub mod solve;
