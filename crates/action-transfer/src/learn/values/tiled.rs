//! Tile coding over a `Box` observation crossed with tile coding over the
//! action parameter.
//!
//! **State tilings** follow Sutton's `tiles3`: with `n` tilings of width
//! `w`, a coordinate `x_i` is quantised to `q = floor((x_i - low_i) n / w)`
//! and tiling `t` puts it in tile `(q + t (2i + 1)) div n` along dimension
//! `i`: the asymmetric displacements 1, 3, 5, ... Tile indices are dense
//! integers (tiling-major, then the last dimension down to the first);
//! nothing is hashed.
//!
//! **Features** are the cross product of the state tiles with the action
//! coding's tiles over `p` (per group). Every state tile holds one row over
//! the action set in use, and that row is itself tile-coded over `p` exactly
//! as [`Kernel`] describes. So `Q(x, a) = sum_t W[tile_t(x)][a]`, and an
//! update of step `alpha` at `(x, a)` adds `alpha * delta * shared(a, b) / m
//! / n` to `W[tile_t(x)][b]` for every tiling `t` (`m` = tilings over `p`):
//! each of the `n * m` active weights moves by `alpha * delta / (n m)`, the
//! step size divided by the number of tilings, and `Q(x, a)` itself moves by
//! `alpha * delta`.
//!
//! # References
//! R. S. Sutton and A. G. Barto, *Reinforcement Learning: An Introduction*,
//! 1998 (tile coding); Sutton's `tiles3`. A. A. Sherstov and P. Stone,
//! AAAI-05, "Extensions to Continuous Domains".

use std::marker::PhantomData;

use multiversion::multiversion;

use super::{ActionValues, Separate, argmax, max_f32};
use crate::env::{ActiveFeatures, BoxSpace};
use crate::error::{ParamError, check_positive};
use crate::experiment::limits::MAX_STATE_TILES;
use crate::learn::coding::{ActionCoding, Kernel};
use crate::mdp::ActionSpace;

/// Largest number of state tilings (indices are kept in fixed arrays).
pub const MAX_TILINGS: usize = crate::env::MAX_ACTIVE_FEATURES;

/// Tile coding over a `Box` state. The default, 8 tilings of width 1 (one
/// cell of the grid worlds), resolves the value function to an eighth of a
/// tile while generalising over the neighbouring tile.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateTiling {
    /// Number of offset tilings (1 to [`MAX_TILINGS`]; a power of two is usual).
    pub tilings: usize,
    /// Tile side, in units of the observation (cell lengths in the grid
    /// worlds), or per dimension in the units given to
    /// [`StateTiles::with_units`].
    pub tile_width: f64,
}

impl Default for StateTiling {
    fn default() -> Self {
        Self {
            tilings: 8,
            tile_width: 1.0,
        }
    }
}

impl StateTiling {
    /// Validates the parameters, named as the configuration keys spell
    /// them (`state_tilings`, `state_tile_width`).
    pub fn check(&self) -> Result<(), ParamError> {
        if self.tilings == 0 || self.tilings > MAX_TILINGS {
            return Err(ParamError::new(
                "state_tilings",
                format!("must be 1 to {MAX_TILINGS}, found {}", self.tilings),
            ));
        }
        check_positive("state_tile_width", self.tile_width)
    }
}

/// The compiled state tilings of a box.
#[derive(Debug, Clone)]
pub struct StateTiles {
    tilings: usize,
    /// Per dimension: `n / w`, the lower corner, the largest quantum, the
    /// stride of a tile index, and `(r + t d) div n` for residue `r` laid out
    /// `[t][r]` with displacement `d = 2i + 1`.
    dims: Vec<Dimension>,
    per_tiling: u32,
    /// What the tiles were compiled from: the tiling, the box and the units.
    recipe: (StateTiling, BoxSpace, Vec<f64>),
}

#[derive(Debug, Clone)]
struct Dimension {
    scale: f64,
    low: f64,
    q_max: u32,
    stride: u32,
    /// Tiles along this dimension in one tiling.
    count: u32,
    carry: Vec<u32>,
}

impl StateTiles {
    /// The tilings of `tiling` over `space`, tiles `tile_width` wide in
    /// every dimension.
    pub fn new(tiling: &StateTiling, space: &BoxSpace) -> Self {
        Self::with_units(tiling, space, &vec![1.0; space.dim()])
    }

    /// The same with tiles `tile_width * units[i]` wide along dimension `i`
    /// (for observations whose dimensions have different scales).
    ///
    /// # Panics
    /// If [`try_with_units`](Self::try_with_units) refuses the tiling (too
    /// many tiles, a unit per dimension missing): check it first with
    /// [`tile_counts`](Self::tile_counts), as every front door does.
    pub fn with_units(tiling: &StateTiling, space: &BoxSpace, units: &[f64]) -> Self {
        Self::try_with_units(tiling, space, units).unwrap_or_else(|e| panic!("state tiles: {}", e.keyed()))
    }

    /// [`with_units`](Self::with_units), or the error of
    /// [`tile_counts`](Self::tile_counts) (nothing is allocated then).
    pub fn try_with_units(tiling: &StateTiling, space: &BoxSpace, units: &[f64]) -> Result<Self, ParamError> {
        let counts = Self::dimension_counts(tiling, space, units)?;
        let n = tiling.tilings;
        let mut stride = 1u32;
        let dims = counts
            .into_iter()
            .enumerate()
            .map(|(i, (scale, q_max, count))| {
                let d = 2 * i + 1;
                let carry = (0..n)
                    .flat_map(|t| (0..n).map(move |r| ((r + t * d) / n) as u32))
                    .collect();
                let dim = Dimension {
                    scale,
                    low: space.low[i],
                    q_max,
                    stride,
                    count,
                    carry,
                };
                // At most MAX_STATE_TILES over all tilings (checked above).
                stride *= count;
                dim
            })
            .collect();
        Ok(Self {
            tilings: n,
            dims,
            per_tiling: stride,
            recipe: (*tiling, space.clone(), units.to_vec()),
        })
    }

    /// The tiles `tiling` makes over `space` with `units` (see
    /// [`with_units`](Self::with_units)), computed with checked arithmetic
    /// before anything is allocated: `(per tiling, over all tilings)`. An
    /// error names `state_tile_width` when they would be more than
    /// [`MAX_STATE_TILES`] (tile indices are 32-bit), and `state_tilings` or
    /// `state_tile_width` when the tiling itself is invalid.
    ///
    /// ```
    /// use action_transfer::env::BoxSpace;
    /// use action_transfer::learn::{StateTiles, StateTiling};
    /// let square = BoxSpace { low: vec![0.0, 0.0], high: vec![10.0, 10.0] };
    /// let one = StateTiling { tilings: 1, tile_width: 1.0 };
    /// assert_eq!(StateTiles::tile_counts(&one, &square, &[1.0, 1.0]).unwrap(), (121, 121));
    /// let fine = StateTiling { tilings: 64, tile_width: 1e-4 };
    /// let e = StateTiles::tile_counts(&fine, &square, &[1.0, 1.0]).unwrap_err();
    /// assert_eq!(e.name, "state_tile_width");
    /// ```
    pub fn tile_counts(
        tiling: &StateTiling,
        space: &BoxSpace,
        units: &[f64],
    ) -> Result<(usize, usize), ParamError> {
        let counts = Self::dimension_counts(tiling, space, units)?;
        let per_tiling: u64 = counts.iter().map(|&(_, _, count)| u64::from(count)).product();
        Ok((per_tiling as usize, per_tiling as usize * tiling.tilings))
    }

    /// Per dimension `(n / w, the largest quantum, tiles along it)`, or an
    /// error if the tiling is invalid or its tiles over all tilings exceed
    /// [`MAX_STATE_TILES`].
    fn dimension_counts(
        tiling: &StateTiling,
        space: &BoxSpace,
        units: &[f64],
    ) -> Result<Vec<(f64, u32, u32)>, ParamError> {
        tiling.check()?;
        if units.len() != space.dim() || space.low.len() != space.high.len() {
            return Err(ParamError::new(
                "state_tile_width",
                format!(
                    "{} units for a box of {} dimensions (one per dimension)",
                    units.len(),
                    space.dim()
                ),
            ));
        }
        let n = tiling.tilings;
        let too_many = |tiles: String| {
            ParamError::new(
                "state_tile_width",
                format!(
                    "{n} tiling{} of width {} over a box of {} dimension{} make{} {tiles} tiles; the limit is \
                     {MAX_STATE_TILES} (use wider tiles or fewer tilings)",
                    if n == 1 { "" } else { "s" },
                    crate::error::number(tiling.tile_width),
                    space.dim(),
                    if space.dim() == 1 { "" } else { "s" },
                    if n == 1 { "s" } else { "" },
                ),
            )
        };
        let mut total = n as f64;
        let mut dims = Vec::with_capacity(space.dim());
        for (i, &unit) in units.iter().enumerate() {
            let width = tiling.tile_width * unit;
            let extent = space.high[i] - space.low[i];
            if !(width.is_finite() && width > 0.0 && extent.is_finite() && extent >= 0.0) {
                return Err(ParamError::new(
                    "state_tile_width",
                    format!(
                        "dimension {i}: tiles {} wide over [{}, {}] (give a positive width over finite bounds)",
                        crate::error::number(width),
                        space.low[i],
                        space.high[i]
                    ),
                ));
            }
            let scale = n as f64 / width;
            let q_max = (extent * scale).ceil();
            // Tiles along this dimension in one tiling, as a real number
            // (so that no count can wrap before it is compared).
            let d = (2 * i + 1) as f64;
            let count = ((q_max + d * (n as f64 - 1.0)) / n as f64).floor() + 1.0;
            total *= count;
            if total.is_nan() || total > MAX_STATE_TILES as f64 {
                return Err(too_many(if total.is_finite() {
                    format!("about {}", crate::error::number(total.round()))
                } else {
                    "more than 1e308".into()
                }));
            }
            dims.push((scale, q_max as u32, count as u32));
        }
        // The exact product, now that every factor is known to be small.
        let exact = dims
            .iter()
            .try_fold(n as u64, |acc, &(_, _, count)| acc.checked_mul(u64::from(count)))
            .filter(|&t| t <= MAX_STATE_TILES as u64);
        match exact {
            Some(_) => Ok(dims),
            None => Err(too_many(format!("about {}", crate::error::number(total.round())))),
        }
    }

    /// What these tiles were compiled from: `StateTiles::with_units(tiling,
    /// space, units)` gives them again.
    pub fn recipe(&self) -> (&StateTiling, &BoxSpace, &[f64]) {
        (&self.recipe.0, &self.recipe.1, &self.recipe.2)
    }

    /// Number of tilings.
    pub fn tilings(&self) -> usize {
        self.tilings
    }

    /// Tiles along each dimension in one tiling. A tile's index within its
    /// tiling is `sum_i c_i * prod_{j < i} counts[j]` for its coordinates
    /// `c_i` (the first dimension varies fastest).
    pub fn counts(&self) -> Vec<usize> {
        self.dims.iter().map(|d| d.count as usize).collect()
    }

    /// Number of tiles over all tilings.
    pub fn n_tiles(&self) -> usize {
        (self.per_tiling as usize) * self.tilings
    }

    /// The tile of `point` in every tiling, written into `out[..tilings]`.
    #[inline]
    pub fn indices(&self, point: &[f64], out: &mut [u32]) {
        let n = self.tilings;
        for (t, slot) in out[..n].iter_mut().enumerate() {
            *slot = t as u32 * self.per_tiling;
        }
        for (dim, &x) in self.dims.iter().zip(point) {
            let q = (((x - dim.low) * dim.scale).floor().max(0.0) as u32).min(dim.q_max);
            let (quotient, r) = (q / n as u32, (q % n as u32) as usize);
            for (t, slot) in out[..n].iter_mut().enumerate() {
                *slot += (quotient + dim.carry[t * n + r]) * dim.stride;
            }
        }
    }
}

/// How a tile-coded table finds the tiles an observation activates: a
/// fixed number of them ([`tilings`](Self::tilings)), each a row of the
/// table. [`StateTiles`] computes them from a point of a box (tiles3);
/// [`ActiveFeatures`] takes them as the observation itself (a user's own
/// features).
pub trait Tiler<O>: Clone + std::fmt::Debug {
    /// Tiles active at every observation (at most [`MAX_TILINGS`]).
    fn tilings(&self) -> usize;

    /// Rows of the table: tiles over all tilings.
    fn n_tiles(&self) -> usize;

    /// The values the first active tile ranges over (`0..first_tiles()`):
    /// the cells that count which actions were tried where.
    fn first_tiles(&self) -> usize;

    /// The active tiles of `observation`, written into `out[..tilings()]`.
    fn tiles_of(&self, observation: &O, out: &mut [u32]);

    /// The number of pairs `(i, j)` with `a[i] == b[j]`: how many times a
    /// step on the tiles `a` moves the row of the tiles `b`.
    fn shared(&self, a: &[u32], b: &[u32]) -> usize;
}

impl<O: AsRef<[f64]>> Tiler<O> for StateTiles {
    fn tilings(&self) -> usize {
        self.tilings
    }

    fn n_tiles(&self) -> usize {
        StateTiles::n_tiles(self)
    }

    fn first_tiles(&self) -> usize {
        self.per_tiling as usize
    }

    #[inline]
    fn tiles_of(&self, observation: &O, out: &mut [u32]) {
        self.indices(observation.as_ref(), out);
    }

    /// Tiling `t`'s tiles are `t * per_tiling..(t + 1) * per_tiling`, so
    /// tiles can only be equal in the same tiling.
    #[inline]
    fn shared(&self, a: &[u32], b: &[u32]) -> usize {
        a.iter().zip(b).filter(|(x, y)| x == y).count()
    }
}

impl<O: AsRef<[u32]>> Tiler<O> for ActiveFeatures {
    fn tilings(&self) -> usize {
        self.active()
    }

    fn n_tiles(&self) -> usize {
        self.n()
    }

    fn first_tiles(&self) -> usize {
        self.n()
    }

    /// Copies the observation's indices (which must be `active` indices
    /// below `n`: a table indexed past its end panics).
    #[inline]
    fn tiles_of(&self, observation: &O, out: &mut [u32]) {
        let indices = observation.as_ref();
        debug_assert!(indices.len() == self.active() && indices.iter().all(|&i| (i as usize) < self.n()));
        out[..self.active()].copy_from_slice(&indices[..self.active()]);
    }

    #[inline]
    fn shared(&self, a: &[u32], b: &[u32]) -> usize {
        a.iter().map(|x| b.iter().filter(|y| x == *y).count()).sum()
    }
}

/// A tile-coded `Q(x, a)` over an observation `O` and an action set: by
/// default tiles3 over a `Box` observation (`O` anything that reads as
/// `&[f64]`, e.g. `[f64; 2]`), or over any [`Tiler`] `T` of `O` (e.g.
/// [`ActiveFeatures`]).
#[derive(Debug)]
pub struct TiledQ<O = [f64; 2], T = StateTiles> {
    actions: Vec<u32>,
    kernel: Kernel,
    tiles: T,
    /// `W[tile][local action]`.
    weights: Vec<f32>,
    observation: PhantomData<fn(&O)>,
}

impl<O, T: Clone> Clone for TiledQ<O, T> {
    fn clone(&self) -> Self {
        Self {
            actions: self.actions.clone(),
            kernel: self.kernel.clone(),
            tiles: self.tiles.clone(),
            weights: self.weights.clone(),
            observation: PhantomData,
        }
    }
}

/// Where an observation sits in a [`TiledQ`]: its tiles, and the row
/// `Q(x, ·)` with its maximum and greedy action.
#[derive(Debug, Clone)]
pub struct TileCursor {
    tiles: [u32; MAX_TILINGS],
    n: usize,
    row: Vec<f32>,
    best: f32,
    greedy: usize,
}

impl TileCursor {
    /// The active tile of each tiling.
    pub fn tiles(&self) -> &[u32] {
        &self.tiles[..self.n]
    }
}

impl<O: AsRef<[f64]>> TiledQ<O> {
    /// `Q = initial_q` everywhere, over `actions` (global indices, sorted).
    pub fn new(
        space: &ActionSpace,
        actions: &[usize],
        coding: &ActionCoding,
        tiling: &StateTiling,
        states: &BoxSpace,
        initial_q: f64,
    ) -> Self {
        Self::with_tiles(space, actions, coding, StateTiles::new(tiling, states), initial_q)
    }
}

impl<O, T: Tiler<O>> TiledQ<O, T> {
    /// The same over explicit tiles (e.g. [`StateTiles::with_units`], or
    /// [`ActiveFeatures`]).
    pub fn with_tiles(
        space: &ActionSpace,
        actions: &[usize],
        coding: &ActionCoding,
        tiles: T,
        initial_q: f64,
    ) -> Self {
        let k = actions.len();
        Self {
            actions: actions.iter().map(|&a| a as u32).collect(),
            kernel: Kernel::new(coding, space, actions),
            weights: vec![(initial_q / tiles.tilings() as f64) as f32; tiles.n_tiles() * k],
            tiles,
            observation: PhantomData,
        }
    }

    /// The actions in use (global indices).
    pub fn actions(&self) -> &[u32] {
        &self.actions
    }

    /// The weights `W[tile][local action]`, row-major: `Q(x, a)` is the
    /// sum of `W[tile_t(x)][a]` over the tilings `t`, in tiling order.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// The tiles (the state tilings, or the features).
    pub fn tiles(&self) -> &T {
        &self.tiles
    }

    /// `Q(x, ·)` over the set in use for `x` with tile indices `tiles`.
    #[inline]
    pub(crate) fn row_into(&self, tiles: &[u32], out: &mut [f32]) {
        sum_rows(&self.weights, self.actions.len(), tiles, out);
    }

    /// `Q(x, local)` alone (summed in the same order as `row_into`).
    #[inline]
    pub fn value(&self, tiles: &[u32], local: usize) -> f32 {
        let k = self.actions.len();
        let mut q = self.weights[tiles[0] as usize * k + local];
        for &t in &tiles[1..] {
            q += self.weights[t as usize * k + local];
        }
        q
    }

    /// Adds `step * shared(local, b) / m` to `W[t][b]` for each tile `t` of
    /// `tiles`: the update of `Q(x, local)` by `n * step` (pass
    /// `alpha * delta / n`).
    #[inline]
    pub fn update(&mut self, tiles: &[u32], local: usize, step: f32) {
        let k = self.actions.len();
        for &t in tiles {
            let row = &mut self.weights[t as usize * k..(t as usize + 1) * k];
            self.kernel.apply(row, local, step);
        }
    }

    /// `Q(point, ·)` (allocates; for inspection and tests).
    pub fn q_row(&self, point: &O) -> Vec<f32> {
        self.q_values(point, &mut self.cursor())
    }

    /// A greedy-policy evaluator with its own scratch space.
    pub fn greedy(&self) -> Greedy<'_, O, T> {
        Greedy {
            table: self,
            at: self.cursor(),
        }
    }

    /// `delta = alpha / n * (target - Q(from, local))`, applied; returns it.
    #[inline]
    fn step_towards(&mut self, from: &TileCursor, local: usize, target: f32, alpha: f32) -> f32 {
        let step_size = alpha / from.n as f32;
        let delta = step_size * (target - self.value(from.tiles(), local));
        self.update(from.tiles(), local, delta);
        delta
    }
}

impl<O, T: Tiler<O>> ActionValues for TiledQ<O, T> {
    type Observation = O;
    type Cursor = TileCursor;
    type Copies = Separate<Self>;

    fn cursor(&self) -> TileCursor {
        TileCursor {
            tiles: [0; MAX_TILINGS],
            n: self.tiles.tilings(),
            row: vec![0.0; self.actions.len()],
            best: f32::NEG_INFINITY,
            greedy: 0,
        }
    }

    fn n_actions(&self) -> usize {
        self.actions.len()
    }

    #[inline]
    fn global(&self, local: usize) -> usize {
        self.actions[local] as usize
    }

    #[inline]
    fn locate(&self, observation: &O, at: &mut TileCursor) {
        self.tiles.tiles_of(observation, &mut at.tiles);
        sum_rows(&self.weights, self.actions.len(), &at.tiles[..at.n], &mut at.row);
        (at.best, at.greedy) = argmax(&at.row);
    }

    #[inline]
    fn best(&self, at: &TileCursor) -> f32 {
        at.best
    }

    #[inline]
    fn greedy(&self, at: &TileCursor) -> usize {
        at.greedy
    }

    /// `Q(from, local)` is summed afresh (not read from a cached row) so that
    /// a perturbed table fed the same experience computes the bit-identical
    /// update. The cached row of `next` is corrected for the tiles it shares
    /// with `from` instead of being summed again.
    #[inline]
    fn learn(
        &mut self,
        from: &TileCursor,
        local: usize,
        target: f32,
        alpha: f32,
        next: Option<&mut TileCursor>,
    ) {
        let delta = self.step_towards(from, local, target, alpha);
        if let Some(next) = next {
            let shared = self.tiles.shared(from.tiles(), next.tiles());
            if shared > 0 {
                self.kernel.apply(&mut next.row, local, delta * shared as f32);
                (next.best, next.greedy) = argmax(&next.row);
            }
        }
    }

    /// With one tiling the row is read in place.
    #[inline]
    fn max_value(&self, at: &TileCursor, scratch: &mut [f32]) -> f32 {
        let k = self.actions.len();
        if let [t] = at.tiles() {
            max_f32(&self.weights[*t as usize * k..(*t as usize + 1) * k])
        } else {
            self.row_into(at.tiles(), scratch);
            max_f32(scratch)
        }
    }

    #[inline]
    fn learn_value(&mut self, from: &TileCursor, local: usize, target: f32, alpha: f32) {
        self.step_towards(from, local, target, alpha);
    }

    fn is_averager(&self) -> bool {
        self.tiles.tilings() == 1 && self.kernel.is_identity()
    }

    /// The values of the first active tile (the tiles of the first
    /// tiling).
    fn cells(&self) -> usize {
        self.tiles.first_tiles()
    }

    #[inline]
    fn cell(at: &TileCursor) -> usize {
        at.tiles[0] as usize
    }

    fn q_values(&self, observation: &O, at: &mut TileCursor) -> Vec<f32> {
        self.locate(observation, at);
        at.row.clone()
    }

    fn greedy_action(&self, observation: &O, at: &mut TileCursor) -> usize {
        self.locate(observation, at);
        self.global(at.greedy)
    }
}

/// The greedy policy of a [`TiledQ`]: `argmax_a Q(x, a)` over the set in
/// use, ties to the lowest action index. Reuses its scratch, so calls do not
/// allocate.
#[derive(Debug, Clone)]
pub struct Greedy<'a, O, T = StateTiles> {
    table: &'a TiledQ<O, T>,
    at: TileCursor,
}

impl<O, T: Tiler<O>> Greedy<'_, O, T> {
    /// `(global action, max_a Q(x, a))` at `point`.
    #[inline]
    pub(crate) fn action_value(&mut self, point: &O) -> (usize, f32) {
        self.table.locate(point, &mut self.at);
        (self.table.global(self.at.greedy), self.at.best)
    }

    /// The greedy global action at `point`.
    #[inline]
    pub fn action(&mut self, point: &O) -> usize {
        self.action_value(point).0
    }
}

/// `out = sum_t W[tiles[t]]`, accumulated tiling by tiling (the same order
/// on every target, so results do not depend on the CPU).
#[multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2", "x86_64+avx"))]
fn sum_rows(weights: &[f32], k: usize, tiles: &[u32], out: &mut [f32]) {
    let first = tiles[0] as usize * k;
    out.copy_from_slice(&weights[first..first + k]);
    for &t in &tiles[1..] {
        let row = &weights[t as usize * k..t as usize * k + k];
        for (o, w) in out.iter_mut().zip(row) {
            *o += *w;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> ActionSpace {
        ActionSpace::plain((0..5).map(|i| i.to_string()).collect())
    }

    /// A table over features that are tiles3's own indices learns exactly
    /// what the tile-coded table learns: the same weights, bit for bit.
    #[test]
    fn features_given_as_tiles3_indices_learn_as_tiles3() {
        let tiling = StateTiling {
            tilings: 4,
            tile_width: 0.5,
        };
        let states = BoxSpace {
            low: vec![0.0, -1.0],
            high: vec![2.0, 1.0],
        };
        let tiles = StateTiles::new(&tiling, &states);
        let features = ActiveFeatures::new(tiles.n_tiles(), tiles.tilings()).unwrap();
        let coding = ActionCoding::Tabular;
        let actions = [0, 1, 2, 3, 4];
        let mut boxed: TiledQ<Vec<f64>> = TiledQ::new(&space(), &actions, &coding, &tiling, &states, 1.0);
        let mut featured: TiledQ<Vec<u32>, ActiveFeatures> =
            TiledQ::with_tiles(&space(), &actions, &coding, features, 1.0);
        let index = |x: &[f64]| {
            let mut out = [0u32; MAX_TILINGS];
            tiles.indices(x, &mut out);
            out[..tiles.tilings()].to_vec()
        };
        let (mut a, mut b) = (boxed.cursor(), featured.cursor());
        let (mut a2, mut b2) = (boxed.cursor(), featured.cursor());
        for i in 0..200 {
            let x = vec![(i as f64 * 0.37) % 2.0, ((i as f64 * 0.91) % 2.0) - 1.0];
            let y = vec![(x[0] + 0.1).min(2.0), (x[1] - 0.05).max(-1.0)];
            boxed.locate(&x, &mut a);
            featured.locate(&index(&x), &mut b);
            boxed.locate(&y, &mut a2);
            featured.locate(&index(&y), &mut b2);
            let local = i % 5;
            let target = (i as f32).sin();
            boxed.learn(&a, local, target, 0.3, Some(&mut a2));
            featured.learn(&b, local, target, 0.3, Some(&mut b2));
            assert_eq!((a2.best, a2.greedy), (b2.best, b2.greedy));
        }
        assert_eq!(boxed.weights(), featured.weights());
    }

    /// A step corrects the cached row of the next observation for every
    /// feature the two share, wherever it sits and however often it repeats.
    #[test]
    fn the_next_row_is_corrected_for_shared_features_in_any_position() {
        let features = ActiveFeatures::new(6, 3).unwrap();
        let mut q: TiledQ<Vec<u32>, ActiveFeatures> =
            TiledQ::with_tiles(&space(), &[0, 1, 2, 3, 4], &ActionCoding::Tabular, features, 0.0);
        let (from, next) = (vec![1, 2, 2], vec![2, 5, 1]);
        let (mut at, mut after) = (q.cursor(), q.cursor());
        q.locate(&from, &mut at);
        q.locate(&next, &mut after);
        q.learn(&at, 3, 9.0, 1.0, Some(&mut after));
        // Each active weight moved by 9 / 3; `next` holds feature 2 (twice
        // in `from`) and feature 1 (once): 3 * (2 + 1).
        assert_eq!(q.q_row(&next), vec![0.0, 0.0, 0.0, 9.0, 0.0]);
        assert_eq!(after.row, q.q_row(&next));
        assert_eq!((after.best, after.greedy), (9.0, 3));
        // Feature 2 is active twice in `from` (a feature of value 2), so
        // `Q(from, 3)` moves by 3 * (1 + 2 * 2), not by the target's 9.
        assert_eq!(q.q_row(&from)[3], 15.0);
    }

    #[test]
    fn active_features_refuse_empty_and_oversized_codings() {
        assert_eq!(ActiveFeatures::new(0, 1).unwrap_err().name, "n_features");
        assert_eq!(ActiveFeatures::new(10, 0).unwrap_err().name, "active_features");
        assert_eq!(
            ActiveFeatures::new(10, MAX_TILINGS + 1).unwrap_err().name,
            "active_features"
        );
        assert_eq!(
            ActiveFeatures::new(10, MAX_TILINGS).unwrap().active(),
            MAX_TILINGS
        );
    }
}
