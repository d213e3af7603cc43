//! Exact solution of finite MDPs: value iteration, policy evaluation and
//! greedy policies with a deterministic tie rule.
//!
//! Value iteration is Gauss-Seidel (values updated in place during a sweep)
//! with each state's self-loop solved exactly (see `backup`); both converge
//! in far fewer sweeps than the textbook synchronous form and have the same
//! fixed point and the same optimal actions. It stops when the largest change in a sweep (the
//! residual) drops below the tolerance; the values are then within
//! `tolerance * gamma / (1 - gamma)` of `V*`.

mod backup;
pub mod budget;

use backup::Backup;

use crate::error::{ParamError, check_positive};
use crate::mdp::FiniteMdp;

/// Options of [`value_iteration`] and [`evaluate_policy`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Stop when the residual is below this.
    pub tolerance: f64,
    /// Give up after this many sweeps.
    pub max_sweeps: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_sweeps: 1_000_000,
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
    let backup = Backup::new(mdp);
    let mut scratch = vec![0.0; mdp.n_actions()];
    sweep(values, options, |s, values| {
        let held = restriction.fixed.is_some_and(|f| f[s].is_some());
        (!held).then(|| backup.max(s, values, restriction.actions, &mut scratch))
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
pub fn evaluate_policy_with(
    mdp: &FiniteMdp,
    policy: &[usize],
    fixed: Option<&[Option<f64>]>,
    initial: Option<&[f64]>,
    options: SolveOptions,
) -> Solution {
    let mut values = initial.map_or_else(|| vec![0.0; mdp.n_states()], <[f64]>::to_vec);
    let held = |s: usize| fixed.and_then(|f| f[s]);
    for (s, v) in values.iter_mut().enumerate() {
        if let Some(x) = held(s) {
            *v = x;
        }
    }
    let backup = Backup::new(mdp);
    sweep(values, options, |s, values| {
        held(s).is_none().then(|| backup.action(s, policy[s], values))
    })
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
    let all: Vec<usize>;
    let allowed = match allowed {
        Some(a) => a,
        None => {
            all = (0..mdp.n_actions()).collect();
            &all
        }
    };
    let actions = mdp.actions();
    let mut q = vec![0.0; mdp.n_actions()];
    (0..mdp.n_states())
        .map(|s| {
            mdp.q_row(s, values, &mut q);
            let best = allowed.iter().map(|&a| q[a]).fold(f64::NEG_INFINITY, f64::max);
            // (Without a number among the Q values, the first in tie order.)
            let first = || allowed.iter().min_by_key(|&&a| actions.tie_rank(a));
            *allowed
                .iter()
                .filter(|&&a| q[a] >= best - tie_tolerance)
                .min_by_key(|&&a| actions.tie_rank(a))
                .or_else(first)
                .expect("a non-empty action set")
        })
        .collect()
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
        let policy = greedy_policy(mdp, &solution.values, restriction.actions, TIE_TOLERANCE);
        Self { solution, policy }
    }

    /// `V*`.
    pub fn values(&self) -> &[f64] {
        &self.solution.values
    }
}
