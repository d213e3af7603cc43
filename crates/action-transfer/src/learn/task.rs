//! A task ready to learn: an environment with the value representation it
//! is learned with, the way its greedy policies are scored, and the
//! observations over which relevance is counted.
//!
//! This is what makes the pipeline environment-generic: learning curves,
//! regular transfer, RTP and the Figure 8 experiment are written once over
//! [`Task`], and a new domain costs one implementation of it.

use super::evaluate::{Evaluator, PolicyEvaluator};
use super::qlearning::{QLearner, QLearning};
use super::values::{ActionValues, QTable, Readmit};
use crate::action_set::ActionSet;
use crate::env::{Environment, FiniteEnv};
use crate::error::{ParamError, RunError, Valid};
use crate::mdp::{ActionSpace, FiniteMdp};

/// A task to learn (see the module docs).
pub trait Task: Sync {
    /// What the agent observes.
    type Observation: Clone;
    /// The environment a run steps (one fresh copy per run).
    type Env: Environment<Observation = Self::Observation> + Clone;
    /// How `Q` is represented.
    type Q: ActionValues<Observation = Self::Observation, Cursor: Clone>;
    /// How greedy policies are scored, of the task's own tables and of
    /// re-admitting ones.
    type Evaluator<'a>: Evaluator<Self::Q> + Evaluator<Readmit<Self::Q>>
    where
        Self: 'a;

    /// A fresh environment for one run.
    fn env(&self) -> Self::Env;

    /// The shared action set `A`.
    fn action_space(&self) -> &ActionSpace;

    /// The discount factor.
    fn discount(&self) -> f64;

    /// `Q = params.initial_q` over `set`, with `params`' codings.
    fn table(&self, set: &ActionSet, params: &QLearning) -> Self::Q;

    /// The scorer of greedy policies.
    fn evaluator(&self) -> Result<Self::Evaluator<'_>, RunError>;

    /// The observations over which relevance is counted (docs/method.md,
    /// "Relevance"): a task's states, or a discretization of its space.
    fn relevance_points(&self) -> Vec<Self::Observation>;

    /// Whether episodes can end in a terminal state (a goal, a failure).
    /// A finite MDP cannot (its goal is absorbing, episodes run to their
    /// step limit), so a run in which no episode terminated says nothing
    /// there; elsewhere it may mean the goal was never reached.
    fn terminates(&self) -> bool {
        true
    }

    /// A learner over `set` with validated `params`.
    fn learner(&self, set: &ActionSet, params: &Valid<QLearning>) -> Result<QLearner<Self::Q>, ParamError> {
        if set
            .actions()
            .last()
            .is_some_and(|&a| a >= self.action_space().len())
        {
            return Err(ParamError::new("set", "names an action the environment lacks"));
        }
        params.coding.check_space(self.action_space())?;
        QLearner::new(self.table(set, params), set, self.discount(), params)
    }
}

/// A finite MDP is a task: observations are states, `Q` a [`QTable`],
/// greedy policies evaluated exactly on the model, relevance counted over
/// the decision states (every state if none is a decision state).
impl Task for FiniteMdp {
    fn terminates(&self) -> bool {
        false
    }

    type Observation = usize;
    type Env = FiniteEnv;
    type Q = QTable;
    type Evaluator<'a> = PolicyEvaluator<'a>;

    fn env(&self) -> FiniteEnv {
        FiniteEnv::new(self)
    }

    fn action_space(&self) -> &ActionSpace {
        self.actions()
    }

    fn discount(&self) -> f64 {
        self.gamma()
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> QTable {
        QTable::new(
            self.actions(),
            self.n_states(),
            set.actions(),
            &params.coding,
            params.initial_q,
        )
    }

    fn evaluator(&self) -> Result<PolicyEvaluator<'_>, RunError> {
        Ok(PolicyEvaluator::new(self))
    }

    fn relevance_points(&self) -> Vec<usize> {
        let counted = self.decision_states();
        if counted.is_empty() {
            (0..self.n_states()).collect()
        } else {
            counted
        }
    }
}
