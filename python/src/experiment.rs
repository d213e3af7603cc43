//! The Figure 8 experiment and its sweeps from Python: the same results
//! directories as `atx figure8` and `atx sweep`, written by the same crate
//! ([`action_transfer_experiments`]), so the same configuration gives the
//! same files from either front door.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use action_transfer::experiment::{Shard, Watch};
use action_transfer_experiments::figure8::{Monitor, Start, run_to_end, start};
use action_transfer_experiments::io::one_line;
use action_transfer_experiments::sweep::Request;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::stop::interruptible_with;

/// A bad configuration, key or directory, found before anything ran.
fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(one_line(&e))
}

/// A failure while running.
fn runtime_error(e: anyhow::Error) -> PyErr {
    PyRuntimeError::new_err(one_line(&e))
}

/// What the runner has done, as the calling thread reports it: stops the
/// runner between jobs once Ctrl-C has been pressed (what is stored stays
/// stored, so the same call continues the experiment), and with `progress`
/// counts the auxiliary tasks and runs done and keeps the runner's notes
/// (damaged files recomputed, sweep cells starting) for the progress lines.
pub(crate) struct Watched<'a> {
    stop: &'a AtomicBool,
    progress: bool,
    /// Auxiliary tasks and runs found to do, once the runner has looked.
    pending: Mutex<Option<(usize, usize)>>,
    auxiliary_done: AtomicUsize,
    runs_done: AtomicUsize,
    notes: Mutex<Vec<String>>,
}

impl<'a> Watched<'a> {
    pub(crate) fn new(stop: &'a AtomicBool, progress: bool) -> Self {
        Self {
            stop,
            progress,
            pending: Mutex::new(None),
            auxiliary_done: AtomicUsize::new(0),
            runs_done: AtomicUsize::new(0),
            notes: Mutex::new(Vec::new()),
        }
    }

    /// One progress line: `auxiliary tasks 1/4, primary runs 120/1000
    /// (12%), 30 s elapsed`, or `None` before the runner has looked.
    fn line(&self, elapsed: Duration) -> Option<String> {
        let (auxiliary, runs) = (*self.pending.lock().unwrap_or_else(PoisonError::into_inner))?;
        let mut parts = Vec::new();
        if auxiliary > 0 {
            let done = self.auxiliary_done.load(Ordering::Relaxed);
            parts.push(format!("auxiliary tasks {done}/{auxiliary}"));
        }
        let done = self.runs_done.load(Ordering::Relaxed);
        let share = if runs == 0 {
            100.0
        } else {
            100.0 * done as f64 / runs as f64
        };
        parts.push(format!("primary runs {done}/{runs} ({share:.0}%)"));
        parts.push(format!("{:.0} s elapsed", elapsed.as_secs_f64()));
        Some(parts.join(", "))
    }

    fn take_notes(&self) -> Vec<String> {
        std::mem::take(&mut *self.notes.lock().unwrap_or_else(PoisonError::into_inner))
    }
}

impl Watch for Watched<'_> {
    fn start(&self, auxiliary: usize, runs: usize) {
        *self.pending.lock().unwrap_or_else(PoisonError::into_inner) = Some((auxiliary, runs));
    }

    fn auxiliary_solved(&self, _: usize) {
        self.auxiliary_done.fetch_add(1, Ordering::Relaxed);
    }

    fn run_done(&self, _: f64) {
        self.runs_done.fetch_add(1, Ordering::Relaxed);
    }

    fn cancelled(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl Monitor for Watched<'_> {
    fn watch(&self) -> &dyn Watch {
        self
    }

    fn note(&self, line: &str) {
        if self.progress {
            self.notes
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(line.to_string());
        }
    }

    fn status(&self, line: &str) {
        self.note(line);
    }
}

/// Writes `line` to Python's `sys.stderr` (so that a notebook shows it),
/// prefixed `action_transfer: `; a failed write is ignored, as `atx`'s
/// progress ignores one: progress never stops a run.
fn stderr_line(py: Python<'_>, what: &str, line: &str) {
    let _ = py
        .import("sys")
        .and_then(|sys| sys.getattr("stderr"))
        .and_then(|err| err.call_method1("write", (format!("action_transfer: {what}: {line}\n"),)));
}

/// Runs the experiment `work` on a worker thread, as [`interruptible`]
/// does, with `watched` as its monitor; with progress, a line on
/// `sys.stderr` every
/// [`progress_interval`](action_transfer_experiments::io::progress_interval)
/// seconds (the runner's notes as they
/// come) and a closing line if any was printed. `what` names the run
/// (`figure8`, `sweep`).
pub(crate) fn watched_run<R: Send>(
    py: Python<'_>,
    what: &str,
    watched: &Watched<'_>,
    work: impl FnOnce() -> R + Send,
) -> PyResult<R> {
    let started = Instant::now();
    let interval = Duration::from_secs_f64(action_transfer_experiments::io::progress_interval());
    let mut last = started;
    let mut printed = false;
    let mut tick = |py: Python<'_>| -> PyResult<()> {
        for note in watched.take_notes() {
            stderr_line(py, what, &note);
        }
        if watched.progress && last.elapsed() >= interval {
            last = Instant::now();
            if let Some(line) = watched.line(started.elapsed()) {
                stderr_line(py, what, &line);
                printed = true;
            }
        }
        Ok(())
    };
    let result = interruptible_with(py, watched.stop, &mut tick, work);
    for note in watched.take_notes() {
        stderr_line(py, what, &note);
    }
    if printed && let Some(line) = watched.line(started.elapsed()) {
        stderr_line(py, what, &format!("{line}, done"));
    }
    result
}

pub(crate) fn shard_of(shard: Option<(usize, usize)>) -> PyResult<Option<Shard>> {
    shard
        .map(|(index, count)| {
            Shard::parse(&format!("{index}/{count}")).map_err(|_| {
                PyValueError::new_err(format!(
                    "shard: expected (i, n) with 0 <= i < n, found ({index}, {count})"
                ))
            })
        })
        .transpose()
}

/// Runs (or continues) Figure 8 into `output`; returns the directory's
/// summary.json text when the experiment is complete, else `None`.
#[pyfunction]
#[pyo3(signature = (output, config=None, quick=false, overrides=Vec::new(), continuous=false, continuous_actions=false, shard=None, mountain_car=false, progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn figure8(
    py: Python<'_>,
    output: PathBuf,
    config: Option<PathBuf>,
    quick: bool,
    overrides: Vec<(String, String)>,
    continuous: bool,
    continuous_actions: bool,
    shard: Option<(usize, usize)>,
    mountain_car: bool,
    progress: bool,
) -> PyResult<Option<String>> {
    crate::stop::guarded("figure8", || {
        if [continuous, continuous_actions, mountain_car]
            .iter()
            .filter(|&&f| f)
            .count()
            > 1
        {
            return Err(PyValueError::new_err(
                "continuous_actions: give at most one of continuous (states), continuous_actions and mountain_car",
            ));
        }
        let shard = shard_of(shard)?;
        let request = Start {
            config,
            output: Some(output),
            continuous_states: continuous,
            continuous_actions,
            mountain_car,
            quick,
            set: overrides,
        };
        let (experiment, _) = start(&request, shard).map_err(value_error)?;
        let stop = AtomicBool::new(false);
        let watched = Watched::new(&stop, progress);
        let complete = watched_run(py, "figure8", &watched, || {
            run_to_end(&experiment, shard, &watched)
        })?;
        if !complete.map_err(runtime_error)? {
            return Ok(None);
        }
        let text = std::fs::read_to_string(experiment.store.path("summary.json"))
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read summary.json: {e}")))?;
        Ok(Some(text))
    })
}

/// Runs (or continues) a sweep into `output`; returns its summary.json text
/// when every cell is complete, else `None`.
#[pyfunction]
#[pyo3(signature = (output, config=None, grid=Vec::new(), overrides=Vec::new(), quick=false, shard=None, progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    py: Python<'_>,
    output: PathBuf,
    config: Option<PathBuf>,
    grid: Vec<String>,
    overrides: Vec<(String, String)>,
    quick: bool,
    shard: Option<(usize, usize)>,
    progress: bool,
) -> PyResult<Option<String>> {
    crate::stop::guarded("sweep", || {
        let shard = shard_of(shard)?;
        let request = Request {
            config,
            grid,
            set: overrides,
            quick,
        };
        let stop = AtomicBool::new(false);
        let watched = Watched::new(&stop, progress);
        let outcome = watched_run(py, "sweep", &watched, || {
            action_transfer_experiments::sweep::run(&request, &output, shard, &watched)
        })?;
        let outcome = outcome.map_err(value_error)?;
        Ok(outcome
            .summary
            .map(|s| serde_json::to_string_pretty(&s).expect("JSON") + "\n"))
    })
}
