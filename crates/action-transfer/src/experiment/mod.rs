//! Running many independent learning runs, reproducibly and in parallel.

pub mod compare;

use rayon::prelude::*;

use crate::error::ParamError;
use crate::learn::{LearningCurve, QLearning, learning_curve};
use crate::mdp::FiniteMdp;
use crate::rng::stream;
use crate::stats::Summary;
use crate::transfer::ActionSet;

/// A batch of independent learning runs of one action set on one task.
#[derive(Debug, Clone, Copy)]
pub struct Runs<'a> {
    /// The task.
    pub mdp: &'a FiniteMdp,
    /// The action set in use.
    pub set: &'a ActionSet,
    /// The learner.
    pub params: &'a QLearning,
    /// Episodes between evaluations.
    pub checkpoint_every: usize,
    /// Master seed.
    pub seed: u64,
    /// Names the runs' random streams (e.g. `"aux_a/R"`).
    pub label: &'a str,
}

impl Runs<'_> {
    /// Runs `indices` in parallel; run `i` draws from
    /// `stream(seed, label, i)`, so the result does not depend on the thread
    /// count. `done` is called as each run finishes (in any order). Curves
    /// come back in index order.
    pub fn run(
        &self,
        indices: std::ops::Range<usize>,
        done: &(dyn Fn(usize, &LearningCurve) + Sync),
    ) -> Result<Vec<LearningCurve>, ParamError> {
        self.params.check()?;
        indices
            .into_par_iter()
            .map(|i| {
                let curve = self.one(i)?;
                done(i, &curve);
                Ok(curve)
            })
            .collect()
    }

    /// Run `i` alone.
    pub fn one(&self, i: usize) -> Result<LearningCurve, ParamError> {
        let mut rng = stream(self.seed, self.label, i as u64);
        learning_curve(self.mdp, self.set, self.params, self.checkpoint_every, &mut rng)
    }
}

/// Point-wise summary of several runs' best-so-far curves.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanCurve {
    /// Checkpoint episodes.
    pub episodes: Vec<usize>,
    /// Summary of the runs' best-so-far values at each checkpoint.
    pub best: Vec<Summary>,
    /// Mean of the runs' raw (not best-so-far) values at each checkpoint.
    pub raw_mean: Vec<f64>,
}

impl MeanCurve {
    /// Summarises runs that share their checkpoints (panics otherwise).
    pub fn of(curves: &[LearningCurve]) -> Self {
        let episodes = curves[0].episodes.clone();
        assert!(
            curves.iter().all(|c| c.episodes == episodes),
            "runs must share checkpoints"
        );
        let column = |i: usize, raw: bool| -> Vec<f64> {
            curves
                .iter()
                .map(|c| if raw { c.values[i] } else { c.best[i] })
                .collect()
        };
        let best = (0..episodes.len())
            .map(|i| Summary::of(&column(i, false)))
            .collect();
        let raw_mean = (0..episodes.len())
            .map(|i| Summary::of(&column(i, true)).mean)
            .collect();
        Self {
            episodes,
            best,
            raw_mean,
        }
    }
}
