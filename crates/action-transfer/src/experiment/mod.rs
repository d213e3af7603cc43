//! The experiment: its configuration ([`config`], with its [`limits`], its
//! [`memory`] budget and `--set` [`overrides`]), its plan (curves as [`CurveId`]s, runs as numbered jobs,
//! [`Shard`]s), the runner that computes what a [`Store`] lacks with a
//! [`Protocol`], many independent learning runs reproducibly and in
//! parallel ([`Runs`]), and the comparisons ([`compare`]).

pub mod claims;
pub mod compare;
pub mod config;
pub mod limits;
pub mod memory;
pub mod overrides;
mod plan;
mod protocol;
mod results;
mod runner;

pub use plan::{CurveId, Plan, Shard};
pub use protocol::PaperProtocol;
pub use results::{
    DirStore, ResultsDir, StoreError, check_output, check_results_dir, checkpoint_episodes, parse_manifest,
    parse_run, resolve_target, sha256_hex, write_atomic,
};
pub use runner::{MemoryStore, Protocol, Store, Watch, execute};

use rayon::prelude::*;

use crate::action_set::ActionSet;
use crate::error::RunError;
use crate::learn::{BestSoFar, LearningCurve, QLearning, learning_curve};
use crate::rng::stream;
use crate::stats::Summary;
use crate::transfer::{Perturbable, Readmission, readmitting_curve};

/// A batch of independent learning runs of one action set on one task.
#[derive(Debug)]
pub struct Runs<'a, T: ?Sized> {
    /// The task.
    pub task: &'a T,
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
    /// Re-admission of the actions `set` excludes, if any.
    pub readmit: Option<&'a Readmission>,
}

impl<T: Perturbable + ?Sized> Runs<'_, T> {
    /// Runs `indices` in parallel; run `i` draws from
    /// `stream(seed, label, i)`, so the result does not depend on the thread
    /// count. `done` is called as each run finishes (in any order). Curves
    /// come back in index order.
    pub fn run(
        &self,
        indices: std::ops::Range<usize>,
        done: &(dyn Fn(usize, &LearningCurve) + Sync),
    ) -> Result<Vec<LearningCurve>, RunError> {
        self.params.check_ref()?;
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
    pub fn one(&self, i: usize) -> Result<LearningCurve, RunError> {
        let mut rng = stream(self.seed, self.label, i as u64);
        match self.readmit {
            Some(r) => readmitting_curve(
                self.task,
                self.set,
                self.params,
                r,
                self.checkpoint_every,
                &mut rng,
            ),
            None => learning_curve(self.task, self.set, self.params, self.checkpoint_every, &mut rng),
        }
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
    /// Summarises runs that share their checkpoints (panics otherwise),
    /// their best-so-far values under `convention`.
    pub fn of(curves: &[LearningCurve], convention: BestSoFar) -> Self {
        let episodes = curves[0].episodes.clone();
        assert!(
            curves.iter().all(|c| c.episodes == episodes),
            "runs must share checkpoints"
        );
        let best: Vec<Vec<f64>> = curves.iter().map(|c| c.best(convention)).collect();
        let column = |i: usize, raw: bool| -> Vec<f64> {
            curves
                .iter()
                .zip(&best)
                .map(|(c, b)| if raw { c.values[i] } else { b[i] })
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
