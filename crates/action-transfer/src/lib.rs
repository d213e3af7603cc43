//! # action-transfer
//!
//! Reinforcement learning with large action sets by *action transfer*: learn
//! one task, keep only the actions its (near-)optimal policy uses, and learn
//! later tasks with that reduced set — made robust to misleading first tasks
//! by *randomized task perturbation* (RTP).
//!
//! The crate is one pipeline for any environment:
//! environments in Gymnasium's vocabulary ([`env`](mod@env)); finite MDPs ([`mdp`]),
//! the related-task formalism ([`domain`]) and exact solvers ([`solve`]);
//! action sets and relevance ([`action_set`]); tasks, value representations,
//! the Q-learner with relevance-weighted exploration and learning curves
//! ([`learn`]); the Theorem 1 bound and RTP, model-based and learned inside
//! the auxiliary run ([`transfer`]); the Figure 8 experiment's plan, runner
//! and comparisons ([`experiment`]); reading input files, only regular ones
//! within a size limit ([`files`]). Three domains ship: the paper's grid
//! world ([`gridworld`]), its continuous-state version ([`continuous`]) and
//! mountain car ([`mountain_car`]), which has no model.
//!
//! Everything is computation in memory except one thing: a Figure 8
//! results directory ([`experiment::ResultsDir`], the store behind `atx
//! figure8`), which reads and writes files when a caller opens one. Nothing
//! else touches the file system, the network or the terminal.
//!
//! ```
//! use action_transfer::gridworld::{GridWorld, Map};
//! use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
//! use action_transfer::action_set::ActionSet;
//!
//! let map = Map::parse("....\n.#.G\n....\n", false).unwrap();
//! let (mdp, _layout) = GridWorld::default().compile(&map).unwrap();
//! let optimal = OptimalSolution::solve(&mdp, Restriction::default(), SolveOptions::default());
//! let set = ActionSet::of_policy(&mdp, &optimal.policy);
//! assert!(set.len() < 164);
//! assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
//! ```
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", Proc. AAAI-05.

#![warn(missing_docs)]

pub mod action_set;
pub mod continuous;
pub mod continuous_actions;
pub mod domain;
pub mod env;
pub mod error;
pub mod experiment;
pub mod files;
pub mod gridworld;
pub mod learn;
pub mod mdp;
pub mod mountain_car;
pub mod problem;
pub mod rng;
pub mod solve;
pub mod stats;
pub mod transfer;
