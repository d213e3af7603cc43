//! Q-learning with relevance-weighted epsilon-greedy exploration over an
//! action set (SPEC section 4).
//!
//! The hot loop keeps `Q(s, ·)` over the set in use as one contiguous `f32`
//! row per state, plus each state's cached maximum and greedy action; an
//! update touches only the actions that share a tile with the one taken and
//! rescans one row. Nothing is allocated or dispatched dynamically in a step.

use multiversion::multiversion;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, weighted::WeightedAliasIndex};
use serde::{Deserialize, Serialize};

use super::coding::{ActionCoding, Kernel};
use super::model::StepModel;
use super::schedule::Schedule;
use crate::error::{ParamError, check_range};
use crate::mdp::FiniteMdp;
use crate::transfer::ActionSet;

/// Hyper-parameters of Q-learning. [`QLearning::paper`] gives the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
}

impl QLearning {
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
        }
    }

    /// The auxiliary-task solver: tabular, with annealed step size and
    /// exploration (alpha 0.5 -> 0.005, epsilon 0.5 -> 0.05).
    ///
    /// Tabular because RTP's perturbed tables learn off-policy (the agent
    /// acts on the unperturbed `Q`), and off-policy Q-learning with tile
    /// coding over `p` diverged here: on `aux_a`, after 100,000 episodes the
    /// perturbed `Q+` reached 74 where no value can exceed `v_max = 10`.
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
            ..Self::paper(episodes)
        }
    }

    /// Validates every parameter.
    pub fn check(&self) -> Result<(), ParamError> {
        if self.episodes == 0 {
            return Err(ParamError::new("episodes", "must be at least 1"));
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
        self.coding.check()
    }
}

/// Something that sees every transition the learner makes, e.g. RTP's
/// perturbed tables learning from the same experience.
pub trait StepHook {
    /// Called after `Q` is updated for `(s, a, r, s')`; `a` is the global
    /// action index, `local` its index in the set in use.
    fn observe(&mut self, s: usize, local: usize, r: f32, next: usize, alpha: f32);
}

/// The no-op hook.
impl StepHook for () {
    #[inline]
    fn observe(&mut self, _: usize, _: usize, _: f32, _: usize, _: f32) {}
}

/// A Q-learner's state: tile-coded `Q` over an action set.
#[derive(Debug, Clone)]
pub struct QTable {
    actions: Vec<u32>,
    kernel: Kernel,
    n_states: usize,
    q: Vec<f32>,
    best: Vec<f32>,
    greedy: Vec<u32>,
}

impl QTable {
    /// `Q = initial_q` everywhere over `actions` (global indices).
    pub fn new(mdp: &FiniteMdp, actions: &[usize], coding: &ActionCoding, initial_q: f64) -> Self {
        let (n, k) = (mdp.n_states(), actions.len());
        Self {
            actions: actions.iter().map(|&a| a as u32).collect(),
            kernel: Kernel::new(coding, mdp.actions(), actions),
            n_states: n,
            q: vec![initial_q as f32; n * k],
            best: vec![initial_q as f32; n],
            greedy: vec![0; n],
        }
    }

    /// Number of actions in use.
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }

    /// `Q(s, ·)` over the set in use.
    pub fn row(&self, s: usize) -> &[f32] {
        let k = self.actions.len();
        &self.q[s * k..(s + 1) * k]
    }

    /// `max_a Q(s, a)`.
    #[inline]
    pub fn best(&self, s: usize) -> f32 {
        self.best[s]
    }

    /// The greedy local action at `s` (the first maximiser).
    #[inline]
    pub fn greedy_local(&self, s: usize) -> usize {
        self.greedy[s] as usize
    }

    /// The global index of local action `local`.
    #[inline]
    pub fn global(&self, local: usize) -> usize {
        self.actions[local] as usize
    }

    /// Greedy policy in global action indices, from the rows themselves;
    /// ties go to the lowest action index.
    pub fn greedy_policy(&self) -> Vec<usize> {
        (0..self.n_states)
            .map(|s| self.global(argmax(self.row(s)).1))
            .collect()
    }

    /// `Q(s, a) <- Q(s, a) + alpha (target - Q(s, a))` through the tile
    /// kernel, then refresh the cached max and greedy action of `s`.
    #[inline]
    pub fn update(&mut self, s: usize, local: usize, target: f32, alpha: f32) {
        let k = self.actions.len();
        let row = &mut self.q[s * k..(s + 1) * k];
        let step = alpha * (target - row[local]);
        self.kernel.apply(row, local, step);
        let (m, i) = argmax(row);
        self.best[s] = m;
        self.greedy[s] = i as u32;
    }

    /// The same update refreshing only the cached max (for tables that are
    /// never acted on, like RTP's perturbed ones). The row is rescanned only
    /// when an entry that held the max decreased and nothing overtook it.
    #[inline]
    pub fn update_value(&mut self, s: usize, local: usize, target: f32, alpha: f32) {
        let k = self.actions.len();
        let row = &mut self.q[s * k..(s + 1) * k];
        let step = alpha * (target - row[local]);
        let old_best = self.best[s];
        let (neighbours, weights) = self.kernel.row(local);
        let mut held_best = false;
        let mut new_max = f32::NEG_INFINITY;
        for (&b, &w) in neighbours.iter().zip(weights) {
            let x = &mut row[b as usize];
            held_best |= *x == old_best;
            *x += step * w;
            new_max = new_max.max(*x);
        }
        if new_max >= old_best {
            self.best[s] = new_max;
        } else if held_best {
            self.best[s] = max_f32(row);
        }
    }

    /// Sets the cached max of `s` (for states whose row is not learned, like
    /// RTP's fixed-value states).
    pub(crate) fn set_best(&mut self, s: usize, value: f32) {
        self.best[s] = value;
    }
}

/// The first index of the maximum and the maximum. Vectorised with eight
/// running maxima; max is exact, so every target computes the same result.
#[inline]
pub fn argmax(row: &[f32]) -> (f32, usize) {
    let m = max_f32(row);
    (m, first_equal(row, m))
}

/// Index of the first entry equal to `x` (0 if none): sixteen compares at a
/// time folded into a bit mask.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512bw", "x86_64+avx2", "x86_64+avx"))]
fn first_equal(row: &[f32], x: f32) -> usize {
    const LANES: usize = 16;
    let mut chunks = row.chunks_exact(LANES);
    let mut base = 0;
    for chunk in &mut chunks {
        let mut mask = 0u32;
        for (j, &y) in chunk.iter().enumerate() {
            mask |= u32::from(y == x) << j;
        }
        if mask != 0 {
            return base + mask.trailing_zeros() as usize;
        }
        base += LANES;
    }
    chunks
        .remainder()
        .iter()
        .position(|&y| y == x)
        .map_or(0, |i| base + i)
}

/// The largest entry (`-inf` for none), with sixteen running maxima so the
/// loop vectorises.
#[multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2", "x86_64+avx"))]
pub fn max_f32(row: &[f32]) -> f32 {
    const LANES: usize = 16;
    let mut best = [f32::NEG_INFINITY; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for chunk in &mut chunks {
        for j in 0..LANES {
            best[j] = if chunk[j] > best[j] { chunk[j] } else { best[j] };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for &x in best.iter().chain(chunks.remainder()) {
        m = if x > m { x } else { m };
    }
    m
}

/// Q-learning on one task with one action set.
#[derive(Debug, Clone)]
pub struct QLearner {
    /// The table being learned.
    pub table: QTable,
    explore: WeightedAliasIndex<f64>,
    gamma: f32,
    params: QLearning,
    episode: usize,
}

impl QLearner {
    /// A learner over `set` with validated `params`.
    pub fn new(mdp: &FiniteMdp, set: &ActionSet, params: &QLearning) -> Result<Self, ParamError> {
        params.check()?;
        let explore = WeightedAliasIndex::new(set.relevance().to_vec())
            .map_err(|e| ParamError::new("relevance", e.to_string()))?;
        Ok(Self {
            table: QTable::new(mdp, set.actions(), &params.coding, params.initial_q),
            explore,
            gamma: mdp.gamma() as f32,
            params: params.clone(),
            episode: 0,
        })
    }

    /// Episodes completed.
    pub fn episodes_done(&self) -> usize {
        self.episode
    }

    /// The parameters.
    pub fn params(&self) -> &QLearning {
        &self.params
    }

    /// Draws an exploratory local action in proportion to relevance.
    #[inline]
    pub fn explore(&self, rng: &mut impl Rng) -> usize {
        self.explore.sample(rng)
    }

    /// Runs one episode from a uniformly random state.
    pub fn run_episode<M: StepModel, H: StepHook>(&mut self, model: &M, hook: &mut H, rng: &mut impl Rng) {
        let (episodes, e) = (self.params.episodes, self.episode);
        let alpha = self.params.alpha.at(e, episodes) as f32;
        let epsilon = self.params.epsilon.at(e, episodes) as f32;
        let mut s = rng.random_range(0..model.n_states());
        for _ in 0..self.params.steps_per_episode {
            let local = if rng.random::<f32>() < epsilon {
                self.explore(rng)
            } else {
                self.table.greedy_local(s)
            };
            let (next, r) = model.step(s, self.table.global(local), rng.random::<f32>());
            let target = r + self.gamma * self.table.best(next);
            self.table.update(s, local, target, alpha);
            hook.observe(s, local, r, next, alpha);
            s = next;
        }
        self.episode += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_first_maximum() {
        let mut row = vec![0.0f32; 37];
        row[5] = 2.0;
        row[30] = 2.0;
        assert_eq!(argmax(&row), (2.0, 5));
        row[36] = 3.0;
        assert_eq!(argmax(&row), (3.0, 36));
        assert_eq!(argmax(&[1.0, 1.0]), (1.0, 0));
    }
}
