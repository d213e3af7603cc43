//! Figure 8 with continuous actions through the library's experiment
//! runner ([`crate::experiment::execute`]): a [`Protocol`] whose sets are
//! the learner's pieces ([`PieceSet::action_set`]) carrying the continuous
//! set they come from in their provenance (`"continuous"`, the set's JSON),
//! so a stored set is all a resumed or sharded run needs.
//!
//! Streams as [`PaperProtocol`](crate::experiment::PaperProtocol)'s: the
//! auxiliary task `a` from `aux/<a>`, its random subset from
//! `random-subset/<a>`, run `i` of curve `c` from `(primary/<c>, i)`.

use super::ContinuousActionError;
use super::learn::{ContinuousActionLearning, Pieces};
use super::set::{ContinuousActionSet, Segment};
use super::transfer::{optimal_set, regular_transfer, rtp_exact};
use super::world::ContinuousActionTask;
use crate::action_set::ActionSet;
use crate::error::{ParamError, RunError};
use crate::experiment::{CurveId, Protocol};
use crate::learn::{LearningCurve, QLearning, learning_curve};
use crate::rng::stream;
use crate::solve::SolveOptions;
use crate::transfer::{AuxiliaryRtp, Solver, learn_auxiliary};

/// The provenance key that holds a piece set's continuous set.
pub const CONTINUOUS_KEY: &str = "continuous";

/// The Figure 8 protocol with continuous actions.
#[derive(Debug, Clone)]
pub struct ContinuousActionProtocol {
    /// The primary task.
    pub primary: ContinuousActionTask,
    /// The auxiliary tasks.
    pub auxiliary: Vec<ContinuousActionTask>,
    /// Their names (for streams and curve names), in order.
    pub aux_names: Vec<String>,
    /// Written as each transferred set's `source` provenance, in order.
    pub sources: Vec<String>,
    /// The primary-task learner; its coding over `p` defines the pieces.
    pub learner: QLearning,
    /// How the auxiliary tasks are solved: exactly (model-based RTP), or
    /// by Q-learning with RTP's perturbed tables (model-free).
    pub solver: Solver,
    /// The auxiliary learner (for [`Solver::QLearning`]): tabular over the
    /// pieces, or the primary's coding.
    pub auxiliary_learner: QLearning,
    /// RTP's parameters.
    pub rtp: AuxiliaryRtp,
    /// How far each used `p` is widened (`[p - width, p + width]`).
    pub width: f64,
    /// Master seed.
    pub seed: u64,
    /// Episodes between evaluations of a run's greedy policy.
    pub checkpoint_every: usize,
}

fn run_error(e: ContinuousActionError) -> RunError {
    match e {
        ContinuousActionError::Param(p) => p.into(),
        other => ParamError::new("continuous_actions", other.to_string()).into(),
    }
}

impl ContinuousActionProtocol {
    /// The pieces of the primary learner's coding.
    pub fn pieces(&self) -> Result<Pieces, ContinuousActionError> {
        let w = self.primary.world();
        Pieces::new((w.p_min, w.p_max), &self.learner.coding)
    }

    /// `set` as the runner's piece set, with the continuous set in its
    /// provenance.
    pub fn piece_set(&self, set: &ContinuousActionSet) -> Result<ActionSet, ContinuousActionError> {
        let learning = ContinuousActionLearning::new(&self.primary, set, &self.learner.coding)?;
        let mut pieces = learning.action_set().clone();
        pieces.provenance = set.provenance.clone();
        pieces.provenance.insert(CONTINUOUS_KEY.into(), set.to_json());
        Ok(pieces)
    }

    /// The continuous set of a runner's piece set: the one in its
    /// provenance, or else (F, random subsets) each piece with its
    /// relevance spread uniformly over it.
    pub fn continuous_set(&self, set: &ActionSet) -> Result<ContinuousActionSet, ContinuousActionError> {
        let world = self.primary.world();
        if let Some(doc) = set.provenance.get(CONTINUOUS_KEY) {
            return ContinuousActionSet::from_json(doc, world);
        }
        let pieces = self.pieces()?;
        let segments = set
            .actions()
            .iter()
            .zip(set.relevance())
            .map(|(&a, &mass)| {
                let (direction, lo, hi) = pieces.piece(a);
                Segment {
                    direction,
                    lo,
                    hi,
                    mass,
                }
            })
            .collect();
        ContinuousActionSet::new((world.p_min, world.p_max), segments)
    }

    fn transferred(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(ContinuousActionSet, ContinuousActionSet), RunError> {
        let task = &self.auxiliary[aux];
        let mut rng = stream(self.seed, &format!("aux/{}", self.aux_names[aux]), 0);
        let options = SolveOptions::default();
        match self.solver {
            Solver::Exact => Ok((
                regular_transfer(task, self.width, options).map_err(run_error)?,
                rtp_exact(task, &self.rtp.rtp, self.width, options, &mut rng).map_err(run_error)?,
            )),
            Solver::QLearning => {
                let full = ContinuousActionSet::full(task.world());
                let learning =
                    ContinuousActionLearning::new(task, &full, &self.learner.coding).map_err(run_error)?;
                let solved = learn_auxiliary(
                    &learning,
                    &self.auxiliary_learner,
                    Some(&self.rtp),
                    &mut rng,
                    progress,
                )?;
                let regular = learning
                    .continuous_set(&solved.regular, self.width)
                    .map_err(run_error)?;
                let rtp = solved.rtp.expect("RTP ran");
                Ok((
                    regular.with_method("transfer"),
                    learning.continuous_set(&rtp, self.width).map_err(run_error)?,
                ))
            }
        }
    }
}

impl Protocol for ContinuousActionProtocol {
    fn n_actions(&self) -> usize {
        self.pieces().map_or(0, |p| p.space().len())
    }

    /// O from the primary's exact optimum.
    fn own_set(&self) -> Result<ActionSet, RunError> {
        let set = optimal_set(&self.primary, self.width, SolveOptions::default()).map_err(run_error)?;
        self.piece_set(&set).map_err(run_error)
    }

    fn transfer(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(ActionSet, ActionSet), RunError> {
        let (regular, rtp) = self.transferred(aux, progress)?;
        let source = serde_json::Value::from(self.sources[aux].clone());
        let mut out = Vec::with_capacity(2);
        for mut set in [regular, rtp] {
            set.provenance.insert("source".into(), source.clone());
            out.push(self.piece_set(&set).map_err(run_error)?);
        }
        let rtp = out.pop().expect("two sets");
        Ok((out.pop().expect("two sets"), rtp))
    }

    /// A random subset of the pieces, equal relevance.
    fn random_subset(&self, aux: usize, size: usize) -> Result<ActionSet, RunError> {
        let mut rng = stream(self.seed, &format!("random-subset/{}", self.aux_names[aux]), 0);
        ActionSet::random_subset(self.n_actions(), size, &mut rng)
            .map_err(|e| ParamError::new("random_subset", e.to_string()).into())
    }

    fn primary_run(&self, curve: CurveId, set: &ActionSet, run: usize) -> Result<LearningCurve, RunError> {
        let continuous = self.continuous_set(set).map_err(run_error)?;
        let learning = ContinuousActionLearning::new(&self.primary, &continuous, &self.learner.coding)
            .map_err(run_error)?;
        if learning.action_set().actions() != set.actions() {
            return Err(ParamError::new(
                "set",
                "the stored pieces are not those of the stored continuous set",
            )
            .into());
        }
        let label = format!("primary/{}", curve.name(&self.aux_names));
        let mut rng = stream(self.seed, &label, run as u64);
        learning_curve(&learning, set, &self.learner, self.checkpoint_every, &mut rng)
    }
}
