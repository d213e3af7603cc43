//! Pairwise ordering of learning curves by Welch's t-test, checkpoint by
//! checkpoint (how the paper states its Figure 8 results).

use serde::{Deserialize, Serialize};

use crate::stats::{Summary, Welch, welch};

/// How curve A stands to curve B at one checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Relation {
    /// A's mean is significantly below B's.
    Below,
    /// A's mean is significantly above B's.
    Above,
    /// Not significantly different.
    Tied,
}

impl Relation {
    /// `<`, `>` or `~`.
    pub fn symbol(self) -> &'static str {
        match self {
            Relation::Below => "<",
            Relation::Above => ">",
            Relation::Tied => "~",
        }
    }
}

/// The relation of `a` to `b` at significance level `alpha` (two-sided).
pub fn relation(a: &Summary, b: &Summary, alpha: f64) -> (Relation, Welch) {
    let test = welch(a, b);
    let rel = if test.p_value >= alpha {
        Relation::Tied
    } else if a.mean < b.mean {
        Relation::Below
    } else {
        Relation::Above
    };
    (rel, test)
}

/// The first index from which every entry equals `target` (to the end), or
/// `None` if the last entry differs.
///
/// ```
/// use action_transfer::experiment::compare::{Relation::*, holds_from};
/// assert_eq!(holds_from(&[Tied, Below, Tied, Below, Below], Below), Some(3));
/// assert_eq!(holds_from(&[Below, Tied], Below), None);
/// ```
pub fn holds_from(relations: &[Relation], target: Relation) -> Option<usize> {
    let tail = relations.iter().rev().take_while(|&&r| r == target).count();
    (tail > 0).then(|| relations.len() - tail)
}
