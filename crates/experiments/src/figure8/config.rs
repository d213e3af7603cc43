//! The Figure 8 experiment's configuration: a TOML file whose every key can
//! be overridden from the command line.

use std::path::{Path, PathBuf};

use action_transfer::continuous_states::ContinuousOptions;
use action_transfer::learn::{BestSoFar, QLearning};
use action_transfer::transfer::{Readmission, Rtp};
use anyhow::{Result, anyhow, bail};

use action_transfer::experiment::sha256_hex;

use crate::overrides;
use serde::{Deserialize, Serialize};

use action_transfer::transfer::Solver;

/// Everything that determines the experiment's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Master seed: every run's random stream derives from it.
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
    /// `readmit = { share = S, margin = M, initial_q = Q }`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "action_transfer::transfer::readmit_key"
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

impl GymnasiumConfig {
    /// The keys that may be absent (and so may be set by an override that
    /// finds no key to replace).
    pub const OPTIONAL_KEYS: &'static [&'static str] = &["bounds"];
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

/// The default configuration, shipped as `experiments/figure8.toml` (this
/// copy is used when that file cannot be found).
pub const DEFAULT_CONFIG: &str = include_str!("../../experiments/figure8.toml");

/// The continuous-state configuration, shipped as
/// `experiments/figure8-continuous.toml`.
pub const CONTINUOUS_CONFIG: &str = include_str!("../../experiments/figure8-continuous.toml");

/// The continuous-action configuration, shipped as
/// `experiments/figure8-continuous-actions.toml`.
pub const CONTINUOUS_ACTIONS_CONFIG: &str = include_str!("../../experiments/figure8-continuous-actions.toml");

/// The shipped maps, for the built-in configurations: `(file name, text)`.
pub const BUILTIN_MAPS: &[(&str, &str)] = &[
    ("primary.txt", include_str!("../../maps/primary.txt")),
    ("aux_a.txt", include_str!("../../maps/aux_a.txt")),
    ("aux_b.txt", include_str!("../../maps/aux_b.txt")),
    ("aux_c.txt", include_str!("../../maps/aux_c.txt")),
    ("aux_d.txt", include_str!("../../maps/aux_d.txt")),
];

/// Where the configuration came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConfigSource {
    /// A file: `--config FILE`, or the shipped file found in the repository.
    File(PathBuf),
    /// The copy compiled into the binary (named as the shipped file), with
    /// the shipped maps also compiled in.
    Builtin(&'static str),
}

impl ConfigSource {
    /// How errors name it: the file, or `NAME (built in)`.
    pub fn name(&self) -> String {
        match self {
            Self::File(path) => path.display().to_string(),
            Self::Builtin(name) => format!("{name} (built in)"),
        }
    }

    /// How the run describes it.
    pub fn describe(&self) -> String {
        match self {
            Self::File(path) => format!("config {}", path.display()),
            Self::Builtin(name) => format!(
                "the built-in copy of {name} (no {name} found above the current directory or the atx binary)"
            ),
        }
    }
}

/// The shipped `relative` file (e.g. `experiments/figure8.toml`) of the
/// repository that holds the current directory, or else the one that holds
/// the `atx` binary (`target/release/atx`), if any.
pub fn find_shipped(relative: &str) -> Option<PathBuf> {
    let starts = [
        std::env::current_dir().ok(),
        std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf)),
    ];
    starts.into_iter().flatten().find_map(|start| {
        start
            .ancestors()
            .map(|dir| dir.join(relative))
            .find(|candidate| candidate.is_file())
    })
}

/// `--quick`: a first look in seconds.
pub const QUICK: &[(&str, &str)] = &[
    ("runs", "10"),
    ("learner.episodes", "5000"),
    ("auxiliary_solver.learner.episodes", "50000"),
];

/// `--quick` on Python environments adds this (their episodes are longer
/// and slower than the grid world's).
pub const QUICK_GYMNASIUM: &[(&str, &str)] = &[
    ("runs", "3"),
    ("learner.episodes", "20"),
    ("checkpoint_every", "10"),
    ("auxiliary_solver.learner.episodes", "50"),
    ("gymnasium.own_episodes", "50"),
    ("gymnasium.eval_episodes", "2"),
];

/// The configuration of the experiment on Python environments, shipped as
/// `experiments/figure8-gymnasium.toml`.
pub const GYMNASIUM_CONFIG: &str = include_str!("../../experiments/figure8-gymnasium.toml");

/// `--quick --mountain-car` adds this.
pub const QUICK_MOUNTAIN_CAR: &[(&str, &str)] = &[
    ("runs", "5"),
    ("learner.episodes", "100"),
    ("checkpoint_every", "20"),
    ("auxiliary_solver.learner.episodes", "2000"),
    ("mountain_car.own_episodes", "2000"),
];

/// The mountain-car configuration, shipped as
/// `experiments/figure8-mountain-car.toml`.
pub const MOUNTAIN_CAR_CONFIG: &str = include_str!("../../experiments/figure8-mountain-car.toml");

/// `--quick --continuous` adds this.
pub const QUICK_CONTINUOUS: &[(&str, &str)] = &[("continuous.own_episodes", "50000"), ("runs", "5")];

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
        let mut table: toml::Table = text.parse().map_err(|e| anyhow!("{source}: {e}"))?;
        overrides::apply(&mut table, overrides)?;
        let config: Config = overrides::deserialize(table, source)?;
        config.checked().map_err(|e| anyhow!("{source}: {e}"))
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
        use crate::limits::{MAX_RUNS, check_count, check_curve_size};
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
        super::domain::check(self)?;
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
        if !self.domain().sets_read_primary_learner() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use action_transfer::learn::Schedule;

    #[test]
    fn the_shipped_config_is_the_papers() {
        let c = Config::parse(DEFAULT_CONFIG, &[], "default").unwrap();
        assert_eq!((c.runs, c.rtp.phi, c.rtp.trials), (100, 0.1, 10));
        // The paper's learner, and the shipped auxiliary schedule (alpha
        // annealed further than `atx transfer`'s default, constant epsilon).
        assert_eq!(c.learner, QLearning::paper(30_000));
        assert_eq!(
            c.auxiliary_solver.learner,
            QLearning {
                state_tiling: Default::default(),
                alpha: Schedule::Annealed {
                    start: 0.5,
                    end: 0.00005
                },
                epsilon: Schedule::Constant(0.7),
                ..QLearning::annealed(1_000_000)
            }
        );
        assert_eq!(c.auxiliary.len(), 4);
        assert!(!c.quick);
        let plan = action_transfer::experiment::Plan {
            aux_names: c.auxiliary.iter().map(|p| stem(p)).collect(),
            random_subset: c.random_subset,
            readmit: c.readmit.is_some(),
            runs: c.runs,
        };
        assert_eq!(plan.curves().len(), 10);
    }

    #[test]
    fn the_continuous_config_spells_the_librarys_learners() {
        let c = Config::parse(CONTINUOUS_CONFIG, &[], "continuous").unwrap();
        assert_eq!(c.learner, QLearning::paper(30_000));
        assert_eq!(c.auxiliary_learner(), QLearning::annealed(200_000));
        let k = c.continuous_states.as_ref().unwrap();
        assert_eq!(c.own_learner(k.own_episodes), QLearning::annealed(200_000));
        // The stored text reads back to the same config.
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
    }

    #[test]
    fn the_continuous_actions_config_parses_and_checks_its_width() {
        let c = Config::parse(CONTINUOUS_ACTIONS_CONFIG, &[], "continuous-actions").unwrap();
        assert_eq!(c.learner, QLearning::paper(30_000));
        assert_eq!(c.continuous_actions.as_ref().unwrap().width, 0.01);
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let err = Config::parse(
            CONTINUOUS_ACTIONS_CONFIG,
            &o("continuous_actions.width", "-0.1"),
            "ca",
        )
        .unwrap_err();
        assert!(format!("{err:#}").contains("continuous_actions.width"), "{err:#}");
        let err = Config::parse(CONTINUOUS_ACTIONS_CONFIG, &o("learner.tile_width", "0"), "ca").unwrap_err();
        assert!(format!("{err:#}").contains("tile coding"), "{err:#}");
        let both = format!(
            "{CONTINUOUS_ACTIONS_CONFIG}\n[continuous]\nnoise = 0.05\nown_episodes = 10\npoints_per_cell = 1\nrollouts = 2\nhorizon = 10\nregions_per_cell = 1\n"
        );
        assert!(Config::parse(&both, &[], "both").is_err());
    }

    #[test]
    fn the_gymnasium_config_is_the_python_learners_and_runs_only_from_python() {
        let c = Config::parse(GYMNASIUM_CONFIG, &[], "gymnasium").unwrap();
        assert_eq!(c.domain().section(), Some("gymnasium"));
        assert!(c.domain().given_tasks() && !c.domain().judges_paper_claims());
        // action_transfer.transfer's annealed learner, for its episodes.
        assert_eq!(
            c.auxiliary_learner(),
            QLearning {
                steps_per_episode: 1000,
                initial_q: 0.0,
                ..QLearning::annealed(2000)
            }
        );
        let g = c.gymnasium.as_ref().unwrap();
        assert_eq!(c.own_learner(g.own_episodes).episodes, g.own_episodes);
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
        // The command line has no environments to run it with, and says so
        // before it reads anything.
        let start = crate::figure8::Start {
            config: Some(std::path::PathBuf::from("experiments/figure8-gymnasium.toml")),
            output: Some(std::env::temp_dir().join("atx-gymnasium-never-created")),
            ..Default::default()
        };
        let err = crate::figure8::start(&start, None).err().expect("refused");
        assert!(format!("{err:#}").contains("action_transfer.figure8("), "{err:#}");
        assert!(!start.output.unwrap().exists());
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        for (key, value, expected) in [
            ("gymnasium.gamma", "1.0", "gymnasium.gamma must be in [0, 1)"),
            (
                "gymnasium.own_episodes",
                "0",
                "gymnasium.own_episodes must be at least 1",
            ),
            (
                "gymnasium.bounds",
                "[[1.0, 0.0]]",
                "gymnasium.bounds: dimension 0 has [1, 0]",
            ),
            (
                "rtp.value_range",
                "\"model\"",
                "rtp.value_range must be \"observed\"",
            ),
            ("readmit", "true", "readmit.initial_q"),
            ("primary", "\"a b\"", "task name \"a b\""),
        ] {
            let err = Config::parse(GYMNASIUM_CONFIG, &o(key, value), "g").unwrap_err();
            assert!(format!("{err:#}").contains(expected), "{key}={value}: {err:#}");
        }
        let both = format!("{GYMNASIUM_CONFIG}\n[continuous_actions]\nwidth = 0.1\n");
        let err = Config::parse(&both, &[], "both").unwrap_err();
        assert!(format!("{err:#}").contains("at most one of"), "{err:#}");
        let clipped = Config::parse(GYMNASIUM_CONFIG, &o("gymnasium.bounds", "[[-1.0, 1.0]]"), "g").unwrap();
        assert_eq!(
            clipped.gymnasium.as_ref().unwrap().bounds,
            Some(vec![[-1.0, 1.0]])
        );
    }

    #[test]
    fn the_mountain_car_config_names_a_power_for_every_car() {
        let c = Config::parse(MOUNTAIN_CAR_CONFIG, &[], "mountain car").unwrap();
        assert_eq!(c.domain().section(), Some("mountain_car"));
        let m = c.mountain_car.as_ref().unwrap();
        assert_eq!((m.power["book"], m.levels), (0.001, 41));
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
        let texts = c.domain().task_texts(&c).unwrap();
        assert_eq!(texts.len(), 3);
        assert!(texts[1].contains("power = 0.0015"), "{}", texts[1]);
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        for (key, value, expected) in [
            (
                "mountain_car.power.weak",
                "0",
                "mountain_car.power.weak: must be in (0, 0.01]",
            ),
            (
                "mountain_car.levels",
                "1",
                "mountain_car.levels: must be 2 to 10001",
            ),
            (
                "mountain_car.starts",
                "0",
                "mountain_car.starts must be at least 1",
            ),
            (
                "primary",
                "\"fast\"",
                "mountain_car.power.fast: the task fast has no power",
            ),
            (
                "auxiliary_solver.solver",
                "\"exact\"",
                "mountain car has no model",
            ),
        ] {
            let err = Config::parse(MOUNTAIN_CAR_CONFIG, &o(key, value), "mc").unwrap_err();
            assert!(format!("{err:#}").contains(expected), "{key}={value}: {err:#}");
        }
    }

    #[test]
    fn learner_errors_name_their_section() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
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
            let err = Config::parse(DEFAULT_CONFIG, &o(key, value), "default").unwrap_err();
            assert!(format!("{err:#}").contains(expected), "{key}={value}: {err:#}");
        }
    }

    #[test]
    fn sizes_beyond_the_limits_are_refused_and_named() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        for (key, value) in [
            ("runs", "1000000000000"),
            ("learner.episodes", "100000000000"),
            ("auxiliary_solver.learner.episodes", "100000000000"),
        ] {
            let err = Config::parse(DEFAULT_CONFIG, &o(key, value), "default").unwrap_err();
            assert!(format!("{err:#}").contains("limit"), "{err:#}");
            assert!(format!("{err:#}").contains(key), "{err:#}");
        }
        let many = [("learner.episodes", "1000000"), ("checkpoint_every", "1")]
            .map(|(k, v)| (k.to_string(), v.to_string()));
        let err = Config::parse(DEFAULT_CONFIG, &many, "default").unwrap_err();
        assert!(format!("{err:#}").contains("checkpoint"), "{err:#}");
    }

    #[test]
    fn overrides_apply_and_unknown_keys_fail() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let c = Config::parse(DEFAULT_CONFIG, &o("rtp.phi", "0.3"), "default").unwrap();
        assert_eq!(c.rtp.phi, 0.3);
        assert!(Config::parse(DEFAULT_CONFIG, &o("rtp.psi", "0.3"), "default").is_err());
        assert!(Config::parse(DEFAULT_CONFIG, &o("rtp.phi", "1.5"), "default").is_err());
        assert!(Config::parse(DEFAULT_CONFIG, &o("runs", "0"), "default").is_err());
        let extra = format!("{DEFAULT_CONFIG}\nbogus = 1\n");
        assert!(Config::parse(&extra, &[], "default").is_err());
    }
}
