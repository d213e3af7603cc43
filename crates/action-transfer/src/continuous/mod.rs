//! Continuous state spaces (SPEC section 7): the paper's extension of action
//! transfer and RTP.
//!
//! * [`env`](mod@env): the [`Environment`] interface in Gymnasium's vocabulary, a
//!   [`TimeLimit`] wrapper, and [`FiniteEnv`] (any [`FiniteMdp`] as an
//!   environment);
//! * [`world`]: [`ContinuousGridWorld`], the grid world with the agent at a
//!   real point `(x, y)` of the same [`Map`], the same actions, outcome
//!   probabilities and rewards, and absorbing values folded into the reward
//!   of the capturing step so values match the discrete task's;
//! * [`tiling`]: `tiles3` tile coding over `(x, y)` crossed with the
//!   discrete learner's coding over `p` ([`TiledQ`]);
//! * [`learner`]: Q-learning with relevance-weighted epsilon-greedy over an
//!   [`ActionSet`] ([`ContinuousLearner`]);
//! * [`regions`] and [`rtp`]: RTP's `F` as fixed-value regions, the
//!   perturbed tables learned in the same run, regular and RTP transfer
//!   ([`learn_auxiliary`]) and the primary's own set ([`own_action_set`]);
//! * [`evaluate`] and [`curve`]: Monte Carlo evaluation from a lattice with
//!   common random numbers, and learning curves ([`learning_curve`]).
//!
//! ```
//! use action_transfer::continuous::{ContinuousGridWorld, ContinuousOptions, Environment};
//! use action_transfer::gridworld::Map;
//! use rand::SeedableRng;
//!
//! let map = Map::parse(".G\n", false).unwrap();
//! let mut world = ContinuousGridWorld::new(&map, ContinuousOptions { noise: 0.0, ..Default::default() }).unwrap();
//! let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
//! world.reset_to([0.5, 0.5]);
//! let east = world.actions().find("E0.90").unwrap();
//! // (E, 0.9) never stays; N and S are blocked by the edge, so it reaches the goal.
//! let mut step = world.step(east, &mut rng);
//! while !step.terminated {
//!     step = world.step(east, &mut rng);
//! }
//! assert!((step.reward - (-0.81 + 0.95 * 10.0)).abs() < 1e-12);
//! ```
//!
//! [`FiniteMdp`]: crate::mdp::FiniteMdp
//! [`Map`]: crate::gridworld::Map
//! [`ActionSet`]: crate::transfer::ActionSet
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", Proc. AAAI-05, "Extensions to Continuous Domains".

pub mod curve;
pub mod env;
pub mod evaluate;
pub mod learner;
pub mod regions;
pub mod rtp;
pub mod tiling;
pub mod world;

pub use curve::{evaluate_greedy, learning_curve};
pub use env::{BoxSpace, Environment, FiniteEnv, Step, TimeLimit};
pub use evaluate::{Discretization, Evaluation, MonteCarlo, ValueEstimate, monte_carlo_value};
pub use learner::{ContinuousLearner, ContinuousLearning, Experience, TransitionHook};
pub use regions::{FixedRegion, FixedRegions, RegionDraw};
pub use rtp::{
    ContinuousAuxiliary, PerturbedQ, PerturbedTables, RegionRtp, greedy_set, learn_auxiliary, own_action_set,
};
pub use tiling::{Greedy, MAX_TILINGS, StateTiles, StateTiling, TiledQ};
pub use world::{ContinuousError, ContinuousGridWorld, ContinuousOptions, Transition};
