//! The paper's Figure 8 experiment in a results directory, resumable and
//! shardable: what `atx figure8` and the Python package's `figure8` run.

pub mod domain;
pub mod merge;
pub mod report;
pub mod shipped;
pub mod store;

use std::path::{Path, PathBuf};

use action_transfer::experiment::{self, DirStore, Plan, ResultsDir, Shard, Watch};
use action_transfer::mdp::ActionSpace;
use anyhow::{Context, Result, anyhow, bail};

use crate::io::{Created, read_input_text};
use action_transfer::experiment::config::{CheckedConfig, Config, stem};
use action_transfer::files;
use domain::{Domain, DomainOf as _, DomainTasks, Loaded};
use shipped::{ConfigSource, QUICK};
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
    pub continuous_states: bool,
    /// The continuous-action version.
    pub continuous_actions: bool,
    /// The mountain-car version.
    pub mountain_car: bool,
    /// A smoke test of the pipeline.
    pub quick: bool,
    /// `KEY=VALUE` overrides, applied after `quick`'s.
    pub set: Vec<(String, String)>,
}

/// The loaded experiment: tasks, config, results directory.
pub struct Experiment {
    /// The effective config (paths into the results directory), checked.
    pub config: CheckedConfig,
    /// The results directory.
    pub store: ResultsDir,
    /// The primary map's name.
    pub primary_name: String,
    /// The auxiliary maps' names.
    pub aux_names: Vec<String>,
    /// The tasks, with their domain's protocol.
    pub tasks: Box<dyn DomainTasks>,
    /// The shared action space.
    pub space: ActionSpace,
    /// The line at the top of the plot: the primary's exact optimal average
    /// value (continuous: the discrete task's, over the empty cells), if
    /// known.
    pub optimum: Option<f64>,
}

impl Experiment {
    /// The plan: curves and runs.
    pub fn plan(&self) -> Plan {
        Plan {
            aux_names: self.aux_names.clone(),
            random_subset: self.config.random_subset,
            readmit: self.config.readmit.is_some(),
            runs: self.config.runs,
        }
    }

    /// Names of every curve, in job order.
    pub fn curve_ids(&self) -> Vec<String> {
        let plan = self.plan();
        plan.curves().iter().map(|c| c.name(&plan.aux_names)).collect()
    }

    /// Start points of a Monte Carlo evaluation (0 if evaluated exactly).
    pub fn evaluation_points(&self) -> usize {
        self.tasks.evaluation_points()
    }

    /// The experiment's domain.
    pub fn domain(&self) -> &'static dyn Domain {
        self.config.domain()
    }

    /// The episodes at which a run is evaluated (its checkpoints).
    pub fn checkpoints(&self) -> Vec<usize> {
        experiment::checkpoint_episodes(self.config.learner.episodes, self.config.checkpoint_every)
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

/// The text of `domain`'s configuration: `config` if given, else the
/// shipped file found above the current directory or the binary, else the
/// built-in copy.
pub fn config_text(config: Option<&Path>, domain: &dyn Domain) -> Result<(String, ConfigSource)> {
    let (name, builtin) = domain.shipped_config();
    config_text_named(config, name, builtin)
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
        None => match shipped::find_shipped(name) {
            Some(path) => (read_input_text(&path, &files::CONFIG)?, ConfigSource::File(path)),
            None => (builtin.to_string(), ConfigSource::Builtin(name)),
        },
    })
}

/// `--quick`'s overrides for `domain`.
pub fn quick_overrides(domain: &dyn Domain) -> Vec<(String, String)> {
    QUICK
        .iter()
        .chain(domain.quick_overrides())
        .map(|&(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// Reads the configuration (`--config`, else the shipped file, else the
/// built-in copy) and the maps, checks everything, then opens the results
/// directory; if this created the directory and a later step fails, it is
/// removed again.
pub fn start(args: &Start, shard: Option<Shard>) -> Result<(Experiment, ConfigSource)> {
    let wanted = domain::by_flags(args.continuous_states, args.continuous_actions, args.mountain_car);
    let (text, source) = config_text(args.config.as_deref(), wanted)?;
    let mut overrides = if args.quick {
        quick_overrides(wanted)
    } else {
        Vec::new()
    };
    overrides.extend(args.set.iter().cloned());
    let config = Config::parse(&text, &overrides, &source.name())?.with_quick(args.quick);
    if let (Some(flag), Some(section)) = (wanted.flag(), wanted.section())
        && config.domain().section() != Some(section)
    {
        bail!("{}: {flag} needs a [{section}] section", source.name());
    }
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(config.domain().default_output()));
    Ok((open_new(config, &source, &output, shard)?, source))
}

/// Opens (creates or continues) the results directory `output` for a
/// checked `config` read from `source`, after loading and checking its
/// maps; if this created the directory and a later step fails, it is
/// removed again.
pub fn open_new(
    config: CheckedConfig,
    source: &ConfigSource,
    output: &Path,
    shard: Option<Shard>,
) -> Result<Experiment> {
    Ok(new_or_checked(config, source, Some(output), shard)?.expect("opened"))
}

/// Reads and checks what [`open_new`] reads and checks for `config` (its
/// maps, its tasks, their memory against `memory_limit`), writing nothing:
/// a sweep checks every cell so before it runs any.
pub fn check_new(config: &CheckedConfig, source: &ConfigSource) -> Result<()> {
    new_or_checked(config.clone(), source, None, None).map(|_| ())
}

/// [`open_new`], or with no `output` [`check_new`].
fn new_or_checked(
    config: CheckedConfig,
    source: &ConfigSource,
    output: Option<&Path>,
    shard: Option<Shard>,
) -> Result<Option<Experiment>> {
    let base = match source {
        ConfigSource::File(path) => path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
        ConfigSource::Builtin(_) => PathBuf::from("experiments"),
    };
    if config.domain().given_tasks() {
        // Says how to run it (a front door that builds the tasks).
        config.domain().load(&config, &[], &[])?;
    }
    if let Some(texts) = config.domain().task_texts(&config) {
        let labels: Vec<String> = std::iter::once(&config.primary)
            .chain(&config.auxiliary)
            .map(|name| format!("{} task {}", source.name(), stem(name)))
            .collect();
        return open_with(config, output, shard, texts, &|stored, texts| {
            stored.domain().load(stored, &labels, texts)
        });
    }
    let (primary_path, aux_paths) = config.map_paths(&base);
    let mut texts = Vec::new();
    for (path, relative) in std::iter::once(&primary_path)
        .zip(std::iter::once(&config.primary))
        .chain(aux_paths.iter().zip(&config.auxiliary))
    {
        texts.push(read_map(path, relative, source)?);
    }
    let labels: Vec<String> = std::iter::once(&primary_path)
        .chain(&aux_paths)
        .map(|p| p.display().to_string())
        .collect();
    open_with(config, output, shard, texts, &|stored, texts| {
        stored.domain().load(stored, &labels, texts)
    })
}

/// Opens (creates or continues) `output` for a checked `config` whose tasks
/// the front door builds itself: Python's `figure8` on Gymnasium
/// environments. `descriptions` (primary first) describe the tasks and are
/// stored as their `maps/NAME.txt`, so a directory continues only with the
/// same tasks; `load` builds them, given the configuration as stored. If
/// this created the directory and a later step fails, it is removed again.
pub fn open_given(
    config: CheckedConfig,
    output: &Path,
    shard: Option<Shard>,
    descriptions: Vec<String>,
    load: &dyn Fn(&CheckedConfig) -> Result<Loaded>,
) -> Result<Experiment> {
    if descriptions.len() != 1 + config.auxiliary.len() {
        bail!(
            "{} task descriptions for {} tasks",
            descriptions.len(),
            1 + config.auxiliary.len()
        );
    }
    Ok(
        open_with(config, Some(output), shard, descriptions, &|stored, _| {
            load(stored)
        })?
        .expect("opened"),
    )
}

/// What [`open_new`] and [`open_given`] share: the stored configuration,
/// the tasks loaded (and so validated) and their largest job's memory
/// checked against `memory_limit` before anything is written, then the
/// directory (none without `output`: the checks alone).
fn open_with(
    config: CheckedConfig,
    output: Option<&Path>,
    shard: Option<Shard>,
    texts: Vec<String>,
    load: &dyn Fn(&CheckedConfig, &[String]) -> Result<Loaded>,
) -> Result<Option<Experiment>> {
    let names = store::stored_names(&config, &texts);
    let stored = rewrite_paths(&config, &names)?;
    let loaded = load(&stored, &texts)?;
    loaded
        .tasks
        .footprint(&stored)?
        .check(stored.memory_limit, "memory_limit")?;
    let Some(output) = output else {
        return Ok(None);
    };
    let maps: Vec<(String, String)> = std::iter::once(&names.0)
        .chain(&names.1)
        .map(|n| format!("{n}.txt"))
        .zip(texts)
        .collect();
    let mut created = Created::new();
    created.note_if_new(output);
    let store = store::open(output, &stored, &maps, shard)?;
    created.keep();
    Ok(Some(Experiment::new(stored, store, loaded)))
}

/// A map's text: from its file; for the built-in configuration, the shipped
/// maps it names (`../maps/NAME.txt`) are the copies compiled in.
fn read_map(path: &Path, relative: &str, source: &ConfigSource) -> Result<String> {
    if matches!(source, ConfigSource::Builtin(_))
        && let Some(&(_, text)) = shipped::BUILTIN_MAPS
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
    let loaded = config.domain().load(&config, &labels, &texts)?;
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

impl Experiment {
    fn new(config: CheckedConfig, store: ResultsDir, loaded: Loaded) -> Self {
        Self {
            primary_name: stem(&config.primary),
            aux_names: aux_stems(&config),
            config,
            store,
            tasks: loaded.tasks,
            space: loaded.space,
            optimum: loaded.optimum,
        }
    }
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
    let complete = exp.tasks.execute(&plan, &store, shard, watch);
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
