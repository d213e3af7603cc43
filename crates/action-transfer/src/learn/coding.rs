//! Tile coding over the action parameter, as a sparse kernel over the
//! action set in use.
//!
//! For each `(state, group)` the value of an action with parameter `p` is a
//! sum of one weight from each of `n` offset tilings over `p` (Sutton &
//! Barto 1998; Sutton's `tiles3` recipe, one dimension: `q = floor(x * n)`
//! with `x = (p - p_min) / width`, and tiling `t` puts `p` in tile
//! `(q + t) div n`). With step size `alpha / n` per tile, updating action `a`
//! by `delta` changes every action `b` of the same group by
//! `alpha * delta * shared(a, b) / n`, where `shared(a, b)` counts the tilings
//! in which `a` and `b` fall in the same tile. So a learner need not store
//! the tile weights at all: it keeps `Q(s, ·)` over the set in use and applies
//! this kernel, which is exactly the tile-coded learner (the tests check it
//! against an explicit weight vector). Initialising every weight to
//! `q0 / n` gives `Q = q0` for every action.

use serde::{Deserialize, Serialize};

use crate::error::{ParamError, check_positive};
use crate::mdp::ActionSpace;

/// How `Q(s, ·)` generalises across actions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ActionCoding {
    /// One independent entry per action.
    Tabular,
    /// `tilings` offset tilings of width `tile_width` (in parameter units)
    /// over each group's parameter.
    TileCoded {
        /// Number of tilings (Sutton recommends a power of two).
        tilings: usize,
        /// Tile width in parameter units.
        tile_width: f64,
    },
}

impl Default for ActionCoding {
    /// 8 tilings of width 0.08 over `p` (a fifth of `[0.5, 0.9]`): each
    /// action shares tiles with its neighbours up to 0.07 away.
    fn default() -> Self {
        ActionCoding::TileCoded {
            tilings: 8,
            tile_width: 0.08,
        }
    }
}

impl ActionCoding {
    /// `tilings` tilings of width `tile_width`, or tabular when the width
    /// is 0 (how the CLI and configs spell it).
    pub fn from_tiles(tilings: usize, tile_width: f64) -> Self {
        if tile_width == 0.0 {
            ActionCoding::Tabular
        } else {
            ActionCoding::TileCoded { tilings, tile_width }
        }
    }

    /// Validates the parameters.
    pub fn check(&self) -> Result<(), ParamError> {
        if let ActionCoding::TileCoded { tilings, tile_width } = *self {
            if tilings == 0 {
                return Err(ParamError::new("tilings", "must be at least 1"));
            }
            check_positive("tile_width", tile_width)?;
        }
        Ok(())
    }

    /// The tile of each tiling for every action (`None` for an action with
    /// no parameter, or under tabular coding), `tilings` entries per action.
    fn tiles(&self, space: &ActionSpace) -> (usize, Vec<Option<Vec<i64>>>) {
        match *self {
            ActionCoding::Tabular => (1, vec![None; space.len()]),
            ActionCoding::TileCoded { tilings, tile_width } => {
                let mut lowest = vec![f64::INFINITY; space.groups().len()];
                for a in space.iter() {
                    if let Some(p) = a.param {
                        lowest[a.group] = lowest[a.group].min(p);
                    }
                }
                let tiles = space
                    .iter()
                    .map(|a| {
                        a.param.map(|p| {
                            // A hair of slack so that parameters on a tile
                            // boundary do not flip with rounding.
                            let x = (p - lowest[a.group]) / tile_width;
                            let q = (x * tilings as f64 + 1e-9).floor() as i64;
                            (0..tilings as i64)
                                .map(|t| (q + t).div_euclid(tilings as i64))
                                .collect()
                        })
                    })
                    .collect();
                (tilings, tiles)
            }
        }
    }
}

/// The generalisation kernel over a set of actions: row `a` lists each
/// local action `b` (index into the set) with weight `shared(a, b) / n`.
#[derive(Debug, Clone)]
pub struct Kernel {
    start: Vec<u32>,
    neighbour: Vec<u32>,
    weight: Vec<f32>,
}

impl Kernel {
    /// The kernel of `coding` restricted to `actions` (global indices).
    pub fn new(coding: &ActionCoding, space: &ActionSpace, actions: &[usize]) -> Self {
        let (n, tiles) = coding.tiles(space);
        let mut start = vec![0u32];
        let mut neighbour = Vec::new();
        let mut weight = Vec::new();
        for &a in actions {
            for (j, &b) in actions.iter().enumerate() {
                let shared = if a == b {
                    n
                } else {
                    match (&tiles[a], &tiles[b]) {
                        (Some(ta), Some(tb)) if space.get(a).group == space.get(b).group => {
                            ta.iter().zip(tb).filter(|(x, y)| x == y).count()
                        }
                        _ => 0,
                    }
                };
                if shared > 0 {
                    neighbour.push(j as u32);
                    weight.push(shared as f32 / n as f32);
                }
            }
            start.push(neighbour.len() as u32);
        }
        Self {
            start,
            neighbour,
            weight,
        }
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// Whether the kernel is over no actions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(b, shared(a, b) / n)` for every local `b` that shares a tile with `a`.
    #[inline]
    pub fn row(&self, a: usize) -> (&[u32], &[f32]) {
        let range = self.start[a] as usize..self.start[a + 1] as usize;
        (&self.neighbour[range.clone()], &self.weight[range])
    }

    /// Applies an update of `step` (= `alpha * delta`) at action `a` to a Q row.
    #[inline]
    pub fn apply(&self, q: &mut [f32], a: usize, step: f32) {
        let (neighbours, weights) = self.row(a);
        for (&b, &w) in neighbours.iter().zip(weights) {
            q[b as usize] += step * w;
        }
    }
}
