//! The Figure 8 experiment and its sweeps from Python: the same results
//! directories as `atx figure8` and `atx sweep`, written by the same crate
//! ([`action_transfer_experiments`]), so the same configuration gives the
//! same files from either front door.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use action_transfer::experiment::{Shard, Watch};
use action_transfer_experiments::figure8::{Monitor, Start, run_to_end, start};
use action_transfer_experiments::io::one_line;
use action_transfer_experiments::sweep::Request;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::stop::interruptible;

/// A bad configuration, key or directory, found before anything ran.
fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(one_line(&e))
}

/// A failure while running.
fn runtime_error(e: anyhow::Error) -> PyErr {
    PyRuntimeError::new_err(one_line(&e))
}

/// Stops the runner between jobs once Ctrl-C has been pressed; what is
/// stored stays stored, so the same call continues the experiment.
pub(crate) struct Stop<'a>(pub(crate) &'a AtomicBool);

impl Watch for Stop<'_> {
    fn cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl Monitor for Stop<'_> {
    fn watch(&self) -> &dyn Watch {
        self
    }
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
#[pyo3(signature = (output, config=None, quick=false, overrides=Vec::new(), continuous=false, continuous_actions=false, shard=None, mountain_car=false))]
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
) -> PyResult<Option<String>> {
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
    let complete = interruptible(py, &stop, || run_to_end(&experiment, shard, &Stop(&stop)))?;
    if !complete.map_err(runtime_error)? {
        return Ok(None);
    }
    let text = std::fs::read_to_string(experiment.store.path("summary.json"))
        .map_err(|e| PyRuntimeError::new_err(format!("cannot read summary.json: {e}")))?;
    Ok(Some(text))
}

/// Runs (or continues) a sweep into `output`; returns its summary.json text
/// when every cell is complete, else `None`.
#[pyfunction]
#[pyo3(signature = (output, config=None, grid=Vec::new(), overrides=Vec::new(), quick=false, shard=None))]
pub fn sweep(
    py: Python<'_>,
    output: PathBuf,
    config: Option<PathBuf>,
    grid: Vec<String>,
    overrides: Vec<(String, String)>,
    quick: bool,
    shard: Option<(usize, usize)>,
) -> PyResult<Option<String>> {
    let shard = shard_of(shard)?;
    let request = Request {
        config,
        grid,
        set: overrides,
        quick,
    };
    let stop = AtomicBool::new(false);
    let outcome = interruptible(py, &stop, || {
        action_transfer_experiments::sweep::run(&request, &output, shard, &Stop(&stop))
    })?;
    let outcome = outcome.map_err(value_error)?;
    Ok(outcome
        .summary
        .map(|s| serde_json::to_string_pretty(&s).expect("JSON") + "\n"))
}
