//! Solving an auxiliary continuous task by Q-learning, with RTP's perturbed
//! tables `Q+_k` learned inside the same run (Figure 6, data-economical
//! form), and regular transfer from the learned `Q`.
//!
//! **How `F` keeps its values.** `Q+_k(x, ·)` *is* the region's fixed value
//! for every `x` in a region of `F_k`, and the tile-coded table elsewhere:
//! the table's output inside `F_k` is overridden, which is "resetting the
//! fixed regions after every update" done exactly (weights of tiles that
//! straddle a region's edge still learn from the points outside `F_k`, so
//! the override is the only way to hold every point of a region without
//! freezing its neighbours). Per transition `(x, a, r, x')`:
//! * if `x` is in `F_k`, `Q+_k` is not updated (Figure 6, line 8);
//! * otherwise the target is `r` if the episode terminated, else
//!   `r + gamma v` with `v` the region's value if `x'` is in `F_k`, else
//!   `max_a' Q+_k(x', a')` from the table; optionally clipped to
//!   `[v_min, v_max]` (see [`RegionRtp::clip_targets`]).
//!
//! **Relevance** is counted over a [`Discretization`]: regular transfer over
//! all its points, trial `k` over the points outside `F_k`, and RTP's set is
//! the average over the `k + 1` trials with the unperturbed one included
//! (as the discrete [`learn_auxiliary`](crate::transfer::learn_auxiliary)).
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05: Figure 6, "Extensions to Continuous
//! Domains", and RELEVANCE.

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use super::env::Environment;
use super::evaluate::Discretization;
use super::learner::{ContinuousLearner, ContinuousLearning, Experience, TransitionHook};
use super::regions::{FixedRegions, RegionDraw};
use super::tiling::TiledQ;
use super::world::ContinuousGridWorld;
use crate::error::ParamError;
use crate::transfer::{ActionSet, Rtp, ValueRange};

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
    /// default: with the default auxiliary solver
    /// ([`ContinuousLearning::annealed`]: one tiling, an averager) the values
    /// provably stay in range, and with overlapping tilings clipping alone
    /// did not keep them there (see that constructor's docs).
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
}

/// One perturbed task after learning: `F_k` and the learned table.
#[derive(Debug, Clone)]
pub struct PerturbedQ {
    /// The fixed regions.
    pub regions: FixedRegions,
    /// The tile-coded `Q+` outside `F` (over the full action set).
    pub table: TiledQ,
}

impl PerturbedQ {
    /// `Q+(point, ·)`: the region's value inside `F`, the table elsewhere.
    pub fn q_row(&self, point: [f64; 2]) -> Vec<f64> {
        match self.regions.value_at(point) {
            Some(v) => vec![v; self.table.n_actions()],
            None => self.table.q_row(point).into_iter().map(f64::from).collect(),
        }
    }

    /// The trial's action set: greedy actions at the `points` outside `F`,
    /// weighted by count; `None` if every point is in `F`.
    pub fn action_set(&self, points: &[[f64; 2]], n_actions: usize) -> Option<ActionSet> {
        let mut greedy = self.table.greedy();
        let choices: Vec<usize> = points
            .iter()
            .filter(|&&p| !self.regions.contains(p))
            .map(|&p| greedy.action(p))
            .collect();
        (!choices.is_empty()).then(|| ActionSet::from_counts(choices, n_actions))
    }
}

/// The `k` perturbed tables learning from a learner's transitions (a
/// [`TransitionHook`]). The tables must use the learner's action set, state
/// tiling and discount.
#[derive(Debug, Clone)]
pub struct PerturbedTables {
    tables: Vec<TiledQ>,
    regions: Vec<FixedRegions>,
    gamma: f32,
    tilings: usize,
    clip: Option<(f32, f32)>,
    row: Vec<f32>,
}

impl PerturbedTables {
    /// One table per entry of `regions`, initialised like the learner's.
    pub fn new(
        world: &ContinuousGridWorld,
        set: &ActionSet,
        params: &ContinuousLearning,
        regions: Vec<FixedRegions>,
        clip: Option<(f64, f64)>,
    ) -> Self {
        let table = TiledQ::new(
            world.actions(),
            set.actions(),
            &params.q.coding,
            &params.tiling,
            world.observation_space(),
            params.q.initial_q,
        );
        Self {
            tables: vec![table; regions.len()],
            regions,
            gamma: world.discount() as f32,
            tilings: params.tiling.tilings,
            clip: clip.map(|(lo, hi)| (lo as f32, hi as f32)),
            row: vec![0.0; set.len()],
        }
    }

    /// The learned perturbed tasks.
    pub fn into_perturbed(self) -> Vec<PerturbedQ> {
        self.tables
            .into_iter()
            .zip(self.regions)
            .map(|(table, regions)| PerturbedQ { regions, table })
            .collect()
    }
}

impl TransitionHook for PerturbedTables {
    #[inline]
    fn observe(&mut self, e: &Experience<'_>) {
        let step_size = e.alpha / self.tilings as f32;
        for (table, regions) in self.tables.iter_mut().zip(&self.regions) {
            if regions.contains(e.from) {
                continue;
            }
            let mut target = if e.terminated {
                e.reward
            } else {
                let fixed = regions.raw_value(e.next);
                let next_value = if fixed.is_nan() {
                    table.max_value(e.next_tiles, &mut self.row)
                } else {
                    fixed
                };
                e.reward + self.gamma * next_value
            };
            if let Some((lo, hi)) = self.clip {
                target = target.clamp(lo, hi);
            }
            let delta = step_size * (target - table.value(e.from_tiles, e.local));
            table.update(e.from_tiles, e.local, delta);
        }
    }
}

/// What solving a continuous auxiliary task yields.
#[derive(Debug, Clone)]
pub struct ContinuousAuxiliary {
    /// Regular transfer: the greedy actions of the learned `Q` over the
    /// discretization, with their relevance.
    pub regular: ActionSet,
    /// RTP's set, when RTP ran.
    pub rtp: Option<ActionSet>,
    /// The learned `Q` (full action set).
    pub table: TiledQ,
    /// RTP's perturbed tasks, one per trial.
    pub perturbed: Vec<PerturbedQ>,
    /// Environment steps taken.
    pub steps: u64,
}

impl ContinuousAuxiliary {
    /// Smallest and largest `Q+_k(x, a)` over the `points` outside `F_k`,
    /// all actions and trials (`None` without RTP): the divergence check,
    /// since every true value lies in `[v_min, v_max]`.
    pub fn perturbed_range(&self, points: &[[f64; 2]]) -> Option<(f64, f64)> {
        let mut range: Option<(f64, f64)> = None;
        for p in &self.perturbed {
            for &x in points.iter().filter(|&&x| !p.regions.contains(x)) {
                for q in p.table.q_row(x) {
                    let q = f64::from(q);
                    range = Some(range.map_or((q, q), |(lo, hi)| (lo.min(q), hi.max(q))));
                }
            }
        }
        range
    }
}

/// Solves `world` by Q-learning over the full action set (the paper: many
/// episodes with annealing, e.g. [`ContinuousLearning::annealed`]), with
/// RTP's `k` perturbed tables learned from the same transitions when `rtp`
/// is given. `progress` is called with the episodes done every 1,000
/// episodes. The learner's experience does not depend on `rtp` (the regions
/// come from their own stream), so `regular` is the same with or without it.
pub fn learn_auxiliary(
    world: &ContinuousGridWorld,
    params: &ContinuousLearning,
    rtp: Option<&RegionRtp>,
    discretization: &Discretization,
    rng: &mut impl Rng,
    progress: &mut dyn FnMut(usize),
) -> Result<ContinuousAuxiliary, ParamError> {
    if let Some(r) = rtp {
        r.check()?;
    }
    discretization.check()?;
    let n_actions = world.actions().len();
    let full = ActionSet::full(n_actions);
    let mut learner = ContinuousLearner::new(world, &full, params)?;
    let mut region_rng = Xoshiro256PlusPlus::seed_from_u64(rng.random());
    let value_range = world.value_range();
    let regions = match rtp {
        Some(r) => (0..r.rtp.trials)
            .map(|_| {
                FixedRegions::draw(
                    world,
                    r.regions_per_cell,
                    r.rtp.phi,
                    r.draw,
                    value_range,
                    &mut region_rng,
                )
            })
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    let clip = rtp.is_some_and(|r| r.clip_targets).then_some(value_range);
    let mut hook = PerturbedTables::new(world, &full, params, regions, clip);
    let mut env = world.clone();
    for e in 1..=params.q.episodes {
        learner.run_episode(&mut env, &mut hook, rng);
        if e % 1000 == 0 {
            progress(e);
        }
    }
    let points = discretization.points(world);
    let regular = greedy_set(&learner.table, &points, n_actions).with_method("regular");
    let perturbed = hook.into_perturbed();
    let rtp_set = rtp.map(|r| {
        let mut trials = vec![regular.clone()];
        trials.extend(perturbed.iter().filter_map(|p| p.action_set(&points, n_actions)));
        let mut set = ActionSet::average(&trials, n_actions).with_method("rtp");
        set.provenance
            .insert("form".into(), "continuous q-learning".into());
        set.provenance.insert("phi".into(), r.rtp.phi.into());
        set.provenance.insert("trials".into(), r.rtp.trials.into());
        set.provenance
            .insert("regions_per_cell".into(), r.regions_per_cell.into());
        set
    });
    Ok(ContinuousAuxiliary {
        regular,
        rtp: rtp_set,
        steps: learner.steps_done(),
        table: learner.table,
        perturbed,
    })
}

/// The action set of a table's greedy policy over `points`: `{pi(x)}` with
/// relevance `|{x : pi(x) = a}| / |points|` (RELEVANCE over a
/// discretization).
pub fn greedy_set(table: &TiledQ, points: &[[f64; 2]], n_actions: usize) -> ActionSet {
    let mut greedy = table.greedy();
    ActionSet::from_counts(points.iter().map(|&p| greedy.action(p)), n_actions)
}

/// **O** for a continuous primary task: its own action set, estimated by
/// regular transfer from a long Q-learning run on the primary itself (there
/// is no exact solver for the continuous task).
pub fn own_action_set(
    world: &ContinuousGridWorld,
    params: &ContinuousLearning,
    discretization: &Discretization,
    rng: &mut impl Rng,
) -> Result<ActionSet, ParamError> {
    let solved = learn_auxiliary(world, params, None, discretization, rng, &mut |_| {})?;
    Ok(solved.regular.with_method("own"))
}
