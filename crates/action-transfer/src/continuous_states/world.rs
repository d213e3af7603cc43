//! The grid world with a continuous state: a point `(x, y)` on the map.
//!
//! `x` is the column coordinate and `y` the row coordinate; cell `(r, c)`
//! spans `[c, c + 1) x [r, r + 1)`, row 0 north. Cells keep their kinds.
//!
//! **Dynamics.** In an empty cell, action `(d, p)` draws an outcome from
//! exactly the discrete domain's `t(empty, (d, p), ·)` (`d` with probability
//! `p`, each perpendicular direction `(p - 0.5) / 8`, STAY `(9 - 10p) / 8`;
//! the table is [`GridWorld::domain`]'s own). A move outcome displaces the
//! agent by a length `L = 1 + noise * (2u - 1)`, `u ~ U[0, 1)` (uniform in
//! `[1 - noise, 1 + noise]`, `noise <= 0.5`) along that direction. The
//! cells the segment enters are examined in order:
//! * a wall or the map's edge **blocks** the whole move: the agent stays
//!   where it is (the discrete rule "moves into walls cause no change of
//!   cell");
//! * a goal or quicksand cell **captures** the agent: the episode
//!   terminates there (position: the destination clamped into that cell);
//! * otherwise the agent ends at the destination.
//!
//! With `noise = 0` a move from a cell centre ends exactly at the centre of
//! the discrete successor cell, so the dynamics restricted to cell centres
//! are the discrete task's.
//!
//! **Rewards and absorbing cells.** Each step from free space costs
//! `r(empty, a) = -p^2`. Entering a goal or quicksand cell terminates the
//! episode with that cell's absorbing value folded into the reward:
//! `-p^2 + gamma * V_abs`, `V_abs = r(class, ·) / (1 - gamma)` (+10 for the
//! goal, -10 for quicksand). Every trajectory's discounted return is then
//! exactly the discrete one (which keeps stepping at `+-0.5` per step
//! forever), so values are directly comparable with the discrete solver's.
//! Absorbing cells are terminal and so not part of the state space proper:
//! start states, RTP's regions and relevance all live in empty space.
//!
//! **Random numbers.** A step draws exactly one `f64` for the outcome, plus
//! one for the length when `noise > 0`, whatever the action or outcome, so
//! two policies evaluated on the same stream see the same draws at every
//! step (common random numbers).
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05: Figure 2 (the domain) and "Extensions to
//! Continuous Domains".

use rand::RngExt;

use crate::env::{BoxSpace, Environment, ObservationSpace, Step};
use crate::error::EnvError;
use crate::error::{MdpError, ParamError, check_range};
use crate::gridworld::{CellKind, GridWorld, Map, STAY};
use crate::mdp::ActionSpace;
use crate::rng::Stream;

/// `(dx, dy)` of outcomes N, S, E, W (y grows southwards, like rows).
const OUTCOME_STEPS: [(i64, i64); 4] = [(0, -1), (0, 1), (1, 0), (-1, 0)];

/// Options of the continuous grid world; the default is the discrete
/// domain's parameters with `noise = 0.05`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousOptions {
    /// The discrete domain whose actions, outcome probabilities, rewards
    /// and discount are used.
    pub world: GridWorld,
    /// Half-width of the uniform noise on the move length, in cell lengths,
    /// in `[0, 0.5]`. 0.05 by default: small enough that a move from a cell
    /// centre always ends in the neighbouring cell.
    pub noise: f64,
}

impl Default for ContinuousOptions {
    fn default() -> Self {
        Self {
            world: GridWorld::default(),
            noise: 0.05,
        }
    }
}

impl ContinuousOptions {
    /// Validates the noise (the domain is validated when compiled).
    pub fn check(&self) -> Result<(), ParamError> {
        check_range("noise", self.noise, 0.0, 0.5)
    }
}

/// Why a continuous grid world cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContinuousError {
    /// Invalid options.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The underlying discrete domain is invalid.
    #[error(transparent)]
    Domain(#[from] MdpError),
    /// The map has no empty cell to start from.
    #[error("the map has no empty cell")]
    NoEmptyCell,
}

/// One transition of the continuous grid world (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// Where the agent ends.
    pub next: [f64; 2],
    /// The reward, with the absorbing value folded in on capture.
    pub reward: f64,
    /// Whether the agent was captured by a goal or quicksand cell.
    pub terminated: bool,
    /// The outcome drawn (0..4 = N, S, E, W, STAY), whether or not it moved
    /// the agent.
    pub outcome: usize,
}

/// The continuous-state grid world of a [`Map`]; also an [`Environment`]
/// holding the agent's position.
#[derive(Debug, Clone)]
pub struct ContinuousGridWorld {
    rows: usize,
    cols: usize,
    kinds: Vec<CellKind>,
    empty_cells: Vec<(usize, usize)>,
    actions: ActionSpace,
    gamma: f64,
    noise: f64,
    /// Cumulative outcome probabilities, 5 per action, last one pushed to 2.
    cumulative: Vec<f64>,
    /// `r(empty, a)`.
    cost: Vec<f64>,
    goal_value: f64,
    quicksand_value: f64,
    value_range: (f64, f64),
    space: ObservationSpace,
    position: [f64; 2],
}

impl ContinuousGridWorld {
    /// The continuous world of `map` under `options`.
    ///
    /// ```
    /// use action_transfer::continuous_states::{ContinuousGridWorld, ContinuousOptions};
    /// use action_transfer::env::Environment;
    /// use action_transfer::gridworld::Map;
    /// let map = Map::parse("..G\n", false).unwrap();
    /// let world = ContinuousGridWorld::new(&map, ContinuousOptions::default()).unwrap();
    /// assert_eq!(world.action_space().len(), 164);
    /// let (v_min, v_max) = world.value_range();
    /// assert!((v_min + 16.2).abs() < 1e-9 && (v_max - 10.0).abs() < 1e-9);
    /// ```
    pub fn new(map: &Map, options: ContinuousOptions) -> Result<Self, ContinuousError> {
        options.check()?;
        let domain = options.world.domain()?;
        let n_a = domain.actions.len();
        let n_o = domain.outcomes.len();
        debug_assert_eq!(n_o, 5);
        let mut cumulative = Vec::with_capacity(n_a * n_o);
        for a in 0..n_a {
            let row = &domain.transition[a * n_o..(a + 1) * n_o];
            let mut total = 0.0;
            for &p in row {
                total += p;
                cumulative.push(total);
            }
            // Every draw in [0, 1) must land in the last outcome of positive
            // probability despite rounding.
            let last = (0..n_o).rev().find(|&o| row[o] > 0.0).expect("a distribution");
            for c in &mut cumulative[a * n_o + last..(a + 1) * n_o] {
                *c = 2.0;
            }
        }
        let cost = domain.reward[..n_a].to_vec();
        let scale = 1.0 / (1.0 - domain.gamma);
        let lowest = domain.reward.iter().copied().fold(f64::INFINITY, f64::min);
        let highest = domain.reward.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (rows, cols) = (map.rows(), map.cols());
        let kinds: Vec<CellKind> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (r, c)))
            .map(|(r, c)| map.cell(r, c))
            .collect();
        let empty_cells: Vec<(usize, usize)> = (0..rows * cols)
            .filter(|&i| kinds[i] == CellKind::Empty)
            .map(|i| (i / cols, i % cols))
            .collect();
        if empty_cells.is_empty() {
            return Err(ContinuousError::NoEmptyCell);
        }
        let start = empty_cells[0];
        Ok(Self {
            rows,
            cols,
            kinds,
            empty_cells,
            actions: domain.actions,
            gamma: domain.gamma,
            noise: options.noise,
            cumulative,
            cost,
            goal_value: domain.reward[n_a] * scale,
            quicksand_value: domain.reward[2 * n_a] * scale,
            value_range: (lowest * scale, highest * scale),
            space: ObservationSpace::Box(BoxSpace {
                low: vec![0.0, 0.0],
                high: vec![cols as f64, rows as f64],
            }),
            position: [start.1 as f64 + 0.5, start.0 as f64 + 0.5],
        })
    }

    /// Number of rows (the extent of `y`).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (the extent of `x`).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The move-length noise half-width.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// The kind of cell `(row, col)`.
    pub fn kind(&self, row: usize, col: usize) -> CellKind {
        self.kinds[row * self.cols + col]
    }

    /// The kind of the cell holding `point`, or `None` off the map.
    pub fn kind_at(&self, point: [f64; 2]) -> Option<CellKind> {
        self.cell_at(point).map(|(r, c)| self.kind(r, c))
    }

    /// `(row, col)` of the cell holding `point`, or `None` off the map.
    pub fn cell_at(&self, [x, y]: [f64; 2]) -> Option<(usize, usize)> {
        (x >= 0.0 && y >= 0.0 && x < self.cols as f64 && y < self.rows as f64)
            .then(|| (y.floor() as usize, x.floor() as usize))
    }

    /// The empty cells in reading order: the start cells and the state space
    /// in which decisions are made.
    pub fn empty_cells(&self) -> &[(usize, usize)] {
        &self.empty_cells
    }

    /// The area of empty space (one per empty cell).
    pub(crate) fn empty_area(&self) -> f64 {
        self.empty_cells.len() as f64
    }

    /// The centre `(x, y)` of cell `(row, col)`.
    pub fn centre(row: usize, col: usize) -> [f64; 2] {
        [col as f64 + 0.5, row as f64 + 0.5]
    }

    /// `[v_min, v_max] = [r_min, r_max] / (1 - gamma)` over the domain's
    /// one-step rewards `r(c, a)` (before folding): `[-16.2, 10]` for the
    /// paper's domain. Every state value lies in this range.
    pub fn value_range(&self) -> (f64, f64) {
        self.value_range
    }

    /// The current position.
    pub fn position(&self) -> [f64; 2] {
        self.position
    }

    /// The transition from `from` (a point in an empty cell) under global
    /// action `action`, for an outcome draw `u_outcome` and a length draw
    /// `u_length`, both in `[0, 1)`. Pure: the [`Environment`] methods draw
    /// the two numbers and call this.
    #[inline]
    pub fn transition(&self, from: [f64; 2], action: usize, u_outcome: f64, u_length: f64) -> Transition {
        let cum = &self.cumulative[action * 5..action * 5 + 5];
        let outcome = cum.iter().position(|&c| u_outcome < c).unwrap_or(STAY);
        let cost = self.cost[action];
        let stay = Transition {
            next: from,
            reward: cost,
            terminated: false,
            outcome,
        };
        if outcome == STAY {
            return stay;
        }
        let (dx, dy) = OUTCOME_STEPS[outcome];
        let length = 1.0 + self.noise * (2.0 * u_length - 1.0);
        let next = [from[0] + dx as f64 * length, from[1] + dy as f64 * length];
        // The axis of motion and the fixed cell coordinate across it.
        let (axis, step) = if dx != 0 { (0, dx) } else { (1, dy) };
        let (start, end) = (from[axis].floor() as i64, next[axis].floor() as i64);
        let other = from[1 - axis].floor() as i64;
        let extent = [self.cols as i64, self.rows as i64];
        let mut i = start;
        while i != end {
            i += step;
            if i < 0 || i >= extent[axis] {
                return stay;
            }
            let (row, col) = if axis == 0 { (other, i) } else { (i, other) };
            let captured = match self.kinds[row as usize * self.cols + col as usize] {
                CellKind::Empty => continue,
                CellKind::Wall => return stay,
                CellKind::Goal => self.goal_value,
                CellKind::Quicksand => self.quicksand_value,
            };
            let mut at = next;
            at[axis] = at[axis].clamp(i as f64, (i + 1) as f64 - 1e-9);
            return Transition {
                next: at,
                reward: cost + self.gamma * captured,
                terminated: true,
                outcome,
            };
        }
        Transition {
            next,
            reward: cost,
            terminated: false,
            outcome,
        }
    }

    /// The observation box `[0, cols) x [0, rows)`.
    pub fn bounds(&self) -> &BoxSpace {
        self.space.as_box().expect("a box")
    }
}

impl Environment for ContinuousGridWorld {
    type Observation = [f64; 2];
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    /// A start point uniform over empty space: a uniform empty cell, then a
    /// uniform point in it.
    fn reset(&mut self, rng: &mut Stream) -> ([f64; 2], ()) {
        let (row, col) = self.empty_cells[rng.random_range(0..self.empty_cells.len())];
        let (u, v) = (rng.random::<f64>(), rng.random::<f64>());
        self.position = [col as f64 + u, row as f64 + v];
        (self.position, ())
    }

    /// Any point of an empty cell.
    fn reset_to(&mut self, start: &[f64; 2]) -> Result<[f64; 2], EnvError> {
        if self.kind_at(*start) != Some(CellKind::Empty) {
            return Err(EnvError::BadStart(format!("{start:?} is not in an empty cell")));
        }
        self.position = *start;
        Ok(*start)
    }

    /// Calling `step` after `terminated` without a reset is a logic error.
    #[inline]
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<[f64; 2]> {
        debug_assert_eq!(
            self.kind_at(self.position),
            Some(CellKind::Empty),
            "step after termination"
        );
        let u_outcome = rng.random::<f64>();
        let u_length = if self.noise > 0.0 {
            rng.random::<f64>()
        } else {
            0.5
        };
        let t = self.transition(self.position, action, u_outcome, u_length);
        self.position = t.next;
        Step {
            observation: t.next,
            reward: t.reward,
            terminated: t.terminated,
            truncated: false,
            info: (),
        }
    }
}
