//! A finite MDP as an environment, and the compact single-precision
//! samplers of its dynamics that the environment steps with.

use std::sync::Arc;

use rand::RngExt;

use super::{Environment, ObservationSpace, Step};
use crate::error::EnvError;
use crate::mdp::{ActionSpace, Dynamics, FiniteMdp};
use crate::rng::Stream;

/// One environment step: the next state for a uniform draw `u` in `[0, 1)`,
/// and the reward.
pub(crate) trait StepModel: Sync {
    /// `(s', r)` for action `a` (a global action index) in `s`.
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32);
}

/// Sampler for a factored MDP: per `(class, action)` a cumulative outcome
/// table (a few compares per step, all in L1).
#[derive(Debug, Clone)]
pub(crate) struct FactoredSampler {
    n_actions: usize,
    n_outcomes: usize,
    class_of: Vec<u32>,
    successor: Vec<u32>,
    cumulative: Vec<f32>,
    reward: Vec<f32>,
}

/// Sampler for a sparse MDP: per `(s, a)` a cumulative row.
#[derive(Debug, Clone)]
pub(crate) struct SparseSampler {
    n_actions: usize,
    start: Vec<u32>,
    next: Vec<u32>,
    cumulative: Vec<f32>,
    reward: Vec<f32>,
}

/// Either sampler.
#[derive(Debug, Clone)]
pub(crate) enum Sampler {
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

impl StepModel for Sampler {
    #[inline]
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32) {
        match self {
            Sampler::Factored(m) => m.step(s, a, u),
            Sampler::Sparse(m) => m.step(s, a, u),
        }
    }
}

impl StepModel for FactoredSampler {
    #[inline]
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32) {
        let row = self.class_of[s] as usize * self.n_actions + a;
        let cum = &self.cumulative[row * self.n_outcomes..(row + 1) * self.n_outcomes];
        let o = cum.iter().position(|&c| u < c).unwrap_or(self.n_outcomes - 1);
        (self.successor[s * self.n_outcomes + o] as usize, self.reward[row])
    }
}

impl StepModel for SparseSampler {
    #[inline]
    fn step(&self, s: usize, a: usize, u: f32) -> (usize, f32) {
        let i = s * self.n_actions + a;
        let range = self.start[i] as usize..self.start[i + 1] as usize;
        let cum = &self.cumulative[range.clone()];
        let k = cum.iter().position(|&c| u < c).unwrap_or(cum.len() - 1);
        (self.next[range.start + k] as usize, self.reward[i])
    }
}

/// A finite MDP as an environment: the observation is the state index
/// (`Discrete(|S|)`), and the MDP is the environment's model
/// ([`mdp`](Self::mdp)), for exact solvers, exact evaluation and model-based
/// RTP.
///
/// A finite MDP has no terminal states, so `terminated` is never set: the
/// grid world's absorbing goal and quicksand cells keep stepping with reward
/// `+-0.5`, as in the paper's experiments; episodes end by the learner's
/// step budget or a [`TimeLimit`](super::TimeLimit). A step draws one `f32`
/// from the stream; a reset draws a uniformly random state.
#[derive(Debug, Clone)]
pub struct FiniteEnv {
    mdp: Arc<FiniteMdp>,
    sampler: Arc<Sampler>,
    space: ObservationSpace,
    state: usize,
}

impl FiniteEnv {
    /// The environment of `mdp`, starting in state 0.
    pub fn new(mdp: &FiniteMdp) -> Self {
        Self::shared(Arc::new(mdp.clone()))
    }

    /// The environment of a shared `mdp`.
    pub fn shared(mdp: Arc<FiniteMdp>) -> Self {
        Self {
            sampler: Arc::new(Sampler::new(&mdp)),
            space: ObservationSpace::Discrete(mdp.n_states()),
            mdp,
            state: 0,
        }
    }

    /// The environment's model: its transition table.
    pub fn mdp(&self) -> &FiniteMdp {
        &self.mdp
    }

    /// The current state.
    pub fn state(&self) -> usize {
        self.state
    }
}

impl Environment for FiniteEnv {
    type Observation = usize;
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        self.mdp.actions()
    }

    fn discount(&self) -> f64 {
        self.mdp.gamma()
    }

    /// A uniformly random state.
    fn reset(&mut self, rng: &mut Stream) -> (usize, ()) {
        self.state = rng.random_range(0..self.mdp.n_states());
        (self.state, ())
    }

    fn reset_to(&mut self, start: &usize) -> Result<usize, EnvError> {
        if *start >= self.mdp.n_states() {
            return Err(EnvError::BadStart(format!(
                "state {start} of {}",
                self.mdp.n_states()
            )));
        }
        self.state = *start;
        Ok(*start)
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<usize> {
        let u = rng.random::<f32>();
        let (next, reward) = self.sampler.step(self.state, action, u);
        self.state = next;
        Step {
            observation: next,
            reward: f64::from(reward),
            terminated: false,
            truncated: false,
            info: (),
        }
    }
}
