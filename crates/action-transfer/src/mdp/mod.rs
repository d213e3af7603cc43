//! Finite Markov decision processes with one shared action set.
//!
//! A [`FiniteMdp`] is the object every solver and learner in this crate works
//! on. It comes in two internal forms that share one API:
//!
//! * **factored** — compiled from a [`Domain`](crate::domain::Domain) and a
//!   [`TaskStructure`](crate::domain::TaskStructure) (Sherstov & Stone, Definitions 1-2). The
//!   transition and reward functions depend on a state only through its class,
//!   so `Q(s, ·)` is a `(|A| x |O|)` class table times the state's outcome
//!   value vector, which keeps value iteration in cache;
//! * **sparse** — any finite MDP given as explicit `P(s'|s,a)` rows (CSR
//!   layout) and rewards `R(s,a)`, e.g. loaded from JSON.

mod actions;
mod dynamics;

pub use actions::{Action, ActionSpace};
pub use dynamics::{FactoredDynamics, SparseDynamics};
pub(crate) use dynamics::{backup_kernel_value, q_kernel_value};

use crate::error::MdpError;

/// Probability rows must sum to one within this tolerance.
pub(crate) const PROBABILITY_TOLERANCE: f64 = 1e-9;

/// Most state-action pairs of an MDP (`|S| x |A|`): a learner's Q table
/// over all of them stays below half a gigabyte.
pub(crate) const MAX_STATE_ACTIONS: usize = 100_000_000;

/// Largest allowed value bound `max |R| / (1 - gamma)`: values, returns and
/// their sums stay finite in `f64`, and in the learners' `f32` tables.
pub const MAX_VALUE_BOUND: f64 = 1e30;

/// A finite MDP `<S, A, P, R, gamma>` with a shared, possibly parameterised,
/// action set.
#[derive(Debug, Clone)]
pub struct FiniteMdp {
    actions: ActionSpace,
    gamma: f64,
    dynamics: Dynamics,
    decision: Vec<bool>,
}

/// The two storage forms of the transition and reward functions.
#[derive(Debug, Clone)]
pub enum Dynamics {
    /// `P` and `R` through classes and outcomes (related-task formalism).
    Factored(FactoredDynamics),
    /// Explicit sparse rows.
    Sparse(SparseDynamics),
}

impl FiniteMdp {
    /// Builds an MDP after validating `gamma` in `[0, 1)` and that the action
    /// space matches the dynamics.
    pub fn new(actions: ActionSpace, gamma: f64, dynamics: Dynamics) -> Result<Self, MdpError> {
        if !(0.0..1.0).contains(&gamma) {
            return Err(MdpError::Gamma(gamma));
        }
        let n_actions = match &dynamics {
            Dynamics::Factored(f) => f.n_actions(),
            Dynamics::Sparse(s) => s.n_actions(),
        };
        if n_actions != actions.len() {
            return Err(MdpError::Shape(format!(
                "the dynamics have {n_actions} actions but the action space has {}",
                actions.len()
            )));
        }
        if actions.is_empty() {
            return Err(MdpError::Shape("the action set is empty".into()));
        }
        let decision = match &dynamics {
            Dynamics::Factored(f) => f.decision_states(),
            Dynamics::Sparse(s) => s.decision_states(),
        };
        if decision.is_empty() {
            return Err(MdpError::Shape("the MDP has no states".into()));
        }
        let pairs = decision.len().checked_mul(actions.len());
        if pairs.is_none_or(|p| p > MAX_STATE_ACTIONS) {
            return Err(MdpError::Limit(format!(
                "the MDP has {} states x {} actions; the limit is {MAX_STATE_ACTIONS} state-action pairs",
                decision.len(),
                actions.len()
            )));
        }
        let (lo, hi) = match &dynamics {
            Dynamics::Factored(f) => f.reward_range(),
            Dynamics::Sparse(s) => s.reward_range(),
        };
        let bound = lo.abs().max(hi.abs()) / (1.0 - gamma);
        if bound.is_nan() || bound > MAX_VALUE_BOUND {
            return Err(MdpError::Reward(format!(
                "rewards up to {} in magnitude with gamma {gamma} bound the values by max|R| / (1 - gamma) = {}; \
                 the limit is {}",
                crate::error::number(lo.abs().max(hi.abs())),
                crate::error::number(bound),
                crate::error::number(MAX_VALUE_BOUND)
            )));
        }
        Ok(Self {
            actions,
            gamma,
            dynamics,
            decision,
        })
    }

    /// Number of states `|S|`.
    pub fn n_states(&self) -> usize {
        self.decision.len()
    }

    /// Number of actions `|A|`.
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }

    /// The discount factor.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The shared action set.
    pub fn actions(&self) -> &ActionSpace {
        &self.actions
    }

    /// The transition and reward storage.
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// The class/outcome structure, when the MDP was compiled from a domain
    /// and a task.
    pub fn factored(&self) -> Option<&FactoredDynamics> {
        match &self.dynamics {
            Dynamics::Factored(f) => Some(f),
            Dynamics::Sparse(_) => None,
        }
    }

    /// Whether the choice of action matters at `s`.
    ///
    /// A state where every action has the same reward and the same successor
    /// distribution (the absorbing goal and quicksand cells of the grid world)
    /// is an *indifferent* state: its value is fixed whatever the policy, so
    /// the paper leaves such states out of action sets and relevance.
    pub fn is_decision_state(&self, s: usize) -> bool {
        self.decision[s]
    }

    /// Indices of the decision states, ascending.
    pub fn decision_states(&self) -> Vec<usize> {
        (0..self.n_states()).filter(|&s| self.decision[s]).collect()
    }

    /// `R(s, a)`.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        match &self.dynamics {
            Dynamics::Factored(f) => f.reward(f.class_of(s), a),
            Dynamics::Sparse(sp) => sp.reward(s, a),
        }
    }

    /// Smallest and largest one-step reward over all `(s, a)`.
    pub(crate) fn reward_range(&self) -> (f64, f64) {
        match &self.dynamics {
            Dynamics::Factored(f) => f.reward_range(),
            Dynamics::Sparse(sp) => sp.reward_range(),
        }
    }

    /// Value bounds `[r_min / (1 - gamma), r_max / (1 - gamma)]`.
    pub fn value_range(&self) -> (f64, f64) {
        let (lo, hi) = self.reward_range();
        (lo / (1.0 - self.gamma), hi / (1.0 - self.gamma))
    }

    /// `Q(s, a) = R(s, a) + gamma * sum_s' P(s'|s, a) v(s')` for every action,
    /// written into `out` (length `|A|`).
    pub fn q_row(&self, s: usize, v: &[f64], out: &mut [f64]) {
        match &self.dynamics {
            Dynamics::Factored(f) => f.q_row(s, v, self.gamma, out),
            Dynamics::Sparse(sp) => sp.q_row(s, v, self.gamma, out),
        }
    }

    /// `Q(s, a)` for one action.
    pub fn q_value(&self, s: usize, a: usize, v: &[f64]) -> f64 {
        match &self.dynamics {
            Dynamics::Factored(f) => f.q_value(s, a, v, self.gamma),
            Dynamics::Sparse(sp) => sp.q_value(s, a, v, self.gamma),
        }
    }

    /// The successor distribution of `(s, a)` with duplicate successors
    /// merged, in ascending order of the next state.
    pub fn transition_row(&self, s: usize, a: usize) -> Vec<(usize, f64)> {
        let row: Vec<(usize, f64)> = match &self.dynamics {
            Dynamics::Factored(f) => f.transition_row(s, a).collect(),
            Dynamics::Sparse(sp) => sp.transition_row(s, a).collect(),
        };
        merge_successors(row)
    }
}

/// Sorts a successor list by next state, merging duplicates and dropping
/// zero-probability entries.
pub(crate) fn merge_successors(mut row: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    row.sort_by_key(|&(next, _)| next);
    let mut merged: Vec<(usize, f64)> = Vec::with_capacity(row.len());
    for (next, p) in row {
        match merged.last_mut() {
            Some((last, q)) if *last == next => *q += p,
            _ if p > 0.0 => merged.push((next, p)),
            _ => {}
        }
    }
    merged
}
