//! Q-learning with relevance-weighted epsilon-greedy exploration over an
//! action set (docs/method.md, "Learning"), generic over the environment and
//! the value representation.
//!
//! One loop ([`QLearner::run_episode`]) serves every environment and every
//! [`ActionValues`]; everything that watches it — learning curves, progress,
//! RTP's perturbed tables — is an [`Observer`], not a second loop (argmin's
//! executor and observers). Monomorphised over a Rust environment and
//! representation, nothing is allocated or dispatched dynamically in a step.

use rand::RngExt;
use rand_distr::{Distribution, weighted::WeightedAliasIndex};
use serde::{Deserialize, Serialize};

use super::coding::ActionCoding;
use super::schedule::Schedule;
use super::values::{ActionValues, StateTiling};
use crate::action_set::ActionSet;
use crate::env::{Environment, VectorEnvironment, VectorStep};
use crate::error::{ParamError, Valid, check_range};
use crate::rng::Stream;

/// Hyper-parameters of Q-learning. [`QLearning::paper`] gives the paper's.
///
/// This is also the one way configs spell a learner (the `[learner]`
/// section of `atx figure8`'s TOML, `atx learn --set learner.KEY=VALUE`):
/// flat keys, a schedule as a number or `[start, end]`, the coding over the
/// action parameter as `tilings` and `tile_width` (width 0: tabular) or as
/// `polynomial_degree = d` (a polynomial in `p` of degree `d`; `tilings` and
/// `tile_width` may then be absent, and have no effect if present, so that
/// `--set learner.polynomial_degree=2` switches a tile-coded config; a
/// polynomial learner is written with `polynomial_degree` alone), and
/// the state tiling of `Box` observations as `state_tilings` and
/// `state_tile_width` (optional; written only when they differ from the
/// default), and step sizes by visit count as `alpha_by_visits = [c,
/// omega]` (optional; absent: the step size is `alpha`'s alone).
///
/// ```
/// use action_transfer::learn::{ActionCoding, QLearning};
/// let learner: QLearning = toml::from_str(
///     "episodes = 30000\nsteps_per_episode = 100\nalpha = 0.1\nepsilon = 0.1\n\
///      initial_q = 10.0\ntilings = 8\ntile_width = 0.08\n",
/// )
/// .unwrap();
/// assert_eq!(learner, QLearning::paper(30_000));
/// assert_eq!(toml::to_string(&learner).unwrap().lines().count(), 7);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Keys", into = "Keys")]
pub struct QLearning {
    /// Number of episodes.
    pub episodes: usize,
    /// Steps per episode (every episode runs exactly this many; absorbing
    /// states keep stepping).
    pub steps_per_episode: usize,
    /// Step size per episode.
    pub alpha: Schedule,
    /// Exploration rate per episode.
    pub epsilon: Schedule,
    /// Optimistic initial value of every `Q(s, a)`.
    pub initial_q: f64,
    /// Generalisation over the action parameter.
    pub coding: ActionCoding,
    /// Tile coding over the state, for `Box` observations (unused for
    /// `Discrete` ones).
    pub state_tiling: StateTiling,
    /// Step sizes by visit count: with `Some`, the `n`-th update of
    /// `Q(s, a)` uses `max(alpha(episode), c / n^omega)`, so `alpha` is the
    /// floor. Needs a representation with discrete states ([`QTable`]).
    ///
    /// [`QTable`]: super::QTable
    pub alpha_by_visits: Option<VisitAlpha>,
    /// A budget in environment steps: with `Some(t)`, [`QLearner::train`]
    /// ends at the first episode boundary at or after `t` steps (or after
    /// `episodes` episodes, if that comes first), and the schedules run
    /// over the steps: an episode that starts after `s` steps uses the
    /// value at fraction `s / t` of the way from start to end. Not a key
    /// of configuration files (`None` there).
    pub total_steps: Option<u64>,
}

/// Step sizes by visit count, `c / n^omega` for the `n`-th update of a
/// state-action pair (Even-Dar and Mansour's "polynomial" learning rates):
/// `omega = 1, c = 1` averages the targets seen (the sample mean when they
/// do not move); `1/2 < omega < 1` forgets old, bootstrapped targets faster
/// and converges faster than `1/n` when `gamma` is near 1 (their Theorem 4).
/// Configs spell it `[c, omega]`.
///
/// # References
/// E. Even-Dar and Y. Mansour, "Learning Rates for Q-learning", JMLR 5,
/// 2003.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisitAlpha {
    /// The scale `c`, in `(0, 1]` (the first update's step size).
    pub c: f64,
    /// The exponent `omega`, in `(0, 1]` (Robbins-Monro needs `omega > 1/2`).
    pub omega: f64,
}

impl VisitAlpha {
    /// The step size of the `n`-th update (`n >= 1`).
    #[inline]
    pub fn at(&self, n: u32) -> f64 {
        self.c * f64::from(n).powf(-self.omega)
    }

    /// Checks `c` and `omega` in `(0, 1]`.
    pub fn check(&self) -> Result<(), ParamError> {
        for (what, x) in [("c", self.c), ("omega", self.omega)] {
            if !(x > 0.0 && x <= 1.0) {
                return Err(ParamError::new(
                    "alpha_by_visits",
                    format!("[c, omega] needs {what} in (0, 1], got {x}"),
                ));
            }
        }
        Ok(())
    }
}

/// How configs spell a [`QLearning`] (see there).
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Keys {
    episodes: usize,
    steps_per_episode: usize,
    alpha: Schedule,
    epsilon: Schedule,
    initial_q: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tilings: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tile_width: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    polynomial_degree: Option<usize>,
    #[serde(
        default = "default_state_tilings",
        skip_serializing_if = "is_default_state_tilings"
    )]
    state_tilings: usize,
    #[serde(
        default = "default_state_tile_width",
        skip_serializing_if = "is_default_state_tile_width"
    )]
    state_tile_width: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    alpha_by_visits: Option<[f64; 2]>,
}

fn default_state_tilings() -> usize {
    StateTiling::default().tilings
}

fn default_state_tile_width() -> f64 {
    StateTiling::default().tile_width
}

fn is_default_state_tilings(n: &usize) -> bool {
    *n == default_state_tilings()
}

fn is_default_state_tile_width(w: &f64) -> bool {
    *w == default_state_tile_width()
}

impl TryFrom<Keys> for QLearning {
    type Error = String;

    fn try_from(k: Keys) -> Result<Self, String> {
        let coding = match (k.polynomial_degree, k.tilings, k.tile_width) {
            (None, None, _) => return Err("missing field `tilings`".into()),
            (None, _, None) => return Err("missing field `tile_width`".into()),
            (degree, tilings, tile_width) => {
                ActionCoding::from_keys(degree, tilings.unwrap_or(1), tile_width.unwrap_or(0.0))
            }
        };
        Ok(Self {
            episodes: k.episodes,
            steps_per_episode: k.steps_per_episode,
            alpha: k.alpha,
            epsilon: k.epsilon,
            initial_q: k.initial_q,
            coding,
            state_tiling: StateTiling {
                tilings: k.state_tilings,
                tile_width: k.state_tile_width,
            },
            alpha_by_visits: k.alpha_by_visits.map(|[c, omega]| VisitAlpha { c, omega }),
            total_steps: None,
        })
    }
}

impl From<QLearning> for Keys {
    fn from(q: QLearning) -> Self {
        let (tilings, tile_width, polynomial_degree) = match q.coding {
            ActionCoding::Tabular => (Some(1), Some(0.0), None),
            ActionCoding::TileCoded { tilings, tile_width } => (Some(tilings), Some(tile_width), None),
            ActionCoding::Polynomial { degree } => (None, None, Some(degree)),
        };
        Self {
            episodes: q.episodes,
            steps_per_episode: q.steps_per_episode,
            alpha: q.alpha,
            epsilon: q.epsilon,
            initial_q: q.initial_q,
            tilings,
            tile_width,
            polynomial_degree,
            state_tilings: q.state_tiling.tilings,
            state_tile_width: q.state_tiling.tile_width,
            alpha_by_visits: q.alpha_by_visits.map(|v| [v.c, v.omega]),
        }
    }
}

impl QLearning {
    /// The config keys that may be absent (they take their defaults), and
    /// are written only when they differ from them.
    pub const OPTIONAL_KEYS: &'static [&'static str] = &[
        "state_tilings",
        "state_tile_width",
        "alpha_by_visits",
        "polynomial_degree",
    ];

    /// The paper's primary-task learner: epsilon = 0.1, alpha = 0.1,
    /// `Q` initialised to 10, 100-step episodes, tile coding over `p`.
    pub fn paper(episodes: usize) -> Self {
        Self {
            episodes,
            steps_per_episode: 100,
            alpha: Schedule::Constant(0.1),
            epsilon: Schedule::Constant(0.1),
            initial_q: 10.0,
            coding: ActionCoding::default(),
            state_tiling: StateTiling::default(),
            alpha_by_visits: None,
            total_steps: None,
        }
    }

    /// An auxiliary-task learner: tabular over the action parameter, one
    /// tiling of width 1 over a `Box` state (state aggregation: one cell of
    /// the grid worlds), with annealed step size and exploration (alpha
    /// 0.5 -> 0.005, epsilon 0.5 -> 0.05). It is the default of `atx
    /// transfer` and of the Python package's `transfer`; the shipped Figure 8
    /// configuration anneals alpha further, 0.5 -> 5e-5, with a constant
    /// epsilon of 0.7 (`experiments/figure8.toml`,
    /// `docs/studies/auxiliary-solver.md`).
    ///
    /// Tabular because RTP's perturbed tables learn off-policy (the agent
    /// acts on the unperturbed `Q`), and off-policy Q-learning with tile
    /// coding over `p` diverged here: on `aux_a`, after 100,000 episodes the
    /// perturbed `Q+` reached 74 where no value can exceed `v_max = 10`.
    ///
    /// One state tiling for the same reason: in the continuous grid world,
    /// 8 tilings over the state with tile coding over `p` took `Q+` to 779
    /// after 50,000 episodes on `aux_a`; 8 tilings with tabular `p` to
    /// `[-19.1, 17.9]` after 20,000; clipping the targets to `[v_min,
    /// v_max]` still left `[-20.1, 14.6]`, all outside `[v_min, v_max] =
    /// [-16.2, 10]`. A single tiling with tabular `p` is an *averager*
    /// (every weight is a convex combination of targets), so Q-learning with
    /// it is stable (Gordon 1995) and, since every target lies in `[v_min,
    /// v_max]` when the weights do, `Q` and `Q+` provably stay in that range
    /// (observed: `[-16.0, 8.6]`).
    pub fn annealed(episodes: usize) -> Self {
        Self {
            alpha: Schedule::Annealed {
                start: 0.5,
                end: 0.005,
            },
            epsilon: Schedule::Annealed {
                start: 0.5,
                end: 0.05,
            },
            coding: ActionCoding::Tabular,
            state_tiling: StateTiling {
                tilings: 1,
                tile_width: 1.0,
            },
            ..Self::paper(episodes)
        }
    }

    /// Validates every parameter.
    pub fn check(self) -> Result<Valid<Self>, ParamError> {
        self.check_ref()?;
        Ok(Valid(self))
    }

    /// Validates every parameter, by reference.
    pub fn check_ref(&self) -> Result<(), ParamError> {
        if self.episodes == 0 {
            return Err(ParamError::new("episodes", "must be at least 1"));
        }
        if self.total_steps == Some(0) {
            return Err(ParamError::new("total_steps", "must be at least 1"));
        }
        if self.steps_per_episode == 0 {
            return Err(ParamError::new("steps_per_episode", "must be at least 1"));
        }
        self.alpha.check("alpha", 0.0, 1.0)?;
        self.epsilon.check("epsilon", 0.0, 1.0)?;
        if !self.initial_q.is_finite() {
            return Err(ParamError::new("initial_q", "must be a finite number"));
        }
        check_range("initial_q", self.initial_q, -1e6, 1e6)?;
        self.coding.check()?;
        if let Some(v) = &self.alpha_by_visits {
            v.check()?;
        }
        self.state_tiling.check()
    }
}

/// One learning transition, as an [`Observer`] sees it.
#[derive(Debug)]
pub struct Experience<'a, Q: ActionValues> {
    /// The observation the action was taken in.
    pub from: &'a Q::Observation,
    /// Where it sits in the learner's representation.
    pub from_at: &'a Q::Cursor,
    /// The action, as an index into the set in use.
    pub local: usize,
    /// The reward.
    pub reward: f32,
    /// The next observation.
    pub next: &'a Q::Observation,
    /// Where it sits (unspecified when `terminated`).
    pub next_at: &'a Q::Cursor,
    /// Whether the episode terminated (no bootstrap from `next`).
    pub terminated: bool,
    /// The step size of this update (the episode's, or by visit count).
    pub alpha: f32,
    /// Which copy of a [`VectorEnvironment`] the transition came from (0
    /// for a single environment).
    pub copy: usize,
}

/// Something that watches a learner: every transition (after `Q` is
/// updated), and every finished episode.
pub trait Observer<Q: ActionValues> {
    /// After the update of each transition.
    #[inline]
    fn transition(&mut self, experience: &Experience<'_, Q>) {
        let _ = experience;
    }

    /// After each episode; `episodes` is the number completed.
    #[inline]
    fn episode_done(&mut self, episodes: usize, table: &Q) {
        let _ = (episodes, table);
    }

    /// After an episode of copy `copy` of a [`VectorEnvironment`] (its
    /// transitions carry [`Experience::copy`]); by default an
    /// [`episode_done`](Self::episode_done).
    #[inline]
    fn copy_done(&mut self, copy: usize, episodes: usize, table: &Q) {
        let _ = copy;
        self.episode_done(episodes, table);
    }
}

/// The no-op observer.
impl<Q: ActionValues> Observer<Q> for () {}

/// Both observers, in order.
impl<Q: ActionValues, A: Observer<Q>, B: Observer<Q>> Observer<Q> for (A, B) {
    #[inline]
    fn transition(&mut self, experience: &Experience<'_, Q>) {
        self.0.transition(experience);
        self.1.transition(experience);
    }

    #[inline]
    fn episode_done(&mut self, episodes: usize, table: &Q) {
        self.0.episode_done(episodes, table);
        self.1.episode_done(episodes, table);
    }

    #[inline]
    fn copy_done(&mut self, copy: usize, episodes: usize, table: &Q) {
        self.0.copy_done(copy, episodes, table);
        self.1.copy_done(copy, episodes, table);
    }
}

/// An observer borrowed.
impl<Q: ActionValues, O: Observer<Q> + ?Sized> Observer<Q> for &mut O {
    #[inline]
    fn transition(&mut self, experience: &Experience<'_, Q>) {
        (**self).transition(experience);
    }

    #[inline]
    fn episode_done(&mut self, episodes: usize, table: &Q) {
        (**self).episode_done(episodes, table);
    }

    #[inline]
    fn copy_done(&mut self, copy: usize, episodes: usize, table: &Q) {
        (**self).copy_done(copy, episodes, table);
    }
}

/// Calls a function with the episodes done every `every` episodes
/// (progress), and holds the learning to the [solve budget](crate::solve::budget)
/// in force: its time limit and stop flag end the work.
#[derive(Debug)]
pub(crate) struct EveryEpisodes<F> {
    /// Episodes between calls.
    pub every: usize,
    /// Called with the number of episodes done.
    pub call: F,
}

impl<Q: ActionValues, F: FnMut(usize)> Observer<Q> for EveryEpisodes<F> {
    fn episode_done(&mut self, episodes: usize, _: &Q) {
        crate::solve::budget::episodes_done(episodes);
        if episodes.is_multiple_of(self.every) {
            (self.call)(episodes);
        }
    }
}

/// Q-learning on one task with one action set and representation `Q`.
///
/// ```
/// use action_transfer::action_set::ActionSet;
/// use action_transfer::env::{Environment, FiniteEnv};
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::learn::{QLearner, QLearning, QTable};
///
/// let (mdp, _) = GridWorld::default().compile(&Map::parse("...\n..G\n", false).unwrap()).unwrap();
/// let mut env = FiniteEnv::new(&mdp);
/// let params = QLearning::paper(50).check().unwrap();
/// let set = ActionSet::full(164);
/// let table = QTable::new(env.action_space(), 6, set.actions(), &params.coding, params.initial_q);
/// let mut learner = QLearner::new(table, &set, env.discount(), &params).unwrap();
/// let mut rng = action_transfer::rng::stream(1, "doc", 0);
/// learner.train(&mut env, &mut (), &mut rng);
/// assert_eq!((learner.episodes_done(), learner.steps_done()), (50, 5000));
/// ```
#[derive(Debug, Clone)]
pub struct QLearner<Q: ActionValues> {
    /// The table being learned.
    pub table: Q,
    explore: WeightedAliasIndex<f64>,
    gamma: f32,
    params: QLearning,
    episode: usize,
    steps: u64,
    cursors: [Q::Cursor; 2],
    /// Updates per state-action pair, with `alpha_by_visits` (else empty).
    visits: Vec<u32>,
}

impl<Q: ActionValues> QLearner<Q>
where
    Q::Cursor: Clone,
{
    /// A learner of `table` (over `set`'s actions, in order) with discount
    /// `gamma` and validated `params`.
    pub fn new(table: Q, set: &ActionSet, gamma: f64, params: &Valid<QLearning>) -> Result<Self, ParamError> {
        if table.n_actions() != set.len() || (0..set.len()).any(|i| table.global(i) != set.actions()[i]) {
            return Err(ParamError::new("set", "the table is not over the action set"));
        }
        let explore = WeightedAliasIndex::new(set.relevance().to_vec())
            .map_err(|e| ParamError::new("relevance", e.to_string()))?;
        let cursors = [table.cursor(), table.cursor()];
        let visits = match (params.alpha_by_visits, table.visit_slots()) {
            (None, _) => Vec::new(),
            (Some(_), Some(n)) => vec![0; n],
            (Some(_), None) => {
                return Err(ParamError::new(
                    "alpha_by_visits",
                    "step sizes by visit count need discrete states (a Discrete observation space)",
                ));
            }
        };
        Ok(Self {
            table,
            explore,
            gamma: gamma as f32,
            params: (**params).clone(),
            episode: 0,
            steps: 0,
            cursors,
            visits,
        })
    }

    /// Episodes completed.
    pub fn episodes_done(&self) -> usize {
        self.episode
    }

    /// Environment steps taken.
    pub fn steps_done(&self) -> u64 {
        self.steps
    }

    /// The parameters.
    pub fn params(&self) -> &QLearning {
        &self.params
    }

    /// The discount factor in use.
    pub fn gamma(&self) -> f32 {
        self.gamma
    }

    /// Draws an exploratory local action in proportion to relevance.
    #[inline]
    pub fn explore(&self, rng: &mut Stream) -> usize {
        self.explore.sample(rng)
    }

    /// Runs the remaining episodes of `params.episodes`.
    pub fn train<E, O>(&mut self, env: &mut E, observer: &mut O, rng: &mut Stream)
    where
        E: Environment<Observation = Q::Observation> + ?Sized,
        O: Observer<Q>,
    {
        while !self.budget_spent() {
            self.run_episode(env, observer, rng);
        }
    }

    /// Runs one episode from the environment's reset: until it terminates,
    /// truncates, or `steps_per_episode` steps have passed (the last update
    /// still bootstraps). Returns the number of steps taken.
    pub fn run_episode<E, O>(&mut self, env: &mut E, observer: &mut O, rng: &mut Stream) -> usize
    where
        E: Environment<Observation = Q::Observation> + ?Sized,
        O: Observer<Q>,
    {
        let (episode_alpha, epsilon) = self.schedule();
        let p = &self.params;
        let table = &mut self.table;
        let [cur, next] = &mut self.cursors;
        let (mut cur, mut next) = (cur, next);
        let (mut observation, _) = env.reset(rng);
        table.locate(&observation, cur);
        let mut taken = 0;
        while taken < p.steps_per_episode {
            let local = if rng.random::<f32>() < epsilon {
                self.explore.sample(rng)
            } else {
                table.greedy(cur)
            };
            let step = env.step(table.global(local), rng);
            taken += 1;
            let reward = step.reward as f32;
            let alpha = visit_alpha(
                p.alpha_by_visits.as_ref(),
                &mut self.visits,
                episode_alpha,
                || table.visit_slot(cur, local),
            );
            let target = td_target(
                table,
                self.gamma,
                reward,
                step.terminated,
                &step.observation,
                next,
            );
            table.learn(
                cur,
                local,
                target,
                alpha,
                (!step.terminated).then_some(&mut *next),
            );
            observer.transition(&Experience {
                from: &observation,
                from_at: cur,
                local,
                reward,
                next: &step.observation,
                next_at: next,
                terminated: step.terminated,
                alpha,
                copy: 0,
            });
            if step.terminated || step.truncated {
                break;
            }
            std::mem::swap(&mut cur, &mut next);
            observation = step.observation;
        }
        self.steps += taken as u64;
        self.episode += 1;
        observer.episode_done(self.episode, &self.table);
        taken
    }

    /// The step size and exploration rate of the episode that starts now
    /// (by episodes done, or by steps done with a step budget).
    fn schedule(&self) -> (f32, f32) {
        let p = &self.params;
        let (alpha, epsilon) = match p.total_steps {
            None => (
                p.alpha.at(self.episode, p.episodes),
                p.epsilon.at(self.episode, p.episodes),
            ),
            Some(t) => {
                let fraction = (self.steps as f64 / t as f64).min(1.0);
                (p.alpha.at_fraction(fraction), p.epsilon.at_fraction(fraction))
            }
        };
        (alpha as f32, epsilon as f32)
    }

    /// Whether the budget (`episodes`, and `total_steps` if set) is spent.
    fn budget_spent(&self) -> bool {
        self.episode >= self.params.episodes || self.params.total_steps.is_some_and(|t| self.steps >= t)
    }

    /// Trains on the copies of a vector environment in batches until the
    /// budget is spent: each batch picks every copy's action from the
    /// current `Q` (in copy order, one random draw or two each, as
    /// [`run_episode`](Self::run_episode) does), steps all copies, then
    /// learns their transitions in copy order. The step size and
    /// exploration are the schedule's at the batch's start. A copy's
    /// episode ends when it terminates, is truncated, or has taken
    /// `steps_per_episode` steps. The budget is checked between batches:
    /// the last batch may end up to `copies - 1` episodes beyond
    /// `episodes`, or `copies - 1` steps beyond `total_steps`, and the
    /// copies' episodes still in flight then stay unfinished (uncounted).
    ///
    /// With one copy this is the same learner as [`train`](Self::train)
    /// but for the order of the random draws of the environment and the
    /// agent.
    pub fn train_vector<E, O>(&mut self, env: &mut E, observer: &mut O, rng: &mut Stream)
    where
        E: VectorEnvironment<Observation = Q::Observation> + ?Sized,
        O: Observer<Q>,
    {
        let mut run = self.start_vector(env, rng);
        while !self.budget_spent() {
            self.run_batch(&mut run, env, observer, rng);
        }
    }

    /// Resets every copy of `env`: the start of a run that
    /// [`run_batch`](Self::run_batch) continues batch by batch (as
    /// [`train_vector`](Self::train_vector) does, for a caller that scores
    /// the policy between batches).
    pub(crate) fn start_vector<E>(&self, env: &mut E, rng: &mut Stream) -> VectorRun<Q>
    where
        E: VectorEnvironment<Observation = Q::Observation> + ?Sized,
    {
        let n = env.copies();
        let observations = env.reset(rng);
        assert_eq!(observations.len(), n, "one observation per copy");
        VectorRun {
            observations,
            at: (0..n).map(|_| self.table.cursor()).collect(),
            next: self.table.cursor(),
            locals: vec![0; n],
            actions: vec![0; n],
            taken: vec![0; n],
            waiting: vec![false; n],
        }
    }

    /// One batch of a vector run (see [`train_vector`](Self::train_vector)).
    pub(crate) fn run_batch<E, O>(
        &mut self,
        run: &mut VectorRun<Q>,
        env: &mut E,
        observer: &mut O,
        rng: &mut Stream,
    ) where
        E: VectorEnvironment<Observation = Q::Observation> + ?Sized,
        O: Observer<Q>,
    {
        let n = run.observations.len();
        let (episode_alpha, epsilon) = self.schedule();
        for i in 0..n {
            // Every cursor afresh: the last batch's updates moved `Q`.
            self.table.locate(&run.observations[i], &mut run.at[i]);
            run.locals[i] = if rng.random::<f32>() < epsilon {
                self.explore.sample(rng)
            } else {
                self.table.greedy(&run.at[i])
            };
            run.actions[i] = self.table.global(run.locals[i]);
        }
        let steps = env.step(&run.actions, rng);
        assert_eq!(steps.len(), n, "one step per copy");
        for (i, VectorStep { step, restart }) in steps.into_iter().enumerate() {
            let local = run.locals[i];
            let reward = step.reward as f32;
            let alpha = visit_alpha(
                self.params.alpha_by_visits.as_ref(),
                &mut self.visits,
                episode_alpha,
                || self.table.visit_slot(&run.at[i], local),
            );
            let target = td_target(
                &self.table,
                self.gamma,
                reward,
                step.terminated,
                &step.observation,
                &mut run.next,
            );
            self.table.learn(&run.at[i], local, target, alpha, None);
            observer.transition(&Experience {
                from: &run.observations[i],
                from_at: &run.at[i],
                local,
                reward,
                next: &step.observation,
                next_at: &run.next,
                terminated: step.terminated,
                alpha,
                copy: i,
            });
            self.steps += 1;
            run.taken[i] += 1;
            if step.terminated || step.truncated || run.taken[i] >= self.params.steps_per_episode {
                run.taken[i] = 0;
                self.episode += 1;
                observer.copy_done(i, self.episode, &self.table);
                match restart.filter(|_| step.terminated || step.truncated) {
                    Some(first) => run.observations[i] = first,
                    None => run.waiting[i] = true,
                }
            } else {
                run.observations[i] = step.observation;
            }
        }
        if run.waiting.contains(&true) {
            for (i, first) in env.restart(&run.waiting, rng).into_iter().enumerate() {
                if run.waiting[i] {
                    run.observations[i] = first.expect("a restarted copy has a first observation");
                    run.waiting[i] = false;
                }
            }
        }
    }
}

/// The step size of one update: the episode's, or with step sizes by visit
/// count, the count's for the pair at `slot()` (counted here), floored at
/// the episode's.
#[inline]
fn visit_alpha(
    by_visits: Option<&VisitAlpha>,
    visits: &mut [u32],
    episode_alpha: f32,
    slot: impl FnOnce() -> usize,
) -> f32 {
    match by_visits {
        None => episode_alpha,
        Some(v) => {
            let n = &mut visits[slot()];
            *n = n.saturating_add(1);
            (v.at(*n) as f32).max(episode_alpha)
        }
    }
}

/// Q-learning's target for a transition: the reward alone when it
/// terminated, else the reward plus `gamma` times the greedy value at
/// `next` (where `at` is placed).
#[inline]
fn td_target<Q: ActionValues>(
    table: &Q,
    gamma: f32,
    reward: f32,
    terminated: bool,
    next: &Q::Observation,
    at: &mut Q::Cursor,
) -> f32 {
    if terminated {
        reward
    } else {
        table.locate(next, at);
        reward + gamma * table.best(at)
    }
}

/// The copies of a vector environment between two batches of
/// [`QLearner::run_batch`]: where each copy is, and how far into its
/// episode.
#[derive(Debug)]
pub(crate) struct VectorRun<Q: ActionValues> {
    observations: Vec<Q::Observation>,
    at: Vec<Q::Cursor>,
    next: Q::Cursor,
    locals: Vec<usize>,
    actions: Vec<usize>,
    taken: Vec<usize>,
    waiting: Vec<bool>,
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: &str = "episodes = 30000\nsteps_per_episode = 100\nalpha = 0.1\nepsilon = 0.1\n\
                         initial_q = 10.0\ntilings = 8\ntile_width = 0.08\n";

    #[test]
    fn visit_step_sizes_are_one_optional_key() {
        // Absent: today's learner, written without the key.
        let plain: QLearning = toml::from_str(PAPER).unwrap();
        assert_eq!(plain.alpha_by_visits, None);
        assert!(!toml::to_string(&plain).unwrap().contains("alpha_by_visits"));
        // Present: `[c, omega]`, and it round-trips.
        let text = format!("{PAPER}alpha_by_visits = [1.0, 0.6]\n");
        let by_visits: QLearning = toml::from_str(&text).unwrap();
        assert_eq!(by_visits.alpha_by_visits, Some(VisitAlpha { c: 1.0, omega: 0.6 }));
        let again: QLearning = toml::from_str(&toml::to_string(&by_visits).unwrap()).unwrap();
        assert_eq!(again, by_visits);
        by_visits.check_ref().unwrap();
        for bad in [
            "[0.0, 0.6]",
            "[1.5, 0.6]",
            "[1.0, 0.0]",
            "[1.0, 1.2]",
            "[1.0, nan]",
        ] {
            let learner: QLearning = toml::from_str(&format!("{PAPER}alpha_by_visits = {bad}\n")).unwrap();
            let error = learner.check_ref().unwrap_err().to_string();
            assert!(error.contains("alpha_by_visits"), "{bad}: {error}");
        }
    }

    #[test]
    fn a_step_budget_ends_at_an_episode_boundary_and_anneals_over_steps() {
        use crate::action_set::ActionSet;
        use crate::env::FiniteEnv;
        use crate::gridworld::{GridWorld, Map};
        use crate::learn::Task;

        let (mdp, _) = GridWorld::default()
            .compile(&Map::parse("...\n..G\n", false).unwrap())
            .unwrap();
        let mut env = FiniteEnv::new(&mdp);
        let set = ActionSet::full(164);
        // 100-step episodes: a budget of 1,050 steps takes 11 episodes
        // (the 11th starts at 1,000 < 1,050), though 50 are allowed.
        let params = QLearning {
            total_steps: Some(1050),
            ..QLearning::annealed(50)
        }
        .check()
        .unwrap();
        let mut learner = mdp.learner(&set, &params).unwrap();
        let mut rng = crate::rng::stream(1, "test", 0);
        learner.train(&mut env, &mut (), &mut rng);
        assert_eq!((learner.episodes_done(), learner.steps_done()), (11, 1100));
        // The schedule's ends are the fractions' ends.
        let alpha = params.alpha;
        assert_eq!(alpha.at_fraction(0.0), alpha.at(0, 50));
        assert!((alpha.at_fraction(1.0) - alpha.at(49, 50)).abs() < 1e-15);
        let zero = QLearning {
            total_steps: Some(0),
            ..QLearning::annealed(50)
        };
        assert_eq!(zero.check().unwrap_err().name, "total_steps");
    }

    /// Copies of a finite environment as a vector environment that never
    /// restarts a copy by itself.
    struct Copies(Vec<crate::env::FiniteEnv>);

    impl VectorEnvironment for Copies {
        type Observation = usize;

        fn copies(&self) -> usize {
            self.0.len()
        }

        fn observation_space(&self) -> &crate::env::ObservationSpace {
            self.0[0].observation_space()
        }

        fn action_space(&self) -> &crate::mdp::ActionSpace {
            self.0[0].action_space()
        }

        fn discount(&self) -> f64 {
            self.0[0].discount()
        }

        fn reset(&mut self, rng: &mut Stream) -> Vec<usize> {
            self.0.iter_mut().map(|e| e.reset(rng).0).collect()
        }

        fn step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<usize>> {
            self.0
                .iter_mut()
                .zip(actions)
                .map(|(e, &a)| VectorStep {
                    step: e.step(a, rng),
                    restart: None,
                })
                .collect()
        }

        fn restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<usize>> {
            self.0
                .iter_mut()
                .zip(which)
                .map(|(e, &w)| w.then(|| e.reset(rng).0))
                .collect()
        }
    }

    #[test]
    fn a_vector_environment_is_learned_in_batches_within_the_budget() {
        use crate::env::FiniteEnv;
        use crate::gridworld::{GridWorld, Map};
        use crate::learn::Task;

        let (mdp, _) = GridWorld::default()
            .compile(&Map::parse("...\n..G\n", false).unwrap())
            .unwrap();
        let set = ActionSet::full(164);
        for (copies, budget) in [(1, None), (4, None), (3, Some(1234))] {
            let mut env = Copies((0..copies).map(|_| FiniteEnv::new(&mdp)).collect());
            let params = QLearning {
                total_steps: budget,
                ..QLearning::annealed(40)
            }
            .check()
            .unwrap();
            let mut learner = mdp.learner(&set, &params).unwrap();
            let mut rng = crate::rng::stream(1, "test", 0);
            learner.train_vector(&mut env, &mut (), &mut rng);
            // 100-step episodes end together in every copy: the last batch
            // ends `copies` episodes at once.
            let episodes = learner.episodes_done();
            match budget {
                None => {
                    assert!((40..40 + copies).contains(&episodes), "{episodes}");
                    assert_eq!(learner.steps_done(), 100 * episodes as u64);
                }
                // A step budget ends at a batch, the copies' episodes in
                // flight unfinished.
                Some(t) => {
                    assert!((t..t + copies as u64).contains(&learner.steps_done()));
                    assert_eq!(episodes, 3 * (learner.steps_done() / 300) as usize);
                }
            }
            // Every copy's transitions were learned: each state was left
            // by some action whose value moved from the initial 0.
            assert!((0..6).all(|s| learner.table.row(s).iter().any(|&q| q != 0.0)));
        }
    }

    #[test]
    fn visit_step_sizes_follow_c_over_n_to_the_omega() {
        let v = VisitAlpha { c: 0.5, omega: 0.5 };
        assert_eq!(v.at(1), 0.5);
        assert!((v.at(4) - 0.25).abs() < 1e-15);
        assert!((v.at(100) - 0.05).abs() < 1e-15);
    }
}
