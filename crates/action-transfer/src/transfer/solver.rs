//! Transfer from an auxiliary task, by either solver: regular transfer and,
//! optionally, RTP.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::diagnostics::Diagnostics;
use super::rtp::{AuxiliaryRtp, Perturbable, Rtp, ValueRange, learn_auxiliary, rtp_exact};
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

    /// Whether this solver can run RTP with `rtp`'s parameters: an observed
    /// value range needs rewards observed, so the Q-learning solver. Every
    /// front door asks this one question.
    pub fn check_rtp(self, rtp: &Rtp) -> Result<(), ParamError> {
        if self == Solver::Exact && rtp.value_range == ValueRange::Observed {
            return Err(ParamError::new(
                "value_range",
                "\"observed\" needs the q-learning solver (the exact solver observes no rewards)",
            ));
        }
        Ok(())
    }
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

/// Which set transfer keeps from an auxiliary task: its own optimal set
/// (regular transfer) or RTP's.
///
/// ```
/// use action_transfer::transfer::Method;
/// assert_eq!("rtp".parse::<Method>(), Ok(Method::Rtp));
/// assert_eq!(Method::Regular.to_string(), "regular");
/// assert!("RTP".parse::<Method>().unwrap_err().contains("expected \"regular\" or \"rtp\""));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The auxiliary task's optimal action set.
    Regular,
    /// Randomized task perturbation.
    Rtp,
}

impl Method {
    /// The names `FromStr` accepts: `regular`, `rtp`.
    pub const NAMES: [&'static str; 2] = ["regular", "rtp"];
}

impl FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "regular" => Ok(Method::Regular),
            "rtp" => Ok(Method::Rtp),
            _ => Err(format!("expected \"regular\" or \"rtp\", found {s:?}")),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Regular => "regular",
            Method::Rtp => "rtp",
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
