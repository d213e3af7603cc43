//! The experiment's configuration: everything that determines a Figure 8
//! experiment's results, spelt in TOML (every key overridable with
//! `--set KEY=VALUE` or a Python keyword), checked once into a
//! [`CheckedConfig`] that every front door opens an experiment with.
//!
//! The limits and cross-field rules live here and nowhere else: the `atx`
//! command line, its sweeps and the Python package all parse through
//! [`Config::parse`] (or build a [`Config`] and call [`Config::checked`]),
//! so the same input gives the same one-line [`ConfigError`] from each.
//!
//! ```
//! use action_transfer::experiment::config::{Config, DomainSection};
//!
//! let text = r#"
//! seed = 1
//! runs = 10
//! checkpoint_every = 1000
//! significance = 0.05
//! random_subset = false
//! primary = "primary.txt"
//! auxiliary = ["aux_a.txt"]
//!
//! [learner]
//! episodes = 5000
//! steps_per_episode = 100
//! alpha = 0.1
//! epsilon = 0.1
//! initial_q = 10.0
//! tilings = 8
//! tile_width = 0.08
//!
//! [auxiliary_solver]
//! solver = "exact"
//! learner = { episodes = 1000, steps_per_episode = 100, alpha = 0.1, epsilon = 0.1, initial_q = 10.0, tilings = 1, tile_width = 0.0 }
//!
//! [rtp]
//! phi = 0.1
//! trials = 10
//! value_range = "model"
//! "#;
//! let config = Config::parse(text, &[("rtp.phi".into(), "0.2".into())], "example.toml").unwrap();
//! assert_eq!(config.rtp.phi, 0.2);
//! assert!(matches!(config.domain_section(), DomainSection::Grid));
//!
//! let bad = Config::parse(text, &[("rtp.phi".into(), "1.5".into())], "example.toml");
//! assert!(bad.unwrap_err().to_string().contains("rtp.phi"));
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::limits::{
    MAX_EPISODES, MAX_EVALUATION_EPISODES, MAX_RUNS, MAX_STEPS, check_count, check_curve_size,
};
use super::memory::MemoryLimit;
use super::overrides;
use super::sha256_hex;
use crate::continuous_states::ContinuousOptions;
use crate::error::{ConfigError, bail_config as bail};
use crate::learn::{ActionCoding, BestSoFar, QLearning};
use crate::mountain_car::MountainCarOptions;
use crate::transfer::{Readmission, Rtp, Solver, ValueRange};

type Result<T> = std::result::Result<T, ConfigError>;

/// Everything that determines the experiment's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Master seed: every run's random stream derives from it.
    #[serde(with = "seed")]
    pub seed: u64,
    /// Runs per curve.
    pub runs: usize,
    /// Episodes between exact evaluations of the greedy policy.
    pub checkpoint_every: usize,
    /// Significance level of the pairwise Welch tests.
    pub significance: f64,
    /// Also learn with random subsets of the RTP set's size.
    pub random_subset: bool,
    /// Also learn T and R with re-admission of the excluded actions (the
    /// curves `T+-aux` and `R+-aux`): `readmit = true` for the defaults, or
    /// `readmit = { share = S, margin = M, initial_q = Q, whole_groups = B }`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "crate::transfer::readmit_key"
    )]
    pub readmit: Option<Readmission>,
    /// Which greedy policies the best-so-far curves count: `"learned"`
    /// (from the first checkpoint after learning begins) or
    /// `"including-untrained"` (also the policy at episode 0).
    #[serde(default)]
    pub best_so_far: BestSoFar,
    /// The primary map (relative to the config file).
    pub primary: String,
    /// The auxiliary maps (relative to the config file).
    pub auxiliary: Vec<String>,
    /// The primary-task learner (`learner.episodes` per run).
    pub learner: QLearning,
    /// How the auxiliary tasks are solved.
    pub auxiliary_solver: AuxiliarySolver,
    /// RTP's parameters.
    pub rtp: Rtp,
    /// Present for the continuous-state version of the experiment (the
    /// section `[continuous]`).
    #[serde(rename = "continuous", default, skip_serializing_if = "Option::is_none")]
    pub continuous_states: Option<ContinuousStatesConfig>,
    /// Present for the continuous-action version of the experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuous_actions: Option<ContinuousActionsConfig>,
    /// Present for the experiment on Python (Gymnasium) environments: the
    /// tasks are the environments Python's `figure8` is given, named by
    /// `primary` and `auxiliary`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gymnasium: Option<GymnasiumConfig>,
    /// Present for the experiment on mountain car: the tasks are cars
    /// named by `primary` and `auxiliary`, differing in their engine's
    /// power.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mountain_car: Option<MountainCarConfig>,
    /// Set by `--quick`: the report says that the run is a smoke test of the
    /// pipeline, not a reproduction.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub quick: bool,
    /// The most memory one job of the experiment may take (its tables, RTP's
    /// copies and fixed sets; see [`memory`](super::memory)): a number of
    /// bytes or a size such as `"8GiB"`; 4 GiB if absent, and written only
    /// when it differs. It changes no result.
    #[serde(default, skip_serializing_if = "MemoryLimit::is_default")]
    pub memory_limit: MemoryLimit,
}

/// The continuous-state grid world, its evaluation and its RTP regions
/// (docs/method.md, section 7); the learners' tilings over (x, y) are
/// `learner.state_tilings` and `learner.state_tile_width`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinuousStatesConfig {
    /// Half-width of the uniform noise on a move's length, in cells.
    pub noise: f64,
    /// Episodes of the long run on the primary that estimates O (with the
    /// auxiliary learner).
    pub own_episodes: usize,
    /// Points per cell side of the lattice for relevance and evaluation.
    pub points_per_cell: usize,
    /// Monte Carlo rollouts per start point.
    pub rollouts: usize,
    /// Rollout horizon.
    pub horizon: usize,
    /// RTP regions per cell side (1 = whole cells).
    pub regions_per_cell: usize,
}

/// The continuous-action grid world's sets (docs/method.md, section 8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinuousActionsConfig {
    /// Each `p` a greedy policy uses is widened to `[p - width, p + width]`.
    pub width: f64,
}

/// How the tasks of the experiment on Python (Gymnasium) environments are
/// learned and scored; the learners' episode lengths are their
/// `steps_per_episode` (besides the environment's own time limit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymnasiumConfig {
    /// The discount factor of every task.
    pub gamma: f64,
    /// Episodes of the long run on the primary that estimates O (with the
    /// auxiliary learner).
    pub own_episodes: usize,
    /// Greedy episodes per score of a policy.
    pub eval_episodes: usize,
    /// Step cap of a scoring episode.
    pub eval_horizon: usize,
    /// Seed of the first scoring episode (episode `k` is reset with
    /// `eval_seed + k`, the same for every curve).
    #[serde(with = "seed")]
    pub eval_seed: u64,
    /// Tiles per tiling in each dimension of a `Box` observation: one count
    /// for every dimension, or one per dimension.
    pub tiles_per_dim: Vec<usize>,
    /// Cells per dimension of RTP's fixed regions over a `Box`.
    pub region_cells: usize,
    /// Observations an auxiliary run keeps (a uniform sample) to count
    /// relevance over a `Box`.
    pub relevance_samples: usize,
    /// `[low, high]` per dimension to clip `Box` observations into (for an
    /// unbounded or too wide `Box`), or absent for the space's own bounds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Vec<[f64; 2]>>,
}

/// The experiment on mountain car (Sutton and Barto's, with `levels`
/// throttle levels): every task is the same car but for its engine's power,
/// `power.NAME`; greedy policies are evaluated by Monte Carlo from `starts`
/// positions evenly spaced over [-0.6, -0.4] at rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountainCarConfig {
    /// Throttle levels evenly spaced over [-1, 1].
    pub levels: usize,
    /// The goal's position.
    pub goal: f64,
    /// Extra cost per step of `throttle_cost * a^2`.
    pub throttle_cost: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Episodes of the long run on the primary that estimates O (with the
    /// auxiliary learner).
    pub own_episodes: usize,
    /// Evaluation start positions.
    pub starts: usize,
    /// Monte Carlo rollouts per start.
    pub rollouts: usize,
    /// Rollout horizon (steps).
    pub horizon: usize,
    /// Points per dimension of the lattice over which relevance is counted.
    pub relevance_lattice: usize,
    /// Cells per dimension of RTP's grid of fixed regions.
    pub region_cells: usize,
    /// Each task's engine power, by name (`primary` and every
    /// `auxiliary` name one).
    pub power: std::collections::BTreeMap<String, f64>,
}

/// How the auxiliary tasks are solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuxiliarySolver {
    /// `q-learning` (the paper's) or `exact`.
    pub solver: Solver,
    /// The Q-learner (with RTP's perturbed tables beside it) for
    /// `q-learning`.
    pub learner: QLearning,
}

/// A [`Config`] that passed every check (its limits and cross-field
/// rules, its domain's rules): the only form an experiment is opened with,
/// so an unchecked configuration never reaches the tasks (linfa's
/// `ParamGuard` pattern, as the library's `Valid<QLearning>`). Read it
/// through `Deref`; change it by [`into_inner`](Self::into_inner) and
/// [`Config::checked`] again.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedConfig(Config);

impl std::ops::Deref for CheckedConfig {
    type Target = Config;

    fn deref(&self) -> &Config {
        &self.0
    }
}

impl CheckedConfig {
    /// The configuration itself, to change and check again.
    pub fn into_inner(self) -> Config {
        self.0
    }

    /// Marks the run as `--quick`'s smoke test (or not); a note for the
    /// report, which no check depends on.
    pub fn with_quick(mut self, quick: bool) -> Self {
        self.0.quick = quick;
        self
    }
}

impl Config {
    /// Parses TOML, applies `key=value` overrides (dotted keys, TOML
    /// values), and checks the result. Unknown keys are errors; every
    /// error is one line naming `source` and the key.
    pub fn parse(text: &str, overrides: &[(String, String)], source: &str) -> Result<CheckedConfig> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e| ConfigError::new(format!("{source}: {e}")))?;
        overrides::apply(&mut table, overrides)?;
        let config: Config = overrides::deserialize(table, source)?;
        config.checked().map_err(|e| e.context(source))
    }

    /// The configuration checked: its limits, cross-field rules and its
    /// domain's rules.
    pub fn checked(self) -> Result<CheckedConfig> {
        self.check()?;
        Ok(CheckedConfig(self))
    }

    /// The config as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serialises")
    }

    fn check(&self) -> Result<()> {
        if self.runs == 0 {
            bail!("runs must be at least 1");
        }
        if self.checkpoint_every == 0 {
            bail!("checkpoint_every must be at least 1");
        }
        check_count("runs", self.runs, MAX_RUNS)?;
        for (section, learner) in [
            ("learner", &self.learner),
            ("auxiliary_solver.learner", &self.auxiliary_solver.learner),
        ] {
            overrides::check_learner(section, learner)?;
        }
        check_curve_size(self.runs, self.learner.episodes, self.checkpoint_every)?;
        check_count("rtp.trials", self.rtp.trials, 1_000)?;
        if !(self.significance > 0.0 && self.significance < 1.0) {
            bail!("significance must be in (0, 1), found {}", self.significance);
        }
        if self.auxiliary.is_empty() {
            bail!("auxiliary must list at least one map");
        }
        let mut stems: Vec<String> = self.auxiliary.iter().map(|p| stem(p)).collect();
        stems.sort();
        if stems.windows(2).any(|w| w[0] == w[1]) {
            bail!("auxiliary maps must have distinct file names");
        }
        self.rtp().check().map_err(|e| overrides::in_section("rtp", e))?;
        if let Some(r) = &self.readmit {
            r.check()?;
            r.check_start(self.learner.initial_q)?;
        }
        self.check_domain()?;
        self.auxiliary_solver
            .solver
            .check_rtp(&self.rtp)
            .map_err(|e| overrides::in_section("rtp", e))?;
        Ok(())
    }

    /// The primary learner.
    pub fn primary_learner(&self) -> QLearning {
        self.learner.clone()
    }

    /// The auxiliary learner.
    pub fn auxiliary_learner(&self) -> QLearning {
        self.auxiliary_solver.learner.clone()
    }

    /// The continuous world's options.
    pub fn continuous_world(&self, c: &ContinuousStatesConfig) -> ContinuousOptions {
        ContinuousOptions {
            noise: c.noise,
            ..ContinuousOptions::default()
        }
    }

    /// The learner of the long run on a primary without a model that
    /// estimates O: the auxiliary learner for `episodes` (a domain's
    /// `own_episodes`).
    pub fn own_learner(&self, episodes: usize) -> QLearning {
        QLearning {
            episodes,
            ..self.auxiliary_learner()
        }
    }

    /// RTP's parameters.
    pub fn rtp(&self) -> Rtp {
        self.rtp
    }

    /// What the auxiliary tasks' sets (T, R, and the continuous version's
    /// learned O) depend on, as the SHA-256 of a canonical text: the whole
    /// configuration (map paths as stored in a results directory, so
    /// `maps/NAME.txt`), the SHA-256 of `maps` (their texts, primary first),
    /// and without the keys that only the primary
    /// runs and the report read ([`Config::PRIMARY_ONLY`]). A key that is
    /// added to the configuration is in it unless it is declared there, so
    /// two configurations that could give different sets never share a key.
    pub fn auxiliary_key(&self, maps: &[String]) -> String {
        let mut doc = serde_json::to_value(self).expect("a config serialises");
        let table = doc.as_object_mut().expect("a config is a table");
        // How much memory a job may take changes no set.
        table.remove("memory_limit");
        for key in Self::PRIMARY_ONLY {
            let (section, field) = key.split_once('.').unwrap_or((key, ""));
            if field.is_empty() {
                table.remove(section);
            } else if let Some(inner) = table.get_mut(section).and_then(|v| v.as_object_mut()) {
                inner.remove(field);
            }
        }
        // The continuous-action sets are built from the primary learner's
        // coding over p (its pieces); every other domain's from the
        // auxiliary solver alone.
        if !self.domain_section().sets_read_primary_learner() {
            table.remove("learner");
        }
        // Map names stay (they name the random streams); their contents
        // count, not where they were read from.
        let hashes: Vec<String> = maps.iter().map(|m| sha256_hex(m.as_bytes())).collect();
        table.insert("map_sha256".into(), hashes.into());
        sha256_hex(doc.to_string().as_bytes())
    }

    /// The keys that only the primary runs and the report read: never part
    /// of [`Config::auxiliary_key`]. (`learner` is left out too, except
    /// with continuous actions.)
    pub const PRIMARY_ONLY: &'static [&'static str] = &[
        "runs",
        "checkpoint_every",
        "significance",
        "random_subset",
        "readmit",
        "best_so_far",
        "quick",
        "learner.episodes",
        "learner.steps_per_episode",
        "learner.alpha",
        "learner.epsilon",
        "learner.initial_q",
    ];

    /// Map paths resolved against `base` (the config file's folder).
    pub fn map_paths(&self, base: &Path) -> (PathBuf, Vec<PathBuf>) {
        (
            base.join(&self.primary),
            self.auxiliary.iter().map(|p| base.join(p)).collect(),
        )
    }
}

/// A map's name in results: its file stem (`aux_a`).
pub fn stem(path: &str) -> String {
    Path::new(path)
        .file_stem()
        .map_or_else(|| path.to_string(), |s| s.to_string_lossy().into_owned())
}

/// The domain a configuration's section selects, with that section: the
/// one place that tells the domains apart by their sections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DomainSection<'a> {
    /// The paper's grid world (no domain section).
    Grid,
    /// The continuous-state grid world (`[continuous]`).
    ContinuousStates(&'a ContinuousStatesConfig),
    /// The continuous-action grid world (`[continuous_actions]`).
    ContinuousActions(&'a ContinuousActionsConfig),
    /// Python (Gymnasium) environments (`[gymnasium]`).
    Gymnasium(&'a GymnasiumConfig),
    /// Mountain car (`[mountain_car]`).
    MountainCar(&'a MountainCarConfig),
}

impl DomainSection<'_> {
    /// Whether O is learned (the primary has no model), so that the
    /// auxiliary key determines it too.
    pub fn learns_own_set(self) -> bool {
        matches!(
            self,
            Self::ContinuousStates(_) | Self::Gymnasium(_) | Self::MountainCar(_)
        )
    }

    /// Whether the auxiliary tasks' sets depend on the primary learner
    /// (the continuous-action sets are built from its coding over p).
    pub fn sets_read_primary_learner(self) -> bool {
        matches!(self, Self::ContinuousActions(_))
    }

    /// The section's own rules and the rules it sets on the rest of
    /// `config`.
    fn check(self, config: &Config) -> Result<()> {
        match self {
            Self::Grid => Ok(()),
            Self::ContinuousStates(c) => c.check(config),
            Self::ContinuousActions(a) => a.check(config),
            Self::Gymnasium(g) => g.check(config),
            Self::MountainCar(m) => m.check(config),
        }
    }
}

impl Config {
    /// The configuration's domain, by its section.
    pub fn domain_section(&self) -> DomainSection<'_> {
        if let Some(c) = &self.continuous_states {
            DomainSection::ContinuousStates(c)
        } else if let Some(a) = &self.continuous_actions {
            DomainSection::ContinuousActions(a)
        } else if let Some(g) = &self.gymnasium {
            DomainSection::Gymnasium(g)
        } else if let Some(m) = &self.mountain_car {
            DomainSection::MountainCar(m)
        } else {
            DomainSection::Grid
        }
    }

    /// Checks the configuration's domain section: at most one, and the
    /// rules of the domain it selects.
    fn check_domain(&self) -> Result<()> {
        let sections = [
            self.continuous_states.is_some(),
            self.continuous_actions.is_some(),
            self.gymnasium.is_some(),
            self.mountain_car.is_some(),
        ];
        if sections.iter().filter(|&&s| s).count() > 1 {
            bail!(
                "a config has at most one of [continuous] (continuous states), [continuous_actions], \
                 [gymnasium] and [mountain_car]"
            );
        }
        self.domain_section().check(self)
    }
}

impl ContinuousStatesConfig {
    fn check(&self, config: &Config) -> Result<()> {
        check_count("continuous.own_episodes", self.own_episodes, MAX_EPISODES)?;
        check_count("continuous.horizon", self.horizon, MAX_STEPS)?;
        check_count("continuous.rollouts", self.rollouts, 10_000)?;
        check_count("continuous.points_per_cell", self.points_per_cell, 100)?;
        check_count("continuous.regions_per_cell", self.regions_per_cell, 100)?;
        if config.auxiliary_solver.solver == Solver::Exact {
            bail!("the continuous experiment has no model: auxiliary_solver.solver must be \"q-learning\"");
        }
        config
            .continuous_world(self)
            .check()
            .map_err(|e| ConfigError::new(format!("continuous: {e}")))?;
        if self.own_episodes == 0 || self.points_per_cell == 0 || self.rollouts == 0 || self.horizon == 0 {
            bail!("continuous: own_episodes, points_per_cell, rollouts and horizon must be at least 1");
        }
        if self.regions_per_cell == 0 {
            bail!("continuous: regions_per_cell must be at least 1");
        }
        Ok(())
    }
}

impl ContinuousActionsConfig {
    fn check(&self, config: &Config) -> Result<()> {
        if !(self.width.is_finite() && self.width >= 0.0) {
            bail!(
                "continuous_actions.width must be a non-negative number, found {}",
                self.width
            );
        }
        if !matches!(config.learner.coding, ActionCoding::TileCoded { .. }) {
            bail!("continuous actions need tile coding over p: learner.tile_width must be positive");
        }
        Ok(())
    }
}

impl GymnasiumConfig {
    fn check(&self, config: &Config) -> Result<()> {
        if !(0.0..1.0).contains(&self.gamma) {
            bail!("gymnasium.gamma must be in [0, 1), found {}", self.gamma);
        }
        check_counts(&[
            ("gymnasium.own_episodes", self.own_episodes, MAX_EPISODES),
            (
                "gymnasium.eval_episodes",
                self.eval_episodes,
                MAX_EVALUATION_EPISODES,
            ),
            ("gymnasium.eval_horizon", self.eval_horizon, MAX_STEPS),
            ("gymnasium.region_cells", self.region_cells, 10_000),
            ("gymnasium.relevance_samples", self.relevance_samples, 10_000_000),
        ])?;
        if self.eval_seed.checked_add(self.eval_episodes as u64).is_none() {
            bail!(
                "gymnasium.eval_seed leaves no room for {} scoring episodes' seeds below 2**64",
                self.eval_episodes
            );
        }
        if self.tiles_per_dim.is_empty() || self.tiles_per_dim.contains(&0) {
            bail!("gymnasium.tiles_per_dim must list one or more counts, each at least 1");
        }
        if let Some(bounds) = &self.bounds {
            if bounds.is_empty() {
                bail!("gymnasium.bounds must give [low, high] for at least one dimension");
            }
            for (i, [low, high]) in bounds.iter().enumerate() {
                if !(low.is_finite() && high.is_finite() && low < high) {
                    bail!(
                        "gymnasium.bounds: dimension {i} has [{low}, {high}]; give finite bounds with low < high"
                    );
                }
            }
        }
        if config.auxiliary_solver.solver == Solver::Exact {
            bail!("Python environments have no model: auxiliary_solver.solver must be \"q-learning\"");
        }
        if config.rtp.value_range != ValueRange::Observed {
            bail!("Python environments have no reward table: rtp.value_range must be \"observed\"");
        }
        if let Some(r) = &config.readmit
            && r.initial_q.is_none()
        {
            bail!(
                "readmit.initial_q: a Python environment has no reward model to start excluded actions from; give \
                 readmit.initial_q, below learner.initial_q"
            );
        }
        // As given (`weak`) or as stored (`maps/weak.txt`).
        for name in std::iter::once(&config.primary).chain(&config.auxiliary) {
            check_task_name(&stem(name))?;
        }
        Ok(())
    }
}

impl MountainCarConfig {
    /// The options of the car with engine `power`.
    pub fn car(&self, power: f64) -> MountainCarOptions {
        MountainCarOptions {
            power,
            goal: self.goal,
            levels: self.levels,
            throttle_cost: self.throttle_cost,
            gamma: self.gamma,
        }
    }

    fn check(&self, config: &Config) -> Result<()> {
        check_counts(&[
            ("mountain_car.own_episodes", self.own_episodes, MAX_EPISODES),
            ("mountain_car.starts", self.starts, 10_000),
            ("mountain_car.rollouts", self.rollouts, 10_000),
            ("mountain_car.horizon", self.horizon, MAX_STEPS),
            ("mountain_car.relevance_lattice", self.relevance_lattice, 1_000),
            ("mountain_car.region_cells", self.region_cells, 1_000),
        ])?;
        if config.auxiliary_solver.solver == Solver::Exact {
            bail!("mountain car has no model: auxiliary_solver.solver must be \"q-learning\"");
        }
        for name in std::iter::once(&config.primary).chain(&config.auxiliary) {
            let name = stem(name);
            check_task_name(&name)?;
            let power = *self.power.get(&name).ok_or_else(|| {
                ConfigError::new(format!("mountain_car.power.{name}: the task {name} has no power"))
            })?;
            self.car(power).check().map_err(|e| {
                let key = if e.name == "power" {
                    format!("power.{name}")
                } else {
                    e.name.to_string()
                };
                ConfigError::new(format!("mountain_car.{key}: {}", e.message))
            })?;
        }
        Ok(())
    }
}

/// Checks counts `(key, value, limit)`: each at least 1 and within its
/// limit.
fn check_counts(counts: &[(&str, usize, usize)]) -> Result<()> {
    for &(key, value, limit) in counts {
        check_count(key, value, limit)?;
        if value == 0 {
            bail!("{key} must be at least 1");
        }
    }
    Ok(())
}

/// Checks a task's name (a curve's and a file's name): letters, digits,
/// `_` and `-`, at most 64 of them, not starting with `-`.
pub fn check_task_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('-')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !ok {
        bail!(
            "task name {name:?}: a Python environment's name must be 1 to 64 letters, digits, `_` or `-` \
             (it names curves and files)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEFAULT: &str = include_str!("../../experiments/figure8.toml");
    const CONTINUOUS_STATES: &str = include_str!("../../experiments/figure8-continuous.toml");
    const CONTINUOUS_ACTIONS: &str = include_str!("../../experiments/figure8-continuous-actions.toml");
    const GYMNASIUM: &str = include_str!("../../experiments/figure8-gymnasium.toml");
    const MOUNTAIN_CAR: &str = include_str!("../../experiments/figure8-mountain-car.toml");

    fn set(key: &str, value: &str) -> Vec<(String, String)> {
        vec![(key.to_string(), value.to_string())]
    }

    /// The message of `text` with `key = value`, which must be refused.
    fn refused(text: &str, key: &str, value: &str) -> String {
        match Config::parse(text, &set(key, value), "test.toml") {
            Ok(_) => panic!("{key}={value} was accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn every_shipped_config_parses_checks_and_reads_back_from_its_toml() {
        for text in [
            DEFAULT,
            CONTINUOUS_STATES,
            CONTINUOUS_ACTIONS,
            GYMNASIUM,
            MOUNTAIN_CAR,
        ] {
            let c = Config::parse(text, &[], "shipped").unwrap();
            assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
        }
    }

    #[test]
    fn seeds_take_the_whole_u64_range_and_read_back() {
        for (text, key) in [(DEFAULT, "seed"), (GYMNASIUM, "gymnasium.eval_seed")] {
            // eval_seed + k must stay below 2^64 for its scoring episodes.
            let top = if key == "seed" { u64::MAX } else { u64::MAX - 100 };
            for (given, wanted) in [
                ("0".to_string(), 0),
                ("9223372036854775807".to_string(), i64::MAX as u64),
                ("9223372036854775808".to_string(), 1 << 63),
                (top.to_string(), top),
                (format!("\"{top}\""), top),
            ] {
                let c = Config::parse(text, &set(key, &given), "test.toml").unwrap();
                let seed = if key == "seed" {
                    c.seed
                } else {
                    c.gymnasium.as_ref().unwrap().eval_seed
                };
                assert_eq!(seed, wanted, "{key}={given}");
                assert_eq!(
                    Config::parse(&c.to_toml(), &[], "stored").unwrap(),
                    c,
                    "{key}={given}"
                );
            }
            for bad in [
                "-1",
                "1.5",
                "\"12a\"",
                "\"\"",
                "\"+1\"",
                "18446744073709551616",
                "true",
            ] {
                let e = refused(text, key, bad);
                assert!(e.contains(&format!("{key}: invalid")), "{key}={bad}: {e}");
                assert!(e.contains("expected a seed"), "{key}={bad}: {e}");
            }
        }
        // A seed that fits an integer is stored as one, as before.
        let c = Config::parse(DEFAULT, &set("seed", "7"), "test.toml").unwrap();
        assert!(c.to_toml().starts_with("seed = 7\n"), "{}", c.to_toml());
    }

    #[test]
    fn the_domain_section_says_what_the_auxiliary_sets_read() {
        let section_of = |text: &str| {
            let c = Config::parse(text, &[], "shipped").unwrap();
            let s = c.domain_section();
            (s.learns_own_set(), s.sets_read_primary_learner())
        };
        assert_eq!(section_of(DEFAULT), (false, false));
        assert_eq!(section_of(CONTINUOUS_STATES), (true, false));
        assert_eq!(section_of(CONTINUOUS_ACTIONS), (false, true));
        assert_eq!(section_of(GYMNASIUM), (true, false));
        assert_eq!(section_of(MOUNTAIN_CAR), (true, false));
    }

    #[test]
    fn each_domains_rules_name_their_key() {
        for (text, key, value, expected) in [
            (
                CONTINUOUS_STATES,
                "continuous.rollouts",
                "0",
                "continuous: own_episodes, points_per_cell, rollouts and horizon must be at least 1",
            ),
            (
                CONTINUOUS_STATES,
                "auxiliary_solver.solver",
                "\"exact\"",
                "the continuous experiment has no model",
            ),
            (
                CONTINUOUS_ACTIONS,
                "continuous_actions.width",
                "-0.1",
                "continuous_actions.width must be a non-negative number, found -0.1",
            ),
            (
                CONTINUOUS_ACTIONS,
                "learner.tile_width",
                "0",
                "continuous actions need tile coding over p",
            ),
            (
                GYMNASIUM,
                "gymnasium.gamma",
                "1.0",
                "gymnasium.gamma must be in [0, 1)",
            ),
            (
                GYMNASIUM,
                "gymnasium.own_episodes",
                "0",
                "gymnasium.own_episodes must be at least 1",
            ),
            (
                GYMNASIUM,
                "gymnasium.bounds",
                "[[1.0, 0.0]]",
                "gymnasium.bounds: dimension 0 has [1, 0]",
            ),
            (
                GYMNASIUM,
                "rtp.value_range",
                "\"model\"",
                "rtp.value_range must be \"observed\"",
            ),
            (GYMNASIUM, "readmit", "true", "readmit.initial_q"),
            (GYMNASIUM, "primary", "\"a b\"", "task name \"a b\""),
            (
                MOUNTAIN_CAR,
                "mountain_car.power.weak",
                "0",
                "mountain_car.power.weak: must be in (0, 0.01]",
            ),
            (
                MOUNTAIN_CAR,
                "mountain_car.levels",
                "1",
                "mountain_car.levels: must be 2 to 10001",
            ),
            (
                MOUNTAIN_CAR,
                "mountain_car.starts",
                "0",
                "mountain_car.starts must be at least 1",
            ),
            (
                MOUNTAIN_CAR,
                "primary",
                "\"fast\"",
                "mountain_car.power.fast: the task fast has no power",
            ),
            (
                MOUNTAIN_CAR,
                "auxiliary_solver.solver",
                "\"exact\"",
                "mountain car has no model",
            ),
        ] {
            let message = refused(text, key, value);
            assert!(message.starts_with("test.toml: "), "{key}={value}: {message}");
            assert!(message.contains(expected), "{key}={value}: {message}");
            assert!(!message.contains('\n'), "{key}={value}: {message}");
        }
        let clipped = Config::parse(GYMNASIUM, &set("gymnasium.bounds", "[[-1.0, 1.0]]"), "g").unwrap();
        assert_eq!(
            clipped.gymnasium.as_ref().unwrap().bounds,
            Some(vec![[-1.0, 1.0]])
        );
    }

    #[test]
    fn a_config_has_at_most_one_domain_section() {
        for (text, extra) in [
            (GYMNASIUM, "[continuous_actions]\nwidth = 0.1\n"),
            (
                CONTINUOUS_ACTIONS,
                "[continuous]\nnoise = 0.05\nown_episodes = 10\npoints_per_cell = 1\nrollouts = 2\nhorizon = 10\nregions_per_cell = 1\n",
            ),
        ] {
            let both = format!("{text}\n{extra}");
            let message = Config::parse(&both, &[], "both").unwrap_err().to_string();
            assert!(message.contains("at most one of"), "{message}");
        }
    }

    #[test]
    fn learner_errors_name_their_section() {
        for (key, value, expected) in [
            ("learner.alpha", "1.5", "learner.alpha"),
            (
                "auxiliary_solver.learner.epsilon",
                "[0.5, 0]",
                "auxiliary_solver.learner.epsilon",
            ),
            ("learner.alpha", "\"fast\"", "learner.alpha"),
            ("learner.tile_width", "-1", "learner.tile_width"),
        ] {
            let message = refused(DEFAULT, key, value);
            assert!(message.contains(expected), "{key}={value}: {message}");
        }
    }

    #[test]
    fn sizes_beyond_the_limits_are_refused_and_named() {
        for (key, value) in [
            ("runs", "1000000000000"),
            ("learner.episodes", "100000000000"),
            ("auxiliary_solver.learner.episodes", "100000000000"),
        ] {
            let message = refused(DEFAULT, key, value);
            assert!(message.contains("limit") && message.contains(key), "{message}");
        }
        let many = [("learner.episodes", "1000000"), ("checkpoint_every", "1")]
            .map(|(k, v)| (k.to_string(), v.to_string()));
        let message = Config::parse(DEFAULT, &many, "default").unwrap_err().to_string();
        assert!(message.contains("checkpoint"), "{message}");
    }

    #[test]
    fn overrides_apply_and_unknown_keys_fail() {
        let c = Config::parse(DEFAULT, &set("rtp.phi", "0.3"), "default").unwrap();
        assert_eq!(c.rtp.phi, 0.3);
        assert_eq!(
            refused(DEFAULT, "rtp.psi", "0.3"),
            "override rtp.psi=0.3: unknown key \"rtp.psi\""
        );
        assert!(refused(DEFAULT, "rtp.phi", "1.5").contains("rtp.phi"));
        assert_eq!(
            refused(DEFAULT, "runs", "0"),
            "test.toml: runs must be at least 1"
        );
        let extra = format!("{DEFAULT}\nbogus = 1\n");
        let message = Config::parse(&extra, &[], "default").unwrap_err().to_string();
        assert!(message.contains("bogus"), "{message}");
    }
}

/// A seed in TOML, whose integers are signed 64-bit: a seed up to
/// `2^63 - 1` is an integer, as it always was, and a larger one (up to
/// `2^64 - 1`, the range every front door takes) is written as a string
/// of its digits, `seed = "18446744073709551615"`, which is also read.
mod seed {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(seed: &u64, s: S) -> Result<S::Ok, S::Error> {
        match i64::try_from(*seed) {
            Ok(small) => s.serialize_i64(small),
            Err(_) => s.serialize_str(&seed.to_string()),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        d.deserialize_any(SeedVisitor)
    }

    struct SeedVisitor;

    impl Visitor<'_> for SeedVisitor {
        type Value = u64;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a seed: an integer from 0 to 2^64 - 1 (above 2^63 - 1 as a string of digits)")
        }

        fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
            Ok(v)
        }

        fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
            u64::try_from(v).map_err(|_| E::invalid_value(de::Unexpected::Signed(v), &self))
        }

        fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
            let digits = !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit());
            match v.parse::<u64>() {
                Ok(seed) if digits => Ok(seed),
                _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
            }
        }
    }
}
