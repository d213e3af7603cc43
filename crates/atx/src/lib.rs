//! The `atx` command-line tool as a library: its commands, the Figure 8
//! runner and results directory, output writing, and pictures. The binary
//! (`main.rs`) only parses arguments and reports errors; the fuzz harness
//! (`fuzz/`) drives the readers here directly.

pub mod commands;
pub mod figure8;
pub mod io;
pub mod limits;
pub mod overrides;
pub mod plot;
pub mod progress;
pub mod render;
pub mod sweep;
pub mod threads;
