//! The paper's protocol (Figure 8) over any task: O, the transferred sets of
//! each auxiliary task and the primary runs, each from its own named stream.
//!
//! Streams, all derived from the master seed: O learned (tasks without a
//! model) from `own/<primary>`; auxiliary task `a` solved from `aux/<a>`; its
//! random subset from `random-subset/<a>`; run `i` of curve `c` from
//! `(primary/<c>, i)`. So any run can be recomputed alone, on any machine.

use super::plan::CurveId;
use super::runner::Protocol;
use crate::action_set::ActionSet;
use crate::error::{ParamError, RunError};
use crate::learn::{LearningCurve, QLearning, learning_curve};
use crate::rng::stream;
use crate::transfer::{
    AuxiliaryRtp, ExactSolutions, Readmission, Solver, Transferred, experiment_readmitting_curve,
    learned_own_set, transferred_sets,
};

/// The Figure 8 experiment's protocol on a primary task and its auxiliary
/// tasks (all sharing one action set).
#[derive(Debug, Clone)]
pub struct PaperProtocol<T> {
    /// The primary task.
    pub primary: T,
    /// Its name (for streams).
    pub primary_name: String,
    /// The auxiliary tasks.
    pub auxiliary: Vec<T>,
    /// Their names (for streams and curve names), in order.
    pub aux_names: Vec<String>,
    /// Written as each transferred set's `source` provenance (e.g. the
    /// map's file name), in order.
    pub sources: Vec<String>,
    /// The primary-task learner (its `episodes` is each run's length).
    pub learner: QLearning,
    /// The auxiliary-task solver when learned (the paper: 1 million annealed
    /// episodes).
    pub auxiliary_learner: QLearning,
    /// How O is learned for a task without a model (regular transfer from a
    /// run of this solver on the primary itself).
    pub own_learner: QLearning,
    /// How the auxiliary tasks are solved (exactly needs a model).
    pub solver: Solver,
    /// RTP inside the auxiliary runs (and its phi and k for the exact form).
    pub rtp: AuxiliaryRtp,
    /// Master seed.
    pub seed: u64,
    /// Episodes between evaluations of a run's greedy policy.
    pub checkpoint_every: usize,
    /// How the re-admitting curves (T+, R+) re-admit excluded actions.
    pub readmit: Readmission,
}

impl<T: ExactSolutions> Protocol for PaperProtocol<T> {
    type Set = ActionSet;

    fn full_set(&self) -> ActionSet {
        ActionSet::full(self.primary.action_space().len())
    }

    /// The primary's optimal set if it has a model, else regular transfer
    /// from a long run on the primary itself.
    fn own_set(&self) -> Result<ActionSet, RunError> {
        if let Some(set) = self.primary.optimal_set() {
            return Ok(set);
        }
        let mut rng = stream(self.seed, &format!("own/{}", self.primary_name), 0);
        learned_own_set(&self.primary, &self.own_learner, &mut rng)
    }

    fn transfer(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(ActionSet, ActionSet), RunError> {
        let task = &self.auxiliary[aux];
        let mut rng = stream(self.seed, &format!("aux/{}", self.aux_names[aux]), 0);
        let Transferred { regular, rtp, .. } = transferred_sets(
            task,
            self.solver,
            &self.auxiliary_learner,
            Some(&self.rtp),
            &mut rng,
            progress,
        )?;
        let rtp = rtp.expect("RTP ran");
        let source = serde_json::Value::from(self.sources[aux].clone());
        let [regular, rtp] = [regular, rtp].map(|mut set| {
            set.provenance.insert("source".into(), source.clone());
            set
        });
        Ok((regular, rtp))
    }

    fn random_subset(&self, aux: usize, like: &ActionSet) -> Result<ActionSet, RunError> {
        let mut rng = stream(self.seed, &format!("random-subset/{}", self.aux_names[aux]), 0);
        ActionSet::random_subset(self.primary.action_space().len(), like.len(), &mut rng)
            .map_err(|e| ParamError::new("random_subset", e.to_string()).into())
    }

    fn primary_run(&self, curve: CurveId, set: &ActionSet, run: usize) -> Result<LearningCurve, RunError> {
        let label = format!("primary/{}", curve.name(&self.aux_names));
        let mut rng = stream(self.seed, &label, run as u64);
        if curve.readmits() {
            return experiment_readmitting_curve(
                &self.primary,
                set,
                &self.learner,
                &self.readmit,
                self.checkpoint_every,
                &mut rng,
            );
        }
        learning_curve(&self.primary, set, &self.learner, self.checkpoint_every, &mut rng)
    }

    fn to_stored(&self, set: &ActionSet) -> ActionSet {
        set.clone()
    }

    fn read_stored(&self, stored: ActionSet) -> Result<ActionSet, RunError> {
        Ok(stored)
    }
}
