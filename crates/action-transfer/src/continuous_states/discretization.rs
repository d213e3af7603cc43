//! The lattice of points over which a continuous task's relevance is
//! counted and its policies are evaluated.

use serde::{Deserialize, Serialize};

use super::world::ContinuousGridWorld;
use crate::error::ParamError;
use crate::learn::{Evaluation, MonteCarlo};

/// A lattice of points in every empty cell: `per_cell x per_cell` points at
/// the centres of the cell's sub-squares. `per_cell = 1` (the default) gives
/// the cell centres, which makes relevance and average values directly
/// comparable with the discrete task's (one point per state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Discretization {
    /// Points per cell side (at least 1).
    pub per_cell: usize,
}

impl Default for Discretization {
    fn default() -> Self {
        Self { per_cell: 1 }
    }
}

impl Discretization {
    /// Validates `per_cell >= 1`.
    pub fn check(&self) -> Result<(), ParamError> {
        if self.per_cell == 0 {
            return Err(ParamError::new("per_cell", "must be at least 1"));
        }
        Ok(())
    }

    /// The points, cell by cell in reading order, row-major within a cell.
    ///
    /// ```
    /// use action_transfer::continuous_states::{ContinuousGridWorld, ContinuousOptions, Discretization};
    /// use action_transfer::gridworld::Map;
    /// let world = ContinuousGridWorld::new(&Map::parse(".#\n.G\n", false).unwrap(),
    ///     ContinuousOptions::default()).unwrap();
    /// assert_eq!(Discretization::default().points(&world), vec![[0.5, 0.5], [0.5, 1.5]]);
    /// assert_eq!(Discretization { per_cell: 2 }.points(&world).len(), 8);
    /// ```
    pub fn points(&self, world: &ContinuousGridWorld) -> Vec<[f64; 2]> {
        let m = self.per_cell.max(1);
        let mut points = Vec::with_capacity(world.empty_cells().len() * m * m);
        for &(row, col) in world.empty_cells() {
            for i in 0..m {
                for j in 0..m {
                    let offset = |k: usize| (k as f64 + 0.5) / m as f64;
                    points.push([col as f64 + offset(j), row as f64 + offset(i)]);
                }
            }
        }
        points
    }
}

impl Evaluation<[f64; 2]> {
    /// Rollouts from the points of `discretization` in `world`.
    pub fn lattice(
        world: &ContinuousGridWorld,
        discretization: &Discretization,
        monte_carlo: MonteCarlo,
    ) -> Result<Self, ParamError> {
        discretization.check()?;
        monte_carlo.check()?;
        Ok(Self {
            starts: discretization.points(world),
            monte_carlo,
        })
    }
}
