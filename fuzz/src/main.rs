//! `atx-fuzz`: a mutation fuzzer for atx's readers, on the stable toolchain.
//!
//! It mutates a seed corpus (the shipped maps and configurations, the files
//! in `fuzz/corpus/`, a JSON export of a small map, and the files of a small
//! results directory made at start) with a seeded random generator and feeds
//! every mutant to one of seven targets:
//!
//! - `map`: `Map::parse` and compiling the grid world;
//! - `json`: `Problem::parse` (JSON MDPs, and anything else as a map), then
//!   a bounded solve of what it accepts;
//! - `config`: `Config::parse` of a mutated configuration file;
//! - `set`: a mutated `--set KEY=VALUE` on the shipped configuration, and
//!   `--shard I/N`;
//! - `results`: a results directory with one mutated file, read as
//!   `--resume` and `merge` read it (config, manifest, maps, sets, runs);
//! - `sweep`: a mutated sweep file (`atx sweep --config`), read, checked
//!   and planned into cells as `atx sweep` does before it writes anything;
//! - `grid`: mutated `--grid KEY=V1,V2,...` items (one per line; a line
//!   `--set KEY=VALUE` is a `--set`), planned the same way on the shipped
//!   configuration;
//! - `actions`: a mutated action-set file (`atx learn --actions`, `sets/*.json`),
//!   read over the grid world's 164 actions and over a plain space of
//!   [`BIG_SPACE`] actions, from the committed sets and a set of every one of
//!   those actions (several megabytes: sets at size); an accepted set must
//!   read back equal from the JSON it writes;
//! - `tiles`: mutated `--set KEY=VALUE` lines (one per line) over the
//!   continuous-state tile coding's keys and the memory limit, on the
//!   shipped continuous-state configuration, read and checked as `atx
//!   figure8 --continuous` does before it writes anything: the tasks
//!   loaded and the largest job's memory counted against `memory_limit`.
//!
//! Panics are caught with `catch_unwind` and the input is saved under the
//! findings folder; an input running longer than `--hang-seconds` is saved
//! and ends the run. Exit status 1 if anything was found. Inputs are capped
//! at `--max-len` bytes, and the library's size limits keep allocations
//! bounded, so a mutant cannot abort the process by exhausting memory.

use std::fs;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::Shard;
use action_transfer::experiment::config::Config;
use action_transfer::experiment::overrides::parse_sets;
use action_transfer::experiment::{parse_manifest, parse_run, sha256_hex};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::mdp::ActionSpace;
use action_transfer::problem::Problem;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer_experiments::figure8;
use action_transfer_experiments::figure8::resume_experiment;
use action_transfer_experiments::figure8::shipped::{CONTINUOUS_CONFIG, ConfigSource, DEFAULT_CONFIG};
use action_transfer_experiments::sweep;
use anyhow::{Context, Result};
use clap::Parser;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Command line.
#[derive(Debug, Parser)]
#[command(name = "atx-fuzz", about = "Mutation fuzzer for atx's readers")]
struct Args {
    /// How long to run, in seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Seed of the mutation stream (a run is reproducible given the seed and
    /// the number of inputs, not the time).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many inputs (default: run for --seconds).
    #[arg(long)]
    inputs: Option<u64>,
    /// Targets to fuzz, comma-separated: map, json, config, set, results,
    /// sweep, grid, actions, tiles.
    #[arg(long, default_value = "map,json,config,set,results,sweep,grid,actions,tiles")]
    targets: String,
    /// Largest mutated input, in bytes (`actions` inputs may reach 16 MiB,
    /// to read sets at size).
    #[arg(long, default_value_t = 65_536)]
    max_len: usize,
    /// An input running longer than this is a hang.
    #[arg(long, default_value_t = 10.0)]
    hang_seconds: f64,
    /// Where findings are saved.
    #[arg(long, default_value = "target/fuzz-findings")]
    findings: PathBuf,
}

const TARGETS: [&str; 9] = [
    "map", "json", "config", "set", "results", "sweep", "grid", "actions", "tiles",
];

/// Seeds of the `tiles` target: the continuous-state tile coding's keys
/// (and what sizes its tables), one `KEY=VALUE` a line.
const TILE_KEYS: &[&str] = &[
    "learner.state_tilings=8",
    "learner.state_tile_width=1.0",
    "auxiliary_solver.learner.state_tilings=1",
    "auxiliary_solver.learner.state_tile_width=1.0",
    "learner.state_tilings=64\nlearner.state_tile_width=0.0001",
    "learner.state_tilings=1\nlearner.state_tile_width=0.0001983642578125",
    "continuous.regions_per_cell=1",
    "continuous.points_per_cell=1",
    "rtp.trials=10",
    "memory_limit=\"8GiB\"",
    "memory_limit=1000000",
];

/// Actions of the plain space the large action-set seed is over.
const BIG_SPACE: usize = 200_000;

/// Largest mutated action-set input (the large seed is about 7 MB).
const BIG_INPUT: usize = 16 << 20;

/// Per-target counts.
#[derive(Default, Clone)]
struct Tally {
    inputs: u64,
    accepted: u64,
    panics: u64,
    slowest: Duration,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(true) => std::process::ExitCode::SUCCESS,
        Ok(false) => std::process::ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(args: Args) -> Result<bool> {
    let targets: Vec<&str> = args.targets.split(',').map(str::trim).collect();
    if let Some(bad) = targets.iter().find(|t| !TARGETS.contains(t)) {
        anyhow::bail!("unknown target {bad:?}; targets are {}", TARGETS.join(", "));
    }
    atx::io::set_quiet(true);
    let corpus = Corpus::load()?;
    let results = ResultsDir::make()?;
    let sweeps = SweepDir::make()?;
    fs::create_dir_all(&args.findings)?;

    // Panics are expected to be caught and counted: keep their messages
    // short and out of the way.
    let panicked_at = Arc::new(Mutex::new(String::new()));
    {
        let slot = Arc::clone(&panicked_at);
        std::panic::set_hook(Box::new(move |info| {
            *slot.lock().unwrap_or_else(|e| e.into_inner()) = info.to_string();
        }));
    }

    // A watchdog: the current input and when it started.
    let current: Arc<Mutex<(String, Vec<u8>)>> = Arc::new(Mutex::new((String::new(), Vec::new())));
    let started_ns = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let clock = Instant::now();
    {
        let (current, started_ns, done) = (Arc::clone(&current), Arc::clone(&started_ns), Arc::clone(&done));
        let findings = args.findings.clone();
        let limit = Duration::from_secs_f64(args.hang_seconds);
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let start = started_ns.load(Ordering::Relaxed);
                if start != 0 && clock.elapsed().saturating_sub(Duration::from_nanos(start)) > limit {
                    let (target, input) = current.lock().map(|c| c.clone()).unwrap_or_default();
                    let path = findings.join(format!("hang-{target}.bin"));
                    let _ = fs::write(&path, &input);
                    eprintln!(
                        "atx-fuzz: HANG: a {target} input ran over {:.0} s; saved to {}",
                        limit.as_secs_f64(),
                        path.display()
                    );
                    std::process::exit(2);
                }
            }
        });
    }

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(args.seed);
    let mut tallies = vec![Tally::default(); TARGETS.len()];
    let deadline = Duration::from_secs_f64(args.seconds);
    let mut total = 0u64;
    let mut last_report = Instant::now();
    loop {
        if args.inputs.map_or(clock.elapsed() >= deadline, |n| total >= n) {
            break;
        }
        let target = targets[rng.random_range(0..targets.len())];
        let t = TARGETS.iter().position(|x| *x == target).expect("a known target");
        let input = corpus.mutant(target, &results, &mut rng, args.max_len);
        *current.lock().unwrap_or_else(|e| e.into_inner()) = (target.to_string(), input.bytes.clone());
        started_ns.store(clock.elapsed().as_nanos() as u64 + 1, Ordering::Relaxed);
        let began = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| feed(target, &input, &results, &sweeps)));
        let took = began.elapsed();
        started_ns.store(0, Ordering::Relaxed);
        let tally = &mut tallies[t];
        tally.inputs += 1;
        tally.slowest = tally.slowest.max(took);
        total += 1;
        match outcome {
            Ok(true) => tally.accepted += 1,
            Ok(false) => {}
            Err(_) => {
                tally.panics += 1;
                let path = args.findings.join(format!("panic-{target}-{}.bin", tally.panics));
                fs::write(&path, &input.bytes)?;
                let message = panicked_at.lock().map(|m| m.clone()).unwrap_or_default();
                eprintln!(
                    "atx-fuzz: PANIC in {target} ({}): {message}; input saved to {}",
                    input.note,
                    path.display()
                );
            }
        }
        if last_report.elapsed() >= Duration::from_secs(10) {
            last_report = Instant::now();
            eprintln!(
                "atx-fuzz: {total} inputs, {:.0}/s, {} panics",
                total as f64 / clock.elapsed().as_secs_f64(),
                tallies.iter().map(|t| t.panics).sum::<u64>()
            );
        }
    }
    done.store(true, Ordering::Relaxed);
    let elapsed = clock.elapsed().as_secs_f64();
    println!("target   inputs   accepted  panics  slowest");
    for (name, t) in TARGETS.iter().zip(&tallies) {
        if t.inputs > 0 {
            println!(
                "{name:<8} {:>8} {:>10} {:>7}  {:.1} ms",
                t.inputs,
                t.accepted,
                t.panics,
                t.slowest.as_secs_f64() * 1e3
            );
        }
    }
    let panics: u64 = tallies.iter().map(|t| t.panics).sum();
    println!(
        "total    {total:>8} inputs in {elapsed:.1} s = {:.0} inputs/s; {panics} panics, 0 hangs (limit {} s)",
        total as f64 / elapsed,
        args.hang_seconds
    );
    Ok(panics == 0)
}

/// One mutated input and what it was made from.
struct Input {
    bytes: Vec<u8>,
    /// For `results`: the file of the results directory it replaces, and
    /// whether the manifest is updated to match it.
    file: Option<(String, bool)>,
    note: String,
}

/// Runs one target on one input; `true` if the input was accepted.
fn feed(target: &str, input: &Input, results: &ResultsDir, sweeps: &SweepDir) -> bool {
    let text = String::from_utf8_lossy(&input.bytes);
    match target {
        "map" => match Map::parse(&text, input.bytes.len().is_multiple_of(2)) {
            Ok(map) => GridWorld::default().compile(&map).is_ok(),
            Err(e) => {
                let _ = e.to_string();
                false
            }
        },
        "json" => match Problem::parse(&text, false, &GridWorld::default()) {
            Ok(problem) => {
                solve_bounded(&problem);
                let _ = problem.to_document();
                true
            }
            Err(e) => {
                let _ = e.to_string();
                false
            }
        },
        "config" => Config::parse(&text, &[], "fuzz").map(|c| c.to_toml()).is_ok(),
        "set" => {
            let _ = Shard::parse(&text);
            match text.split_once('=') {
                Some((k, v)) => {
                    let overrides = [(k.trim().to_string(), v.trim().to_string())];
                    Config::parse(DEFAULT_CONFIG, &overrides, "fuzz").is_ok()
                }
                None => false,
            }
        }
        "results" => results.read_with(input).unwrap_or(false),
        "tiles" => check_tiles(&text),
        "actions" => {
            let [grid, plain] = corpus_spaces();
            read_set(&input.bytes, grid) | read_set(&input.bytes, plain)
        }
        "sweep" => sweeps.plan_file(&input.bytes).is_ok(),
        "grid" => {
            let (mut grid, mut set) = (Vec::new(), Vec::new());
            for line in text.lines() {
                match line.strip_prefix("--set ") {
                    Some(item) => set.push(item.to_string()),
                    None => grid.push(line.to_string()),
                }
            }
            SweepDir::request(None, grid, &set, input.bytes.len() % 2 == 1)
                .and_then(|request| sweep::plan(&request))
                .is_ok()
        }
        _ => unreachable!("a known target"),
    }
}

/// Reads `text`'s `KEY=VALUE` lines as `--set`s of `atx figure8
/// --continuous` on the shipped configuration and checks the experiment
/// as it does before writing anything; `true` if it would run.
fn check_tiles(text: &str) -> bool {
    let path = repo().join("experiments/figure8-continuous.toml");
    let overrides: Vec<(String, String)> = text
        .lines()
        .filter_map(|line| line.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let source = ConfigSource::File(path.clone());
    match Config::parse(CONTINUOUS_CONFIG, &overrides, &path.display().to_string()) {
        Ok(config) => figure8::check_new(&config, &source)
            .map_err(|e| e.to_string())
            .is_ok(),
        Err(e) => {
            let _ = e.to_string();
            false
        }
    }
}

/// The two spaces action sets are read over: the grid world's and a plain
/// one of [`BIG_SPACE`] actions.
fn corpus_spaces() -> &'static [ActionSpace; 2] {
    static SPACES: std::sync::OnceLock<[ActionSpace; 2]> = std::sync::OnceLock::new();
    SPACES.get_or_init(|| {
        let labels = (0..BIG_SPACE).map(|a| format!("a{a}")).collect();
        [GridWorld::default().action_space(), ActionSpace::plain(labels)]
    })
}

/// Reads an action set as `atx learn --actions` does; an accepted set must
/// read back equal from the JSON it writes (a panic otherwise: a finding).
fn read_set(bytes: &[u8], space: &ActionSpace) -> bool {
    match ActionSet::from_json_slice(bytes, space) {
        Ok(set) => {
            let text = serde_json::to_vec(&set.to_json(space)).expect("a set serialises");
            let again = ActionSet::from_json_slice(&text, space)
                .unwrap_or_else(|e| panic!("a set it accepted does not read back: {e}"));
            assert!(again == set, "a set it accepted reads back different");
            true
        }
        Err(e) => {
            let _ = e.to_string();
            false
        }
    }
}

/// What the commands do with an accepted MDP, within a bounded effort.
fn solve_bounded(problem: &Problem) {
    let mdp = &problem.mdp;
    if mdp.n_states().saturating_mul(mdp.n_actions()) > 100_000 {
        return;
    }
    let options = SolveOptions {
        tolerance: 1e-6,
        max_sweeps: 200,
        ..SolveOptions::default()
    };
    let optimal = OptimalSolution::solve(mdp, Restriction::default(), options);
    let set = ActionSet::of_policy(mdp, &optimal.policy);
    let _ = set.to_json(mdp.actions());
    let _ = optimal.solution.average_value();
}

// ----------------------------------------------------------------- corpus

struct Corpus {
    maps: Vec<Vec<u8>>,
    json: Vec<Vec<u8>>,
    configs: Vec<Vec<u8>>,
    sets: Vec<Vec<u8>>,
    sweeps: Vec<Vec<u8>>,
    grids: Vec<Vec<u8>>,
    /// Action sets: the committed ones (grid world) and one at size.
    action_sets: Vec<Vec<u8>>,
    /// `--set` lines of the continuous-state tile coding.
    tiles: Vec<Vec<u8>>,
    /// Everything, for splicing across kinds.
    all: Vec<Vec<u8>>,
}

impl Corpus {
    fn load() -> Result<Self> {
        let root = repo();
        let read_dir = |dir: &Path| -> Result<Vec<Vec<u8>>> {
            let mut files: Vec<PathBuf> = fs::read_dir(dir)
                .with_context(|| format!("cannot read {}", dir.display()))?
                .map(|e| e.map(|e| e.path()))
                .collect::<std::io::Result<_>>()?;
            files.sort();
            files
                .iter()
                .filter(|p| p.is_file())
                .map(|p| fs::read(p).with_context(|| format!("cannot read {}", p.display())))
                .collect()
        };
        let mut maps = read_dir(&root.join("maps"))?;
        maps.extend(read_dir(&root.join("fuzz/corpus/map"))?);
        let mut json = read_dir(&root.join("fuzz/corpus/json"))?;
        // A JSON export of a small map, with structure and transitions.
        let small = Problem::from_map("..G\n.~.\n...\n", false, &GridWorld::default())?;
        json.push(serde_json::to_vec_pretty(&small.to_document())?);
        let mut configs = read_dir(&root.join("experiments"))?;
        configs.extend(read_dir(&root.join("fuzz/corpus/config"))?);
        let sets: Vec<Vec<u8>> = lines_of(&read_dir(&root.join("fuzz/corpus/set"))?)
            .into_iter()
            .chain(["0/2", "1/3", "3/2", " 0 / 1 "].map(|s| s.as_bytes().to_vec()))
            .collect();
        let mut sweeps = vec![fs::read(root.join("experiments/sweep.toml"))?];
        sweeps.extend(read_dir(&root.join("fuzz/corpus/sweep"))?);
        // Grid seeds: each line alone, and each file whole (several axes).
        let grid_files = read_dir(&root.join("fuzz/corpus/grid"))?;
        let mut grids = lines_of(&grid_files);
        grids.extend(grid_files);
        let mut action_sets = read_dir(&root.join("docs/figure8/sets"))?;
        // A set of every action of the plain space, relevances uneven.
        let weighted = (0..BIG_SPACE).map(|a| (a, 1.0 + (a % 7) as f64)).collect();
        let big = ActionSet::new(weighted, BIG_SPACE)?;
        action_sets.push(serde_json::to_vec(&big.to_json(&corpus_spaces()[1]))?);
        let all = maps
            .iter()
            .chain(&json)
            .chain(&configs)
            .chain(&sets)
            .chain(&sweeps)
            .chain(&grids)
            .cloned()
            .collect();
        Ok(Self {
            maps,
            json,
            configs,
            sets,
            sweeps,
            grids,
            action_sets,
            tiles: TILE_KEYS.iter().map(|k| k.as_bytes().to_vec()).collect(),
            all,
        })
    }

    fn mutant(
        &self,
        target: &str,
        results: &ResultsDir,
        rng: &mut Xoshiro256PlusPlus,
        max_len: usize,
    ) -> Input {
        let pick =
            |rng: &mut Xoshiro256PlusPlus, pool: &[Vec<u8>]| pool[rng.random_range(0..pool.len())].clone();
        let (seed, file) = match target {
            "map" => (pick(rng, &self.maps), None),
            // JSON seeds mostly, maps sometimes (the reader tells them apart).
            "json" if rng.random_bool(0.8) => (pick(rng, &self.json), None),
            "json" => (pick(rng, &self.maps), None),
            "config" => (pick(rng, &self.configs), None),
            "set" => (pick(rng, &self.sets), None),
            "sweep" => (pick(rng, &self.sweeps), None),
            "grid" => (pick(rng, &self.grids), None),
            "tiles" => (pick(rng, &self.tiles), None),
            // The large seed a tenth of the time: each input copies it.
            "actions" if rng.random_bool(0.9) => {
                let small = &self.action_sets[..self.action_sets.len() - 1];
                (pick(rng, small), None)
            }
            "actions" => (self.action_sets.last().expect("the large set").clone(), None),
            _ => {
                let (name, bytes) = &results.files[rng.random_range(0..results.files.len())];
                (bytes.clone(), Some((name.clone(), rng.random_bool(0.5))))
            }
        };
        // Mostly one or two edits, so that many mutants still parse.
        let rounds = if rng.random_bool(0.6) {
            1 + rng.random_range(0..2)
        } else {
            1 + rng.random_range(0..8)
        };
        let max_len = if target == "actions" {
            max_len.max(BIG_INPUT)
        } else {
            max_len
        };
        let mut bytes = seed;
        for _ in 0..rounds {
            mutate(&mut bytes, rng, &self.all, max_len);
        }
        let note = match &file {
            Some((name, synced)) => format!("{name}, manifest {}", if *synced { "updated" } else { "kept" }),
            None => format!("{rounds} mutations"),
        };
        Input { bytes, file, note }
    }
}

/// Tokens that tend to reach corners of the parsers.
const TOKENS: &[&str] = &[
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "\"",
    "=",
    "\n",
    "\r\n",
    "\u{feff}",
    "#",
    "G",
    "~",
    ".",
    " ",
    "0",
    "-1",
    "1e308",
    "-1e308",
    "NaN",
    "inf",
    "1e-320",
    "4294967296",
    "18446744073709551615",
    "-0",
    "0.5",
    "true",
    "null",
    "\"grid\": {\"rows\": 100000, \"cols\": 100000}",
    "[[]]",
    "[[[0, 1.0]]]",
    "episode,value\n",
    "runs = ",
    "[learner]",
    "phi = ",
    "[grid]",
    "[set]",
    "config = ",
    "\"rtp.phi\" = [",
    "learner.tile_width=",
    "\\u0000",
    "\u{0}",
    "\u{7f}",
    "é",
    "\u{10ffff}",
];

/// One random edit of `bytes`, keeping it at most `max_len` long.
fn mutate(bytes: &mut Vec<u8>, rng: &mut Xoshiro256PlusPlus, all: &[Vec<u8>], max_len: usize) {
    let len = bytes.len();
    let at = |rng: &mut Xoshiro256PlusPlus, n: usize| if n == 0 { 0 } else { rng.random_range(0..=n) };
    match rng.random_range(0..9) {
        0 if len > 0 => {
            let i = rng.random_range(0..len);
            bytes[i] ^= 1 << rng.random_range(0..8);
        }
        1 if len > 0 => {
            // Half the time a byte the formats use, so that mutants still parse.
            const ALPHABET: &[u8] = b".#~G\n0123456789-.e,:[]{}\" ";
            let i = rng.random_range(0..len);
            bytes[i] = if rng.random_bool(0.5) {
                ALPHABET[rng.random_range(0..ALPHABET.len())]
            } else {
                rng.random()
            };
        }
        2 => {
            let i = at(rng, len);
            let n = 1 + rng.random_range(0..16);
            let noise: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            bytes.splice(i..i, noise);
        }
        3 if len > 0 => {
            let i = rng.random_range(0..len);
            let j = (i + 1 + rng.random_range(0..64)).min(len);
            bytes.drain(i..j);
        }
        4 if len > 0 => {
            // Repeat a chunk, sometimes many times (deep nesting, long rows).
            let i = rng.random_range(0..len);
            let j = (i + 1 + rng.random_range(0..32)).min(len);
            let chunk = bytes[i..j].to_vec();
            let times = if rng.random_bool(0.1) {
                1 + rng.random_range(0..2000)
            } else {
                1
            };
            let mut repeated = Vec::new();
            for _ in 0..times {
                repeated.extend_from_slice(&chunk);
            }
            bytes.splice(i..i, repeated);
        }
        5 => {
            let token = TOKENS[rng.random_range(0..TOKENS.len())].as_bytes();
            let i = at(rng, len);
            bytes.splice(i..i, token.iter().copied());
        }
        6 if len > 0 => {
            // Replace a number-like run of digits with an extreme number.
            let i = rng.random_range(0..len);
            let j = bytes[i..]
                .iter()
                .position(|b| !b.is_ascii_digit())
                .map_or(len, |k| i + k);
            let extreme = [
                "0",
                "-1",
                "1e308",
                "4294967296",
                "18446744073709551616",
                "1e-400",
                "NaN",
                "999999999999",
            ];
            let token = extreme[rng.random_range(0..extreme.len())].as_bytes();
            bytes.splice(i..j, token.iter().copied());
        }
        7 if !all.is_empty() => {
            // Splice in part of another seed.
            let other = &all[rng.random_range(0..all.len())];
            if !other.is_empty() {
                let a = rng.random_range(0..other.len());
                let b = (a + 1 + rng.random_range(0..256)).min(other.len());
                let i = at(rng, len);
                bytes.splice(i..i, other[a..b].iter().copied());
            }
        }
        _ => {
            let keep = at(rng, len);
            bytes.truncate(keep);
        }
    }
    bytes.truncate(max_len);
}

// ------------------------------------------------------ results directory

/// A small results directory made at start, its pristine files, and a
/// working copy that one input at a time modifies.
struct ResultsDir {
    _tmp: tempfile::TempDir,
    work: PathBuf,
    /// Relative path -> pristine bytes.
    files: Vec<(String, Vec<u8>)>,
}

impl ResultsDir {
    fn make() -> Result<Self> {
        let tmp = tempfile::tempdir()?;
        let work = tmp.path().join("results");
        let config = repo().join("experiments/figure8.toml");
        let set = |s: &str| s.to_string();
        let args = atx::commands::figure8::Args {
            config: Some(config),
            output: Some(work.clone()),
            continuous: false,
            continuous_actions: false,
            mountain_car: false,
            resume: None,
            quick: false,
            set: vec![
                set("runs=2"),
                set("learner.episodes=200"),
                set("checkpoint_every=100"),
                set("auxiliary_solver.solver=\"exact\""),
                set("random_subset=true"),
            ],
            shard: None,
            threads: Some(1),
            json: false,
        };
        atx::commands::figure8::run(args).context("making the seed results directory")?;
        let mut files = Vec::new();
        collect(&work, &work, &mut files)?;
        files.sort();
        // The readers see the inputs, sets, runs and manifest, not the aggregates.
        files.retain(|(name, _)| {
            name == "config.toml"
                || name == "manifest.sha256"
                || name.starts_with("maps/")
                || name.starts_with("sets/")
                || name.starts_with("runs/")
        });
        Ok(Self {
            _tmp: tmp,
            work,
            files,
        })
    }

    /// Writes the mutant in place of its file (updating the manifest to match
    /// it, or not), reads the directory as `--resume` and `merge` do, then
    /// restores the pristine files.
    fn read_with(&self, input: &Input) -> Result<bool> {
        let (name, synced) = input.file.clone().expect("a results input names its file");
        let pristine_manifest = self.pristine("manifest.sha256");
        fs::write(self.work.join(&name), &input.bytes)?;
        if synced && name != "manifest.sha256" {
            let mut manifest = String::from_utf8_lossy(pristine_manifest).into_owned();
            let hash = sha256_hex(&input.bytes);
            manifest.push_str(&format!("{hash}  {name}\n"));
            fs::write(self.work.join("manifest.sha256"), manifest)?;
        }
        let accepted = self.read();
        fs::write(self.work.join(&name), self.pristine(&name))?;
        fs::write(self.work.join("manifest.sha256"), pristine_manifest)?;
        Ok(accepted)
    }

    fn pristine(&self, name: &str) -> &[u8] {
        &self
            .files
            .iter()
            .find(|(n, _)| n == name)
            .expect("a pristine file")
            .1
    }

    /// What `--resume` and `merge` read, end to end.
    fn read(&self) -> bool {
        let _ = parse_manifest(&String::from_utf8_lossy(self.pristine("manifest.sha256")));
        let Ok(exp) = resume_experiment(&self.work) else {
            return false;
        };
        let _ = exp.store.shard();
        let mut all_ok = true;
        for id in exp.curve_ids() {
            match exp.store.load_set(&id, &exp.space) {
                Ok(Some(_)) => {}
                _ => all_ok = false,
            }
            for run in 0..exp.config.runs {
                let relative = action_transfer::experiment::ResultsDir::run_file(&id, run);
                match exp.store.check_run(&relative, &exp.checkpoints()) {
                    Ok(Some((_, bytes))) => {
                        let _ = parse_run(&String::from_utf8_lossy(&bytes));
                    }
                    _ => all_ok = false,
                }
            }
        }
        let _ = exp.store.take_damaged();
        all_ok
    }
}

// ------------------------------------------------------------------ sweeps

/// A folder holding the shipped configuration as `figure8.toml` (what the
/// sweep seeds name) and the sweep file under test.
struct SweepDir {
    _tmp: tempfile::TempDir,
    file: PathBuf,
}

impl SweepDir {
    fn make() -> Result<Self> {
        let tmp = tempfile::tempdir()?;
        fs::copy(
            repo().join("experiments/figure8.toml"),
            tmp.path().join("figure8.toml"),
        )?;
        let file = tmp.path().join("sweep.toml");
        Ok(Self { _tmp: tmp, file })
    }

    /// A sweep request as `atx sweep` builds it from its arguments (the
    /// `--set` items parsed as the command line parses them).
    fn request(
        config: Option<PathBuf>,
        grid: Vec<String>,
        set: &[String],
        quick: bool,
    ) -> Result<sweep::Request> {
        Ok(sweep::Request {
            config,
            grid,
            set: parse_sets(set)?,
            quick,
        })
    }

    /// Plans the sweep file `bytes` as `atx sweep --config` does.
    fn plan_file(&self, bytes: &[u8]) -> Result<usize> {
        fs::write(&self.file, bytes)?;
        sweep::plan(&Self::request(Some(self.file.clone()), Vec::new(), &[], false)?)
    }
}

fn collect(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) -> Result<()> {
    for entry in fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            collect(root, &path, out)?;
        } else {
            let name = path.strip_prefix(root)?.to_string_lossy().into_owned();
            out.push((name, fs::read(&path)?));
        }
    }
    Ok(())
}

/// Every line of every file, each as a seed of its own.
fn lines_of(files: &[Vec<u8>]) -> Vec<Vec<u8>> {
    files
        .iter()
        .flat_map(|f| {
            String::from_utf8_lossy(f)
                .lines()
                .map(|l| l.as_bytes().to_vec())
                .collect::<Vec<_>>()
        })
        .collect()
}
