//! Any Python (Gymnasium) environment as a library [`Environment`] and
//! [`Task`]: the Rust learner steps it through `env.reset` / `env.step`.
//!
//! * **Observations**: `Discrete(n)` (an index; `Q` is a [`QTable`], RTP's
//!   `F` fixed states), a bounded `Box` (a point; `Q` is a [`TiledQ`],
//!   tiles3 over the box with `tiles_per_dim` tiles per dimension and
//!   tiling, and `F` cells of a grid over the box, [`BoxRegions`]), or
//!   features (the `k` active indices in `0..n` that the user's hook
//!   computed in Python; `Q` a [`TiledQ`] over [`ActiveFeatures`], `F` a
//!   set of features held by an observation's first, [`FixedFeatures`]).
//! * **Seeding**: the first `reset` of a run passes `seed=` drawn from the
//!   run's stream (Gymnasium seeds its `np_random` there), later ones none;
//!   a run is reproducible from its seed when the environment is.
//! * **Relevance** is counted over the observations the auxiliary run
//!   visited (the states it acted in; for a `Box`, a uniform reservoir
//!   sample of them): a foreign task has no list of its states.
//! * **Checked**: every observation must be in the observation space as
//!   declared (a `Box` point with no NaN and inside its bounds exactly,
//!   with no tolerance and no clipping; a `Discrete` index below `n`), and
//!   every reward finite with `|r| / (1 - gamma)` within the library's
//!   value bound [`MAX_VALUE_BOUND`] (the bound a JSON MDP's rewards must
//!   keep); otherwise a `ValueError` names the environment argument
//!   (`env` or `eval_env`), the call, the step and the episode.
//! * **Errors**: an exception raised by the environment (or a signal
//!   handler: `KeyboardInterrupt`, checked at every `reset`) is kept with
//!   its traceback, the run is cancelled at once ([`crate::stop::bail`]),
//!   and the entry point raises the original exception.
//! * **Evaluation** (learning curves): the mean undiscounted return of
//!   greedy episodes on a separate evaluation environment, episode `i`
//!   reset with `seed = eval_seed + i`, so every action set faces the same
//!   start states (common random numbers).

use std::sync::{Arc, Mutex};

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyByteArray, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple, PyType};
use rand::{RngExt, SeedableRng};

use action_transfer::action_set::ActionSet;
use action_transfer::env::{BoxSpace, Environment, ObservationSpace, Step, VectorEnvironment, VectorStep};
use action_transfer::error::EnvError;
use action_transfer::error::{ParamError, RunError};
use action_transfer::learn::{
    ActionValues, ActiveFeatures, Evaluator, QLearning, QTable, StateTiles, Task, TiledQ,
};
use action_transfer::mdp::{ActionSpace, MAX_VALUE_BOUND};
use action_transfer::rng::Stream;
use action_transfer::transfer::{
    BoxRegions, ExactSolutions, FixedFeatures, FixedSet, FixedStates, Perturbable,
};

/// An observation read from Python.
pub trait Obs: Clone + Send + Sync + 'static {
    /// The argument a bad observation is blamed on, when it is not the
    /// environment itself (`features`: the hook computed it).
    const ARGUMENT: Option<&'static str> = None;
    /// Reads one observation, or says what is wrong with it (completing
    /// "the observation ...": "is 7, not in Discrete(6)").
    fn extract(obj: &Bound<'_, PyAny>, space: &ObservationSpace) -> Result<Self, String>;
    /// A placeholder observation of the space (before the first reset).
    fn placeholder(space: &ObservationSpace) -> Self;
    /// Records a visited observation.
    fn record(visited: &mut Visited<Self>, observation: &Self);
    /// The recorded observations, for relevance.
    fn points(visited: &Visited<Self>) -> Vec<Self>;
}

/// A number for a message: `1e308` rather than 309 digits.
fn number(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-5..1e15).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// numpy's `ndarray` and `bool_` types, looked up once.
static NDARRAY: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMPY_BOOL: PyOnceLock<Py<PyType>> = PyOnceLock::new();
/// `numbers.Real`: Python's real numbers (numpy's registered among them).
static REAL: PyOnceLock<Py<PyType>> = PyOnceLock::new();
/// The package's `EnvOutputError` (see [`PyEnv::relabelled`]).
static OUTPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Whether `obj` is an instance of the type `module.name` (false if that
/// cannot be imported).
fn instance_of(obj: &Bound<'_, PyAny>, cell: &PyOnceLock<Py<PyType>>, module: &str, name: &str) -> bool {
    cell.import(obj.py(), module, name)
        .is_ok_and(|t| obj.is_instance(t).unwrap_or(false))
}

fn is_array(obj: &Bound<'_, PyAny>) -> bool {
    instance_of(obj, &NDARRAY, "numpy", "ndarray")
}

/// `obj` for a message: a string or an array by its `repr` (`'False'`,
/// `array([1.])`), anything else as it prints, cut to 200 characters.
fn shown(obj: &Bound<'_, PyAny>) -> String {
    let text = if obj.is_instance_of::<PyString>() || is_array(obj) {
        obj.repr().map(|r| r.to_string())
    } else {
        obj.str().map(|r| r.to_string())
    };
    let text = text.unwrap_or_else(|_| format!("a {}", type_name(obj)));
    match text.char_indices().nth(200) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text,
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "object".into(), |n| n.to_string())
}

/// What `step` or `reset` returned, for a message when it is not the
/// tuple it should be: `a tuple of 4 items`, `a list of 5 items`, `None`.
fn result_shown(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(t) = obj.cast::<PyTuple>() {
        format!("a tuple of {} items", t.len())
    } else if let Ok(l) = obj.cast::<PyList>() {
        format!("a list of {} items", l.len())
    } else {
        shown(obj)
    }
}

/// A flag (`terminated`, `truncated`): a Python bool or a numpy `bool_`,
/// as Gymnasium's API has it; anything else (the string `"False"`, which is
/// true; a 0-d or longer array) says what it is, completing "the
/// terminated flag ...".
fn flag_of(obj: &Bound<'_, PyAny>) -> Result<bool, String> {
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(b.is_true());
    }
    if instance_of(obj, &NUMPY_BOOL, "numpy", "bool_") {
        return obj
            .is_truthy()
            .map_err(|_| format!("is {}, not a bool", shown(obj)));
    }
    Err(format!("is {}, not a bool", shown(obj)))
}

/// A reward: a real number (a Python `int` or `float`, a numpy integer or
/// floating scalar or 0-d array, any `numbers.Real`), not a bool, an array
/// of numbers or a string, completing "the reward ..." otherwise. (Its
/// size is checked by [`reward_problem`].)
fn reward_of(obj: &Bound<'_, PyAny>) -> Result<f64, String> {
    // `float` (numpy's float64 among them), then `int`, read at once.
    if obj.is_instance_of::<PyFloat>() {
        return obj
            .extract()
            .map_err(|_| format!("is {}, not a number", shown(obj)));
    }
    let is_bool = obj.is_instance_of::<PyBool>() || instance_of(obj, &NUMPY_BOOL, "numpy", "bool_");
    if is_bool {
        return Err(format!("is {}, a bool, not a number", shown(obj)));
    }
    let number = if obj.is_instance_of::<PyInt>() {
        true
    } else if is_array(obj) {
        let zero_d = obj
            .getattr("ndim")
            .and_then(|d| d.extract::<usize>())
            .is_ok_and(|d| d == 0);
        let kind: String = obj
            .getattr("dtype")
            .and_then(|d| d.getattr("kind"))
            .and_then(|k| k.extract())
            .unwrap_or_default();
        zero_d && matches!(kind.as_str(), "i" | "u" | "f")
    } else {
        instance_of(obj, &REAL, "numbers", "Real")
    };
    if !number {
        return Err(format!("is {}, not a number", shown(obj)));
    }
    obj.extract()
        .map_err(|_| format!("is {}, too large for a float", shown(obj)))
}

impl Obs for usize {
    fn extract(obj: &Bound<'_, PyAny>, space: &ObservationSpace) -> Result<Self, String> {
        let n = space.n().expect("discrete");
        match obj.extract::<usize>() {
            Ok(s) if s < n => Ok(s),
            _ => Err(format!("is {}, not in Discrete({n})", shown(obj))),
        }
    }

    fn placeholder(_: &ObservationSpace) -> Self {
        0
    }

    fn record(visited: &mut Visited<Self>, &s: &Self) {
        if let Some(m) = visited.marks.get_mut(s) {
            *m = true;
        }
    }

    fn points(visited: &Visited<Self>) -> Vec<Self> {
        (0..visited.marks.len()).filter(|&s| visited.marks[s]).collect()
    }
}

impl Obs for Vec<f64> {
    /// A `Box` point: `dim` numbers, none NaN, each within its bounds
    /// exactly (as Gymnasium's `Box.contains` checks, with no tolerance:
    /// tile coding and RTP's regions cover `[low, high]`, and a point
    /// outside would be clipped into the edge tiles silently).
    fn extract(obj: &Bound<'_, PyAny>, space: &ObservationSpace) -> Result<Self, String> {
        let b = space.as_box().expect("a box");
        let unreadable = || {
            // An array of another shape says so, as the package's check of
            // a Box of several dimensions does (`_checks.box_observation`).
            match obj.getattr("shape").and_then(|s| s.extract::<Vec<usize>>()) {
                Ok(shape) if is_array(obj) && shape != [b.dim()] => {
                    format!("has shape {}, not the Box's ({},)", shape_text(&shape), b.dim())
                }
                _ => format!("is {}, not a list of numbers", shown(obj)),
            }
        };
        if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() {
            return Err(unreadable());
        }
        let list = match obj.hasattr("tolist") {
            Ok(true) => obj.call_method0("tolist").map_err(|_| unreadable())?,
            _ => obj.clone(),
        };
        let x: Vec<f64> = list.extract().map_err(|_| unreadable())?;
        if x.len() != b.dim() {
            return Err(format!(
                "has {} numbers, for a Box of {} dimensions",
                x.len(),
                b.dim()
            ));
        }
        for (i, &v) in x.iter().enumerate() {
            if v.is_nan() {
                return Err(format!("has NaN in dimension {i}"));
            }
            let (low, high) = (b.low[i], b.high[i]);
            if !(low..=high).contains(&v) {
                let (side, bound) = if v < low {
                    ("below the lower", low)
                } else {
                    ("above the upper", high)
                };
                return Err(format!(
                    "is outside the observation space: dimension {i} is {}, {side} bound {} \
                     (observations are not clipped: give bounds= to clip them into a Box of your \
                     choosing, clip them in the environment, or declare a Box that holds them)",
                    number(v),
                    number(bound)
                ));
            }
        }
        Ok(x)
    }

    fn placeholder(space: &ObservationSpace) -> Self {
        space.as_box().expect("a box").low.clone()
    }

    fn record(visited: &mut Visited<Self>, x: &Self) {
        visited.sample(x);
    }

    fn points(visited: &Visited<Self>) -> Vec<Self> {
        visited.samples.clone()
    }
}

/// The active feature indices a `features` hook computed from an
/// observation: exactly `active` of them, each below `n`.
impl Obs for Vec<u32> {
    const ARGUMENT: Option<&'static str> = Some("features");

    fn extract(obj: &Bound<'_, PyAny>, space: &ObservationSpace) -> Result<Self, String> {
        let ObservationSpace::Features(f) = space else {
            unreachable!("features are read over a feature space")
        };
        let (n, k) = (f.n(), f.active());
        let unreadable = || {
            format!(
                "gives features {}, not a list of {k} indices in 0..{n}",
                shown(obj)
            )
        };
        // Bytes and strings are sequences of numbers (or of characters), and
        // bools are integers to Python: none is a list of indices.
        let text = obj.is_instance_of::<PyString>()
            || obj.is_instance_of::<PyBytes>()
            || obj.is_instance_of::<PyByteArray>();
        if text {
            return Err(unreadable());
        }
        let list = match obj.hasattr("tolist") {
            Ok(true) => obj.call_method0("tolist").map_err(|_| unreadable())?,
            _ => obj.clone(),
        };
        let items: Vec<Bound<'_, PyAny>> = list.extract().map_err(|_| unreadable())?;
        let indices: Vec<i64> = items
            .iter()
            .map(|i| match i.is_instance_of::<PyBool>() {
                true => None,
                false => i.extract().ok(),
            })
            .collect::<Option<_>>()
            .ok_or_else(unreadable)?;
        if indices.len() != k {
            return Err(format!(
                "gives {} feature indices, not the {k} the features were declared with",
                indices.len()
            ));
        }
        indices
            .iter()
            .map(|&i| {
                u32::try_from(i)
                    .ok()
                    .filter(|&u| (u as usize) < n)
                    .ok_or_else(|| format!("gives feature index {i}, outside 0..{n}"))
            })
            .collect()
    }

    fn placeholder(space: &ObservationSpace) -> Self {
        match space {
            ObservationSpace::Features(f) => vec![0; f.active()],
            _ => unreachable!("features are read over a feature space"),
        }
    }

    fn record(visited: &mut Visited<Self>, x: &Self) {
        visited.sample(x);
    }

    fn points(visited: &Visited<Self>) -> Vec<Self> {
        visited.samples.clone()
    }
}

/// A shape as Python writes it: `(2, 3)`, `(6,)`, `()`.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// What is wrong with a reward for the learner, completing "the reward
/// ...": not a number, not finite, or beyond the library's value bound
/// [`MAX_VALUE_BOUND`] over `1 - gamma` (the bound a JSON MDP's rewards
/// must keep); None for a reward it can take.
fn reward_problem(reward: f64, gamma: f64) -> Option<String> {
    if reward.is_nan() {
        return Some("is NaN, not a number".into());
    }
    if reward.is_infinite() {
        return Some(format!("is {reward}, not finite"));
    }
    let bound = reward.abs() / (1.0 - gamma);
    (bound > MAX_VALUE_BOUND).then(|| {
        format!(
            "is {}: with gamma {gamma} it bounds the values by |reward| / (1 - gamma) = {}, over the limit of {} \
             (scale the rewards down)",
            number(reward),
            number(bound),
            number(MAX_VALUE_BOUND)
        )
    })
}

/// The observations a run acted in: marks per state (`Discrete`) or a
/// reservoir sample (`Box`, features).
#[derive(Debug)]
pub struct Visited<O> {
    marks: Vec<bool>,
    samples: Vec<O>,
    seen: u64,
    cap: usize,
    rng: Stream,
}

impl<O: Clone> Visited<O> {
    /// Offers `x` to the reservoir: after `seen` offers, each is held with
    /// probability `cap / seen`.
    fn sample(&mut self, x: &O) {
        self.seen += 1;
        if self.samples.len() < self.cap {
            self.samples.push(x.clone());
        } else {
            let j = self.rng.random_range(0..self.seen);
            if (j as usize) < self.cap {
                self.samples[j as usize] = x.clone();
            }
        }
    }
}

/// What the environment copies share: the first error, and the visits.
#[derive(Debug)]
pub struct Shared<O> {
    /// The exception that poisoned the environment.
    pub error: Option<PyErr>,
    /// Whether to record visits.
    pub record: bool,
    /// The visits.
    pub visited: Visited<O>,
}

impl<O> Shared<O> {
    fn poison(&mut self, e: PyErr) {
        self.error.get_or_insert(e);
    }
}

/// A Python environment as an [`Environment`] (see the module docs).
#[derive(Debug)]
pub struct PyEnv<O> {
    env: Py<PyAny>,
    reset_fn: Py<PyAny>,
    step_fn: Py<PyAny>,
    space: ObservationSpace,
    actions: Arc<ActionSpace>,
    gamma: f64,
    seeded: bool,
    current: O,
    /// The argument the environment was given as (`env`, `eval_env`), for
    /// messages.
    name: String,
    /// Whether it scores greedy policies (its episodes are "scoring
    /// episodes" in messages).
    scoring: bool,
    /// Resets of this copy so far (the current episode, from 1).
    episode: u64,
    /// Steps of the current episode so far.
    step: u64,
    /// Shared with every copy and the evaluator.
    pub shared: Arc<Mutex<Shared<O>>>,
}

impl<O: Clone> Clone for PyEnv<O> {
    fn clone(&self) -> Self {
        Python::attach(|py| Self {
            env: self.env.clone_ref(py),
            reset_fn: self.reset_fn.clone_ref(py),
            step_fn: self.step_fn.clone_ref(py),
            space: self.space.clone(),
            actions: Arc::clone(&self.actions),
            gamma: self.gamma,
            seeded: false,
            current: self.current.clone(),
            name: self.name.clone(),
            scoring: self.scoring,
            episode: 0,
            step: 0,
            shared: Arc::clone(&self.shared),
        })
    }
}

impl<O: Obs> PyEnv<O> {
    /// Wraps `env`; `relevance_samples` bounds the reservoir of a `Box`.
    pub fn new(
        env: &Bound<'_, PyAny>,
        space: ObservationSpace,
        actions: Arc<ActionSpace>,
        gamma: f64,
        relevance_samples: usize,
        seed: u64,
    ) -> PyResult<Self> {
        let marks = vec![false; space.n().unwrap_or(0)];
        Ok(Self {
            reset_fn: env.getattr("reset")?.unbind(),
            step_fn: env.getattr("step")?.unbind(),
            env: env.clone().unbind(),
            current: O::placeholder(&space),
            space,
            actions,
            gamma,
            seeded: false,
            name: "env".into(),
            scoring: false,
            episode: 0,
            step: 0,
            shared: Arc::new(Mutex::new(Shared {
                error: None,
                record: false,
                visited: Visited {
                    marks,
                    samples: Vec::new(),
                    seen: 0,
                    cap: relevance_samples,
                    rng: action_transfer::rng::stream(seed, "python/relevance-sample", 0),
                },
            })),
        })
    }

    /// The same environment, named `name` in messages (`auxiliary["weak"]`).
    pub fn named(self, name: String) -> Self {
        Self { name, ..self }
    }

    /// The same environment as the evaluator's, named `name` in messages.
    fn for_scoring(self, name: String) -> Self {
        Self {
            name,
            scoring: true,
            ..self
        }
    }

    /// Takes the exception that poisoned the environment, if any.
    pub fn take_error(&self) -> Option<PyErr> {
        self.shared.lock().expect("not poisoned").error.take()
    }

    /// Whether an exception of the environment (or Ctrl-C) has cancelled
    /// its runs.
    pub fn poisoned(&self) -> bool {
        self.shared.lock().expect("not poisoned").error.is_some()
    }

    fn poison(&self, e: PyErr) {
        self.shared.lock().expect("not poisoned").poison(e);
    }

    fn call_reset(&mut self, seed: Option<u64>) -> PyResult<O> {
        self.episode += 1;
        self.step = 0;
        self.attached(|env, py| {
            py.check_signals()?;
            let kwargs = PyDict::new(py);
            if let Some(seed) = seed {
                kwargs.set_item("seed", seed)?;
            }
            let out = env.reset_fn.bind(py).call((), Some(&kwargs))?;
            let out = env.result(&out, 2, "(observation, info)")?;
            O::extract(&out.get_item(0)?, &env.space).map_err(|e| env.bad("observation", &e))
        })
    }

    /// Runs `call` (a call of the environment, with what it returned read)
    /// with the interpreter; its error comes back relabelled
    /// ([`PyEnv::relabelled`]), and a panic in it (PyO3 resumes one when
    /// the environment raised `PanicException`) as a `RuntimeError` naming
    /// the environment and the call.
    fn attached<R>(&mut self, call: impl FnOnce(&Self, Python<'_>) -> PyResult<R>) -> PyResult<R> {
        let env = &*self;
        crate::stop::calling(
            || format!("{}: {}", env.name, env.at()),
            || Python::attach(|py| call(env, py).map_err(|e| env.relabelled(py, e))),
        )
    }

    /// `e`, or for the package's `EnvOutputError` (an output the package's
    /// wrappers found wrong in Python, such as an observation of another
    /// shape than its `Box`) a `ValueError` that says where, as [`PyEnv::bad`]
    /// does, naming the environment.
    fn relabelled(&self, py: Python<'_>, e: PyErr) -> PyErr {
        match output_error(py, &e) {
            Some((Some(what), problem, _)) => self.bad_of(&self.name, &what, &problem),
            Some((None, problem, _)) => {
                pyo3::exceptions::PyValueError::new_err(format!("{}: {} {problem}", self.name, self.at()))
            }
            None => e,
        }
    }

    /// The tuple of `len` items that a call returned (`form` spells it),
    /// or a `ValueError` saying what came instead.
    fn result<'py>(&self, out: &Bound<'py, PyAny>, len: usize, form: &str) -> PyResult<Bound<'py, PyTuple>> {
        match out.cast::<PyTuple>() {
            Ok(t) if t.len() == len => Ok(t.clone()),
            _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
                "{}: {} returned {}, not {form}",
                self.name,
                self.at(),
                result_shown(out)
            ))),
        }
    }

    /// Where the environment is: `env.step() at step 7 of episode 3`
    /// (`... of scoring episode 3` for the evaluator's).
    fn at(&self) -> String {
        let (name, episode) = (&self.name, self.episode);
        let kind = if self.scoring {
            "scoring episode"
        } else {
            "episode"
        };
        if self.step == 0 {
            format!("{name}.reset() of {kind} {episode}")
        } else {
            format!("{name}.step() at step {} of {kind} {episode}", self.step)
        }
    }

    /// `ValueError`: `env: the observation from env.step() at step 7 of
    /// episode 3 has NaN in dimension 0` (`features: ...` for what a
    /// feature hook computed).
    fn bad(&self, what: &str, problem: &str) -> PyErr {
        let name = O::ARGUMENT
            .filter(|_| what == "observation")
            .unwrap_or(&self.name);
        self.bad_of(name, what, problem)
    }

    /// [`PyEnv::bad`], blamed on the argument `name`.
    fn bad_of(&self, name: &str, what: &str, problem: &str) -> PyErr {
        pyo3::exceptions::PyValueError::new_err(format!("{name}: the {what} from {} {problem}", self.at()))
    }

    /// A reward the learner can take: finite, and within the value bound
    /// over `1 - gamma`, as a JSON MDP's rewards must be.
    fn reward_checked(&self, reward: f64) -> PyResult<f64> {
        match reward_problem(reward, self.gamma) {
            Some(problem) => Err(self.bad("reward", &problem)),
            None => Ok(reward),
        }
    }

    /// One step: what `env.step(action)` returned, each part checked (the
    /// five-tuple; the observation in its space; the reward a real number
    /// the learner can take; the flags bools).
    fn call_step(&mut self, action: usize) -> PyResult<(O, f64, bool, bool)> {
        self.call_step_judged(action, None)
            .map(|(observation, reward, terminated, truncated, _)| {
                (observation, reward, terminated, truncated)
            })
    }

    /// [`PyEnv::call_step`] that also judges, by `success`, whether the
    /// episode reached its goal if it ends at this step (`last`: the step
    /// cap ends it even when the environment does not): `Some(verdict)`
    /// there, where `verdict` is None when the rule cannot tell.
    #[allow(clippy::type_complexity)]
    fn call_step_judged(
        &mut self,
        action: usize,
        success: Option<(&Success, bool)>,
    ) -> PyResult<(O, f64, bool, bool, Option<Option<bool>>)> {
        self.step += 1;
        self.attached(|env, py| {
            let out = env.step_fn.bind(py).call1((action,))?;
            let out = env.result(&out, 5, "(observation, reward, terminated, truncated, info)")?;
            let observation =
                O::extract(&out.get_item(0)?, &env.space).map_err(|e| env.bad("observation", &e))?;
            let reward_obj = out.get_item(1)?;
            let reward = reward_of(&reward_obj).map_err(|e| env.bad("reward", &e))?;
            let reward = env.reward_checked(reward)?;
            let terminated = flag_of(&out.get_item(2)?).map_err(|e| env.bad("terminated flag", &e))?;
            let truncated = flag_of(&out.get_item(3)?).map_err(|e| env.bad("truncated flag", &e))?;
            let verdict = match success {
                Some((rule, last)) if last || terminated || truncated => {
                    let info = out.get_item(4)?;
                    Some(env.judged(rule, &reward_obj, terminated, truncated, &info)?)
                }
                _ => None,
            };
            Ok((observation, reward, terminated, truncated, verdict))
        })
    }

    /// Whether the episode that ended with this step's `reward`, flags and
    /// `info` reached its goal, by `rule` (see [`Success`]); None when the
    /// info has no success entry.
    fn judged(
        &self,
        rule: &Success,
        reward: &Bound<'_, PyAny>,
        terminated: bool,
        truncated: bool,
        info: &Bound<'_, PyAny>,
    ) -> PyResult<Option<bool>> {
        let py = info.py();
        match rule {
            Success::Rule(f) => {
                let verdict = f.bind(py).call1((reward, terminated, truncated, info))?;
                flag_of(&verdict).map(Some).map_err(|e| {
                    pyo3::exceptions::PyValueError::new_err(format!(
                        "success: must return True or False, found a result that {e}, for the last step of {}",
                        self.at()
                    ))
                })
            }
            Success::Info => {
                let Ok(info) = info.cast::<PyDict>() else {
                    return Ok(None);
                };
                for key in SUCCESS_KEYS {
                    if let Some(value) = info.get_item(key)? {
                        return success_flag_of(&value).map(Some).map_err(|e| {
                            pyo3::exceptions::PyValueError::new_err(format!(
                                "{}: info[\"{key}\"] from {} {e}",
                                self.name,
                                self.at()
                            ))
                        });
                    }
                }
                Ok(None)
            }
        }
    }
}

/// The entries of a step's `info` that say whether an episode reached its
/// goal, in the order they are read: Stable-Baselines3's, then the
/// common short form.
const SUCCESS_KEYS: [&str; 2] = ["is_success", "success"];

/// How the scoring episodes' success is judged, at each one's last step.
#[derive(Debug)]
pub enum Success {
    /// By the environment's `info["is_success"]` or `info["success"]`, a
    /// bool or a number 0 or 1; an episode whose last info has neither
    /// entry cannot be judged.
    Info,
    /// By a Python predicate `rule(reward, terminated, truncated, info)`
    /// returning a bool.
    Rule(Py<PyAny>),
}

/// A success entry of a step's info: a bool (Python's or numpy's), or a
/// real number that is 0 or 1 (as Gymnasium-Robotics reports `is_success`
/// as a float); completing "info[...] ..." otherwise.
fn success_flag_of(obj: &Bound<'_, PyAny>) -> Result<bool, String> {
    if let Ok(b) = flag_of(obj) {
        return Ok(b);
    }
    match reward_of(obj) {
        Ok(x) if x == 0.0 || x == 1.0 => Ok(x == 1.0),
        _ => Err(format!("is {}, not a bool or a number 0 or 1", shown(obj))),
    }
}

/// What the package's `EnvOutputError` `e` holds: the output it is about
/// (None for the whole result of the call), what is wrong with it
/// (completing "the {output} ..."), and the vector environment's copy, if
/// one; None for any other exception.
fn output_error(py: Python<'_>, e: &PyErr) -> Option<(Option<String>, String, Option<usize>)> {
    let class = OUTPUT_ERROR
        .import(py, "action_transfer._checks", "EnvOutputError")
        .ok()?;
    let value = e.value(py);
    if !value.is_instance(class).unwrap_or(false) {
        return None;
    }
    let what = value.getattr("what").ok()?.extract().ok()?;
    let problem = value.getattr("problem").ok()?.extract().ok()?;
    let copy = value.getattr("copy").ok()?.extract().ok()?;
    Some((what, problem, copy))
}

impl<O: Obs> Environment for PyEnv<O> {
    type Observation = O;
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn reset(&mut self, rng: &mut Stream) -> (O, ()) {
        if self.poisoned() {
            crate::stop::bail();
        }
        let seed = (!self.seeded).then(|| u64::from(rng.random::<u32>()));
        self.seeded = true;
        match self.call_reset(seed) {
            Ok(o) => {
                self.current = o.clone();
                (o, ())
            }
            Err(e) => {
                self.poison(e);
                crate::stop::bail();
            }
        }
    }

    fn step(&mut self, action: usize, _rng: &mut Stream) -> Step<O> {
        {
            let mut shared = self.shared.lock().expect("not poisoned");
            if shared.error.is_some() {
                drop(shared);
                crate::stop::bail();
            }
            if shared.record {
                O::record(&mut shared.visited, &self.current);
            }
        }
        match self.call_step(action) {
            Ok((observation, reward, terminated, truncated)) => {
                self.current = observation.clone();
                Step {
                    observation,
                    reward,
                    terminated,
                    truncated,
                    info: (),
                }
            }
            Err(e) => {
                self.poison(e);
                crate::stop::bail();
            }
        }
    }
}

/// Greedy evaluation on a Python environment (see the module docs).
#[derive(Debug)]
pub struct PyEvaluator<O> {
    env: PyEnv<O>,
    episodes: usize,
    seed: u64,
    horizon: usize,
    /// How success is judged; shared with the spec.
    success: Arc<Success>,
    /// The share of the last evaluation's scoring episodes that succeeded,
    /// over those that could be judged (None if none could).
    last_success: Option<f64>,
}

impl<O: Obs, Q: ActionValues<Observation = O>> Evaluator<Q> for PyEvaluator<O> {
    fn evaluate(&mut self, table: &Q) -> Result<f64, EnvError> {
        let failed = || EnvError::Failed("the evaluation environment failed".into());
        if self.env.poisoned() {
            return Err(failed());
        }
        let mut at = table.cursor();
        let mut total = 0.0;
        let (mut judged, mut succeeded) = (0usize, 0usize);
        let success = Arc::clone(&self.success);
        for i in 0..self.episodes {
            let mut observation = match self.env.call_reset(Some(self.seed + i as u64)) {
                Ok(o) => o,
                Err(e) => {
                    self.env.poison(e);
                    return Err(failed());
                }
            };
            for t in 0..self.horizon {
                let action = table.greedy_action(&observation, &mut at);
                match self
                    .env
                    .call_step_judged(action, Some((&success, t + 1 == self.horizon)))
                {
                    Ok((next, reward, terminated, truncated, verdict)) => {
                        total += reward;
                        if let Some(Some(ok)) = verdict {
                            judged += 1;
                            succeeded += usize::from(ok);
                        }
                        if terminated || truncated {
                            break;
                        }
                        observation = next;
                    }
                    Err(e) => {
                        self.env.poison(e);
                        return Err(failed());
                    }
                }
            }
        }
        self.last_success = (judged > 0).then(|| succeeded as f64 / self.episodes as f64);
        Ok(total / self.episodes as f64)
    }

    fn last_success(&self) -> Option<f64> {
        self.last_success
    }
}

/// How greedy policies of a foreign task are scored.
#[derive(Debug)]
pub struct EvalSpec {
    /// The evaluation environment.
    pub env: Py<PyAny>,
    /// Episodes per evaluation.
    pub episodes: usize,
    /// Seed of episode 0.
    pub seed: u64,
    /// Step cap per episode.
    pub horizon: usize,
    /// The argument it was given as, for messages: `eval_env`, or `env`
    /// when it is a copy of the training environment.
    pub name: String,
    /// How each scoring episode's success is judged.
    pub success: Arc<Success>,
}

/// A Python environment as a [`Task`] (see the module docs).
#[derive(Debug)]
pub struct PyTask<O> {
    /// The environment every run steps (runs share it: they run one after
    /// another).
    pub env: PyEnv<O>,
    /// Greedy evaluation, for learning curves.
    pub eval: Option<EvalSpec>,
    /// Tiles per tiling in each dimension of a `Box`.
    pub tiles_per_dim: Vec<usize>,
    /// Cells per dimension of RTP's regions over a `Box`.
    pub region_cells: usize,
    /// `[v_min, v_max]` if the user gave it.
    pub value_range: Option<(f64, f64)>,
}

impl<O: Obs> PyTask<O> {
    /// Turns recording of visited observations on or off.
    pub fn record(&self, on: bool) {
        self.env.shared.lock().expect("not poisoned").record = on;
    }

    fn py_evaluator(&self) -> Result<PyEvaluator<O>, RunError> {
        let spec = self
            .eval
            .as_ref()
            .ok_or_else(|| ParamError::new("eval_env", "learning curves need an evaluation environment"))?;
        let env = Python::attach(|py| {
            PyEnv::new(
                spec.env.bind(py),
                self.env.space.clone(),
                Arc::clone(&self.env.actions),
                self.env.gamma,
                0,
                0,
            )
        })
        .map_err(|e| RunError::Env(EnvError::Failed(e.to_string())))?;
        // The evaluator reports errors through the training environment's slot.
        let env = PyEnv {
            shared: Arc::clone(&self.env.shared),
            ..env
        }
        .for_scoring(spec.name.clone());
        Ok(PyEvaluator {
            env,
            episodes: spec.episodes,
            seed: spec.seed,
            horizon: spec.horizon,
            success: Arc::clone(&spec.success),
            last_success: None,
        })
    }

    fn relevance(&self) -> Vec<O> {
        O::points(&self.env.shared.lock().expect("not poisoned").visited)
    }
}

fn box_of<O>(env: &PyEnv<O>) -> &BoxSpace {
    env.space.as_box().expect("a box")
}

fn features_of<O>(env: &PyEnv<O>) -> ActiveFeatures {
    match &env.space {
        ObservationSpace::Features(f) => *f,
        _ => unreachable!("a feature task has a feature space"),
    }
}

/// What a foreign task of observations `Self` learns with: its `Q` and
/// RTP's `F` (see the module docs).
pub trait Representation: Obs {
    /// How `Q` is represented.
    type Q: ActionValues<Observation = Self, Cursor: Clone>;
    /// RTP's `F` over these observations.
    type Fixed: FixedSet<Self> + Clone;

    /// `Q = params.initial_q` over `set`.
    fn table(task: &PyTask<Self>, set: &ActionSet, params: &QLearning) -> Self::Q;

    /// One `F` with fraction `phi` and values in `range`.
    fn draw_fixed(
        task: &PyTask<Self>,
        phi: f64,
        range: (f64, f64),
        rng: &mut Stream,
    ) -> Result<Self::Fixed, ParamError>;
}

/// A state index: `Q` a [`QTable`], `F` fixed states.
impl Representation for usize {
    type Q = QTable;
    type Fixed = FixedStates;

    fn table(task: &PyTask<Self>, set: &ActionSet, params: &QLearning) -> QTable {
        let n = task.env.space.n().expect("discrete");
        QTable::new(
            &task.env.actions,
            n,
            set.actions(),
            &params.coding,
            params.initial_q,
        )
    }

    fn draw_fixed(
        task: &PyTask<Self>,
        phi: f64,
        range: (f64, f64),
        rng: &mut Stream,
    ) -> Result<FixedStates, ParamError> {
        Ok(FixedStates::draw(
            task.env.space.n().expect("discrete"),
            phi,
            range,
            rng,
        ))
    }
}

/// A point of a `Box`: `Q` a [`TiledQ`] with tiles `state_tiling.tile_width
/// / tiles_per_dim[i]` of dimension `i`'s range wide, `F` cells of a grid
/// over the box ([`BoxRegions`]).
impl Representation for Vec<f64> {
    type Q = TiledQ<Vec<f64>>;
    type Fixed = BoxRegions;

    fn table(task: &PyTask<Self>, set: &ActionSet, params: &QLearning) -> TiledQ<Vec<f64>> {
        let b = box_of(&task.env);
        let units: Vec<f64> = (0..b.dim())
            .map(|i| (b.high[i] - b.low[i]) / task.tiles_per_dim[i] as f64)
            .collect();
        let tiles = StateTiles::with_units(&params.state_tiling, b, &units);
        TiledQ::with_tiles(
            &task.env.actions,
            set.actions(),
            &params.coding,
            tiles,
            params.initial_q,
        )
    }

    fn draw_fixed(
        task: &PyTask<Self>,
        phi: f64,
        range: (f64, f64),
        rng: &mut Stream,
    ) -> Result<BoxRegions, ParamError> {
        let b = box_of(&task.env);
        BoxRegions::draw(b, &vec![task.region_cells; b.dim()], phi, range, rng)
    }
}

/// Observations turned into active features by the user's hook: `Q` a
/// [`TiledQ`] over [`ActiveFeatures`], RTP's `F` a set of features held by
/// an observation's first ([`FixedFeatures`]).
impl Representation for Vec<u32> {
    type Q = TiledQ<Vec<u32>, ActiveFeatures>;
    type Fixed = FixedFeatures;

    fn table(task: &PyTask<Self>, set: &ActionSet, params: &QLearning) -> Self::Q {
        TiledQ::with_tiles(
            &task.env.actions,
            set.actions(),
            &params.coding,
            features_of(&task.env),
            params.initial_q,
        )
    }

    fn draw_fixed(
        task: &PyTask<Self>,
        phi: f64,
        range: (f64, f64),
        rng: &mut Stream,
    ) -> Result<FixedFeatures, ParamError> {
        Ok(FixedFeatures::draw(features_of(&task.env).n(), phi, range, rng))
    }
}

impl<O: Representation> Task for PyTask<O> {
    type Observation = O;
    type Env = PyEnv<O>;
    type Q = O::Q;
    type Evaluator<'a> = PyEvaluator<O>;

    fn env(&self) -> PyEnv<O> {
        self.env.clone()
    }

    fn action_space(&self) -> &ActionSpace {
        &self.env.actions
    }

    fn discount(&self) -> f64 {
        self.env.gamma
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> O::Q {
        O::table(self, set, params)
    }

    fn evaluator(&self) -> Result<PyEvaluator<O>, RunError> {
        self.py_evaluator()
    }

    fn relevance_points(&self) -> Vec<O> {
        self.relevance()
    }
}

impl<O: Representation> Perturbable for PyTask<O> {
    type Fixed = O::Fixed;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<O::Fixed, ParamError> {
        O::draw_fixed(self, phi, range, rng)
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        self.value_range
    }
}

/// A Python environment has no model: its sets are learned.
impl<O: Representation> ExactSolutions for PyTask<O> {}

/// A fresh stream for `seed` (re-exported for the entry points).
pub fn seeded(seed: u64) -> Stream {
    Stream::seed_from_u64(seed)
}

/// A Python vector environment as a [`VectorEnvironment`]: the package's
/// `Feed` over a Gymnasium `VectorEnv`, one Python call per batch. The feed
/// checks what the vector environment returned as a whole (the types and
/// shapes of the batch; an `EnvOutputError` is relabelled as a single
/// environment's is, with the call), and every observation and reward is
/// checked here as a single environment's are; the environment shares its
/// error slot and its record of visits with the task's environment.
#[derive(Debug)]
pub struct PyVecEnv<O> {
    feed: Py<PyAny>,
    copies: usize,
    space: ObservationSpace,
    actions: Arc<ActionSpace>,
    gamma: f64,
    seeded: bool,
    current: Vec<O>,
    /// Batches stepped so far, for messages.
    batch: u64,
    /// Whether the call in progress restarts ended copies (after batch
    /// `batch`), for messages.
    restarting: bool,
    shared: Arc<Mutex<Shared<O>>>,
}

impl<O: Obs> PyVecEnv<O> {
    /// `feed` (with `copies` copies), sharing `task`'s error slot and visits.
    pub fn new(feed: &Bound<'_, PyAny>, copies: usize, task: &PyEnv<O>) -> Self {
        Self {
            feed: feed.clone().unbind(),
            copies,
            space: task.space.clone(),
            actions: Arc::clone(&task.actions),
            gamma: task.gamma,
            seeded: false,
            current: Vec::new(),
            batch: 0,
            restarting: false,
            shared: Arc::clone(&task.shared),
        }
    }

    /// The call in progress: `env.reset()`, `env.step() of batch 3`, or
    /// `env.reset() after batch 3` (restarting the copies that ended).
    fn call(&self) -> String {
        match (self.batch, self.restarting) {
            (0, _) => "env.reset()".to_string(),
            (b, false) => format!("env.step() of batch {b}"),
            (b, true) => format!("env.reset() after batch {b}"),
        }
    }

    /// `ValueError`: `env: the observation of copy 2 from env.step() of
    /// batch 7 is 17, not in Discrete(6)`, or without a copy `env: the
    /// rewards from env.step() of batch 7 ...` (`features: ...` for what a
    /// feature hook computed, when `hooked`).
    fn bad(&self, what: &str, copy: Option<usize>, problem: &str, hooked: bool) -> PyErr {
        let name = O::ARGUMENT
            .filter(|_| hooked && what == "observation")
            .unwrap_or("env");
        let of = copy.map(|c| format!(" of copy {c}")).unwrap_or_default();
        pyo3::exceptions::PyValueError::new_err(format!(
            "{name}: the {what}{of} from {} {problem}",
            self.call()
        ))
    }

    /// `e`, or for the package's `EnvOutputError` a `ValueError` that says
    /// where (as [`PyVecEnv::bad`]), naming the environment.
    fn relabelled(&self, py: Python<'_>, e: PyErr) -> PyErr {
        match output_error(py, &e) {
            Some((Some(what), problem, copy)) => self.bad(&what, copy, &problem, false),
            Some((None, problem, _)) => {
                pyo3::exceptions::PyValueError::new_err(format!("env: {} {problem}", self.call()))
            }
            None => e,
        }
    }

    /// The feed's list of `copies` items (`what` names them in a message).
    fn batch_of<'py>(&self, list: &Bound<'py, PyAny>, what: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
        match list.extract::<Vec<Bound<'py, PyAny>>>() {
            Ok(items) if items.len() == self.copies => Ok(items),
            _ => Err(self.bad(
                what,
                None,
                &format!("are {}, not {} (one per copy)", result_shown(list), self.copies),
                false,
            )),
        }
    }

    fn observations(&self, list: &Bound<'_, PyAny>, optional: bool) -> PyResult<Vec<Option<O>>> {
        self.batch_of(list, "observations")?
            .iter()
            .enumerate()
            .map(|(i, o)| {
                if optional && o.is_none() {
                    return Ok(None);
                }
                O::extract(o, &self.space)
                    .map(Some)
                    .map_err(|e| self.bad("observation", Some(i), &e, true))
            })
            .collect()
    }

    fn checked_reward(&self, copy: usize, reward: f64) -> PyResult<f64> {
        match reward_problem(reward, self.gamma) {
            Some(problem) => Err(self.bad("reward", Some(copy), &problem, false)),
            None => Ok(reward),
        }
    }

    /// Runs `call` with the GIL, checking for Ctrl-C first; an error (an
    /// `EnvOutputError` relabelled, a panic as a `RuntimeError` naming the
    /// call) poisons the environment and cancels the run.
    fn attached<R>(&mut self, call: impl FnOnce(&mut Self, Python<'_>) -> PyResult<R>) -> R {
        if self.shared.lock().expect("not poisoned").error.is_some() {
            crate::stop::bail();
        }
        let what = format!("env: {}", self.call());
        let result = crate::stop::calling(
            || what,
            || {
                Python::attach(|py| {
                    py.check_signals()
                        .and_then(|()| call(self, py))
                        .map_err(|e| self.relabelled(py, e))
                })
            },
        );
        self.restarting = false;
        match result {
            Ok(r) => r,
            Err(e) => {
                self.shared.lock().expect("not poisoned").poison(e);
                crate::stop::bail();
            }
        }
    }
}

/// What the feed's `step` returns: the next observations, the rewards, the
/// flags, and the observations of the copies that restarted themselves.
type FeedStep<'py> = (
    Bound<'py, PyAny>,
    Vec<f64>,
    Vec<bool>,
    Vec<bool>,
    Bound<'py, PyAny>,
);

impl<O: Obs> VectorEnvironment for PyVecEnv<O> {
    type Observation = O;

    fn copies(&self) -> usize {
        self.copies
    }

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn reset(&mut self, rng: &mut Stream) -> Vec<O> {
        let seed = (!self.seeded).then(|| u64::from(rng.random::<u32>()));
        self.seeded = true;
        self.attached(|env, py| {
            let out = env.feed.bind(py).call_method1("reset", (seed,))?;
            let first: Vec<O> = env.observations(&out, false)?.into_iter().flatten().collect();
            env.current = first.clone();
            Ok(first)
        })
    }

    fn step(&mut self, actions: &[usize], _rng: &mut Stream) -> Vec<VectorStep<O>> {
        {
            let mut shared = self.shared.lock().expect("not poisoned");
            if shared.record {
                for o in &self.current {
                    O::record(&mut shared.visited, o);
                }
            }
        }
        self.batch += 1;
        self.attached(|env, py| {
            let out = env.feed.bind(py).call_method1("step", (actions.to_vec(),))?;
            let out: FeedStep<'_> = out.extract()?;
            let (nexts, rewards, terminated, truncated, restarts) = out;
            let nexts = env.observations(&nexts, false)?;
            let restarts = env.observations(&restarts, true)?;
            for (what, len) in [
                ("rewards", rewards.len()),
                ("terminated", terminated.len()),
                ("truncated", truncated.len()),
            ] {
                if len != env.copies {
                    let problem = format!("are {len}, not {} (one per copy)", env.copies);
                    return Err(env.bad(what, None, &problem, false));
                }
            }
            let mut steps = Vec::with_capacity(env.copies);
            for (i, (next, restart)) in nexts.into_iter().zip(restarts).enumerate() {
                let observation = next.expect("every copy has a next observation");
                steps.push(VectorStep {
                    step: Step {
                        observation: observation.clone(),
                        reward: env.checked_reward(i, rewards[i])?,
                        terminated: terminated[i],
                        truncated: truncated[i],
                        info: (),
                    },
                    restart: restart.clone(),
                });
                if let Some(current) = env.current.get_mut(i) {
                    *current = restart.unwrap_or(observation);
                }
            }
            Ok(steps)
        })
    }

    fn restart(&mut self, which: &[bool], _rng: &mut Stream) -> Vec<Option<O>> {
        self.restarting = true;
        self.attached(|env, py| {
            let out = env.feed.bind(py).call_method1("restart", (which.to_vec(),))?;
            let first = env.observations(&out, true)?;
            for (i, o) in first.iter().enumerate() {
                if let (Some(o), Some(current)) = (o, env.current.get_mut(i)) {
                    *current = o.clone();
                }
            }
            Ok(first)
        })
    }
}
