//! Randomized task perturbation (Sherstov & Stone, Figure 6).
//!
//! Each of `k` trials puts every state in a set `F` with probability `phi`
//! and holds each state of `F` at a value drawn uniformly from
//! `[v_min, v_max]`, which induces an artificial task with a different
//! outcome-value-vector makeup in the same environment. The optimal actions
//! of the perturbed tasks outside `F` are added to the transferred set.
//!
//! Two forms:
//! * [`rtp_exact`]: each perturbed task solved by value iteration with `F`'s
//!   values held (the exact counterpart, and fast);
//! * [`learn_auxiliary`] with an [`Rtp`]: the paper's data-economical form,
//!   the `k` perturbed tables `Q+_k` learned inside the auxiliary Q-learning
//!   run from the same `(s, a, r, s')` quadruples, with no extra
//!   environment steps. It is written once over [`Task`]: `F` is a
//!   [`FixedSet`] of the task's observations — fixed-valued states for
//!   `Discrete` observations ([`FixedStates`]), fixed-valued regions for
//!   `Box` ones (e.g. [`FixedRegions`](crate::continuous_states::FixedRegions)).
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05, Figure 6 and "Extensions to Continuous
//! Domains".

use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::action_set::{ActionSet, Keep};
use crate::env::VectorEnvironment;
use crate::error::{ParamError, RunError, check_range};
use crate::learn::{ActionValues, Copies, EveryEpisodes, Experience, HeldTargets, Observer, QLearning, Task};
use crate::mdp::FiniteMdp;
use crate::rng::Stream;
use crate::solve::{OptimalSolution, Restriction, SolveOptions};
use crate::transfer::Solver;
use crate::transfer::diagnostics::{Diagnostics, Recorder};

/// Where `v_min` and `v_max` come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ValueRange {
    /// `r_min / (1 - gamma)` and `r_max / (1 - gamma)` from the model's
    /// reward table.
    Model,
    /// The same from the smallest and largest reward observed so far (the
    /// model-free form only): each fixed value is `v_min + u (v_max - v_min)`
    /// with `u ~ U[0, 1)` drawn once, so it moves as the estimates widen.
    Observed,
}

impl ValueRange {
    /// The names `FromStr` accepts: `model`, `observed`.
    pub const NAMES: [&'static str; 2] = ["model", "observed"];
}

impl std::str::FromStr for ValueRange {
    type Err = String;

    /// `model` or `observed`, as the configuration spells them.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "model" => Ok(ValueRange::Model),
            "observed" => Ok(ValueRange::Observed),
            _ => Err(format!("expected \"model\" or \"observed\", found {s:?}")),
        }
    }
}

/// RTP parameters; [`Rtp::paper`] gives phi = 0.1, k = 10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rtp {
    /// Probability that a state is put in `F`.
    pub phi: f64,
    /// Number of perturbed tasks `k`.
    pub trials: usize,
    /// Source of `[v_min, v_max]`.
    pub value_range: ValueRange,
}

impl Rtp {
    /// The paper's settings.
    pub fn paper() -> Self {
        Self {
            phi: 0.1,
            trials: 10,
            value_range: ValueRange::Model,
        }
    }

    /// Most perturbed tasks (`trials`): each is a table as large as the
    /// task's, so a typo must not become an allocation of gigabytes.
    pub const MAX_TRIALS: usize = 1_000;

    /// Validates phi in `[0, 1]` and `1 <= k <= MAX_TRIALS`.
    pub fn check(&self) -> Result<(), ParamError> {
        self.check_ref()
    }

    /// Validates phi in `[0, 1]` and `1 <= k <= MAX_TRIALS`.
    fn check_ref(&self) -> Result<(), ParamError> {
        check_range("phi", self.phi, 0.0, 1.0)?;
        if self.trials == 0 {
            return Err(ParamError::new("trials", "must be at least 1"));
        }
        if self.trials > Self::MAX_TRIALS {
            return Err(ParamError::new(
                "trials",
                format!("is {}; the limit is {}", self.trials, Self::MAX_TRIALS),
            ));
        }
        Ok(())
    }
}

/// RTP's set `F` over a task's observations: the value each fixed
/// observation holds (NaN outside `F`), drawn as `v_min + u (v_max - v_min)`
/// with `u ~ U[0, 1)` so the range can be re-estimated.
pub trait FixedSet<O> {
    /// The value held at `observation`, NaN if it is not in `F`.
    fn value(&self, observation: &O) -> f32;

    /// Whether `observation` is in `F`.
    #[inline]
    fn contains(&self, observation: &O) -> bool {
        !self.value(observation).is_nan()
    }

    /// Re-maps every fixed value to the range `(v_min, v_max)`.
    fn rescale(&mut self, range: (f64, f64));

    /// The fixed values, for reporting (state or region order).
    fn fixed_values(&self) -> Vec<Option<f64>>;

    /// For a set over the states `0..n` of a `Discrete` observation space:
    /// the value held at each state (NaN outside `F`). `None` otherwise.
    fn state_values(&self) -> Option<&[f32]> {
        None
    }

    /// For a set with [`state_values`](Self::state_values): the state of
    /// `observation`.
    fn state_index(&self, observation: &O) -> Option<usize> {
        let _ = observation;
        None
    }
}

/// `F` over the states of a `Discrete` observation space: each state in `F`
/// with probability `phi`, independently.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedStates {
    u: Vec<Option<f64>>,
    values: Vec<f32>,
    range: (f64, f64),
}

impl FixedStates {
    /// Draws `F` over `n` states: per state, membership (`U[0,1) < phi`) and
    /// then `u`, two draws each.
    pub fn draw(n: usize, phi: f64, range: (f64, f64), rng: &mut impl Rng) -> Self {
        let u = (0..n)
            .map(|_| {
                let in_f = rng.random::<f64>() < phi;
                let u = rng.random::<f64>();
                in_f.then_some(u)
            })
            .collect();
        let mut fixed = Self {
            u,
            values: Vec::new(),
            range,
        };
        fixed.rescale(range);
        fixed
    }

    /// Per state, the value held if it is in `F`.
    pub(crate) fn values_f64(&self, (lo, hi): (f64, f64)) -> Vec<Option<f64>> {
        self.u.iter().map(|u| u.map(|u| lo + u * (hi - lo))).collect()
    }
}

impl FixedSet<usize> for FixedStates {
    #[inline]
    fn value(&self, s: &usize) -> f32 {
        self.values[*s]
    }

    fn rescale(&mut self, (lo, hi): (f64, f64)) {
        self.range = (lo, hi);
        self.values = self
            .u
            .iter()
            .map(|u| u.map_or(f32::NAN, |u| (lo + u * (hi - lo)) as f32))
            .collect();
    }

    /// Exactly `v_min + u (v_max - v_min)` in `f64`.
    fn fixed_values(&self) -> Vec<Option<f64>> {
        self.values_f64(self.range)
    }

    fn state_values(&self) -> Option<&[f32]> {
        Some(&self.values)
    }

    #[inline]
    fn state_index(&self, s: &usize) -> Option<usize> {
        Some(*s)
    }
}

/// `F` over feature observations (the active indices of
/// [`ActiveFeatures`](crate::learn::ActiveFeatures)): an observation is in
/// `F` when its first active feature is, each of the `n` features in `F`
/// with probability `phi` (drawn as [`FixedStates`] draws states). With
/// tiles3's indices the first feature is the tile of the first tiling, so
/// `F` is a set of that tiling's tiles, as [`BoxRegions`](super::BoxRegions)
/// is a set of cells of a grid.
///
/// ```
/// use action_transfer::transfer::{FixedFeatures, FixedSet};
/// let mut rng = action_transfer::rng::stream(1, "doc", 0);
/// let f = FixedFeatures::draw(4, 1.0, (-1.0, 0.0), &mut rng);
/// // Every feature is in `F`, so every observation is, by its first one.
/// assert!(f.contains(&vec![3u32, 0]));
/// let none = FixedFeatures::draw(4, 0.0, (-1.0, 0.0), &mut rng);
/// assert!(!none.contains(&vec![3u32, 0]));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FixedFeatures(FixedStates);

impl FixedFeatures {
    /// Draws `F` over `n` features (see [`FixedStates::draw`]).
    pub fn draw(n: usize, phi: f64, range: (f64, f64), rng: &mut impl Rng) -> Self {
        Self(FixedStates::draw(n, phi, range, rng))
    }
}

impl<O: AsRef<[u32]>> FixedSet<O> for FixedFeatures {
    #[inline]
    fn value(&self, observation: &O) -> f32 {
        self.0.value(&(observation.as_ref()[0] as usize))
    }

    fn rescale(&mut self, range: (f64, f64)) {
        self.0.rescale(range);
    }

    /// Per feature, in feature order.
    fn fixed_values(&self) -> Vec<Option<f64>> {
        self.0.fixed_values()
    }
}

/// The action set of a perturbed task's greedy policy over the `points`
/// outside `F`, or `None` if every point is in `F`.
fn trial_set<Q: ActionValues, F: FixedSet<Q::Observation>>(
    table: &Q,
    fixed: &F,
    points: &[Q::Observation],
    n_actions: usize,
) -> Option<ActionSet> {
    let mut at = table.cursor();
    // The rule of `ActionSet::of_values`, over the table's own actions. (A
    // row without a finite maximum fails the finiteness check after this.)
    let choices: Vec<usize> = points
        .iter()
        .filter(|p| !fixed.contains(p))
        .map(|p| {
            let row = table.q_values(p, &mut at);
            table.global(Keep::Greedy.kept(&row).map_or(0, |kept| kept[0]))
        })
        .collect();
    (!choices.is_empty()).then(|| ActionSet::from_counts(choices, n_actions))
}

/// A task that RTP can solve exactly (its model-based form): the task's
/// own optimal set and, for a perturbation `F`, the set of the perturbed
/// task's optimal policy over the points outside `F`. [`rtp_exact`] is
/// written once over it; finite MDPs implement it with action sets, the
/// continuous-action grid world with sets of `p`-intervals.
pub trait ExactRtp {
    /// The sets the task's exact solutions give.
    type Set;
    /// How a set is formed from a solution (a finite MDP: the solver's
    /// options).
    type Options: Copy;
    /// What can go wrong.
    type Error: From<ParamError>;

    /// The states a perturbation draws `F` from.
    fn n_states(&self) -> usize;

    /// `[v_min, v_max]` from the model's rewards (where held values are
    /// drawn).
    fn value_range(&self) -> (f64, f64);

    /// The set of the task's own optimal policy (the unperturbed trial).
    fn optimal_set(&self, options: Self::Options) -> Result<Self::Set, Self::Error>;

    /// The set of the optimal policy of the task with `fixed`'s states held
    /// at their values, over the points outside `F`; `None` if every point
    /// is in `F`.
    fn perturbed_set(
        &self,
        fixed: &FixedStates,
        options: Self::Options,
    ) -> Result<Option<Self::Set>, Self::Error>;

    /// RTP's set: `sets` (the unperturbed one first) with their relevances
    /// averaged, and `provenance` added to the set's own.
    fn rtp_set(
        &self,
        sets: &[Self::Set],
        provenance: serde_json::Map<String, serde_json::Value>,
        options: Self::Options,
    ) -> Result<Self::Set, Self::Error>;
}

impl ExactRtp for FiniteMdp {
    type Set = ActionSet;
    type Options = SolveOptions;
    type Error = ParamError;

    fn n_states(&self) -> usize {
        FiniteMdp::n_states(self)
    }

    fn value_range(&self) -> (f64, f64) {
        FiniteMdp::value_range(self)
    }

    fn optimal_set(&self, options: SolveOptions) -> Result<ActionSet, ParamError> {
        Ok(ActionSet::optimal(self, options))
    }

    fn perturbed_set(
        &self,
        fixed: &FixedStates,
        options: SolveOptions,
    ) -> Result<Option<ActionSet>, ParamError> {
        let perturbed = OptimalSolution::solve(
            self,
            Restriction {
                actions: None,
                fixed: Some(&fixed.fixed_values()),
            },
            options,
        );
        let points = self.relevance_points();
        let choices: Vec<usize> = points
            .iter()
            .filter(|s| !fixed.contains(s))
            .map(|&s| perturbed.policy[s])
            .collect();
        Ok((!choices.is_empty()).then(|| ActionSet::from_counts(choices, self.n_actions())))
    }

    fn rtp_set(
        &self,
        sets: &[ActionSet],
        provenance: serde_json::Map<String, serde_json::Value>,
        _: SolveOptions,
    ) -> Result<ActionSet, ParamError> {
        let mut set = ActionSet::average(sets, self.n_actions());
        set.provenance.extend(provenance);
        Ok(set)
    }
}

/// RTP by exact solution: `k` perturbed tasks, each with a random set `F`
/// of states (each state in `F` with probability `phi`) held at values
/// uniform in `[v_min, v_max]` and the rest solved exactly; each trial's
/// optimal actions outside `F` join the task's own optimal set, relevances
/// averaged over the `k + 1` trials (the unperturbed one first).
///
/// ```
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::solve::SolveOptions;
/// use action_transfer::transfer::{Rtp, rtp_exact};
/// use rand::SeedableRng;
///
/// let map = Map::parse("....\n...G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
/// let set = rtp_exact(&mdp, &Rtp::paper(), SolveOptions::default(), &mut rng).unwrap();
/// assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
/// ```
pub fn rtp_exact<T: ExactRtp>(
    task: &T,
    rtp: &Rtp,
    options: T::Options,
    rng: &mut impl Rng,
) -> Result<T::Set, T::Error> {
    rtp.check()?;
    Solver::Exact.check_rtp(rtp)?;
    let range = task.value_range();
    // Each trial's F is drawn as its turn comes and dropped after its
    // solve, so one trial's state is held at a time. No solve draws from
    // `rng`, so the draws are those of drawing every F first.
    let fixed = (0..rtp.trials).map(|_| FixedStates::draw(task.n_states(), rtp.phi, range, rng));
    rtp_exact_with(task, rtp, fixed, options)
}

/// RTP by exact solution with given perturbations: one perturbed task per
/// `F` of `fixed` (its held values as drawn), taken one at a time, as
/// [`rtp_exact`].
pub(crate) fn rtp_exact_with<T: ExactRtp, F: std::borrow::Borrow<FixedStates>>(
    task: &T,
    rtp: &Rtp,
    fixed: impl IntoIterator<Item = F>,
    options: T::Options,
) -> Result<T::Set, T::Error> {
    let mut sets = vec![task.optimal_set(options)?];
    for f in fixed {
        sets.extend(task.perturbed_set(f.borrow(), options)?);
    }
    let mut provenance = serde_json::Map::new();
    provenance.insert("method".into(), "rtp".into());
    provenance.insert("phi".into(), rtp.phi.into());
    provenance.insert("trials".into(), rtp.trials.into());
    provenance.insert("form".into(), "exact".into());
    task.rtp_set(&sets, provenance, options)
}

/// The `k` perturbed tables `Q+_k` learning from a learner's transitions
/// (an [`Observer`]; Figure 6, line 8). The tables must have the learner's
/// shape (action set, codings), so they read the learner's cursors. Per
/// transition `(x, a, r, x')` and trial `k`:
/// * if `x` is in `F_k`, `Q+_k` is not updated;
/// * otherwise the target is `r` if the episode terminated, else
///   `r + gamma v` with `v` the held value if `x'` is in `F_k`, else
///   `max_a' Q+_k(x', a')`; optionally clipped to `[v_min, v_max]`.
#[derive(Debug, Clone)]
pub struct PerturbedTables<Q: ActionValues, F> {
    /// The `k` tables, side by side where the representation allows
    /// ([`ActionValues::Copies`]).
    copies: Q::Copies,
    fixed: Vec<F>,
    gamma: f32,
    clip: Option<(f32, f32)>,
    scratch: Vec<f32>,
    /// Per table, this transition's target, NaN where the table does not
    /// learn from it (one per lane for tables side by side, NaN in the
    /// padding lanes).
    targets: Vec<f32>,
    /// For tables side by side over states: the held values laid out as
    /// the tables are, `held[s * lanes + j]` for table `j` (NaN outside
    /// `F_j`; 0 in the padding lanes, which therefore never learn), so a
    /// transition's targets are one vector operation.
    held: Option<Vec<f32>>,
    /// With [`ValueRange::Observed`]: the smallest and largest reward so far.
    observed: Option<Option<(f32, f32)>>,
}

impl<Q: ActionValues, F: FixedSet<Q::Observation>> PerturbedTables<Q, F> {
    /// One copy of `table` per entry of `fixed`. With `observe_rewards`,
    /// the fixed values follow `[r_min, r_max] / (1 - gamma)` of the
    /// rewards observed so far.
    pub fn new(
        table: &Q,
        fixed: Vec<F>,
        gamma: f64,
        clip: Option<(f64, f64)>,
        observe_rewards: bool,
    ) -> Self {
        let k = fixed.len();
        let copies = Q::Copies::new(table, k);
        let width = copies.lanes().unwrap_or(k).max(k);
        let mut tables = Self {
            copies,
            scratch: vec![0.0; table.n_actions()],
            targets: vec![f32::NAN; width],
            held: None,
            fixed,
            gamma: gamma as f32,
            clip: clip.map(|(lo, hi)| (lo as f32, hi as f32)),
            observed: observe_rewards.then_some(None),
        };
        tables.lay_out_held();
        tables
    }

    /// Builds [`held`](Self::held) when the tables are side by side and
    /// every `F` is over the same states.
    fn lay_out_held(&mut self) {
        self.held = None;
        let Some(lanes) = self.copies.lanes() else {
            return;
        };
        let Some(n) = self
            .fixed
            .first()
            .and_then(|f| f.state_values())
            .map(<[f32]>::len)
        else {
            return;
        };
        let mut held = vec![0.0f32; n * lanes];
        for (j, f) in self.fixed.iter().enumerate() {
            match f.state_values() {
                Some(values) if values.len() == n => {
                    for (s, &x) in values.iter().enumerate() {
                        held[s * lanes + j] = x;
                    }
                }
                _ => return,
            }
        }
        self.held = Some(held);
    }

    /// The learned perturbed tasks.
    pub fn into_perturbed(self) -> Vec<Perturbed<Q, F>> {
        self.copies
            .into_tables()
            .into_iter()
            .zip(self.fixed)
            .map(|(table, fixed)| Perturbed { fixed, table })
            .collect()
    }

    fn track(&mut self, r: f32) {
        if let Some(observed) = &mut self.observed {
            let (lo, hi) = observed.map_or((r, r), |(lo, hi)| (lo.min(r), hi.max(r)));
            if *observed != Some((lo, hi)) {
                *observed = Some((lo, hi));
                let scale = 1.0 / (1.0 - f64::from(self.gamma));
                for f in &mut self.fixed {
                    f.rescale((f64::from(lo) * scale, f64::from(hi) * scale));
                }
                if let Some(clip) = &mut self.clip {
                    *clip = ((f64::from(lo) * scale) as f32, (f64::from(hi) * scale) as f32);
                }
                if self.held.is_some() {
                    self.lay_out_held();
                }
            }
        }
    }

    /// [`Observer::transition`] for tables side by side over states: the
    /// same per-table arithmetic as the general path, for all lanes at once.
    /// `false` if it does not apply.
    #[inline]
    fn transition_side_by_side(&mut self, e: &Experience<'_, Q>) -> bool {
        let Some(held) = &self.held else {
            return false;
        };
        let first = &self.fixed[0];
        let (Some(from), Some(next), Some(lanes)) = (
            first.state_index(e.from),
            first.state_index(e.next),
            self.copies.lanes(),
        ) else {
            return false;
        };
        let rule = HeldTargets {
            reward: e.reward,
            gamma: self.gamma,
            terminated: e.terminated,
            clip: self.clip,
            held_from: &held[from * lanes..(from + 1) * lanes],
            held_next: &held[next * lanes..(next + 1) * lanes],
        };
        self.copies
            .learn_held(e.from_at, e.next_at, e.local, &rule, e.alpha)
    }
}

impl<Q: ActionValues, F: FixedSet<Q::Observation>> Observer<Q> for PerturbedTables<Q, F> {
    /// Every table's target first (each from its own values before this
    /// transition), then all tables' updates at once.
    #[inline]
    fn transition(&mut self, e: &Experience<'_, Q>) {
        self.track(e.reward);
        if self.transition_side_by_side(e) {
            return;
        }
        let copies = &self.copies;
        for (j, fixed) in self.fixed.iter().enumerate() {
            if fixed.contains(e.from) {
                self.targets[j] = f32::NAN;
                continue;
            }
            let mut target = if e.terminated {
                e.reward
            } else {
                let held = fixed.value(e.next);
                let next_value = if held.is_nan() {
                    copies.max_value(j, e.next_at, &mut self.scratch)
                } else {
                    held
                };
                e.reward + self.gamma * next_value
            };
            if let Some((lo, hi)) = self.clip {
                target = target.clamp(lo, hi);
            }
            self.targets[j] = target;
        }
        self.copies.learn(e.from_at, e.local, &self.targets, e.alpha);
    }
}

/// One of RTP's perturbed tasks after learning: `F` and the learned `Q+`
/// (entries at observations in `F` are never updated).
#[derive(Debug, Clone)]
pub struct Perturbed<Q, F> {
    /// The fixed set.
    pub fixed: F,
    /// The learned `Q+`.
    pub table: Q,
}

/// RTP inside an auxiliary run: its parameters and how targets are kept in
/// range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuxiliaryRtp {
    /// phi, k and where `[v_min, v_max]` comes from.
    pub rtp: Rtp,
    /// Clip the perturbed tables' targets to `[v_min, v_max]` (the range
    /// observed so far, with an observed value range). They are clipped
    /// anyway when the learner's representation is not an averager
    /// ([`ActionValues::is_averager`](crate::learn::ActionValues::is_averager)).
    pub clip_targets: bool,
}

/// What solving an auxiliary task by Q-learning yields.
#[derive(Debug, Clone)]
pub struct AuxiliaryResult<Q, F> {
    /// Regular transfer: the learned greedy policy's action set over the
    /// task's relevance points.
    pub regular: ActionSet,
    /// RTP's set, when RTP ran inside the same run.
    pub rtp: Option<ActionSet>,
    /// The learned `Q` (full action set).
    pub table: Q,
    /// RTP's perturbed tasks as learned: one per trial.
    pub perturbed: Vec<Perturbed<Q, F>>,
    /// Environment steps taken.
    pub steps: u64,
    /// How the run went (episodes that terminated, a learning curve), and
    /// the warnings it gives.
    pub diagnostics: Diagnostics,
}

/// A task whose auxiliary solution can carry RTP: it says how `F` is drawn
/// over its observations.
pub trait Perturbable: Task {
    /// `F` over this task's observations.
    type Fixed: FixedSet<Self::Observation> + Clone;

    /// Draws one `F` with fraction `phi` and values in `range`.
    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<Self::Fixed, ParamError>;

    /// `[v_min, v_max]` from the task's reward model, if it has one.
    fn value_range(&self) -> Option<(f64, f64)>;

    /// Refuses RTP settings this task cannot run.
    fn check_rtp(&self, rtp: &AuxiliaryRtp) -> Result<(), ParamError> {
        rtp.rtp.check()
    }

    /// Notes how RTP ran in `set`'s provenance.
    fn describe_rtp(&self, set: &mut ActionSet) {
        set.provenance.insert("form".into(), "q-learning".into());
    }
}

impl Perturbable for FiniteMdp {
    type Fixed = FixedStates;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<FixedStates, ParamError> {
        Ok(FixedStates::draw(self.n_states(), phi, range, rng))
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        Some(FiniteMdp::value_range(self))
    }
}

/// Solves an auxiliary task by Q-learning over the full action set (the
/// paper: 1 million episodes with annealing), optionally with RTP's `k`
/// perturbed tables learned from the same transitions. `progress` is called
/// with the number of episodes done, every 1,000 episodes.
///
/// The perturbations come from their own stream (seeded by one draw of
/// `rng`), so the learner sees the same experience with or without RTP:
/// regular transfer from an RTP run equals regular transfer from a plain
/// run with the same seed.
pub fn learn_auxiliary<T: Perturbable>(
    task: &T,
    params: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    rng: &mut Stream,
    progress: &mut dyn FnMut(usize),
) -> Result<AuxiliaryResult<T::Q, T::Fixed>, RunError> {
    auxiliary(task, None, params, rtp, rng, progress)
}

/// The same solution learned on the copies of a vector environment of the
/// task (`env`, standing in for [`Task::env`]) in batches
/// ([`QLearner::train_vector`](crate::learn::QLearner::train_vector)):
/// every transition of every copy feeds the learner, RTP's perturbed
/// tables and the diagnostics, as one environment's would.
pub fn learn_auxiliary_vector<T: Perturbable>(
    task: &T,
    env: &mut dyn VectorEnvironment<Observation = T::Observation>,
    params: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    rng: &mut Stream,
    progress: &mut dyn FnMut(usize),
) -> Result<AuxiliaryResult<T::Q, T::Fixed>, RunError> {
    auxiliary(task, Some(env), params, rtp, rng, progress)
}

fn auxiliary<T: Perturbable>(
    task: &T,
    vector: Option<&mut dyn VectorEnvironment<Observation = T::Observation>>,
    params: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    rng: &mut Stream,
    progress: &mut dyn FnMut(usize),
) -> Result<AuxiliaryResult<T::Q, T::Fixed>, RunError> {
    if let Some(r) = rtp {
        task.check_rtp(r)?;
    }
    let params = params.clone().check()?;
    let n_actions = task.action_space().len();
    let full = ActionSet::full(n_actions);
    let mut learner = task.learner(&full, &params)?;
    let mut perturbation_rng = Stream::seed_from_u64(rng.random());
    let observe_rewards = rtp.is_some_and(|r| r.rtp.value_range == ValueRange::Observed);
    let range = match task.value_range() {
        Some(range) => range,
        None if observe_rewards || rtp.is_none() => (0.0, 0.0),
        None => {
            return Err(ParamError::new(
                "value_range",
                "this task has no reward model: use the observed range (value_range = \"observed\")",
            )
            .into());
        }
    };
    let fixed = match rtp {
        Some(r) => (0..r.rtp.trials)
            .map(|_| task.draw_fixed(r.rtp.phi, range, &mut perturbation_rng))
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    // An averager stays in range by itself; anything else may diverge off
    // policy, so its perturbed targets are clipped.
    let clip = rtp
        .is_some_and(|r| r.clip_targets || !learner.table.is_averager())
        .then_some(range);
    // Without RTP there are no perturbed tables (not even a stack's
    // padding lanes) to keep beside the learner.
    let mut tables = rtp
        .is_some()
        .then(|| PerturbedTables::new(&learner.table, fixed, task.discount(), clip, observe_rewards));
    let mut recorder = Recorder::new(&params, task.terminates(), &learner.table);
    let mut watch = (
        EveryEpisodes {
            every: 1000,
            call: progress,
        },
        &mut recorder,
    );
    let mut vector = vector;
    match (vector.as_deref_mut(), tables.as_mut()) {
        (None, Some(tables)) => learner.train(&mut task.env(), &mut (tables, &mut watch), rng),
        (None, None) => learner.train(&mut task.env(), &mut watch, rng),
        (Some(env), Some(tables)) => learner.train_vector(env, &mut (tables, &mut watch), rng),
        (Some(env), None) => learner.train_vector(env, &mut watch, rng),
    }
    let points = task.relevance_points();
    let regular = trial_set(&learner.table, &NoneFixed, &points, n_actions)
        .unwrap_or_else(|| ActionSet::full(n_actions))
        .with_method("regular");
    let perturbed = tables.map(PerturbedTables::into_perturbed).unwrap_or_default();
    super::diagnostics::check_finite(&learner.table, &perturbed, &points)?;
    let rtp_set = rtp.map(|r| {
        let trials = perturbed
            .iter()
            .filter_map(|p| trial_set(&p.table, &p.fixed, &points, n_actions))
            .collect();
        let mut set = ActionSet::rtp_union(&regular, trials, r.rtp.phi, r.rtp.trials, n_actions);
        task.describe_rtp(&mut set);
        set
    });
    let mut diagnostics = recorder.finish(&learner.table, &points);
    // Every step, with those of a vector environment's unfinished episodes.
    diagnostics.steps = learner.steps_done();
    // After the steps are counted: the rollouts are no part of the run.
    diagnostics.rollouts =
        super::diagnostics::greedy_rollouts(task, vector, &learner.table, params.steps_per_episode, rng);
    Ok(AuxiliaryResult {
        regular,
        rtp: rtp_set,
        diagnostics,
        steps: learner.steps_done(),
        table: learner.table,
        perturbed,
    })
}

/// **O** for a task without a model: its own action set, estimated by
/// regular transfer from a long Q-learning run on the task itself.
pub(crate) fn learned_own_set<T: Perturbable>(
    task: &T,
    params: &QLearning,
    rng: &mut Stream,
) -> Result<ActionSet, RunError> {
    let solved = learn_auxiliary(task, params, None, rng, &mut |_| {})?;
    Ok(solved.regular.with_method("own"))
}

/// The empty `F`.
struct NoneFixed;

impl<O> FixedSet<O> for NoneFixed {
    fn value(&self, _: &O) -> f32 {
        f32::NAN
    }

    fn rescale(&mut self, _: (f64, f64)) {}

    fn fixed_values(&self) -> Vec<Option<f64>> {
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::{GridWorld, Map};

    /// `F` without its per-state view: the general path.
    #[derive(Clone)]
    struct Opaque(FixedStates);

    impl FixedSet<usize> for Opaque {
        fn value(&self, s: &usize) -> f32 {
            self.0.value(s)
        }

        fn rescale(&mut self, range: (f64, f64)) {
            self.0.rescale(range);
        }

        fn fixed_values(&self) -> Vec<Option<f64>> {
            self.0.fixed_values()
        }
    }

    fn bits(table: &crate::learn::QTable, s: usize) -> Vec<u32> {
        table.row(s).iter().map(|x| x.to_bits()).collect()
    }

    /// The side-by-side targets give the tables the general path gives,
    /// bit for bit: tabular and tile-coded, clipped or not, with the model's
    /// and the observed value range.
    #[test]
    fn side_by_side_targets_equal_the_general_path() {
        let map = Map::parse("..~..\n.#...\n...#G\n~....\n", false).unwrap();
        let (mdp, _) = GridWorld::default().compile(&map).unwrap();
        let full = ActionSet::full(mdp.n_actions());
        for (params, clip, observed) in [
            (QLearning::annealed(300), false, false),
            (QLearning::annealed(300), true, true),
            (QLearning::paper(300), true, false),
            (QLearning::paper(300), false, true),
        ] {
            let params = params.check().unwrap();
            let mut rng = Stream::seed_from_u64(9);
            let range = mdp.value_range();
            let fixed: Vec<FixedStates> = (0..10)
                .map(|_| FixedStates::draw(mdp.n_states(), 0.2, range, &mut rng))
                .collect();
            let clip = clip.then_some(range);
            let mut a = mdp.learner(&full, &params).unwrap();
            let mut b = a.clone();
            let mut fast = PerturbedTables::new(&a.table, fixed.clone(), mdp.gamma(), clip, observed);
            assert!(fast.held.is_some());
            let opaque: Vec<Opaque> = fixed.into_iter().map(Opaque).collect();
            let mut general = PerturbedTables::new(&b.table, opaque, mdp.gamma(), clip, observed);
            assert!(general.held.is_none());
            let (mut env_a, mut env_b) = (mdp.env(), mdp.env());
            let (mut rng_a, mut rng_b) = (Stream::seed_from_u64(3), Stream::seed_from_u64(3));
            a.train(&mut env_a, &mut fast, &mut rng_a);
            b.train(&mut env_b, &mut general, &mut rng_b);
            for (x, y) in fast.into_perturbed().iter().zip(general.into_perturbed()) {
                for s in 0..mdp.n_states() {
                    assert_eq!(bits(&x.table, s), bits(&y.table, s), "state {s}");
                    assert_eq!(x.table.best(s).to_bits(), y.table.best(s).to_bits());
                }
            }
        }
    }
}
