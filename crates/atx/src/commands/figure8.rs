//! `atx figure8`: the paper's Figure 8 experiment, resumable and shardable
//! (the experiment itself is [`action_transfer_experiments::figure8`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::Instant;

use action_transfer::experiment::Watch;
use action_transfer::experiment::overrides::parse_sets;
use action_transfer::transfer::Solver;
use action_transfer_experiments::figure8::{self, Experiment, Monitor, QUICK_NOTE, Start, parse_shard};
use anyhow::Result;
use indicatif::MultiProgress;

use crate::estimate::Estimate;
use crate::io::status;
use crate::progress::Progress;
use crate::threads::with_threads;

/// `atx figure8`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The experiment's configuration (default: the repository's
    /// experiments/figure8.toml, found above the current directory or the
    /// binary; else a built-in copy of it).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Results directory (default results/figure8, results/figure8-continuous,
    /// results/figure8-continuous-actions or results/figure8-mountain-car).
    #[arg(short, long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// The continuous-state version (default config experiments/figure8-continuous.toml).
    #[arg(long, conflicts_with = "resume")]
    pub continuous: bool,
    /// The continuous-action version: p any real in [0.5, 0.9] (default config
    /// experiments/figure8-continuous-actions.toml).
    #[arg(long, conflicts_with_all = ["resume", "continuous"])]
    pub continuous_actions: bool,
    /// Mountain car: cars differing in their engine's power, 41 throttle
    /// levels (default config experiments/figure8-mountain-car.toml).
    #[arg(long, conflicts_with_all = ["resume", "continuous", "continuous_actions"])]
    pub mountain_car: bool,
    /// Continue the experiment in DIR with the configuration stored there.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "quick", "set", "output"])]
    pub resume: Option<PathBuf>,
    /// A smoke test of the pipeline (10 runs, 5,000 episodes, 50,000
    /// auxiliary episodes), not a reproduction.
    #[arg(long)]
    pub quick: bool,
    /// Override any config key, e.g. --set rtp.phi=0.2 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run only shard I of N (I from 0): a deterministic slice of the runs.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Worker threads (default: all cores; at most 256). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `atx figure8`.
pub fn run(args: Args) -> Result<()> {
    let shard = parse_shard(args.shard.as_deref())?;
    crate::threads::check_threads(args.threads)?;
    let started = Instant::now();
    let (experiment, source) = match &args.resume {
        Some(dir) => (figure8::resume(dir, shard)?, None),
        None => {
            let start = Start {
                config: args.config.clone(),
                output: args.output.clone(),
                continuous_states: args.continuous,
                continuous_actions: args.continuous_actions,
                mountain_car: args.mountain_car,
                quick: args.quick,
                set: parse_sets(&args.set)?,
            };
            let (experiment, source) = figure8::start(&start, shard)?;
            (experiment, Some(source))
        }
    };
    if let Some(source) = &source
        && !crate::io::quiet()
    {
        crate::io::stderr_line(&format!("atx: using {}", source.describe()));
    }
    let bars = Bars::default();
    let (threads, complete) = with_threads(args.threads, || {
        (
            rayon::current_num_threads(),
            figure8::run_to_end(&experiment, shard, &bars),
        )
    })?;
    let complete = complete?;
    let elapsed = started.elapsed().as_secs_f64();
    let dir = experiment.store.dir().display();
    if args.json {
        let summary = if complete {
            let text = std::fs::read_to_string(experiment.store.path("summary.json"))?;
            serde_json::from_str(&text)?
        } else {
            serde_json::Value::Null
        };
        let doc = serde_json::json!({
            "dir": dir.to_string(),
            "complete": complete,
            "quick": experiment.config.quick,
            "shard": shard.map(|s| format!("{}/{}", s.index, s.count)),
            "config": source.map(|s| s.describe()),
            "threads": threads,
            "wall_seconds": elapsed,
            "summary": summary,
        });
        return crate::out!("{}", crate::io::json_text(&doc)?);
    }
    if complete {
        crate::outln!("{}", figure8::report::summary_line(&experiment)?)?;
        if experiment.config.quick {
            crate::outln!("note: {QUICK_NOTE}")?;
        }
        status(&written_line(&dir.to_string(), bars.pending()))?;
    } else if let Some(s) = shard {
        status(&format!(
            "shard {}/{} complete in {dir}; combine all shards with `atx merge DIR... -o OUT`",
            s.index, s.count
        ))?;
    }
    let plural = if threads == 1 { "thread" } else { "threads" };
    status(&format!("wall time {elapsed:.1} s on {threads} {plural}"))
}

/// The closing line of a complete results directory `dir`: everything in
/// it, and whether anything was left to compute (`pending`: the auxiliary
/// tasks and runs found missing, if the runner looked).
pub(crate) fn written_line(dir: &str, pending: Option<(usize, usize)>) -> String {
    let files = "REPORT.md, summary.json, figure8.png, figure8.svg, curves/, sets/, runs/, maps/, \
                 config.toml, manifest.sha256";
    match pending {
        Some((0, 0)) => format!(
            "{dir} was already complete: nothing recomputed; its report, plot and curves were written \
             again from the stored runs"
        ),
        _ => format!("wrote {dir}/: {files}"),
    }
}

/// Progress bars of the runner (also used by `atx sweep`, per cell).
pub(crate) struct Bars {
    group: MultiProgress,
    auxiliary: Mutex<Option<Progress>>,
    runs: Mutex<Option<Progress>>,
    learned: AtomicBool,
    episodes: AtomicU64,
    /// The time left, from the throughput measured so far.
    estimate: Mutex<Option<Estimate>>,
    /// The auxiliary tasks and runs the runner found to do.
    pending: Mutex<Option<(usize, usize)>>,
}

impl Default for Bars {
    fn default() -> Self {
        Self {
            group: MultiProgress::new(),
            auxiliary: Mutex::new(None),
            runs: Mutex::new(None),
            learned: AtomicBool::new(false),
            episodes: AtomicU64::new(0),
            estimate: Mutex::new(None),
            pending: Mutex::new(None),
        }
    }
}

impl Bars {
    /// The auxiliary tasks and runs the runner found to do, once it has
    /// looked.
    pub(crate) fn pending(&self) -> Option<(usize, usize)> {
        *self.pending.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Updates the estimate with `change` and shows the time left on the
    /// primary runs' report.
    fn measure(&self, change: impl FnOnce(&mut Estimate)) {
        let rest = {
            let mut estimate = self.estimate.lock().unwrap_or_else(PoisonError::into_inner);
            let Some(estimate) = estimate.as_mut() else {
                return;
            };
            change(estimate);
            estimate.remaining()
        };
        if let Some(bar) = self.runs.lock().unwrap_or_else(PoisonError::into_inner).as_ref() {
            bar.set_eta(rest);
        }
    }
}

impl Monitor for Bars {
    fn watch(&self) -> &dyn Watch {
        self
    }

    fn begin(&self, exp: &Experiment) {
        let learned = exp.config.auxiliary_solver.solver == Solver::QLearning;
        self.learned.store(learned, Ordering::Relaxed);
        let episodes = exp.config.auxiliary_solver.learner.episodes as u64;
        self.episodes.store(episodes, Ordering::Relaxed);
    }

    fn finished(&self) {
        for bar in [&self.auxiliary, &self.runs] {
            if let Some(bar) = bar.lock().unwrap_or_else(PoisonError::into_inner).take() {
                bar.finish();
            }
        }
    }

    fn note(&self, line: &str) {
        crate::io::stderr_line(&format!("atx: {line}"));
    }
}

impl Watch for Bars {
    fn start(&self, auxiliary: usize, runs: usize) {
        *self.pending.lock().unwrap_or_else(PoisonError::into_inner) = Some((auxiliary, runs));
        let learned = self.learned.load(Ordering::Relaxed);
        let episodes = self.episodes.load(Ordering::Relaxed);
        if learned && auxiliary > 0 {
            let bar = Progress::in_group(&self.group, auxiliary as u64 * episodes, "auxiliary tasks");
            *self.auxiliary.lock().unwrap_or_else(PoisonError::into_inner) = Some(bar);
        }
        let bar = Progress::in_group(&self.group, runs as u64, "primary runs");
        *self.runs.lock().unwrap_or_else(PoisonError::into_inner) = Some(bar);
        // Exact auxiliary solutions report no episodes: only the runs are
        // costed then.
        let (tasks, episodes) = if learned { (auxiliary, episodes) } else { (0, 0) };
        *self.estimate.lock().unwrap_or_else(PoisonError::into_inner) = Some(Estimate::new(
            rayon::current_num_threads(),
            tasks,
            episodes,
            runs as u64,
        ));
    }

    fn auxiliary_episodes(&self, aux: usize, episodes: u64, seconds: f64) {
        if let Some(bar) = self
            .auxiliary
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .as_ref()
        {
            bar.add(episodes);
        }
        self.measure(|e| e.auxiliary_episodes(aux, episodes, seconds));
    }

    fn auxiliary_solved(&self, aux: usize) {
        let mut done = false;
        self.measure(|e| {
            e.auxiliary_solved(aux);
            done = e.auxiliary_done();
        });
        // The phase's closing line when the phase ends, not with the run.
        if done
            && let Some(bar) = self
                .auxiliary
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take()
        {
            bar.finish();
        }
    }

    fn run_done(&self, seconds: f64) {
        if let Some(bar) = self.runs.lock().unwrap_or_else(PoisonError::into_inner).as_ref() {
            bar.inc();
        }
        self.measure(|e| e.run_done(seconds));
    }
}
