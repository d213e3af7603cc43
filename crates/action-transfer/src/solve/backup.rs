//! The Bellman backup with each state's self-loop solved exactly.
//!
//! For a state `s` and action `a` with self-transition probability
//! `P(s|s,a)`, the fixed point of `V(s) = max_a R + gamma sum P V` also
//! satisfies `V(s) = max_a (R(s,a) + gamma sum_{s' != s} P(s'|s,a) V(s')) /
//! (1 - gamma P(s|s,a))` (Puterman 1994, section 6.3.3, Jacobi value
//! iteration), and the sign of each action's advantage is unchanged, so both
//! have the same optimal actions. The second form converges much faster where
//! actions often leave the agent in place: an absorbing goal is exact after
//! one backup instead of `log(tol) / log(gamma)` sweeps.

use multiversion::multiversion;

use super::shape::{GroupList, Packed, Shape, certified_max};
use crate::mdp::{Dynamics, FactoredDynamics, FiniteMdp, backup_kernel_value};

/// Actions evaluated at once around a guess.
const WINDOW: usize = 4;

/// The backed-up values of the contiguous actions `start..start + 4` with
/// five outcomes, each bit for bit as the kernel computes it
/// ([`backup_kernel_value`]): the unrolled kernel's arithmetic in four
/// lanes, and the kernel's tail order for the actions its tail covers.
#[inline(always)]
fn backup_window5(r: &[f64], t: &[f64], ovv: &[f64; 5], scale: &[f64], start: usize) -> [f64; WINDOW] {
    let n = r.len();
    let mut q: [f64; WINDOW] = r[start..start + WINDOW].try_into().expect("a full window");
    for (o, &x) in ovv.iter().enumerate() {
        let column: &[f64; WINDOW] = t[o * n + start..o * n + start + WINDOW]
            .try_into()
            .expect("a full window");
        for j in 0..WINDOW {
            q[j] += x * column[j];
        }
    }
    let factor: &[f64; WINDOW] = scale[start..start + WINDOW].try_into().expect("a full window");
    let mut out = [0.0; WINDOW];
    for j in 0..WINDOW {
        out[j] = q[j] * factor[j];
    }
    let lanes_end = n - n % 8;
    if start + WINDOW > lanes_end {
        for (j, x) in out.iter_mut().enumerate().skip(lanes_end.saturating_sub(start)) {
            *x = backup_kernel_value(r, t, ovv, scale, start + j);
        }
    }
    out
}

/// The search of every group of a [`Packed`] shape for a state of class
/// `c` (five outcomes): four actions around the guess at once, certified at
/// both ends (see `shape`), widened one action at a time where a near tie
/// needs it.
#[multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma", "x86_64+avx"))]
fn searched_max5(
    packed: &Packed,
    c: usize,
    (r, t): (&[f64], &[f64]),
    ovv: &[f64; 5],
    w: &[f64; 5],
    scales: &[f64],
    e: f64,
) -> f64 {
    let margin = 2.0 * e;
    let mut best = f64::NEG_INFINITY;
    for (g, &(first, n)) in packed.groups.iter().enumerate() {
        let (base, coef) = &packed.guess[c][g];
        let mut x = *base;
        for o in 0..5 {
            x += coef[o] * w[o];
        }
        // The window [floor(x) - 1, floor(x) + 2] within the group (a
        // saturating cast: NaN and negatives give 0).
        let from = ((x.floor() - 1.0) as usize).min(n - WINDOW);
        let y = backup_window5(r, t, ovv, scales, first + from);
        let m = y[0].max(y[1]).max(y[2].max(y[3]));
        let left = from == 0 || m - y[0] > margin;
        let right = from + WINDOW == n || m - y[WINDOW - 1] > margin;
        let m = if left && right {
            m
        } else {
            certified_max(n, from + 1, e, |i| {
                backup_kernel_value(r, t, ovv, scales, first + i)
            })
            .0
        };
        best = best.max(m);
    }
    best
}

/// Precomputed `1 / (1 - gamma P(s|s,a))` factors, and the parameter
/// structure of the backup where the MDP has one (see `shape`).
#[derive(Debug, Clone)]
pub(crate) struct Backup<'a> {
    mdp: &'a FiniteMdp,
    /// Factored: one scale row per distinct (class, self-outcome mask),
    /// flattened; sparse: one scale per `(s, a)`.
    scales: Vec<f64>,
    /// Factored: which scale row each state uses.
    row_of_state: Vec<usize>,
    /// Factored: the largest scale of each row.
    row_max: Vec<f64>,
    /// The search over each group's parameter, if the backup has that
    /// shape and the search is enabled.
    fast: Option<Fast>,
}

/// What the parameter search needs: the shape and the groups of the allowed
/// actions.
#[derive(Debug, Clone)]
struct Fast {
    shape: Shape,
    /// `None`: all actions (the full groups); else the allowed actions'
    /// groups, with their group index.
    restricted: Option<Vec<(usize, GroupList)>>,
}

impl<'a> Backup<'a> {
    /// The backup of `mdp` over `allowed` actions (all if `None`), with the
    /// parameter search when `search` is on and the MDP has the shape.
    pub(crate) fn new(mdp: &'a FiniteMdp, allowed: Option<&[usize]>, search: bool) -> Self {
        let mut backup = Self::scales(mdp);
        if search && let Dynamics::Factored(f) = mdp.dynamics() {
            backup.fast = Shape::detect(f, mdp.actions()).map(|shape| Fast {
                restricted: allowed.map(|a| shape.restrict(a)),
                shape,
            });
        }
        backup
    }

    fn scales(mdp: &'a FiniteMdp) -> Self {
        let (n, m, gamma) = (mdp.n_states(), mdp.n_actions(), mdp.gamma());
        match mdp.dynamics() {
            Dynamics::Factored(f) => {
                // Distinct (class, self-outcome mask) pairs, found by a map so
                // that setup stays linear in the states.
                let mut keys: std::collections::HashMap<(usize, u32), usize> =
                    std::collections::HashMap::new();
                let mut scales = Vec::new();
                let row_of_state = (0..n)
                    .map(|s| {
                        let key = (f.class_of(s), f.self_outcomes(s));
                        let next = keys.len();
                        *keys.entry(key).or_insert_with(|| {
                            let (c, mask) = key;
                            scales.extend((0..m).map(|a| {
                                let stay: f64 = f
                                    .outcome_probabilities(c, a)
                                    .iter()
                                    .enumerate()
                                    .filter(|&(o, _)| mask & (1 << o) != 0)
                                    .map(|(_, p)| p)
                                    .sum();
                                1.0 / (1.0 - gamma * stay)
                            }));
                            next
                        })
                    })
                    .collect();
                let row_max = scales
                    .chunks(m)
                    .map(|row| row.iter().fold(1.0f64, |x, &y| x.max(y)))
                    .collect();
                Self {
                    mdp,
                    scales,
                    row_of_state,
                    row_max,
                    fast: None,
                }
            }
            Dynamics::Sparse(sp) => Self {
                mdp,
                scales: (0..n * m)
                    .map(|i| 1.0 / (1.0 - gamma * sp.self_probability(i / m, i % m)))
                    .collect(),
                row_of_state: Vec::new(),
                row_max: Vec::new(),
                fast: None,
            },
        }
    }

    fn factored_scales(&self, s: usize) -> &[f64] {
        let m = self.mdp.n_actions();
        &self.scales[self.row_of_state[s] * m..][..m]
    }

    /// The backed-up value of `s` over `allowed` actions (all if `None`;
    /// the same set as given to [`new`](Self::new)).
    pub(crate) fn max(&self, s: usize, v: &[f64], allowed: Option<&[usize]>) -> f64 {
        let gamma = self.mdp.gamma();
        match (self.mdp.dynamics(), allowed) {
            (Dynamics::Factored(f), _)
                if self
                    .fast
                    .as_ref()
                    .is_some_and(|x| x.shape.has_class(f.class_of(s))) =>
            {
                self.searched_max(f, s, v)
            }
            (Dynamics::Factored(f), None) => f.max_backup(s, v, gamma, self.factored_scales(s)),
            (Dynamics::Factored(f), Some(allowed)) => {
                let scales = self.factored_scales(s);
                allowed
                    .iter()
                    .map(|&a| f.backup(s, a, v, gamma, scales[a]))
                    .fold(f64::NEG_INFINITY, f64::max)
            }
            (Dynamics::Sparse(_), None) => (0..self.mdp.n_actions())
                .map(|a| self.action(s, a, v))
                .fold(f64::NEG_INFINITY, f64::max),
            (Dynamics::Sparse(_), Some(allowed)) => allowed
                .iter()
                .map(|&a| self.action(s, a, v))
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// [`max`](Self::max) by the search over each group's parameter: the
    /// same value, from a few actions per group.
    fn searched_max(&self, f: &FactoredDynamics, s: usize, v: &[f64]) -> f64 {
        let fast = self.fast.as_ref().expect("checked by the caller");
        let shape = &fast.shape;
        let gamma = self.mdp.gamma();
        let c = f.class_of(s);
        let n_o = f.n_outcomes();
        let scales = self.factored_scales(s);
        let scale_max = self.row_max[self.row_of_state[s]];
        // Outcome values times gamma: `w` with the self-loops (the guess),
        // `ovv` without (the backup, as the kernel builds it).
        let (mut w, mut ovv) = ([0.0f64; 16], [0.0f64; 16]);
        let mut magnitude = 0.0;
        for (o, next) in f.successors(s).enumerate() {
            let x = gamma * v[next];
            w[o] = x;
            ovv[o] = if next == s { 0.0 } else { x };
            magnitude += ovv[o].abs();
        }
        let (w, ovv) = (&w[..n_o], &ovv[..n_o]);
        let e = shape.error_bound(c, magnitude, scale_max);
        let mut best = f64::NEG_INFINITY;
        match (&fast.restricted, shape.packed()) {
            (None, Some(packed)) => {
                let (r, t) = f.class_tables(c);
                let ovv: &[f64; 5] = ovv.try_into().expect("five outcomes");
                let w: &[f64; 5] = w.try_into().expect("five outcomes");
                best = searched_max5(packed, c, (r, t), ovv, w, scales, e);
            }
            (None, None) => {
                let (r, t) = f.class_tables(c);
                for (g, list) in shape.groups().iter().enumerate() {
                    let start = shape.start(c, g, list, w);
                    let (m, _, _) = certified_max(list.len(), start, e, |i| {
                        backup_kernel_value(r, t, ovv, scales, list.actions[i])
                    });
                    best = best.max(m);
                }
            }
            (Some(lists), _) => {
                for (g, list) in lists {
                    let start = shape.start(c, *g, list, w);
                    let (m, _, _) = certified_max(list.actions.len(), start, e, |i| {
                        let a = list.actions[i];
                        f.backup(s, a, v, gamma, scales[a])
                    });
                    best = best.max(m);
                }
            }
        }
        best
    }

    /// The backup of the deterministic `policy`, laid out for sweeping.
    pub(crate) fn of_policy(&self, policy: &[usize]) -> PolicyBackup {
        let mut rows = Vec::with_capacity(policy.len());
        let mut terms = Vec::new();
        for (s, &a) in policy.iter().enumerate() {
            let (scale, reward) = match self.mdp.dynamics() {
                Dynamics::Factored(f) => {
                    let c = f.class_of(s);
                    let outcomes = f.outcome_probabilities(c, a).iter().zip(f.successors(s));
                    terms.extend(
                        outcomes
                            .filter(|&(_, next)| next != s)
                            .map(|(&p, next)| (p, next)),
                    );
                    (self.factored_scales(s)[a], f.reward(c, a))
                }
                Dynamics::Sparse(sp) => {
                    terms.extend(
                        sp.transition_row(s, a)
                            .filter(|&(x, _)| x != s)
                            .map(|(x, p)| (p, x)),
                    );
                    (self.scales[s * self.mdp.n_actions() + a], sp.reward(s, a))
                }
            };
            rows.push(PolicyRow {
                scale,
                reward,
                end: terms.len(),
            });
        }
        PolicyBackup {
            gamma: self.mdp.gamma(),
            rows,
            terms,
        }
    }

    /// The backed-up value of `s` under action `a`.
    pub(crate) fn action(&self, s: usize, a: usize, v: &[f64]) -> f64 {
        let gamma = self.mdp.gamma();
        match self.mdp.dynamics() {
            Dynamics::Factored(f) => f.backup(s, a, v, gamma, self.factored_scales(s)[a]),
            Dynamics::Sparse(sp) => sp.backup(s, a, v, gamma, self.scales[s * self.mdp.n_actions() + a]),
        }
    }
}

/// The backup of one deterministic policy: each state's action's scale and
/// reward, and its outcomes other than the self-loop as (probability,
/// successor) in the dynamics' order, so that [`value`](Self::value) is
/// [`Backup::action`] of the policy's action, bit for bit, without looking
/// up the class, the outcome table and the scale row in every sweep.
#[derive(Debug, Clone)]
pub(crate) struct PolicyBackup {
    gamma: f64,
    rows: Vec<PolicyRow>,
    terms: Vec<(f64, usize)>,
}

/// A state's entry in a [`PolicyBackup`]: its terms end at `end` and start
/// where the previous state's end.
#[derive(Debug, Clone, Copy)]
struct PolicyRow {
    scale: f64,
    reward: f64,
    end: usize,
}

impl PolicyBackup {
    /// The backed-up value of `s` under the policy's action.
    #[inline]
    pub(crate) fn value(&self, s: usize, v: &[f64]) -> f64 {
        let start = if s == 0 { 0 } else { self.rows[s - 1].end };
        let row = self.rows[s];
        let expected: f64 = self.terms[start..row.end]
            .iter()
            .map(|&(p, next)| p * v[next])
            .sum();
        row.scale * (row.reward + self.gamma * expected)
    }
}
