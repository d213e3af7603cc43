//! Tile coding over a 2-D state crossed with tile coding over the action
//! parameter.
//!
//! **State tilings** follow Sutton's `tiles3`: with `n` tilings of width
//! `w`, a coordinate `x` is quantised to `q = floor((x - low) n / w)` and
//! tiling `t` puts it in tile `(q + t (2i + 1)) div n` along dimension `i`:
//! the asymmetric displacements 1 and 3. Tile indices are dense integers
//! (tiling-major, then row, then column); nothing is hashed.
//!
//! **Features** are the cross product of the state tiles with the action
//! coding's tiles over `p` (per direction). Every state tile holds one row
//! over the action set in use, and that row is itself tile-coded over `p`
//! exactly as [`Kernel`] describes. So
//! `Q(x, a) = sum_t W[tile_t(x)][a]`, and an update of step `alpha` at
//! `(x, a)` adds `alpha * delta * shared(a, b) / m / n` to `W[tile_t(x)][b]`
//! for every tiling `t` (`m` = tilings over `p`): each of the `n * m` active
//! weights moves by `alpha * delta / (n m)`, the step size divided by the
//! number of tilings, and `Q(x, a)` itself moves by `alpha * delta`.
//!
//! # References
//! R. S. Sutton and A. G. Barto, *Reinforcement Learning: An Introduction*,
//! 1998 (tile coding); Sutton's `tiles3`. A. A. Sherstov and P. Stone,
//! AAAI-05, "Extensions to Continuous Domains".

use multiversion::multiversion;

use super::env::BoxSpace;
use crate::error::{ParamError, check_positive};
use crate::learn::{ActionCoding, Kernel, argmax, max_f32};
use crate::mdp::ActionSpace;

/// Largest number of state tilings (indices are kept in fixed arrays).
pub const MAX_TILINGS: usize = 64;

/// Tile coding over a 2-D state. The default, 8 tilings of one cell's width,
/// resolves the value function to an eighth of a cell while generalising
/// over the neighbouring cell.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateTiling {
    /// Number of offset tilings (1 to [`MAX_TILINGS`]; a power of two is usual).
    pub tilings: usize,
    /// Tile side, in cell lengths.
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
    /// Validates the parameters.
    pub fn check(&self) -> Result<(), ParamError> {
        if self.tilings == 0 || self.tilings > MAX_TILINGS {
            return Err(ParamError::new(
                "tilings",
                format!("must be 1 to {MAX_TILINGS}, found {}", self.tilings),
            ));
        }
        check_positive("tile_width", self.tile_width)
    }
}

/// The compiled state tilings of a 2-D box.
#[derive(Debug, Clone)]
pub struct StateTiles {
    tilings: usize,
    scale: f64,
    low: [f64; 2],
    q_max: [u32; 2],
    nx: u32,
    per_tiling: u32,
    /// `(r + t d) div n` for residue `r`, laid out `[t][r]`, for `d` = 1 and 3.
    carry: [Vec<u32>; 2],
}

impl StateTiles {
    /// The tilings of `tiling` over `space` (which must be 2-D).
    pub fn new(tiling: &StateTiling, space: &BoxSpace) -> Self {
        assert_eq!(space.dim(), 2, "state tile coding here is 2-D");
        let n = tiling.tilings;
        let scale = n as f64 / tiling.tile_width;
        let q_max = [0, 1].map(|i| ((space.high[i] - space.low[i]) * scale).ceil() as u32);
        let carry = [1, 3].map(|d| {
            (0..n)
                .flat_map(|t| (0..n).map(move |r| ((r + t * d) / n) as u32))
                .collect()
        });
        let nx = q_max[0].div_ceil(n as u32) + 1;
        let ny = (q_max[1] + 3 * (n as u32 - 1)) / n as u32 + 1;
        Self {
            tilings: n,
            scale,
            low: [space.low[0], space.low[1]],
            q_max,
            nx,
            per_tiling: nx * ny,
            carry,
        }
    }

    /// Number of tilings.
    pub fn tilings(&self) -> usize {
        self.tilings
    }

    /// Number of tiles over all tilings.
    pub fn n_tiles(&self) -> usize {
        (self.per_tiling as usize) * self.tilings
    }

    /// The tile of `point` in every tiling, written into `out[..tilings]`.
    #[inline]
    pub fn indices(&self, point: [f64; 2], out: &mut [u32]) {
        let n = self.tilings as u32;
        let q = [0, 1].map(|i| {
            let q = ((point[i] - self.low[i]) * self.scale).floor().max(0.0) as u32;
            q.min(self.q_max[i])
        });
        let (qx, rx) = (q[0] / n, (q[0] % n) as usize);
        let (qy, ry) = (q[1] / n, (q[1] % n) as usize);
        let n = n as usize;
        for (t, slot) in out[..n].iter_mut().enumerate() {
            let ix = qx + self.carry[0][t * n + rx];
            let iy = qy + self.carry[1][t * n + ry];
            *slot = t as u32 * self.per_tiling + iy * self.nx + ix;
        }
    }
}

/// A tile-coded `Q(x, a)` over a 2-D state and an action set.
#[derive(Debug, Clone)]
pub struct TiledQ {
    actions: Vec<u32>,
    kernel: Kernel,
    tiles: StateTiles,
    /// `W[tile][local action]`.
    weights: Vec<f32>,
}

impl TiledQ {
    /// `Q = initial_q` everywhere, over `actions` (global indices, sorted).
    pub fn new(
        space: &ActionSpace,
        actions: &[usize],
        coding: &ActionCoding,
        tiling: &StateTiling,
        states: &BoxSpace,
        initial_q: f64,
    ) -> Self {
        let tiles = StateTiles::new(tiling, states);
        let k = actions.len();
        Self {
            actions: actions.iter().map(|&a| a as u32).collect(),
            kernel: Kernel::new(coding, space, actions),
            weights: vec![(initial_q / tiling.tilings as f64) as f32; tiles.n_tiles() * k],
            tiles,
        }
    }

    /// Number of actions in use.
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }

    /// The global index of local action `local`.
    #[inline]
    pub fn global(&self, local: usize) -> usize {
        self.actions[local] as usize
    }

    /// The actions in use (global indices).
    pub fn actions(&self) -> &[u32] {
        &self.actions
    }

    /// The state tilings.
    pub fn tiles(&self) -> &StateTiles {
        &self.tiles
    }

    /// The kernel over the action parameter.
    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    /// `Q(x, ·)` over the set in use for `x` with tile indices `tiles`.
    #[inline]
    pub fn row_into(&self, tiles: &[u32], out: &mut [f32]) {
        sum_rows(&self.weights, self.actions.len(), tiles, out);
    }

    /// `Q(x, local)` alone (summed in the same order as [`row_into`](Self::row_into)).
    #[inline]
    pub fn value(&self, tiles: &[u32], local: usize) -> f32 {
        let k = self.actions.len();
        let mut q = self.weights[tiles[0] as usize * k + local];
        for &t in &tiles[1..] {
            q += self.weights[t as usize * k + local];
        }
        q
    }

    /// `max_a Q(x, a)` for `x` with tile indices `tiles`; `scratch` holds a
    /// row (with one tiling the row is read in place).
    #[inline]
    pub fn max_value(&self, tiles: &[u32], scratch: &mut [f32]) -> f32 {
        let k = self.actions.len();
        if let [t] = tiles {
            max_f32(&self.weights[*t as usize * k..(*t as usize + 1) * k])
        } else {
            self.row_into(tiles, scratch);
            max_f32(scratch)
        }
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
    pub fn q_row(&self, point: [f64; 2]) -> Vec<f32> {
        let mut tiles = [0u32; MAX_TILINGS];
        let n = self.tiles.tilings();
        self.tiles.indices(point, &mut tiles);
        let mut row = vec![0.0; self.actions.len()];
        self.row_into(&tiles[..n], &mut row);
        row
    }

    /// A greedy-policy evaluator with its own scratch space.
    pub fn greedy(&self) -> Greedy<'_> {
        Greedy {
            table: self,
            tiles: [0; MAX_TILINGS],
            row: vec![0.0; self.actions.len()],
        }
    }
}

/// The greedy policy of a [`TiledQ`]: `argmax_a Q(x, a)` over the set in
/// use, ties to the lowest action index. Reuses its scratch, so calls do not
/// allocate.
#[derive(Debug, Clone)]
pub struct Greedy<'a> {
    table: &'a TiledQ,
    tiles: [u32; MAX_TILINGS],
    row: Vec<f32>,
}

impl Greedy<'_> {
    /// `(global action, max_a Q(x, a))` at `point`.
    #[inline]
    pub fn action_value(&mut self, point: [f64; 2]) -> (usize, f32) {
        let n = self.table.tiles.tilings();
        self.table.tiles.indices(point, &mut self.tiles);
        self.table.row_into(&self.tiles[..n], &mut self.row);
        let (m, local) = argmax(&self.row);
        (self.table.global(local), m)
    }

    /// The greedy global action at `point`.
    #[inline]
    pub fn action(&mut self, point: [f64; 2]) -> usize {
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
