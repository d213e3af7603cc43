//! Mountain car (Sutton & Barto 2018, Example 10.1) with the throttle
//! discretised into many levels: a second domain, not a grid world and with
//! no model, on which the same learner, regular transfer and RTP run.
//!
//! **Dynamics.** The state is position `x in [-1.2, goal]` and velocity
//! `v in [-0.07, 0.07]`. Throttle `a in [-1, 1]` gives
//! `v' = clip(v + power a - 0.0025 cos(3x), -0.07, 0.07)`,
//! `x' = clip(x + v', -1.2, goal)`; at the left wall `v' = 0`. Reaching
//! `x' >= goal` terminates the episode. Sutton & Barto use `power = 0.001`,
//! `goal = 0.5` and throttles `{-1, 0, 1}`; here the throttle is one of
//! `levels` values evenly spaced over `[-1, 1]` (41 by default: steps of
//! 0.05), declared as the actions' parameter so the learner generalises over
//! it. Related tasks differ in `power` or `goal`.
//!
//! **Rewards.** `-1` per step, minus `throttle_cost * a^2` (0 by default,
//! Sutton & Barto's reward), discounted by `gamma` (0.99 by default: the
//! book's task is undiscounted, but RTP's `[v_min, v_max]` needs `gamma <
//! 1`). Episodes start at `x ~ U[-0.6, -0.4)`, `v = 0`.
//!
//! **As a task** ([`MountainCarTask`]): `Q` tile-coded over `(x, v)` (8
//! tilings, tiles an eighth of each range wide, as in the book) crossed with
//! the coding over the throttle; greedy policies scored by Monte Carlo from
//! start positions evenly spaced over `[-0.6, -0.4]`; relevance counted over
//! a lattice of the state space; RTP's `F` as cells of a grid over it
//! ([`BoxRegions`]). There is no transition table anywhere.
//!
//! # References
//! R. S. Sutton and A. G. Barto, *Reinforcement Learning: An Introduction*,
//! 2nd ed., 2018, Example 10.1; A. W. Moore, "Efficient memory-based
//! learning for robot control", 1990.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::action_set::ActionSet;
use crate::env::{BoxSpace, Environment, ObservationSpace, Step};
use crate::error::EnvError;
use crate::error::{ParamError, RunError, check_range};
use crate::learn::{Evaluation, MonteCarlo, MonteCarloEvaluator, QLearning, StateTiles, Task, TiledQ};
use crate::mdp::{Action, ActionSpace};
use crate::rng::Stream;
use crate::transfer::{BoxRegions, ExactSolutions, Perturbable};

const X_MIN: f64 = -1.2;
const V_MAX: f64 = 0.07;

/// The parameters of one mountain-car task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountainCarOptions {
    /// Engine power (0.001 in the book).
    pub power: f64,
    /// Goal position (0.5 in the book).
    pub goal: f64,
    /// Number of throttle levels over `[-1, 1]` (at least 2).
    pub levels: usize,
    /// Extra cost per step of `throttle_cost * a^2`.
    pub throttle_cost: f64,
    /// Discount factor.
    pub gamma: f64,
}

impl Default for MountainCarOptions {
    fn default() -> Self {
        Self {
            power: 0.001,
            goal: 0.5,
            levels: 41,
            throttle_cost: 0.0,
            gamma: 0.99,
        }
    }
}

impl MountainCarOptions {
    /// Validates every parameter.
    pub fn check(&self) -> Result<(), ParamError> {
        if !(self.power.is_finite() && self.power > 0.0 && self.power <= 0.01) {
            return Err(ParamError::new(
                "power",
                format!("must be in (0, 0.01], found {}", self.power),
            ));
        }
        check_range("goal", self.goal, -0.3, 0.6)?;
        if self.levels < 2 || self.levels > 10_001 {
            return Err(ParamError::new(
                "levels",
                format!("must be 2 to 10001, found {}", self.levels),
            ));
        }
        check_range("throttle_cost", self.throttle_cost, 0.0, 100.0)?;
        if !(self.gamma >= 0.0 && self.gamma < 1.0) {
            return Err(ParamError::new(
                "gamma",
                format!("must be in [0, 1), found {}", self.gamma),
            ));
        }
        Ok(())
    }
}

/// The mountain-car environment (see the module docs).
#[derive(Debug, Clone)]
pub struct MountainCar {
    options: MountainCarOptions,
    actions: ActionSpace,
    throttle: Vec<f64>,
    space: ObservationSpace,
    state: [f64; 2],
}

impl MountainCar {
    /// The task of `options`.
    ///
    /// ```
    /// use action_transfer::env::Environment;
    /// use action_transfer::mountain_car::{MountainCar, MountainCarOptions};
    /// let mut car = MountainCar::new(MountainCarOptions::default()).unwrap();
    /// assert_eq!(car.action_space().len(), 41);
    /// let mut rng = action_transfer::rng::stream(1, "doc", 0);
    /// let (start, ()) = car.reset(&mut rng);
    /// assert!(start[0] >= -0.6 && start[0] < -0.4 && start[1] == 0.0);
    /// // Full throttle alone cannot climb the hill: the car must swing back first.
    /// let full = car.action_space().find("+1.00").unwrap();
    /// assert!((0..200).all(|_| !car.step(full, &mut rng).terminated));
    /// ```
    pub fn new(options: MountainCarOptions) -> Result<Self, ParamError> {
        options.check()?;
        let n = options.levels;
        let throttle: Vec<f64> = (0..n).map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64).collect();
        let actions = ActionSpace::new(
            vec!["throttle".into()],
            throttle
                .iter()
                .map(|&a| Action {
                    label: format!("{a:+.2}"),
                    group: 0,
                    param: Some(a),
                })
                .collect(),
        );
        Ok(Self {
            space: ObservationSpace::Box(BoxSpace {
                low: vec![X_MIN, -V_MAX],
                high: vec![options.goal, V_MAX + 1e-12],
            }),
            options,
            actions,
            throttle,
            state: [-0.5, 0.0],
        })
    }

    /// The task's parameters.
    pub fn options(&self) -> &MountainCarOptions {
        &self.options
    }

    /// The observation box.
    pub fn bounds(&self) -> &BoxSpace {
        self.space.as_box().expect("a box")
    }

    /// The throttle of action `a`.
    pub fn throttle(&self, a: usize) -> f64 {
        self.throttle[a]
    }

    /// The next state and whether it is the goal: pure, the book's update.
    #[inline]
    pub fn transition(&self, [x, v]: [f64; 2], a: usize) -> ([f64; 2], bool) {
        let o = &self.options;
        let mut v = (v + o.power * self.throttle[a] - 0.0025 * (3.0 * x).cos()).clamp(-V_MAX, V_MAX);
        let x = (x + v).clamp(X_MIN, o.goal);
        if x == X_MIN {
            v = v.max(0.0);
        }
        ([x, v], x >= o.goal)
    }
}

impl Environment for MountainCar {
    type Observation = [f64; 2];
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }

    fn discount(&self) -> f64 {
        self.options.gamma
    }

    fn reset(&mut self, rng: &mut Stream) -> ([f64; 2], ()) {
        self.state = [-0.6 + 0.2 * rng.random::<f64>(), 0.0];
        (self.state, ())
    }

    fn reset_to(&mut self, start: &[f64; 2]) -> Result<[f64; 2], EnvError> {
        let [x, v] = *start;
        if !(X_MIN..self.options.goal).contains(&x) || !(-V_MAX..=V_MAX).contains(&v) {
            return Err(EnvError::BadStart(format!(
                "{start:?} is outside the state space"
            )));
        }
        self.state = *start;
        Ok(*start)
    }

    #[inline]
    fn step(&mut self, action: usize, _rng: &mut Stream) -> Step<[f64; 2]> {
        let (next, terminated) = self.transition(self.state, action);
        self.state = next;
        let a = self.throttle[action];
        Step {
            observation: next,
            reward: -1.0 - self.options.throttle_cost * a * a,
            terminated,
            truncated: false,
            info: (),
        }
    }
}

/// Mountain car as a [`Task`] and a [`Perturbable`] one (see the module
/// docs).
#[derive(Debug, Clone)]
pub struct MountainCarTask {
    /// The environment.
    pub car: MountainCar,
    /// Monte Carlo evaluation of greedy policies (deterministic dynamics:
    /// two rollouts per start suffice for the estimator).
    pub evaluation: Evaluation<[f64; 2]>,
    /// Points per dimension of the lattice over which relevance is counted.
    pub relevance_lattice: usize,
    /// Cells per dimension of RTP's grid of regions.
    pub region_cells: usize,
}

impl MountainCarTask {
    /// The task of `car`: 21 evaluation starts over `[-0.6, -0.4]` with
    /// `v = 0` (2 rollouts of at most 1,000 steps), relevance over a
    /// 20 x 20 lattice, RTP regions on a 10 x 10 grid.
    pub fn new(car: MountainCar) -> Self {
        let starts = (0..21).map(|i| [-0.6 + 0.01 * i as f64, 0.0]).collect();
        Self {
            car,
            evaluation: Evaluation {
                starts,
                monte_carlo: MonteCarlo {
                    rollouts: 2,
                    horizon: 1000,
                    ..MonteCarlo::default()
                },
            },
            relevance_lattice: 20,
            region_cells: 10,
        }
    }

    /// Tiles `tile_width` eighths of each dimension's range wide.
    pub(crate) fn units(&self) -> Vec<f64> {
        let b = self.car.bounds();
        (0..2).map(|i| (b.high[i] - b.low[i]) / 8.0).collect()
    }
}

impl Task for MountainCarTask {
    type Observation = [f64; 2];
    type Env = MountainCar;
    type Q = TiledQ<[f64; 2]>;
    type Evaluator<'a> = MonteCarloEvaluator<MountainCar>;

    fn env(&self) -> MountainCar {
        self.car.clone()
    }

    fn action_space(&self) -> &ActionSpace {
        self.car.action_space()
    }

    fn discount(&self) -> f64 {
        self.car.discount()
    }

    /// `params.state_tiling.tile_width` is in eighths of each range (1 = the
    /// book's 8 x 8 tiles per tiling).
    fn table(&self, set: &ActionSet, params: &QLearning) -> TiledQ<[f64; 2]> {
        let tiles = StateTiles::with_units(&params.state_tiling, self.car.bounds(), &self.units());
        TiledQ::with_tiles(
            self.car.action_space(),
            set.actions(),
            &params.coding,
            tiles,
            params.initial_q,
        )
    }

    fn evaluator(&self) -> Result<MonteCarloEvaluator<MountainCar>, RunError> {
        self.evaluation.check()?;
        Ok(MonteCarloEvaluator {
            env: self.car.clone(),
            evaluation: self.evaluation.clone(),
        })
    }

    /// Cell centres of an `n x n` lattice over the state space.
    fn relevance_points(&self) -> Vec<[f64; 2]> {
        let b = self.car.bounds();
        let n = self.relevance_lattice;
        let at = |i: usize, k: usize| b.low[i] + (k as f64 + 0.5) * (b.high[i] - b.low[i]) / n as f64;
        (0..n)
            .flat_map(|j| (0..n).map(move |k| [at(0, k), at(1, j)]))
            .collect()
    }
}

impl Perturbable for MountainCarTask {
    type Fixed = BoxRegions;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<BoxRegions, ParamError> {
        BoxRegions::draw(self.car.bounds(), &[self.region_cells; 2], phi, range, rng)
    }

    /// `[r_min / (1 - gamma), 0]`, `r_min = -1 - throttle_cost`: the
    /// paper's `v_min`, and 0 for `v_max` because an episodic task's terminal
    /// state is worth 0, more than `r_max / (1 - gamma) = -1 / (1 - gamma)`.
    fn value_range(&self) -> Option<(f64, f64)> {
        let o = self.car.options();
        Some(((-1.0 - o.throttle_cost) / (1.0 - o.gamma), 0.0))
    }
}

/// No model: O is learned, auxiliary tasks are solved by Q-learning.
impl ExactSolutions for MountainCarTask {}
