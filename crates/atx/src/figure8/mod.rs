//! `atx figure8`: the paper's Figure 8 experiment, resumable and shardable.

pub mod config;
pub mod report;
pub mod store;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use action_transfer::continuous::{
    self, ContinuousGridWorld, Discretization, Evaluation, MonteCarlo, RegionRtp,
};
use action_transfer::experiment::Runs;
use action_transfer::gridworld::Map;
use action_transfer::learn::LearningCurve;
use action_transfer::mdp::{ActionSpace, FiniteMdp};
use action_transfer::rng::stream;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::ActionSet;
use anyhow::{Context, Result, anyhow, bail};
use indicatif::MultiProgress;
use rayon::prelude::*;

use crate::commands::learn::with_threads;
use crate::commands::transfer::{Solver, transferred_sets};
use crate::io::{Created, TaskOptions, parse_problem, status};
use crate::progress::Progress;
use config::{CONTINUOUS_CONFIG, Config, ConfigSource, DEFAULT_CONFIG, QUICK, QUICK_CONTINUOUS, stem};
use store::{Store, rewrite_paths};

/// `atx figure8`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The experiment's configuration (default: the repository's
    /// experiments/figure8.toml, found above the current directory or the
    /// binary; else a built-in copy of it).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Results directory (default results/figure8, or results/figure8-continuous).
    #[arg(short, long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// The continuous-state version (default config experiments/figure8-continuous.toml).
    #[arg(long, conflicts_with = "resume")]
    pub continuous: bool,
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

/// What `--quick` prints and REPORT.md says.
pub const QUICK_NOTE: &str = "--quick is a smoke test of the pipeline, not a reproduction: its sets and curves are far from converged and its verdicts say nothing about the paper; run `atx figure8` without --quick for the experiment";

/// The same, at the top of a `--quick` run's REPORT.md.
pub const QUICK_REPORT_NOTE: &str = "This is a `--quick` run: a smoke test of the pipeline, not a reproduction. \
     With so few runs and episodes the sets and curves are far from converged, and the verdicts below say \
     nothing about the paper; `atx figure8` without --quick runs the experiment";

/// A shard `I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` with `I < N`.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = || anyhow!("--shard takes I/N with 0 <= I < N, found {text:?}");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    fn owns(&self, job: usize) -> bool {
        job % self.count == self.index
    }
}

/// One curve of the experiment: an action set learned `runs` times.
pub struct CurveSpec {
    /// File-name id: `F`, `O`, `T-aux_a`, `R-aux_a`, `X-aux_a`.
    pub id: String,
    /// The set.
    pub set: ActionSet,
}

/// The loaded experiment: tasks, config, results directory.
pub struct Experiment {
    /// The effective config (paths into the results directory).
    pub config: Config,
    /// The results directory.
    pub store: Store,
    /// The primary map's name.
    pub primary_name: String,
    /// The auxiliary maps' names.
    pub aux_names: Vec<String>,
    /// The tasks.
    pub tasks: Tasks,
    /// The shared action space.
    pub space: ActionSpace,
    /// The line at the top of the plot: the primary's exact optimal average
    /// value (continuous: the discrete task's, over the empty cells).
    pub optimum: f64,
}

/// The tasks of a discrete or a continuous experiment.
pub enum Tasks {
    /// Grid-world MDPs.
    Discrete {
        /// The primary task.
        primary: FiniteMdp,
        /// The auxiliary tasks, in `aux_names` order.
        auxiliary: Vec<FiniteMdp>,
    },
    /// Continuous-state grid worlds.
    Continuous {
        /// The primary task.
        primary: ContinuousGridWorld,
        /// The auxiliary tasks, in `aux_names` order.
        auxiliary: Vec<ContinuousGridWorld>,
        /// Points for relevance.
        discretization: Discretization,
        /// Monte Carlo evaluation of greedy policies.
        evaluation: Evaluation,
    },
}

impl Experiment {
    /// Ids of every curve, in job order.
    pub fn curve_ids(&self) -> Vec<String> {
        self.config.curve_ids()
    }

    /// Start points of the continuous evaluation (0 for discrete).
    pub fn evaluation_points(&self) -> usize {
        match &self.tasks {
            Tasks::Discrete { .. } => 0,
            Tasks::Continuous { evaluation, .. } => evaluation.starts.len(),
        }
    }

    /// Number of checkpoints in a run.
    pub fn checkpoints(&self) -> usize {
        let (e, k) = (self.config.episodes, self.config.checkpoint_every);
        1 + e / k + usize::from(e % k != 0)
    }
}

pub fn run(args: Args) -> Result<()> {
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    crate::commands::learn::check_threads(args.threads)?;
    let started = Instant::now();
    let (experiment, source) = match &args.resume {
        Some(dir) => (resume(dir, shard)?, None),
        None => {
            let (experiment, source) = start(&args, shard)?;
            (experiment, Some(source))
        }
    };
    if let Some(source) = &source
        && !crate::io::quiet()
    {
        eprintln!("atx: using {}", source.describe());
    }
    let (threads, complete) = with_threads(args.threads, || {
        (rayon::current_num_threads(), execute(&experiment, shard))
    })?;
    let complete = complete?;
    let elapsed = started.elapsed().as_secs_f64();
    if complete {
        report::aggregate(&experiment)?;
    }
    experiment.store.compact_manifest()?;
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
        crate::outln!("{}", report::summary_line(&experiment)?)?;
        if experiment.config.quick {
            crate::outln!("note: {QUICK_NOTE}")?;
        }
        status(&format!(
            "wrote {dir}/REPORT.md, {dir}/figure8.png, {dir}/figure8.svg, {dir}/curves/"
        ))?;
    } else if let Some(s) = shard {
        status(&format!(
            "shard {}/{} complete in {dir}; combine all shards with `atx merge DIR... -o OUT`",
            s.index, s.count
        ))?;
    }
    let plural = if threads == 1 { "thread" } else { "threads" };
    status(&format!("wall time {elapsed:.1} s on {threads} {plural}"))
}

/// Reads the configuration (`--config`, else the shipped file, else the
/// built-in copy) and the maps, checks everything, then opens the results
/// directory; if this created the directory and a later step fails, it is
/// removed again.
fn start(args: &Args, shard: Option<Shard>) -> Result<(Experiment, ConfigSource)> {
    let name = if args.continuous {
        "experiments/figure8-continuous.toml"
    } else {
        "experiments/figure8.toml"
    };
    let (text, source) = match &args.config {
        Some(path) => (
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?,
            ConfigSource::File(path.clone()),
        ),
        None => match config::find_shipped(name) {
            Some(path) => (
                std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?,
                ConfigSource::File(path),
            ),
            None => (
                if args.continuous {
                    CONTINUOUS_CONFIG
                } else {
                    DEFAULT_CONFIG
                }
                .to_string(),
                ConfigSource::Builtin(name),
            ),
        },
    };
    let source_name = match &source {
        ConfigSource::File(path) => path.display().to_string(),
        ConfigSource::Builtin(name) => format!("{name} (built in)"),
    };
    let mut overrides: Vec<(String, String)> = Vec::new();
    if args.quick {
        overrides.extend(QUICK.iter().map(|&(k, v)| (k.to_string(), v.to_string())));
        if args.continuous {
            overrides.extend(
                QUICK_CONTINUOUS
                    .iter()
                    .map(|&(k, v)| (k.to_string(), v.to_string())),
            );
        }
    }
    for item in &args.set {
        let (k, v) = item
            .split_once('=')
            .ok_or_else(|| anyhow!("--set takes KEY=VALUE, found {item:?}"))?;
        overrides.push((k.trim().to_string(), v.trim().to_string()));
    }
    let mut config = Config::parse(&text, &overrides, &source_name)?;
    config.quick = args.quick;
    if args.continuous && config.continuous.is_none() {
        bail!("{source_name}: --continuous needs a [continuous] section");
    }
    let base = match &source {
        ConfigSource::File(path) => path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
        ConfigSource::Builtin(_) => PathBuf::from("experiments"),
    };
    let (primary_path, aux_paths) = config.map_paths(&base);
    let mut texts = Vec::new();
    for (path, relative) in std::iter::once(&primary_path)
        .zip(std::iter::once(&config.primary))
        .chain(aux_paths.iter().zip(&config.auxiliary))
    {
        texts.push(read_map(path, relative, &source)?);
    }
    // Load (and so validate) every map before anything is written.
    let names = store::stored_names(&config, &texts);
    let stored = rewrite_paths(&config, &names);
    let labels: Vec<String> = std::iter::once(&primary_path)
        .chain(&aux_paths)
        .map(|p| p.display().to_string())
        .collect();
    let loaded = load(&config, &labels, &texts, &aux_stems(&stored))?;
    let maps: Vec<(String, String)> = std::iter::once(&names.0)
        .chain(&names.1)
        .map(|n| format!("{n}.txt"))
        .zip(texts)
        .collect();
    let output = args.output.clone().unwrap_or_else(|| {
        PathBuf::from(if config.continuous.is_some() {
            "results/figure8-continuous"
        } else {
            "results/figure8"
        })
    });
    let mut created = Created::new();
    created.note_if_new(&output);
    let store = Store::open(&output, &stored, &maps, shard)?;
    created.keep();
    Ok((Experiment::new(stored, store, loaded), source))
}

/// A map's text: from its file; for the built-in configuration, the shipped
/// maps it names (`../maps/NAME.txt`) are the copies compiled in.
fn read_map(path: &Path, relative: &str, source: &ConfigSource) -> Result<String> {
    if matches!(source, ConfigSource::Builtin(_))
        && let Some(&(_, text)) = config::BUILTIN_MAPS
            .iter()
            .find(|(name, _)| relative == format!("../maps/{name}"))
    {
        return Ok(text.to_string());
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read map {}", path.display()))?;
    String::from_utf8(bytes).map_err(|_| anyhow!("map {} is not UTF-8 text", path.display()))
}

/// The auxiliary maps' names (curve ids use them).
fn aux_stems(config: &Config) -> Vec<String> {
    config.auxiliary.iter().map(|p| stem(p)).collect()
}

/// The experiment stored in `dir`.
pub fn resume_experiment(dir: &Path) -> Result<Experiment> {
    let (store, config) = Store::existing(dir)?;
    let (primary_path, aux_paths) = config.map_paths(dir);
    let mut texts = Vec::new();
    let mut labels = Vec::new();
    for path in std::iter::once(&primary_path).chain(&aux_paths) {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read map {}", path.display()))?;
        texts
            .push(String::from_utf8(bytes).map_err(|_| anyhow!("map {} is not UTF-8 text", path.display()))?);
        labels.push(path.display().to_string());
    }
    let loaded = load(&config, &labels, &texts, &aux_stems(&config))?;
    Ok(Experiment::new(config, store, loaded))
}

fn resume(dir: &Path, shard: Option<Shard>) -> Result<Experiment> {
    let experiment = resume_experiment(dir)?;
    let stored = experiment.store.shard()?;
    if let Some(s) = stored
        && stored != shard
    {
        bail!(
            "{} holds shard {}/{}: continue it with --resume {} --shard {}/{}",
            dir.display(),
            s.index,
            s.count,
            dir.display(),
            s.index,
            s.count
        );
    }
    if stored.is_none()
        && let Some(s) = shard
    {
        bail!(
            "{} holds the whole experiment, not shard {}/{}: continue it without --shard",
            dir.display(),
            s.index,
            s.count
        );
    }
    Ok(experiment)
}

/// What [`load`] reads from the maps.
struct Loaded {
    tasks: Tasks,
    space: ActionSpace,
    aux_names: Vec<String>,
    optimum: f64,
}

impl Experiment {
    fn new(config: Config, store: Store, loaded: Loaded) -> Self {
        Self {
            primary_name: stem(&config.primary),
            config,
            store,
            aux_names: loaded.aux_names,
            tasks: loaded.tasks,
            space: loaded.space,
            optimum: loaded.optimum,
        }
    }
}

/// Loads and checks the maps: `labels` name them in errors (primary
/// first), `texts` are their contents, `aux_names` the auxiliary maps' names.
fn load(config: &Config, labels: &[String], texts: &[String], aux_names: &[String]) -> Result<Loaded> {
    let options = TaskOptions {
        allow_unreachable: false,
        gamma: 0.95,
    };
    let primary_mdp = parse_problem(&labels[0], &texts[0], &options)?.mdp;
    let mut aux_mdps = Vec::new();
    for (label, text) in labels[1..].iter().zip(&texts[1..]) {
        let mdp = parse_problem(label, text, &options)?.mdp;
        if mdp.actions() != primary_mdp.actions() {
            bail!("{label} does not share the primary task's action set");
        }
        aux_mdps.push(mdp);
    }
    let optimal = OptimalSolution::solve(&primary_mdp, Restriction::default(), SolveOptions::default());
    let space = primary_mdp.actions().clone();
    let aux_names = aux_names.to_vec();
    let (tasks, optimum) = match &config.continuous {
        None => {
            let optimum = optimal.solution.average_value();
            (
                Tasks::Discrete {
                    primary: primary_mdp,
                    auxiliary: aux_mdps,
                },
                optimum,
            )
        }
        Some(c) => {
            let world = |label: &String, text: &String| -> Result<ContinuousGridWorld> {
                let map = Map::parse(text, false).map_err(|e| anyhow!("{label}:{e}"))?;
                ContinuousGridWorld::new(&map, config.continuous_world(c))
                    .map_err(|e| anyhow!("{label}: {e}"))
            };
            let primary_world = world(&labels[0], &texts[0])?;
            let auxiliary = labels[1..]
                .iter()
                .zip(&texts[1..])
                .map(|(l, t)| world(l, t))
                .collect::<Result<Vec<_>>>()?;
            let discretization = Discretization {
                per_cell: c.points_per_cell,
            };
            let evaluation = Evaluation::lattice(
                &primary_world,
                &discretization,
                MonteCarlo {
                    rollouts: c.rollouts,
                    horizon: c.horizon,
                    seed: config.seed,
                },
            )?;
            // The continuous task's episodes end on capture, so its values
            // are over the empty cells: compare with the discrete optimum
            // over the same cells.
            let empty = primary_mdp.decision_states();
            let optimum = empty.iter().map(|&s| optimal.values()[s]).sum::<f64>() / empty.len() as f64;
            (
                Tasks::Continuous {
                    primary: primary_world,
                    auxiliary,
                    discretization,
                    evaluation,
                },
                optimum,
            )
        }
    };
    Ok(Loaded {
        tasks,
        space,
        aux_names,
        optimum,
    })
}

/// Runs everything this process owns that is not on disk yet. Returns
/// whether every run of every curve is now on disk.
fn execute(exp: &Experiment, shard: Option<Shard>) -> Result<bool> {
    let space = &exp.space;
    // Find every damaged run file first, so that one line names them all.
    for id in exp.curve_ids() {
        for run in 0..exp.config.runs {
            exp.store.load_run(&id, run, exp.checkpoints())?;
        }
    }
    let full = ActionSet::full(space.len());
    exp.store.save_set("F", &full, space)?;
    let stored_own = exp.store.load_set("O", space)?;
    report_damaged(exp);
    let own = match stored_own {
        Some(set) => set,
        None => {
            let set = own_set(exp)?;
            exp.store.save_set("O", &set, space)?;
            set
        }
    };
    let base = vec![
        CurveSpec {
            id: "F".into(),
            set: full,
        },
        CurveSpec {
            id: "O".into(),
            set: own,
        },
    ];
    let bars = MultiProgress::new();
    // The auxiliary tasks and the F and O runs (which need no transfer) run
    // together; the transferred sets' runs follow.
    let (transferred, base_done) = rayon::join(
        || auxiliary_sets(exp, &bars),
        || run_curves(exp, &base, 0, shard, &bars, "primary runs: F, O"),
    );
    let transferred = transferred?;
    let offset = base.len();
    let rest_done = run_curves(exp, &transferred, offset, shard, &bars, "primary runs: transfer")?;
    Ok(base_done? && rest_done)
}

/// Says which damaged files are recomputed (one line on stderr).
fn report_damaged(exp: &Experiment) {
    let damaged = exp.store.take_damaged();
    if !damaged.is_empty() {
        let list: Vec<String> = damaged.iter().map(|(f, why)| format!("{f} ({why})")).collect();
        eprintln!(
            "atx: recomputing {} damaged file{} in {}: {}",
            damaged.len(),
            if damaged.len() == 1 { "" } else { "s" },
            exp.store.dir().display(),
            list.join(", ")
        );
    }
}

/// O: the primary's own optimal set (continuous: learned in a long run).
fn own_set(exp: &Experiment) -> Result<ActionSet> {
    Ok(match &exp.tasks {
        Tasks::Discrete { primary, .. } => ActionSet::optimal(primary, SolveOptions::default()),
        Tasks::Continuous {
            primary,
            discretization,
            ..
        } => {
            let c = exp.config.continuous.as_ref().expect("a continuous config");
            let params = exp.config.continuous_auxiliary_learner(c.own_episodes);
            let mut rng = stream(exp.config.seed, &format!("own/{}", exp.primary_name), 0);
            continuous::own_action_set(primary, &params, discretization, &mut rng)?
        }
    })
}

/// The transferred sets of every auxiliary task, from disk when present.
fn auxiliary_sets(exp: &Experiment, bars: &MultiProgress) -> Result<Vec<CurveSpec>> {
    let space = &exp.space;
    let mut pending = Vec::new();
    for (i, name) in exp.aux_names.iter().enumerate() {
        for id in [format!("T-{name}"), format!("R-{name}")] {
            if exp.store.load_set(&id, space)?.is_none() {
                pending.push(i);
                break;
            }
        }
    }
    report_damaged(exp);
    let episodes = exp.config.auxiliary_solver.episodes;
    let learning = exp.config.auxiliary_solver.solver == Solver::QLearning;
    let bar = (learning && !pending.is_empty())
        .then(|| Progress::in_group(bars, (pending.len() * episodes) as u64, "auxiliary tasks"));
    let errors = Mutex::new(Vec::new());
    pending.par_iter().for_each(|&i| {
        if let Err(e) = solve_auxiliary(exp, i, bar.as_ref()) {
            errors.lock().expect("no poisoning").push(e);
        }
    });
    if let Some(bar) = &bar {
        bar.finish();
    }
    if let Some(e) = errors.into_inner().expect("no poisoning").into_iter().next() {
        return Err(e);
    }
    let mut specs = Vec::new();
    for name in &exp.aux_names {
        for kind in ["T", "R"] {
            let id = format!("{kind}-{name}");
            let set = exp
                .store
                .load_set(&id, space)?
                .ok_or_else(|| anyhow!("missing set {id}"))?;
            specs.push(CurveSpec { id, set });
        }
        if exp.config.random_subset {
            let id = format!("X-{name}");
            let size = specs.last().expect("the RTP set").set.len();
            let mut rng = stream(exp.config.seed, &format!("random-subset/{name}"), 0);
            let set = ActionSet::random_subset(space.len(), size, &mut rng)?;
            exp.store.save_set(&id, &set, space)?;
            specs.push(CurveSpec { id, set });
        }
    }
    Ok(specs)
}

/// Regular and RTP transfer from auxiliary task `i`, written to the store.
fn solve_auxiliary(exp: &Experiment, i: usize, bar: Option<&Progress>) -> Result<()> {
    let name = &exp.aux_names[i];
    let rtp = exp.config.rtp();
    let mut rng = stream(exp.config.seed, &format!("aux/{name}"), 0);
    let mut last = 0;
    let mut progress = |e: usize| {
        if let Some(bar) = bar {
            bar.add((e - last) as u64);
        }
        last = e;
    };
    let (regular, rtp_set) = match (&exp.tasks, exp.config.auxiliary_solver.solver) {
        (Tasks::Discrete { auxiliary, .. }, solver) => {
            let params = exp.config.auxiliary_learner();
            let (regular, rtp_set) = transferred_sets(
                &auxiliary[i],
                solver,
                &params,
                Some(&rtp),
                &mut rng,
                &mut progress,
            )?;
            (regular, rtp_set.expect("RTP ran"))
        }
        (
            Tasks::Continuous {
                auxiliary,
                discretization,
                ..
            },
            _,
        ) => {
            let c = exp.config.continuous.as_ref().expect("a continuous config");
            let params = exp
                .config
                .continuous_auxiliary_learner(exp.config.auxiliary_solver.episodes);
            let regions = RegionRtp {
                rtp,
                regions_per_cell: c.regions_per_cell,
                ..RegionRtp::paper()
            };
            let result = continuous::learn_auxiliary(
                &auxiliary[i],
                &params,
                Some(&regions),
                discretization,
                &mut rng,
                &mut progress,
            )?;
            (result.regular, result.rtp.expect("RTP ran"))
        }
    };
    let source = serde_json::Value::from(format!("{name}.txt"));
    for (kind, mut set) in [("T", regular), ("R", rtp_set)] {
        set.provenance.insert("source".into(), source.clone());
        exp.store.save_set(&format!("{kind}-{name}"), &set, &exp.space)?;
    }
    Ok(())
}

/// One primary run of `set`, from the stream `(seed, label, run)`.
fn primary_run(exp: &Experiment, set: &ActionSet, label: &str, run: usize) -> Result<LearningCurve> {
    let every = exp.config.checkpoint_every;
    Ok(match &exp.tasks {
        Tasks::Discrete { primary, .. } => Runs {
            mdp: primary,
            set,
            params: &exp.config.primary_learner(),
            checkpoint_every: every,
            seed: exp.config.seed,
            label,
        }
        .one(run)?,
        Tasks::Continuous {
            primary, evaluation, ..
        } => {
            let c = exp.config.continuous.as_ref().expect("a continuous config");
            let params = exp.config.continuous_primary_learner(c);
            let mut rng = stream(exp.config.seed, label, run as u64);
            continuous::learning_curve(primary, set, &params, every, evaluation, &mut rng)?
        }
    })
}

/// Runs the pending runs of `curves` owned by `shard`; job numbers start at
/// `offset * runs` so shards split every curve evenly. Returns whether all
/// runs of these curves are on disk.
fn run_curves(
    exp: &Experiment,
    curves: &[CurveSpec],
    offset: usize,
    shard: Option<Shard>,
    bars: &MultiProgress,
    title: &str,
) -> Result<bool> {
    let runs = exp.config.runs;
    let checkpoints = exp.checkpoints();
    let mut pending = Vec::new();
    let mut missing_elsewhere = false;
    for (c, curve) in curves.iter().enumerate() {
        for run in 0..runs {
            let job = (offset + c) * runs + run;
            if exp.store.load_run(&curve.id, run, checkpoints)?.is_some() {
                continue;
            }
            if shard.is_none_or(|s| s.owns(job)) {
                pending.push((c, run));
            } else {
                missing_elsewhere = true;
            }
        }
    }
    report_damaged(exp);
    let bar = Progress::in_group(bars, pending.len() as u64, title);
    let result: Result<()> = pending.par_iter().try_for_each(|&(c, run)| {
        let curve = &curves[c];
        let learned = primary_run(exp, &curve.set, &format!("primary/{}", curve.id), run)?;
        exp.store.save_run(&curve.id, run, &learned)?;
        bar.inc();
        Ok(())
    });
    bar.finish();
    result?;
    Ok(!missing_elsewhere)
}
