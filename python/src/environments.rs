//! Figure 8 on Python (Gymnasium) environments: the experiment crate's
//! results directory, runner and report, with the tasks built here from the
//! environments the caller gives ([`figure8::open_given`]).
//!
//! The configuration is the experiment's own (a `[gymnasium]` section says
//! how the environments are learned and scored), read and checked by the
//! same code as every other front door's; this module only turns Python
//! objects into tasks. The environments are stepped one job at a time (they
//! are Python objects, and a job's results do not depend on the schedule),
//! on a worker thread, while the calling thread checks for Ctrl-C (then no
//! further job starts, and the jobs in flight finish); an environment's own
//! exception stops the run and reaches the caller (see [`crate::foreign`]).

use std::cell::OnceCell;
use std::path::PathBuf;

use action_transfer::action_set::ActionSet;
use action_transfer::env::ObservationSpace;
use action_transfer::error::RunError;
use action_transfer::experiment::config::{CheckedConfig, Config, check_task_name};
use action_transfer::experiment::{self, DirStore, PaperProtocol, Plan, Protocol, Shard, StoreError, Watch};
use action_transfer::learn::LearningCurve;
use action_transfer_experiments::figure8::domain::{
    DomainTasks, Gymnasium, Loaded, gymnasium, gymnasium_checks, gymnasium_description, gymnasium_protocol,
    stored_auxiliary_sets,
};
use action_transfer_experiments::figure8::{self, Experiment, config_text, quick_overrides, run_to_end};
use action_transfer_experiments::io::one_line;
use anyhow::anyhow;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::api::{TaskSpec, check_sizes, foreign_task, obs_space};
use crate::experiment::{Watched, shard_of, watched_run};
use crate::foreign::{EvalSpec, PyTask, Representation};
use crate::sets::ActionSpace;

/// The checked configuration of an experiment on environments named
/// `primary` and `auxiliary`: `config` (default: the shipped
/// `experiments/figure8-gymnasium.toml`, or its built-in copy), `--quick`'s
/// overrides, then `overrides`, then the names.
fn configuration(
    config: Option<PathBuf>,
    quick: bool,
    overrides: Vec<(String, String)>,
    primary: &str,
    auxiliary: &[String],
) -> anyhow::Result<CheckedConfig> {
    let (text, source) = config_text(config.as_deref(), &Gymnasium)?;
    let mut all = if quick {
        quick_overrides(&Gymnasium)
    } else {
        Vec::new()
    };
    all.extend(overrides);
    for name in std::iter::once(primary).chain(auxiliary.iter().map(String::as_str)) {
        check_task_name(name)?;
    }
    // Checked names need no escaping as TOML strings.
    let quoted: Vec<String> = auxiliary.iter().map(|n| format!("\"{n}\"")).collect();
    all.push(("primary".into(), format!("\"{primary}\"")));
    all.push(("auxiliary".into(), format!("[{}]", quoted.join(", "))));
    let config = Config::parse(&text, &all, &source.name())?.with_quick(quick);
    if config.gymnasium.is_none() {
        return Err(anyhow!(
            "{}: figure8 on environments needs a config with a [gymnasium] section (as experiments/figure8-gymnasium.toml has)",
            source.name()
        ));
    }
    Ok(config)
}

/// The checked configuration of an experiment on environments, as JSON:
/// what the Python wrapper reads (`gymnasium.bounds`, the scoring episodes)
/// before it wraps the environments.
#[pyfunction]
#[pyo3(signature = (primary, auxiliary, config=None, quick=false, overrides=Vec::new()))]
pub fn environments_config(
    primary: &str,
    auxiliary: Vec<String>,
    config: Option<PathBuf>,
    quick: bool,
    overrides: Vec<(String, String)>,
) -> PyResult<String> {
    crate::stop::guarded("figure8", || {
        let config = configuration(config, quick, overrides, primary, &auxiliary)
            .map_err(|e| PyValueError::new_err(one_line(&e)))?;
        Ok(serde_json::to_string(&*config).expect("a config serialises"))
    })
}

/// Runs (or continues) Figure 8 on Python environments into `output`;
/// returns summary.json's text when the experiment is complete, else
/// `None`. `envs` are the primary and the auxiliary environments, in
/// order, named by `names`; `eval_env` scores the primary's greedy
/// policies; `descriptions` describe the environments (stored as their
/// `maps/NAME.txt`, so a directory continues only with the same ones); the
/// observations are `Discrete(n_states)` or `Box(low, high)`.
#[pyfunction]
#[pyo3(signature = (output, envs, names, eval_env, space, descriptions, config=None, quick=false,
    overrides=Vec::new(), shard=None, n_states=None, low=None, high=None, progress=true))]
#[allow(clippy::too_many_arguments)]
pub fn figure8_environments(
    py: Python<'_>,
    output: PathBuf,
    envs: Vec<Bound<'_, PyAny>>,
    names: Vec<String>,
    eval_env: Bound<'_, PyAny>,
    space: ActionSpace,
    descriptions: Vec<String>,
    config: Option<PathBuf>,
    quick: bool,
    overrides: Vec<(String, String)>,
    shard: Option<(usize, usize)>,
    n_states: Option<usize>,
    low: Option<Vec<f64>>,
    high: Option<Vec<f64>>,
    progress: bool,
) -> PyResult<Option<String>> {
    crate::stop::guarded("figure8", || {
        if envs.len() < 2 || envs.len() != names.len() || envs.len() != descriptions.len() {
            return Err(PyValueError::new_err(
                "auxiliary: give a primary and at least one auxiliary environment, each named and described",
            ));
        }
        let shard = shard_of(shard)?;
        let config = configuration(config, quick, overrides, &names[0], &names[1..])
            .map_err(|e| PyValueError::new_err(one_line(&e)))?;
        let obs = obs_space(n_states, low, high, None)?;
        let g = gymnasium(&config);
        let tiles_per_dim = match (&obs, g.tiles_per_dim.as_slice()) {
            (ObservationSpace::Box(b), &[one]) => vec![one; b.dim()],
            (ObservationSpace::Box(b), many) if many.len() != b.dim() => {
                return Err(PyValueError::new_err(format!(
                    "gymnasium.tiles_per_dim: {} counts for a Box of {} dimensions (give one for all, or one per dimension)",
                    many.len(),
                    b.dim()
                )));
            }
            (_, many) => many.to_vec(),
        };
        check_sizes(
            &obs,
            space.space.len(),
            config.learner.state_tiling.tilings,
            &tiles_per_dim,
            g.region_cells,
        )?;
        let setup = Setup {
            envs: &envs,
            names: &names,
            eval_env: &eval_env,
            space: &space,
            obs: obs.clone(),
            tiles_per_dim,
        };
        // The environments' error slots, kept beside the boxed tasks.
        let raised: OnceCell<Raised> = OnceCell::new();
        let load = |stored: &CheckedConfig| -> anyhow::Result<Loaded> {
            let loaded = match obs {
                ObservationSpace::Discrete(_) => setup.load::<usize>(stored, &raised),
                ObservationSpace::Box(_) => setup.load::<Vec<f64>>(stored, &raised),
                ObservationSpace::Features(_) => unreachable!("figure8 takes no feature hook"),
            };
            loaded.map_err(|e| anyhow!("{e}"))
        };
        let experiment = figure8::open_given(config, &output, shard, descriptions, &load)
            .map_err(|e| PyValueError::new_err(one_line(&e)))?;
        let stop = std::sync::atomic::AtomicBool::new(false);
        // The runner works on a thread of its own while this one, holding the
        // interpreter between waits, checks for Ctrl-C: then no further job
        // starts, and the jobs in flight finish.
        let watched = Watched::new(&stop, progress);
        let outcome = watched_run(py, "figure8", &watched, || {
            run_to_end(&experiment, shard, &watched)
        });
        if let Some(e) = raised.get().and_then(|raised| raised()) {
            return Err(e);
        }
        let complete = outcome?.map_err(|e| PyRuntimeError::new_err(one_line(&e)))?;
        if !complete {
            return Ok(None);
        }
        let text = std::fs::read_to_string(experiment.store.path("summary.json"))
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read summary.json: {e}")))?;
        Ok(Some(text))
    })
}

/// Takes the exception an environment raised, if any.
type Raised = Box<dyn Fn() -> Option<PyErr>>;

/// What the tasks are built from.
struct Setup<'a, 'py> {
    envs: &'a [Bound<'py, PyAny>],
    names: &'a [String],
    eval_env: &'a Bound<'py, PyAny>,
    space: &'a ActionSpace,
    obs: ObservationSpace,
    tiles_per_dim: Vec<usize>,
}

impl Setup<'_, '_> {
    /// The tasks, over observations `O`, with the protocol of the stored
    /// configuration.
    /// `raised` gets the tasks' error slots.
    fn load<O: Representation>(&self, stored: &CheckedConfig, raised: &OnceCell<Raised>) -> PyResult<Loaded> {
        let g = gymnasium(stored);
        let task = |i: usize, eval: Option<EvalSpec>| -> PyResult<PyTask<O>> {
            let mut task = foreign_task::<O>(TaskSpec {
                env: &self.envs[i],
                obs: self.obs.clone(),
                space: self.space,
                gamma: g.gamma,
                relevance_samples: g.relevance_samples,
                seed: stored.seed,
                eval,
                tiles_per_dim: self.tiles_per_dim.clone(),
                region_cells: g.region_cells,
                value_range: None,
            })?;
            let name = if i == 0 {
                "primary".to_string()
            } else {
                format!("auxiliary[{:?}]", self.names[i])
            };
            task.env = task.env.named(name);
            Ok(task)
        };
        let primary = task(
            0,
            Some(EvalSpec {
                env: self.eval_env.clone().unbind(),
                episodes: g.eval_episodes,
                seed: g.eval_seed,
                horizon: g.eval_horizon,
                name: "eval_env".into(),
                success: std::sync::Arc::new(crate::foreign::Success::Info),
            }),
        )?;
        let auxiliary = (1..self.envs.len())
            .map(|i| {
                let t = task(i, None)?;
                // An auxiliary task only ever runs its auxiliary run, whose
                // visits are its relevance.
                t.record(true);
                Ok(t)
            })
            .collect::<PyResult<Vec<_>>>()?;
        let envs: Vec<_> = std::iter::once(&primary)
            .chain(&auxiliary)
            .map(|t| t.env.clone())
            .collect();
        let _ = raised.set(Box::new(move || envs.iter().find_map(|e| e.take_error())));
        let protocol = gymnasium_protocol(stored, primary, auxiliary);
        Ok(Loaded {
            tasks: Box::new(EnvTasks(Recording(protocol))),
            space: (*self.space.space).clone(),
            optimum: None,
        })
    }
}

/// The paper's protocol on Python environments, recording the primary's
/// visits while O's long run on it counts relevance (and only then).
struct Recording<O: Representation>(PaperProtocol<PyTask<O>>);

impl<O: Representation> Protocol for Recording<O> {
    type Set = ActionSet;

    fn full_set(&self) -> ActionSet {
        self.0.full_set()
    }

    fn own_set(&self) -> Result<ActionSet, RunError> {
        self.0.primary.record(true);
        let set = self.0.own_set();
        self.0.primary.record(false);
        set
    }

    fn transfer(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(ActionSet, ActionSet), RunError> {
        self.0.transfer(aux, progress)
    }

    fn random_subset(&self, aux: usize, like: &ActionSet) -> Result<ActionSet, RunError> {
        self.0.random_subset(aux, like)
    }

    fn primary_run(
        &self,
        curve: experiment::CurveId,
        set: &ActionSet,
        run: usize,
    ) -> Result<LearningCurve, RunError> {
        self.0.primary_run(curve, set, run)
    }

    fn to_stored(&self, set: &ActionSet) -> ActionSet {
        self.0.to_stored(set)
    }

    fn read_stored(&self, stored: ActionSet) -> Result<ActionSet, RunError> {
        self.0.read_stored(stored)
    }
}

/// The loaded tasks of an experiment on Python environments.
struct EnvTasks<O: Representation>(Recording<O>);

impl<O: Representation> EnvTasks<O> {
    fn tasks(&self) -> impl Iterator<Item = &PyTask<O>> {
        std::iter::once(&self.0.0.primary).chain(&self.0.0.auxiliary)
    }
}

/// Stops the runner once an environment has raised (or Ctrl-C was
/// pressed): no further job starts.
struct Poisoned<'a, O: Representation> {
    tasks: &'a EnvTasks<O>,
    watch: &'a dyn Watch,
}

impl<O: Representation> Watch for Poisoned<'_, O> {
    fn start(&self, auxiliary: usize, runs: usize) {
        self.watch.start(auxiliary, runs);
    }

    fn auxiliary_episodes(&self, aux: usize, episodes: u64, seconds: f64) {
        self.watch.auxiliary_episodes(aux, episodes, seconds);
    }

    fn auxiliary_solved(&self, aux: usize) {
        self.watch.auxiliary_solved(aux);
    }

    fn run_done(&self, seconds: f64) {
        self.watch.run_done(seconds);
    }

    fn cancelled(&self) -> bool {
        self.watch.cancelled() || self.tasks.tasks().any(|t| t.env.poisoned())
    }
}

impl<O: Representation> DomainTasks for EnvTasks<O> {
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError> {
        // One job at a time: the environments are Python objects, stepped
        // by whichever thread holds the interpreter.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .map_err(|e| {
                StoreError::from(RunError::from(action_transfer::error::ParamError::new(
                    "threads",
                    format!("cannot start a worker thread: {e}"),
                )))
            })?;
        let watch = Poisoned { tasks: self, watch };
        pool.install(|| experiment::execute(plan, &self.0, store, shard, &watch))
    }

    fn description(&self, exp: &Experiment) -> String {
        gymnasium_description(exp)
    }

    fn checks(&self, exp: &Experiment) -> String {
        gymnasium_checks(exp)
    }

    fn auxiliary_sets(&self, aux: usize) -> anyhow::Result<Vec<ActionSet>> {
        stored_auxiliary_sets(&self.0, aux, true)
    }

    fn footprint(
        &self,
        config: &action_transfer::experiment::config::Config,
    ) -> Result<action_transfer::experiment::memory::Footprint, action_transfer::error::ConfigError> {
        action_transfer::experiment::memory::paper_protocol(&self.0.0, config.readmit.is_some())
    }
}
