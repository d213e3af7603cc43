//! One module per `atx` subcommand.

pub mod bound;
pub mod export;
pub mod learn;
pub mod solve;
pub mod transfer;
