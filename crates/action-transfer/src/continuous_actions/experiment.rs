//! Figure 8 with continuous actions through the library's experiment
//! runner ([`crate::experiment::execute`]): a [`Protocol`] whose sets are
//! [`ContinuousCurveSet`]s, a continuous set with the learner's pieces it
//! covers. Stored, a set is its pieces' action set whose JSON also holds
//! the continuous set (the field `"continuous"`), so a stored set is all a
//! resumed or sharded run needs.
//!
//! Streams as [`PaperProtocol`](crate::experiment::PaperProtocol)'s: the
//! auxiliary task `a` from `aux/<a>`, its random subset from
//! `random-subset/<a>`, run `i` of curve `c` from `(primary/<c>, i)`.

use super::ContinuousActionError;
use super::learn::{ContinuousActionLearning, Pieces};
use super::set::{ContinuousActionSet, Segment};
use super::transfer::{SetOptions, optimal_set, regular_transfer};
use super::world::ContinuousActionTask;
use crate::action_set::{ActionSet, RELEVANCE_TOLERANCE};
use crate::error::{ParamError, RunError};
use crate::experiment::{CurveId, Protocol};
use crate::learn::{LearningCurve, QLearning, learning_curve};
use crate::rng::stream;
use crate::solve::SolveOptions;
use crate::transfer::{
    AuxiliaryRtp, Readmission, Solver, experiment_readmitting_curve, learn_auxiliary, rtp_exact,
};

/// The field of a stored piece set's JSON that holds its continuous set.
pub const CONTINUOUS_KEY: &str = "continuous";

/// A curve's set in the continuous-action experiment: the pieces of the
/// primary learner's coding it covers, and the continuous set they come
/// from (O, T and R). F and random subsets are pieces alone; a run spreads
/// each piece's relevance uniformly over it.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousCurveSet {
    /// The continuous set, if the pieces come from one.
    pub continuous: Option<ContinuousActionSet>,
    /// The learner's pieces, with their relevances (and, without a
    /// continuous set, the set's provenance).
    pub pieces: ActionSet,
}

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
    /// How the re-admitting curves (T+, R+) re-admit excluded actions.
    pub readmit: Readmission,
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

    /// The curve set of a continuous set: its pieces under the primary
    /// learner's coding.
    pub fn curve_set(&self, set: ContinuousActionSet) -> Result<ContinuousCurveSet, ContinuousActionError> {
        let learning = ContinuousActionLearning::new(&self.primary, &set, &self.learner.coding)?;
        let pieces = learning.action_set().clone();
        Ok(ContinuousCurveSet {
            continuous: Some(set),
            pieces,
        })
    }

    /// The continuous set a run learns with: the curve set's own, or else
    /// (F, random subsets) each piece with its relevance spread uniformly
    /// over it.
    pub fn continuous_set(
        &self,
        set: &ContinuousCurveSet,
    ) -> Result<ContinuousActionSet, ContinuousActionError> {
        if let Some(continuous) = &set.continuous {
            return Ok(continuous.clone());
        }
        let world = self.primary.world();
        let pieces = self.pieces()?;
        let segments = set
            .pieces
            .actions()
            .iter()
            .zip(set.pieces.relevance())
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

    /// How many pieces the primary learner's coding has (0 if it has none).
    fn n_pieces(&self) -> usize {
        self.pieces().map_or(0, |p| p.space().len())
    }

    /// The pieces' action set.
    fn pieces_set(&self, set: ActionSet) -> ContinuousCurveSet {
        ContinuousCurveSet {
            continuous: None,
            pieces: set,
        }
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
                rtp_exact(
                    task,
                    &self.rtp.rtp,
                    SetOptions {
                        width: self.width,
                        solve: options,
                    },
                    &mut rng,
                )
                .map_err(run_error)?,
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
    type Set = ContinuousCurveSet;

    fn full_set(&self) -> ContinuousCurveSet {
        self.pieces_set(ActionSet::full(self.n_pieces()))
    }

    /// O from the primary's exact optimum.
    fn own_set(&self) -> Result<ContinuousCurveSet, RunError> {
        let set = optimal_set(&self.primary, self.width, SolveOptions::default()).map_err(run_error)?;
        self.curve_set(set).map_err(run_error)
    }

    fn transfer(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(ContinuousCurveSet, ContinuousCurveSet), RunError> {
        let (regular, rtp) = self.transferred(aux, progress)?;
        let source = serde_json::Value::from(self.sources[aux].clone());
        let [regular, rtp] = [regular, rtp].map(|mut set| {
            set.provenance.insert("source".into(), source.clone());
            self.curve_set(set).map_err(run_error)
        });
        Ok((regular?, rtp?))
    }

    /// A random subset of the pieces, equal relevance.
    fn random_subset(&self, aux: usize, like: &ContinuousCurveSet) -> Result<ContinuousCurveSet, RunError> {
        let mut rng = stream(self.seed, &format!("random-subset/{}", self.aux_names[aux]), 0);
        let n_pieces = self.pieces().map_err(run_error)?.space().len();
        ActionSet::random_subset(n_pieces, like.pieces.len(), &mut rng)
            .map(|set| self.pieces_set(set))
            .map_err(|e| ParamError::new("random_subset", e.to_string()).into())
    }

    fn primary_run(
        &self,
        curve: CurveId,
        set: &ContinuousCurveSet,
        run: usize,
    ) -> Result<LearningCurve, RunError> {
        let continuous = self.continuous_set(set).map_err(run_error)?;
        let learning = ContinuousActionLearning::new(&self.primary, &continuous, &self.learner.coding)
            .map_err(run_error)?;
        let label = format!("primary/{}", curve.name(&self.aux_names));
        let mut rng = stream(self.seed, &label, run as u64);
        if curve.readmits() {
            return experiment_readmitting_curve(
                &learning,
                &set.pieces,
                &self.learner,
                &self.readmit,
                self.checkpoint_every,
                &mut rng,
            );
        }
        learning_curve(
            &learning,
            &set.pieces,
            &self.learner,
            self.checkpoint_every,
            &mut rng,
        )
    }

    /// The pieces, with the continuous set's provenance and the continuous
    /// set itself under [`CONTINUOUS_KEY`].
    fn to_stored(&self, set: &ContinuousCurveSet) -> ActionSet {
        let mut stored = set.pieces.clone();
        if let Some(continuous) = &set.continuous {
            stored.provenance = continuous.provenance.clone();
            stored
                .provenance
                .insert(CONTINUOUS_KEY.into(), continuous.to_json());
        }
        stored
    }

    /// Refuses a stored set whose pieces are not those of its continuous
    /// set (or of the learner's coding).
    fn read_stored(&self, stored: ActionSet) -> Result<ContinuousCurveSet, RunError> {
        let Some(doc) = stored.provenance.get(CONTINUOUS_KEY) else {
            if stored.actions().last().is_some_and(|&a| a >= self.n_pieces()) {
                return Err(ParamError::new(
                    "set",
                    "the stored pieces are not those of the learner's coding",
                )
                .into());
            }
            return Ok(self.pieces_set(stored));
        };
        let continuous = ContinuousActionSet::from_json(doc, self.primary.world()).map_err(run_error)?;
        let expected = self.curve_set(continuous).map_err(run_error)?;
        let close = expected
            .pieces
            .relevance()
            .iter()
            .zip(stored.relevance())
            .all(|(a, b)| (a - b).abs() <= RELEVANCE_TOLERANCE);
        if expected.pieces.actions() != stored.actions() || !close {
            return Err(ParamError::new(
                "set",
                "the stored pieces are not those of the stored continuous set",
            )
            .into());
        }
        // Learn with the relevances as stored, so that a resumed run uses
        // the very numbers a fresh one did.
        let mut pieces = stored;
        pieces.provenance.remove(CONTINUOUS_KEY);
        Ok(ContinuousCurveSet {
            continuous: expected.continuous,
            pieces,
        })
    }
}
