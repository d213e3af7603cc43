//! # action-transfer-experiments
//!
//! The Figure 8 experiment of [`action_transfer`] as files: the
//! library's configuration ([`action_transfer::experiment::config`]) in
//! its shipped files ([`figure8::shipped`]), a resumable, shardable results directory
//! ([`figure8`]: runs, sets, manifest, merge), the report and plots written
//! from it ([`figure8::report`], [`plot`]), and sweeps over a grid of
//! configurations ([`sweep`]). The `atx` command line and the Python
//! package are two front doors over this one crate, so the same
//! configuration gives the same directory, byte for byte, from either.

#![warn(missing_docs)]

pub mod figure8;
pub mod io;
pub mod plot;
pub mod sweep;
