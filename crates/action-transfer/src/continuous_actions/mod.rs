//! Truly continuous actions: the grid world with `p` any real
//! number in `[0.5, 0.9]`, solved exactly, learned with tile coding over
//! `p`, and transferred as unions of `p`-intervals with a relevance density
//! (docs/method.md, section 8).
//!
//! * [`ContinuousActionWorld`] / [`ContinuousActionTask`]: the world, with
//!   the discrete grid world's maps, outcomes and dynamics
//!   ([`world`](self) reuses [`crate::gridworld`]'s layout and successors);
//! * [`value_iteration`], [`greedy_policy`], [`evaluate_policy`],
//!   [`ContinuousOptimum`]: exact solution with the backup maximised over
//!   `p` in closed form;
//! * [`ContinuousActionSet`]: unions of `p`-intervals with a relevance
//!   density, JSON like the discrete sets;
//! * [`ContinuousActionLearning`]: the task as a [`crate::learn::Task`] for
//!   the generic Q-learner, over the pieces of a tile coding of `p`.
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05 (its closing remark: "truly continuous
//! action spaces").

mod experiment;
mod learn;
mod set;
mod solve;
mod transfer;
mod world;

pub use experiment::{CONTINUOUS_KEY, ContinuousActionProtocol};
pub use learn::{ContinuousActionLearning, MAX_PIECES, PieceEnv, PieceEvaluator, Pieces};
pub use set::{ContinuousActionSet, Segment};

pub use solve::{
    Allowed, ContinuousOptimum, distance_to_grid, evaluate_policy, greedy_policy, value_iteration,
};
pub use transfer::{SetOptions, optimal_set, regular_transfer, restricted_optimum, union, value_range};
pub use world::{ContinuousActionTask, ContinuousActionWorld, PAction};

use thiserror::Error;

/// Why a continuous-action world, action set or transfer was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ContinuousActionError {
    /// A range of `p` outside `(0, 1]` (or outside the world's range).
    #[error("bad p range: {0}")]
    PRange(String),
    /// An interval with no length.
    #[error("empty interval: {0}")]
    Interval(String),
    /// A width below zero (or not a number).
    #[error("the interval width must be a non-negative number, found {0}")]
    Width(f64),
    /// A continuous action set used with a discrete task, or the reverse.
    #[error("{0}")]
    Mismatch(String),
    /// A document that is not a continuous action set.
    #[error("not a continuous action set: {0}")]
    Format(String),
    /// Invalid learning parameters.
    #[error(transparent)]
    Param(#[from] crate::error::ParamError),
}
