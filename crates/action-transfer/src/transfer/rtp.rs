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
//!   environment steps.

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use super::ActionSet;
use crate::error::{ParamError, check_range};
use crate::learn::model::{Sampler, StepModel};
use crate::learn::{QLearner, QLearning, QTable, StepHook};
use crate::mdp::FiniteMdp;
use crate::solve::{OptimalSolution, Restriction, SolveOptions};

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

    /// Validates phi in `[0, 1]` and `k >= 1`.
    pub fn check(&self) -> Result<(), ParamError> {
        check_range("phi", self.phi, 0.0, 1.0)?;
        if self.trials == 0 {
            return Err(ParamError::new("trials", "must be at least 1"));
        }
        Ok(())
    }
}

/// One perturbation: which states are in `F`, and each one's `u` in `[0, 1)`.
struct Perturbation {
    fixed_u: Vec<Option<f64>>,
}

impl Perturbation {
    fn draw(n: usize, phi: f64, rng: &mut impl Rng) -> Self {
        let fixed_u = (0..n)
            .map(|_| {
                let in_f = rng.random::<f64>() < phi;
                let u = rng.random::<f64>();
                in_f.then_some(u)
            })
            .collect();
        Self { fixed_u }
    }

    fn in_f(&self, s: usize) -> bool {
        self.fixed_u[s].is_some()
    }
}

/// The action set of a perturbed task's policy over the decision states
/// outside `F`, or `None` if every decision state is in `F`.
fn trial_set(mdp: &FiniteMdp, policy: &[usize], perturbation: &Perturbation) -> Option<ActionSet> {
    let counted: Vec<usize> = mdp
        .decision_states()
        .into_iter()
        .filter(|&s| !perturbation.in_f(s))
        .collect();
    (!counted.is_empty()).then(|| ActionSet::from_counts(counted.iter().map(|&s| policy[s]), mdp.n_actions()))
}

fn combine(mdp: &FiniteMdp, regular: &ActionSet, trials: Vec<ActionSet>, rtp: &Rtp, form: &str) -> ActionSet {
    let mut all = vec![regular.clone()];
    all.extend(trials);
    let mut set = ActionSet::average(&all, mdp.n_actions()).with_method("rtp");
    set.provenance.insert("form".into(), form.into());
    set.provenance.insert("phi".into(), rtp.phi.into());
    set.provenance.insert("trials".into(), rtp.trials.into());
    set
}

/// RTP by value iteration: `k` perturbed tasks solved exactly, their
/// optimal actions outside `F` added to the task's own optimal set, and the
/// relevances averaged over the `k + 1` trials (the unperturbed one first).
///
/// ```
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::solve::SolveOptions;
/// use action_transfer::transfer::rtp::{Rtp, rtp_exact};
/// use rand::SeedableRng;
///
/// let map = Map::parse("....\n...G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
/// let set = rtp_exact(&mdp, &Rtp::paper(), SolveOptions::default(), &mut rng).unwrap();
/// assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
/// ```
pub fn rtp_exact(
    mdp: &FiniteMdp,
    rtp: &Rtp,
    options: SolveOptions,
    rng: &mut impl Rng,
) -> Result<ActionSet, ParamError> {
    rtp.check()?;
    if rtp.value_range == ValueRange::Observed {
        return Err(ParamError::new(
            "value_range",
            "observed reward ranges need the model-free form; the exact form uses the model's",
        ));
    }
    let regular = ActionSet::optimal(mdp, options);
    let (v_min, v_max) = mdp.value_range();
    let mut trials = Vec::with_capacity(rtp.trials);
    for _ in 0..rtp.trials {
        let perturbation = Perturbation::draw(mdp.n_states(), rtp.phi, rng);
        let fixed: Vec<Option<f64>> = perturbation
            .fixed_u
            .iter()
            .map(|u| u.map(|u| v_min + u * (v_max - v_min)))
            .collect();
        let perturbed = OptimalSolution::solve(
            mdp,
            Restriction {
                actions: None,
                fixed: Some(&fixed),
            },
            options,
        );
        trials.extend(trial_set(mdp, &perturbed.policy, &perturbation));
    }
    Ok(combine(mdp, &regular, trials, rtp, "exact"))
}

/// The `k` perturbed tables learning from the auxiliary run's transitions.
struct PerturbedTables {
    tables: Vec<QTable>,
    perturbations: Vec<Perturbation>,
    gamma: f32,
    observed: Option<(f32, f32)>,
    track_rewards: bool,
    value_range: (f64, f64),
}

impl PerturbedTables {
    /// Writes each fixed state's value as its table's cached max: that is
    /// all a backup ever reads of a state in `F`.
    fn refresh_fixed(&mut self) {
        let (lo, hi) = self.value_range;
        for (table, perturbation) in self.tables.iter_mut().zip(&self.perturbations) {
            for (s, u) in perturbation.fixed_u.iter().enumerate() {
                if let Some(u) = u {
                    table.set_best(s, (lo + u * (hi - lo)) as f32);
                }
            }
        }
    }
}

impl StepHook for PerturbedTables {
    #[inline]
    fn observe(&mut self, s: usize, local: usize, r: f32, next: usize, alpha: f32) {
        if self.track_rewards {
            let (lo, hi) = self.observed.map_or((r, r), |(lo, hi)| (lo.min(r), hi.max(r)));
            if self.observed != Some((lo, hi)) {
                self.observed = Some((lo, hi));
                let scale = 1.0 / (1.0 - self.gamma as f64);
                self.value_range = (lo as f64 * scale, hi as f64 * scale);
                self.refresh_fixed();
            }
        }
        for (table, perturbation) in self.tables.iter_mut().zip(&self.perturbations) {
            if !perturbation.in_f(s) {
                let target = r + self.gamma * table.best(next);
                table.update_value(s, local, target, alpha);
            }
        }
    }
}

/// What solving an auxiliary task by Q-learning yields.
#[derive(Debug, Clone)]
pub struct AuxiliaryResult {
    /// Regular transfer: the learned greedy policy's action set.
    pub regular: ActionSet,
    /// RTP's set, when RTP ran inside the same run.
    pub rtp: Option<ActionSet>,
    /// The learned greedy policy.
    pub policy: Vec<usize>,
    /// RTP's perturbed tasks as learned: one per trial.
    pub perturbed: Vec<PerturbedTask>,
}

/// One of RTP's perturbed tasks after learning.
#[derive(Debug, Clone)]
pub struct PerturbedTask {
    /// Per state, the fixed value if the state is in `F` (with
    /// [`ValueRange::Observed`], as of the end of the run).
    pub fixed: Vec<Option<f64>>,
    /// The learned `Q+` (rows of states in `F` are never updated; their
    /// cached max holds the fixed value).
    pub table: QTable,
}

/// Solves an auxiliary task by Q-learning over the full action set (the
/// paper: 1 million episodes with annealing), optionally with RTP's `k`
/// perturbed tables learned from the same transitions. `progress` is called
/// with the number of episodes done, every 1,000 episodes.
pub fn learn_auxiliary(
    mdp: &FiniteMdp,
    params: &QLearning,
    rtp: Option<&Rtp>,
    rng: &mut impl Rng,
    progress: &mut dyn FnMut(usize),
) -> Result<AuxiliaryResult, ParamError> {
    if let Some(r) = rtp {
        r.check()?;
    }
    let full = ActionSet::full(mdp.n_actions());
    let mut learner = QLearner::new(mdp, &full, params)?;
    // The perturbations come from their own stream, so the learner sees the
    // same experience with or without RTP: regular transfer from an RTP run
    // equals regular transfer from a plain run with the same seed.
    let mut perturbation_rng = Xoshiro256PlusPlus::seed_from_u64(rng.random());
    let perturbations: Vec<Perturbation> = rtp.map_or_else(Vec::new, |r| {
        (0..r.trials)
            .map(|_| Perturbation::draw(mdp.n_states(), r.phi, &mut perturbation_rng))
            .collect()
    });
    let mut hook = PerturbedTables {
        tables: perturbations
            .iter()
            .map(|_| QTable::new(mdp, full.actions(), &params.coding, params.initial_q))
            .collect(),
        perturbations,
        gamma: mdp.gamma() as f32,
        observed: None,
        track_rewards: rtp.is_some_and(|r| r.value_range == ValueRange::Observed),
        value_range: mdp.value_range(),
    };
    if !hook.track_rewards {
        hook.refresh_fixed();
    }
    match Sampler::new(mdp) {
        Sampler::Factored(model) => run_auxiliary(&mut learner, &model, &mut hook, rng, progress),
        Sampler::Sparse(model) => run_auxiliary(&mut learner, &model, &mut hook, rng, progress),
    }
    let policy = learner.table.greedy_policy();
    let regular = ActionSet::of_policy(mdp, &policy).with_method("regular");
    let rtp_set = rtp.map(|r| {
        let trials = hook
            .tables
            .iter()
            .zip(&hook.perturbations)
            .filter_map(|(table, perturbation)| trial_set(mdp, &table.greedy_policy(), perturbation))
            .collect();
        combine(mdp, &regular, trials, r, "q-learning")
    });
    let (lo, hi) = hook.value_range;
    let perturbed = hook
        .tables
        .into_iter()
        .zip(hook.perturbations)
        .map(|(table, p)| PerturbedTask {
            fixed: p.fixed_u.iter().map(|u| u.map(|u| lo + u * (hi - lo))).collect(),
            table,
        })
        .collect();
    Ok(AuxiliaryResult {
        regular,
        rtp: rtp_set,
        policy,
        perturbed,
    })
}

fn run_auxiliary<M: StepModel, H: StepHook>(
    learner: &mut QLearner,
    model: &M,
    hook: &mut H,
    rng: &mut impl Rng,
    progress: &mut dyn FnMut(usize),
) {
    for e in 1..=learner.params().episodes {
        learner.run_episode(model, hook, rng);
        if e % 1000 == 0 {
            progress(e);
        }
    }
}
