//! Python bindings of `action-transfer`: the compiled core (`action_transfer._core`)
//! of the `action_transfer` Python package.
//!
//! The core is thin: the grid worlds ([`world::World`]), action spaces and
//! sets ([`sets`]), and the two entry points `transfer` and `learn` ([`api`]),
//! which run the library's own learner either on a built-in task (no Python
//! call inside the run) or on any Python environment stepped through a
//! callback ([`foreign`]). Gymnasium wrappers, argument checking and numpy
//! conversion live in the Python package.
//!
//! Long runs stop cleanly on Ctrl-C ([`stop`]): `KeyboardInterrupt` is raised
//! once the work in flight has wound down.

#![warn(missing_docs)]

pub mod agent;
pub mod api;
pub mod environments;
pub mod experiment;
pub mod foreign;
pub mod sets;
pub mod solution;
pub mod stop;
pub mod world;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use action_transfer::error::{EnvError, ParamError, RunError};

/// A library error as a Python exception: bad parameters are `ValueError`
/// (the message names the parameter), anything else `RuntimeError`, each
/// with the library's one-line message.
pub(crate) fn run_error(e: RunError) -> PyErr {
    match e {
        RunError::Param(p) => param_error(p),
        RunError::Env(e) => env_error(e),
    }
}

/// `ValueError` whose message starts with the argument's name
/// (`epsilon: must be in [0, 1], found 2`).
pub(crate) fn param_error(e: ParamError) -> PyErr {
    PyValueError::new_err(e.keyed())
}

/// `RuntimeError` with the library's message (`ValueError` for a bad start).
pub(crate) fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::BadStart(_) | EnvError::NoResetTo => PyValueError::new_err(e.to_string()),
        EnvError::Failed(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The compiled core of `action_transfer`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<world::World>()?;
    m.add_class::<sets::ActionSpace>()?;
    m.add_class::<sets::ActionSet>()?;
    // A class with `__eq__` gets all six comparison slots, and the four
    // orderings would show in `help()` although they raise `TypeError`:
    // sets and spaces have no order. Without them, `<` still raises.
    for class in ["ActionSpace", "ActionSet"] {
        let class = m.getattr(class)?;
        for name in ["__lt__", "__le__", "__gt__", "__ge__"] {
            class.delattr(name)?;
        }
    }
    m.add_class::<solution::Values>()?;
    m.add_class::<solution::Solution>()?;
    m.add_function(wrap_pyfunction!(api::solve_builtin, m)?)?;
    m.add_function(wrap_pyfunction!(api::solve_callback, m)?)?;
    m.add_function(wrap_pyfunction!(api::learn_builtin, m)?)?;
    m.add_function(wrap_pyfunction!(api::learn_callback, m)?)?;
    m.add_function(wrap_pyfunction!(sets::values_set, m)?)?;
    m.add_function(wrap_pyfunction!(sets::rtp_union, m)?)?;
    m.add_function(wrap_pyfunction!(sets::tie_tolerance, m)?)?;
    m.add_function(wrap_pyfunction!(world::shipped_map, m)?)?;
    m.add_function(wrap_pyfunction!(world::read_task_file, m)?)?;
    m.add_function(wrap_pyfunction!(solution::read_solution_file, m)?)?;
    m.add_function(wrap_pyfunction!(solution::write_solution_file, m)?)?;
    m.add_function(wrap_pyfunction!(solution::write_curve_csv, m)?)?;
    m.add_function(wrap_pyfunction!(experiment::figure8, m)?)?;
    m.add_function(wrap_pyfunction!(experiment::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(environments::figure8_environments, m)?)?;
    m.add_function(wrap_pyfunction!(environments::environments_config, m)?)?;
    m.add(
        "SHIPPED_MAPS",
        world::SHIPPED.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
    )?;
    m.add("SOLUTION_LIMIT", action_transfer::files::SOLUTION.bytes)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
