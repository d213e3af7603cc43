//! One module per `atx` subcommand.

pub mod bound;
pub mod export;
pub mod figure8;
pub mod learn;
pub mod merge;
pub mod solve;
pub mod sweep;
pub mod transfer;
