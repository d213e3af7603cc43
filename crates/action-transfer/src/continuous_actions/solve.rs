//! Exact solution with `p` real: value iteration whose backup maximises
//! over `p` in closed form, exact policy evaluation of a policy
//! `s -> (d, p)`, and the optimal `p` of every state.
//!
//! **The backup.** In an empty cell `s`, action `(d, p)` has
//! `Q(s, d, p) = -p^2 + gamma (p V_d + (p - 0.5)/8 (V_l1 + V_l2) + (9 - 10p)/8 V_s)`,
//! a concave quadratic in `p` (`V_d`, `V_l1`, `V_l2` the values of the
//! cells the outcomes lead to, `V_s` the cell itself). As in the discrete
//! solver (`solve`), each state's self-loop is solved exactly (Gauss-Seidel
//! with the Jacobi form): outcomes that leave the agent in `s` (STAY, and
//! moves into walls or off the map) have total probability `P(p) = d0 + d1 p`,
//! the others contribute `N(p) = -p^2 + gamma (n0 + n1 p)`, and the backed-up
//! value of direction `d` is `max_p N(p) / (1 - gamma P(p))`. `N` is concave
//! and the denominator positive and affine, so the ratio is quasi-concave:
//! its derivative has the sign of `g(p) = B p^2 - 2 A p + C` (with
//! `A = 1 - gamma d0`, `B = gamma d1`, `C = gamma (A n1 + B n0)`), which
//! decreases over the allowed interval, so the maximiser is `g`'s root there,
//! clamped to the interval. Both forms have the same fixed point and the same
//! optimal actions (Puterman 1994, section 6.3.3).

use super::world::{ContinuousActionTask, LATERAL, PAction, STAY, outcome_line};
use crate::solve::{Solution, SolveOptions, TIE_TOLERANCE, sweep};

/// The values of `p` allowed per direction: closed intervals `[lo, hi]`
/// (a point `[p, p]` allows that one value). A direction with no interval
/// is not allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct Allowed {
    /// `per_direction[d]`: the intervals of direction `d`, ascending.
    pub per_direction: [Vec<(f64, f64)>; 4],
}

impl Allowed {
    /// Every `p` of the world's range, in every direction.
    pub fn full(task: &ContinuousActionTask) -> Self {
        let w = task.world();
        Self {
            per_direction: std::array::from_fn(|_| vec![(w.p_min, w.p_max)]),
        }
    }

    /// Only the given actions (a finite action set, as Theorem 1's `A~`).
    pub fn actions(actions: &[PAction]) -> Self {
        let mut per_direction: [Vec<(f64, f64)>; 4] = Default::default();
        for a in actions {
            per_direction[a.direction].push((a.p, a.p));
        }
        for list in &mut per_direction {
            list.sort_by(|x, y| x.0.total_cmp(&y.0));
            list.dedup();
        }
        Self { per_direction }
    }

    /// The discrete grid world's 41 values `0.50, 0.51, ..., 0.90` in each
    /// direction.
    pub fn discrete_grid() -> Self {
        let grid = crate::gridworld::GridWorld::default();
        let points: Vec<(f64, f64)> = (0..grid.p_count).map(|i| (grid.p(i), grid.p(i))).collect();
        Self {
            per_direction: std::array::from_fn(|_| points.clone()),
        }
    }

    /// The lowest allowed action in tie order (lowest `p`, then N, S, E, W).
    fn lowest(&self) -> PAction {
        (0..4)
            .filter_map(|d| {
                self.per_direction[d]
                    .first()
                    .map(|&(lo, _)| PAction { direction: d, p: lo })
            })
            .min_by(|a, b| a.p.total_cmp(&b.p).then(a.direction.cmp(&b.direction)))
            .expect("at least one allowed direction")
    }

    fn is_empty(&self) -> bool {
        self.per_direction.iter().all(Vec::is_empty)
    }
}

/// The coefficients of direction `d` at `s`: non-self part
/// `N(p) = -p^2 + gamma (n0 + n1 p)`, self-loop `P(p) = d0 + d1 p`.
#[inline]
fn coefficients(succ: &[u32], s: usize, d: usize, v: &[f64]) -> [f64; 4] {
    let (mut n0, mut n1, mut d0, mut d1) = (0.0, 0.0, 0.0, 0.0);
    for o in [d, LATERAL[d][0], LATERAL[d][1], STAY] {
        let (alpha, beta) = outcome_line(d, o);
        let next = succ[o] as usize;
        if next == s {
            d0 += alpha;
            d1 += beta;
        } else {
            n0 += alpha * v[next];
            n1 += beta * v[next];
        }
    }
    [n0, n1, d0, d1]
}

/// `argmax_p N(p) / (1 - gamma P(p))` over `[lo, hi]` and the maximum.
#[inline]
fn best_on(gamma: f64, [n0, n1, d0, d1]: [f64; 4], lo: f64, hi: f64) -> (f64, f64) {
    let a = 1.0 - gamma * d0;
    let b = gamma * d1;
    let c = gamma * (a * n1 + b * n0);
    let g = |p: f64| b * p * p - 2.0 * a * p + c;
    let p = if g(lo) <= 0.0 {
        lo
    } else if g(hi) >= 0.0 {
        hi
    } else {
        // The root of g inside (lo, hi), in the form without cancellation.
        let root = (a * a - b * c).max(0.0).sqrt();
        let p = if a > 0.0 { c / (a + root) } else { (a - root) / b };
        p.clamp(lo, hi)
    };
    let value = (-p * p + gamma * (n0 + n1 * p)) / (a - b * p);
    (p, value)
}

/// The backed-up value of empty state `s` over `allowed`, and its action.
#[inline]
fn backup(task: &ContinuousActionTask, s: usize, v: &[f64], allowed: &Allowed) -> (f64, PAction) {
    let gamma = task.gamma();
    let succ = task.successors(s);
    let mut best = (f64::NEG_INFINITY, PAction { direction: 0, p: 0.0 });
    for (d, intervals) in allowed.per_direction.iter().enumerate() {
        if intervals.is_empty() {
            continue;
        }
        let k = coefficients(succ, s, d, v);
        for &(lo, hi) in intervals {
            let (p, value) = best_on(gamma, k, lo, hi);
            if value > best.0 {
                best = (value, PAction { direction: d, p });
            }
        }
    }
    best
}

/// The value of an absorbing state: `r / (1 - gamma)`.
fn absorbing_value(task: &ContinuousActionTask, s: usize) -> f64 {
    ContinuousActionTask::absorbing_reward(task.class_of(s) as u8) / (1.0 - task.gamma())
}

/// Value iteration for `V*` with `p` real, over `allowed` (every `p` of the
/// world's range if `None`), with `fixed` values held (RTP's set F) if given.
///
/// ```
/// use action_transfer::continuous_actions::{ContinuousActionWorld, value_iteration};
/// use action_transfer::gridworld::Map;
/// use action_transfer::solve::SolveOptions;
/// let task = ContinuousActionWorld::default().compile(&Map::parse("..G\n", false).unwrap()).unwrap();
/// let sol = value_iteration(&task, None, None, SolveOptions::default());
/// assert!(sol.converged && (sol.values[2] - 10.0).abs() < 1e-9);
/// ```
pub fn value_iteration(
    task: &ContinuousActionTask,
    allowed: Option<&Allowed>,
    fixed: Option<&[Option<f64>]>,
    options: SolveOptions,
) -> Solution {
    let full;
    let allowed = match allowed {
        Some(a) if !a.is_empty() => a,
        _ => {
            full = Allowed::full(task);
            &full
        }
    };
    let mut values = vec![0.0; task.n_states()];
    for (s, v) in values.iter_mut().enumerate() {
        match fixed.and_then(|f| f[s]) {
            Some(x) => *v = x,
            None if !task.is_decision_state(s) => *v = absorbing_value(task, s),
            None => {}
        }
    }
    sweep(values, options, |s, v| {
        if fixed.is_some_and(|f| f[s].is_some()) || !task.is_decision_state(s) {
            None
        } else {
            Some(backup(task, s, v, allowed).0)
        }
    })
}

/// The greedy policy with respect to `values` over `allowed` (all of the
/// world's range if `None`): in each empty cell, each direction's best `p`
/// in closed form (the plain Bellman backup, a concave quadratic, maximised
/// at `gamma n1 / 2` clamped, where `n1` now includes the self-loop). Tie
/// rule as the discrete one's: among directions within [`TIE_TOLERANCE`] of
/// the best, the lowest `p`, then N, S, E, W. Absorbing cells take the
/// lowest allowed action.
pub fn greedy_policy(task: &ContinuousActionTask, values: &[f64], allowed: Option<&Allowed>) -> Vec<PAction> {
    let full = Allowed::full(task);
    let allowed = allowed.filter(|a| !a.is_empty()).unwrap_or(&full);
    let gamma = task.gamma();
    (0..task.n_states())
        .map(|s| {
            if !task.is_decision_state(s) {
                return allowed.lowest();
            }
            let succ = task.successors(s);
            let mut candidates = Vec::with_capacity(4);
            for (d, intervals) in allowed.per_direction.iter().enumerate() {
                // Q(p) = -p^2 + gamma (c0 + c1 p), self-loop included.
                let (mut c0, mut c1) = (0.0, 0.0);
                for o in [d, LATERAL[d][0], LATERAL[d][1], STAY] {
                    let (alpha, beta) = outcome_line(d, o);
                    c0 += alpha * values[succ[o] as usize];
                    c1 += beta * values[succ[o] as usize];
                }
                for &(lo, hi) in intervals {
                    let p = (gamma * c1 / 2.0).clamp(lo, hi);
                    let q = -p * p + gamma * (c0 + c1 * p);
                    candidates.push((q, PAction { direction: d, p }));
                }
            }
            let best = candidates.iter().map(|c| c.0).fold(f64::NEG_INFINITY, f64::max);
            candidates
                .into_iter()
                .filter(|c| c.0 >= best - TIE_TOLERANCE)
                .map(|c| c.1)
                .min_by(|a, b| a.p.total_cmp(&b.p).then(a.direction.cmp(&b.direction)))
                .expect("an allowed action")
        })
        .collect()
}

/// The exact value `V^pi` of a policy `s -> (d, p)` (Gauss-Seidel with the
/// self-loop solved exactly, to `options.tolerance`).
pub fn evaluate_policy(task: &ContinuousActionTask, policy: &[PAction], options: SolveOptions) -> Solution {
    let gamma = task.gamma();
    let mut values = vec![0.0; task.n_states()];
    for (s, v) in values.iter_mut().enumerate() {
        if !task.is_decision_state(s) {
            *v = absorbing_value(task, s);
        }
    }
    sweep(values, options, |s, v| {
        task.is_decision_state(s).then(|| {
            let PAction { direction: d, p } = policy[s];
            let k = coefficients(task.successors(s), s, d, v);
            best_on(gamma, k, p, p).1
        })
    })
}

/// A task solved exactly with `p` real: `V*` and the optimal policy.
#[derive(Debug, Clone)]
pub struct ContinuousOptimum {
    /// Value iteration's result.
    pub solution: Solution,
    /// `pi*`: the optimal `(d, p)` of every state (the tie rule's choice in
    /// absorbing cells).
    pub policy: Vec<PAction>,
}

impl ContinuousOptimum {
    /// Solves `task` over `allowed` (all of the range if `None`).
    pub fn solve(task: &ContinuousActionTask, allowed: Option<&Allowed>, options: SolveOptions) -> Self {
        let solution = value_iteration(task, allowed, None, options);
        let policy = greedy_policy(task, &solution.values, allowed);
        Self { solution, policy }
    }

    /// `V*`.
    pub fn values(&self) -> &[f64] {
        &self.solution.values
    }

    /// The optimal `p` of each decision state, `(state, p)`.
    pub fn optimal_p(&self, task: &ContinuousActionTask) -> Vec<(usize, f64)> {
        task.decision_states()
            .into_iter()
            .map(|s| (s, self.policy[s].p))
            .collect()
    }
}

/// The distance from `p` to the nearest value of the discrete grid
/// `0.50, 0.51, ..., 0.90`.
pub fn distance_to_grid(p: f64) -> f64 {
    let nearest = ((p * 100.0).round() / 100.0).clamp(0.5, 0.9);
    (p - nearest).abs()
}
