//! A bound on the solving and learning done inside a scope: sweeps, wall
//! time, a stop flag (Ctrl-C), and a report of each sweep. The wall time
//! and the stop flag also bound the learning of an auxiliary task
//! ([`learn_auxiliary`](crate::transfer::learn_auxiliary) and what calls
//! it), checked every [`EPISODES_PER_CHECK`] episodes.
//!
//! Exact solutions are computed deep inside the library (the optimal set of
//! a task, RTP's perturbed tasks, the evaluation of a policy), under options
//! the caller never sees. A [`Budget`] bounds all of them at once: [`within`]
//! runs a closure with the budget in force on this thread, every sweep of
//! value iteration or policy evaluation checks it, and at the first cut the
//! closure is abandoned and the scope's result is an [`OutOfBudget`] error,
//! never a value computed from values that had not converged. (Work on
//! other threads, such as an experiment's rayon workers, is outside the
//! scope.)
//!
//! ```
//! use std::time::Duration;
//! use action_transfer::gridworld::{GridWorld, Map};
//! use action_transfer::solve::{budget, value_iteration, Restriction, SolveOptions};
//! let map = Map::parse("....G\n", false).unwrap();
//! let (mdp, _) = GridWorld::default().compile(&map).unwrap();
//! let tight = budget::Budget { max_sweeps: Some(1), ..Default::default() };
//! let cut = budget::within(&tight, || value_iteration(&mdp, Restriction::default(), SolveOptions::default()));
//! assert!(cut.unwrap_err().to_string().contains("1 sweep"));
//! let roomy = budget::Budget { time: Some(Duration::from_secs(60)), ..Default::default() };
//! assert!(budget::within(&roomy, || value_iteration(&mdp, Restriction::default(), SolveOptions::default())).is_ok());
//! ```

use std::cell::RefCell;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Called after each sweep with the sweeps done and the residual.
pub type SweepReport = Arc<dyn Fn(usize, f64) + Send + Sync>;

/// What bounds the value iteration done inside [`within`].
#[derive(Clone, Default)]
pub struct Budget {
    /// Most sweeps of any one solve (beside its own `max_sweeps`).
    pub max_sweeps: Option<usize>,
    /// Most wall time of the whole scope.
    pub time: Option<Duration>,
    /// Set (by a signal handler, another thread) to stop at the next sweep.
    pub stop: Option<Arc<AtomicBool>>,
    /// Told of each sweep (progress).
    pub report: Option<SweepReport>,
}

impl fmt::Debug for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Budget")
            .field("max_sweeps", &self.max_sweeps)
            .field("time", &self.time)
            .field("stop", &self.stop)
            .field("report", &self.report.as_ref().map(|_| "..."))
            .finish()
    }
}

/// Why value iteration inside a scope ended before converging.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cut {
    /// A solve reached its sweep limit.
    Sweeps(usize),
    /// The scope's wall time ran out.
    Time(Duration),
    /// The stop flag was set.
    Stopped,
}

/// A scope whose work did not finish within its [`Budget`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfBudget {
    /// What ended it.
    pub cut: Cut,
    /// Sweeps of the solve that was cut (0 when learning was).
    pub sweeps: usize,
    /// Its residual then (NaN when learning was cut).
    pub residual: f64,
    /// When learning was cut: the episodes it had done.
    pub episodes: Option<usize>,
}

impl fmt::Display for OutOfBudget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (sweeps, residual) = (self.sweeps, self.residual);
        let plural = if sweeps == 1 { "" } else { "s" };
        if let Some(episodes) = self.episodes {
            let plural = if episodes == 1 { "" } else { "s" };
            return match self.cut {
                Cut::Time(t) => write!(
                    f,
                    "learning stopped at the time limit of {} s after {episodes} episode{plural}; \
                     raise the time limit or lower the episodes",
                    t.as_secs_f64()
                ),
                _ => write!(f, "learning was stopped after {episodes} episode{plural}"),
            };
        }
        match self.cut {
            Cut::Sweeps(n) => write!(
                f,
                "value iteration did not converge in {n} sweep{} (residual {residual:.3e})",
                if n == 1 { "" } else { "s" }
            ),
            Cut::Time(t) => write!(
                f,
                "value iteration stopped at the time limit of {} s after {sweeps} sweep{plural} \
                 (residual {residual:.3e}); raise the time limit",
                t.as_secs_f64()
            ),
            Cut::Stopped => write!(f, "value iteration was stopped after {sweeps} sweep{plural}"),
        }
    }
}

impl std::error::Error for OutOfBudget {}

/// The budget in force on this thread, with its deadline, and the first cut.
struct Scope {
    budget: Budget,
    deadline: Option<Instant>,
    cut: Option<OutOfBudget>,
}

thread_local! {
    static SCOPE: RefCell<Option<Scope>> = const { RefCell::new(None) };
}

impl Scope {
    /// The cut due now, if any: the stop flag set, or the time run out.
    fn cut_now(&self) -> Option<Cut> {
        if self
            .budget
            .stop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
        {
            Some(Cut::Stopped)
        } else if self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.budget.time.map(Cut::Time)
        } else {
            None
        }
    }
}

/// Runs `work` with `budget` bounding every sweep of value iteration and
/// policy evaluation it does on this thread; an error if any was cut short.
/// At the cut `work` is abandoned (unwound, printing nothing), so nothing
/// computed from values that had not converged is ever returned, and no
/// later solve of the same scope starts. Scopes nest: an inner scope
/// replaces the outer one while it runs.
pub fn within<R>(budget: &Budget, work: impl FnOnce() -> R) -> Result<R, OutOfBudget> {
    let scope = Scope {
        budget: budget.clone(),
        deadline: budget.time.map(|t| Instant::now() + t),
        cut: None,
    };
    let outer = SCOPE.with(|s| s.replace(Some(scope)));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
    let ours = SCOPE.with(|s| s.replace(outer));
    let cut = ours.and_then(|scope| scope.cut);
    match result {
        Ok(result) => Ok(result),
        Err(payload) if payload.is::<Abandoned>() => Err(cut.expect("a cut abandons the work")),
        // Any other unwinding (a panic, a caller's own cancellation) goes on.
        Err(payload) => std::panic::resume_unwind(payload),
    }
}

/// The unwinding payload that abandons a scope's work at a cut.
struct Abandoned;

/// Records `cut` in this thread's scope and abandons its work.
fn abandon(cut: OutOfBudget) -> ! {
    SCOPE.with(|s| {
        if let Some(scope) = s.borrow_mut().as_mut() {
            scope.cut.get_or_insert(cut);
        }
    });
    std::panic::resume_unwind(Box::new(Abandoned))
}

/// The sweep limit of the scope, if any (for a solve whose own is `own`).
pub(crate) fn max_sweeps(own: usize) -> usize {
    SCOPE.with(|s| {
        s.borrow()
            .as_ref()
            .and_then(|scope| scope.budget.max_sweeps)
            .map_or(own, |m| m.min(own))
    })
}

/// After a sweep that did not converge: reports it, and abandons the
/// scope's work if its time ran out or its stop flag is set.
pub(crate) fn sweep_done(sweeps: usize, residual: f64) {
    let cut = SCOPE.with(|s| {
        let guard = s.borrow();
        let scope = guard.as_ref()?;
        if let Some(report) = &scope.budget.report {
            report(sweeps, residual);
        }
        scope.cut_now()
    });
    if let Some(cut) = cut {
        abandon(OutOfBudget {
            cut,
            sweeps,
            residual,
            episodes: None,
        });
    }
}

/// Episodes of learning between two checks of the scope's time and stop
/// flag: rare enough to cost nothing, often enough to stop within a
/// fraction of a second on the grid world.
pub const EPISODES_PER_CHECK: usize = 100;

/// After `episodes` episodes of learning: abandons the scope's work if its
/// time ran out or its stop flag is set (checked every
/// [`EPISODES_PER_CHECK`] episodes; nothing is reported, and outside a
/// scope nothing happens).
pub(crate) fn episodes_done(episodes: usize) {
    if !episodes.is_multiple_of(EPISODES_PER_CHECK) {
        return;
    }
    let cut = SCOPE.with(|s| {
        let guard = s.borrow();
        let scope = guard.as_ref()?;
        scope.cut_now()
    });
    if let Some(cut) = cut {
        abandon(OutOfBudget {
            cut,
            sweeps: 0,
            residual: f64::NAN,
            episodes: Some(episodes),
        });
    }
}

/// A solve ended at its sweep limit without converging: inside a scope,
/// its work is abandoned.
pub(crate) fn sweeps_exhausted(limit: usize, residual: f64) {
    if SCOPE.with(|s| s.borrow().is_some()) {
        abandon(OutOfBudget {
            cut: Cut::Sweeps(limit),
            sweeps: limit,
            residual,
            episodes: None,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::{GridWorld, Map};
    use crate::mdp::FiniteMdp;
    use crate::solve::{Restriction, SolveOptions, value_iteration};

    fn corridor() -> FiniteMdp {
        let map = Map::parse("........G\n", false).unwrap();
        GridWorld::default().compile(&map).unwrap().0
    }

    fn solve(mdp: &FiniteMdp, max_sweeps: usize) -> crate::solve::Solution {
        let options = SolveOptions {
            max_sweeps,
            ..SolveOptions::default()
        };
        value_iteration(mdp, Restriction::default(), options)
    }

    #[test]
    fn outside_a_scope_nothing_changes() {
        let mdp = corridor();
        let cut = solve(&mdp, 2);
        assert!(!cut.converged);
        assert_eq!(cut.sweeps, 2);
        assert!(solve(&mdp, 1_000_000).converged);
    }

    #[test]
    fn a_stop_flag_abandons_the_work_at_the_next_sweep() {
        let mdp = corridor();
        let stop = Arc::new(AtomicBool::new(true));
        let budget = Budget {
            stop: Some(stop),
            ..Budget::default()
        };
        let mut after = false;
        let result = within(&budget, || {
            solve(&mdp, 1_000_000);
            after = true;
        });
        let cut = result.unwrap_err();
        assert_eq!((cut.cut, cut.sweeps), (Cut::Stopped, 1));
        assert!(!after, "the work after the cut ran");
    }

    #[test]
    fn every_sweep_is_reported_and_a_roomy_budget_changes_no_value() {
        let mdp = corridor();
        let seen = Arc::new(std::sync::Mutex::new(Vec::new()));
        let log = Arc::clone(&seen);
        let budget = Budget {
            max_sweeps: Some(1000),
            time: Some(Duration::from_secs(3600)),
            report: Some(Arc::new(move |sweeps, _| log.lock().unwrap().push(sweeps))),
            ..Budget::default()
        };
        let inside = within(&budget, || solve(&mdp, 1_000_000)).unwrap();
        assert_eq!(inside, solve(&mdp, 1_000_000));
        let seen = seen.lock().unwrap();
        // Each sweep but the converged last one, in order.
        assert_eq!(*seen, (1..inside.sweeps).collect::<Vec<_>>());
    }

    #[test]
    fn scopes_nest_and_other_panics_pass_through() {
        let mdp = corridor();
        let outer = Budget {
            max_sweeps: Some(3),
            ..Budget::default()
        };
        let result = within(&outer, || {
            // The inner scope's roomier limit holds while it runs...
            let inner = within(&Budget::default(), || solve(&mdp, 1_000_000));
            assert!(inner.unwrap().converged);
            // ...and the outer's again after it.
            solve(&mdp, 1_000_000)
        });
        assert_eq!(result.unwrap_err().cut, Cut::Sweeps(3));
        let panicked = std::panic::catch_unwind(|| within(&Budget::default(), || panic!("its own")));
        assert!(panicked.is_err());
        // The scope is gone after the panic.
        assert!(!solve(&mdp, 2).converged);
    }
}
