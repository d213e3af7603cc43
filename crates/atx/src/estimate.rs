//! How long an experiment has left, from the throughput measured so far.
//!
//! The auxiliary tasks and the primary runs share the worker threads: while
//! the auxiliary tasks run, few primary runs finish, so a rate taken from
//! the primary runs alone (runs done over time elapsed) predicts many times
//! the real rest. Instead the work left is costed in thread-seconds, each
//! kind at its own measured cost (seconds per auxiliary episode, task by
//! task; seconds per primary run), and divided among the threads; a single
//! auxiliary task cannot be split, so the rest is at least the longest
//! task's own remainder.

use std::collections::BTreeMap;

/// Work done and its measured cost, as an experiment reports it.
#[derive(Debug, Clone)]
pub(crate) struct Estimate {
    threads: usize,
    /// Episodes each pending auxiliary task needs.
    episodes: u64,
    /// Auxiliary tasks to solve.
    pending: usize,
    /// Per auxiliary task that has reported (by its index in the
    /// experiment): episodes done, thread-seconds spent, whether solved.
    auxiliary: BTreeMap<usize, (u64, f64, bool)>,
    /// Primary runs to do, done, and the thread-seconds they took.
    runs: (u64, u64, f64),
}

impl Estimate {
    /// `auxiliary` tasks of `episodes` each and `runs` primary runs, on
    /// `threads` worker threads.
    pub(crate) fn new(threads: usize, auxiliary: usize, episodes: u64, runs: u64) -> Self {
        Self {
            threads: threads.max(1),
            episodes,
            pending: auxiliary,
            auxiliary: BTreeMap::new(),
            runs: (runs, 0, 0.0),
        }
    }

    /// Auxiliary task `task` did `episodes` more in `seconds`.
    pub(crate) fn auxiliary_episodes(&mut self, task: usize, episodes: u64, seconds: f64) {
        let entry = self.auxiliary.entry(task).or_insert((0, 0.0, false));
        entry.0 += episodes;
        entry.1 += seconds;
    }

    /// Auxiliary task `task` is solved.
    pub(crate) fn auxiliary_solved(&mut self, task: usize) {
        self.auxiliary.entry(task).or_insert((0, 0.0, false)).2 = true;
    }

    /// Whether every auxiliary task is solved.
    pub(crate) fn auxiliary_done(&self) -> bool {
        self.auxiliary.values().filter(|t| t.2).count() >= self.pending
    }

    /// One more primary run, which took `seconds`.
    pub(crate) fn run_done(&mut self, seconds: f64) {
        self.runs.1 += 1;
        self.runs.2 += seconds;
    }

    /// Seconds of wall time left, or `None` before there is a measurement
    /// of each kind of work still to do.
    pub(crate) fn remaining(&self) -> Option<f64> {
        // Seconds per episode: each task's own once it has run, else the
        // mean over the tasks that have.
        let measured: Vec<f64> = self
            .auxiliary
            .values()
            .filter(|t| t.0 > 0)
            .map(|t| t.1 / t.0 as f64)
            .collect();
        let mean_rate = (!measured.is_empty()).then(|| measured.iter().sum::<f64>() / measured.len() as f64);
        let mut work = 0.0;
        let mut longest: f64 = 0.0;
        let unstarted = self.pending.saturating_sub(self.auxiliary.len());
        let tasks = self.auxiliary.values().copied();
        for (done, seconds, solved) in tasks.chain(std::iter::repeat_n((0, 0.0, false), unstarted)) {
            if solved {
                continue;
            }
            let rate = if done > 0 {
                seconds / done as f64
            } else {
                mean_rate?
            };
            let left = self.episodes.saturating_sub(done) as f64 * rate;
            work += left;
            longest = longest.max(left);
        }
        let (total, done, seconds) = self.runs;
        if done < total {
            if done == 0 {
                return None;
            }
            work += (total - done) as f64 * seconds / done as f64;
        }
        Some((work / self.threads as f64).max(longest))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 4 auxiliary tasks of 1,000 episodes at 0.01 s each, 100 runs of
    /// 2 s, 2 threads: 40 + 200 = 240 thread-seconds, 120 s of wall time.
    fn figure8_like() -> Estimate {
        Estimate::new(2, 4, 1000, 100)
    }

    #[test]
    fn nothing_is_estimated_before_each_kind_of_work_is_measured() {
        let mut e = figure8_like();
        assert_eq!(e.remaining(), None);
        e.auxiliary_episodes(0, 100, 1.0);
        assert_eq!(e.remaining(), None, "no primary run measured yet");
        e.run_done(2.0);
        assert!(e.remaining().is_some());
    }

    #[test]
    fn the_rest_is_the_work_left_at_measured_costs_shared_by_the_threads() {
        let mut e = figure8_like();
        // Tasks 1 and 2 half done at 0.01 s per episode; 2 and 3 not started
        // (costed at the mean rate); 1 run done in 2 s.
        e.auxiliary_episodes(1, 500, 5.0);
        e.auxiliary_episodes(2, 500, 5.0);
        e.run_done(2.0);
        let work = 5.0 + 5.0 + 10.0 + 10.0 + 99.0 * 2.0;
        assert!((e.remaining().unwrap() - work / 2.0).abs() < 1e-9);
        // A rate from the primary runs alone (1 of 100 after the ~10 s
        // elapsed) would say about 990 s.
    }

    #[test]
    fn one_task_cannot_be_split() {
        // One long task and nothing else: its own rest, not half of it.
        let mut e = Estimate::new(2, 1, 1000, 1);
        e.run_done(1.0);
        e.auxiliary_episodes(0, 100, 10.0);
        assert!((e.remaining().unwrap() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn solved_tasks_and_finished_runs_leave_nothing() {
        let mut e = Estimate::new(2, 2, 10, 1);
        for task in 0..2 {
            e.auxiliary_episodes(task, 7, 1.0);
            assert!(!e.auxiliary_done());
            e.auxiliary_solved(task);
        }
        assert!(e.auxiliary_done());
        e.run_done(3.0);
        assert_eq!(e.remaining(), Some(0.0));
    }
}
