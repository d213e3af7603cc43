//! Outcome value vectors, dissimilarity and the Theorem 1 bound.
//!
//! # References
//! Sherstov & Stone (AAAI-05), Definition 3 and Theorem 1: learning the
//! primary task with the auxiliary task's optimal action set loses at most
//! `dissimilarity * 2 gamma / (1 - gamma)` of any state's optimal value.

use serde::Serialize;

use crate::mdp::FiniteMdp;
use crate::solve::{OptimalSolution, Restriction, SolveOptions, value_iteration};

/// A task that lacks the class/outcome structure OVVs need.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct StructureError(pub String);

/// Outcome value vectors of the decision states, grouped by class:
/// `result[c]` lists `[V(eta(s, o)) for o in O]` for each decision state `s`
/// of class `c`. Indifferent states (every action equivalent, like the
/// absorbing goal) are left out: every action is optimal there, so they add
/// nothing to the action set and the bound's Lemma 1 holds trivially.
pub(crate) fn outcome_value_vectors(
    mdp: &FiniteMdp,
    values: &[f64],
) -> Result<Vec<Vec<Vec<f64>>>, StructureError> {
    let f = mdp.factored().ok_or_else(|| {
        StructureError(
            "dissimilarity needs classes and outcomes; this MDP has explicit transitions only".into(),
        )
    })?;
    let mut by_class = vec![Vec::new(); f.n_classes()];
    for s in mdp.decision_states() {
        by_class[f.class_of(s)].push(f.outcome_value_vector(s, values));
    }
    Ok(by_class)
}

/// Dissimilarity `max_c max_{u in U_c} min_{u~ in U~_c} ||u - u~||_2`
/// (Definition 3). Classes are matched by name; a primary class that the
/// auxiliary task lacks makes the dissimilarity infinite.
pub fn dissimilarity(
    primary: &FiniteMdp,
    primary_values: &[f64],
    aux: &FiniteMdp,
    aux_values: &[f64],
) -> Result<f64, StructureError> {
    let u = outcome_value_vectors(primary, primary_values)?;
    let u_aux = outcome_value_vectors(aux, aux_values)?;
    let (fp, fa) = (
        primary.factored().expect("checked"),
        aux.factored().expect("checked"),
    );
    if fp.outcome_names() != fa.outcome_names() {
        return Err(StructureError("the two tasks have different outcome sets".into()));
    }
    let mut worst: f64 = 0.0;
    for (c, vectors) in u.iter().enumerate() {
        if vectors.is_empty() {
            continue;
        }
        let name = &fp.class_names()[c];
        let candidates = fa
            .class_names()
            .iter()
            .position(|n| n == name)
            .map_or(&[][..], |ca| &u_aux[ca][..]);
        for v in vectors {
            let nearest = candidates
                .iter()
                .map(|w| distance(v, w))
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(nearest);
        }
    }
    Ok(worst)
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Theorem 1's bound on the loss: `dissimilarity * 2 gamma / (1 - gamma)`.
pub fn theorem1_bound(dissimilarity: f64, gamma: f64) -> f64 {
    dissimilarity * 2.0 * gamma / (1.0 - gamma)
}

/// Both sides of Theorem 1 for a primary and an auxiliary task.
#[derive(Debug, Clone, Serialize)]
pub struct TransferLoss {
    /// Definition 3.
    pub dissimilarity: f64,
    /// `dissimilarity * 2 gamma / (1 - gamma)`.
    pub bound: f64,
    /// Mean over all primary states of `V*(s) - V~(s)`, where `V~` is the
    /// primary solved with only the auxiliary task's optimal actions.
    pub mean_loss: f64,
    /// Max over states of the same.
    pub max_loss: f64,
    /// Size of the auxiliary optimal action set.
    pub transferred_actions: usize,
}

/// Solves both tasks exactly and computes the bound and the true loss.
pub fn transfer_loss(
    primary: &FiniteMdp,
    aux: &FiniteMdp,
    options: SolveOptions,
) -> Result<TransferLoss, StructureError> {
    let p = OptimalSolution::solve(primary, Restriction::default(), options);
    let a = OptimalSolution::solve(aux, Restriction::default(), options);
    let dissimilarity = dissimilarity(primary, p.values(), aux, a.values())?;
    let transferred = crate::action_set::ActionSet::of_policy(aux, &a.policy);
    let (mean_loss, max_loss) = restricted_loss(primary, p.values(), transferred.actions(), options);
    Ok(TransferLoss {
        dissimilarity,
        bound: theorem1_bound(dissimilarity, primary.gamma()),
        mean_loss,
        max_loss,
        transferred_actions: transferred.len(),
    })
}

/// Mean and max over states of `V*(s) - V_restricted(s)`.
pub(crate) fn restricted_loss(
    mdp: &FiniteMdp,
    optimal_values: &[f64],
    actions: &[usize],
    options: SolveOptions,
) -> (f64, f64) {
    let restricted = value_iteration(
        mdp,
        Restriction {
            actions: Some(actions),
            fixed: None,
        },
        options,
    );
    let losses: Vec<f64> = optimal_values
        .iter()
        .zip(&restricted.values)
        .map(|(v, w)| v - w)
        .collect();
    (
        crate::solve::mean(&losses),
        losses.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}
