//! The paper's grid-world testbed (docs/method.md, section 2).
//!
//! Actions `(d, p)`: a direction `d` in N, S, E, W and a parameter `p` in
//! `[0.5, 0.9]` at steps of 0.01, 164 actions in all. In an empty cell the
//! outcome is `d` with probability `p`, each perpendicular direction with
//! `(p - 0.5) / 8`, and STAY with `(9 - 10p) / 8`; goal and quicksand cells
//! are absorbing. Rewards: `-p^2` in empty cells, `+0.5` in the goal, `-0.5`
//! in quicksand; `gamma = 0.95`.
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05, Figure 2.

mod map;

pub use map::{CellKind, Map, MapError, Position};
pub(crate) use map::{MAX_CELLS, MAX_MAP_BYTES};

use crate::domain::{Domain, TaskStructure};
use crate::error::{MdpError, check_range};
use crate::mdp::{Action, ActionSpace, FiniteMdp};

/// Direction names in group order; the tie rule prefers them in this order.
pub(crate) const DIRECTIONS: [&str; 4] = ["N", "S", "E", "W"];
/// Outcome names in outcome order.
pub(crate) const OUTCOMES: [&str; 5] = ["NORTH", "SOUTH", "EAST", "WEST", "STAY"];
/// Class names in class order.
pub(crate) const CLASSES: [&str; 3] = ["empty", "goal", "quicksand"];
/// `(row, col)` steps of N, S, E, W (row 0 is north).
pub(crate) const DIRECTION_STEPS: [(isize, isize); 4] = [(-1, 0), (1, 0), (0, 1), (0, -1)];
/// Outcome index of STAY (after N, S, E, W) in `OUTCOMES`.
pub const STAY: usize = 4;
/// The two directions perpendicular to each of N, S, E, W.
pub(crate) const LATERAL: [[usize; 2]; 4] = [[2, 3], [2, 3], [0, 1], [0, 1]];
/// The direction opposite each of N, S, E, W.
pub(crate) const OPPOSITE: [usize; 4] = [1, 0, 3, 2];

/// The domain's physics: outcome probabilities `[N, S, E, W, STAY]` of
/// moving in `direction` with parameter `p` from an empty cell: `p` for the
/// direction, `(p - 0.5) / 8` for each perpendicular one, `(9 - 10 p) / 8`
/// for STAY, 0 for the opposite one. Every grid world of the library (the
/// discrete one, continuous states, continuous `p`) moves by this.
pub(crate) fn outcome_probabilities(direction: usize, p: f64) -> [f64; 5] {
    let mut row = [0.0; 5];
    row[direction] = p;
    for side in LATERAL[direction] {
        row[side] = (p - 0.5) / 8.0;
    }
    row[STAY] = (9.0 - 10.0 * p) / 8.0;
    row
}

/// [`outcome_probabilities`] as lines in `p`: outcome `o` of `direction`
/// has probability `alpha + beta p`; `(alpha, beta)`.
#[inline]
pub(crate) fn outcome_line(direction: usize, o: usize) -> (f64, f64) {
    if o == direction {
        (0.0, 1.0)
    } else if o == STAY {
        (9.0 / 8.0, -10.0 / 8.0)
    } else if o == OPPOSITE[direction] {
        (0.0, 0.0)
    } else {
        (-1.0 / 16.0, 1.0 / 8.0)
    }
}

/// Parameters of the grid-world domain; [`GridWorld::default`] is the paper's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridWorld {
    /// Smallest `p` (0.5).
    pub p_min: f64,
    /// Number of `p` values per direction (41: 0.50, 0.51, ..., 0.90).
    pub p_count: usize,
    /// Step between `p` values (0.01).
    pub p_step: f64,
    /// Discount factor (0.95).
    pub gamma: f64,
}

impl Default for GridWorld {
    fn default() -> Self {
        Self {
            p_min: 0.5,
            p_count: 41,
            p_step: 0.01,
            gamma: 0.95,
        }
    }
}

impl GridWorld {
    /// The paper's domain with another discount factor.
    pub fn with_gamma(gamma: f64) -> Self {
        Self {
            gamma,
            ..Self::default()
        }
    }

    /// `p` of the `i`-th value (rounded to the grid, so labels are exact).
    pub fn p(&self, i: usize) -> f64 {
        ((self.p_min + i as f64 * self.p_step) * 1e6).round() / 1e6
    }

    /// Index of action `(direction, p index)`: direction-major, so each
    /// direction's `p` values are contiguous.
    pub fn action_index(&self, direction: usize, p_index: usize) -> usize {
        direction * self.p_count + p_index
    }

    /// The action space: `N0.50 ... N0.90, S0.50, ..., W0.90`.
    pub fn action_space(&self) -> ActionSpace {
        let mut actions = Vec::with_capacity(4 * self.p_count);
        for (d, name) in DIRECTIONS.iter().enumerate() {
            for i in 0..self.p_count {
                let p = self.p(i);
                actions.push(Action {
                    label: format!("{name}{p:.2}"),
                    group: d,
                    param: Some(p),
                });
            }
        }
        ActionSpace::new(DIRECTIONS.iter().map(|s| s.to_string()).collect(), actions)
    }

    /// The domain `<A, C, O, t, r>`.
    pub fn domain(&self) -> Result<Domain, MdpError> {
        check_range("p_min", self.p_min, 0.5, 0.9).map_err(|e| MdpError::Shape(e.to_string()))?;
        let p_max = self.p_min + (self.p_count.max(1) - 1) as f64 * self.p_step;
        if self.p_count == 0 || p_max > 0.9 + 1e-9 {
            return Err(MdpError::Shape(format!(
                "p must lie in [0.5, 0.9]; {} values from {} by {} reach {p_max}",
                self.p_count, self.p_min, self.p_step
            )));
        }
        let actions = self.action_space();
        let (n_a, n_o) = (actions.len(), OUTCOMES.len());
        let mut transition = vec![0.0; CLASSES.len() * n_a * n_o];
        let mut reward = vec![0.0; CLASSES.len() * n_a];
        for (a, action) in actions.iter().enumerate() {
            let p = action.param.expect("grid actions have p");
            let d = action.group;
            transition[a * n_o..(a + 1) * n_o].copy_from_slice(&outcome_probabilities(d, p));
            reward[a] = -p * p;
            for (class, r) in [(1, 0.5), (2, -0.5)] {
                transition[(class * n_a + a) * n_o + STAY] = 1.0;
                reward[class * n_a + a] = r;
            }
        }
        Ok(Domain {
            actions,
            classes: CLASSES.iter().map(|s| s.to_string()).collect(),
            outcomes: OUTCOMES.iter().map(|s| s.to_string()).collect(),
            transition,
            reward,
            gamma: self.gamma,
        })
    }

    /// The task of a map and its grid layout.
    pub fn task(&self, map: &Map) -> (TaskStructure, GridLayout) {
        let layout = GridLayout::new(map);
        let mut kappa = Vec::with_capacity(layout.n_states());
        let mut eta = Vec::with_capacity(layout.n_states() * OUTCOMES.len());
        for &(row, col) in &layout.cells {
            kappa.push(match map.cell(row, col) {
                CellKind::Empty => 0,
                CellKind::Goal => 1,
                CellKind::Quicksand => 2,
                CellKind::Wall => unreachable!("walls are not states"),
            });
            let here = layout.state_at(row, col).expect("a state");
            for step in DIRECTION_STEPS {
                let next = map
                    .neighbour(row, col, step)
                    .and_then(|(r, c)| layout.state_at(r, c));
                eta.push(next.unwrap_or(here));
            }
            eta.push(here);
        }
        (TaskStructure { kappa, eta }, layout)
    }

    /// Compiles a map into an MDP and its layout.
    ///
    /// ```
    /// use action_transfer::gridworld::{GridWorld, Map};
    /// let map = Map::parse(".G\n", false).unwrap();
    /// let (mdp, layout) = GridWorld::default().compile(&map).unwrap();
    /// assert_eq!((mdp.n_states(), mdp.n_actions()), (2, 164));
    /// assert_eq!(layout.cell_of(1), (0, 1));
    /// ```
    pub fn compile(&self, map: &Map) -> Result<(FiniteMdp, GridLayout), MdpError> {
        let (task, layout) = self.task(map);
        Ok((self.domain()?.compile(&task)?, layout))
    }
}

/// Where each state of a grid task sits on the map.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridLayout {
    rows: usize,
    cols: usize,
    kinds: Vec<CellKind>,
    cells: Vec<(usize, usize)>,
    state_of_cell: Vec<Option<usize>>,
}

impl GridLayout {
    /// The layout of a map: states are its non-wall cells in reading order.
    pub fn new(map: &Map) -> Self {
        let (rows, cols) = (map.rows(), map.cols());
        let mut kinds = Vec::with_capacity(rows * cols);
        let mut cells = Vec::new();
        let mut state_of_cell = vec![None; rows * cols];
        for row in 0..rows {
            for col in 0..cols {
                let kind = map.cell(row, col);
                kinds.push(kind);
                if kind != CellKind::Wall {
                    state_of_cell[row * cols + col] = Some(cells.len());
                    cells.push((row, col));
                }
            }
        }
        Self {
            rows,
            cols,
            kinds,
            cells,
            state_of_cell,
        }
    }

    /// Builds a layout from per-state cells (JSON import). Cells not listed
    /// are walls; `kinds` gives each listed cell's kind.
    /// At most [`MAX_CELLS`] cells.
    pub(crate) fn from_cells(
        rows: usize,
        cols: usize,
        states: &[(usize, usize, CellKind)],
    ) -> Result<Self, String> {
        if rows.checked_mul(cols).is_none_or(|n| n > MAX_CELLS) {
            return Err(format!(
                "a {rows} x {cols} grid is too large: the limit is {MAX_CELLS} cells"
            ));
        }
        let mut kinds = vec![CellKind::Wall; rows * cols];
        let mut state_of_cell = vec![None; rows * cols];
        let mut cells = Vec::with_capacity(states.len());
        for (s, &(row, col, kind)) in states.iter().enumerate() {
            if row >= rows || col >= cols {
                return Err(format!(
                    "state {s} is at row {row} col {col}, outside the {rows}x{cols} grid"
                ));
            }
            if kind == CellKind::Wall {
                return Err(format!("state {s} is a wall; walls are not states"));
            }
            if state_of_cell[row * cols + col].replace(s).is_some() {
                return Err(format!("two states share row {row} col {col}"));
            }
            kinds[row * cols + col] = kind;
            cells.push((row, col));
        }
        Ok(Self {
            rows,
            cols,
            kinds,
            cells,
            state_of_cell,
        })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of states (non-wall cells).
    pub fn n_states(&self) -> usize {
        self.cells.len()
    }

    /// `(row, col)` of state `s`.
    pub fn cell_of(&self, s: usize) -> (usize, usize) {
        self.cells[s]
    }

    /// The kind of cell `(row, col)`.
    pub fn kind(&self, row: usize, col: usize) -> CellKind {
        self.kinds[row * self.cols + col]
    }

    /// The kind of state `s`'s cell.
    pub fn kind_of(&self, s: usize) -> CellKind {
        let (r, c) = self.cells[s];
        self.kind(r, c)
    }

    /// The state at `(row, col)`, or `None` for a wall.
    pub fn state_at(&self, row: usize, col: usize) -> Option<usize> {
        self.state_of_cell[row * self.cols + col]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcome_rows_sum_to_one_and_match_the_spec() {
        let domain = GridWorld::default().domain().unwrap();
        let n_a = domain.actions.len();
        assert_eq!(n_a, 164);
        for c in 0..3 {
            for a in 0..n_a {
                let row = &domain.transition[(c * n_a + a) * 5..][..5];
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(row.iter().all(|&p| p >= 0.0));
            }
        }
        // (NORTH, 0.7): [N, S, E, W, STAY] = [.7, 0, .025, .025, .25].
        let a = GridWorld::default().action_index(0, 20);
        let row = &domain.transition[a * 5..][..5];
        let expected = [0.7, 0.0, 0.025, 0.025, 0.25];
        for (x, y) in row.iter().zip(expected) {
            assert!((x - y).abs() < 1e-12, "{row:?}");
        }
        assert!((domain.reward[a] + 0.49).abs() < 1e-12);
    }

    #[test]
    fn walls_and_edges_block_moves() {
        let map = Map::parse("G#\n..\n", false).unwrap();
        let (task, layout) = GridWorld::default().task(&map);
        // States: (0,0) G, (1,0), (1,1).
        assert_eq!(layout.n_states(), 3);
        let s = layout.state_at(1, 1).unwrap();
        // N of (1,1) is a wall; S and E are off the grid; W is (1,0).
        assert_eq!(
            &task.eta[s * 5..s * 5 + 5],
            &[s, s, s, layout.state_at(1, 0).unwrap(), s]
        );
    }
}
