//! The Figure 8 experiment's configuration: a TOML file whose every key can
//! be overridden from the command line.

use std::path::{Path, PathBuf};

use action_transfer::continuous::ContinuousOptions;
use action_transfer::learn::{ActionCoding, QLearning, Schedule, StateTiling};
use action_transfer::transfer::{Rtp, ValueRange};
use anyhow::{Context, Result, anyhow, bail};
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
    /// Episodes per primary run.
    pub episodes: usize,
    /// Episodes between exact evaluations of the greedy policy.
    pub checkpoint_every: usize,
    /// Significance level of the pairwise Welch tests.
    pub significance: f64,
    /// Also learn with random subsets of the RTP set's size.
    pub random_subset: bool,
    /// The primary map (relative to the config file).
    pub primary: String,
    /// The auxiliary maps (relative to the config file).
    pub auxiliary: Vec<String>,
    /// The primary-task learner.
    pub learner: LearnerConfig,
    /// How the auxiliary tasks are solved.
    pub auxiliary_solver: AuxiliaryConfig,
    /// RTP's parameters.
    pub rtp: Rtp,
    /// Present for the continuous-state version of the experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuous: Option<ContinuousConfig>,
    /// Set by `--quick`: the report says that the run is a smoke test of the
    /// pipeline, not a reproduction.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub quick: bool,
}

/// The continuous-state grid world and its learners (docs/method.md, section 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinuousConfig {
    /// Half-width of the uniform noise on a move's length, in cells.
    pub noise: f64,
    /// Tilings over (x, y) of the primary learner.
    pub state_tilings: usize,
    /// Their tile width, in cells.
    pub state_tile_width: f64,
    /// Episodes of the long run on the primary that estimates O.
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
/// Primary-task Q-learning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    /// Exploration rate.
    pub epsilon: f64,
    /// Step size.
    pub alpha: f64,
    /// Optimistic initial Q.
    pub initial_q: f64,
    /// Steps per episode.
    pub steps_per_episode: usize,
    /// Tilings over p (with `tile_width = 0`: tabular).
    pub tilings: usize,
    /// Tile width in units of p.
    pub tile_width: f64,
}

/// Auxiliary-task solver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuxiliaryConfig {
    /// `q-learning` (the paper's) or `exact`.
    pub solver: Solver,
    /// Q-learning episodes.
    pub episodes: usize,
    /// Step size at the first and last episode (geometric in between).
    pub alpha: [f64; 2],
    /// Exploration rate at the first and last episode.
    pub epsilon: [f64; 2],
}

/// The default configuration, shipped as `experiments/figure8.toml` (this
/// copy is used when that file cannot be found).
pub const DEFAULT_CONFIG: &str = include_str!("../../../../experiments/figure8.toml");

/// The continuous-state configuration, shipped as
/// `experiments/figure8-continuous.toml`.
pub const CONTINUOUS_CONFIG: &str = include_str!("../../../../experiments/figure8-continuous.toml");

/// The shipped maps, for the built-in configurations: `(file name, text)`.
pub const BUILTIN_MAPS: &[(&str, &str)] = &[
    ("primary.txt", include_str!("../../../../maps/primary.txt")),
    ("aux_a.txt", include_str!("../../../../maps/aux_a.txt")),
    ("aux_b.txt", include_str!("../../../../maps/aux_b.txt")),
    ("aux_c.txt", include_str!("../../../../maps/aux_c.txt")),
    ("aux_d.txt", include_str!("../../../../maps/aux_d.txt")),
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
    ("episodes", "5000"),
    ("auxiliary_solver.episodes", "50000"),
];

/// `--quick --continuous` adds this.
pub const QUICK_CONTINUOUS: &[(&str, &str)] = &[("continuous.own_episodes", "50000"), ("runs", "5")];

impl Config {
    /// Parses TOML, applies `key=value` overrides (dotted keys, TOML
    /// values), and validates. Unknown keys are errors.
    pub fn parse(text: &str, overrides: &[(String, String)], source: &str) -> Result<Self> {
        let mut table: toml::Table = text.parse().map_err(|e| anyhow!("{source}: {e}"))?;
        for (key, value) in overrides {
            set_key(&mut table, key, value).with_context(|| format!("override {key}={value}"))?;
        }
        // The path of the key that does not fit (`rtp.phi: invalid type ...`).
        let config: Config = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(
            |e: serde_path_to_error::Error<toml::de::Error>| {
                let path = e.path().to_string();
                let message = e.into_inner().message().to_string();
                if path == "." || message.contains(&format!("`{path}`")) {
                    anyhow!("{source}: {message}")
                } else {
                    anyhow!("{source}: {path}: {message}")
                }
            },
        )?;
        config.check().map_err(|e| anyhow!("{source}: {e}"))?;
        Ok(config)
    }

    /// The config as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serialises")
    }

    fn check(&self) -> Result<()> {
        use crate::limits::{MAX_EPISODES, MAX_RUNS, MAX_STEPS, check_count, check_curve_size};
        if self.runs == 0 {
            bail!("runs must be at least 1");
        }
        if self.episodes == 0 || self.checkpoint_every == 0 {
            bail!("episodes and checkpoint_every must be at least 1");
        }
        check_count("runs", self.runs, MAX_RUNS)?;
        check_count("episodes", self.episodes, MAX_EPISODES)?;
        check_count(
            "auxiliary_solver.episodes",
            self.auxiliary_solver.episodes,
            MAX_EPISODES,
        )?;
        check_count(
            "learner.steps_per_episode",
            self.learner.steps_per_episode,
            MAX_STEPS,
        )?;
        check_curve_size(self.runs, self.episodes, self.checkpoint_every)?;
        if let Some(c) = &self.continuous {
            check_count("continuous.own_episodes", c.own_episodes, MAX_EPISODES)?;
            check_count("continuous.horizon", c.horizon, MAX_STEPS)?;
            check_count("continuous.rollouts", c.rollouts, 10_000)?;
            check_count("continuous.points_per_cell", c.points_per_cell, 100)?;
            check_count("continuous.regions_per_cell", c.regions_per_cell, 100)?;
            check_count("continuous.state_tilings", c.state_tilings, 1_000)?;
        }
        check_count("rtp.trials", self.rtp.trials, 1_000)?;
        check_count("learner.tilings", self.learner.tilings, 1_000)?;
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
        self.primary_learner().check_ref()?;
        self.auxiliary_learner().check_ref()?;
        self.rtp().check()?;
        if self.continuous.is_some() && self.auxiliary_solver.solver == Solver::Exact {
            bail!("the continuous experiment has no model: auxiliary_solver.solver must be \"q-learning\"");
        }
        if let Some(c) = &self.continuous {
            self.continuous_world(c)
                .check()
                .map_err(|e| anyhow!("continuous: {e}"))?;
            if c.own_episodes == 0 || c.points_per_cell == 0 || c.rollouts == 0 || c.horizon == 0 {
                bail!("continuous: own_episodes, points_per_cell, rollouts and horizon must be at least 1");
            }
            if c.regions_per_cell == 0 {
                bail!("continuous: regions_per_cell must be at least 1");
            }
            self.continuous_primary_learner(c).check_ref()?;
        }
        if self.auxiliary_solver.solver == Solver::Exact && self.rtp.value_range == ValueRange::Observed {
            bail!("rtp.value_range = \"observed\" needs auxiliary_solver.solver = \"q-learning\"");
        }
        Ok(())
    }

    /// The primary learner.
    pub fn primary_learner(&self) -> QLearning {
        let l = &self.learner;
        QLearning {
            episodes: self.episodes,
            steps_per_episode: l.steps_per_episode,
            alpha: Schedule::Constant(l.alpha),
            epsilon: Schedule::Constant(l.epsilon),
            initial_q: l.initial_q,
            coding: ActionCoding::from_tiles(l.tilings, l.tile_width),
            state_tiling: StateTiling::default(),
        }
    }

    /// The auxiliary learner (tabular; see `QLearning::annealed`).
    pub fn auxiliary_learner(&self) -> QLearning {
        let a = &self.auxiliary_solver;
        QLearning {
            alpha: Schedule::Annealed {
                start: a.alpha[0],
                end: a.alpha[1],
            },
            epsilon: Schedule::Annealed {
                start: a.epsilon[0],
                end: a.epsilon[1],
            },
            steps_per_episode: self.learner.steps_per_episode,
            initial_q: self.learner.initial_q,
            ..QLearning::annealed(a.episodes)
        }
    }

    /// The continuous world's options.
    pub fn continuous_world(&self, c: &ContinuousConfig) -> ContinuousOptions {
        ContinuousOptions {
            noise: c.noise,
            ..ContinuousOptions::default()
        }
    }

    /// The continuous primary learner: the discrete learner crossed with
    /// tile coding over (x, y).
    pub fn continuous_primary_learner(&self, c: &ContinuousConfig) -> QLearning {
        QLearning {
            state_tiling: StateTiling {
                tilings: c.state_tilings,
                tile_width: c.state_tile_width,
            },
            ..self.primary_learner()
        }
    }

    /// The continuous auxiliary learner: one tiling of whole cells, tabular
    /// over p (see `QLearning::annealed`), annealed as configured.
    pub fn continuous_auxiliary_learner(&self, episodes: usize) -> QLearning {
        QLearning {
            episodes,
            ..self.auxiliary_learner()
        }
    }

    /// RTP's parameters.
    pub fn rtp(&self) -> Rtp {
        self.rtp
    }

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

/// Sets `a.b.c = value` in a TOML table; the key must already exist (so a
/// typo is an error, not a silently ignored setting).
fn set_key(table: &mut toml::Table, key: &str, value: &str) -> Result<()> {
    let parsed: toml::Value = match format!("x = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("x").expect("the key just parsed"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let mut parts = key.split('.').peekable();
    let mut current = table;
    while let Some(part) = parts.next() {
        if parts.peek().is_none() {
            if !current.contains_key(part) {
                bail!("unknown key {key:?}");
            }
            current.insert(part.to_string(), parsed);
            return Ok(());
        }
        current = current
            .get_mut(part)
            .and_then(toml::Value::as_table_mut)
            .ok_or_else(|| anyhow!("unknown key {key:?}"))?;
    }
    bail!("empty key")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_is_the_papers() {
        let c = Config::parse(DEFAULT_CONFIG, &[], "default").unwrap();
        assert_eq!((c.runs, c.rtp.phi, c.rtp.trials), (100, 0.1, 10));
        assert_eq!(
            (c.learner.epsilon, c.learner.alpha, c.learner.initial_q),
            (0.1, 0.1, 10.0)
        );
        assert_eq!(c.auxiliary_solver.episodes, 1_000_000);
        assert_eq!(c.auxiliary.len(), 4);
        assert!(!c.quick);
        let plan = action_transfer::experiment::Plan {
            aux_names: c.auxiliary.iter().map(|p| stem(p)).collect(),
            random_subset: c.random_subset,
            runs: c.runs,
        };
        assert_eq!(plan.curves().len(), 10);
    }

    #[test]
    fn sizes_beyond_the_limits_are_refused_and_named() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        for (key, value) in [
            ("runs", "1000000000000"),
            ("episodes", "100000000000"),
            ("auxiliary_solver.episodes", "100000000000"),
        ] {
            let err = Config::parse(DEFAULT_CONFIG, &o(key, value), "default").unwrap_err();
            assert!(format!("{err:#}").contains("limit"), "{err:#}");
            assert!(format!("{err:#}").contains(key), "{err:#}");
        }
        let many =
            [("episodes", "1000000"), ("checkpoint_every", "1")].map(|(k, v)| (k.to_string(), v.to_string()));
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
