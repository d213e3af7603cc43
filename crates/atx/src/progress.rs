//! Progress bars on stderr, hidden when stderr is not a terminal.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar for one phase of work.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar of `total` steps labelled `message`.
    pub fn new(total: u64, message: &str) -> Self {
        Self::drawn_to(total, message, ProgressDrawTarget::stderr())
    }

    fn drawn_to(total: u64, message: &str, target: ProgressDrawTarget) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), target);
        bar.set_style(
            ProgressStyle::with_template("{msg:<28} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_message(message.to_string());
        Self { bar }
    }

    /// A bar shown with others in `group`.
    pub fn in_group(group: &MultiProgress, total: u64, message: &str) -> Self {
        // Hidden until the group draws it, so no stray first frame.
        let progress = Self::drawn_to(total, message, ProgressDrawTarget::hidden());
        Self {
            bar: group.add(progress.bar),
        }
    }

    /// Advances by `n`.
    pub fn add(&self, n: u64) {
        self.bar.inc(n);
    }

    /// Sets the position.
    pub fn set(&self, position: u64) {
        self.bar.set_position(position);
    }

    /// Advances by one.
    pub fn inc(&self) {
        self.bar.inc(1);
    }

    /// Completes the bar (it stays on screen, full).
    pub fn finish(&self) {
        self.bar.finish();
    }
}
