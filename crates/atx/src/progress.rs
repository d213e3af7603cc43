//! Progress on stderr: bars on a terminal; when stderr is not a terminal (a
//! log file, a batch job) a plain line every few seconds; nothing with `-q`.
//!
//! The plain lines come every `ATX_PROGRESS_INTERVAL` seconds (default 5),
//! and a closing line when a phase that printed any ends.
//!
//! Progress never stops a run: a write that fails (stderr closed with its
//! pipe, terminal or ssh session, or a full disk) is ignored, here and in
//! indicatif's bars, which ignore their draw errors.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError, TryLockError};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress report for one phase of work.
pub(crate) struct Progress {
    inner: Inner,
    /// The time left as last estimated by the caller, and when: shown
    /// instead of the report's own rate-based estimate once set.
    eta: Eta,
}

/// An estimate of the time left made at an instant (counting down from it).
type Eta = Arc<Mutex<Option<(Instant, f64)>>>;

/// The seconds left by `eta` now, if it is set.
fn eta_now(eta: &Eta) -> Option<f64> {
    let guard = eta.lock().unwrap_or_else(PoisonError::into_inner);
    guard.map(|(at, seconds)| (seconds - at.elapsed().as_secs_f64()).max(0.0))
}

enum Inner {
    Bar(ProgressBar),
    Plain(Plain),
    Hidden,
}

/// Plain lines for logs.
struct Plain {
    message: String,
    total: u64,
    position: AtomicU64,
    started: Instant,
    interval: Duration,
    /// When the last line was printed, and whether any was.
    last: Mutex<(Instant, bool)>,
}

impl Plain {
    fn new(total: u64, message: &str) -> Self {
        let seconds = interval();
        let now = Instant::now();
        Self {
            message: message.to_string(),
            total,
            position: AtomicU64::new(0),
            started: now,
            interval: Duration::from_secs_f64(seconds),
            last: Mutex::new((now, false)),
        }
    }

    fn update(&self, position: u64, eta: &Eta) {
        self.position.store(position, Ordering::Relaxed);
        let mut last = match self.last.try_lock() {
            Ok(last) => last,
            // A thread that panicked while printing does not stop the others.
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => return, // another thread is printing
        };
        if last.0.elapsed() >= self.interval {
            *last = (Instant::now(), true);
            crate::io::stderr_line(&self.line(position, false, eta_now(eta)));
        }
    }

    fn line(&self, position: u64, done: bool, estimate: Option<f64>) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let percent = if self.total == 0 {
            100.0
        } else {
            100.0 * position as f64 / self.total as f64
        };
        let eta = match estimate {
            _ if done => String::new(),
            Some(rest) => format!(", eta {}", duration(rest)),
            None if position == 0 => String::new(),
            None => {
                let rest = elapsed * (self.total.saturating_sub(position)) as f64 / position as f64;
                format!(", eta {}", duration(rest))
            }
        };
        let state = if done { " done" } else { "" };
        format!(
            "atx: {}: {position}/{} ({percent:.0}%){state}, {} elapsed{eta}",
            self.message,
            self.total,
            duration(elapsed)
        )
    }

    fn finish(&self) {
        let printed = self.last.lock().unwrap_or_else(PoisonError::into_inner).1;
        if printed {
            crate::io::stderr_line(&self.line(self.position.load(Ordering::Relaxed), true, None));
        }
    }
}

/// Seconds between plain progress lines: `ATX_PROGRESS_INTERVAL`, or 5
/// (the experiments crate's, which the Python package reads too).
pub(crate) fn interval() -> f64 {
    action_transfer_experiments::io::progress_interval()
}

/// `42 s`, `3 min 05 s`, `1 h 02 min`.
fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// Which kind of report this process gives.
fn plain_or_bar() -> Option<bool> {
    if crate::io::quiet() {
        None
    } else {
        Some(std::io::stderr().is_terminal())
    }
}

impl Progress {
    /// A report of `total` steps labelled `message`.
    pub(crate) fn new(total: u64, message: &str) -> Self {
        let eta = Eta::default();
        let inner = match plain_or_bar() {
            None => Inner::Hidden,
            Some(false) => Inner::Plain(Plain::new(total, message)),
            Some(true) => Inner::Bar(Self::bar(total, message, ProgressDrawTarget::stderr(), &eta)),
        };
        Self { inner, eta }
    }

    fn bar(total: u64, message: &str, target: ProgressDrawTarget, eta: &Eta) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(total), target);
        let eta = eta.clone();
        bar.set_style(
            ProgressStyle::with_template("{msg:<28} [{bar:30}] {pos}/{len} ({elapsed}, eta {estimate})")
                .expect("a valid template")
                .with_key(
                    "estimate",
                    move |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                        let rest = eta_now(&eta).unwrap_or_else(|| state.eta().as_secs_f64());
                        let _ = write!(w, "{}", duration(rest));
                    },
                )
                .progress_chars("=> "),
        );
        bar.set_message(message.to_string());
        bar
    }

    /// A report shown with others in `group` (a bar on a terminal).
    pub(crate) fn in_group(group: &MultiProgress, total: u64, message: &str) -> Self {
        match plain_or_bar() {
            Some(true) => {
                // Hidden until the group draws it, so no stray first frame.
                let eta = Eta::default();
                let bar = Self::bar(total, message, ProgressDrawTarget::hidden(), &eta);
                Self {
                    inner: Inner::Bar(group.add(bar)),
                    eta,
                }
            }
            _ => Self::new(total, message),
        }
    }

    /// Advances by `n`.
    pub(crate) fn add(&self, n: u64) {
        match &self.inner {
            Inner::Bar(bar) => bar.inc(n),
            Inner::Plain(plain) => {
                let position = plain.position.fetch_add(n, Ordering::Relaxed) + n;
                plain.update(position, &self.eta);
            }
            Inner::Hidden => {}
        }
    }

    /// Sets the position.
    pub(crate) fn set(&self, position: u64) {
        match &self.inner {
            Inner::Bar(bar) => bar.set_position(position),
            Inner::Plain(plain) => plain.update(position, &self.eta),
            Inner::Hidden => {}
        }
    }

    /// Advances by one.
    pub(crate) fn inc(&self) {
        self.add(1);
    }

    /// Shows `seconds` (from now) as the time left, instead of the rate of
    /// this report's own steps; `None` goes back to that rate.
    pub(crate) fn set_eta(&self, seconds: Option<f64>) {
        *self.eta.lock().unwrap_or_else(PoisonError::into_inner) = seconds.map(|s| (Instant::now(), s));
        match &self.inner {
            Inner::Bar(bar) => bar.tick(),
            Inner::Plain(plain) => plain.update(plain.position.load(Ordering::Relaxed), &self.eta),
            Inner::Hidden => {}
        }
    }

    /// Completes the report (a bar stays on screen, full).
    pub(crate) fn finish(&self) {
        match &self.inner {
            Inner::Bar(bar) => bar.finish(),
            Inner::Plain(plain) => plain.finish(),
            Inner::Hidden => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_naturally() {
        assert_eq!(duration(42.4), "42 s");
        assert_eq!(duration(185.0), "3 min 05 s");
        assert_eq!(duration(3720.0), "1 h 02 min");
    }
}
