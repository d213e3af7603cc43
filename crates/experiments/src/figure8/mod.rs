//! The paper's Figure 8 experiment in a results directory, resumable and
//! shardable: what `atx figure8` and the Python package's `figure8` run.

pub mod config;
pub mod merge;
pub mod report;
pub mod store;

use std::path::{Path, PathBuf};

use action_transfer::continuous::{ContinuousGridWorld, ContinuousTask, Discretization, RegionRtp};
use action_transfer::continuous_actions::{
    ContinuousActionProtocol, ContinuousActionTask, ContinuousActionWorld, ContinuousOptimum, Pieces,
};
use action_transfer::experiment::{self, DirStore, PaperProtocol, Plan, ResultsDir, Shard, Watch};
use action_transfer::gridworld::Map;
use action_transfer::learn::QLearning;
use action_transfer::learn::{Evaluation, MonteCarlo};
use action_transfer::mdp::{ActionSpace, FiniteMdp};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::AuxiliaryRtp;
use anyhow::{Context, Result, anyhow, bail};

use crate::io::{Created, TaskOptions, parse_problem, read_input_text};
use action_transfer::files;
use config::{
    CONTINUOUS_ACTIONS_CONFIG, CONTINUOUS_CONFIG, Config, ConfigSource, DEFAULT_CONFIG, QUICK,
    QUICK_CONTINUOUS, stem,
};
use store::rewrite_paths;

/// What `--quick` prints and REPORT.md says.
pub const QUICK_NOTE: &str = "--quick is a smoke test of the pipeline, not a reproduction: its sets and curves are far from converged and its verdicts say nothing about the paper; run `atx figure8` without --quick for the experiment";

/// The same, at the top of a `--quick` run's REPORT.md.
pub const QUICK_REPORT_NOTE: &str = "This is a `--quick` run: a smoke test of the pipeline, not a reproduction. \
     With so few runs and episodes the sets and curves are far from converged, and the verdicts below say \
     nothing about the paper; `atx figure8` without --quick runs the experiment";

/// What starts a new experiment (or continues one in the same directory
/// with the same configuration): the front doors' arguments.
#[derive(Debug, Clone, Default)]
pub struct Start {
    /// The configuration file (default: the shipped one for the domain).
    pub config: Option<PathBuf>,
    /// The results directory (default: `results/figure8` and its
    /// continuous variants).
    pub output: Option<PathBuf>,
    /// The continuous-state version.
    pub continuous: bool,
    /// The continuous-action version.
    pub continuous_actions: bool,
    /// A smoke test of the pipeline.
    pub quick: bool,
    /// `KEY=VALUE` overrides, applied after `quick`'s.
    pub set: Vec<(String, String)>,
}

/// The loaded experiment: tasks, config, results directory.
pub struct Experiment {
    /// The effective config (paths into the results directory).
    pub config: Config,
    /// The results directory.
    pub store: ResultsDir,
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

/// The tasks of a discrete or a continuous experiment, each with the
/// paper's protocol (the library's [`PaperProtocol`]).
pub enum Tasks {
    /// Grid-world MDPs.
    Discrete(PaperProtocol<FiniteMdp>),
    /// Continuous-state grid worlds.
    Continuous(PaperProtocol<ContinuousTask>),
    /// Continuous-action grid worlds.
    ContinuousActions(Box<ContinuousActionProtocol>),
}

/// The tasks as loaded, before the protocol is set up.
enum Raw {
    Discrete {
        primary: FiniteMdp,
        auxiliary: Vec<FiniteMdp>,
    },
    Continuous {
        primary: ContinuousTask,
        auxiliary: Vec<ContinuousTask>,
    },
    ContinuousActions {
        primary: ContinuousActionTask,
        auxiliary: Vec<ContinuousActionTask>,
    },
}

impl Experiment {
    /// The plan: curves and runs.
    pub fn plan(&self) -> Plan {
        Plan {
            aux_names: self.aux_names.clone(),
            random_subset: self.config.random_subset,
            runs: self.config.runs,
        }
    }

    /// Names of every curve, in job order.
    pub fn curve_ids(&self) -> Vec<String> {
        let plan = self.plan();
        plan.curves().iter().map(|c| c.name(&plan.aux_names)).collect()
    }

    /// Start points of the continuous evaluation (0 for discrete).
    pub fn evaluation_points(&self) -> usize {
        match &self.tasks {
            Tasks::Discrete { .. } | Tasks::ContinuousActions(_) => 0,
            Tasks::Continuous(p) => p.primary.evaluation.starts.len(),
        }
    }

    /// The episodes at which a run is evaluated (its checkpoints).
    pub fn checkpoints(&self) -> Vec<usize> {
        experiment::results::checkpoint_episodes(self.config.learner.episodes, self.config.checkpoint_every)
    }
}

/// `--shard I/N`, if given.
pub fn parse_shard(text: Option<&str>) -> Result<Option<Shard>> {
    text.map(|t| Shard::parse(t).map_err(|_| anyhow!("--shard takes I/N with 0 <= I < N, found {t:?}")))
        .transpose()
}

/// Runs everything of `exp` this process owns that is not on disk yet and,
/// if every run is then on disk, writes the curves, plot and report.
/// Returns whether the experiment is complete.
pub fn run_to_end(exp: &Experiment, shard: Option<Shard>, monitor: &dyn Monitor) -> Result<bool> {
    let complete = execute(exp, shard, monitor)?;
    if complete {
        report::aggregate(exp)?;
    }
    exp.store.compact_manifest()?;
    Ok(complete)
}

/// The text of the experiment's configuration: `config` if given, else the
/// shipped file (`continuous`: the continuous one) found above the current
/// directory or the binary, else the built-in copy.
pub fn config_text(config: Option<&Path>, continuous: bool) -> Result<(String, ConfigSource)> {
    if continuous {
        config_text_named(config, "experiments/figure8-continuous.toml", CONTINUOUS_CONFIG)
    } else {
        config_text_named(config, "experiments/figure8.toml", DEFAULT_CONFIG)
    }
}

/// The text of a configuration: `config` if given, else the shipped file
/// `name` found above the current directory or the binary, else `builtin`.
pub fn config_text_named(
    config: Option<&Path>,
    name: &'static str,
    builtin: &str,
) -> Result<(String, ConfigSource)> {
    Ok(match config {
        Some(path) => (
            read_input_text(path, &files::CONFIG)?,
            ConfigSource::File(path.to_path_buf()),
        ),
        None => match config::find_shipped(name) {
            Some(path) => (read_input_text(&path, &files::CONFIG)?, ConfigSource::File(path)),
            None => (builtin.to_string(), ConfigSource::Builtin(name)),
        },
    })
}

/// `--quick`'s overrides (with `continuous`: also the continuous ones).
pub fn quick_overrides(continuous: bool) -> Vec<(String, String)> {
    let mut overrides: Vec<(String, String)> = QUICK
        .iter()
        .map(|&(k, v)| (k.to_string(), v.to_string()))
        .collect();
    if continuous {
        overrides.extend(
            QUICK_CONTINUOUS
                .iter()
                .map(|&(k, v)| (k.to_string(), v.to_string())),
        );
    }
    overrides
}

/// Reads the configuration (`--config`, else the shipped file, else the
/// built-in copy) and the maps, checks everything, then opens the results
/// directory; if this created the directory and a later step fails, it is
/// removed again.
pub fn start(args: &Start, shard: Option<Shard>) -> Result<(Experiment, ConfigSource)> {
    let (text, source) = if args.continuous_actions {
        config_text_named(
            args.config.as_deref(),
            "experiments/figure8-continuous-actions.toml",
            CONTINUOUS_ACTIONS_CONFIG,
        )?
    } else {
        config_text(args.config.as_deref(), args.continuous)?
    };
    let mut overrides = if args.quick {
        quick_overrides(args.continuous)
    } else {
        Vec::new()
    };
    overrides.extend(args.set.iter().cloned());
    let mut config = Config::parse(&text, &overrides, &source.name())?;
    config.quick = args.quick;
    if args.continuous && config.continuous.is_none() {
        bail!("{}: --continuous needs a [continuous] section", source.name());
    }
    if args.continuous_actions && config.continuous_actions.is_none() {
        bail!(
            "{}: --continuous-actions needs a [continuous_actions] section",
            source.name()
        );
    }
    let output = args.output.clone().unwrap_or_else(|| {
        PathBuf::from(if config.continuous.is_some() {
            "results/figure8-continuous"
        } else if config.continuous_actions.is_some() {
            "results/figure8-continuous-actions"
        } else {
            "results/figure8"
        })
    });
    Ok((open_new(config, &source, &output, shard)?, source))
}

/// Opens (creates or continues) the results directory `output` for a
/// checked `config` read from `source`, after loading and checking its
/// maps; if this created the directory and a later step fails, it is
/// removed again.
pub fn open_new(
    config: Config,
    source: &ConfigSource,
    output: &Path,
    shard: Option<Shard>,
) -> Result<Experiment> {
    let base = match source {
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
        texts.push(read_map(path, relative, source)?);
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
    let mut created = Created::new();
    created.note_if_new(output);
    let store = store::open(output, &stored, &maps, shard)?;
    created.keep();
    Ok(Experiment::new(stored, store, loaded))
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
    read_map_file(path)
}

/// A map file's text: a regular file within [`files::MAP`]'s limit, UTF-8.
fn read_map_file(path: &Path) -> Result<String> {
    let bytes =
        files::read(path, &files::MAP).with_context(|| format!("cannot read map {}", path.display()))?;
    String::from_utf8(bytes).map_err(|_| anyhow!("map {} is not UTF-8 text", path.display()))
}

/// The auxiliary maps' names (curve ids use them).
fn aux_stems(config: &Config) -> Vec<String> {
    config.auxiliary.iter().map(|p| stem(p)).collect()
}

/// The texts of `exp`'s stored maps, primary first (as in its `maps/`).
pub fn map_texts(exp: &Experiment) -> Result<Vec<String>> {
    std::iter::once(&exp.config.primary)
        .chain(&exp.config.auxiliary)
        .map(|relative| {
            let path = exp.store.path(relative);
            std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))
        })
        .collect()
}

/// The experiment stored in `dir`.
pub fn resume_experiment(dir: &Path) -> Result<Experiment> {
    let (store, config) = store::existing(dir)?;
    let (primary_path, aux_paths) = config.map_paths(dir);
    let mut texts = Vec::new();
    let mut labels = Vec::new();
    for path in std::iter::once(&primary_path).chain(&aux_paths) {
        texts.push(read_map_file(path)?);
        labels.push(path.display().to_string());
    }
    let loaded = load(&config, &labels, &texts, &aux_stems(&config))?;
    Ok(Experiment::new(config, store, loaded))
}

/// The experiment stored in `dir`, continued as `shard` (which must be the
/// shard the directory holds, or `None` for a whole experiment).
pub fn resume(dir: &Path, shard: Option<Shard>) -> Result<Experiment> {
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
    tasks: Raw,
    space: ActionSpace,
    aux_names: Vec<String>,
    optimum: f64,
}

impl Experiment {
    fn new(config: Config, store: ResultsDir, loaded: Loaded) -> Self {
        let aux_names = loaded.aux_names;
        let tasks = match loaded.tasks {
            Raw::Discrete { primary, auxiliary } => {
                let rtp = AuxiliaryRtp {
                    rtp: config.rtp(),
                    clip_targets: false,
                };
                let learners = [
                    config.primary_learner(),
                    config.auxiliary_learner(),
                    config.auxiliary_learner(),
                ];
                Tasks::Discrete(paper_protocol(
                    &config,
                    &aux_names,
                    (primary, auxiliary),
                    learners,
                    rtp,
                ))
            }
            Raw::Continuous { primary, auxiliary } => {
                let c = config.continuous.as_ref().expect("a continuous config");
                let learners = [
                    config.primary_learner(),
                    config.auxiliary_learner(),
                    config.continuous_own_learner(c),
                ];
                let rtp = primary.regions.auxiliary();
                Tasks::Continuous(paper_protocol(
                    &config,
                    &aux_names,
                    (primary, auxiliary),
                    learners,
                    rtp,
                ))
            }
            Raw::ContinuousActions { primary, auxiliary } => {
                let width = config
                    .continuous_actions
                    .as_ref()
                    .expect("a continuous-action config")
                    .width;
                Tasks::ContinuousActions(Box::new(ContinuousActionProtocol {
                    primary,
                    auxiliary,
                    aux_names: aux_names.clone(),
                    sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
                    learner: config.primary_learner(),
                    solver: config.auxiliary_solver.solver,
                    auxiliary_learner: config.auxiliary_learner(),
                    rtp: AuxiliaryRtp {
                        rtp: config.rtp(),
                        clip_targets: false,
                    },
                    width,
                    seed: config.seed,
                    checkpoint_every: config.checkpoint_every,
                }))
            }
        };
        Self {
            primary_name: stem(&config.primary),
            aux_names: aux_names.clone(),
            config,
            store,
            tasks,
            space: loaded.space,
            optimum: loaded.optimum,
        }
    }
}

/// The paper's protocol on `tasks` (primary, auxiliary) with `learners`
/// (primary, auxiliary, for O) and `rtp`, named and seeded by `config`.
fn paper_protocol<T>(
    config: &Config,
    aux_names: &[String],
    (primary, auxiliary): (T, Vec<T>),
    [learner, auxiliary_learner, own_learner]: [QLearning; 3],
    rtp: AuxiliaryRtp,
) -> PaperProtocol<T> {
    PaperProtocol {
        primary,
        primary_name: stem(&config.primary),
        auxiliary,
        aux_names: aux_names.to_vec(),
        sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
        learner,
        auxiliary_learner,
        own_learner,
        solver: config.auxiliary_solver.solver,
        rtp,
        seed: config.seed,
        checkpoint_every: config.checkpoint_every,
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
    let aux_names = aux_names.to_vec();
    if config.continuous_actions.is_some() {
        let world = ContinuousActionWorld::default();
        let compile = |label: &String, text: &String| -> Result<ContinuousActionTask> {
            let map = Map::parse(text, false).map_err(|e| anyhow!("{label}:{e}"))?;
            world.compile(&map).map_err(|e| anyhow!("{label}: {e}"))
        };
        let primary = compile(&labels[0], &texts[0])?;
        let auxiliary = labels[1..]
            .iter()
            .zip(&texts[1..])
            .map(|(l, t)| compile(l, t))
            .collect::<Result<Vec<_>>>()?;
        let pieces = Pieces::new((world.p_min, world.p_max), &config.learner.coding)
            .map_err(|e| anyhow!("learner: {e}"))?;
        let optimum = ContinuousOptimum::solve(&primary, None, SolveOptions::default())
            .solution
            .average_value();
        return Ok(Loaded {
            tasks: Raw::ContinuousActions { primary, auxiliary },
            space: pieces.space().clone(),
            aux_names,
            optimum,
        });
    }
    let space = primary_mdp.actions().clone();
    let (tasks, optimum) = match &config.continuous {
        None => {
            let optimum = optimal.solution.average_value();
            (
                Raw::Discrete {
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
            let discretization = Discretization {
                per_cell: c.points_per_cell,
            };
            let regions = RegionRtp {
                rtp: config.rtp(),
                regions_per_cell: c.regions_per_cell,
                ..RegionRtp::paper()
            };
            regions.check()?;
            let auxiliary = labels[1..]
                .iter()
                .zip(&texts[1..])
                .map(|(l, t)| {
                    Ok(ContinuousTask {
                        world: world(l, t)?,
                        discretization,
                        evaluation: Evaluation {
                            starts: Vec::new(),
                            monte_carlo: MonteCarlo::default(),
                        },
                        regions,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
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
                Raw::Continuous {
                    primary: ContinuousTask {
                        world: primary_world,
                        discretization,
                        evaluation,
                        regions,
                    },
                    auxiliary,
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

/// Runs everything this process owns that is not on disk yet (the
/// library's runner, with this results directory as its store). Returns
/// whether every run of every curve is now on disk.
fn execute(exp: &Experiment, shard: Option<Shard>, monitor: &dyn Monitor) -> Result<bool> {
    let checkpoints = exp.checkpoints();
    let store = DirStore {
        dir: &exp.store,
        space: &exp.space,
        aux_names: &exp.aux_names,
        checkpoints: &checkpoints,
    };
    let plan = exp.plan();
    monitor.begin(exp);
    let watch = monitor.watch();
    let complete = match &exp.tasks {
        Tasks::Discrete(protocol) => experiment::execute(&plan, protocol, &store, shard, watch),
        Tasks::Continuous(protocol) => experiment::execute(&plan, protocol, &store, shard, watch),
        Tasks::ContinuousActions(protocol) => {
            experiment::execute(&plan, protocol.as_ref(), &store, shard, watch)
        }
    };
    monitor.finished();
    report_damaged(exp, monitor);
    Ok(complete?)
}

/// What a front door shows while an experiment runs: the runner's progress
/// ([`Watch`]) and one-line notes (damaged files being recomputed, sweep
/// cells starting).
pub trait Monitor: Sync {
    /// The runner's progress.
    fn watch(&self) -> &dyn Watch;
    /// The runner is about to work on `exp`.
    fn begin(&self, exp: &Experiment) {
        let _ = exp;
    }
    /// The runner has stopped (finish progress bars).
    fn finished(&self) {}
    /// A note for the user (a damaged file is recomputed).
    fn note(&self, line: &str) {
        let _ = line;
    }
    /// A status line (a sweep cell starts).
    fn status(&self, line: &str) {
        let _ = line;
    }
}

/// The silent monitor.
impl Monitor for () {
    fn watch(&self) -> &dyn Watch {
        &()
    }
}

/// Says which damaged files are recomputed (one line).
fn report_damaged(exp: &Experiment, monitor: &dyn Monitor) {
    let damaged = exp.store.take_damaged();
    if !damaged.is_empty() {
        let list: Vec<String> = damaged.iter().map(|(f, why)| format!("{f} ({why})")).collect();
        monitor.note(&format!(
            "recomputing {} damaged file{} in {}: {}",
            damaged.len(),
            if damaged.len() == 1 { "" } else { "s" },
            exp.store.dir().display(),
            list.join(", ")
        ));
    }
}
