//! Output paths, standard output and error text of the command line.
//!
//! Every file `atx` writes goes through [`write_atomic`] (or [`write_output`]
//! for a `-o` that may be `-`; `-` means standard output), with the rules of
//! [`action_transfer_experiments::io`].

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

pub use action_transfer_experiments::io::{
    ClosedPipe, Created, TaskOptions as TaskFile, check_output, curve_csv, is_stdout, json_text, one_line,
    parse_problem, read_input_text, resolve_target, write_atomic, write_output, write_stdout,
};
use anyhow::Result;

/// Options shared by every command that reads a task.
#[derive(Debug, Clone, clap::Args)]
pub struct TaskOptions {
    /// Accept maps with empty cells that cannot reach the goal.
    #[arg(long)]
    pub allow_unreachable: bool,
    /// Discount factor for map files (JSON MDPs carry their own).
    #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
    pub gamma: f64,
}

/// Reads a map file or a JSON MDP file; errors name the file.
pub fn load_problem(path: &Path, options: &TaskOptions) -> Result<action_transfer::problem::Problem> {
    action_transfer_experiments::io::load_problem(
        path,
        &TaskFile {
            allow_unreachable: options.allow_unreachable,
            gamma: options.gamma,
        },
    )
}

/// `print!` that returns an error instead of panicking.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::io::write_stdout(format!($($arg)*).as_bytes())
    };
}

/// `println!` that returns an error instead of panicking.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::io::write_stdout(b"\n")
    };
    ($($arg:tt)*) => {
        $crate::io::write_stdout((format!($($arg)*) + "\n").as_bytes())
    };
}

static QUIET: AtomicBool = AtomicBool::new(false);

/// `-q`: no progress, and no status lines (`wrote ...`) on standard output.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether `-q` was given.
pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// A status line on standard output (`wrote ...`, `cell 2/4: ...`), unless
/// `-q`. Status is not the output a command was asked for, so a failed
/// write (a closed pipe, a full disk) is ignored: the command goes on and
/// writes its results. This never returns an error; the `Result` lets call
/// sites treat it like the writes of requested output ([`write_stdout`]).
pub fn status(line: &str) -> Result<()> {
    if !quiet() {
        let mut out = std::io::stdout().lock();
        let _ = out
            .write_all(format!("{line}\n").as_bytes())
            .and_then(|()| out.flush());
    }
    Ok(())
}

/// A line on standard error (progress, notes, the final error). A failed
/// write (a closed pipe or terminal, a full disk) is ignored: a run whose
/// log has gone goes on and still writes its results.
pub fn stderr_line(line: &str) {
    let _ = std::io::stderr().lock().write_all(format!("{line}\n").as_bytes());
}

/// The stream label of an auxiliary task: its file stem, so that results do
/// not depend on how the path is spelled.
pub fn task_label(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}
