//! # action-transfer
//!
//! Reinforcement learning with large action sets by *action transfer*: learn
//! one task, keep only the actions its (near-)optimal policy uses, and learn
//! later tasks with that reduced set — made robust to misleading first tasks
//! by *randomized task perturbation* (RTP).
//!
//! The crate is pure computation: finite MDPs ([`mdp`]) and the related-task
//! formalism ([`domain`]), the paper's grid world ([`gridworld`]), exact
//! solvers ([`solve`]), action sets, the Theorem 1 bound and RTP
//! ([`transfer`]).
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
pub mod domain;
pub mod env;
pub mod error;
pub mod experiment;
pub mod gridworld;
pub mod learn;
pub mod mdp;
pub mod mountain_car;
pub mod problem;
pub mod rng;
pub mod solve;
pub mod stats;
pub mod transfer;
