//! Output paths, standard output and error text of the command line.
//!
//! Every file `atx` writes goes through
//! [`write_atomic`](action_transfer_experiments::io::write_atomic) (or [`write_output`]
//! for a `-o` that may be `-`; `-` means standard output), with the rules of
//! [`action_transfer_experiments::io`].

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

pub use action_transfer_experiments::io::{ClosedPipe, one_line, write_stdout};
pub(crate) use action_transfer_experiments::io::{
    Created, TaskOptions as TaskFile, check_output, curve_csv, is_stdout, json_text, read_input_text,
    resolve_target, write_output,
};
use anyhow::{Result, bail};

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

/// Bounds on exact solving (value iteration and policy evaluation), for
/// the commands that solve: `solve`, `bound`, `transfer`.
#[derive(Debug, Clone, clap::Args)]
pub struct SolveLimits {
    /// Most sweeps of any one value iteration (at most the default,
    /// 1000000); one that needs more is an error.
    #[arg(long, value_name = "N")]
    pub max_sweeps: Option<usize>,
    /// Most seconds of solving and learning the tasks in the whole command
    /// (value iteration, and with `--solver q-learning` the auxiliary
    /// learning); when they run out the command stops with an error
    /// (nothing is written).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub time_limit: Option<f64>,
}

impl SolveLimits {
    /// Runs `work` within these limits, with a progress line every few
    /// seconds of a long solve (not with `-q`).
    pub(crate) fn within<R>(&self, work: impl FnOnce() -> Result<R>) -> Result<R> {
        use action_transfer::experiment::limits::MAX_SOLVE_SECONDS;
        use action_transfer::solve::SolveOptions;
        use action_transfer::solve::budget::{self, Budget};
        let default_sweeps = SolveOptions::default().max_sweeps;
        if let Some(n) = self.max_sweeps
            && (n == 0 || n > default_sweeps)
        {
            bail!("--max-sweeps is {n}; give 1 to {default_sweeps}");
        }
        let time = match self.time_limit {
            Some(t) if !(t > 0.0 && t <= MAX_SOLVE_SECONDS) => {
                bail!("--time-limit is {t}; give seconds above 0 and at most {MAX_SOLVE_SECONDS}")
            }
            Some(t) => Some(std::time::Duration::from_secs_f64(t)),
            None => None,
        };
        let started = std::time::Instant::now();
        let last = std::sync::Mutex::new(started);
        let interval = std::time::Duration::from_secs_f64(crate::progress::interval());
        let report: budget::SweepReport = std::sync::Arc::new(move |sweeps, residual| {
            let mut last = last.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            if !quiet() && last.elapsed() >= interval {
                *last = std::time::Instant::now();
                stderr_line(&format!(
                    "atx: value iteration: sweep {sweeps}, residual {residual:.3e}, {:.0} s elapsed",
                    started.elapsed().as_secs_f64()
                ));
            }
        });
        let limits = Budget {
            max_sweeps: self.max_sweeps,
            time,
            stop: None,
            report: Some(report),
        };
        budget::within(&limits, work)?
    }
}

/// Reads a map file or a JSON MDP file; errors name the file.
pub(crate) fn load_problem(path: &Path, options: &TaskOptions) -> Result<action_transfer::problem::Problem> {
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
pub(crate) fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// A status line on standard output (`wrote ...`, `cell 2/4: ...`), unless
/// `-q`. Status is not the output a command was asked for, so a failed
/// write (a closed pipe, a full disk) is ignored: the command goes on and
/// writes its results. This never returns an error; the `Result` lets call
/// sites treat it like the writes of requested output ([`write_stdout`]).
pub(crate) fn status(line: &str) -> Result<()> {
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
pub(crate) fn task_label(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}
