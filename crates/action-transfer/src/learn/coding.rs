//! Generalisation over the action parameter (tile coding, or polynomials
//! in it), as a kernel over the action set in use.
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
//!
//! **Polynomial coding** writes `Q(s, group, p)` as a polynomial of degree
//! `d` in `x`, the parameter mapped from the group's range in the action
//! space onto `[-1, 1]`, over the Legendre polynomials `phi(x) = (P_0(x),
//! ..., P_d(x))` (well conditioned on `[-1, 1]`, unlike powers of `x`). An
//! update of action `a` is normalised least mean squares, `w += alpha delta
//! phi(x_a) / |phi(x_a)|^2`: `Q(s, a)` moves by `alpha delta` exactly as a
//! tabular entry would, and every other action `b` of the group by `alpha
//! delta K(a, b)` with `K(a, b) = phi(x_a) . phi(x_b) / |phi(x_a)|^2`. That
//! is a kernel like tile coding's, dense within a group, so the same
//! learners keep `Q(s, ·)` over the set in use and never store `w`; a row
//! that starts constant stays a polynomial of degree `d` over each group
//! (in exact arithmetic: in `f32` the rows drift out of the polynomials by
//! rounding, about 1e-5 after 100 episodes of the grid world and 0.1 after
//! a million). The unnormalised Legendre kernel `sum_k P_k(x) P_k(y)` is
//! nonnegative on `[-1, 1]` for every degree up to [`MAX_DEGREE`] (checked
//! on a grid of 2,001 points), so an update moves every entry it touches
//! the same way, as under tile coding; the tables do not rely on it.
//! Where every outcome probability is affine in `p` and the reward is
//! quadratic (the grid world's `-p^2`), `Q*(s, group, ·)` is itself a
//! quadratic, which degree 2 represents exactly: every sample of a
//! direction then informs all of its parameters. The idea is NAF's
//! quadratic advantage (Gu et al., "Continuous Deep Q-Learning with
//! Model-based Acceleration", ICML 2016), with exact features instead of a
//! network.

use serde::{Deserialize, Serialize};

use crate::error::{ParamError, check_positive};
use crate::mdp::ActionSpace;

/// Largest degree of a polynomial coding.
pub const MAX_DEGREE: usize = 8;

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
    /// A polynomial of degree `degree` in the parameter over each group
    /// (see the module docs); an action without a parameter is its own
    /// group, tabular.
    Polynomial {
        /// The degree, 1 to [`MAX_DEGREE`].
        degree: usize,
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
    pub(crate) fn from_tiles(tilings: usize, tile_width: f64) -> Self {
        if tile_width == 0.0 {
            ActionCoding::Tabular
        } else {
            ActionCoding::TileCoded { tilings, tile_width }
        }
    }

    /// The coding the configuration keys spell: a polynomial of
    /// `polynomial_degree` when given (the tile keys then have no effect),
    /// else `from_tiles`.
    pub fn from_keys(polynomial_degree: Option<usize>, tilings: usize, tile_width: f64) -> Self {
        match polynomial_degree {
            Some(degree) => ActionCoding::Polynomial { degree },
            None => Self::from_tiles(tilings, tile_width),
        }
    }

    /// Validates the parameters.
    pub fn check(&self) -> Result<(), ParamError> {
        match *self {
            ActionCoding::Tabular => {}
            ActionCoding::TileCoded { tilings, tile_width } => {
                if tilings == 0 {
                    return Err(ParamError::new("tilings", "must be at least 1"));
                }
                check_positive("tile_width", tile_width)?;
            }
            ActionCoding::Polynomial { degree } => {
                if !(1..=MAX_DEGREE).contains(&degree) {
                    return Err(ParamError::new(
                        "polynomial_degree",
                        format!("must be 1 to {MAX_DEGREE}, found {degree}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Refuses a coding that cannot generalise over `space`: a polynomial
    /// coding needs actions with a parameter.
    pub fn check_space(&self, space: &ActionSpace) -> Result<(), ParamError> {
        if matches!(self, ActionCoding::Polynomial { .. }) && space.iter().all(|a| a.param.is_none()) {
            return Err(ParamError::new(
                "polynomial_degree",
                "a polynomial coding is over the actions' parameter, and no action of this space has one",
            ));
        }
        Ok(())
    }

    /// The Legendre features `phi(x_a)` of every action under a polynomial
    /// coding (`None` for an action without a parameter, and for every
    /// action under another coding), `x_a` its parameter mapped from its
    /// group's range onto `[-1, 1]` (0 for a group of one parameter).
    /// `Q(s, a) = w(s, group) . phi(x_a)`.
    pub fn features(&self, space: &ActionSpace) -> Vec<Option<Vec<f64>>> {
        let ActionCoding::Polynomial { degree } = *self else {
            return vec![None; space.len()];
        };
        coordinates(space)
            .into_iter()
            .map(|x| x.map(|x| legendre(x, degree)))
            .collect()
    }

    /// The tile of each tiling for every action (`None` for an action with
    /// no parameter, or under tabular coding), `tilings` entries per action.
    fn tiles(&self, space: &ActionSpace) -> (usize, Vec<Option<Vec<i64>>>) {
        match *self {
            ActionCoding::Tabular | ActionCoding::Polynomial { .. } => (1, vec![None; space.len()]),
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

/// Every action's parameter mapped from its group's range in `space`
/// onto `[-1, 1]` (0 for a group of one parameter; `None` without a
/// parameter).
pub fn coordinates(space: &ActionSpace) -> Vec<Option<f64>> {
    let mut range = vec![(f64::INFINITY, f64::NEG_INFINITY); space.groups().len()];
    for a in space.iter() {
        if let Some(p) = a.param {
            let r = &mut range[a.group];
            *r = (r.0.min(p), r.1.max(p));
        }
    }
    space
        .iter()
        .map(|a| {
            a.param.map(|p| {
                let (lo, hi) = range[a.group];
                if hi > lo {
                    2.0 * (p - lo) / (hi - lo) - 1.0
                } else {
                    0.0
                }
            })
        })
        .collect()
}

/// `(P_0(x), ..., P_degree(x))`, the Legendre polynomials at `x` (Bonnet's
/// recursion `(k + 1) P_{k+1} = (2k + 1) x P_k - k P_{k-1}`).
pub fn legendre(x: f64, degree: usize) -> Vec<f64> {
    let mut p = vec![1.0; degree + 1];
    if degree >= 1 {
        p[1] = x;
    }
    for k in 1..degree {
        p[k + 1] = ((2 * k + 1) as f64 * x * p[k] - k as f64 * p[k - 1]) / (k + 1) as f64;
    }
    p
}

/// The generalisation kernel over a set of actions: row `a` lists each
/// local action `b` (index into the set) with its weight, `shared(a, b) /
/// n` under tile coding, `K(a, b)` under polynomial coding (module docs).
#[derive(Debug, Clone)]
pub struct Kernel {
    start: Vec<u32>,
    neighbour: Vec<u32>,
    weight: Vec<f32>,
    /// Whether every weight is at least 0 (tile coding): then an update
    /// moves every entry it touches the same way.
    nonnegative: bool,
}

impl Kernel {
    /// The kernel of `coding` restricted to `actions` (global indices).
    pub fn new(coding: &ActionCoding, space: &ActionSpace, actions: &[usize]) -> Self {
        if let ActionCoding::Polynomial { .. } = coding {
            return Self::polynomial(&coding.features(space), space, actions);
        }
        let (n, tiles) = coding.tiles(space);
        Self::build(actions.len(), |i, j| {
            let (a, b) = (actions[i], actions[j]);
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
            shared as f32 / n as f32
        })
    }

    /// At least as many entries as [`new`](Self::new) stores for `coding`
    /// over `actions` (global indices into `space`), counted without
    /// building it, for the memory budget: one per action under tabular
    /// coding; under tile coding, the pairs of a group whose parameters are
    /// within a tile width (only they can share a tile); under polynomial
    /// coding, every pair of a group.
    pub fn entries_bound(coding: &ActionCoding, space: &ActionSpace, actions: &[usize]) -> u128 {
        let width = match *coding {
            ActionCoding::Tabular => return actions.len() as u128,
            ActionCoding::TileCoded { tile_width, .. } => Some(tile_width),
            ActionCoding::Polynomial { .. } => None,
        };
        let mut by_group: Vec<Vec<f64>> = vec![Vec::new(); space.groups().len()];
        let mut entries = 0u128;
        for &a in actions {
            let action = space.get(a);
            match action.param {
                Some(p) => by_group[action.group].push(p),
                None => entries += 1,
            }
        }
        for mut params in by_group {
            let g = params.len() as u128;
            match width {
                None => entries += g * g,
                Some(w) => {
                    params.sort_by(f64::total_cmp);
                    // Pairs (i, j) with |p_i - p_j| within the width (a hair
                    // wider, for rounding), each in both orders, and the
                    // diagonal.
                    let reach = w * (1.0 + 1e-6) + 1e-12;
                    let mut start = 0;
                    for (j, &p) in params.iter().enumerate() {
                        while p - params[start] > reach {
                            start += 1;
                        }
                        entries += 2 * (j - start) as u128 + 1;
                    }
                }
            }
        }
        entries
    }

    /// The kernel whose row `i` holds `weight(i, j)` for every local `j`
    /// where it is not 0.
    fn build(n: usize, weight: impl Fn(usize, usize) -> f32) -> Self {
        let mut start = vec![0u32];
        let (mut neighbour, mut weights) = (Vec::new(), Vec::new());
        for i in 0..n {
            for j in 0..n {
                let w = weight(i, j);
                if w != 0.0 {
                    neighbour.push(j as u32);
                    weights.push(w);
                }
            }
            start.push(neighbour.len() as u32);
        }
        Self {
            start,
            nonnegative: weights.iter().all(|&w| w >= 0.0),
            neighbour,
            weight: weights,
        }
    }

    /// `K(a, b) = phi_a . phi_b / |phi_a|^2` within a group, exactly 1 on
    /// the diagonal.
    fn polynomial(features: &[Option<Vec<f64>>], space: &ActionSpace, actions: &[usize]) -> Self {
        let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(x, y)| x * y).sum::<f64>();
        Self::build(actions.len(), |i, j| {
            let (a, b) = (actions[i], actions[j]);
            if a == b {
                return 1.0;
            }
            match (&features[a], &features[b]) {
                (Some(fa), Some(fb)) if space.get(a).group == space.get(b).group => {
                    (dot(fa, fb) / dot(fa, fa)) as f32
                }
                _ => 0.0,
            }
        })
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// Whether every weight is at least 0, so that an update moves every
    /// entry it touches in the direction of the step.
    pub(crate) fn is_nonnegative(&self) -> bool {
        self.nonnegative
    }

    /// Whether an update moves its own action alone (by exactly the step):
    /// no generalisation over the set in use.
    pub(crate) fn is_identity(&self) -> bool {
        (0..self.len()).all(|a| self.row(a) == (&[a as u32][..], &[1.0f32][..]))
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

/// A polynomial on `[-1, 1]` in the Legendre basis, `f(x) = w . phi(x)`:
/// what a polynomial coding holds for one state and group, read back from
/// a learned row with [`fit`](Self::fit), and its greedy parameter over a
/// continuous range ([`argmax_in`](Self::argmax_in)).
///
/// ```
/// use action_transfer::learn::Polynomial;
/// // -(x - 0.3)^2 sampled at five points: degree 2 fits it exactly.
/// let points: Vec<(f64, f64)> = [-1.0, -0.5, 0.0, 0.5, 1.0].iter().map(|&x| (x, -(x - 0.3f64).powi(2))).collect();
/// let f = Polynomial::fit(&points, 2).unwrap();
/// let (x, v) = f.argmax_in(-1.0, 1.0);
/// assert!((x - 0.3).abs() < 1e-12 && v.abs() < 1e-12);
/// assert!((f.value(1.0) + 0.49).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Polynomial {
    /// The Legendre coefficients `w_0, ..., w_d`.
    pub coefficients: Vec<f64>,
}

impl Polynomial {
    /// The least-squares polynomial of degree `degree` through `points` `(x,
    /// y)` (`x` in `[-1, 1]`): for reading the polynomial a learned row holds
    /// over a group (its actions' [`coordinates`] and values), exact when the
    /// row is one. Solved by Gaussian elimination with partial pivoting on the
    /// normal equations (well conditioned in the Legendre basis); with fewer
    /// distinct `x` than `degree + 1` the fit is not unique and `None` is
    /// returned.
    pub fn fit(points: &[(f64, f64)], degree: usize) -> Option<Self> {
        let m = degree + 1;
        // The augmented normal equations [A | b], A = sum phi phi^T, b = sum y phi.
        let mut a = vec![vec![0.0; m + 1]; m];
        for &(x, y) in points {
            let phi = legendre(x, degree);
            for i in 0..m {
                for j in 0..m {
                    a[i][j] += phi[i] * phi[j];
                }
                a[i][m] += y * phi[i];
            }
        }
        let scale = a
            .iter()
            .map(|r| r[..m].iter().fold(0.0f64, |s, v| s.max(v.abs())))
            .fold(0.0, f64::max);
        for col in 0..m {
            let pivot = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
            if a[pivot][col].abs() <= scale * 1e-12 {
                return None;
            }
            a.swap(col, pivot);
            let pivot_row = a[col].clone();
            for (row, r) in a.iter_mut().enumerate() {
                if row != col {
                    let f = r[col] / pivot_row[col];
                    for (x, p) in r[col..].iter_mut().zip(&pivot_row[col..]) {
                        *x -= f * p;
                    }
                }
            }
        }
        Some(Self {
            coefficients: (0..m).map(|i| a[i][m] / a[i][i]).collect(),
        })
    }

    /// `f(x) = w . phi(x)`.
    pub fn value(&self, x: f64) -> f64 {
        let w = &self.coefficients;
        legendre(x, w.len() - 1).iter().zip(w).map(|(p, c)| p * c).sum()
    }

    /// The maximiser of `f` over the interval `[lo, hi]` (within `[-1, 1]`)
    /// and its value: the greedy parameter over a continuous range. Exact up
    /// to rounding: the candidates are the ends and the critical points, found
    /// by isolating the real roots of each derivative between those of the
    /// next (the roots of `f'` separate the roots of `f`) and bisecting each
    /// sign change to the last bit. Ties go to the lowest `x`.
    pub fn argmax_in(&self, lo: f64, hi: f64) -> (f64, f64) {
        let monomial = to_monomial(&self.coefficients);
        let derivative: Vec<f64> = monomial
            .iter()
            .enumerate()
            .skip(1)
            .map(|(k, c)| k as f64 * c)
            .collect();
        let mut best = (lo, self.value(lo));
        let candidates = roots_in(&derivative, lo, hi).into_iter().chain([hi]);
        for x in candidates {
            let v = self.value(x);
            if v > best.1 {
                best = (x, v);
            }
        }
        best
    }
}

/// Monomial coefficients `c` (`sum c_k x^k`) of Legendre coefficients `w`.
fn to_monomial(w: &[f64]) -> Vec<f64> {
    let n = w.len();
    let mut out = vec![0.0; n];
    // P_{k-1}, P_k as monomial coefficient vectors.
    let (mut prev, mut cur) = (vec![0.0; n], vec![0.0; n]);
    for (k, &wk) in w.iter().enumerate() {
        let next = match k {
            0 => {
                let mut p = vec![0.0; n];
                p[0] = 1.0;
                p
            }
            1 => {
                let mut p = vec![0.0; n];
                p[1] = 1.0;
                p
            }
            _ => {
                let j = (k - 1) as f64;
                let mut p = vec![0.0; n];
                for i in 0..n {
                    let shifted = if i > 0 { cur[i - 1] } else { 0.0 };
                    p[i] = ((2.0 * j + 1.0) * shifted - j * prev[i]) / (j + 1.0);
                }
                p
            }
        };
        for (o, p) in out.iter_mut().zip(&next) {
            *o += wk * p;
        }
        prev = std::mem::replace(&mut cur, next);
    }
    out
}

/// The real roots in `[lo, hi]` of the polynomial with monomial
/// coefficients `c`, in ascending order.
fn roots_in(c: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let mut c = c.to_vec();
    while c.last() == Some(&0.0) {
        c.pop();
    }
    let value = |x: f64| c.iter().rev().fold(0.0, |acc, &k| acc * x + k);
    match c.len() {
        0 | 1 => return Vec::new(),
        2 => {
            let x = -c[0] / c[1];
            return if (lo..=hi).contains(&x) {
                vec![x]
            } else {
                Vec::new()
            };
        }
        _ => {}
    }
    let derivative: Vec<f64> = c.iter().enumerate().skip(1).map(|(k, v)| k as f64 * v).collect();
    let mut ends = vec![lo];
    ends.extend(roots_in(&derivative, lo, hi));
    ends.push(hi);
    let mut roots = Vec::new();
    for pair in ends.windows(2) {
        let (mut a, mut b) = (pair[0], pair[1]);
        let (fa, fb) = (value(a), value(b));
        if fa == 0.0 {
            roots.push(a);
            continue;
        }
        if fa.signum() == fb.signum() {
            continue;
        }
        // f is monotone between consecutive critical points: bisect.
        let up = fa < 0.0;
        loop {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if (value(m) < 0.0) == up {
                a = m;
            } else {
                b = m;
            }
        }
        roots.push(a);
    }
    if value(hi) == 0.0 && roots.last() != Some(&hi) {
        roots.push(hi);
    }
    roots.dedup();
    roots
}

#[cfg(test)]
impl Kernel {
    /// A kernel from dense rows `rows[a][b]` (for tests of weights of both
    /// signs, which no shipped coding has).
    pub(crate) fn from_dense(rows: &[Vec<f32>]) -> Self {
        Self::build(rows.len(), |i, j| rows[i][j])
    }
}
