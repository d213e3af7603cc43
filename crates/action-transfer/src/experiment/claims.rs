//! The paper's claims about Figure 8, their verdicts on an experiment's
//! curves, and the experiment's summary (what `summary.json` holds), as
//! typed values: every report, sweep table and heat map is written from
//! these, never from strings read back.
//!
//! The paper's caption, by auxiliary map, all at level 0.01: map a:
//! T < F < {R, O} from episode 5,000; map b: F < T < {R, O} from 17,000;
//! maps c and d: F < {T, R, O} from 100.

use serde::{Deserialize, Serialize};

use super::MeanCurve;
use super::compare::{Relation, holds_from, relation};
use crate::stats::Welch;

/// One of the paper's stated orderings: curve `a` significantly below
/// curve `b` from episode `from` to the end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Claim {
    /// The lower curve's kind (`"F"`, `"O"`, `"T"`, `"R"`).
    pub a: &'static str,
    /// The upper curve's kind.
    pub b: &'static str,
    /// The episode from which the paper says it holds.
    pub from: usize,
}

/// The paper's claims for auxiliary map `map` (`aux_a` to `aux_d`) with the
/// caption they come from; `None` for a map the paper does not have.
pub fn paper_claims(map: &str) -> Option<(&'static str, Vec<Claim>)> {
    let c = |a, b, from| Claim { a, b, from };
    Some(match map {
        "aux_a" => (
            "T < F < {R, O} from 5,000",
            vec![c("T", "F", 5000), c("F", "R", 5000), c("F", "O", 5000)],
        ),
        "aux_b" => (
            "F < T < {R, O} from 17,000",
            vec![c("F", "T", 17000), c("T", "R", 17000), c("T", "O", 17000)],
        ),
        "aux_c" | "aux_d" => (
            "F < {T, R, O} from 100",
            vec![c("F", "T", 100), c("F", "R", 100), c("F", "O", 100)],
        ),
        _ => return None,
    })
}

/// Whether a claim holds on an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// It holds at every checkpoint from the paper's episode to the end.
    #[serde(rename = "reproduced")]
    Reproduced,
    /// It does not (it holds only from a later episode, or not at the end).
    #[serde(rename = "not reproduced")]
    NotReproduced,
    /// The run ends before the paper's episode.
    #[serde(rename = "not testable (the run is shorter)")]
    NotTestable,
}

impl Verdict {
    /// The verdict as written in reports.
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::NotReproduced => "not reproduced",
            Verdict::NotTestable => "not testable (the run is shorter)",
        }
    }
}

/// A claim judged on an experiment. (Fields in the order `summary.json`
/// writes them.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClaimResult {
    /// The earliest checkpoint from which `a < b` holds to the end here.
    pub holds_from: Option<usize>,
    /// The episode from which the paper says it holds.
    pub paper_from: usize,
    /// `"A < B"`.
    pub relation: String,
    /// The verdict.
    pub verdict: Verdict,
}

/// The test of a claim at the paper's episode, for the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtPaperEpisode {
    /// The checkpoint index of the paper's episode.
    pub index: usize,
    /// The relation there.
    pub relation: Relation,
    /// The test there.
    pub test: Welch,
}

impl ClaimResult {
    /// Judges `claim` on the best-so-far curves `a` and `b` (sharing
    /// checkpoints) at level `significance`; also returns the test at the
    /// paper's episode, if the run reaches it.
    pub fn judge(
        claim: &Claim,
        a: &MeanCurve,
        b: &MeanCurve,
        significance: f64,
    ) -> (Self, Option<AtPaperEpisode>) {
        let episodes = &a.episodes;
        let relations: Vec<Relation> = (0..episodes.len())
            .map(|i| relation(&a.best[i], &b.best[i], significance).0)
            .collect();
        let holds = holds_from(&relations, Relation::Below).map(|i| episodes[i]);
        let at = episodes.iter().position(|&e| e >= claim.from);
        let verdict = match (at, holds) {
            (None, _) => Verdict::NotTestable,
            (Some(_), Some(e)) if e <= claim.from => Verdict::Reproduced,
            _ => Verdict::NotReproduced,
        };
        let at = at.map(|index| {
            let (relation, test) = relation(&a.best[index], &b.best[index], significance);
            AtPaperEpisode {
                index,
                relation,
                test,
            }
        });
        let result = Self {
            holds_from: holds,
            paper_from: claim.from,
            relation: format!("{} < {}", claim.a, claim.b),
            verdict,
        };
        (result, at)
    }
}

/// The relation of two curves at the last checkpoint and since when it
/// holds. (Fields in the order `summary.json` writes them.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairResult {
    /// The first curve's kind (`"random"` for a random subset).
    pub a: String,
    /// The second curve's kind.
    pub b: String,
    /// The relation at the last checkpoint.
    pub end: Relation,
    /// The earliest checkpoint from which that relation holds to the end.
    pub from: Option<usize>,
    /// The p-value of the test at the last checkpoint.
    pub p: f64,
}

/// One auxiliary map's panel: its claims and its pairwise orderings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanelSummary {
    /// The paper's claims for this map (none for maps the paper lacks).
    pub claims: Vec<ClaimResult>,
    /// The auxiliary map's name.
    pub map: String,
    /// Every pair of the panel's curves.
    pub pairs: Vec<PairResult>,
}

/// What a complete experiment found: `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentSummary {
    /// The last checkpoint's episode.
    pub episodes: usize,
    /// The primary's optimal average value (the top of the plot), where
    /// it is known (not for environments without a model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimum: Option<f64>,
    /// One panel per auxiliary map.
    pub panels: Vec<PanelSummary>,
    /// Runs per curve.
    pub runs: usize,
}

impl ExperimentSummary {
    /// Claims reproduced and claims in all.
    pub fn reproduced(&self) -> (usize, usize) {
        let claims = self.panels.iter().flat_map(|p| &p.claims);
        let total = claims.clone().count();
        (claims.filter(|c| c.verdict == Verdict::Reproduced).count(), total)
    }
}
