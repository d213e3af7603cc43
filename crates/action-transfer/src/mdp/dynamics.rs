//! Storage of `P` and `R`: factored through classes and outcomes, or sparse.

use multiversion::multiversion;

use super::PROBABILITY_TOLERANCE;
use crate::error::MdpError;

/// Most outcomes of a domain (an outcome set is a bit mask of 32 bits).
pub(crate) const MAX_OUTCOMES: usize = 32;

/// Transition and reward functions of a task in a domain (Definitions 1-2):
/// `P(s'|s,a) = sum_o t(kappa(s), a, o) [eta(s, o) = s']`,
/// `R(s, a) = r(kappa(s), a)`.
#[derive(Debug, Clone)]
pub struct FactoredDynamics {
    n_actions: usize,
    n_outcomes: usize,
    class_names: Vec<String>,
    outcome_names: Vec<String>,
    /// `t` laid out `[class][action][outcome]`.
    t_by_action: Vec<f64>,
    /// `t` laid out `[class][outcome][action]`, so that a `Q` row is a few
    /// contiguous axpy passes.
    t_by_outcome: Vec<f64>,
    /// `r` laid out `[class][action]`.
    r: Vec<f64>,
    class_of: Vec<u32>,
    /// `eta` laid out `[state][outcome]`.
    successor: Vec<u32>,
}

impl FactoredDynamics {
    /// Validates and stores a domain's `t`, `r` and a task's `kappa`, `eta`.
    ///
    /// `t` is `[class][action][outcome]`, `r` is `[class][action]`, `kappa`
    /// has one class per state and `eta` is `[state][outcome]`.
    pub fn new(
        class_names: Vec<String>,
        outcome_names: Vec<String>,
        n_actions: usize,
        t: Vec<f64>,
        r: Vec<f64>,
        kappa: Vec<usize>,
        eta: Vec<usize>,
    ) -> Result<Self, MdpError> {
        let (n_c, n_o, n_s) = (class_names.len(), outcome_names.len(), kappa.len());
        if n_c == 0 || n_o == 0 {
            return Err(MdpError::Shape("a domain needs classes and outcomes".into()));
        }
        if n_o > MAX_OUTCOMES {
            return Err(MdpError::Limit(format!(
                "{n_o} outcomes; the limit is {MAX_OUTCOMES}"
            )));
        }
        let too_big = || {
            MdpError::Limit(format!(
                "{n_c} classes x {n_actions} actions x {n_o} outcomes is too large"
            ))
        };
        let n_t = n_c
            .checked_mul(n_actions)
            .and_then(|x| x.checked_mul(n_o))
            .ok_or_else(too_big)?;
        let n_r = n_c * n_actions;
        if t.len() != n_t || r.len() != n_r {
            return Err(MdpError::Shape(format!(
                "t must have {n_t} entries and r {n_r}, found {} and {}",
                t.len(),
                r.len()
            )));
        }
        let n_eta = n_s.checked_mul(n_o).ok_or_else(too_big)?;
        if eta.len() != n_eta {
            return Err(MdpError::Shape(format!(
                "eta must have {n_eta} entries (states x outcomes), found {}",
                eta.len()
            )));
        }
        if n_s > u32::MAX as usize {
            return Err(MdpError::Limit(format!(
                "{n_s} states; the limit is {}",
                u32::MAX
            )));
        }
        if let Some((s, &c)) = kappa.iter().enumerate().find(|&(_, &c)| c >= n_c) {
            return Err(MdpError::Shape(format!(
                "state {s} has class {c}, but there are {n_c} classes"
            )));
        }
        if let Some((i, &next)) = eta.iter().enumerate().find(|&(_, &x)| x >= n_s) {
            return Err(MdpError::Shape(format!(
                "state {} outcome {} leads to state {next}, but there are {n_s} states",
                i / n_o,
                i % n_o
            )));
        }
        for c in 0..n_c {
            for a in 0..n_actions {
                let row = &t[(c * n_actions + a) * n_o..][..n_o];
                check_distribution(row, || format!("t(class {}, action {a})", class_names[c]))?;
                let reward = r[c * n_actions + a];
                if !reward.is_finite() {
                    return Err(MdpError::Reward(format!(
                        "reward r(class {}, action {a}) = {reward} is not finite",
                        class_names[c]
                    )));
                }
            }
        }
        let mut t_by_outcome = vec![0.0; t.len()];
        for c in 0..n_c {
            for a in 0..n_actions {
                for o in 0..n_o {
                    t_by_outcome[(c * n_o + o) * n_actions + a] = t[(c * n_actions + a) * n_o + o];
                }
            }
        }
        Ok(Self {
            n_actions,
            n_outcomes: n_o,
            class_names,
            outcome_names,
            t_by_action: t,
            t_by_outcome,
            r,
            class_of: kappa.iter().map(|&c| c as u32).collect(),
            successor: eta.iter().map(|&s| s as u32).collect(),
        })
    }

    /// `|A|`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// `|O|`.
    pub(crate) fn n_outcomes(&self) -> usize {
        self.n_outcomes
    }

    /// `|C|`.
    pub(crate) fn n_classes(&self) -> usize {
        self.class_names.len()
    }

    /// `|S|`.
    pub fn n_states(&self) -> usize {
        self.class_of.len()
    }

    /// Class names, in class-index order.
    pub(crate) fn class_names(&self) -> &[String] {
        &self.class_names
    }

    /// Outcome names, in outcome-index order.
    pub(crate) fn outcome_names(&self) -> &[String] {
        &self.outcome_names
    }

    /// `kappa(s)`.
    pub fn class_of(&self, s: usize) -> usize {
        self.class_of[s] as usize
    }

    /// `eta(s, o)` for every outcome `o`.
    pub fn successors(&self, s: usize) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.successor[s * self.n_outcomes..(s + 1) * self.n_outcomes]
            .iter()
            .map(|&x| x as usize)
    }

    /// `t(c, a, ·)` over outcomes.
    pub fn outcome_probabilities(&self, c: usize, a: usize) -> &[f64] {
        &self.t_by_action[(c * self.n_actions + a) * self.n_outcomes..][..self.n_outcomes]
    }

    /// `r(c, a)`.
    pub fn reward(&self, c: usize, a: usize) -> f64 {
        self.r[c * self.n_actions + a]
    }

    /// `r(c, ·)` over actions.
    pub(crate) fn class_rewards(&self, c: usize) -> &[f64] {
        &self.r[c * self.n_actions..(c + 1) * self.n_actions]
    }

    pub(crate) fn reward_range(&self) -> (f64, f64) {
        min_max(&self.r)
    }

    /// The outcome value vector of `s` under `v` (Sherstov & Stone,
    /// "Action Transfer: A Suboptimality Bound"): `[v(eta(s, o)) for o in O]`.
    pub(crate) fn outcome_value_vector(&self, s: usize, v: &[f64]) -> Vec<f64> {
        self.successors(s).map(|next| v[next]).collect()
    }

    pub(crate) fn q_row(&self, s: usize, v: &[f64], gamma: f64, out: &mut [f64]) {
        let c = self.class_of(s);
        let n_o = self.n_outcomes;
        let mut ovv = [0.0f64; 16];
        let ovv = if n_o <= ovv.len() {
            for (slot, next) in ovv.iter_mut().zip(self.successors(s)) {
                *slot = gamma * v[next];
            }
            &ovv[..n_o]
        } else {
            return self.q_row_slow(s, v, gamma, out);
        };
        q_row_kernel(
            self.class_rewards(c),
            &self.t_by_outcome[c * n_o * self.n_actions..(c + 1) * n_o * self.n_actions],
            ovv,
            out,
        );
    }

    /// Bit `o` is set when outcome `o` leaves `s` where it is.
    pub(crate) fn self_outcomes(&self, s: usize) -> u32 {
        self.successors(s)
            .enumerate()
            .filter(|&(_, next)| next == s)
            .fold(0, |mask, (o, _)| mask | 1 << o)
    }

    /// `max_a scale[a] * (r(c, a) + gamma * sum_{o not in self} t(c, a, o) v(eta(s, o)))`:
    /// the Bellman backup with the self-loop solved exactly when `scale[a]`
    /// is `1 / (1 - gamma * t_self(a))` (see `solve`). One fused pass.
    pub(crate) fn max_backup(&self, s: usize, v: &[f64], gamma: f64, scale: &[f64]) -> f64 {
        let c = self.class_of(s);
        let n_o = self.n_outcomes;
        let mut ovv = [0.0f64; 16];
        if n_o > ovv.len() {
            let mut row = vec![0.0; self.n_actions];
            self.backup_row(s, v, gamma, scale, &mut row);
            return row.into_iter().fold(f64::NEG_INFINITY, f64::max);
        }
        for (slot, next) in ovv.iter_mut().zip(self.successors(s)) {
            *slot = if next == s { 0.0 } else { gamma * v[next] };
        }
        max_q_kernel(
            self.class_rewards(c),
            &self.t_by_outcome[c * n_o * self.n_actions..(c + 1) * n_o * self.n_actions],
            &ovv[..n_o],
            scale,
        )
    }

    /// The row of [`max_backup`](Self::max_backup) before the max.
    pub(crate) fn backup_row(&self, s: usize, v: &[f64], gamma: f64, scale: &[f64], out: &mut [f64]) {
        for (a, q) in out.iter_mut().enumerate() {
            *q = self.backup(s, a, v, gamma, scale[a]);
        }
    }

    /// `scale * (r(c, a) + gamma * sum_{o: eta(s, o) != s} t(c, a, o) v(eta(s, o)))`.
    pub(crate) fn backup(&self, s: usize, a: usize, v: &[f64], gamma: f64, scale: f64) -> f64 {
        let c = self.class_of(s);
        let expected: f64 = self
            .outcome_probabilities(c, a)
            .iter()
            .zip(self.successors(s))
            .filter(|&(_, next)| next != s)
            .map(|(p, next)| p * v[next])
            .sum();
        scale * (self.reward(c, a) + gamma * expected)
    }

    /// `r(c, ·)` and `t(c, ·, ·)` laid out `[outcome][action]`, as the
    /// kernels read them.
    pub(crate) fn class_tables(&self, c: usize) -> (&[f64], &[f64]) {
        let block = self.n_outcomes * self.n_actions;
        (
            self.class_rewards(c),
            &self.t_by_outcome[c * block..(c + 1) * block],
        )
    }

    fn q_row_slow(&self, s: usize, v: &[f64], gamma: f64, out: &mut [f64]) {
        for (a, q) in out.iter_mut().enumerate() {
            *q = self.q_value(s, a, v, gamma);
        }
    }

    pub(crate) fn q_value(&self, s: usize, a: usize, v: &[f64], gamma: f64) -> f64 {
        let c = self.class_of(s);
        let expected: f64 = self
            .outcome_probabilities(c, a)
            .iter()
            .zip(self.successors(s))
            .map(|(p, next)| p * v[next])
            .sum();
        self.reward(c, a) + gamma * expected
    }

    pub(crate) fn transition_row(&self, s: usize, a: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let c = self.class_of(s);
        self.successors(s)
            .zip(self.outcome_probabilities(c, a).iter().copied())
    }

    /// A class is indifferent when all its actions share `t` and `r`.
    pub(crate) fn decision_states(&self) -> Vec<bool> {
        let decision_class: Vec<bool> = (0..self.n_classes())
            .map(|c| {
                let first = self.outcome_probabilities(c, 0);
                (1..self.n_actions).any(|a| {
                    self.reward(c, a) != self.reward(c, 0) || self.outcome_probabilities(c, a) != first
                })
            })
            .collect();
        // Within a decision class, a state whose outcomes all lead to the same
        // successor is indifferent too when rewards agree across actions.
        (0..self.n_states())
            .map(|s| {
                let c = self.class_of(s);
                if !decision_class[c] {
                    return false;
                }
                let mut succ = self.successors(s);
                let first = succ.next();
                let single_successor = succ.all(|x| Some(x) == first);
                let rewards = self.class_rewards(c);
                !(single_successor && rewards.iter().all(|&r| r == rewards[0]))
            })
            .collect()
    }
}

/// `out = r + sum_o ovv[o] * t[o][·]`, where `ovv` is already scaled by gamma.
/// Compiled for AVX2+FMA when the CPU has it, so the inner loop runs four
/// f64 lanes per instruction.
#[multiversion(targets("x86_64+avx2+fma", "x86_64+avx"))]
fn q_row_kernel(r: &[f64], t_by_outcome: &[f64], ovv: &[f64], out: &mut [f64]) {
    let n = r.len();
    out[..n].copy_from_slice(r);
    for (o, &scaled) in ovv.iter().enumerate() {
        let column = &t_by_outcome[o * n..(o + 1) * n];
        for (q, &p) in out[..n].iter_mut().zip(column) {
            *q += scaled * p;
        }
    }
}

/// `Q(s, a)` as [`q_row_kernel`] writes it for action `a`, bit for bit (the
/// same operations in the same order).
#[inline]
pub(crate) fn q_kernel_value(r: &[f64], t_by_outcome: &[f64], ovv: &[f64], a: usize) -> f64 {
    let n = r.len();
    let mut q = r[a];
    for (o, &scaled) in ovv.iter().enumerate() {
        q += scaled * t_by_outcome[o * n + a];
    }
    q
}

/// The backed-up value of action `a` as [`max_q_kernel`] computes it before
/// its max, bit for bit: the unrolled kernel's lanes and its tail add the
/// outcome terms in different orders, and this follows whichever covers `a`.
#[inline(always)]
pub(crate) fn backup_kernel_value(
    r: &[f64],
    t_by_outcome: &[f64],
    ovv: &[f64],
    scale: &[f64],
    a: usize,
) -> f64 {
    let n = r.len();
    if ovv.len() != 5 {
        return scale[a]
            * (r[a]
                + ovv
                    .iter()
                    .enumerate()
                    .map(|(o, &x)| x * t_by_outcome[o * n + a])
                    .sum::<f64>());
    }
    if a < n - n % LANES {
        let mut q = r[a];
        for (o, &x) in ovv.iter().enumerate() {
            q += x * t_by_outcome[o * n + a];
        }
        q * scale[a]
    } else {
        let q = r[a] + (0..5).map(|o| ovv[o] * t_by_outcome[o * n + a]).sum::<f64>();
        q * scale[a]
    }
}

/// `max_a (r[a] + sum_o ovv[o] * t[o][a])` without materialising the row.
fn max_q_kernel(r: &[f64], t_by_outcome: &[f64], ovv: &[f64], scale: &[f64]) -> f64 {
    match ovv.len() {
        // The grid world's five outcomes get a fully unrolled kernel.
        5 => max_q_fixed::<5>(r, t_by_outcome, ovv.try_into().expect("five outcomes"), scale),
        _ => max_q_any(r, t_by_outcome, ovv, scale),
    }
}

const LANES: usize = 8;

/// Eight lanes of running maxima over `N` outcome columns, so the loop
/// vectorises; compiled for AVX-512 and AVX2 when the CPU has them.
#[multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma", "x86_64+avx"))]
fn max_q_fixed<const N: usize>(r: &[f64], t_by_outcome: &[f64], ovv: &[f64; N], scale: &[f64]) -> f64 {
    let n = r.len();
    let scale = &scale[..n];
    let columns: [&[f64]; N] = std::array::from_fn(|o| &t_by_outcome[o * n..(o + 1) * n]);
    let mut best = [f64::NEG_INFINITY; LANES];
    let full = n - n % LANES;
    for start in (0..full).step_by(LANES) {
        let mut q: [f64; LANES] = r[start..start + LANES].try_into().expect("a full chunk");
        for o in 0..N {
            let column: &[f64; LANES] = columns[o][start..start + LANES].try_into().expect("a full chunk");
            for j in 0..LANES {
                q[j] += ovv[o] * column[j];
            }
        }
        let factor: &[f64; LANES] = scale[start..start + LANES].try_into().expect("a full chunk");
        for j in 0..LANES {
            let x = q[j] * factor[j];
            best[j] = if x > best[j] { x } else { best[j] };
        }
    }
    let mut result = best.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for a in full..n {
        let q = r[a] + (0..N).map(|o| ovv[o] * columns[o][a]).sum::<f64>();
        result = result.max(q * scale[a]);
    }
    result
}

fn max_q_any(r: &[f64], t_by_outcome: &[f64], ovv: &[f64], scale: &[f64]) -> f64 {
    let n = r.len();
    (0..n)
        .map(|a| {
            scale[a]
                * (r[a]
                    + ovv
                        .iter()
                        .enumerate()
                        .map(|(o, &x)| x * t_by_outcome[o * n + a])
                        .sum::<f64>())
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Explicit `P(s'|s,a)` rows in CSR layout, indexed by `s * |A| + a`.
#[derive(Debug, Clone)]
pub struct SparseDynamics {
    n_states: usize,
    n_actions: usize,
    row_start: Vec<usize>,
    next: Vec<u32>,
    prob: Vec<f64>,
    rewards: Vec<f64>,
}

impl SparseDynamics {
    /// Validates rows (one per `(s, a)`, state-major) and rewards.
    pub(crate) fn from_rows(
        n_states: usize,
        n_actions: usize,
        rows: &[Vec<(usize, f64)>],
        rewards: Vec<f64>,
    ) -> Result<Self, MdpError> {
        let n_rows = n_states.checked_mul(n_actions).ok_or_else(|| {
            MdpError::Limit(format!("{n_states} states x {n_actions} actions is too large"))
        })?;
        if rows.len() != n_rows || rewards.len() != n_rows {
            return Err(MdpError::Shape(format!(
                "expected {n_rows} transition rows and rewards (states x actions), found {} and {}",
                rows.len(),
                rewards.len()
            )));
        }
        if n_states > u32::MAX as usize {
            return Err(MdpError::Limit(format!(
                "{n_states} states; the limit is {}",
                u32::MAX
            )));
        }
        let mut row_start = Vec::with_capacity(rows.len() + 1);
        let mut next = Vec::new();
        let mut prob = Vec::new();
        row_start.push(0);
        for (i, row) in rows.iter().enumerate() {
            let (s, a) = (i / n_actions, i % n_actions);
            if let Some(&(bad, _)) = row.iter().find(|&&(x, _)| x >= n_states) {
                return Err(MdpError::Shape(format!(
                    "state {s} action {a} leads to state {bad}, but there are {n_states} states"
                )));
            }
            let probs: Vec<f64> = row.iter().map(|&(_, p)| p).collect();
            check_distribution(&probs, || format!("P(·|state {s}, action {a})"))?;
            if !rewards[i].is_finite() {
                return Err(MdpError::Reward(format!(
                    "reward R(state {s}, action {a}) = {} is not finite",
                    rewards[i]
                )));
            }
            for &(x, p) in row {
                next.push(x as u32);
                prob.push(p);
            }
            row_start.push(next.len());
        }
        Ok(Self {
            n_states,
            n_actions,
            row_start,
            next,
            prob,
            rewards,
        })
    }

    /// `|A|`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// `|S|`.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// `R(s, a)`.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        self.rewards[s * self.n_actions + a]
    }

    pub(crate) fn reward_range(&self) -> (f64, f64) {
        min_max(&self.rewards)
    }

    /// The stored successors of `(s, a)` with their probabilities.
    pub fn transition_row(&self, s: usize, a: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let i = s * self.n_actions + a;
        let range = self.row_start[i]..self.row_start[i + 1];
        self.next[range.clone()]
            .iter()
            .map(|&x| x as usize)
            .zip(self.prob[range].iter().copied())
    }

    pub(crate) fn q_value(&self, s: usize, a: usize, v: &[f64], gamma: f64) -> f64 {
        let expected: f64 = self.transition_row(s, a).map(|(x, p)| p * v[x]).sum();
        self.reward(s, a) + gamma * expected
    }

    pub(crate) fn q_row(&self, s: usize, v: &[f64], gamma: f64, out: &mut [f64]) {
        for (a, q) in out.iter_mut().enumerate() {
            *q = self.q_value(s, a, v, gamma);
        }
    }

    /// `P(s|s, a)`.
    pub(crate) fn self_probability(&self, s: usize, a: usize) -> f64 {
        self.transition_row(s, a)
            .filter(|&(x, _)| x == s)
            .map(|(_, p)| p)
            .sum()
    }

    /// `scale * (R(s, a) + gamma * sum_{s' != s} P(s'|s, a) v(s'))`.
    pub(crate) fn backup(&self, s: usize, a: usize, v: &[f64], gamma: f64, scale: f64) -> f64 {
        let expected: f64 = self
            .transition_row(s, a)
            .filter(|&(x, _)| x != s)
            .map(|(x, p)| p * v[x])
            .sum();
        scale * (self.reward(s, a) + gamma * expected)
    }

    pub(crate) fn decision_states(&self) -> Vec<bool> {
        (0..self.n_states)
            .map(|s| {
                let canonical = |a: usize| {
                    let mut row: Vec<(usize, f64)> = self.transition_row(s, a).collect();
                    row.sort_by_key(|&(x, _)| x);
                    row
                };
                let first = canonical(0);
                (1..self.n_actions).any(|a| self.reward(s, a) != self.reward(s, 0) || canonical(a) != first)
            })
            .collect()
    }
}

fn check_distribution(row: &[f64], what: impl Fn() -> String) -> Result<(), MdpError> {
    if row.is_empty() {
        return Err(MdpError::Probability(format!(
            "{} lists no successors (it needs at least one [next, probability] pair)",
            what()
        )));
    }
    if let Some(&p) = row.iter().find(|p| !p.is_finite() || **p < 0.0) {
        return Err(MdpError::Probability(format!("{} has the entry {p}", what())));
    }
    let total: f64 = row.iter().sum();
    if (total - 1.0).abs() > PROBABILITY_TOLERANCE {
        return Err(MdpError::Probability(format!(
            "{} sums to {total}, not 1",
            what()
        )));
    }
    Ok(())
}

fn min_max(xs: &[f64]) -> (f64, f64) {
    xs.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}
