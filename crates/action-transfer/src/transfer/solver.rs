//! Transfer from an auxiliary task, by either solver: regular transfer and,
//! optionally, RTP.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::rtp::{AuxiliaryRtp, Rtp, learn_auxiliary, rtp_exact};
use crate::action_set::ActionSet;
use crate::error::RunError;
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

/// Regular transfer from `mdp` and, if `rtp` is given, RTP: by value
/// iteration, or by Q-learning with RTP's tables inside the same run.
/// `progress` gets the episodes done (Q-learning only).
pub fn transferred_sets(
    mdp: &FiniteMdp,
    solver: Solver,
    learner: &QLearning,
    rtp: Option<&Rtp>,
    rng: &mut Stream,
    progress: &mut dyn FnMut(usize),
) -> Result<(ActionSet, Option<ActionSet>), RunError> {
    match solver {
        Solver::Exact => {
            let options = SolveOptions::default();
            let regular = ActionSet::optimal(mdp, options).with_method("regular");
            let rtp_set = rtp.map(|r| rtp_exact(mdp, r, options, rng)).transpose()?;
            Ok((regular, rtp_set))
        }
        Solver::QLearning => {
            let rtp = rtp.map(|&rtp| AuxiliaryRtp {
                rtp,
                clip_targets: false,
            });
            let result = learn_auxiliary(mdp, learner, rtp.as_ref(), rng, progress)?;
            Ok((result.regular, result.rtp))
        }
    }
}
