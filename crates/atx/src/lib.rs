//! The `atx` command line as a library: argument parsing, progress display
//! and printing over [`action_transfer`] and
//! [`action_transfer_experiments`]. The binary (`main.rs`) only dispatches
//! and reports errors.

pub mod commands;
pub(crate) mod estimate;
pub mod io;
pub(crate) mod progress;
pub(crate) mod render;
pub(crate) mod threads;
