//! The worker pool of a command (`--threads`).

use anyhow::{Result, anyhow};

/// Checks `--threads` (at least 1, at most [`MAX_THREADS`](action_transfer::experiment::limits::MAX_THREADS)).
pub(crate) fn check_threads(threads: Option<usize>) -> Result<()> {
    match threads {
        Some(0) => Err(anyhow!("--threads must be at least 1")),
        Some(n) => Ok(action_transfer::experiment::limits::check_count(
            "--threads",
            n,
            action_transfer::experiment::limits::MAX_THREADS,
        )?),
        None => Ok(()),
    }
}

/// Runs `f` on a pool of `threads` workers (all cores if `None`).
pub(crate) fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    check_threads(threads)?;
    match threads {
        None => Ok(f()),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new().num_threads(n).build()?.install(f)),
    }
}
