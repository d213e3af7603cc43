//! Transfer from an auxiliary task, by either solver: regular transfer and,
//! optionally, RTP.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::diagnostics::Diagnostics;
use super::rtp::{AuxiliaryRtp, Perturbable, Rtp, learn_auxiliary, rtp_exact};
use crate::action_set::ActionSet;
use crate::error::{ParamError, RunError};
use crate::learn::QLearning;
use crate::mdp::FiniteMdp;
use crate::rng::Stream;
use crate::solve::SolveOptions;

/// How an auxiliary task is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Value iteration on the model (RTP: perturbed tasks solved exactly).
    Exact,
    /// Q-learning with annealing (RTP: perturbed tables learned in the same
    /// run): the paper's protocol.
    QLearning,
}

impl Solver {
    /// The names `FromStr` accepts: `exact`, `q-learning`.
    pub const NAMES: [&'static str; 2] = ["exact", "q-learning"];
}

impl FromStr for Solver {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "exact" => Ok(Solver::Exact),
            "q-learning" => Ok(Solver::QLearning),
            _ => Err(format!("unknown solver {s:?}: expected exact or q-learning")),
        }
    }
}

impl fmt::Display for Solver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Solver::Exact => "exact",
            Solver::QLearning => "q-learning",
        })
    }
}

/// What a task can solve exactly, when it has a model (a finite MDP); a
/// task without one keeps the defaults (`None`).
pub trait ExactSolutions: Perturbable {
    /// The task's optimal action set by value iteration.
    fn optimal_set(&self) -> Option<ActionSet> {
        None
    }

    /// RTP by value iteration ([`rtp_exact`]).
    fn exact_rtp(&self, rtp: &Rtp, rng: &mut Stream) -> Option<Result<ActionSet, ParamError>> {
        let _ = (rtp, rng);
        None
    }
}

impl ExactSolutions for FiniteMdp {
    fn optimal_set(&self) -> Option<ActionSet> {
        Some(ActionSet::optimal(self, SolveOptions::default()))
    }

    fn exact_rtp(&self, rtp: &Rtp, rng: &mut Stream) -> Option<Result<ActionSet, ParamError>> {
        Some(rtp_exact(self, rtp, SolveOptions::default(), rng))
    }
}

/// The sets [`transferred_sets`] gives, and how a learned run went.
#[derive(Debug, Clone)]
pub struct Transferred {
    /// Regular transfer's set.
    pub regular: ActionSet,
    /// RTP's set, if RTP was asked for.
    pub rtp: Option<ActionSet>,
    /// The learned auxiliary run's diagnostics (Q-learning only).
    pub diagnostics: Option<Diagnostics>,
}

/// Regular transfer from `task` and, if `rtp` is given, RTP: by value
/// iteration (tasks with a model), or by Q-learning with RTP's tables inside
/// the same run. `progress` gets the episodes done (Q-learning only).
pub fn transferred_sets<T: ExactSolutions>(
    task: &T,
    solver: Solver,
    learner: &QLearning,
    rtp: Option<&AuxiliaryRtp>,
    rng: &mut Stream,
    progress: &mut dyn FnMut(usize),
) -> Result<Transferred, RunError> {
    let no_model = || ParamError::new("solver", "exact solutions need a task with a model");
    match solver {
        Solver::Exact => {
            let regular = task.optimal_set().ok_or_else(no_model)?.with_method("regular");
            let rtp_set = match rtp {
                Some(r) => Some(task.exact_rtp(&r.rtp, rng).ok_or_else(no_model)??),
                None => None,
            };
            Ok(Transferred {
                regular,
                rtp: rtp_set,
                diagnostics: None,
            })
        }
        Solver::QLearning => {
            let result = learn_auxiliary(task, learner, rtp, rng, progress)?;
            Ok(Transferred {
                regular: result.regular,
                rtp: result.rtp,
                diagnostics: Some(result.diagnostics),
            })
        }
    }
}
