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

use crate::mdp::{Dynamics, FiniteMdp};

/// Precomputed `1 / (1 - gamma P(s|s,a))` factors.
pub(crate) struct Backup<'a> {
    mdp: &'a FiniteMdp,
    /// Factored: one scale row per distinct (class, self-outcome mask),
    /// flattened; sparse: one scale per `(s, a)`.
    scales: Vec<f64>,
    /// Factored: which scale row each state uses.
    row_of_state: Vec<usize>,
}

impl<'a> Backup<'a> {
    pub(crate) fn new(mdp: &'a FiniteMdp) -> Self {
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
                Self {
                    mdp,
                    scales,
                    row_of_state,
                }
            }
            Dynamics::Sparse(sp) => Self {
                mdp,
                scales: (0..n * m)
                    .map(|i| 1.0 / (1.0 - gamma * sp.self_probability(i / m, i % m)))
                    .collect(),
                row_of_state: Vec::new(),
            },
        }
    }

    fn factored_scales(&self, s: usize) -> &[f64] {
        let m = self.mdp.n_actions();
        &self.scales[self.row_of_state[s] * m..][..m]
    }

    /// The backed-up value of `s` over `allowed` actions (all if `None`).
    pub(crate) fn max(&self, s: usize, v: &[f64], allowed: Option<&[usize]>, scratch: &mut [f64]) -> f64 {
        let gamma = self.mdp.gamma();
        match (self.mdp.dynamics(), allowed) {
            (Dynamics::Factored(f), None) => f.max_backup(s, v, gamma, self.factored_scales(s)),
            (Dynamics::Factored(f), Some(allowed)) => {
                f.backup_row(s, v, gamma, self.factored_scales(s), scratch);
                allowed
                    .iter()
                    .map(|&a| scratch[a])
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

    /// The backed-up value of `s` under action `a`.
    pub(crate) fn action(&self, s: usize, a: usize, v: &[f64]) -> f64 {
        let gamma = self.mdp.gamma();
        match self.mdp.dynamics() {
            Dynamics::Factored(f) => f.backup(s, a, v, gamma, self.factored_scales(s)[a]),
            Dynamics::Sparse(sp) => sp.backup(s, a, v, gamma, self.scales[s * self.mdp.n_actions() + a]),
        }
    }
}
