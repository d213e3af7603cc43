//! Stopping long runs on Ctrl-C.
//!
//! Built-in tasks run on worker threads while the calling thread, holding
//! the interpreter, waits and checks for signals ([`interruptible`]). On
//! `KeyboardInterrupt` it raises a flag; every environment the workers step
//! is wrapped in [`StopEnv`], whose next `reset` then unwinds the run with
//! [`Interrupted`] (through `resume_unwind`, which prints nothing), caught
//! at the boundary ([`catch`]), and the exception propagates. Nothing about
//! a run that is not interrupted changes: the wrappers draw nothing from the
//! random stream.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use action_transfer::action_set::ActionSet;
use action_transfer::env::{Environment, ObservationSpace, Step};
use action_transfer::error::EnvError;
use action_transfer::error::ParamError;
use action_transfer::error::Valid;
use action_transfer::learn::{Evaluator, QLearner, QLearning, Task};
use action_transfer::mdp::ActionSpace;
use action_transfer::rng::Stream;
use action_transfer::transfer::{AuxiliaryRtp, Perturbable};

/// The unwinding payload that cancels a run.
#[derive(Debug)]
pub struct Interrupted;

/// Cancels the run: unwinds to the nearest [`catch`].
pub fn bail() -> ! {
    std::panic::resume_unwind(Box::new(Interrupted))
}

/// Runs `f`; `None` if it was cancelled by [`bail`]. Any other panic goes on
/// unwinding (PyO3 turns it into `PanicException` at the boundary).
pub fn catch<R>(f: impl FnOnce() -> R) -> Option<R> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => Some(r),
        Err(payload) if payload.is::<Interrupted>() => None,
        Err(payload) => std::panic::resume_unwind(payload),
    }
}

/// Runs `work` on a worker thread while this thread checks for signals
/// every 50 ms; on `KeyboardInterrupt` (or any exception a signal handler
/// raises) sets `stop`, waits for `work` to wind down, and returns the
/// exception.
pub fn interruptible<R: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    work: impl FnOnce() -> R + Send,
) -> PyResult<R> {
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let result = catch(work);
            *done.0.lock().expect("not poisoned") = true;
            done.1.notify_all();
            result
        });
        let mut interrupted = None;
        loop {
            let finished = py.detach(|| {
                let guard = done.0.lock().expect("not poisoned");
                let (guard, _) = done
                    .1
                    .wait_timeout_while(guard, Duration::from_millis(50), |d| !*d)
                    .expect("not poisoned");
                *guard
            });
            if finished {
                break;
            }
            if interrupted.is_none()
                && let Err(e) = py.check_signals()
            {
                stop.store(true, Ordering::Relaxed);
                interrupted = Some(e);
            }
        }
        let result = worker
            .join()
            .map_err(|_| PyRuntimeError::new_err("the run failed (a worker thread panicked)"))?;
        match (interrupted, result) {
            (Some(e), _) => Err(e),
            (None, Some(result)) => Ok(result),
            (None, None) => Err(PyRuntimeError::new_err("the run was cancelled")),
        }
    })
}

/// An environment whose `reset` cancels the run ([`bail`]) once `stop` is set.
#[derive(Debug, Clone)]
pub struct StopEnv<'s, E> {
    /// The environment.
    pub env: E,
    /// Raised on interruption.
    pub stop: &'s AtomicBool,
}

impl<E: Environment> Environment for StopEnv<'_, E> {
    type Observation = E::Observation;
    type Info = E::Info;

    fn observation_space(&self) -> &ObservationSpace {
        self.env.observation_space()
    }

    fn action_space(&self) -> &ActionSpace {
        self.env.action_space()
    }

    fn discount(&self) -> f64 {
        self.env.discount()
    }

    fn reset(&mut self, rng: &mut Stream) -> (Self::Observation, Self::Info) {
        if self.stop.load(Ordering::Relaxed) {
            bail();
        }
        self.env.reset(rng)
    }

    fn reset_to(&mut self, start: &Self::Observation) -> Result<Self::Observation, EnvError> {
        self.env.reset_to(start)
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<Self::Observation, Self::Info> {
        self.env.step(action, rng)
    }
}

/// An evaluator that fails once `stop` is set.
#[derive(Debug)]
pub struct StopEval<'s, V> {
    /// The evaluator.
    pub inner: V,
    /// Raised on interruption.
    pub stop: &'s AtomicBool,
}

impl<Q, V: Evaluator<Q>> Evaluator<Q> for StopEval<'_, V> {
    fn evaluate(&mut self, table: &Q) -> Result<f64, EnvError> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(EnvError::Failed("interrupted".into()));
        }
        self.inner.evaluate(table)
    }
}

/// A task whose environments are [`StopEnv`]s (for the library's auxiliary
/// solver, which steps `task.env()`).
#[derive(Debug)]
pub struct Stoppable<'a, T> {
    /// The task.
    pub task: &'a T,
    /// Raised on interruption.
    pub stop: &'a AtomicBool,
}

impl<'a, T: Task> Task for Stoppable<'a, T> {
    type Observation = T::Observation;
    type Env = StopEnv<'a, T::Env>;
    type Q = T::Q;
    type Evaluator<'b>
        = T::Evaluator<'b>
    where
        Self: 'b;

    fn env(&self) -> Self::Env {
        StopEnv {
            env: self.task.env(),
            stop: self.stop,
        }
    }

    fn action_space(&self) -> &ActionSpace {
        self.task.action_space()
    }

    fn discount(&self) -> f64 {
        self.task.discount()
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> Self::Q {
        self.task.table(set, params)
    }

    fn evaluator(&self) -> Result<Self::Evaluator<'_>, action_transfer::error::RunError> {
        self.task.evaluator()
    }

    fn relevance_points(&self) -> Vec<Self::Observation> {
        self.task.relevance_points()
    }

    // Every method of the trait is forwarded, the provided ones too: a task
    // that overrides `learner` (the continuous-action task builds its own)
    // must learn the same under a stop flag.
    fn learner(&self, set: &ActionSet, params: &Valid<QLearning>) -> Result<QLearner<Self::Q>, ParamError> {
        self.task.learner(set, params)
    }
}

impl<T: Perturbable> Perturbable for Stoppable<'_, T> {
    type Fixed = T::Fixed;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<Self::Fixed, ParamError> {
        self.task.draw_fixed(phi, range, rng)
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        self.task.value_range()
    }

    fn check_rtp(&self, rtp: &AuxiliaryRtp) -> Result<(), ParamError> {
        self.task.check_rtp(rtp)
    }

    fn describe_rtp(&self, set: &mut ActionSet) {
        self.task.describe_rtp(set);
    }
}
