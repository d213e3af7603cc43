//! The shipped configurations of the Figure 8 experiment (the files under
//! `experiments/`, with copies compiled in), where a configuration came
//! from, and what `--quick` sets. The configuration itself, its limits and
//! its checks are the library's [`action_transfer::experiment::config`].

use std::path::{Path, PathBuf};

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

#[cfg(test)]
mod tests {
    use super::*;
    use action_transfer::experiment::config::{Config, stem};
    use action_transfer::learn::{QLearning, Schedule};

    use crate::figure8::domain::DomainOf as _;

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
    fn the_continuous_actions_config_parses() {
        let c = Config::parse(CONTINUOUS_ACTIONS_CONFIG, &[], "continuous-actions").unwrap();
        assert_eq!(c.learner, QLearning::paper(30_000));
        assert_eq!(c.continuous_actions.as_ref().unwrap().width, 0.01);
        assert_eq!(Config::parse(&c.to_toml(), &[], "stored").unwrap(), c);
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
    }
}
