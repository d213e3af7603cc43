//! The entry points: `transfer` (an auxiliary task learned by Q-learning,
//! optionally with RTP inside the same run, and its transferred set) and
//! `learn` (learning curves of the paper's Q-learner with relevance-weighted
//! exploration), each on a built-in world (in Rust, on worker threads) or on
//! a Python environment (through the callback, on the calling thread).

use std::sync::Arc;

use action_transfer::solve::budget::{self, Budget};
use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};
use rayon::prelude::*;

use action_transfer::action_set::ActionSet as RustSet;
use action_transfer::env::Environment;
use action_transfer::env::{BoxSpace, ObservationSpace};
use action_transfer::error::{ParamError, RunError};
use action_transfer::experiment::MeanCurve;
use action_transfer::learn::{
    ActionCoding, ActionValues, ActiveFeatures, BestSoFar, Evaluator, LearningCurve, QLearner, QLearning,
    Schedule, StateTiling, Task, record_curve_until, record_curve_vector_until,
};
use action_transfer::mdp::ActionSpace as RustSpace;
use action_transfer::rng::stream;
use action_transfer::transfer::diagnostics::Diagnostics;
use action_transfer::transfer::{
    AuxiliaryResult, AuxiliaryRtp, ExactSolutions, Method, Perturbable, Readmission, Rtp, Solver, ValueRange,
    learn_auxiliary, learn_auxiliary_vector, transferred_sets,
};

use action_transfer::experiment::memory::{self, Footprint, MemoryLimit, Rows, TaskMemory};
use action_transfer::experiment::{limits, overrides};

use crate::agent::Kept;
use crate::foreign::{EvalSpec, Obs, PyEnv, PyTask, PyVecEnv, Representation, Success};
use crate::sets::{ActionSet, ActionSpace};
use crate::solution::{IntoValues, Solution, Values};
use crate::stop::{Feedback, StopEnv, StopEval, Stoppable, interruptible_with};
use crate::world::{Kind, World};
use crate::{param_error, run_error};

/// Largest `Q` table a foreign `Box` task may allocate (weights).
const MAX_WEIGHTS: usize = 100_000_000;

/// Whether `method` (the library's spelling of a [`Method`]) asks for RTP.
fn method_rtp(method: &str) -> PyResult<bool> {
    let method: Method = method
        .parse()
        .map_err(|e| PyValueError::new_err(format!("method: {e}")))?;
    Ok(method == Method::Rtp)
}

fn rtp_params(phi: f64, trials: usize, value_range: ValueRange) -> PyResult<Rtp> {
    let rtp = Rtp {
        phi,
        trials,
        value_range,
    };
    rtp.check().map_err(param_error)?;
    Ok(rtp)
}

fn episodes_checked(episodes: usize) -> PyResult<()> {
    if episodes == 0 {
        return Err(PyValueError::new_err("episodes: must be at least 1, found 0"));
    }
    limit("episodes", episodes, limits::MAX_EPISODES)
}

/// `value <= limit` (the command line's limits), or a `ValueError` naming
/// the argument.
fn limit(name: &str, value: usize, limit: usize) -> PyResult<()> {
    limits::check_count(name, value, limit).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The learner's parameters and sizes, checked as the command line checks
/// its `[learner]`, errors naming the Python argument.
fn learner_checked(learner: &QLearning) -> PyResult<()> {
    overrides::check_learner("", learner).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The `memory_limit` keyword: a number of bytes or a size such as
/// `"8GiB"`; the default limit (4 GiB) when `None`.
fn memory_limit_of(given: Option<&Bound<'_, PyAny>>) -> PyResult<MemoryLimit> {
    let bad = |detail: String| PyValueError::new_err(format!("memory_limit: {detail}"));
    let Some(value) = given else {
        return Ok(MemoryLimit::default());
    };
    if value.is_instance_of::<PyBool>() {
        return Err(bad(format!(
            "expected a number of bytes or a size such as \"8GiB\", found {value}"
        )));
    }
    if let Ok(text) = value.extract::<String>() {
        return text.parse().map_err(bad);
    }
    match value.extract::<u64>() {
        Ok(bytes) => MemoryLimit::new(bytes).map_err(bad),
        Err(_) => Err(bad(format!(
            "expected a number of bytes or a size such as \"8GiB\", found {}",
            value.repr().map_or_else(|_| "?".into(), |r| r.to_string())
        ))),
    }
}

/// Refuses a run estimated over `limit` (`memory_limit: the auxiliary run
/// needs about ...`).
fn within_memory(footprint: Result<Footprint, ParamError>, limit: MemoryLimit) -> PyResult<()> {
    match footprint.map_err(param_error)?.over(limit) {
        Some(refusal) => Err(PyValueError::new_err(format!("memory_limit: {refusal}"))),
        None => Ok(()),
    }
}

/// A Python environment's tables, for the memory budget: a table over
/// `Discrete` states; tiles over a `Box` (`tiles_per_dim` per tiling in
/// each dimension) or the user's features. Errors name the keywords.
impl<O: Representation> TaskMemory for PyTask<O> {
    fn table_rows(&self, params: &QLearning) -> Result<Rows, ParamError> {
        Ok(match self.env.observation_space() {
            ObservationSpace::Discrete(n) => Rows::States(*n as u128),
            ObservationSpace::Box(b) => {
                let units: Vec<f64> = (0..b.dim())
                    .map(|i| {
                        (b.high[i] - b.low[i]) / self.tiles_per_dim.get(i).copied().unwrap_or(1).max(1) as f64
                    })
                    .collect();
                let (first, tiles) =
                    action_transfer::learn::StateTiles::tile_counts(&params.state_tiling, b, &units)?;
                Rows::Tiles {
                    tiles: tiles as u128,
                    first: first as u128,
                }
            }
            ObservationSpace::Features(f) => Rows::Tiles {
                tiles: f.n() as u128,
                first: f.n() as u128,
            },
        })
    }

    fn fixed_entries(&self) -> (u128, &'static str) {
        match self.env.observation_space() {
            ObservationSpace::Discrete(n) => (*n as u128, "states"),
            ObservationSpace::Box(b) => (
                (self.region_cells as u128).saturating_pow(b.dim() as u32),
                "regions",
            ),
            ObservationSpace::Features(f) => (f.n() as u128, "features"),
        }
    }
}

/// The CLI's provenance for a learned set.
fn provenance(set: &mut RustSet, source: &str, solver: Solver, episodes: usize, seed: u64) {
    set.provenance
        .insert("sources".into(), vec![source.to_string()].into());
    set.provenance.insert(
        "solver".into(),
        serde_json::to_value(solver).expect("serialisable"),
    );
    if solver == Solver::QLearning {
        set.provenance.insert("episodes".into(), episodes.into());
        set.provenance.insert("seed".into(), seed.into());
    }
}

/// Transfer from a built-in world, exactly as `atx transfer MAP --method M
/// --solver S --phi --trials --episodes --seed` computes it (the stream
/// `aux/NAME`, the annealed auxiliary solver), with no Python call inside:
/// the regular set, RTP's when `method` is `"rtp"`, and (learned solutions
/// only) the values and the run's diagnostics.
#[pyfunction]
#[pyo3(signature = (world, method, phi, trials, episodes, seed, solver="q-learning", value_range="model", total_timesteps=None,
    polynomial_degree=None, hook=None, memory_limit=None))]
#[allow(clippy::too_many_arguments)]
pub fn solve_builtin(
    py: Python<'_>,
    world: &World,
    method: &str,
    phi: f64,
    trials: usize,
    episodes: usize,
    seed: u64,
    solver: &str,
    value_range: &str,
    total_timesteps: Option<usize>,
    polynomial_degree: Option<usize>,
    hook: Option<Py<PyAny>>,
    memory_limit: Option<&Bound<'_, PyAny>>,
) -> PyResult<Solution> {
    crate::stop::guarded("transfer", || {
        let memory_limit = memory_limit_of(memory_limit)?;
        let want_rtp = method_rtp(method)?;
        let solver: Solver = solver
            .parse()
            .map_err(|e: String| PyValueError::new_err(format!("solver: {e}")))?;
        let range: ValueRange = value_range
            .parse()
            .map_err(|e: String| PyValueError::new_err(format!("value_range: {e}")))?;
        let rtp = rtp_params(phi, trials, range)?;
        solver.check_rtp(&rtp).map_err(param_error)?;
        let learner = auxiliary_learner(episodes, total_timesteps, |l| QLearning {
            coding: auxiliary_coding(polynomial_degree, l.coding),
            ..l
        })?;
        let wanted = want_rtp.then_some(AuxiliaryRtp {
            rtp,
            clip_targets: false,
        });
        let stop = Arc::new(AtomicBool::new(false));
        let feedback = Feedback::new(hook, false, true);
        let fb = feedback.active().then_some(&feedback);
        let mut tick = |py: Python<'_>| feedback.report(py, 0, &stop, false);
        let label = format!("aux/{}", world.name);
        let trials = want_rtp.then_some(trials);
        let result = match &world.kind {
            Kind::Discrete { mdp, .. } => {
                let mdp = &**mdp;
                within_memory(
                    memory::transfer(mdp, solver, &learner, trials, "the auxiliary run"),
                    memory_limit,
                )?;
                interruptible_with(py, &stop, &mut tick, || {
                    let mut rng = stream(seed, &label, 0);
                    sets_of(mdp, &stop, fb, solver, &learner, wanted.as_ref(), &mut rng)
                })
            }
            Kind::Continuous { task, .. } => {
                // (The library refuses the exact solver here: this world has no model.)
                let mut task = (**task).clone();
                task.regions.rtp = rtp;
                let wanted = want_rtp.then(|| task.regions.auxiliary());
                within_memory(
                    memory::transfer(&task, solver, &learner, trials, "the auxiliary run"),
                    memory_limit,
                )?;
                interruptible_with(py, &stop, &mut tick, || {
                    let mut rng = stream(seed, &label, 0);
                    sets_of(&task, &stop, fb, solver, &learner, wanted.as_ref(), &mut rng)
                })
            }
        };
        let mut solved = halted_transfer(&feedback, result)?.map_err(run_error)?;
        solved.describe(&world.name, solver, &learner, seed);
        Ok(solved.into_solution(world.action_space_arc()))
    })
}

/// The annealed auxiliary learner for `episodes` episodes or, given,
/// `total_timesteps` steps, adjusted by `adjust`, with the command line's
/// checks.
fn auxiliary_learner(
    episodes: usize,
    total_timesteps: Option<usize>,
    adjust: impl FnOnce(QLearning) -> QLearning,
) -> PyResult<QLearning> {
    let (episodes, total_steps) = budget_of(episodes, total_timesteps)?;
    episodes_checked(episodes)?;
    let learner = adjust(QLearning {
        total_steps,
        ..QLearning::annealed(episodes)
    });
    learner_checked(&learner)?;
    Ok(learner)
}

/// The auxiliary learner's coding over the action parameter: a polynomial
/// of `polynomial_degree` when given, else `default` (tabular).
fn auxiliary_coding(polynomial_degree: Option<usize>, default: ActionCoding) -> ActionCoding {
    polynomial_degree.map_or(default, |degree| ActionCoding::Polynomial { degree })
}

/// The library's `transferred_sets`, with a stoppable environment for the
/// learned form.
fn sets_of<T: ExactSolutions>(
    task: &T,
    stop: &Arc<AtomicBool>,
    feedback: Option<&Feedback>,
    solver: Solver,
    learner: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    rng: &mut action_transfer::rng::Stream,
) -> Result<Solved, RunError>
where
    T::Q: IntoValues,
{
    match solver {
        // Value iteration checks the flag after every sweep.
        Solver::Exact => {
            let budget = Budget {
                stop: Some(Arc::clone(stop)),
                ..Budget::default()
            };
            match budget::within(&budget, || {
                transferred_sets(task, solver, learner, rtp, rng, &mut |_| {})
            }) {
                Ok(sets) => sets.map(|t| Solved {
                    regular: t.regular,
                    rtp: t.rtp,
                    episodes: None,
                    learned: None,
                }),
                Err(cut) if cut.cut == budget::Cut::Stopped => crate::stop::bail(),
                Err(cut) => Err(RunError::Param(ParamError::new("solver", cut.to_string()))),
            }
        }
        Solver::QLearning => {
            let solved = learn_auxiliary(
                &Stoppable { task, stop, feedback },
                learner,
                rtp,
                rng,
                &mut |_| {},
            )?;
            Ok(Solved::learned(solved, task.action_space()))
        }
    }
}

/// An auxiliary task's sets and, when learned, its values and the run's
/// diagnostics (JSON) with the warnings about each set.
struct Solved {
    regular: RustSet,
    rtp: Option<RustSet>,
    /// Episodes a learned run took.
    episodes: Option<usize>,
    /// The values, and the diagnostics with the regular set's and RTP's
    /// warnings.
    learned: Option<(Values, String, Option<String>)>,
}

impl Solved {
    /// A learned run's sets, values and diagnostics.
    fn learned<Q: IntoValues, F>(solved: AuxiliaryResult<Q, F>, space: &RustSpace) -> Self {
        let regular = diagnostics_json(&solved.diagnostics, &solved.regular, space);
        let rtp = solved
            .rtp
            .as_ref()
            .map(|set| diagnostics_json(&solved.diagnostics, set, space));
        Solved {
            learned: Some((solved.table.values(), regular, rtp)),
            episodes: Some(solved.diagnostics.episodes),
            regular: solved.regular,
            rtp: solved.rtp,
        }
    }

    /// Records where the sets come from in their provenance (a step budget
    /// with the episodes it took).
    fn describe(&mut self, source: &str, solver: Solver, learner: &QLearning, seed: u64) {
        let episodes = self.episodes.unwrap_or(learner.episodes);
        for set in std::iter::once(&mut self.regular).chain(self.rtp.as_mut()) {
            provenance(set, source, solver, episodes, seed);
            if let (Solver::QLearning, Some(t)) = (solver, learner.total_steps) {
                set.provenance.insert("total_timesteps".into(), t.into());
            }
        }
    }

    fn into_solution(self, space: &Arc<RustSpace>) -> Solution {
        let (values, regular_doc, rtp_doc) = match self.learned {
            Some((values, regular, rtp)) => (Some(values), Some(regular), rtp),
            None => (None, None, None),
        };
        Solution {
            regular: ActionSet::wrap(self.regular, space).with_diagnostics(regular_doc),
            rtp: self
                .rtp
                .map(|set| ActionSet::wrap(set, space).with_diagnostics(rtp_doc)),
            values,
        }
    }
}

/// The outcome of a transfer run that a callback may have stopped: a
/// callback's exception first, then the halt (the auxiliary run cannot end
/// early with a set), then the run's own outcome.
fn halted_transfer<R>(feedback: &Feedback, result: PyResult<R>) -> PyResult<R> {
    if let Some(e) = feedback.take_error() {
        return Err(e);
    }
    if feedback.is_halted() {
        return Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
            "callback: returned False after {} steps; transfer stopped before the auxiliary run ended, so there is no set",
            feedback.steps.load(Ordering::Relaxed)
        )));
    }
    result
}

/// Evaluates `$body` with `$task` the foreign task that `$spec` sets up,
/// over the observation type its space reads: a state index (`Discrete`),
/// a point (`Box`), or active feature indices (features).
macro_rules! with_foreign_task {
    ($spec:expr, |$task:ident| $body:expr) => {
        match $spec.obs {
            ObservationSpace::Discrete(_) => {
                let $task = &foreign_task::<usize>($spec)?;
                $body
            }
            ObservationSpace::Box(_) => {
                let $task = &foreign_task::<Vec<f64>>($spec)?;
                $body
            }
            ObservationSpace::Features(_) => {
                let $task = &foreign_task::<Vec<u32>>($spec)?;
                $body
            }
        }
    };
}

/// Evaluates `$body` with `$learner` a learner of `$task` over `$set`: the
/// plain one, or with `$readmit` the one that re-admits the actions the set
/// excludes (their types differ, so `$body` is compiled for each).
macro_rules! with_learner {
    ($task:expr, $set:expr, $params:expr, $readmit:expr, |$learner:ident| $body:expr) => {
        match $readmit {
            None => {
                let mut $learner = $task.learner($set, $params)?;
                $body
            }
            Some(r) => {
                let mut $learner = action_transfer::transfer::readmitting_learner($task, $set, $params, r)?;
                $body
            }
        }
    };
}

/// Re-admission as the Python keyword `readmit` gives it: `None`, or a
/// dict of [`Readmission`]'s keys (numbers, `whole_groups` a bool) to change from its defaults,
/// read by its own deserialiser and checked (`readmit.share: must be in
/// (0, 1], found 0`).
fn readmission(readmit: Option<&Bound<'_, PyDict>>) -> PyResult<Option<Readmission>> {
    let Some(d) = readmit else { return Ok(None) };
    let mut keys = serde_json::Map::new();
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let value: serde_json::Value = if key == "whole_groups" {
            v.cast::<PyBool>()
                .map_err(|_| {
                    PyValueError::new_err(format!("readmit.{key}: must be True or False, found {v}"))
                })?
                .is_true()
                .into()
        } else {
            let x: f64 = v
                .extract()
                .map_err(|_| PyValueError::new_err(format!("readmit.{key}: must be a number, found {v}")))?;
            x.into()
        };
        keys.insert(key, value);
    }
    // The library's own reading of the keys: its names, defaults and the
    // message for an unknown one (the command line's words).
    let r: Readmission =
        serde_json::from_value(keys.into()).map_err(|e| PyValueError::new_err(format!("readmit: {e}")))?;
    r.check().map_err(param_error)?;
    Ok(Some(r))
}

/// The observation space of a foreign environment: `Discrete(n_states)`,
/// a `Box(low, high)`, or `features = (n, active)`.
pub(crate) fn obs_space(
    n_states: Option<usize>,
    low: Option<Vec<f64>>,
    high: Option<Vec<f64>>,
    features: Option<(usize, usize)>,
) -> PyResult<ObservationSpace> {
    match (n_states, low, high, features) {
        (Some(0), _, _, _) => Err(PyValueError::new_err(
            "observation_space: Discrete(0) has no state",
        )),
        (Some(n), None, None, None) => Ok(ObservationSpace::Discrete(n)),
        (None, Some(low), Some(high), None) => {
            if low.is_empty() || low.len() != high.len() {
                return Err(PyValueError::new_err(
                    "observation_space: a Box needs as many lower as upper bounds, at least one",
                ));
            }
            for (i, (l, h)) in low.iter().zip(&high).enumerate() {
                if !(l.is_finite() && h.is_finite() && l < h) {
                    return Err(PyValueError::new_err(format!(
                        "observation_space: dimension {i} has bounds [{l}, {h}]; tile coding needs finite bounds with low < high (give bounds=(low, high) to clip observations into a finite Box, or wrap the environment to rescale them)"
                    )));
                }
            }
            Ok(ObservationSpace::Box(BoxSpace { low, high }))
        }
        (None, None, None, Some((n, active))) => ActiveFeatures::new(n, active)
            .map(ObservationSpace::Features)
            .map_err(|e| PyValueError::new_err(format!("features: {}", e.keyed()))),
        _ => Err(PyValueError::new_err(
            "observation_space: expected Discrete(n), a 1-D Box, or features",
        )),
    }
}

/// Checks the size of a foreign task's tables.
pub(crate) fn check_sizes(
    space: &ObservationSpace,
    n_actions: usize,
    tilings: usize,
    tiles_per_dim: &[usize],
    region_cells: usize,
) -> PyResult<()> {
    if let ObservationSpace::Discrete(n) = space
        && (*n as f64) * (n_actions as f64) > MAX_WEIGHTS as f64
    {
        return Err(PyValueError::new_err(format!(
            "env: Discrete({n}) observations with {n_actions} actions make a table of more than {MAX_WEIGHTS} values"
        )));
    }
    if let ObservationSpace::Features(f) = space
        && (f.n() as f64) * (n_actions as f64) > MAX_WEIGHTS as f64
    {
        return Err(PyValueError::new_err(format!(
            "features: {} features with {n_actions} actions make a table of more than {MAX_WEIGHTS} values",
            f.n()
        )));
    }
    if let ObservationSpace::Box(b) = space {
        if tiles_per_dim.len() != b.dim() {
            return Err(PyValueError::new_err(format!(
                "tiles_per_dim: {} numbers for a Box of {} dimensions",
                tiles_per_dim.len(),
                b.dim()
            )));
        }
        if tiles_per_dim.contains(&0) {
            return Err(PyValueError::new_err("tiles_per_dim: must be at least 1"));
        }
        if region_cells == 0 {
            return Err(PyValueError::new_err("region_cells: must be at least 1"));
        }
        let per_tiling: f64 = tiles_per_dim.iter().map(|&t| t as f64 + 1.0).product();
        if per_tiling * tilings as f64 * n_actions as f64 > MAX_WEIGHTS as f64 {
            return Err(PyValueError::new_err(format!(
                "tiles_per_dim: {tiles_per_dim:?} tiles over {} dimensions make more than {MAX_WEIGHTS} weights; use fewer",
                b.dim()
            )));
        }
        if (region_cells as f64).powi(b.dim() as i32) > 1e7 {
            return Err(PyValueError::new_err(format!(
                "region_cells: {region_cells} cells in each of {} dimensions are too many; use fewer",
                b.dim()
            )));
        }
    }
    Ok(())
}

/// An auxiliary Python environment stepped through the callback, learned
/// by annealed Q-learning over the full action set, with RTP's perturbed
/// tables learned from the same transitions: its sets, values and
/// diagnostics.
#[pyfunction]
#[pyo3(signature = (env, space, method, phi, trials, episodes, seed, gamma, n_states=None, low=None, high=None,
    features=None, value_range=None, max_episode_steps=1000, initial_q=0.0, tiles_per_dim=Vec::new(), state_tilings=1, region_cells=10,
    relevance_samples=1000, total_timesteps=None, polynomial_degree=None, copies=None, hook=None, memory_limit=None))]
#[allow(clippy::too_many_arguments)]
pub fn solve_callback(
    env: &Bound<'_, PyAny>,
    space: ActionSpace,
    method: &str,
    phi: f64,
    trials: usize,
    episodes: usize,
    seed: u64,
    gamma: f64,
    n_states: Option<usize>,
    low: Option<Vec<f64>>,
    high: Option<Vec<f64>>,
    features: Option<(usize, usize)>,
    value_range: Option<(f64, f64)>,
    max_episode_steps: usize,
    initial_q: f64,
    tiles_per_dim: Vec<usize>,
    state_tilings: usize,
    region_cells: usize,
    relevance_samples: usize,
    total_timesteps: Option<usize>,
    polynomial_degree: Option<usize>,
    copies: Option<usize>,
    hook: Option<Py<PyAny>>,
    memory_limit: Option<&Bound<'_, PyAny>>,
) -> PyResult<Solution> {
    crate::stop::guarded("transfer", || {
        let memory_limit = memory_limit_of(memory_limit)?;
        let want_rtp = method_rtp(method)?;
        let range_kind = if value_range.is_some() {
            ValueRange::Model
        } else {
            ValueRange::Observed
        };
        let rtp = rtp_params(phi, trials, range_kind)?;
        check_gamma(gamma)?;
        if let Some((lo, hi)) = value_range
            && !(lo.is_finite() && hi.is_finite() && lo <= hi)
        {
            return Err(PyValueError::new_err(format!(
                "value_range: expected (v_min, v_max) with v_min <= v_max, found ({lo}, {hi})"
            )));
        }
        if relevance_samples == 0 {
            return Err(PyValueError::new_err("relevance_samples: must be at least 1"));
        }
        let obs = obs_space(n_states, low, high, features)?;
        let learner = auxiliary_learner(episodes, total_timesteps, |l| QLearning {
            steps_per_episode: max_episode_steps,
            initial_q,
            coding: auxiliary_coding(polynomial_degree, l.coding),
            state_tiling: StateTiling {
                tilings: state_tilings,
                ..l.state_tiling
            },
            ..l
        })?;
        check_sizes(
            &obs,
            space.space.len(),
            state_tilings,
            &tiles_per_dim,
            region_cells,
        )?;
        let wanted = want_rtp.then_some(AuxiliaryRtp {
            rtp,
            clip_targets: false,
        });
        let spec = TaskSpec {
            env,
            obs,
            space: &space,
            gamma,
            relevance_samples,
            seed,
            eval: None,
            tiles_per_dim,
            region_cells,
            value_range,
        };
        let feedback = Feedback::new(hook, true, true);
        if copies == Some(0) {
            return Err(PyValueError::new_err(
                "env: a vector environment needs at least one copy",
            ));
        }
        let mut solved = with_foreign_task!(spec, |task| transfer_foreign(
            task,
            &learner,
            wanted.as_ref(),
            seed,
            &feedback,
            copies.map(|n| (env, n)),
            memory_limit,
        )?);
        solved.describe("python", Solver::QLearning, &learner, seed);
        if let (None, Some(set)) = (value_range, solved.rtp.as_mut()) {
            set.provenance.insert("value_range".into(), "observed".into());
        }
        Ok(solved.into_solution(&space.space))
    })
}

fn check_gamma(gamma: f64) -> PyResult<()> {
    if !(0.0..1.0).contains(&gamma) {
        return Err(PyValueError::new_err(format!(
            "gamma: must be in [0, 1), found {gamma}"
        )));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
/// How a foreign task is set up, whatever its observation type.
pub(crate) struct TaskSpec<'a, 'py> {
    pub env: &'a Bound<'py, PyAny>,
    pub obs: ObservationSpace,
    pub space: &'a ActionSpace,
    pub gamma: f64,
    pub relevance_samples: usize,
    pub seed: u64,
    pub eval: Option<EvalSpec>,
    pub tiles_per_dim: Vec<usize>,
    pub region_cells: usize,
    pub value_range: Option<(f64, f64)>,
}

pub(crate) fn foreign_task<O: Obs>(spec: TaskSpec<'_, '_>) -> PyResult<PyTask<O>> {
    Ok(PyTask {
        env: PyEnv::new(
            spec.env,
            spec.obs,
            Arc::clone(&spec.space.space),
            spec.gamma,
            spec.relevance_samples,
            spec.seed,
        )?,
        eval: spec.eval,
        tiles_per_dim: spec.tiles_per_dim,
        region_cells: spec.region_cells,
        value_range: spec.value_range,
    })
}

fn transfer_foreign<O: Representation>(
    task: &PyTask<O>,
    learner: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    seed: u64,
    feedback: &Feedback,
    vector: Option<(&Bound<'_, PyAny>, usize)>,
    memory_limit: MemoryLimit,
) -> PyResult<Solved>
where
    O::Q: IntoValues,
{
    let trials = rtp.map(|r| r.rtp.trials);
    within_memory(
        memory::learned_auxiliary(task, learner, trials, "the auxiliary run"),
        memory_limit,
    )?;
    task.record(true);
    let mut rng = stream(seed, "aux/python", 0);
    // The flag only a callback raises: Ctrl-C reaches the environment
    // itself, at its next reset (or batch).
    let stop = AtomicBool::new(false);
    let solved = match (vector, feedback.active()) {
        (Some((feed, copies)), _) => {
            let fb = feedback.active().then_some(feedback);
            let mut env = StopEnv::new(PyVecEnv::new(feed, copies, &task.env), &stop, fb, 0);
            crate::stop::catch(|| learn_auxiliary_vector(task, &mut env, learner, rtp, &mut rng, &mut |_| {}))
        }
        (None, true) => {
            let stoppable = Stoppable {
                task,
                stop: &stop,
                feedback: Some(feedback),
            };
            crate::stop::catch(|| learn_auxiliary(&stoppable, learner, rtp, &mut rng, &mut |_| {}))
        }
        (None, false) => crate::stop::catch(|| learn_auxiliary(task, learner, rtp, &mut rng, &mut |_| {})),
    };
    task.record(false);
    if let Some(e) = task.env.take_error() {
        return Err(e);
    }
    let solved = halted_transfer(
        feedback,
        solved.ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("the run was cancelled")),
    )?
    .map_err(run_error)?;
    Ok(Solved::learned(solved, task.action_space()))
}

/// A learned auxiliary run's diagnostics and the warnings they give about
/// `set`, as the JSON that `ActionSet.diagnostics` reads.
fn diagnostics_json(
    diagnostics: &Diagnostics,
    set: &RustSet,
    space: &action_transfer::mdp::ActionSpace,
) -> String {
    let mut doc = serde_json::to_value(diagnostics).expect("diagnostics serialise");
    doc["warnings"] = diagnostics.warnings(set, space).into();
    doc.to_string()
}

/// The primary learner: the paper's (epsilon, alpha, Q0 = 10, 100-step
/// episodes, tile coding over the action parameter), as `atx learn` builds
/// it from its options.
#[allow(clippy::too_many_arguments)]
fn primary_learner(
    episodes: usize,
    epsilon: f64,
    alpha: f64,
    tilings: usize,
    tile_width: f64,
    polynomial_degree: Option<usize>,
    initial_q: f64,
    steps_per_episode: usize,
    state_tilings: usize,
) -> PyResult<QLearning> {
    episodes_checked(episodes)?;
    let params = QLearning {
        alpha: Schedule::Constant(alpha),
        epsilon: Schedule::Constant(epsilon),
        coding: ActionCoding::from_keys(polynomial_degree, tilings, tile_width),
        initial_q,
        steps_per_episode,
        state_tiling: StateTiling {
            tilings: state_tilings,
            tile_width: 1.0,
        },
        ..QLearning::paper(episodes)
    };
    learner_checked(&params)?;
    Ok(params)
}

fn set_for(set: Option<ActionSet>, space: &Arc<RustSpace>) -> PyResult<RustSet> {
    match set {
        None => Ok(RustSet::full(space.len())),
        Some(s) => {
            if *s.space != **space {
                return Err(PyValueError::new_err(
                    "action_set: the set is over another action space than the environment's",
                ));
            }
            Ok(s.set)
        }
    }
}

/// Curves as a dict of lists (the Python side makes numpy arrays).
fn curves_dict<'py>(
    py: Python<'py>,
    runs: &[Checkpoints],
    steps: u64,
    set_size: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let common = common_checkpoints(runs);
    let curves: Vec<LearningCurve> = common.iter().map(|c| c.curve.clone()).collect();
    let curves = &curves[..];
    // Best-so-far over learned policies only, as `atx learn` by default.
    let mean = MeanCurve::of(curves, BestSoFar::Learned);
    let d = PyDict::new(py);
    d.set_item("episodes", &mean.episodes)?;
    d.set_item(
        "values",
        curves.iter().map(|c| c.values.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "best",
        curves
            .iter()
            .map(|c| c.best(BestSoFar::Learned))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("mean", mean.best.iter().map(|s| s.mean).collect::<Vec<_>>())?;
    d.set_item(
        "std_error",
        mean.best.iter().map(|s| s.std_error).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "ci95_lower",
        mean.best.iter().map(|s| s.lower).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "ci95_upper",
        mean.best.iter().map(|s| s.upper).collect::<Vec<_>>(),
    )?;
    d.set_item("raw_mean", &mean.raw_mean)?;
    d.set_item(
        "checkpoint_steps",
        common.iter().map(|c| c.steps.clone()).collect::<Vec<_>>(),
    )?;
    // Success only where every checkpoint of every run could be judged.
    let success: Option<Vec<Vec<f64>>> = common
        .iter()
        .map(|c| c.success.iter().copied().collect::<Option<Vec<f64>>>())
        .collect();
    if let Some(success) = success.filter(|s| !s.is_empty()) {
        d.set_item("success", success)?;
    }
    d.set_item("steps", steps)?;
    d.set_item("set_size", set_size)?;
    Ok(d)
}

/// The curves at the checkpoints every run reached (runs under a step
/// budget, or stopped by a callback, end at different episodes); the curves
/// themselves when they share their checkpoints, as runs of a fixed number
/// of episodes do.
fn common_checkpoints(runs: &[Checkpoints]) -> Vec<Checkpoints> {
    let shared = |e: &usize| runs.iter().all(|c| c.curve.episodes.binary_search(e).is_ok());
    runs.iter()
        .map(|run| {
            let kept: Vec<usize> = (0..run.curve.episodes.len())
                .filter(|&j| shared(&run.curve.episodes[j]))
                .collect();
            Checkpoints {
                curve: LearningCurve {
                    episodes: kept.iter().map(|&j| run.curve.episodes[j]).collect(),
                    values: kept.iter().map(|&j| run.curve.values[j]).collect(),
                },
                steps: kept.iter().map(|&j| run.steps[j]).collect(),
                success: kept.iter().map(|&j| run.success[j]).collect(),
            }
        })
        .collect()
}

/// A run's learning curve with what was recorded beside each of its
/// scores: the learner's steps so far, and the share of scoring episodes
/// that succeeded where the evaluator can tell ([`Evaluator::last_success`]).
#[derive(Debug, Clone)]
struct Checkpoints {
    curve: LearningCurve,
    steps: Vec<u64>,
    success: Vec<Option<f64>>,
}

/// An evaluator that logs, at each evaluation, the learner's steps so far
/// (`steps`, kept up to date by the run's end check, which sees the learner
/// after every episode or batch), the score and the success share.
struct Logged<'a, V> {
    inner: &'a mut V,
    steps: &'a std::cell::Cell<u64>,
    log: Vec<(u64, f64, Option<f64>)>,
}

impl<Q, V: Evaluator<Q>> Evaluator<Q> for Logged<'_, V> {
    fn evaluate(&mut self, table: &Q) -> Result<f64, action_transfer::error::EnvError> {
        let value = self.inner.evaluate(table)?;
        self.log
            .push((self.steps.get(), value, self.inner.last_success()));
        Ok(value)
    }

    fn last_success(&self) -> Option<f64> {
        self.inner.last_success()
    }
}

/// Runs `run` with `evaluator` logged, and ends it also at the first
/// episode boundary at or after `total_steps` steps of the learner or once
/// the callback asked to stop; the curve with its logged steps and success.
/// A run's last score may replace the one before it at the same checkpoint
/// (a vector batch that ended no episode): the log keeps both, and the
/// replaced entry is dropped.
fn logged_run<Q, V>(
    evaluator: &mut V,
    total_steps: Option<u64>,
    feedback: Option<&Feedback>,
    run: impl FnOnce(&mut Logged<'_, V>, &mut dyn FnMut(&QLearner<Q>) -> bool) -> Result<LearningCurve, RunError>,
) -> Result<Checkpoints, RunError>
where
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
{
    let steps = std::cell::Cell::new(0);
    let mut logged = Logged {
        inner: evaluator,
        steps: &steps,
        log: Vec::new(),
    };
    let curve = run(&mut logged, &mut |learner: &QLearner<Q>| {
        steps.set(learner.steps_done());
        total_steps.is_some_and(|t| learner.steps_done() >= t) || feedback.is_some_and(Feedback::is_halted)
    })?;
    let mut log = logged.log;
    if log.len() == curve.values.len() + 1 && log.len() >= 2 {
        log.remove(log.len() - 2);
    }
    let matches = log.len() == curve.values.len()
        && log
            .iter()
            .zip(&curve.values)
            .all(|(l, v)| l.1.to_bits() == v.to_bits());
    if !matches {
        return Err(RunError::Env(action_transfer::error::EnvError::Failed(
            "internal error: the checkpoints' log does not match the curve".into(),
        )));
    }
    Ok(Checkpoints {
        steps: log.iter().map(|l| l.0).collect(),
        success: log.iter().map(|l| l.2).collect(),
        curve,
    })
}

/// [`record_curve`], ending also at the first episode boundary at or after
/// `total_steps` steps of the learner, or at the first one after the
/// callback asked to stop (`feedback.halted`); the policy of the last
/// episode is always scored (the library's [`record_curve_until`]). With
/// each checkpoint's steps and success ([`logged_run`]).
fn budgeted_curve<E, Q, V>(
    env: &mut E,
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    evaluator: &mut V,
    total_steps: Option<u64>,
    feedback: Option<&Feedback>,
    rng: &mut action_transfer::rng::Stream,
) -> Result<Checkpoints, RunError>
where
    E: Environment<Observation = Q::Observation>,
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
{
    logged_run(evaluator, total_steps, feedback, |evaluator, ended| {
        record_curve_until(env, learner, checkpoint_every, evaluator, &mut (), rng, ended)
    })
}

/// Checks the runs and their curves' size; `budget` names what bounds the
/// episodes (`episodes`, or `total_timesteps`, which bounds them too).
fn check_runs(runs: usize, episodes: usize, checkpoint_every: usize, budget: &str) -> PyResult<()> {
    if runs == 0 {
        return Err(PyValueError::new_err("runs: must be at least 1, found 0"));
    }
    if checkpoint_every == 0 {
        return Err(PyValueError::new_err(
            "checkpoint_every: must be at least 1, found 0",
        ));
    }
    limit("runs", runs, limits::MAX_RUNS)?;
    limits::check_curve_size(runs, episodes, checkpoint_every).map_err(|e| {
        let e = e.to_string().replace("episodes /", &format!("{budget} /"));
        PyValueError::new_err(format!("checkpoint_every: {e}"))
    })
}

/// One run of a built-in task, as `atx learn`'s run `i` (stream
/// `(seed, label, i)`), stoppable.
#[allow(clippy::too_many_arguments)]
fn builtin_run<T: Perturbable>(
    task: &T,
    set: &RustSet,
    params: &QLearning,
    readmit: Option<&Readmission>,
    checkpoint_every: usize,
    seed: u64,
    label: &str,
    i: usize,
    stop: &AtomicBool,
    total_steps: Option<u64>,
    feedback: Option<&Feedback>,
    kept: &Kept,
) -> Result<(Checkpoints, u64), RunError>
where
    T::Q: IntoValues,
{
    let mut rng = stream(seed, label, i as u64);
    let params = params.clone().check()?;
    let mut env = StopEnv::new(task.env(), stop, feedback, i as u64);
    let mut evaluator = StopEval {
        inner: task.evaluator()?,
        stop,
    };
    let (curve, steps) = with_learner!(task, set, &params, readmit, |learner| {
        let curve = budgeted_curve(
            &mut env,
            &mut learner,
            checkpoint_every,
            &mut evaluator,
            total_steps,
            feedback,
            &mut rng,
        )?;
        kept.put(i, &learner.table);
        (curve, learner.steps_done())
    });
    if let Some(f) = feedback {
        f.runs_done.fetch_add(1, Ordering::Relaxed);
    }
    Ok((curve, steps))
}

#[allow(clippy::too_many_arguments)]
fn builtin_runs<T: Perturbable + TaskMemory>(
    py: Python<'_>,
    task: &T,
    set: &RustSet,
    params: &QLearning,
    readmit: Option<&Readmission>,
    runs: usize,
    checkpoint_every: usize,
    seed: u64,
    label: &str,
    threads: Option<usize>,
    total_steps: Option<u64>,
    hook: Option<Py<PyAny>>,
    memory_limit: MemoryLimit,
    kept: &Kept,
) -> PyResult<(Vec<Checkpoints>, u64)>
where
    T::Q: IntoValues,
{
    within_memory(
        runs_footprint(task, set, params, readmit, runs, checkpoint_every, kept),
        memory_limit,
    )?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 || n > 256 {
            return Err(PyValueError::new_err(format!(
                "threads: must be 1 to 256, found {n}"
            )));
        }
        pool = pool.num_threads(n);
    }
    let pool = pool
        .build()
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("threads: {e}")))?;
    let stop = AtomicBool::new(false);
    let feedback = Feedback::new(hook, false, false);
    let fb = feedback.active().then_some(&feedback);
    let mut tick = |py: Python<'_>| {
        let run = feedback.runs_done.load(Ordering::Relaxed);
        feedback.report(py, run, &stop, false)
    };
    let results = interruptible_with(py, &stop, &mut tick, || {
        pool.install(|| {
            (0..runs)
                .into_par_iter()
                .map(|i| {
                    builtin_run(
                        task,
                        set,
                        params,
                        readmit,
                        checkpoint_every,
                        seed,
                        label,
                        i,
                        &stop,
                        total_steps,
                        fb,
                        kept,
                    )
                })
                .collect::<Result<Vec<_>, _>>()
        })
    });
    if let Some(e) = feedback.take_error() {
        return Err(e);
    }
    let results = results?.map_err(run_error)?;
    let steps = results.iter().map(|(_, s)| s).sum();
    Ok((results.into_iter().map(|(c, _)| c).collect(), steps))
}

/// One learning run's tables and scoring, with every run's curve and the
/// learned values `kept` keeps of every run.
fn runs_footprint<T: TaskMemory>(
    task: &T,
    set: &RustSet,
    params: &QLearning,
    readmit: Option<&Readmission>,
    runs: usize,
    checkpoint_every: usize,
    kept: &Kept,
) -> Result<Footprint, ParamError> {
    let mut footprint =
        memory::learning_run(task, Some(set.len()), params, readmit.is_some(), "a learning run")?;
    footprint.add_bytes(memory::curves_bytes(
        runs,
        params.episodes / checkpoint_every.max(1),
    ));
    let k = if readmit.is_some() {
        task.action_space().len()
    } else {
        set.len()
    };
    footprint.add_bytes(kept.bytes(task.table_rows(params)?, k, runs));
    Ok(footprint)
}

/// The episodes to learn and the step budget: with `total_timesteps`, a
/// run ends at the first episode boundary at or after that many steps, and
/// as every episode takes a step it has at most `total_timesteps` episodes
/// (so the episodes' limits bound it too).
fn budget_of(episodes: usize, total_timesteps: Option<usize>) -> PyResult<(usize, Option<u64>)> {
    match total_timesteps {
        None => Ok((episodes, None)),
        Some(0) => Err(PyValueError::new_err(
            "total_timesteps: must be at least 1, found 0",
        )),
        Some(t) => {
            limit("total_timesteps", t, limits::MAX_EPISODES)?;
            Ok((t, Some(t as u64)))
        }
    }
}

/// The argument that bounds a run's episodes.
fn budget_name(total_timesteps: Option<usize>) -> &'static str {
    if total_timesteps.is_some() {
        "total_timesteps"
    } else {
        "episodes"
    }
}

/// Learning curves on a built-in world, exactly as `atx learn MAP --actions
/// ... --episodes --runs --seed --checkpoint-every` computes them (run `i`
/// draws from `stream(seed, label, i)`; `atx learn` uses the label
/// `learn/STEM` of its `--actions` argument: `learn/full` for the full set).
#[pyfunction]
#[pyo3(signature = (world, action_set, episodes, runs, seed, checkpoint_every, label,
    epsilon=0.1, alpha=0.1, tilings=8, tile_width=0.08, initial_q=10.0, threads=None, total_timesteps=None,
    polynomial_degree=None, readmit=None, hook=None, memory_limit=None, keep_agents=false))]
#[allow(clippy::too_many_arguments)]
pub fn learn_builtin<'py>(
    py: Python<'py>,
    world: &World,
    action_set: Option<ActionSet>,
    episodes: usize,
    runs: usize,
    seed: u64,
    checkpoint_every: usize,
    label: &str,
    epsilon: f64,
    alpha: f64,
    tilings: usize,
    tile_width: f64,
    initial_q: f64,
    threads: Option<usize>,
    total_timesteps: Option<usize>,
    polynomial_degree: Option<usize>,
    readmit: Option<&Bound<'py, PyDict>>,
    hook: Option<Py<PyAny>>,
    memory_limit: Option<&Bound<'py, PyAny>>,
    keep_agents: bool,
) -> PyResult<Bound<'py, PyDict>> {
    crate::stop::guarded("learn", || {
        let memory_limit = memory_limit_of(memory_limit)?;
        let (episodes, total_steps) = budget_of(episodes, total_timesteps)?;
        check_runs(runs, episodes, checkpoint_every, budget_name(total_timesteps))?;
        let readmit = readmission(readmit)?;
        let params = primary_learner(
            episodes,
            epsilon,
            alpha,
            tilings,
            tile_width,
            polynomial_degree,
            initial_q,
            100,
            8,
        )?;
        let set = set_for(action_set, world.action_space_arc())?;
        let kept = Kept::new(keep_agents);
        let (curves, steps) = match &world.kind {
            Kind::Discrete { mdp, .. } => builtin_runs(
                py,
                &**mdp,
                &set,
                &params,
                readmit.as_ref(),
                runs,
                checkpoint_every,
                seed,
                label,
                threads,
                total_steps,
                hook,
                memory_limit,
                &kept,
            )?,
            Kind::Continuous { task, .. } => builtin_runs(
                py,
                &**task,
                &set,
                &params,
                readmit.as_ref(),
                runs,
                checkpoint_every,
                seed,
                label,
                threads,
                total_steps,
                hook,
                memory_limit,
                &kept,
            )?,
        };
        let d = curves_dict(py, &curves, steps, set.len())?;
        d.set_item("agents", kept.into_values())?;
        Ok(d)
    })
}

/// Learning curves on a Python environment through the callback: runs one
/// after another on `env` (run `i` draws from `stream(seed,
/// "learn/python", i)`), greedy policies scored on `eval_env`.
#[pyfunction]
#[pyo3(signature = (env, eval_env, space, action_set, episodes, runs, seed, checkpoint_every, gamma,
    n_states=None, low=None, high=None, features=None, epsilon=0.1, alpha=0.1, tilings=8, tile_width=0.08, initial_q=0.0,
    max_episode_steps=1000, state_tilings=8, tiles_per_dim=Vec::new(), eval_episodes=10, eval_seed=1_000_000, eval_horizon=1000,
    eval_name="eval_env", total_timesteps=None, polynomial_degree=None, copies=None, readmit=None, hook=None,
    memory_limit=None, success=None, keep_agents=false))]
#[allow(clippy::too_many_arguments)]
pub fn learn_callback<'py>(
    py: Python<'py>,
    env: &Bound<'py, PyAny>,
    eval_env: &Bound<'py, PyAny>,
    space: ActionSpace,
    action_set: Option<ActionSet>,
    episodes: usize,
    runs: usize,
    seed: u64,
    checkpoint_every: usize,
    gamma: f64,
    n_states: Option<usize>,
    low: Option<Vec<f64>>,
    high: Option<Vec<f64>>,
    features: Option<(usize, usize)>,
    epsilon: f64,
    alpha: f64,
    tilings: usize,
    tile_width: f64,
    initial_q: f64,
    max_episode_steps: usize,
    state_tilings: usize,
    tiles_per_dim: Vec<usize>,
    eval_episodes: usize,
    eval_seed: u64,
    eval_horizon: usize,
    eval_name: &str,
    total_timesteps: Option<usize>,
    polynomial_degree: Option<usize>,
    copies: Option<usize>,
    readmit: Option<&Bound<'py, PyDict>>,
    hook: Option<Py<PyAny>>,
    memory_limit: Option<&Bound<'py, PyAny>>,
    success: Option<Py<PyAny>>,
    keep_agents: bool,
) -> PyResult<Bound<'py, PyDict>> {
    crate::stop::guarded("learn", || {
        let memory_limit = memory_limit_of(memory_limit)?;
        let (episodes, total_steps) = budget_of(episodes, total_timesteps)?;
        check_runs(runs, episodes, checkpoint_every, budget_name(total_timesteps))?;
        check_gamma(gamma)?;
        let readmit = readmission(readmit)?;
        if eval_episodes == 0 {
            return Err(PyValueError::new_err(
                "eval_episodes: must be at least 1, found 0",
            ));
        }
        limit("eval_episodes", eval_episodes, limits::MAX_EVALUATION_EPISODES)?;
        limit("eval_horizon", eval_horizon, limits::MAX_STEPS)?;
        if eval_horizon == 0 {
            return Err(PyValueError::new_err("eval_horizon: must be at least 1, found 0"));
        }
        let params = primary_learner(
            episodes,
            epsilon,
            alpha,
            tilings,
            tile_width,
            polynomial_degree,
            initial_q,
            max_episode_steps,
            state_tilings,
        )?;
        let set = set_for(action_set, &space.space)?;
        let obs = obs_space(n_states, low, high, features)?;
        check_sizes(&obs, set.len(), state_tilings, &tiles_per_dim, 1)?;
        let spec = TaskSpec {
            env,
            obs,
            space: &space,
            gamma,
            relevance_samples: 1,
            seed,
            eval: Some(EvalSpec {
                env: eval_env.clone().unbind(),
                episodes: eval_episodes,
                seed: eval_seed,
                horizon: eval_horizon,
                name: eval_name.to_string(),
                success: Arc::new(success.map_or(Success::Info, Success::Rule)),
            }),
            tiles_per_dim,
            region_cells: 1,
            value_range: None,
        };
        let feedback = Feedback::new(hook, true, false);
        let kept = Kept::new(keep_agents);
        let (curves, steps) = with_foreign_task!(spec, |task| foreign_runs(
            task,
            &set,
            &params,
            readmit.as_ref(),
            runs,
            checkpoint_every,
            seed,
            total_steps,
            &feedback,
            copies.map(|n| (env, n)),
            memory_limit,
            &kept,
        )?);
        let d = curves_dict(py, &curves, steps, set.len())?;
        d.set_item("agents", kept.into_values())?;
        Ok(d)
    })
}

#[allow(clippy::too_many_arguments)]
fn foreign_runs<O: Representation>(
    task: &PyTask<O>,
    set: &RustSet,
    params: &QLearning,
    readmit: Option<&Readmission>,
    runs: usize,
    checkpoint_every: usize,
    seed: u64,
    total_steps: Option<u64>,
    feedback: &Feedback,
    vector: Option<(&Bound<'_, PyAny>, usize)>,
    memory_limit: MemoryLimit,
    kept: &Kept,
) -> PyResult<(Vec<Checkpoints>, u64)>
where
    O::Q: IntoValues,
{
    if vector.is_some_and(|(_, n)| n == 0) {
        return Err(PyValueError::new_err(
            "env: a vector environment needs at least one copy",
        ));
    }
    within_memory(
        runs_footprint(task, set, params, readmit, runs, checkpoint_every, kept),
        memory_limit,
    )?;
    let params = params.clone().check().map_err(param_error)?;
    let mut curves = Vec::with_capacity(runs);
    let mut steps = 0;
    // The flag only a callback raises (with its exception): Ctrl-C reaches
    // the environment itself, at its next reset.
    let stop = AtomicBool::new(false);
    for i in 0..runs {
        if feedback.is_halted() {
            break;
        }
        let mut rng = stream(seed, "learn/python", i as u64);
        let result = crate::stop::catch(|| {
            let mut evaluator = task.evaluator()?;
            let run = with_learner!(task, set, &params, readmit, |learner| {
                let curve = match vector {
                    None => budgeted_curve(
                        &mut StopEnv::new(task.env(), &stop, Some(feedback), i as u64),
                        &mut learner,
                        checkpoint_every,
                        &mut evaluator,
                        total_steps,
                        Some(feedback),
                        &mut rng,
                    )?,
                    Some((feed, copies)) => {
                        logged_run(&mut evaluator, total_steps, Some(feedback), |evaluator, ended| {
                            record_curve_vector_until(
                                &mut StopEnv::new(
                                    PyVecEnv::new(feed, copies, &task.env),
                                    &stop,
                                    Some(feedback),
                                    i as u64,
                                ),
                                &mut learner,
                                checkpoint_every,
                                evaluator,
                                &mut (),
                                &mut rng,
                                ended,
                            )
                        })?
                    }
                };
                kept.put(i, &learner.table);
                (curve, learner.steps_done())
            });
            Ok::<_, RunError>(run)
        });
        if let Some(e) = task.env.take_error().or_else(|| feedback.take_error()) {
            return Err(e);
        }
        let (curve, s) = result
            .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("the run was cancelled"))?
            .map_err(run_error)?;
        steps += s;
        curves.push(curve);
    }
    Ok((curves, steps))
}
