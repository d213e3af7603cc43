//! `atx figure8`: the paper's Figure 8 experiment, resumable and shardable.

pub mod config;
pub mod report;
pub mod store;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use action_transfer::experiment::Runs;
use action_transfer::learn::QLearning;
use action_transfer::mdp::FiniteMdp;
use action_transfer::problem::Problem;
use action_transfer::rng::stream;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::{ActionSet, learn_auxiliary, rtp_exact};
use anyhow::{Context, Result, anyhow, bail};
use indicatif::MultiProgress;
use rayon::prelude::*;

use crate::commands::learn::with_threads;
use crate::commands::transfer::Solver;
use crate::io::{TaskOptions, load_problem};
use crate::progress::Progress;
use config::{Config, DEFAULT_CONFIG, QUICK, stem};
use store::{Store, rewrite_paths};

/// `atx figure8`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The experiment's configuration (default: experiments/figure8.toml as shipped).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Results directory.
    #[arg(short, long, value_name = "DIR", default_value = "results/figure8")]
    pub output: PathBuf,
    /// Continue the experiment in DIR with the configuration stored there.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "quick", "set"])]
    pub resume: Option<PathBuf>,
    /// A first look: 10 runs, 5,000 episodes, 50,000 auxiliary episodes.
    #[arg(long)]
    pub quick: bool,
    /// Override any config key, e.g. --set rtp.phi=0.2 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run only shard I of N (I from 0): a deterministic slice of the runs.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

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
    /// The primary task.
    pub primary: FiniteMdp,
    /// The primary map's name.
    pub primary_name: String,
    /// The auxiliary tasks with their names.
    pub auxiliary: Vec<(String, FiniteMdp)>,
    /// The primary's exact optimal average value.
    pub optimum: f64,
}

impl Experiment {
    /// Ids of every curve, in job order.
    pub fn curve_ids(&self) -> Vec<String> {
        let mut ids = vec!["F".to_string(), "O".to_string()];
        for (name, _) in &self.auxiliary {
            ids.push(format!("T-{name}"));
            ids.push(format!("R-{name}"));
            if self.config.random_subset {
                ids.push(format!("X-{name}"));
            }
        }
        ids
    }

    /// Number of checkpoints in a run.
    pub fn checkpoints(&self) -> usize {
        let (e, k) = (self.config.episodes, self.config.checkpoint_every);
        1 + e / k + usize::from(e % k != 0)
    }
}

pub fn run(args: Args) -> Result<()> {
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let started = Instant::now();
    let experiment = match &args.resume {
        Some(dir) => resume(dir)?,
        None => start(&args)?,
    };
    let threads = with_threads(args.threads, rayon::current_num_threads)?;
    let complete = with_threads(args.threads, || execute(&experiment, shard))??;
    let elapsed = started.elapsed().as_secs_f64();
    let dir = experiment.store.dir().display();
    if complete {
        report::aggregate(&experiment)?;
        println!("{}", report::summary_line(&experiment)?);
        println!("wrote {dir}/REPORT.md, {dir}/figure8.png, {dir}/figure8.svg, {dir}/curves/");
    } else if let Some(s) = shard {
        println!(
            "shard {}/{} complete in {dir}; combine all shards with `atx merge DIR... -o OUT`",
            s.index, s.count
        );
    }
    println!("wall time {elapsed:.1} s on {threads} threads");
    Ok(())
}

fn start(args: &Args) -> Result<Experiment> {
    let (text, source, base) = match &args.config {
        Some(path) => (
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?,
            path.display().to_string(),
            path.parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
        ),
        None => {
            let shipped = Path::new("experiments/figure8.toml");
            if !shipped.exists() {
                bail!("no experiments/figure8.toml here: run from the repository root or pass --config FILE");
            }
            (
                DEFAULT_CONFIG.to_string(),
                shipped.display().to_string(),
                PathBuf::from("experiments"),
            )
        }
    };
    let mut overrides: Vec<(String, String)> = Vec::new();
    if args.quick {
        overrides.extend(QUICK.iter().map(|&(k, v)| (k.to_string(), v.to_string())));
    }
    for item in &args.set {
        let (k, v) = item
            .split_once('=')
            .ok_or_else(|| anyhow!("--set takes KEY=VALUE, found {item:?}"))?;
        overrides.push((k.trim().to_string(), v.trim().to_string()));
    }
    let config = Config::parse(&text, &overrides, &source)?;
    let (primary_path, aux_paths) = config.map_paths(&base);
    let mut maps = Vec::new();
    for path in std::iter::once(&primary_path).chain(&aux_paths) {
        let contents =
            std::fs::read_to_string(path).with_context(|| format!("cannot read map {}", path.display()))?;
        maps.push((format!("{}.txt", stem(&path.display().to_string())), contents));
    }
    // Load (and so validate) every map before anything is written.
    let tasks = load_tasks(&primary_path, &aux_paths)?;
    let stored = rewrite_paths(&config);
    let store = Store::open(&args.output, &stored, &maps)?;
    Ok(assemble(stored, store, tasks))
}

/// The experiment stored in `dir`.
pub fn resume_experiment(dir: &Path) -> Result<Experiment> {
    resume(dir)
}

fn resume(dir: &Path) -> Result<Experiment> {
    let (store, config) = Store::existing(dir)?;
    let (primary_path, aux_paths) = config.map_paths(dir);
    let tasks = load_tasks(&primary_path, &aux_paths)?;
    Ok(assemble(config, store, tasks))
}

type Tasks = (FiniteMdp, Vec<(String, FiniteMdp)>);

fn load_tasks(primary: &Path, auxiliary: &[PathBuf]) -> Result<Tasks> {
    let options = TaskOptions {
        allow_unreachable: false,
        gamma: 0.95,
    };
    let load = |p: &Path| -> Result<Problem> { load_problem(p, &options) };
    let primary_task = load(primary)?.mdp;
    let mut aux = Vec::new();
    for path in auxiliary {
        let mdp = load(path)?.mdp;
        if mdp.actions() != primary_task.actions() {
            bail!("{} does not share the primary task's action set", path.display());
        }
        aux.push((stem(&path.display().to_string()), mdp));
    }
    Ok((primary_task, aux))
}

fn assemble(config: Config, store: Store, (primary, auxiliary): Tasks) -> Experiment {
    let optimum = OptimalSolution::solve(&primary, Restriction::default(), SolveOptions::default())
        .solution
        .average_value();
    Experiment {
        primary_name: stem(&config.primary),
        config,
        store,
        primary,
        auxiliary,
        optimum,
    }
}

/// Runs everything this process owns that is not on disk yet. Returns
/// whether every run of every curve is now on disk.
fn execute(exp: &Experiment, shard: Option<Shard>) -> Result<bool> {
    let space = exp.primary.actions();
    let full = ActionSet::full(exp.primary.n_actions());
    let optimal = OptimalSolution::solve(&exp.primary, Restriction::default(), SolveOptions::default());
    let own = ActionSet::of_policy(&exp.primary, &optimal.policy).with_method("optimal");
    exp.store.save_set("F", &full, space)?;
    exp.store.save_set("O", &own, space)?;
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

/// The transferred sets of every auxiliary task, from disk when present.
fn auxiliary_sets(exp: &Experiment, bars: &MultiProgress) -> Result<Vec<CurveSpec>> {
    let space = exp.primary.actions();
    let pending: Vec<&(String, FiniteMdp)> = exp
        .auxiliary
        .iter()
        .filter(|(name, _)| {
            let ids = [format!("T-{name}"), format!("R-{name}")];
            !ids.iter()
                .all(|id| exp.store.path(&format!("sets/{id}.json")).exists())
        })
        .collect();
    let aux_params = exp.config.auxiliary_learner();
    let learning = exp.config.auxiliary_solver.solver == Solver::QLearning;
    let bar = (learning && !pending.is_empty()).then(|| {
        Progress::in_group(
            bars,
            (pending.len() * aux_params.episodes) as u64,
            "auxiliary tasks",
        )
    });
    let errors = Mutex::new(Vec::new());
    pending.par_iter().for_each(|(name, mdp)| {
        let result = solve_auxiliary(exp, name, mdp, &aux_params, bar.as_ref());
        if let Err(e) = result {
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
    for (name, _) in &exp.auxiliary {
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
            let set = ActionSet::random_subset(exp.primary.n_actions(), size, &mut rng)?;
            exp.store.save_set(&id, &set, space)?;
            specs.push(CurveSpec { id, set });
        }
    }
    Ok(specs)
}

fn solve_auxiliary(
    exp: &Experiment,
    name: &str,
    mdp: &FiniteMdp,
    params: &QLearning,
    bar: Option<&Progress>,
) -> Result<()> {
    let space = exp.primary.actions();
    let rtp = exp.config.rtp();
    let mut rng = stream(exp.config.seed, &format!("aux/{name}"), 0);
    let (regular, rtp_set) = match exp.config.auxiliary_solver.solver {
        Solver::Exact => {
            let options = SolveOptions::default();
            let optimal = OptimalSolution::solve(mdp, Restriction::default(), options);
            let regular = ActionSet::of_policy(mdp, &optimal.policy).with_method("regular");
            (regular, rtp_exact(mdp, &rtp, options, &mut rng)?)
        }
        Solver::QLearning => {
            let mut last = 0;
            let result = learn_auxiliary(mdp, params, Some(&rtp), &mut rng, &mut |e| {
                if let Some(bar) = bar {
                    bar.add((e - last) as u64);
                }
                last = e;
            })?;
            (result.regular, result.rtp.expect("RTP ran"))
        }
    };
    let source = serde_json::Value::from(format!("{name}.txt"));
    for (kind, mut set) in [("T", regular), ("R", rtp_set)] {
        set.provenance.insert("source".into(), source.clone());
        exp.store.save_set(&format!("{kind}-{name}"), &set, space)?;
    }
    Ok(())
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
    let params = exp.config.primary_learner();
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
    let bar = Progress::in_group(bars, pending.len() as u64, title);
    let result: Result<()> = pending.par_iter().try_for_each(|&(c, run)| {
        let curve = &curves[c];
        let label = format!("primary/{}", curve.id);
        let runner = Runs {
            mdp: &exp.primary,
            set: &curve.set,
            params: &params,
            checkpoint_every: exp.config.checkpoint_every,
            seed: exp.config.seed,
            label: &label,
        };
        let learned = runner.one(run)?;
        exp.store.save_run(&curve.id, run, &learned)?;
        bar.inc();
        Ok(())
    });
    bar.finish();
    result?;
    Ok(!missing_elsewhere)
}
