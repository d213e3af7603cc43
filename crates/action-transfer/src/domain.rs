//! The related-task formalism (Sherstov & Stone, Definitions 1 and 2).
//!
//! A [`Domain`] `<A, C, O, t, r>` holds what all related tasks share; a
//! [`TaskStructure`] `<S, kappa, eta>` holds what is specific to one of them. Together
//! they compile into an ordinary [`FiniteMdp`]:
//! `P(s'|s,a) = sum_o t(kappa(s), a, o) [eta(s, o) = s']` and
//! `R(s, a) = r(kappa(s), a)`.

use crate::error::MdpError;
use crate::mdp::{ActionSpace, Dynamics, FactoredDynamics, FiniteMdp};

/// A domain `<A, C, O, t, r>` with its discount factor.
#[derive(Debug, Clone)]
pub struct Domain {
    /// The action set `A`.
    pub actions: ActionSpace,
    /// Names of the state classes `C`.
    pub classes: Vec<String>,
    /// Names of the outcomes `O` (nature's deterministic choices).
    pub outcomes: Vec<String>,
    /// `t(c, a, o)`, laid out `[class][action][outcome]`.
    pub transition: Vec<f64>,
    /// `r(c, a)`, laid out `[class][action]`.
    pub reward: Vec<f64>,
    /// The discount factor `gamma`.
    pub gamma: f64,
}

/// A task's structure `<S, kappa, eta>` within a domain (the paper's
/// Definition 2 calls it a task; here the name is kept for the learning
/// problem, [`crate::learn::Task`]); states are `0..kappa.len()`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskStructure {
    /// `kappa(s)`: the class index of each state.
    pub kappa: Vec<usize>,
    /// `eta(s, o)`, laid out `[state][outcome]`.
    pub eta: Vec<usize>,
}

impl Domain {
    /// Compiles `task` into a finite MDP that keeps the class structure.
    ///
    /// # Examples
    /// ```
    /// use action_transfer::domain::{Domain, TaskStructure};
    /// use action_transfer::mdp::ActionSpace;
    ///
    /// // One class, two outcomes ("stay", "move"), two actions.
    /// let domain = Domain {
    ///     actions: ActionSpace::plain(vec!["slow".into(), "fast".into()]),
    ///     classes: vec!["plain".into()],
    ///     outcomes: vec!["stay".into(), "move".into()],
    ///     transition: vec![0.9, 0.1, 0.2, 0.8],
    ///     reward: vec![0.0, -0.1],
    ///     gamma: 0.9,
    /// };
    /// let task = TaskStructure { kappa: vec![0, 0], eta: vec![0, 1, 1, 0] };
    /// let mdp = domain.compile(&task).unwrap();
    /// assert_eq!(mdp.transition_row(0, 1), vec![(0, 0.2), (1, 0.8)]);
    /// ```
    pub fn compile(&self, task: &TaskStructure) -> Result<FiniteMdp, MdpError> {
        let dynamics = FactoredDynamics::new(
            self.classes.clone(),
            self.outcomes.clone(),
            self.actions.len(),
            self.transition.clone(),
            self.reward.clone(),
            task.kappa.clone(),
            task.eta.clone(),
        )?;
        FiniteMdp::new(self.actions.clone(), self.gamma, Dynamics::Factored(dynamics))
    }
}
