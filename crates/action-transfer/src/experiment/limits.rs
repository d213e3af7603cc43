//! Upper limits on sizes the user chooses, so that a typo (`runs =
//! 1000000000000`) is a clear error instead of hours of allocation.

use crate::error::{ConfigError, bail_config as bail};

/// Most worker threads (`--threads`); more gives no speed on any machine
/// this runs on and takes long to start.
pub const MAX_THREADS: usize = 256;
/// Most runs per curve (`--runs`, `runs`).
pub const MAX_RUNS: usize = 100_000;
/// Most episodes of one learning run (`--episodes`, `episodes`,
/// `auxiliary_solver.learner.episodes`).
pub const MAX_EPISODES: usize = 1_000_000_000;
/// Most checkpoints of one run (`episodes / checkpoint_every`).
pub const MAX_CHECKPOINTS: usize = 100_000;
/// Most stored curve points of a curve (runs x checkpoints), so that every
/// run of a curve fits in memory when the curves are averaged.
pub const MAX_POINTS: usize = 50_000_000;
/// Most steps of one episode (`steps_per_episode`, `horizon`).
pub const MAX_STEPS: usize = 1_000_000;
/// Most tilings of a tile coding over the action parameter (`tilings`);
/// the tilings over the state are at most
/// [`learn::MAX_TILINGS`](crate::learn::MAX_TILINGS).
pub const MAX_TILINGS: usize = 1_000;
/// Most tiles of a tile coding over the state, over all its tilings
/// (`state_tilings`, `state_tile_width`): tile indices are 32-bit. The
/// memory budget ([`super::memory`]) bounds the table they make besides.
pub const MAX_STATE_TILES: usize = u32::MAX as usize;
/// Most episodes that score one greedy policy of a Python environment
/// (`eval_episodes`).
pub const MAX_EVALUATION_EPISODES: usize = 100_000;
/// Most cells of a sweep's grid (the product of its axes' lengths),
/// checked before any cell is planned.
pub const MAX_SWEEP_CELLS: usize = 10_000;

/// Most seconds of exact solving a command may be given
/// (`--time-limit`; about 115 days).
pub const MAX_SOLVE_SECONDS: f64 = 1e7;

/// `value <= limit`, or an error naming the setting and the limit.
pub fn check_count(name: &str, value: usize, limit: usize) -> Result<(), ConfigError> {
    if value > limit {
        bail!("{name} is {value}; the limit is {limit}");
    }
    Ok(())
}

/// The checkpoints of a run and their product with the runs, both limited.
pub fn check_curve_size(runs: usize, episodes: usize, checkpoint_every: usize) -> Result<(), ConfigError> {
    let checkpoints = episodes / checkpoint_every.max(1);
    if checkpoints > MAX_CHECKPOINTS {
        bail!(
            "episodes / checkpoint_every is {checkpoints} checkpoints per run; the limit is {MAX_CHECKPOINTS} \
             (raise checkpoint_every)"
        );
    }
    let points = runs.saturating_mul(checkpoints + 1);
    if points > MAX_POINTS {
        bail!("runs x checkpoints is {points} curve points; the limit is {MAX_POINTS}");
    }
    Ok(())
}
