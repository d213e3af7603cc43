//! The `atx` command line as a library: argument parsing, progress display
//! and printing over [`action_transfer`] and
//! [`action_transfer_experiments`]. The binary (`main.rs`) only dispatches
//! and reports errors.

pub mod commands;
pub mod estimate;
pub mod io;
pub mod progress;
pub mod render;
pub mod threads;
