//! The shape of the backup in an action's parameter, and the search it
//! allows.
//!
//! In a factored MDP whose actions come in groups with a real parameter
//! `p` (the grid world's directions and their `p`), a class may have
//! outcome probabilities `t(c, a, o)` that are affine in `p` within each
//! group and a reward `r(c, a)` that is concave in `p`. Then for any values
//! `v`, the one-step value `Q(s, g, p) = r(p) + gamma sum_o t_o(p) v(eta(s, o))`
//! is concave in `p`, and the backup with the self-loop solved exactly,
//! `N(p) / D(p)` with `N` concave and `D = 1 - gamma t_self(p)` affine and
//! positive, is quasi-concave (its upper level sets `{N - y D >= 0}` are
//! intervals). Either way, along a group's actions in order of `p` the value
//! rises to a peak and then falls.
//!
//! That makes the largest value of a group findable from a few actions:
//! if, within an evaluated window `[l, u]` of positions, the largest computed
//! value exceeds the one at `l` by more than twice the error bound `e` of a
//! computed value, the true value at `l` is below the true value somewhere
//! to its right, so by quasi-concavity every true value left of `l` is at
//! most the one at `l`, and every computed value there is below the window's
//! maximum. The same holds on the right. The search starts at a guess (the
//! vertex of the fitted quadratic `Q`), widens the window until both ends are
//! certified (or the window is the whole group) and returns the maximum the
//! full scan would: the same operations on the same numbers, and every value
//! outside the window strictly below it.
//!
//! The error bound is deliberately generous (a few hundred rounding errors
//! of the terms' magnitude, plus the measured distance of the stored `t` from
//! exact lines); a near tie inside that bound only widens the window.

use crate::mdp::{ActionSpace, FactoredDynamics};

/// Largest distance of a stored `t(c, a, o)` from its group's line in `p`
/// for the fast search to be used (the search's error bound includes the
/// actual distance; this only refuses tables that are not lines at all).
const MAX_LINE_DEVIATION: f64 = 1e-12;

/// One group's actions in order of `p`.
#[derive(Debug, Clone)]
pub(crate) struct GroupList {
    /// Global action indices, ascending `p`.
    pub(crate) actions: Vec<usize>,
    /// Their parameters.
    params: Vec<f64>,
    /// For a guess: the list position to start from, through a uniform
    /// grid over the group's full range (`None` if the full group is not
    /// evenly spaced: then a binary search on `p`).
    grid: Option<Grid>,
    /// `Some(first)` when the actions are `first, first + 1, ...`.
    pub(crate) contiguous: Option<usize>,
}

#[derive(Debug, Clone)]
struct Grid {
    /// Per position of the full group, the nearest position in this list.
    nearest: Vec<u32>,
}

impl GroupList {
    /// The list position to start a search from for a guess `x`: a
    /// fractional position in the full group when it is evenly spaced, else
    /// a value of `p`.
    #[inline(always)]
    fn start(&self, x: f64) -> usize {
        match &self.grid {
            Some(g) => {
                // (A saturating cast: NaN and negatives give 0.)
                let i = ((x + 0.5) as usize).min(g.nearest.len() - 1);
                g.nearest[i] as usize
            }
            None if x.is_nan() => self.actions.len() / 2,
            None => self
                .params
                .partition_point(|&q| q < x)
                .min(self.actions.len() - 1),
        }
    }

    /// Number of actions.
    #[inline]
    pub(crate) fn len(&self) -> usize {
        self.actions.len()
    }
}

/// Per class and group, the starting guess: the vertex of the fitted
/// quadratic `Q(p) = r0 + r1 p + r2 p^2 + sum_o (alpha_o + slope_o p) w_o`,
/// `p* = -(r1 + sum_o slope_o w_o) / (2 r2)`, as `base + sum_o coef_o w_o`
/// in units of the full group's positions (or of `p` if it is not evenly
/// spaced).
#[derive(Debug, Clone)]
struct GroupFit {
    base: f64,
    coef: [f64; 16],
}

/// The parameter structure of a factored MDP's backup, where it has one.
#[derive(Debug, Clone)]
pub(crate) struct Shape {
    /// Per group, its actions in order of `p` (the full group).
    groups: Vec<GroupList>,
    /// Per class: `Some` (one fit per group) when every group's `t` is
    /// affine and `r` concave in `p` and the class's actions are not all
    /// alike.
    classes: Vec<Option<Vec<GroupFit>>>,
    /// Per class, `max_a |r(c, a)|`.
    reward_bound: Vec<f64>,
    /// The largest distance of a stored `t` from its line.
    deviation: f64,
    n_outcomes: usize,
    /// The same for the common case, packed for the fast kernel.
    packed: Option<Packed>,
}

/// A shape whose groups are all contiguous, evenly spaced and at least
/// four actions long, with five outcomes (the grid world): each group as
/// `(first action, length)`, and per class and group the guess
/// `base + sum_o coef_o w_o` in positions.
#[derive(Debug, Clone)]
pub(crate) struct Packed {
    pub(crate) groups: Vec<(usize, usize)>,
    pub(crate) guess: Vec<Vec<(f64, [f64; 5])>>,
}

/// Relative rounding allowance of a computed value: 64 rounding errors.
const ROUNDING: f64 = 64.0 * f64::EPSILON;

impl Shape {
    /// The structure of `f` over `actions`, or `None` if no class of it has
    /// the shape (or the action set does not come in parameterised groups).
    pub(crate) fn detect(f: &FactoredDynamics, actions: &ActionSpace) -> Option<Self> {
        let n_o = f.n_outcomes();
        if n_o > 16 {
            return None;
        }
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); actions.groups().len()];
        for (a, action) in actions.iter().enumerate() {
            action.param.filter(|p| p.is_finite())?;
            members[action.group].push(a);
        }
        let mut groups = Vec::with_capacity(members.len());
        for list in members {
            if list.is_empty() {
                continue;
            }
            let mut list = list;
            list.sort_by(|&a, &b| param(actions, a).total_cmp(&param(actions, b)));
            let params: Vec<f64> = list.iter().map(|&a| param(actions, a)).collect();
            if params.windows(2).any(|w| w[0] >= w[1]) {
                return None;
            }
            groups.push(GroupList::new(list, params));
        }
        let mut deviation = 0.0f64;
        let classes: Vec<Option<Vec<GroupFit>>> = (0..f.n_classes())
            .map(|c| {
                let alike = (1..actions.len()).all(|a| {
                    f.reward(c, a) == f.reward(c, 0)
                        && f.outcome_probabilities(c, a) == f.outcome_probabilities(c, 0)
                });
                if alike {
                    return None;
                }
                let fits = groups
                    .iter()
                    .map(|g| fit_group(f, c, g, &mut deviation))
                    .collect::<Option<Vec<_>>>()?;
                Some(fits)
            })
            .collect();
        if classes.iter().all(Option::is_none) {
            return None;
        }
        let reward_bound = (0..f.n_classes())
            .map(|c| f.class_rewards(c).iter().fold(0.0f64, |m, r| m.max(r.abs())))
            .collect();
        let packable = n_o == 5
            && groups
                .iter()
                .all(|g| g.contiguous.is_some() && g.grid.is_some() && g.len() >= 4);
        let packed = packable.then(|| Packed {
            groups: groups.iter().map(|g| (g.actions[0], g.len())).collect(),
            guess: classes
                .iter()
                .map(|fits| match fits {
                    Some(fits) => fits
                        .iter()
                        .map(|f| (f.base, f.coef[..5].try_into().expect("five outcomes")))
                        .collect(),
                    None => Vec::new(),
                })
                .collect(),
        });
        Some(Self {
            groups,
            classes,
            reward_bound,
            deviation,
            n_outcomes: n_o,
            packed,
        })
    }

    /// The packed form, if the shape has it.
    #[inline]
    pub(crate) fn packed(&self) -> Option<&Packed> {
        self.packed.as_ref()
    }

    /// Whether states of class `c` can use the search.
    #[inline]
    pub(crate) fn has_class(&self, c: usize) -> bool {
        self.classes[c].is_some()
    }

    /// The full groups.
    pub(crate) fn groups(&self) -> &[GroupList] {
        &self.groups
    }

    /// The groups restricted to the sorted `allowed` actions (empty groups
    /// dropped).
    pub(crate) fn restrict(&self, allowed: &[usize]) -> Vec<(usize, GroupList)> {
        let mut keep = vec![false; self.groups.iter().map(|g| g.actions.len()).sum::<usize>().max(1)];
        let n_actions = keep.len();
        for &a in allowed {
            if a < n_actions {
                keep[a] = true;
            }
        }
        self.groups
            .iter()
            .enumerate()
            .filter_map(|(g, full)| {
                let positions: Vec<usize> = (0..full.actions.len())
                    .filter(|&i| keep[full.actions[i]])
                    .collect();
                (!positions.is_empty()).then(|| (g, full.sublist(&positions)))
            })
            .collect()
    }

    /// The bound on the error of a value computed as `scale * (r + sum of
    /// terms)` (or `r + sum`, `scale_max = 1`), whose terms have magnitudes
    /// summing to `magnitude` besides the reward, at most `scale_max` times
    /// its model value's scale.
    #[inline]
    pub(crate) fn error_bound(&self, c: usize, magnitude: f64, scale_max: f64) -> f64 {
        let m = self.reward_bound[c] + magnitude;
        2.0 * m * scale_max * (1.0 + scale_max) * (ROUNDING + self.n_outcomes as f64 * self.deviation)
    }

    /// The starting position in `list` (group `g`) for a state of class
    /// `c` whose outcome values, times gamma and self-loops included, are
    /// `w`: the vertex of the fitted quadratic `Q`.
    #[inline(always)]
    pub(crate) fn start(&self, c: usize, g: usize, list: &GroupList, w: &[f64]) -> usize {
        let fit = &self.classes[c].as_ref().expect("a class with the shape")[g];
        let mut x = fit.base;
        for (b, y) in fit.coef.iter().zip(w) {
            x += b * y;
        }
        list.start(x)
    }
}

fn param(actions: &ActionSpace, a: usize) -> f64 {
    actions
        .get(a)
        .param
        .expect("checked: every action has a parameter")
}

impl GroupList {
    fn new(actions: Vec<usize>, params: Vec<f64>) -> Self {
        let n = params.len();
        let grid = match n {
            1 => Some(Grid { nearest: vec![0] }),
            _ => {
                let step = (params[n - 1] - params[0]) / (n - 1) as f64;
                let even = params
                    .iter()
                    .enumerate()
                    .all(|(i, &p)| (p - (params[0] + i as f64 * step)).abs() <= 1e-9 * step);
                even.then(|| Grid {
                    nearest: (0..n as u32).collect(),
                })
            }
        };
        let contiguous = actions_are_contiguous(&actions).then(|| actions[0]);
        Self {
            actions,
            params,
            grid,
            contiguous,
        }
    }

    /// `(p0, step)` of an evenly spaced group (`step` 1 for one action).
    fn spacing(&self) -> Option<(f64, f64)> {
        let n = self.params.len();
        self.grid.as_ref().map(|_| {
            let step = if n > 1 {
                (self.params[n - 1] - self.params[0]) / (n - 1) as f64
            } else {
                1.0
            };
            (self.params[0], step)
        })
    }

    /// The list of `positions` of this (full) group.
    fn sublist(&self, positions: &[usize]) -> Self {
        let actions: Vec<usize> = positions.iter().map(|&i| self.actions[i]).collect();
        let params: Vec<f64> = positions.iter().map(|&i| self.params[i]).collect();
        let grid = self.grid.as_ref().map(|_| Grid {
            nearest: (0..self.actions.len())
                .map(|i| {
                    let k = positions.partition_point(|&j| j < i);
                    // The nearer of the positions around `i`.
                    let nearest =
                        if k == positions.len() || (k > 0 && i - positions[k - 1] <= positions[k] - i) {
                            k - 1
                        } else {
                            k
                        };
                    nearest as u32
                })
                .collect(),
        });
        let contiguous = (actions_are_contiguous(&actions)).then(|| actions[0]);
        Self {
            actions,
            params,
            grid,
            contiguous,
        }
    }
}

fn actions_are_contiguous(actions: &[usize]) -> bool {
    actions.windows(2).all(|w| w[1] == w[0] + 1)
}

/// The fit of class `c` over `group`: `t` lines and `r` concave, or `None`.
fn fit_group(f: &FactoredDynamics, c: usize, group: &GroupList, deviation: &mut f64) -> Option<GroupFit> {
    let n = group.actions.len();
    let n_o = f.n_outcomes();
    let (first, last) = (group.actions[0], group.actions[n - 1]);
    let (p0, p1) = (group.params[0], group.params[n - 1]);
    let mut slopes = vec![0.0; n_o];
    if n >= 2 {
        for (o, slope) in slopes.iter_mut().enumerate() {
            let (t0, t1) = (
                f.outcome_probabilities(c, first)[o],
                f.outcome_probabilities(c, last)[o],
            );
            *slope = (t1 - t0) / (p1 - p0);
            for (&a, &p) in group.actions.iter().zip(&group.params) {
                let line = t0 + (p - p0) * *slope;
                let d = (f.outcome_probabilities(c, a)[o] - line).abs();
                if d.is_nan() || d > MAX_LINE_DEVIATION {
                    return None;
                }
                *deviation = deviation.max(d);
            }
        }
    }
    // Concave r: slopes between neighbours never increase.
    let r = |i: usize| f.reward(c, group.actions[i]);
    let p = |i: usize| group.params[i];
    for i in 1..n.saturating_sub(1) {
        let left = (r(i) - r(i - 1)) * (p(i + 1) - p(i));
        let right = (r(i + 1) - r(i)) * (p(i) - p(i - 1));
        if right > left {
            return None;
        }
    }
    // The quadratic through the first, middle and last points (for the guess).
    let (r1, r2) = if n >= 3 {
        let (a, b, d) = (0, n / 2, n - 1);
        let (x0, x1, x2) = (p(a), p(b), p(d));
        let (y0, y1, y2) = (r(a), r(b), r(d));
        let s01 = (y1 - y0) / (x1 - x0);
        let s12 = (y2 - y1) / (x2 - x1);
        let r2 = (s12 - s01) / (x2 - x0);
        (s01 - r2 * (x0 + x1), r2)
    } else {
        (0.0, 0.0)
    };
    // p* = -(r1 + sum slope_o w_o) / (2 r2), then in grid positions.
    let (p0, step) = group.spacing().unwrap_or((0.0, 1.0));
    let scale = -1.0 / (2.0 * r2 * step);
    let mut coef = [0.0; 16];
    for (c, slope) in coef.iter_mut().zip(&slopes) {
        *c = slope * scale;
    }
    let base = r1 * scale - p0 / step;
    // A flat or convex fit gives no vertex: start in the middle.
    let fit = if r2 < 0.0 && base.is_finite() && coef.iter().all(|c| c.is_finite()) {
        GroupFit { base, coef }
    } else {
        let middle = n / 2;
        GroupFit {
            base: if group.grid.is_some() {
                middle as f64
            } else {
                group.params[middle]
            },
            coef: [0.0; 16],
        }
    };
    Some(fit)
}

/// The largest of `eval(i)` over positions `0..n`, exactly as a full scan
/// folding with `f64::max` finds it, when `eval` computes a quasi-concave
/// function of the position to within `e`: evaluated from `start` outwards
/// until both ends of the window are certified (see the module's text).
/// Returns the maximum and the window `[l, u]`.
#[inline(always)]
pub(crate) fn certified_max(
    n: usize,
    start: usize,
    e: f64,
    mut eval: impl FnMut(usize) -> f64,
) -> (f64, usize, usize) {
    let (mut l, mut u) = (start, start);
    let x = eval(start);
    let (mut xl, mut xu, mut m) = (x, x, x);
    let margin = 2.0 * e;
    loop {
        let left_ok = l == 0 || m - xl > margin;
        let right_ok = u + 1 == n || m - xu > margin;
        if left_ok && right_ok {
            return (m, l, u);
        }
        if !left_ok {
            l -= 1;
            xl = eval(l);
            m = m.max(xl);
        }
        if !right_ok {
            u += 1;
            xu = eval(u);
            m = m.max(xu);
        }
    }
}

/// Widens a certified window `[l, u]` with maximum `m` until every value
/// outside it is certainly below `threshold`: each end is at position 0 (or
/// `n - 1`) or its value is more than `2e` below both `m` and the
/// threshold.
#[inline]
pub(crate) fn widen_below(
    n: usize,
    (m, mut l, mut u): (f64, usize, usize),
    e: f64,
    threshold: f64,
    mut eval: impl FnMut(usize) -> f64,
) -> (usize, usize) {
    let margin = 2.0 * e;
    let below = |x: f64| m - x > margin && x + margin < threshold;
    while l > 0 && !below(eval(l)) {
        l -= 1;
    }
    while u + 1 < n && !below(eval(u)) {
        u += 1;
    }
    (l, u)
}
