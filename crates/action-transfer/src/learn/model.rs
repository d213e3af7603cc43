//! Compact single-precision samplers of an MDP's dynamics for learners.

use crate::mdp::{Dynamics, FiniteMdp};

/// One environment step: the next state for a uniform draw `u` in `[0, 1)`,
/// and the reward.
pub trait StepModel: Sync {
    /// Number of states.
    fn n_states(&self) -> usize;
    /// `(s', r)` for action `a` (a global action index) in `s`.
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32);
}

/// Sampler for a factored MDP: per `(class, action)` a cumulative outcome
/// table (a few compares per step, all in L1).
#[derive(Debug, Clone)]
pub struct FactoredSampler {
    n_actions: usize,
    n_outcomes: usize,
    class_of: Vec<u32>,
    successor: Vec<u32>,
    cumulative: Vec<f32>,
    reward: Vec<f32>,
}

/// Sampler for a sparse MDP: per `(s, a)` a cumulative row.
#[derive(Debug, Clone)]
pub struct SparseSampler {
    n_states: usize,
    n_actions: usize,
    start: Vec<u32>,
    next: Vec<u32>,
    cumulative: Vec<f32>,
    reward: Vec<f32>,
}

/// Either sampler; learners dispatch once per run, not per step.
#[derive(Debug, Clone)]
pub enum Sampler {
    /// For MDPs compiled from a domain and task.
    Factored(FactoredSampler),
    /// For explicit MDPs.
    Sparse(SparseSampler),
}

/// Cumulative sums with the last entry pushed past 1 so that every draw in
/// `[0, 1)` lands in some entry despite rounding.
fn cumulative(probs: impl Iterator<Item = f64>, out: &mut Vec<f32>) {
    let first = out.len();
    let mut total = 0.0f64;
    for p in probs {
        total += p;
        out.push(total as f32);
    }
    if let Some(last_positive) = (first..out.len())
        .rev()
        .find(|&i| i == first || out[i] > out[i - 1])
    {
        for x in &mut out[last_positive..] {
            *x = 2.0;
        }
    }
}

impl Sampler {
    /// The sampler of `mdp`.
    pub fn new(mdp: &FiniteMdp) -> Self {
        let (n, m) = (mdp.n_states(), mdp.n_actions());
        match mdp.dynamics() {
            Dynamics::Factored(f) => {
                let mut cum = Vec::with_capacity(f.n_classes() * m * f.n_outcomes());
                let mut reward = Vec::with_capacity(f.n_classes() * m);
                for c in 0..f.n_classes() {
                    for a in 0..m {
                        cumulative(f.outcome_probabilities(c, a).iter().copied(), &mut cum);
                        reward.push(f.reward(c, a) as f32);
                    }
                }
                Sampler::Factored(FactoredSampler {
                    n_actions: m,
                    n_outcomes: f.n_outcomes(),
                    class_of: (0..n).map(|s| f.class_of(s) as u32).collect(),
                    successor: (0..n).flat_map(|s| f.successors(s)).map(|x| x as u32).collect(),
                    cumulative: cum,
                    reward,
                })
            }
            Dynamics::Sparse(sp) => {
                let mut start = vec![0u32];
                let mut next = Vec::new();
                let mut cum = Vec::new();
                let mut reward = Vec::with_capacity(n * m);
                for s in 0..n {
                    for a in 0..m {
                        let row: Vec<(usize, f64)> = sp.transition_row(s, a).collect();
                        next.extend(row.iter().map(|&(x, _)| x as u32));
                        cumulative(row.iter().map(|&(_, p)| p), &mut cum);
                        start.push(next.len() as u32);
                        reward.push(sp.reward(s, a) as f32);
                    }
                }
                Sampler::Sparse(SparseSampler {
                    n_states: n,
                    n_actions: m,
                    start,
                    next,
                    cumulative: cum,
                    reward,
                })
            }
        }
    }
}

impl StepModel for FactoredSampler {
    fn n_states(&self) -> usize {
        self.class_of.len()
    }

    #[inline]
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32) {
        let row = self.class_of[s] as usize * self.n_actions + a;
        let cum = &self.cumulative[row * self.n_outcomes..(row + 1) * self.n_outcomes];
        let o = cum.iter().position(|&c| u < c).unwrap_or(self.n_outcomes - 1);
        (self.successor[s * self.n_outcomes + o] as usize, self.reward[row])
    }
}

impl StepModel for SparseSampler {
    fn n_states(&self) -> usize {
        self.n_states
    }

    #[inline]
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32) {
        let i = s * self.n_actions + a;
        let range = self.start[i] as usize..self.start[i + 1] as usize;
        let cum = &self.cumulative[range.clone()];
        let k = cum.iter().position(|&c| u < c).unwrap_or(cum.len() - 1);
        (self.next[range.start + k] as usize, self.reward[i])
    }
}
