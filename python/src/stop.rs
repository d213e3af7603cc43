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
//!
//! The same machinery reports progress ([`Feedback`]): the wrappers count
//! the steps and episodes they pass, and a Python hook (the progress bar,
//! the user's callback) is called with them about every 100 ms, from the
//! polling loop of [`interruptible_with`] while Rust workers run, or from
//! the step itself when the environment is Python's (stepped on the calling
//! thread). A hook that asks to stop raises [`Feedback::halted`]; a hook
//! that raises stops the run and its exception propagates.
//!
//! No panic reaches Python as PyO3's `PanicException` (a `BaseException`,
//! which `except Exception` misses): every entry point runs its body under
//! [`guarded`] (its whole body is a closure given to it), which turns a panic into `RuntimeError:
//! learn: internal error: ...`; a worker's panic is resumed on the calling
//! thread for it; and a call into Python that raised `PanicException` (which
//! PyO3 resumes as a panic) comes back from [`calling`] as an error of the
//! call, naming it.

use std::any::Any;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use action_transfer::action_set::ActionSet;
use action_transfer::env::{Environment, Step, VectorEnvironment, VectorStep, VectorWrapper, Wrapper};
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
/// unwinding, to the entry point's [`guarded`].
pub fn catch<R>(f: impl FnOnce() -> R) -> Option<R> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => Some(r),
        Err(payload) if payload.is::<Interrupted>() => None,
        Err(payload) => std::panic::resume_unwind(payload),
    }
}

/// What a panic's payload says: its message (PyO3 resumes a
/// `PanicException` that a call into Python raised with its text).
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else if payload.is::<Interrupted>() {
        "a run was cancelled outside the code that ends it".into()
    } else {
        "a panic without a message".into()
    }
}

/// Runs `body`, an entry point's; a panic in it (a bug, or one PyO3
/// resumed from a `PanicException` that a call into Python raised) becomes
/// `RuntimeError: {call}: internal error: {message}`, never PyO3's
/// `PanicException` (a `BaseException`, which `except Exception` misses).
/// Every `#[pyfunction]` entry point's body is a closure given to it:
/// `crate::stop::guarded("learn", || { ... })`.
pub fn guarded<R>(call: &str, body: impl FnOnce() -> PyResult<R>) -> PyResult<R> {
    std::panic::catch_unwind(AssertUnwindSafe(body)).unwrap_or_else(|payload| {
        Err(PyRuntimeError::new_err(format!(
            "{call}: internal error: {}",
            panic_message(&*payload)
        )))
    })
}

/// Runs `call`, which calls into Python (an environment, a hook); a panic
/// in it (PyO3 resumes one when the Python code raised `PanicException`)
/// comes back as `RuntimeError: {what()}: internal error: {message}`, an
/// error of the call like any other, rather than unwinding through the run.
pub fn calling<R>(what: impl FnOnce() -> String, call: impl FnOnce() -> PyResult<R>) -> PyResult<R> {
    std::panic::catch_unwind(AssertUnwindSafe(call)).unwrap_or_else(|payload| {
        if payload.is::<Interrupted>() {
            std::panic::resume_unwind(payload);
        }
        Err(PyRuntimeError::new_err(format!(
            "{}: internal error: {}",
            what(),
            panic_message(&*payload)
        )))
    })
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
    interruptible_with(py, stop, &mut |_| Ok(()), work)
}

/// [`interruptible`], calling `tick` on this thread (with the interpreter)
/// after every wait of at most 50 ms; an error from `tick` is handled as a
/// signal's exception (`stop` is set and the error returned once `work` has
/// wound down). A panic of `work` (other than [`bail`]'s) is resumed on
/// this thread once the worker has ended, for the entry point's
/// [`guarded`].
pub fn interruptible_with<R: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    tick: &mut dyn FnMut(Python<'_>) -> PyResult<()>,
    work: impl FnOnce() -> R + Send,
) -> PyResult<R> {
    let done = (Mutex::new(false), Condvar::new());
    let outcome = std::thread::scope(|scope| {
        // The worker catches its own panic, which this thread resumes (for
        // the entry point's `guarded`) once the worker has ended.
        let worker = scope.spawn(|| {
            let result = std::panic::catch_unwind(AssertUnwindSafe(work));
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
                && let Err(e) = py.check_signals().and_then(|()| tick(py))
            {
                stop.store(true, Ordering::Relaxed);
                interrupted = Some(e);
            }
        }
        let result = worker.join().unwrap_or_else(|payload| Err(payload));
        (interrupted, result)
    });
    match outcome {
        (_, Err(payload)) if !payload.is::<Interrupted>() => std::panic::resume_unwind(payload),
        (Some(e), _) => Err(e),
        (None, Ok(result)) => Ok(result),
        (None, Err(_)) => Err(PyRuntimeError::new_err("the run was cancelled")),
    }
}

/// Steps a [`StopEnv`] counts before adding them to its [`Feedback`] (one
/// shared atomic add per this many steps, not one per step).
const FLUSH_EVERY: u64 = 256;

/// How often the hook of a [`Feedback`] is called.
pub const REPORT_EVERY: Duration = Duration::from_millis(100);

/// Progress of a run and the Python hook it is reported to (see the module
/// docs).
#[derive(Debug)]
pub struct Feedback {
    /// Environment steps taken so far, over all runs (a worker's last few
    /// hundred may not have been added yet).
    pub steps: AtomicU64,
    /// Episodes started so far, over all runs.
    pub episodes: AtomicU64,
    /// Runs finished so far.
    pub runs_done: AtomicU64,
    /// Raised when the hook returned `False`: learning ends at the next
    /// episode boundary.
    pub halted: AtomicBool,
    /// Whether a halt must cancel the run (a run that cannot end early with
    /// a result, such as the auxiliary solver's): then `halted` also raises
    /// the stop flag.
    cancel_on_halt: bool,
    /// Called with the statistics dict; returns whether to go on.
    hook: Option<Py<PyAny>>,
    /// Whether the environment is stepped on the calling thread, so that
    /// [`StopEnv::step`] may call the hook itself.
    inline: bool,
    start: Instant,
    next: Mutex<Instant>,
    /// The exception the hook raised.
    error: Mutex<Option<PyErr>>,
}

impl Feedback {
    /// Feedback to `hook` (None: counting only); `inline` when the
    /// environment is stepped on the calling thread; `cancel_on_halt` when
    /// the run cannot end early with a result.
    pub fn new(hook: Option<Py<PyAny>>, inline: bool, cancel_on_halt: bool) -> Self {
        let start = Instant::now();
        Self {
            steps: AtomicU64::new(0),
            episodes: AtomicU64::new(0),
            runs_done: AtomicU64::new(0),
            halted: AtomicBool::new(false),
            cancel_on_halt,
            hook,
            inline,
            start,
            next: Mutex::new(start),
            error: Mutex::new(None),
        }
    }

    /// Whether there is a hook to report to.
    pub fn active(&self) -> bool {
        self.hook.is_some()
    }

    /// Whether the hook asked to stop.
    pub fn is_halted(&self) -> bool {
        self.halted.load(Ordering::Relaxed)
    }

    /// Takes the exception the hook raised, if any.
    pub fn take_error(&self) -> Option<PyErr> {
        self.error.lock().expect("not poisoned").take()
    }

    /// Calls the hook if [`REPORT_EVERY`] has passed since the last call (or
    /// if `force`), with `{"steps", "episodes", "elapsed", "run"}`; a
    /// `False` answer raises `halted` (and `stop` if the run must be
    /// cancelled). An exception from the hook is returned.
    pub fn report(&self, py: Python<'_>, run: u64, stop: &AtomicBool, force: bool) -> PyResult<()> {
        let Some(hook) = &self.hook else {
            return Ok(());
        };
        let now = Instant::now();
        {
            let mut next = self.next.lock().expect("not poisoned");
            if !force && now < *next {
                return Ok(());
            }
            *next = now + REPORT_EVERY;
        }
        let stats = pyo3::types::PyDict::new(py);
        stats.set_item("steps", self.steps.load(Ordering::Relaxed))?;
        stats.set_item("episodes", self.episodes.load(Ordering::Relaxed))?;
        stats.set_item("elapsed", (now - self.start).as_secs_f64())?;
        stats.set_item("run", run)?;
        let go_on: bool = calling(|| "callback".into(), || hook.bind(py).call1((stats,))?.extract())?;
        if !go_on {
            self.halted.store(true, Ordering::Relaxed);
            if self.cancel_on_halt {
                stop.store(true, Ordering::Relaxed);
            }
        }
        Ok(())
    }

    /// [`Feedback::report`] from an environment stepped on the calling
    /// thread: an exception is kept and stops the run.
    fn report_inline(&self, run: u64, stop: &AtomicBool) {
        if Instant::now() < *self.next.lock().expect("not poisoned") {
            return;
        }
        if let Err(e) = Python::attach(|py| self.report(py, run, stop, false)) {
            self.error.lock().expect("not poisoned").get_or_insert(e);
            stop.store(true, Ordering::Relaxed);
        }
    }
}

/// An environment whose `reset` cancels the run ([`bail`]) once `stop` is
/// set, and that counts its steps and episodes into a [`Feedback`].
#[derive(Debug, Clone)]
pub struct StopEnv<'s, E> {
    /// The environment.
    pub env: E,
    /// Raised on interruption.
    pub stop: &'s AtomicBool,
    /// Where steps and episodes are counted, if anywhere.
    pub feedback: Option<&'s Feedback>,
    /// Steps not yet added to `feedback`.
    pub pending: u64,
    /// The run's index, for the hook's statistics.
    pub run: u64,
    /// `feedback`, set aside while a learned policy is rolled out after
    /// learning ([`Environment::evaluating`]): those steps are not the
    /// run's, and the hook is not called for them.
    held: Option<&'s Feedback>,
}

impl<'s, E> StopEnv<'s, E> {
    /// `env`, stopped by `stop`, counted into `feedback` as run `run`.
    pub fn new(env: E, stop: &'s AtomicBool, feedback: Option<&'s Feedback>, run: u64) -> Self {
        Self {
            env,
            stop,
            feedback,
            pending: 0,
            run,
            held: None,
        }
    }

    /// Sets `feedback` aside while evaluating (`on`), and back after.
    fn set_evaluating(&mut self, on: bool) {
        if on {
            if let Some(f) = self.feedback.take() {
                self.flush(f);
                self.held = Some(f);
            }
        } else if let Some(f) = self.held.take() {
            self.feedback = Some(f);
        }
    }

    fn flush(&mut self, f: &Feedback) {
        f.steps.fetch_add(self.pending, Ordering::Relaxed);
        self.pending = 0;
    }
}

impl<E> Drop for StopEnv<'_, E> {
    fn drop(&mut self) {
        if let Some(f) = self.feedback {
            self.flush(f);
        }
    }
}

impl<E: Environment> Wrapper for StopEnv<'_, E> {
    type Inner = E;

    fn inner(&self) -> &E {
        &self.env
    }

    fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    fn wrap_reset(&mut self, rng: &mut Stream) -> (E::Observation, E::Info) {
        if self.stop.load(Ordering::Relaxed) {
            bail();
        }
        if let Some(f) = self.feedback {
            self.flush(f);
        }
        self.count_episodes(1);
        self.env.reset(rng)
    }

    #[inline]
    fn wrap_step(&mut self, action: usize, rng: &mut Stream) -> Step<E::Observation, E::Info> {
        if let Some(f) = self.feedback {
            self.pending += 1;
            if f.inline {
                self.flush(f);
                if f.active() {
                    f.report_inline(self.run, self.stop);
                }
            } else if self.pending >= FLUSH_EVERY {
                self.flush(f);
            }
        }
        self.env.step(action, rng)
    }

    fn wrap_evaluating(&mut self, on: bool) {
        self.set_evaluating(on);
        self.env.evaluating(on);
    }
}

impl<E: VectorEnvironment> VectorWrapper for StopEnv<'_, E> {
    type Inner = E;

    fn inner(&self) -> &E {
        &self.env
    }

    fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    fn wrap_reset(&mut self, rng: &mut Stream) -> Vec<E::Observation> {
        let first = self.env.reset(rng);
        self.count_episodes(first.len());
        first
    }

    /// Counts the batch's steps (and the episodes its copies started by
    /// themselves), reports, and cancels the run once `stop` is set.
    fn wrap_step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<E::Observation>> {
        if self.stop.load(Ordering::Relaxed) {
            bail();
        }
        let steps = self.env.step(actions, rng);
        self.count_episodes(steps.iter().filter(|s| s.restart.is_some()).count());
        if let Some(f) = self.feedback {
            self.pending += steps.len() as u64;
            self.flush(f);
            if f.inline && f.active() {
                f.report_inline(self.run, self.stop);
            }
        }
        steps
    }

    fn wrap_restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<E::Observation>> {
        self.count_episodes(which.iter().filter(|&&w| w).count());
        self.env.restart(which, rng)
    }

    fn wrap_evaluating(&mut self, on: bool) {
        self.set_evaluating(on);
        self.env.evaluating(on);
    }
}

impl<E> StopEnv<'_, E> {
    fn count_episodes(&self, started: usize) {
        if let Some(f) = self.feedback {
            f.episodes.fetch_add(started as u64, Ordering::Relaxed);
        }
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

    fn last_success(&self) -> Option<f64> {
        self.inner.last_success()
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
    /// Where the environments count their steps, if anywhere.
    pub feedback: Option<&'a Feedback>,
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
        StopEnv::new(self.task.env(), self.stop, self.feedback, 0)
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

    fn terminates(&self) -> bool {
        self.task.terminates()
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
