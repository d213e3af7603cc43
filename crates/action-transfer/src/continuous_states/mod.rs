//! The continuous-state grid world (docs/method.md, "Continuous states"):
//! the paper's extension of action transfer and RTP.
//!
//! This module holds only what is specific to the domain; learning,
//! transfer and evaluation are the library's generic ones:
//! * `world`: [`ContinuousGridWorld`], the grid world with the agent at a
//!   real point `(x, y)` of the same [`Map`], the same actions, outcome
//!   probabilities and rewards, and absorbing values folded into the reward
//!   of the capturing step so values match the discrete task's;
//! * `regions`: RTP's `F` as fixed-value squares of empty space;
//! * `discretization`: the lattice over which relevance is counted and
//!   policies are evaluated;
//! * [`ContinuousTask`]: the world as a [`Task`] — tile coding over `(x, y)`
//!   crossed with the coding over `p` ([`TiledQ`]), Monte Carlo evaluation
//!   from the lattice — and as a [`Perturbable`] task for RTP.
//!
//! ```
//! use action_transfer::continuous_states::{ContinuousGridWorld, ContinuousOptions};
//! use action_transfer::env::Environment;
//! use action_transfer::gridworld::Map;
//!
//! let map = Map::parse(".G\n", false).unwrap();
//! let mut world = ContinuousGridWorld::new(&map, ContinuousOptions { noise: 0.0, ..Default::default() }).unwrap();
//! let mut rng = action_transfer::rng::stream(1, "doc", 0);
//! world.reset_to(&[0.5, 0.5]).unwrap();
//! let east = world.action_space().find("E0.90").unwrap();
//! // (E, 0.9) never stays; N and S are blocked by the edge, so it reaches the goal.
//! let mut step = world.step(east, &mut rng);
//! while !step.terminated {
//!     step = world.step(east, &mut rng);
//! }
//! assert!((step.reward - (-0.81 + 0.95 * 10.0)).abs() < 1e-12);
//! ```
//!
//! [`Map`]: crate::gridworld::Map
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", Proc. AAAI-05, "Extensions to Continuous Domains".

mod discretization;
mod regions;
mod world;

use serde::{Deserialize, Serialize};

pub use discretization::Discretization;
pub use regions::{FixedRegion, FixedRegions, RegionDraw};
pub use world::{ContinuousError, ContinuousGridWorld, ContinuousOptions, Transition};

use crate::action_set::ActionSet;
use crate::env::Environment;
use crate::error::{ParamError, RunError};
use crate::learn::{Evaluation, MonteCarloEvaluator, QLearning, Task, TiledQ};
use crate::mdp::ActionSpace;
use crate::rng::Stream;
use crate::transfer::{AuxiliaryRtp, ExactSolutions, Perturbable, Rtp, ValueRange, learned_own_set};

/// RTP in a continuous state space: the discrete parameters (phi, k) and
/// how the fixed regions are drawn. [`RegionRtp::paper`]: phi = 0.1,
/// k = 10, cell-sized regions, exact area, no clipping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionRtp {
    /// `phi` (here the area fraction) and `k`; `value_range` must be
    /// [`ValueRange::Model`]: `[v_min, v_max]` is the domain's.
    pub rtp: Rtp,
    /// Region squares per cell side (1 = cells, 2 = half-cells).
    pub regions_per_cell: usize,
    /// How regions are drawn.
    pub draw: RegionDraw,
    /// Clip the perturbed tables' targets to `[v_min, v_max]`. Off by
    /// default: with the default auxiliary solver ([`QLearning::annealed`]:
    /// one state tiling, an averager) the values provably stay in range, and
    /// with overlapping tilings clipping alone did not keep them there (see
    /// its docs).
    pub clip_targets: bool,
}

impl RegionRtp {
    /// The paper's settings with cell-sized regions.
    pub fn paper() -> Self {
        Self {
            rtp: Rtp::paper(),
            regions_per_cell: 1,
            draw: RegionDraw::Exact,
            clip_targets: false,
        }
    }

    /// Validates every parameter.
    pub fn check(&self) -> Result<(), ParamError> {
        self.rtp.check()?;
        if self.rtp.value_range != ValueRange::Model {
            return Err(ParamError::new(
                "value_range",
                "the continuous form uses the domain's [v_min, v_max] (folded rewards would distort observed ones)",
            ));
        }
        if self.regions_per_cell == 0 {
            return Err(ParamError::new("regions_per_cell", "must be at least 1"));
        }
        Ok(())
    }

    /// The part of these settings the generic auxiliary run uses.
    pub fn auxiliary(&self) -> AuxiliaryRtp {
        AuxiliaryRtp {
            rtp: self.rtp,
            clip_targets: self.clip_targets,
        }
    }
}

/// A continuous grid world as a [`Task`]: learned with [`TiledQ`] (the
/// params' state tiling crossed with their coding over `p`), greedy policies
/// scored by Monte Carlo from `evaluation`'s starts, relevance counted over
/// `discretization`, and RTP's `F` drawn as `regions`.
#[derive(Debug, Clone)]
pub struct ContinuousTask {
    /// The world.
    pub world: ContinuousGridWorld,
    /// Where relevance is counted.
    pub discretization: Discretization,
    /// How greedy policies are scored.
    pub evaluation: Evaluation<[f64; 2]>,
    /// How RTP's regions are drawn (`regions.rtp` is not read here).
    pub regions: RegionRtp,
}

impl ContinuousTask {
    /// The task of `world` with relevance and evaluation on the lattice of
    /// `discretization` and the default Monte Carlo options.
    pub fn new(world: ContinuousGridWorld, discretization: Discretization) -> Result<Self, ParamError> {
        let evaluation = Evaluation::lattice(&world, &discretization, Default::default())?;
        Ok(Self {
            world,
            discretization,
            evaluation,
            regions: RegionRtp::paper(),
        })
    }
}

impl Task for ContinuousTask {
    type Observation = [f64; 2];
    type Env = ContinuousGridWorld;
    type Q = TiledQ<[f64; 2]>;
    type Evaluator<'a> = MonteCarloEvaluator<ContinuousGridWorld>;

    fn env(&self) -> ContinuousGridWorld {
        self.world.clone()
    }

    fn action_space(&self) -> &ActionSpace {
        self.world.action_space()
    }

    fn discount(&self) -> f64 {
        self.world.discount()
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> TiledQ<[f64; 2]> {
        TiledQ::new(
            self.world.action_space(),
            set.actions(),
            &params.coding,
            &params.state_tiling,
            self.world.bounds(),
            params.initial_q,
        )
    }

    fn evaluator(&self) -> Result<MonteCarloEvaluator<ContinuousGridWorld>, RunError> {
        self.evaluation.check()?;
        Ok(MonteCarloEvaluator {
            env: self.world.clone(),
            evaluation: self.evaluation.clone(),
        })
    }

    fn relevance_points(&self) -> Vec<[f64; 2]> {
        self.discretization.points(&self.world)
    }
}

impl Perturbable for ContinuousTask {
    type Fixed = FixedRegions;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<FixedRegions, ParamError> {
        FixedRegions::draw(
            &self.world,
            self.regions.regions_per_cell,
            phi,
            self.regions.draw,
            range,
            rng,
        )
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        Some(self.world.value_range())
    }

    /// [`RegionRtp::check`]: the domain's value range, at least one region
    /// per cell; and the run's RTP must be the task's.
    fn check_rtp(&self, rtp: &AuxiliaryRtp) -> Result<(), ParamError> {
        let run = RegionRtp {
            rtp: rtp.rtp,
            clip_targets: rtp.clip_targets,
            ..self.regions
        };
        run.check()?;
        if run != self.regions {
            return Err(ParamError::new(
                "rtp",
                "differs from the task's regions.rtp: build the run's RTP with task.regions.auxiliary()",
            ));
        }
        Ok(())
    }

    fn describe_rtp(&self, set: &mut ActionSet) {
        set.provenance
            .insert("form".into(), "continuous q-learning".into());
        set.provenance
            .insert("regions_per_cell".into(), self.regions.regions_per_cell.into());
    }
}

/// **O** for a continuous primary task: its own action set, estimated by
/// regular transfer from a long Q-learning run on the primary itself (there
/// is no exact solver for the continuous task).
pub fn own_action_set(
    task: &ContinuousTask,
    params: &QLearning,
    rng: &mut Stream,
) -> Result<ActionSet, RunError> {
    task.discretization.check()?;
    learned_own_set(task, params, rng)
}

/// No model: O is learned, auxiliary tasks are solved by Q-learning.
impl ExactSolutions for ContinuousTask {}
