//! RTP's set `F` in a continuous state space: fixed-value regions.
//!
//! The paper: "F should encompass regions of the state space, each with a
//! fixed value, whose aggregate area is a fraction phi of the state space."
//! Here the regions are the squares of a coarse tiling of the map, `m x m`
//! per cell (`m = 1`: cells; `m = 2`: half-cells). Candidates are the
//! squares of empty cells (goal and quicksand cells are terminal, see
//! [`world`](super::world)), `N = m^2 * #empty` of them, each of area
//! `1 / m^2`. Two ways to draw `F`:
//! * [`RegionDraw::Exact`] (default): exactly `round(phi N)` squares,
//!   uniformly without replacement, so the area is `phi` of empty space to
//!   within `1 / (2N)`;
//! * [`RegionDraw::Independent`]: each square with probability `phi`, as the
//!   discrete algorithm draws states (area `phi` in expectation).
//!
//! Each region in `F` gets its own value, uniform in `[v_min, v_max]`.
//!
//! # References
//! A. A. Sherstov and P. Stone, AAAI-05, Figure 6 and "Extensions to
//! Continuous Domains".

use rand::seq::index;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use super::world::ContinuousGridWorld;
use crate::error::{ParamError, check_range};
use crate::transfer::FixedSet;

/// How the regions of `F` are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegionDraw {
    /// Exactly `round(phi N)` of the `N` candidate squares.
    #[default]
    Exact,
    /// Each candidate square independently with probability `phi`.
    Independent,
}

/// One region of `F`: an axis-aligned square and its fixed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedRegion {
    /// Lower corner `(x, y)` (inclusive).
    pub low: [f64; 2],
    /// Upper corner (exclusive).
    pub high: [f64; 2],
    /// The value `Q+` holds inside the region, for every action.
    pub value: f64,
}

/// A set `F` of fixed-value squares over a map.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedRegions {
    per_cell: usize,
    width: usize,
    height: usize,
    /// Per square of the region grid (row-major), its value, NaN if not in F.
    values: Vec<f32>,
    /// Per square, the `u` its value was drawn with (`v_min + u (v_max -
    /// v_min)`), for re-scaling; `None` for explicit values.
    u: Vec<Option<f64>>,
    count: usize,
}

impl FixedRegions {
    /// No fixed regions.
    pub fn empty(world: &ContinuousGridWorld, per_cell: usize) -> Self {
        let per_cell = per_cell.max(1);
        let (width, height) = (world.cols() * per_cell, world.rows() * per_cell);
        Self {
            per_cell,
            width,
            height,
            values: vec![f32::NAN; width * height],
            u: vec![None; width * height],
            count: 0,
        }
    }

    /// Draws `F` with area fraction `phi` of empty space and values uniform
    /// in `range = (v_min, v_max)` (see the module docs).
    ///
    /// ```
    /// use action_transfer::continuous_states::{ContinuousGridWorld, ContinuousOptions, FixedRegions, RegionDraw};
    /// use action_transfer::gridworld::Map;
    /// use rand::SeedableRng;
    /// let world = ContinuousGridWorld::new(&Map::parse(".....\n....G\n", false).unwrap(),
    ///     ContinuousOptions::default()).unwrap();
    /// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
    /// let f = FixedRegions::draw(&world, 2, 0.25, RegionDraw::Exact, (-16.2, 10.0), &mut rng).unwrap();
    /// assert_eq!(f.len(), 9); // round(0.25 * 4 * 9)
    /// assert_eq!(f.area(), 9.0 / 4.0);
    /// ```
    pub fn draw(
        world: &ContinuousGridWorld,
        per_cell: usize,
        phi: f64,
        draw: RegionDraw,
        (v_min, v_max): (f64, f64),
        rng: &mut impl Rng,
    ) -> Result<Self, ParamError> {
        check_range("phi", phi, 0.0, 1.0)?;
        if per_cell == 0 {
            return Err(ParamError::new("regions_per_cell", "must be at least 1"));
        }
        let mut f = Self::empty(world, per_cell);
        let candidates = f.candidates(world);
        let mut chosen: Vec<usize> = match draw {
            RegionDraw::Exact => {
                let amount = (phi * candidates.len() as f64).round() as usize;
                index::sample(rng, candidates.len(), amount).into_vec()
            }
            RegionDraw::Independent => (0..candidates.len())
                .filter(|_| rng.random::<f64>() < phi)
                .collect(),
        };
        chosen.sort_unstable();
        for i in chosen {
            let u = rng.random::<f64>();
            let value = v_min + u * (v_max - v_min);
            f.values[candidates[i]] = value as f32;
            f.u[candidates[i]] = Some(u);
            f.count += 1;
        }
        Ok(f)
    }

    /// `F` from explicit squares `(region row, region column, value)` of the
    /// `per_cell`-per-cell grid; each must lie in an empty cell.
    pub fn from_squares(
        world: &ContinuousGridWorld,
        per_cell: usize,
        squares: &[(usize, usize, f64)],
    ) -> Result<Self, ParamError> {
        let mut f = Self::empty(world, per_cell);
        let candidates = f.candidates(world);
        for &(row, col, value) in squares {
            let i = row * f.width + col;
            if row >= f.height || col >= f.width || candidates.binary_search(&i).is_err() {
                return Err(ParamError::new(
                    "regions",
                    format!("square ({row}, {col}) is not in an empty cell"),
                ));
            }
            if f.values[i].is_nan() {
                f.count += 1;
            }
            f.values[i] = value as f32;
        }
        Ok(f)
    }

    /// Region-grid indices of the squares of empty cells, ascending.
    fn candidates(&self, world: &ContinuousGridWorld) -> Vec<usize> {
        let m = self.per_cell;
        let mut out: Vec<usize> = world
            .empty_cells()
            .iter()
            .flat_map(|&(r, c)| (0..m * m).map(move |k| (r * m + k / m) * world.cols() * m + c * m + k % m))
            .collect();
        out.sort_unstable();
        out
    }

    /// Squares per cell side.
    pub fn per_cell(&self) -> usize {
        self.per_cell
    }

    /// Number of regions in `F`.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether `F` is empty.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The area of `F` (in squared cell lengths): `len / m^2`.
    pub fn area(&self) -> f64 {
        self.count as f64 / (self.per_cell * self.per_cell) as f64
    }

    /// The area of `F` as a fraction of the empty space of `world`.
    pub fn fraction(&self, world: &ContinuousGridWorld) -> f64 {
        self.area() / world.empty_area()
    }

    /// The fixed value at `point` as `f32`, NaN outside `F`.
    #[inline]
    pub(crate) fn raw_value(&self, [x, y]: [f64; 2]) -> f32 {
        let m = self.per_cell as f64;
        let (col, row) = ((x * m).floor(), (y * m).floor());
        if col < 0.0 || row < 0.0 || col >= self.width as f64 || row >= self.height as f64 {
            return f32::NAN;
        }
        self.values[row as usize * self.width + col as usize]
    }

    /// The fixed value at `point` if it lies in `F`.
    pub fn value_at(&self, point: [f64; 2]) -> Option<f64> {
        let v = self.raw_value(point);
        (!v.is_nan()).then_some(f64::from(v))
    }

    /// Whether `point` lies in `F`.
    #[inline]
    pub fn contains(&self, point: [f64; 2]) -> bool {
        !self.raw_value(point).is_nan()
    }

    /// The regions of `F`, in reading order.
    pub fn regions(&self) -> Vec<FixedRegion> {
        let side = 1.0 / self.per_cell as f64;
        self.values
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .map(|(i, &v)| {
                let (row, col) = ((i / self.width) as f64, (i % self.width) as f64);
                FixedRegion {
                    low: [col * side, row * side],
                    high: [(col + 1.0) * side, (row + 1.0) * side],
                    value: f64::from(v),
                }
            })
            .collect()
    }
}

impl FixedSet<[f64; 2]> for FixedRegions {
    #[inline]
    fn value(&self, point: &[f64; 2]) -> f32 {
        self.raw_value(*point)
    }

    fn rescale(&mut self, (lo, hi): (f64, f64)) {
        for (v, u) in self.values.iter_mut().zip(&self.u) {
            if let Some(u) = u {
                *v = (lo + u * (hi - lo)) as f32;
            }
        }
    }

    fn fixed_values(&self) -> Vec<Option<f64>> {
        self.values
            .iter()
            .map(|v| (!v.is_nan()).then_some(f64::from(*v)))
            .collect()
    }
}
