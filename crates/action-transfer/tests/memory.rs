//! The memory budget of a run (`experiment::memory`): what a job will hold
//! is estimated before anything is allocated, an estimate over the limit
//! is refused in one line, the estimate bounds what the job really
//! allocates (measured here by a counting allocator), and the state tile
//! count is computed with checked arithmetic.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use action_transfer::action_set::ActionSet;
use action_transfer::continuous_states::{
    ContinuousGridWorld, ContinuousOptions, ContinuousTask, Discretization,
};
use action_transfer::env::BoxSpace;
use action_transfer::experiment::config::Config;
use action_transfer::experiment::memory::{self, MemoryLimit};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::{QLearning, StateTiles, StateTiling, learning_curve};
use action_transfer::mdp::FiniteMdp;
use action_transfer::rng::stream;
use action_transfer::solve::SolveOptions;
use action_transfer::transfer::{
    AuxiliaryRtp, Readmission, Rtp, Solver, learn_auxiliary, readmitting_curve, rtp_exact,
};

// ------------------------------------------------ a counting allocator

/// Counts the bytes allocated on each thread, and their peak.
struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn count(delta: isize) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + delta;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

// SAFETY: every call is passed on to the system allocator unchanged; the
// counters only observe the sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            count(layout.size() as isize);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            count(layout.size() as isize);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) };
        count(-(layout.size() as isize));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            count(new_size as isize - layout.size() as isize);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// What `work` returns, and the most bytes it held at once on this thread
/// beyond what was held when it started.
fn peak<R>(work: impl FnOnce() -> R) -> (R, u128) {
    let start = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(start));
    let result = work();
    let top = PEAK.with(Cell::get);
    (result, (top - start).max(0) as u128)
}

// ------------------------------------------------------------ helpers

/// An open `rows x cols` map with the goal in its last cell.
fn open_map(rows: usize, cols: usize) -> String {
    let mut text = String::new();
    for r in 0..rows {
        let mut row = ".".repeat(cols);
        if r + 1 == rows {
            row.replace_range(cols - 1.., "G");
        }
        text.push_str(&row);
        text.push('\n');
    }
    text
}

fn mdp(text: &str) -> FiniteMdp {
    GridWorld::default()
        .compile(&Map::parse(text, false).unwrap())
        .unwrap()
        .0
}

fn continuous(text: &str) -> ContinuousTask {
    let world =
        ContinuousGridWorld::new(&Map::parse(text, false).unwrap(), ContinuousOptions::default()).unwrap();
    ContinuousTask::new(world, Discretization::default()).unwrap()
}

fn rtp(trials: usize) -> AuxiliaryRtp {
    AuxiliaryRtp {
        rtp: Rtp {
            trials,
            ..Rtp::paper()
        },
        clip_targets: false,
    }
}

const CONTINUOUS_CONFIG: &str = include_str!("../../../experiments/figure8-continuous.toml");

// -------------------------------------------------------------- tests

/// The runs the hostile pass found: each is refused under the default
/// limit from the sizes alone, without allocating anything like its size.
#[test]
fn the_reported_runs_are_refused_by_the_default_limit_without_allocating() {
    let big = mdp(&open_map(600, 600));
    let default = MemoryLimit::default();
    let annealed = QLearning::annealed(1_000_000);
    // RTP learned on a 600 x 600 map: 1 + 16 lanes + 12 tables of 59M values.
    let (refused, bytes) = peak(|| {
        memory::transfer(
            &big,
            Solver::QLearning,
            &annealed,
            Some(10),
            "the auxiliary run on big",
        )
        .unwrap()
        .check(default, "memory_limit")
    });
    let message = refused.unwrap_err().to_string();
    assert_eq!(
        message,
        "the auxiliary run on big needs about 7.3 GiB for 29 tables of 59,040,000 values and 10 fixed sets of \
         360,000 states; the limit is 4 GiB (memory_limit)"
    );
    assert!(bytes < 1 << 20, "the estimate allocated {bytes} bytes");
    // The exact form holds one trial at a time: 1,000 trials fit.
    let exact = memory::transfer(&big, Solver::Exact, &annealed, Some(1_000), "exact").unwrap();
    assert!(exact.check(default, "memory_limit").is_ok(), "{}", exact.needs());
    assert!(exact.bytes() < 64 << 20, "{}", exact.needs());
    // 1,000 perturbed copies of a 9M-weight tile-coded table.
    let task = continuous(&open_map(30, 30));
    let wide = QLearning {
        state_tiling: StateTiling {
            tilings: 8,
            tile_width: 1.0,
        },
        ..QLearning::annealed(100)
    };
    let (refused, bytes) = peak(|| memory::learned_auxiliary(&task, &wide, Some(1_000), "the run").unwrap());
    let tables = refused.tables();
    assert_eq!(tables.len(), 1, "{}", refused.needs());
    assert_eq!(tables[0].0, 1_001, "{}", refused.needs());
    assert!(tables[0].1 > 1_000_000, "{}", refused.needs());
    assert!(refused.check(default, "memory_limit").is_err());
    assert!(bytes < 1 << 20);
}

/// `state_tile_width` so fine that the tiles pass 2^32 (the count wrapped
/// in `u32` and indexed past the table) or make a 76 TB table: refused with
/// the key named, before anything is allocated.
#[test]
fn a_tile_count_beyond_32_bits_is_an_error_naming_the_key_not_a_panic() {
    let square = BoxSpace {
        low: vec![0.0, 0.0],
        high: vec![13.0, 13.0],
    };
    for (tilings, tile_width) in [
        (1, 0.0001983642578125),
        (64, 1e-4),
        (1, 1e-300),
        (64, f64::MIN_POSITIVE),
    ] {
        let tiling = StateTiling { tilings, tile_width };
        let (e, bytes) = peak(|| StateTiles::tile_counts(&tiling, &square, &[1.0, 1.0]).unwrap_err());
        assert_eq!(e.name, "state_tile_width", "{tilings} x {tile_width}");
        assert!(e.message.contains("the limit is 4294967295"), "{}", e.message);
        assert!(bytes < 1 << 16, "{bytes} bytes");
        let (built, bytes) = peak(|| StateTiles::try_with_units(&tiling, &square, &[1.0, 1.0]).map(|_| ()));
        assert_eq!(built.unwrap_err(), e);
        assert!(bytes < 1 << 16, "{bytes} bytes");
    }
    // The continuous experiment's own check: the key in its section.
    let task = continuous(&open_map(13, 13));
    let fine = QLearning {
        state_tiling: StateTiling {
            tilings: 1,
            tile_width: 0.0001983642578125,
        },
        ..QLearning::paper(10)
    };
    let e = memory::learning_run(&task, None, &fine, false, "a run").unwrap_err();
    assert_eq!(e.name, "state_tile_width");
    // A tiling within the limit counts exactly the tiles the tables get.
    for (tilings, tile_width) in [(1, 1.0), (8, 1.0), (3, 0.37), (64, 0.9)] {
        let tiling = StateTiling { tilings, tile_width };
        let tiles = StateTiles::new(&tiling, &square);
        let (first, all) = StateTiles::tile_counts(&tiling, &square, &[1.0, 1.0]).unwrap();
        assert_eq!((first * tilings, all), (all, tiles.n_tiles()));
    }
}

/// `learner.state_tilings = 65` named the wrong key (`learner.tilings`).
#[test]
fn the_state_tilings_limit_names_its_own_key() {
    for (key, expected) in [
        (
            "learner.state_tilings",
            "`learner.state_tilings`: must be 1 to 64, found 65",
        ),
        (
            "auxiliary_solver.learner.state_tilings",
            "`auxiliary_solver.learner.state_tilings`: must be 1 to 64, found 65",
        ),
    ] {
        let e = Config::parse(CONTINUOUS_CONFIG, &[(key.into(), "65".into())], "c.toml").unwrap_err();
        assert!(e.to_string().ends_with(expected), "{e}");
    }
    let e = Config::parse(
        CONTINUOUS_CONFIG,
        &[("learner.state_tile_width".into(), "0".into())],
        "c.toml",
    )
    .unwrap_err();
    assert!(e.to_string().contains("`learner.state_tile_width`"), "{e}");
}

/// A regular auxiliary run (no RTP) kept a side-by-side stack of eight
/// padding lanes beside the learner, eight tables that never learned.
#[test]
fn a_regular_auxiliary_run_holds_no_perturbed_tables() {
    let task = mdp(&open_map(60, 60));
    let table = task.n_states() * task.n_actions() * 4;
    let (result, bytes) = peak(|| {
        learn_auxiliary(
            &task,
            &QLearning::annealed(3),
            None,
            &mut stream(1, "t", 0),
            &mut |_| {},
        )
    });
    assert!(result.unwrap().perturbed.is_empty());
    assert!(
        bytes < 3 * table as u128,
        "a regular run held {bytes} bytes, {:.1} tables",
        bytes as f64 / table as f64
    );
}

/// Exact RTP drew every trial's F before solving any (20 bytes per state
/// per trial: about 7 MB per trial on a 600 x 600 map, all up front); each
/// is now drawn as its turn comes, and the set is the same.
#[test]
fn exact_rtp_holds_one_trial_at_a_time() {
    let task = mdp(&open_map(40, 40));
    let options = SolveOptions::default();
    let (one, one_bytes) = peak(|| {
        rtp_exact(
            &task,
            &Rtp {
                trials: 1,
                ..Rtp::paper()
            },
            options,
            &mut stream(2, "x", 0),
        )
    });
    let (many, many_bytes) = peak(|| {
        rtp_exact(
            &task,
            &Rtp {
                trials: 200,
                ..Rtp::paper()
            },
            options,
            &mut stream(2, "x", 0),
        )
    });
    // What each further trial adds (its set, over the actions) is far
    // below one F (20 bytes per state).
    let per_trial = task.n_states() as u128 * 20;
    let added = many_bytes.saturating_sub(one_bytes) / 199;
    assert!(
        added < per_trial / 4,
        "200 trials held {many_bytes} bytes, 1 trial {one_bytes}: {added} per trial, F is {per_trial}"
    );
    assert!(one.is_ok() && many.is_ok());
    // The draws are those of drawing every F first: the set of the same
    // seed is what `rtp_exact` gave before (its trials' sets, averaged,
    // from the same stream).
    let again = rtp_exact(
        &task,
        &Rtp {
            trials: 200,
            ..Rtp::paper()
        },
        options,
        &mut stream(2, "x", 0),
    )
    .unwrap();
    assert_eq!(again, many.unwrap());
}

/// The estimate bounds what a job allocates, and not by much: learned runs
/// with and without RTP over states and over tiles, and a learning run
/// with re-admission.
#[test]
fn the_estimate_bounds_what_a_job_really_holds() {
    let grid = mdp(&open_map(40, 40));
    let tiled = continuous(&open_map(20, 20));
    let annealed = QLearning::annealed(2);
    let eight = QLearning {
        state_tiling: StateTiling::default(),
        ..annealed.clone()
    };
    let check = |what: &str, estimate: u128, measured: u128| {
        assert!(
            estimate >= measured,
            "{what}: estimate {estimate} < measured {measured}"
        );
        assert!(
            estimate <= measured * 3 / 2 + (1 << 20),
            "{what}: estimate {estimate} far above measured {measured}"
        );
    };
    for trials in [None, Some(1), Some(10), Some(17)] {
        let wanted = trials.map(rtp);
        let estimate = memory::learned_auxiliary(&grid, &annealed, trials, "grid")
            .unwrap()
            .bytes();
        let (_, measured) = peak(|| {
            learn_auxiliary(
                &grid,
                &annealed,
                wanted.as_ref(),
                &mut stream(3, "g", 0),
                &mut |_| {},
            )
            .unwrap()
        });
        check(&format!("grid, {trials:?} trials"), estimate, measured);
        let estimate = memory::learned_auxiliary(&tiled, &eight, trials, "tiles")
            .unwrap()
            .bytes();
        let run = |t: &ContinuousTask| {
            let mut task = t.clone();
            if let Some(r) = &wanted {
                task.regions.rtp = r.rtp;
            }
            peak(|| {
                learn_auxiliary(
                    &task,
                    &eight,
                    wanted.as_ref(),
                    &mut stream(3, "c", 0),
                    &mut |_| {},
                )
                .unwrap()
            })
            .1
        };
        check(&format!("tiles, {trials:?} trials"), estimate, run(&tiled));
    }
    let paper = QLearning::paper(3);
    let set = ActionSet::full(grid.n_actions());
    let estimate = memory::learning_run(&grid, Some(set.len()), &paper, false, "run")
        .unwrap()
        .bytes();
    let (_, measured) = peak(|| learning_curve(&grid, &set, &paper, 1, &mut stream(4, "l", 0)).unwrap());
    check("a learning run", estimate, measured);
    let south = ActionSet::new((41..82).map(|a| (a, 1.0)).collect(), grid.n_actions()).unwrap();
    let estimate = memory::learning_run(&grid, Some(south.len()), &paper, true, "run")
        .unwrap()
        .bytes();
    let (_, measured) = peak(|| {
        readmitting_curve(
            &grid,
            &south,
            &paper,
            &Readmission::default(),
            1,
            &mut stream(4, "r", 0),
        )
        .unwrap()
    });
    check("a re-admitting run", estimate, measured);
}

/// `memory_limit` in a configuration: absent by default and then not
/// written, read in bytes or with a unit, stored and read back unchanged,
/// refused with its key when it cannot be a limit, and no part of the
/// auxiliary key.
#[test]
fn the_configuration_key_reads_back_and_changes_no_set() {
    let base = Config::parse(CONTINUOUS_CONFIG, &[], "c.toml").unwrap();
    assert!(base.memory_limit.is_default());
    assert!(!base.to_toml().contains("memory_limit"));
    for (given, bytes) in [
        ("\"8GiB\"", 8u64 << 30),
        ("8589934592", 8 << 30),
        ("\"3000000000\"", 3_000_000_000),
    ] {
        let c = Config::parse(
            CONTINUOUS_CONFIG,
            &[("memory_limit".into(), given.into())],
            "c.toml",
        )
        .unwrap();
        assert_eq!(c.memory_limit.bytes(), bytes, "{given}");
        assert!(c.to_toml().contains("memory_limit = "), "{given}");
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c, "{given}");
        assert_eq!(c.auxiliary_key(&[]), base.auxiliary_key(&[]), "{given}");
    }
    for bad in ["\"8GB\"", "0", "-1", "1.5", "true", "\"\"", "\"2PiB\""] {
        let e = Config::parse(
            CONTINUOUS_CONFIG,
            &[("memory_limit".into(), bad.into())],
            "c.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("c.toml: memory_limit: "), "{bad}: {e}");
        assert!(!e.contains('\n'), "{bad}: {e}");
    }
    let e = Config::parse(
        CONTINUOUS_CONFIG,
        &[("learner.memory_limit".into(), "1".into())],
        "c.toml",
    )
    .unwrap_err();
    assert!(e.to_string().contains("unknown key"), "{e}");
}
