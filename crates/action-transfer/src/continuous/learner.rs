//! Q-learning over a continuous 2-D state with tile coding (SPEC sections 4
//! and 7): the discrete learner's relevance-weighted epsilon-greedy
//! exploration over an [`ActionSet`], with `Q(x, a)` a [`TiledQ`].
//!
//! An episode starts from a uniformly random start state and runs until the
//! environment terminates it (capture by a goal or quicksand cell) or
//! `steps_per_episode` steps have passed or the environment truncates it
//! (a time limit: the last update still bootstraps). A step computes the next state's tiles and
//! `Q` row once: the row gives both the target's `max` and the next greedy
//! action; after the update, the row is corrected for the tiles the two
//! states share instead of being summed again. Nothing is allocated in a
//! step.
//!
//! # References
//! A. A. Sherstov and P. Stone, "Improving Action Selection in MDP's via
//! Knowledge Transfer", AAAI-05: "Methodology and Parameter Choices" and
//! "Extensions to Continuous Domains".

use rand::{Rng, RngExt};
use rand_distr::{Distribution, weighted::WeightedAliasIndex};
use serde::{Deserialize, Serialize};

use super::env::Environment;
use super::tiling::{MAX_TILINGS, StateTiling, TiledQ};
use crate::error::ParamError;
use crate::learn::{QLearning, argmax};
use crate::transfer::ActionSet;

/// Hyper-parameters of continuous-state Q-learning: the discrete learner's
/// (episodes, steps per episode, alpha, epsilon, optimistic start, coding
/// over `p`) and the tile coding over the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinuousLearning {
    /// Everything but the state coding; `steps_per_episode` is the time limit.
    pub q: QLearning,
    /// Tile coding over `(x, y)`.
    pub tiling: StateTiling,
}

impl ContinuousLearning {
    /// The paper's primary-task learner ([`QLearning::paper`]: epsilon 0.1,
    /// alpha 0.1, `Q` initialised to 10, 100-step episodes, 8 tilings of
    /// width 0.08 over `p`) with the default [`StateTiling`].
    pub fn paper(episodes: usize) -> Self {
        Self {
            q: QLearning::paper(episodes),
            tiling: StateTiling::default(),
        }
    }

    /// The auxiliary-task solver ([`QLearning::annealed`]: alpha 0.5 ->
    /// 0.005, epsilon 0.5 -> 0.05, tabular over `p`) with **one** tiling of
    /// one cell over the state: state aggregation.
    ///
    /// RTP's perturbed tables learn off-policy (the agent acts on `Q`), and
    /// off-policy Q-learning with overlapping tiles left the value range
    /// here, as in the discrete code: on `aux_a`, 8 tilings over the state
    /// with tile coding over `p` took `Q+` to 779 after 50,000 episodes; 8
    /// tilings with tabular `p` to `[-19.1, 17.9]` after 20,000; clipping
    /// the targets to `[v_min, v_max]` still left `[-20.1, 14.6]`, all
    /// outside `[v_min, v_max] = [-16.2, 10]`. A single tiling with tabular
    /// `p` is an *averager* (every weight is a convex combination of
    /// targets), so Q-learning with it is stable (Gordon 1995) and, since
    /// every target lies in `[v_min, v_max]` when the weights do, `Q` and
    /// `Q+` provably stay in that range (observed: `[-16.0, 8.6]`).
    pub fn annealed(episodes: usize) -> Self {
        Self {
            q: QLearning::annealed(episodes),
            tiling: StateTiling {
                tilings: 1,
                tile_width: 1.0,
            },
        }
    }

    /// Validates every parameter.
    pub fn check(&self) -> Result<(), ParamError> {
        self.q.check()?;
        self.tiling.check()
    }
}

/// One learning transition, as a [`TransitionHook`] sees it.
#[derive(Debug, Clone, Copy)]
pub struct Experience<'a> {
    /// The state the action was taken in.
    pub from: [f64; 2],
    /// Its tile indices (shared by every table with the same tiling).
    pub from_tiles: &'a [u32],
    /// The action, as an index into the set in use.
    pub local: usize,
    /// The reward.
    pub reward: f32,
    /// The next state.
    pub next: [f64; 2],
    /// Its tile indices (unspecified when `terminated`).
    pub next_tiles: &'a [u32],
    /// Whether the episode terminated (no bootstrap from `next`).
    pub terminated: bool,
    /// The step size of this episode (before division by the tilings).
    pub alpha: f32,
}

/// Something that sees every transition the learner makes, e.g. RTP's
/// perturbed tables learning from the same experience (Figure 6, line 8).
pub trait TransitionHook {
    /// Called after `Q` is updated for the transition.
    fn observe(&mut self, experience: &Experience<'_>);
}

/// The no-op hook.
impl TransitionHook for () {
    #[inline]
    fn observe(&mut self, _: &Experience<'_>) {}
}

/// Q-learning on one continuous task with one action set.
#[derive(Debug, Clone)]
pub struct ContinuousLearner {
    /// The table being learned.
    pub table: TiledQ,
    explore: WeightedAliasIndex<f64>,
    gamma: f32,
    params: ContinuousLearning,
    episode: usize,
    steps: u64,
    tiles: [[u32; MAX_TILINGS]; 2],
    rows: [Vec<f32>; 2],
}

impl ContinuousLearner {
    /// A learner for `env` over `set` with validated `params`.
    pub fn new<E: Environment<Observation = [f64; 2]>>(
        env: &E,
        set: &ActionSet,
        params: &ContinuousLearning,
    ) -> Result<Self, ParamError> {
        params.check()?;
        if set.actions().last().is_some_and(|&a| a >= env.actions().len()) {
            return Err(ParamError::new("set", "names an action the environment lacks"));
        }
        let explore = WeightedAliasIndex::new(set.relevance().to_vec())
            .map_err(|e| ParamError::new("relevance", e.to_string()))?;
        let table = TiledQ::new(
            env.actions(),
            set.actions(),
            &params.q.coding,
            &params.tiling,
            env.observation_space(),
            params.q.initial_q,
        );
        let k = set.len();
        Ok(Self {
            table,
            explore,
            gamma: env.discount() as f32,
            params: params.clone(),
            episode: 0,
            steps: 0,
            tiles: [[0; MAX_TILINGS]; 2],
            rows: [vec![0.0; k], vec![0.0; k]],
        })
    }

    /// Episodes completed.
    pub fn episodes_done(&self) -> usize {
        self.episode
    }

    /// Environment steps taken.
    pub fn steps_done(&self) -> u64 {
        self.steps
    }

    /// The parameters.
    pub fn params(&self) -> &ContinuousLearning {
        &self.params
    }

    /// The discount factor in use.
    pub fn gamma(&self) -> f32 {
        self.gamma
    }

    /// Runs one episode; returns the number of steps it took.
    pub fn run_episode<E, H>(&mut self, env: &mut E, hook: &mut H, rng: &mut impl Rng) -> usize
    where
        E: Environment<Observation = [f64; 2]>,
        H: TransitionHook,
    {
        let q = &self.params.q;
        let alpha = q.alpha.at(self.episode, q.episodes) as f32;
        let epsilon = q.epsilon.at(self.episode, q.episodes) as f32;
        let n = self.params.tiling.tilings;
        let step_size = alpha / n as f32;
        let [tiles_a, tiles_b] = &mut self.tiles;
        let [row_a, row_b] = &mut self.rows;
        let (mut cur_tiles, mut next_tiles) = (&mut tiles_a[..n], &mut tiles_b[..n]);
        let (mut cur_row, mut next_row) = (row_a, row_b);
        let table = &mut self.table;

        let mut point = env.reset(rng);
        table.tiles().indices(point, cur_tiles);
        table.row_into(cur_tiles, cur_row);
        let mut greedy = argmax(cur_row).1;
        let mut taken = 0;
        while taken < q.steps_per_episode {
            let local = if rng.random::<f32>() < epsilon {
                self.explore.sample(rng)
            } else {
                greedy
            };
            let step = env.step(table.global(local), rng);
            taken += 1;
            let reward = step.reward as f32;
            let target = if step.terminated {
                reward
            } else {
                table.tiles().indices(step.observation, next_tiles);
                table.row_into(next_tiles, next_row);
                let (best, g) = argmax(next_row);
                greedy = g;
                reward + self.gamma * best
            };
            // Q(x, a) summed afresh (not read from the corrected row) so
            // that a perturbed table fed the same experience computes the
            // bit-identical update.
            let delta = step_size * (target - table.value(cur_tiles, local));
            table.update(cur_tiles, local, delta);
            hook.observe(&Experience {
                from: point,
                from_tiles: cur_tiles,
                local,
                reward,
                next: step.observation,
                next_tiles,
                terminated: step.terminated,
                alpha,
            });
            // A time limit of the environment's own ends the episode too
            // (after the bootstrapped update).
            if step.terminated || step.truncated {
                break;
            }
            let shared = cur_tiles
                .iter()
                .zip(next_tiles.iter())
                .filter(|(a, b)| a == b)
                .count();
            if shared > 0 {
                table.kernel().apply(next_row, local, delta * shared as f32);
                greedy = argmax(next_row).1;
            }
            std::mem::swap(&mut cur_tiles, &mut next_tiles);
            std::mem::swap(&mut cur_row, &mut next_row);
            point = step.observation;
        }
        self.steps += taken as u64;
        self.episode += 1;
        taken
    }
}
