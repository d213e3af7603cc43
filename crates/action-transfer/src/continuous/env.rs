//! The environment interface, in Gymnasium's vocabulary: `reset` and `step`
//! returning an observation, a reward, `terminated` (the MDP ended) and
//! `truncated` (a time limit cut the episode off), with explicit action and
//! observation spaces.
//!
//! Every stochastic method takes the generator as an argument, so one run's
//! stream drives both the agent and the environment, and an evaluator can
//! hand each rollout its own stream (common random numbers).

use rand::{Rng, RngExt};

use crate::learn::model::{Sampler, StepModel};
use crate::mdp::{ActionSpace, FiniteMdp};

/// A box of reals `[low_0, high_0) x [low_1, high_1) x ...` (Gymnasium's
/// `Box`): where observations live.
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

    /// The box's volume (area in two dimensions).
    pub fn volume(&self) -> f64 {
        self.low.iter().zip(&self.high).map(|(lo, hi)| hi - lo).product()
    }
}

/// What one call of [`Environment::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<O> {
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
}

/// A sequential decision task as an agent sees it (Gymnasium's `Env`).
///
/// Actions are indices into [`actions`](Self::actions), the domain's shared
/// action set `A`, so action sets and relevance carry over between tasks
/// unchanged (Sherstov & Stone, "Action transfer").
///
/// # References
/// A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
/// Knowledge Transfer", AAAI-05; the vocabulary follows Gymnasium.
pub trait Environment {
    /// What the agent observes (the state: the tasks here are fully observed).
    type Observation: Copy;

    /// The box that contains every observation.
    fn observation_space(&self) -> &BoxSpace;

    /// The action set `A`.
    fn actions(&self) -> &ActionSpace;

    /// The discount factor of the task.
    fn discount(&self) -> f64;

    /// Starts an episode from a random start state.
    fn reset(&mut self, rng: &mut impl Rng) -> Self::Observation;

    /// Starts an episode from `start` (evaluation from fixed start points).
    /// Panics if `start` is not a possible start state.
    fn reset_to(&mut self, start: Self::Observation) -> Self::Observation;

    /// Takes global action `action` in the current state.
    fn step(&mut self, action: usize, rng: &mut impl Rng) -> Step<Self::Observation>;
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

impl<E: Environment> Environment for TimeLimit<E> {
    type Observation = E::Observation;

    fn observation_space(&self) -> &BoxSpace {
        self.env.observation_space()
    }

    fn actions(&self) -> &ActionSpace {
        self.env.actions()
    }

    fn discount(&self) -> f64 {
        self.env.discount()
    }

    fn reset(&mut self, rng: &mut impl Rng) -> Self::Observation {
        self.elapsed = 0;
        self.env.reset(rng)
    }

    fn reset_to(&mut self, start: Self::Observation) -> Self::Observation {
        self.elapsed = 0;
        self.env.reset_to(start)
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut impl Rng) -> Step<Self::Observation> {
        let mut step = self.env.step(action, rng);
        self.elapsed += 1;
        step.truncated |= self.elapsed >= self.max_steps && !step.terminated;
        step
    }
}

/// A finite MDP as an environment: the observation is the state index, and
/// the observation space the 1-D box `[0, |S|)` that holds the indices.
///
/// A finite MDP has no terminal states, so `terminated` is never set: the
/// grid world's absorbing goal and quicksand cells keep stepping with reward
/// `+-0.5`, exactly as in the discrete experiments; wrap it in a
/// [`TimeLimit`] for episodes. Transitions are drawn by the learners' own
/// [`Sampler`] (one uniform draw per step), so this environment and
/// [`QLearner`](crate::learn::QLearner) see the same dynamics.
#[derive(Debug, Clone)]
pub struct FiniteEnv {
    sampler: Sampler,
    actions: ActionSpace,
    space: BoxSpace,
    gamma: f64,
    state: usize,
}

impl FiniteEnv {
    /// The environment of `mdp`, starting in state 0.
    pub fn new(mdp: &FiniteMdp) -> Self {
        Self {
            sampler: Sampler::new(mdp),
            actions: mdp.actions().clone(),
            space: BoxSpace {
                low: vec![0.0],
                high: vec![mdp.n_states() as f64],
            },
            gamma: mdp.gamma(),
            state: 0,
        }
    }

    /// The current state.
    pub fn state(&self) -> usize {
        self.state
    }

    fn n_states(&self) -> usize {
        match &self.sampler {
            Sampler::Factored(m) => m.n_states(),
            Sampler::Sparse(m) => m.n_states(),
        }
    }
}

impl Environment for FiniteEnv {
    type Observation = usize;

    fn observation_space(&self) -> &BoxSpace {
        &self.space
    }

    fn actions(&self) -> &ActionSpace {
        &self.actions
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    /// A uniformly random state, as the discrete learner starts episodes.
    fn reset(&mut self, rng: &mut impl Rng) -> usize {
        self.state = rng.random_range(0..self.n_states());
        self.state
    }

    fn reset_to(&mut self, start: usize) -> usize {
        assert!(start < self.n_states(), "state {start} does not exist");
        self.state = start;
        start
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut impl Rng) -> Step<usize> {
        let u = rng.random::<f32>();
        let (next, reward) = match &self.sampler {
            Sampler::Factored(m) => m.step(self.state, action, u),
            Sampler::Sparse(m) => m.step(self.state, action, u),
        };
        self.state = next;
        Step {
            observation: next,
            reward: f64::from(reward),
            terminated: false,
            truncated: false,
        }
    }
}
