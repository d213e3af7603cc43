//! The grid world with a real-valued `p`: the discrete grid world's maps,
//! outcomes, classes and dynamics, with `p` any real number in a range
//! (`[0.5, 0.9]` by default) instead of 41 grid values.

use rand::RngExt;

use super::ContinuousActionError;
use crate::gridworld::{GridLayout, GridWorld, Map};
use crate::rng::Stream;

pub(crate) use crate::gridworld::{LATERAL, STAY, outcome_line};

/// A continuous action `(d, p)`: a direction (0..4 = N, S, E, W) and a real
/// `p`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PAction {
    /// Direction index into `crate::gridworld::DIRECTIONS`.
    pub direction: usize,
    /// The action parameter.
    pub p: f64,
}

/// Parameters of the continuous-action grid world; the default is the
/// paper's domain with `p` ranging over all of `[0.5, 0.9]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousActionWorld {
    /// Smallest `p` (0.5).
    pub p_min: f64,
    /// Largest `p` (0.9).
    pub p_max: f64,
    /// Discount factor (0.95).
    pub gamma: f64,
}

impl Default for ContinuousActionWorld {
    fn default() -> Self {
        Self {
            p_min: 0.5,
            p_max: 0.9,
            gamma: 0.95,
        }
    }
}

/// Checks that `[lo, hi]` is a range of `p`: numbers in `(0, 1]` with `lo <= hi`.
pub(crate) fn check_p_range(lo: f64, hi: f64) -> Result<(), ContinuousActionError> {
    let inside = |x: f64| x > 0.0 && x <= 1.0;
    if !(inside(lo) && inside(hi)) {
        return Err(ContinuousActionError::PRange(format!(
            "[{lo}, {hi}] is outside (0, 1]"
        )));
    }
    if lo > hi {
        return Err(ContinuousActionError::Interval(format!(
            "[{lo}, {hi}] is empty (its lower end is above its upper end)"
        )));
    }
    Ok(())
}

impl ContinuousActionWorld {
    /// Validates the parameters: the range lies in `(0, 1]`, and within
    /// `[0.5, 0.9]`, where every outcome probability is non-negative.
    pub fn check(&self) -> Result<(), ContinuousActionError> {
        check_p_range(self.p_min, self.p_max)?;
        if self.p_min < 0.5 || self.p_max > 0.9 {
            return Err(ContinuousActionError::PRange(format!(
                "[{}, {}] leaves [0.5, 0.9], where the grid world's outcome probabilities are non-negative",
                self.p_min, self.p_max
            )));
        }
        if !(0.0..1.0).contains(&self.gamma) {
            return Err(ContinuousActionError::PRange(format!(
                "gamma must be in [0, 1), found {}",
                self.gamma
            )));
        }
        Ok(())
    }

    /// The task of a map: its layout and successors come from the discrete
    /// grid world ([`GridWorld::task`]), so walls, edges, goal and quicksand
    /// behave exactly as there.
    pub fn compile(&self, map: &Map) -> Result<ContinuousActionTask, ContinuousActionError> {
        self.check()?;
        let (task, layout) = GridWorld::with_gamma(self.gamma).task(map);
        Ok(ContinuousActionTask {
            world: *self,
            class: task.kappa.iter().map(|&c| c as u8).collect(),
            successor: task.eta.iter().map(|&s| s as u32).collect(),
            layout,
        })
    }

    /// The discrete grid world with the same discount factor (41 values of
    /// `p` at steps of 0.01 over `[0.5, 0.9]`), for comparisons.
    pub fn discrete(&self) -> GridWorld {
        GridWorld::with_gamma(self.gamma)
    }
}

/// Outcome probabilities `[N, S, E, W, STAY]` of action `(d, p)` in an empty
/// cell: the grid world's ([`crate::gridworld::outcome_probabilities`]).
pub(crate) fn outcome_probabilities(action: PAction) -> [f64; 5] {
    crate::gridworld::outcome_probabilities(action.direction, action.p)
}

/// A map compiled for the continuous-action grid world: states are the
/// map's non-wall cells in reading order (as in the discrete world).
#[derive(Debug, Clone)]
pub struct ContinuousActionTask {
    world: ContinuousActionWorld,
    /// Class per state: 0 empty, 1 goal, 2 quicksand ([`crate::gridworld::CLASSES`]).
    class: Vec<u8>,
    /// `eta(s, o)`, `[state][outcome]`.
    successor: Vec<u32>,
    layout: GridLayout,
}

impl ContinuousActionTask {
    /// The domain's parameters.
    pub fn world(&self) -> &ContinuousActionWorld {
        &self.world
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.class.len()
    }

    /// The discount factor.
    pub fn gamma(&self) -> f64 {
        self.world.gamma
    }

    /// Where each state sits on the map.
    pub fn layout(&self) -> &GridLayout {
        &self.layout
    }

    /// The class of `s` (0 empty, 1 goal, 2 quicksand).
    pub fn class_of(&self, s: usize) -> usize {
        self.class[s] as usize
    }

    /// Whether the action matters at `s`: empty cells. Goal and quicksand
    /// cells are absorbing whatever the action (indifferent states).
    pub fn is_decision_state(&self, s: usize) -> bool {
        self.class[s] == 0
    }

    /// The decision states, ascending.
    pub fn decision_states(&self) -> Vec<usize> {
        (0..self.n_states())
            .filter(|&s| self.is_decision_state(s))
            .collect()
    }

    /// `eta(s, ·)`: the state each of N, S, E, W, STAY leads to.
    #[inline]
    pub fn successors(&self, s: usize) -> &[u32] {
        &self.successor[s * 5..s * 5 + 5]
    }

    /// The per-step reward of absorbing class `c` (+0.5 goal, -0.5
    /// quicksand); empty cells pay `-p^2`.
    #[inline]
    pub(crate) fn absorbing_reward(c: u8) -> f64 {
        if c == 1 { 0.5 } else { -0.5 }
    }

    /// `R(s, (d, p))`: `-p^2` in an empty cell, `+0.5` in the goal, `-0.5`
    /// in quicksand.
    pub fn reward(&self, s: usize, action: PAction) -> f64 {
        match self.class[s] {
            0 => -action.p * action.p,
            c => Self::absorbing_reward(c),
        }
    }

    /// `Q(s, (d, p)) = R(s, (d, p)) + gamma sum_o t(o) v(eta(s, o))` under
    /// values `v`.
    pub fn q_value(&self, s: usize, action: PAction, v: &[f64]) -> f64 {
        let gamma = self.world.gamma;
        if self.class[s] != 0 {
            return Self::absorbing_reward(self.class[s]) + gamma * v[s];
        }
        let t = outcome_probabilities(action);
        let next: f64 = self
            .successors(s)
            .iter()
            .zip(t)
            .map(|(&n, p)| p * v[n as usize])
            .sum();
        -action.p * action.p + gamma * next
    }

    /// One step from `s` with action `(d, p)` (`p` must lie in the world's
    /// range): the next state and the reward. Draws one `f64`.
    pub fn step(&self, s: usize, action: PAction, rng: &mut Stream) -> (usize, f64) {
        let reward = self.reward(s, action);
        if self.class[s] != 0 {
            return (s, reward);
        }
        let u = rng.random::<f64>();
        let t = outcome_probabilities(action);
        let mut total = 0.0;
        let succ = self.successors(s);
        for (o, p) in t.iter().enumerate() {
            total += p;
            if u < total {
                return (succ[o] as usize, reward);
            }
        }
        // Rounding left `u` past the last sum: the last possible outcome.
        let last = (0..5).rev().find(|&o| t[o] > 0.0).unwrap_or(STAY);
        (succ[last] as usize, reward)
    }
}
