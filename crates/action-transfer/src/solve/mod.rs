//! Exact solution of finite MDPs: value iteration, policy evaluation and
//! greedy policies with a deterministic tie rule.
//!
//! Value iteration is Gauss-Seidel (values updated in place during a sweep)
//! with each state's self-loop solved exactly (see `backup`); both converge
//! in far fewer sweeps than the textbook synchronous form and have the same
//! fixed point and the same optimal actions. It stops when the largest change in a sweep (the
//! residual) drops below the tolerance; the values are then within
//! `tolerance * gamma / (1 - gamma)` of `V*`.
//!
//! Where the actions come in groups with a real parameter and the backup is
//! quasi-concave in it (the grid world: outcome probabilities affine in `p`,
//! reward `-p^2`), the maximum over each group is found by a certified
//! search from a few actions instead of a scan of all of them (see
//! `shape`); it returns exactly the values and the greedy actions of the
//! full scan, which [`SolveOptions::full_scan`] forces.

mod backup;
pub mod budget;
mod shape;
#[cfg(test)]
mod tests;

use backup::Backup;
use shape::{Shape, certified_max, widen_below};

use crate::error::{ParamError, check_positive};
use crate::mdp::{Dynamics, FactoredDynamics, FiniteMdp, q_kernel_value};

/// Options of [`value_iteration`] and [`evaluate_policy`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Stop when the residual is below this.
    pub tolerance: f64,
    /// Give up after this many sweeps.
    pub max_sweeps: usize,
    /// Scan every action for the maximum even where the search over a
    /// group's parameter applies (the general path; the results are the
    /// same, bit for bit).
    pub full_scan: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_sweeps: 1_000_000,
            full_scan: false,
        }
    }
}

impl SolveOptions {
    /// Options with another tolerance.
    pub fn with_tolerance(tolerance: f64) -> Self {
        Self {
            tolerance,
            ..Self::default()
        }
    }

    /// Validates the options.
    pub fn check(&self) -> Result<(), ParamError> {
        check_positive("tolerance", self.tolerance)?;
        if self.max_sweeps == 0 {
            return Err(ParamError::new("max_sweeps", "must be at least 1"));
        }
        Ok(())
    }
}

/// Which actions may be used and which state values are held fixed.
#[derive(Debug, Clone, Copy, Default)]
pub struct Restriction<'a> {
    /// Allowed actions (sorted, non-empty); `None` = all actions.
    pub actions: Option<&'a [usize]>,
    /// Per state, a value held fixed (RTP's set F); `None` = none fixed.
    pub fixed: Option<&'a [Option<f64>]>,
}

/// Values from value iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// `V(s)` for every state.
    pub values: Vec<f64>,
    /// Sweeps run.
    pub sweeps: usize,
    /// Largest change in the last sweep.
    pub residual: f64,
    /// Whether the residual dropped below the tolerance.
    pub converged: bool,
}

impl Solution {
    /// Mean of the values over all states.
    pub fn average_value(&self) -> f64 {
        mean(&self.values)
    }
}

/// Arithmetic mean (0 for an empty slice).
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        0.0
    } else {
        xs.iter().sum::<f64>() / xs.len() as f64
    }
}

/// Value iteration for `V*` (restricted to `restriction.actions` and with
/// `restriction.fixed` values held, if given).
///
/// ```
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::solve::{value_iteration, Restriction, SolveOptions};
/// let map = Map::parse("..G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let sol = value_iteration(&mdp, Restriction::default(), SolveOptions::default());
/// assert!(sol.converged);
/// assert!((sol.values[2] - 10.0).abs() < 1e-8); // the goal: 0.5 / (1 - 0.95)
/// ```
pub fn value_iteration(mdp: &FiniteMdp, restriction: Restriction<'_>, options: SolveOptions) -> Solution {
    let n = mdp.n_states();
    let mut values = vec![0.0; n];
    if let Some(fixed) = restriction.fixed {
        for (v, f) in values.iter_mut().zip(fixed) {
            if let Some(x) = f {
                *v = *x;
            }
        }
    }
    let backup = Backup::new(mdp, restriction.actions, !options.full_scan);
    sweep(values, options, |s, values| {
        let held = restriction.fixed.is_some_and(|f| f[s].is_some());
        (!held).then(|| backup.max(s, values, restriction.actions))
    })
}

/// Gauss-Seidel sweeps: `update(s, values)` gives the new value of `s` (or
/// `None` to leave it), until the largest change in a sweep is below the
/// tolerance, within the [`budget`] in force. Shared with the
/// continuous-action solver.
pub(crate) fn sweep(
    mut values: Vec<f64>,
    options: SolveOptions,
    mut update: impl FnMut(usize, &[f64]) -> Option<f64>,
) -> Solution {
    let mut sweeps = 0;
    let mut residual = f64::INFINITY;
    let max_sweeps = budget::max_sweeps(options.max_sweeps);
    while sweeps < max_sweeps && residual >= options.tolerance {
        residual = 0.0;
        for s in 0..values.len() {
            if let Some(v) = update(s, &values) {
                residual = residual.max((v - values[s]).abs());
                values[s] = v;
            }
        }
        sweeps += 1;
        if residual >= options.tolerance {
            budget::sweep_done(sweeps, residual);
        }
    }
    if sweeps == max_sweeps && residual >= options.tolerance {
        budget::sweeps_exhausted(max_sweeps, residual);
    }
    Solution {
        values,
        sweeps,
        converged: residual < options.tolerance,
        residual,
    }
}

/// Exact value `V^pi` of a deterministic policy (iterative, in place,
/// starting from `initial` if given — a warm start from a similar policy
/// saves sweeps).
pub fn evaluate_policy(
    mdp: &FiniteMdp,
    policy: &[usize],
    initial: Option<&[f64]>,
    options: SolveOptions,
) -> Solution {
    evaluate_policy_with(mdp, policy, None, initial, options)
}

/// [`evaluate_policy`] with `fixed` values held (RTP's perturbed tasks):
/// a state with a held value keeps it, whatever the policy does there.
pub(crate) fn evaluate_policy_with(
    mdp: &FiniteMdp,
    policy: &[usize],
    fixed: Option<&[Option<f64>]>,
    initial: Option<&[f64]>,
    options: SolveOptions,
) -> Solution {
    PolicyEvaluation::new(mdp).evaluate(policy, fixed, initial, options)
}

/// [`evaluate_policy`] for many policies of one MDP: the backup's scales
/// are computed once, not once per policy.
#[derive(Debug, Clone)]
pub(crate) struct PolicyEvaluation<'a> {
    backup: Backup<'a>,
}

impl<'a> PolicyEvaluation<'a> {
    /// The evaluation of policies of `mdp`.
    pub(crate) fn new(mdp: &'a FiniteMdp) -> Self {
        Self {
            backup: Backup::new(mdp, None, false),
        }
    }

    /// `V^pi` of `policy`, with `fixed` values held and from `initial` (see
    /// [`evaluate_policy_with`]).
    pub(crate) fn evaluate(
        &self,
        policy: &[usize],
        fixed: Option<&[Option<f64>]>,
        initial: Option<&[f64]>,
        options: SolveOptions,
    ) -> Solution {
        let mut values = initial.map_or_else(|| vec![0.0; policy.len()], <[f64]>::to_vec);
        let held = |s: usize| fixed.and_then(|f| f[s]);
        for (s, v) in values.iter_mut().enumerate() {
            if let Some(x) = held(s) {
                *v = x;
            }
        }
        let backup = self.backup.of_policy(policy);
        sweep(values, options, |s, values| {
            held(s).is_none().then(|| backup.value(s, values))
        })
    }
}

/// Default tolerance of the tie rule: actions whose `Q` is within this of
/// the best are tied.
pub const TIE_TOLERANCE: f64 = 1e-9;

/// The greedy policy with respect to `values`, over `allowed` actions (all
/// if `None`).
///
/// Tie rule: among the actions whose `Q(s, a)` is within `tie_tolerance` of
/// the best, take the first in the action space's tie order (for the grid
/// world: lowest `p`, then N, S, E, W). In indifferent states (all actions
/// equal) this picks the same action every time.
pub fn greedy_policy(
    mdp: &FiniteMdp,
    values: &[f64],
    allowed: Option<&[usize]>,
    tie_tolerance: f64,
) -> Vec<usize> {
    greedy_policy_with(mdp, values, allowed, tie_tolerance, true)
}

/// [`greedy_policy`], with the search over each group's parameter where
/// the MDP has the shape (`search`) or with a scan of every action.
fn greedy_policy_with(
    mdp: &FiniteMdp,
    values: &[f64],
    allowed: Option<&[usize]>,
    tie_tolerance: f64,
    search: bool,
) -> Vec<usize> {
    let all: Vec<usize>;
    let allowed_list = match allowed {
        Some(a) => a,
        None => {
            all = (0..mdp.n_actions()).collect();
            &all
        }
    };
    let fast = match mdp.dynamics() {
        Dynamics::Factored(f) if search => Shape::detect(f, mdp.actions()).map(|shape| {
            let lists = match allowed {
                None => shape.groups().iter().cloned().enumerate().collect(),
                Some(a) => shape.restrict(a),
            };
            (f, shape, lists)
        }),
        _ => None,
    };
    let actions = mdp.actions();
    let mut q = vec![0.0; mdp.n_actions()];
    (0..mdp.n_states())
        .map(|s| {
            if let Some((f, shape, lists)) = &fast
                && shape.has_class(f.class_of(s))
                && let Some(a) = searched_greedy(mdp, f, shape, lists, s, values, tie_tolerance)
            {
                return a;
            }
            mdp.q_row(s, values, &mut q);
            let best = allowed_list
                .iter()
                .map(|&a| q[a])
                .fold(f64::NEG_INFINITY, f64::max);
            // (Without a number among the Q values, the first in tie order.)
            let first = || allowed_list.iter().min_by_key(|&&a| actions.tie_rank(a));
            *allowed_list
                .iter()
                .filter(|&&a| q[a] >= best - tie_tolerance)
                .min_by_key(|&&a| actions.tie_rank(a))
                .or_else(first)
                .expect("a non-empty action set")
        })
        .collect()
}

/// The greedy action of `s` by the search over each group's parameter, the
/// one the scan of every action picks: each group's maximum, then each
/// group's window widened until every `Q` outside it is certainly below
/// the tie threshold, and the first in tie order of the tied actions inside.
/// `None` (scan instead) when the best `Q` is not a finite number.
fn searched_greedy(
    mdp: &FiniteMdp,
    f: &FactoredDynamics,
    shape: &Shape,
    lists: &[(usize, shape::GroupList)],
    s: usize,
    values: &[f64],
    tie_tolerance: f64,
) -> Option<usize> {
    let gamma = mdp.gamma();
    let c = f.class_of(s);
    let n_o = f.n_outcomes();
    let (r, t) = f.class_tables(c);
    // As `q_row` builds it: gamma v(eta(s, o)), self-loops included.
    let mut w = [0.0f64; 16];
    let mut magnitude = 0.0;
    for (slot, next) in w.iter_mut().zip(f.successors(s)) {
        *slot = gamma * values[next];
        magnitude += slot.abs();
    }
    let w = &w[..n_o];
    let e = shape.error_bound(c, magnitude, 1.0);
    let q = |a: usize| q_kernel_value(r, t, w, a);
    let mut windows = [(0.0, 0usize, 0usize); 64];
    if lists.len() > windows.len() {
        return None;
    }
    let mut best = f64::NEG_INFINITY;
    for (window, (g, list)) in windows.iter_mut().zip(lists) {
        let start = shape.start(c, *g, list, w);
        *window = certified_max(list.actions.len(), start, e, |i| q(list.actions[i]));
        best = best.max(window.0);
    }
    if !best.is_finite() {
        return None;
    }
    let threshold = best - tie_tolerance;
    let actions = mdp.actions();
    let mut choice: Option<usize> = None;
    for (&window, (_, list)) in windows.iter().zip(lists) {
        let (l, u) = widen_below(list.actions.len(), window, e, threshold, |i| q(list.actions[i]));
        for &a in &list.actions[l..=u] {
            if q(a) >= threshold && choice.is_none_or(|b| actions.tie_rank(a) < actions.tie_rank(b)) {
                choice = Some(a);
            }
        }
    }
    choice
}

/// An MDP solved exactly: `V*`, the optimal policy and its statistics.
#[derive(Debug, Clone)]
pub struct OptimalSolution {
    /// Value iteration's result.
    pub solution: Solution,
    /// `pi*` under the tie rule.
    pub policy: Vec<usize>,
}

impl OptimalSolution {
    /// Solves `mdp` (optionally restricted) and extracts `pi*`.
    pub fn solve(mdp: &FiniteMdp, restriction: Restriction<'_>, options: SolveOptions) -> Self {
        let solution = value_iteration(mdp, restriction, options);
        let policy = greedy_policy_with(
            mdp,
            &solution.values,
            restriction.actions,
            TIE_TOLERANCE,
            !options.full_scan,
        );
        Self { solution, policy }
    }

    /// `V*`.
    pub fn values(&self) -> &[f64] {
        &self.solution.values
    }
}
