//! How well a model-free auxiliary solution approximates the exact one.
//!
//! The paper solved its auxiliary tasks "optimally" by Q-learning (1
//! million episodes with annealing). On a task that has a model this can be
//! checked: the learned greedy policy's value loss against `V*` on its own
//! task, its action set against the optimal one, and for RTP each learned
//! perturbed table's greedy policy against the exact solution of the same
//! perturbed task (the same `F`, the same held values), and the learned RTP
//! set against the set model-based RTP builds from those same `F`.

use serde::Serialize;

use super::rtp::{AuxiliaryResult, FixedSet, FixedStates, Rtp, rtp_exact_with};
use crate::action_set::ActionSet;
use crate::learn::{QTable, Task};
use crate::mdp::FiniteMdp;
use crate::solve::{OptimalSolution, Restriction, SolveOptions, evaluate_policy_with};

/// A policy's value loss `V*(s) - V^pi(s)` over a set of states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PolicyLoss {
    /// Mean over the states.
    pub mean: f64,
    /// Largest over the states.
    pub max: f64,
}

impl PolicyLoss {
    /// The loss of `policy` on `mdp` (with `fixed` values held, if any) over
    /// the `states`.
    pub fn of(
        mdp: &FiniteMdp,
        policy: &[usize],
        fixed: Option<&[Option<f64>]>,
        states: &[usize],
        options: SolveOptions,
    ) -> Self {
        let optimal = OptimalSolution::solve(mdp, Restriction { actions: None, fixed }, options);
        let values = evaluate_policy_with(mdp, policy, fixed, None, options).values;
        let losses: Vec<f64> = states
            .iter()
            .map(|&s| (optimal.values()[s] - values[s]).max(0.0))
            .collect();
        Self {
            mean: crate::solve::mean(&losses),
            max: losses.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// A learned action set against the exact one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct SetComparison {
    /// Size of the learned set.
    pub learned: usize,
    /// Size of the exact set.
    pub exact: usize,
    /// Actions in both.
    pub common: usize,
}

impl SetComparison {
    /// Compares two sets of the same action space.
    pub fn of(learned: &ActionSet, exact: &ActionSet) -> Self {
        Self {
            learned: learned.len(),
            exact: exact.len(),
            common: learned.actions().iter().filter(|&&a| exact.contains(a)).count(),
        }
    }
}

/// A model-free auxiliary solution measured against the exact one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AuxiliaryQuality {
    /// The learned greedy policy's loss on its own task, over the decision
    /// states.
    pub loss: PolicyLoss,
    /// Regular transfer: the learned set against the optimal set.
    pub regular: SetComparison,
    /// The perturbed tables' greedy policies against the exact solutions of
    /// the same perturbed tasks, over the decision states outside each `F`:
    /// the mean of the trials' mean losses and the largest loss of any.
    pub perturbed_loss: Option<PolicyLoss>,
    /// RTP: the learned set against model-based RTP with the same `F`.
    pub rtp: Option<SetComparison>,
}

impl AuxiliaryQuality {
    /// Measures `result` (from [`learn_auxiliary`](super::learn_auxiliary)
    /// on `mdp`, with `rtp` if RTP ran) against the exact solutions.
    ///
    /// ```
    /// use action_transfer::gridworld::{GridWorld, Map};
    /// use action_transfer::learn::QLearning;
    /// use action_transfer::transfer::quality::AuxiliaryQuality;
    /// use action_transfer::transfer::{AuxiliaryRtp, Rtp, learn_auxiliary};
    ///
    /// let map = Map::parse("...\n..G\n", false).unwrap();
    /// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
    /// let rtp = AuxiliaryRtp { rtp: Rtp::paper(), clip_targets: false };
    /// let mut rng = action_transfer::rng::stream(1, "doc", 0);
    /// let result = learn_auxiliary(&mdp, &QLearning::annealed(3000), Some(&rtp), &mut rng, &mut |_| {}).unwrap();
    /// let quality = AuxiliaryQuality::of(&mdp, &result, Some(&rtp.rtp));
    /// assert!(quality.loss.mean <= quality.loss.max);
    /// assert!(quality.rtp.unwrap().common <= quality.rtp.unwrap().exact);
    /// ```
    pub fn of(mdp: &FiniteMdp, result: &AuxiliaryResult<QTable, FixedStates>, rtp: Option<&Rtp>) -> Self {
        let options = SolveOptions::default();
        let states = mdp.relevance_points();
        let loss = PolicyLoss::of(mdp, &result.table.greedy_policy(), None, &states, options);
        let regular = SetComparison::of(&result.regular, &ActionSet::optimal(mdp, options));
        let (perturbed_loss, rtp) = match (rtp, &result.rtp) {
            (Some(rtp), Some(learned)) if !result.perturbed.is_empty() => {
                let mut mean = 0.0;
                let mut max: f64 = 0.0;
                let fixed: Vec<FixedStates> = result.perturbed.iter().map(|p| p.fixed.clone()).collect();
                for p in &result.perturbed {
                    let held = p.fixed.fixed_values();
                    let outside: Vec<usize> =
                        states.iter().copied().filter(|s| !p.fixed.contains(s)).collect();
                    let l = PolicyLoss::of(mdp, &p.table.greedy_policy(), Some(&held), &outside, options);
                    mean += l.mean / result.perturbed.len() as f64;
                    max = max.max(l.max);
                }
                let exact =
                    rtp_exact_with(mdp, rtp, &fixed, options).expect("a finite MDP's exact RTP cannot fail");
                (
                    Some(PolicyLoss { mean, max }),
                    Some(SetComparison::of(learned, &exact)),
                )
            }
            _ => (None, None),
        };
        Self {
            loss,
            regular,
            perturbed_loss,
            rtp,
        }
    }
}
