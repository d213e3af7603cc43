//! Environments, in Gymnasium's vocabulary.
//!
//! An [`Environment`] is a sequential decision task as an agent sees it:
//! [`reset`](Environment::reset) returns the first observation and an info
//! value, [`step`](Environment::step) returns the next observation, the
//! reward, `terminated` (the MDP ended: no bootstrap from the observation)
//! and `truncated` (a time limit cut the episode off: bootstrap as usual),
//! and info. The action space is `Discrete(n)` — an [`ActionSpace`], which
//! may declare structure for generalisation (a group and a real parameter
//! per action, as the grid world's `(d, p)`); the observation space is
//! `Discrete(n)` or a `Box` ([`ObservationSpace`]).
//!
//! Learners are generic over the environment, so a Rust environment is
//! monomorphised into the learner's loop; the trait is also dyn-compatible,
//! so a foreign environment (a Python one, say) can be plugged in as
//! `Box<dyn Environment<Observation = O, Info = I>>`.
//!
//! **Seeding.** Every stochastic method takes the run's random [`Stream`]:
//! one stream, derived from (master seed, run label, run index), drives the
//! agent and the environment, so a run is reproducible from its seed alone
//! and an evaluator can hand each rollout a stream of its own (common random
//! numbers). An environment with a generator of its own (Gymnasium's
//! `np_random`) seeds it from the stream at its first reset, which is
//! Gymnasium's `reset(seed=...)`.
//!
//! A transition table is an optional extra: environments that have one
//! ([`FiniteEnv`]) expose it through [`FiniteEnv::mdp`] to exact solvers,
//! exact evaluation and model-based RTP.

mod finite;

use crate::error::{EnvError, ParamError};
pub use finite::FiniteEnv;

use crate::mdp::ActionSpace;
use crate::rng::Stream;

/// A box of reals `[low_0, high_0) x [low_1, high_1) x ...` (Gymnasium's
/// `Box`).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    /// Lower corner (inclusive).
    pub low: Vec<f64>,
    /// Upper corner (exclusive).
    pub high: Vec<f64>,
}

impl BoxSpace {
    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` lies in the box (`low <= x < high` in every dimension).
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(&v, (&lo, &hi))| lo <= v && v < hi)
    }
}

/// Most features active at one observation. The learners keep an
/// observation's active features (a tile coder's, one per tiling) in fixed
/// arrays of this size; [`MAX_TILINGS`](crate::learn::MAX_TILINGS) is this.
pub const MAX_ACTIVE_FEATURES: usize = 64;

/// Features given as the observation itself: `active` indices in
/// `0..n`, the rows of a table of `n` features (e.g. a user's own tile
/// coding, or the indices of a hashed one). An index may repeat: its row
/// then counts as often as it appears, a feature of value 2, and a step
/// moves `Q(x, a)` by more than `alpha * delta` (by `alpha * delta *
/// sum_f c_f^2 / active` for counts `c_f`).
///
/// ```
/// use action_transfer::learn::{ActionCoding, ActionValues, ActiveFeatures, TiledQ};
/// use action_transfer::mdp::ActionSpace;
/// let space = ActionSpace::plain(vec!["a".into(), "b".into(), "c".into()]);
/// let features = ActiveFeatures::new(10, 2).unwrap();
/// let q: TiledQ<Vec<u32>, ActiveFeatures> =
///     TiledQ::with_tiles(&space, &[0, 1, 2], &ActionCoding::Tabular, features, 4.0);
/// // Each of the 2 active rows holds 4 / 2: Q sums them.
/// assert_eq!(q.q_values(&vec![3, 7], &mut q.cursor()), vec![4.0; 3]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActiveFeatures {
    n: usize,
    active: usize,
}

impl ActiveFeatures {
    /// `active` indices out of `n` features: `n` at least 1 and below
    /// `2^32`, `active` 1 to [`MAX_ACTIVE_FEATURES`].
    pub fn new(n: usize, active: usize) -> Result<Self, ParamError> {
        if n == 0 || n > u32::MAX as usize {
            return Err(ParamError::new(
                "n_features",
                format!("must be 1 to {}, found {n}", u32::MAX),
            ));
        }
        if active == 0 || active > MAX_ACTIVE_FEATURES {
            return Err(ParamError::new(
                "active_features",
                format!("must be 1 to {MAX_ACTIVE_FEATURES}, found {active}"),
            ));
        }
        Ok(Self { n, active })
    }

    /// Number of features (rows of the table).
    #[inline]
    pub fn n(&self) -> usize {
        self.n
    }

    /// Features active at every observation.
    #[inline]
    pub fn active(&self) -> usize {
        self.active
    }
}

/// Where observations live.
#[derive(Debug, Clone, PartialEq)]
pub enum ObservationSpace {
    /// `Discrete(n)`: the observation is an index in `0..n` (a state).
    Discrete(usize),
    /// `Box`: the observation is a point of the box.
    Box(BoxSpace),
    /// Features: the observation is the indices of its active features
    /// (a user's own coding of what the environment observes).
    Features(ActiveFeatures),
}

impl ObservationSpace {
    /// The box, for `Box` spaces.
    pub fn as_box(&self) -> Option<&BoxSpace> {
        match self {
            ObservationSpace::Box(b) => Some(b),
            ObservationSpace::Discrete(_) | ObservationSpace::Features(_) => None,
        }
    }

    /// The number of observations, for `Discrete` spaces.
    pub fn n(&self) -> Option<usize> {
        match self {
            ObservationSpace::Discrete(n) => Some(*n),
            ObservationSpace::Box(_) | ObservationSpace::Features(_) => None,
        }
    }
}

/// What one call of [`Environment::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<O, I = ()> {
    /// The next observation.
    pub observation: O,
    /// The reward of the transition.
    pub reward: f64,
    /// The MDP reached a terminal state: nothing follows, so a learner must
    /// not bootstrap from `observation`.
    pub terminated: bool,
    /// A time limit ended the episode: `observation` is an ordinary state, so
    /// a learner still bootstraps from it.
    pub truncated: bool,
    /// Anything else the environment reports (Gymnasium's `info`).
    pub info: I,
}

/// A sequential decision task as an agent sees it (Gymnasium's `Env`).
///
/// Actions are indices into [`action_space`](Self::action_space), the
/// domain's shared action set `A`, so action sets and relevance carry over
/// between tasks unchanged (Sherstov & Stone, "Action transfer").
///
/// ```
/// use action_transfer::env::{Environment, FiniteEnv};
/// use action_transfer::gridworld::{GridWorld, Map};
/// use rand::SeedableRng;
///
/// let (mdp, _) = GridWorld::default().compile(&Map::parse(".G\n", false).unwrap()).unwrap();
/// let mut env = FiniteEnv::new(&mdp);
/// let mut rng = action_transfer::rng::stream(1, "doc", 0);
/// let (state, ()) = env.reset(&mut rng);
/// let east = env.action_space().find("E0.90").unwrap();
/// let step = env.step(east, &mut rng);
/// assert!(state < 2 && step.observation < 2 && !step.terminated);
/// ```
///
/// # References
/// A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
/// Knowledge Transfer", AAAI-05; the vocabulary follows Gymnasium.
pub trait Environment {
    /// What the agent observes (the tasks here are fully observed).
    type Observation: Clone;
    /// What `reset` and `step` report besides (Gymnasium's `info`).
    type Info;

    /// Where observations live.
    fn observation_space(&self) -> &ObservationSpace;

    /// The action set `A`: `Discrete(n)`, with each action's group and
    /// parameter when the domain declares them.
    fn action_space(&self) -> &ActionSpace;

    /// The discount factor of the task.
    fn discount(&self) -> f64;

    /// Starts an episode from a random start state.
    fn reset(&mut self, rng: &mut Stream) -> (Self::Observation, Self::Info);

    /// Starts an episode from `start` (evaluation from fixed start points),
    /// if the environment can.
    fn reset_to(&mut self, start: &Self::Observation) -> Result<Self::Observation, EnvError> {
        let _ = start;
        Err(EnvError::NoResetTo)
    }

    /// Takes action `action` (an index into the action space).
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<Self::Observation, Self::Info>;

    /// Told that the steps that follow roll a learned policy out after
    /// learning (`true`), or learn again (`false`): an environment that
    /// reports a run's progress (its steps and episodes) stops counting
    /// them. Nothing by default.
    fn evaluating(&mut self, on: bool) {
        let _ = on;
    }
}

/// Several copies of a task stepped together, as Gymnasium's `VectorEnv`
/// steps them: one action for each copy, then one step of every copy. A
/// learner takes their transitions in copy order
/// ([`QLearner::train_vector`](crate::learn::QLearner::train_vector)).
///
/// A copy whose episode ended (terminated, or truncated by a time limit)
/// either started its next episode by itself (Gymnasium's same-step
/// autoreset: the step's [`VectorStep::restart`] is that episode's first
/// observation) or waits to be restarted with
/// [`restart`](Self::restart), as does a copy whose episode the learner
/// ends at its own step limit.
pub trait VectorEnvironment {
    /// What the agent observes in one copy.
    type Observation: Clone;

    /// Number of copies.
    fn copies(&self) -> usize;

    /// Where one copy's observations live.
    fn observation_space(&self) -> &ObservationSpace;

    /// One copy's action set.
    fn action_space(&self) -> &ActionSpace;

    /// The discount factor of the task.
    fn discount(&self) -> f64;

    /// Starts an episode in every copy; their first observations.
    fn reset(&mut self, rng: &mut Stream) -> Vec<Self::Observation>;

    /// Takes `actions[i]` in copy `i`, for every copy.
    fn step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<Self::Observation>>;

    /// Starts a new episode in each copy `i` with `which[i]`; their first
    /// observations (`None` for the copies left alone).
    fn restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<Self::Observation>>;

    /// As [`Environment::evaluating`]: the steps that follow are no part of
    /// learning (`true`), or are again (`false`). Nothing by default.
    fn evaluating(&mut self, on: bool) {
        let _ = on;
    }
}

/// One copy's step in a [`VectorEnvironment`].
#[derive(Debug, Clone, PartialEq)]
pub struct VectorStep<O> {
    /// The transition.
    pub step: Step<O>,
    /// When the episode ended and the copy started its next one by itself,
    /// that episode's first observation.
    pub restart: Option<O>,
}

/// An environment that wraps another and changes only part of what it
/// does, as a Gymnasium wrapper does: implementing it (the inner
/// environment, and the hooks it changes) makes the type an
/// [`Environment`] whose spaces and discount are the inner one's and whose
/// every other method forwards to it unless its hook is overridden.
///
/// The hooks are named `wrap_*` so that, with both traits in scope, a
/// wrapper's `step` is still [`Environment::step`].
///
/// ```
/// use action_transfer::env::{Environment, FiniteEnv, Step, Wrapper};
/// use action_transfer::rng::Stream;
///
/// /// Counts the steps of the inner environment.
/// struct Counted<E> {
///     env: E,
///     steps: u64,
/// }
///
/// impl<E: Environment> Wrapper for Counted<E> {
///     type Inner = E;
///     fn inner(&self) -> &E {
///         &self.env
///     }
///     fn inner_mut(&mut self) -> &mut E {
///         &mut self.env
///     }
///     fn wrap_step(&mut self, action: usize, rng: &mut Stream) -> Step<E::Observation, E::Info> {
///         self.steps += 1;
///         self.env.step(action, rng)
///     }
/// }
/// ```
pub trait Wrapper {
    /// The wrapped environment.
    type Inner: Environment + ?Sized;

    /// The wrapped environment.
    fn inner(&self) -> &Self::Inner;

    /// The wrapped environment, to step.
    fn inner_mut(&mut self) -> &mut Self::Inner;

    /// [`Environment::reset`]; the inner one's by default.
    #[inline]
    fn wrap_reset(&mut self, rng: &mut Stream) -> (Observation<Self>, Info<Self>) {
        self.inner_mut().reset(rng)
    }

    /// [`Environment::reset_to`]; the inner one's by default.
    #[inline]
    fn wrap_reset_to(&mut self, start: &Observation<Self>) -> Result<Observation<Self>, EnvError> {
        self.inner_mut().reset_to(start)
    }

    /// [`Environment::step`]; the inner one's by default.
    #[inline]
    fn wrap_step(&mut self, action: usize, rng: &mut Stream) -> Step<Observation<Self>, Info<Self>> {
        self.inner_mut().step(action, rng)
    }

    /// [`Environment::evaluating`]; the inner one's by default.
    #[inline]
    fn wrap_evaluating(&mut self, on: bool) {
        self.inner_mut().evaluating(on);
    }
}

/// The observation of a [`Wrapper`]'s inner environment.
pub type Observation<W> = <<W as Wrapper>::Inner as Environment>::Observation;
/// The info value of a [`Wrapper`]'s inner environment.
pub type Info<W> = <<W as Wrapper>::Inner as Environment>::Info;

impl<W: Wrapper> Environment for W {
    type Observation = Observation<W>;
    type Info = Info<W>;

    #[inline]
    fn observation_space(&self) -> &ObservationSpace {
        self.inner().observation_space()
    }

    #[inline]
    fn action_space(&self) -> &ActionSpace {
        self.inner().action_space()
    }

    #[inline]
    fn discount(&self) -> f64 {
        self.inner().discount()
    }

    #[inline]
    fn reset(&mut self, rng: &mut Stream) -> (Self::Observation, Self::Info) {
        self.wrap_reset(rng)
    }

    #[inline]
    fn reset_to(&mut self, start: &Self::Observation) -> Result<Self::Observation, EnvError> {
        self.wrap_reset_to(start)
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<Self::Observation, Self::Info> {
        self.wrap_step(action, rng)
    }

    #[inline]
    fn evaluating(&mut self, on: bool) {
        self.wrap_evaluating(on);
    }
}

/// A boxed environment is its inner one.
impl<E: Environment + ?Sized> Wrapper for Box<E> {
    type Inner = E;

    #[inline]
    fn inner(&self) -> &E {
        self
    }

    #[inline]
    fn inner_mut(&mut self) -> &mut E {
        self
    }
}

/// A [`VectorEnvironment`] that wraps another, as [`Wrapper`] wraps an
/// [`Environment`]: the copies, spaces and discount are the inner one's,
/// and every other method forwards to it unless its hook is overridden.
pub trait VectorWrapper {
    /// The wrapped vector environment.
    type Inner: VectorEnvironment + ?Sized;

    /// The wrapped vector environment.
    fn inner(&self) -> &Self::Inner;

    /// The wrapped vector environment, to step.
    fn inner_mut(&mut self) -> &mut Self::Inner;

    /// [`VectorEnvironment::reset`]; the inner one's by default.
    fn wrap_reset(&mut self, rng: &mut Stream) -> Vec<VectorObservation<Self>> {
        self.inner_mut().reset(rng)
    }

    /// [`VectorEnvironment::step`]; the inner one's by default.
    fn wrap_step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<VectorObservation<Self>>> {
        self.inner_mut().step(actions, rng)
    }

    /// [`VectorEnvironment::restart`]; the inner one's by default.
    fn wrap_restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<VectorObservation<Self>>> {
        self.inner_mut().restart(which, rng)
    }

    /// [`VectorEnvironment::evaluating`]; the inner one's by default.
    fn wrap_evaluating(&mut self, on: bool) {
        self.inner_mut().evaluating(on);
    }
}

/// The observation of one copy of a [`VectorWrapper`]'s inner environment.
pub type VectorObservation<W> = <<W as VectorWrapper>::Inner as VectorEnvironment>::Observation;

impl<W: VectorWrapper> VectorEnvironment for W {
    type Observation = VectorObservation<W>;

    fn copies(&self) -> usize {
        self.inner().copies()
    }

    fn observation_space(&self) -> &ObservationSpace {
        self.inner().observation_space()
    }

    fn action_space(&self) -> &ActionSpace {
        self.inner().action_space()
    }

    fn discount(&self) -> f64 {
        self.inner().discount()
    }

    fn reset(&mut self, rng: &mut Stream) -> Vec<Self::Observation> {
        self.wrap_reset(rng)
    }

    fn step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<Self::Observation>> {
        self.wrap_step(actions, rng)
    }

    fn restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<Self::Observation>> {
        self.wrap_restart(which, rng)
    }

    fn evaluating(&mut self, on: bool) {
        self.wrap_evaluating(on);
    }
}

/// Ends every episode after `max_steps` steps with `truncated = true`
/// (Gymnasium's `TimeLimit`).
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    /// The wrapped environment.
    pub env: E,
    max_steps: usize,
    elapsed: usize,
}

impl<E> TimeLimit<E> {
    /// Wraps `env` with a limit of `max_steps` steps per episode.
    pub fn new(env: E, max_steps: usize) -> Self {
        Self {
            env,
            max_steps,
            elapsed: 0,
        }
    }

    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.elapsed
    }
}

impl<E: Environment> Wrapper for TimeLimit<E> {
    type Inner = E;

    fn inner(&self) -> &E {
        &self.env
    }

    fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    fn wrap_reset(&mut self, rng: &mut Stream) -> (E::Observation, E::Info) {
        self.elapsed = 0;
        self.env.reset(rng)
    }

    fn wrap_reset_to(&mut self, start: &E::Observation) -> Result<E::Observation, EnvError> {
        self.elapsed = 0;
        self.env.reset_to(start)
    }

    #[inline]
    fn wrap_step(&mut self, action: usize, rng: &mut Stream) -> Step<E::Observation, E::Info> {
        let mut step = self.env.step(action, rng);
        self.elapsed += 1;
        step.truncated |= self.elapsed >= self.max_steps && !step.terminated;
        step
    }
}
