//! The agents `learn` keeps (`keep_agents=True`): each run's learned values
//! after its last episode, as [`Values`] in the learner's own layout, so
//! that their greedy action is the learner's (the same sums in the same
//! order, ties to the lowest action). The Python package's `LearnedAgent`
//! wraps them with how observations reach them.

use std::sync::Mutex;

use action_transfer::experiment::memory::Rows;
use action_transfer::learn::{ActionValues, Readmit};

use crate::solution::{IntoValues, Values};

/// A re-admitting learner's values: its two tables as one over every
/// action, as it acts on them (ties between the tables to the lower action,
/// as its greedy rule breaks them).
impl<Q: IntoValues + ActionValues<Cursor: Clone>> IntoValues for Readmit<Q> {
    fn values(&self) -> Values {
        self.kept().values().joined(self.excluded().values())
    }
}

/// The learned values of each run, when they are kept (nothing is held
/// otherwise): runs may end in any order on worker threads, and are given
/// back in run order.
#[derive(Debug)]
pub(crate) struct Kept {
    runs: Option<Mutex<Vec<(usize, Values)>>>,
}

impl Kept {
    /// A collector of every run's values if `keep`, else one that keeps
    /// nothing.
    pub(crate) fn new(keep: bool) -> Self {
        Kept {
            runs: keep.then(|| Mutex::new(Vec::new())),
        }
    }

    /// Keeps run `run`'s learned `table` (when keeping).
    pub(crate) fn put(&self, run: usize, table: &impl IntoValues) {
        if let Some(runs) = &self.runs {
            let values = table.values();
            runs.lock().unwrap_or_else(|e| e.into_inner()).push((run, values));
        }
    }

    /// The memory the values of `runs` runs take when kept (0 when not),
    /// each `rows` rows of `k` actions' `f32` values.
    pub(crate) fn bytes(&self, rows: Rows, k: usize, runs: usize) -> u128 {
        if self.runs.is_none() {
            return 0;
        }
        let rows = match rows {
            Rows::States(n) => n,
            Rows::Tiles { tiles, .. } => tiles,
        };
        rows.saturating_mul(k as u128 * 4).saturating_mul(runs as u128)
    }

    /// The values kept, in run order (None when not keeping).
    pub(crate) fn into_values(self) -> Option<Vec<Values>> {
        self.runs.map(|runs| {
            let mut runs = runs.into_inner().unwrap_or_else(|e| e.into_inner());
            runs.sort_unstable_by_key(|(run, _)| *run);
            runs.into_iter().map(|(_, values)| values).collect()
        })
    }
}
