//! Learning with `p` real: the generic Q-learner with tile coding over `p`,
//! run over the *pieces* of the tile coding (docs/method.md, section 8).
//!
//! With `n` tilings of width `w` over `p` (anchored at `p_min`), every tile
//! boundary of every tiling lies on the grid `p_min + k w / n`, so `Q(s, d,
//! ·)` is constant on each piece `[p_min + k w/n, p_min + (k+1) w/n)` (the
//! last piece closed at `p_max`). The greedy maximisation of `Q(s, d, p)` over
//! an allowed region of `p` is therefore exact as a maximisation over the
//! pieces the region meets, and the generic learner
//! ([`QLearner`](crate::learn::QLearner) over a [`QTable`] whose actions are
//! the pieces, with the existing tile kernel) learns exactly the tile-coded
//! `Q` over real `p`.
//!
//! **Which `p` is taken.** Each local action is a piece of one direction
//! with positive mass under the set's density; its relevance is that mass,
//! so an exploratory step draws the piece with the probability the density
//! gives it. Every step — exploratory or greedy — then executes a `p` drawn
//! from the density restricted to the piece: an exploratory `(d, p)` is thus
//! drawn from the relevance density over the whole allowed region, and a
//! greedy step executes some `p` of the greedy piece (all of which have the
//! same `Q`). The greedy *policy* that learning curves evaluate takes, in
//! each piece, the mean of the density restricted to the piece: the mean of
//! what a greedy step executes, so that its transition probabilities (linear
//! in `p`) are the greedy behaviour's expected ones.

use std::sync::Arc;

use rand::RngExt;

use super::ContinuousActionError;
use super::set::{ContinuousActionSet, Segment, check_width};
use super::solve::evaluate_policy;
use super::world::{ContinuousActionTask, PAction};
use crate::action_set::ActionSet;
use crate::env::{Environment, ObservationSpace, Step};
use crate::error::EnvError;
use crate::error::{ParamError, RunError, Valid};
use crate::gridworld::DIRECTIONS;
use crate::learn::{ActionCoding, Evaluator, QLearner, QLearning, QTable, Readmit, Task};
use crate::mdp::{Action, ActionSpace};
use crate::rng::Stream;
use crate::solve::{SolveOptions, mean};
use crate::transfer::{FixedStates, Perturbable};

/// The pieces of a tile coding over `p`, per direction, as an action space:
/// action `d * count + k` is piece `k` of direction `d`, with parameter its
/// lower end (so the tile kernel places it in exactly its tiles).
#[derive(Debug, Clone)]
pub struct Pieces {
    p_min: f64,
    p_max: f64,
    width: f64,
    count: usize,
    space: ActionSpace,
}

/// Most pieces per direction (a tile coding finer than this is a typo).
pub const MAX_PIECES: usize = 100_000;

impl Pieces {
    /// The pieces of `coding` (which must tile-code `p`) over `[p_min, p_max]`.
    pub fn new(p_range: (f64, f64), coding: &ActionCoding) -> Result<Self, ContinuousActionError> {
        coding.check()?;
        let ActionCoding::TileCoded { tilings, tile_width } = *coding else {
            return Err(ParamError::new(
                "coding",
                "continuous p needs tile coding over p (a tabular or polynomial coding has no pieces)",
            )
            .into());
        };
        let (p_min, p_max) = p_range;
        let width = tile_width / tilings as f64;
        let count = (((p_max - p_min) / width) - 1e-9).ceil().max(1.0);
        if count > MAX_PIECES as f64 {
            return Err(ParamError::new(
                "coding",
                format!("{count} pieces of p per direction; the limit is {MAX_PIECES}"),
            )
            .into());
        }
        let count = count as usize;
        let mut actions = Vec::with_capacity(4 * count);
        for (d, name) in DIRECTIONS.iter().enumerate() {
            for k in 0..count {
                let lo = p_min + k as f64 * width;
                actions.push(Action {
                    label: format!("{name}[{lo:.4},{:.4})", (lo + width).min(p_max)),
                    group: d,
                    param: Some(lo),
                });
            }
        }
        let space = ActionSpace::new(DIRECTIONS.iter().map(|s| s.to_string()).collect(), actions);
        Ok(Self {
            p_min,
            p_max,
            width,
            count,
            space,
        })
    }

    /// The pieces as an action space.
    pub fn space(&self) -> &ActionSpace {
        &self.space
    }

    /// Pieces per direction.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Piece width (`w / n`).
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Direction and interval `[lo, hi)` of piece `a` (global index).
    pub fn piece(&self, a: usize) -> (usize, f64, f64) {
        let (d, k) = (a / self.count, a % self.count);
        // Both ends by the same formula, so neighbours share their boundary
        // exactly.
        let end = |k: usize| (self.p_min + k as f64 * self.width).min(self.p_max);
        (d, end(k), end(k + 1))
    }

    /// The action a piece outside a set executes: its direction at the
    /// midpoint of its interval.
    pub(crate) fn midpoint(&self, a: usize) -> PAction {
        let (direction, lo, hi) = self.piece(a);
        PAction {
            direction,
            p: (lo + hi) / 2.0,
        }
    }

    /// The piece that holds `(d, p)`.
    pub fn of(&self, action: PAction) -> usize {
        let k = ((action.p - self.p_min) / self.width + 1e-9).floor().max(0.0) as usize;
        action.direction * self.count + k.min(self.count - 1)
    }
}

/// The density of a set restricted to one piece: sub-intervals with
/// cumulative masses.
#[derive(Debug, Clone)]
struct PieceDensity {
    direction: usize,
    parts: Vec<(f64, f64)>,
    cumulative: Vec<f64>,
    mean: f64,
}

impl PieceDensity {
    /// A `p` from the density on the piece (two uniform draws, always).
    #[inline]
    fn draw(&self, rng: &mut Stream) -> f64 {
        let (u, v) = (rng.random::<f64>(), rng.random::<f64>());
        let total = *self.cumulative.last().expect("a part");
        let i = self
            .cumulative
            .partition_point(|&c| c <= u * total)
            .min(self.parts.len() - 1);
        let (lo, hi) = self.parts[i];
        lo + v * (hi - lo)
    }
}

/// A continuous action set laid over the pieces of a tile coding: the
/// discrete [`ActionSet`] of the pieces it meets (relevance = mass) and the
/// density within each.
#[derive(Debug, Clone)]
pub(crate) struct PieceSet {
    set: ActionSet,
    densities: Vec<PieceDensity>,
    local_of: Vec<u32>,
}

impl PieceSet {
    /// `set` over `pieces`.
    pub fn new(set: &ContinuousActionSet, pieces: &Pieces) -> Result<Self, ContinuousActionError> {
        if set.p_range() != (pieces.p_min, pieces.p_max) {
            return Err(ContinuousActionError::PRange(format!(
                "the set is over {:?}, the pieces over [{}, {}]",
                set.p_range(),
                pieces.p_min,
                pieces.p_max
            )));
        }
        let mut weighted = Vec::new();
        let mut densities = Vec::new();
        for a in 0..pieces.space.len() {
            let (d, lo, hi) = pieces.piece(a);
            let last = a % pieces.count == pieces.count - 1;
            let mut parts = Vec::new();
            let mut cumulative = Vec::new();
            let (mut total, mut moment) = (0.0, 0.0);
            for g in set.segments().iter().filter(|g| g.direction == d) {
                let (plo, phi, m) = g.mass_in(lo, hi, last);
                // Slivers left by rounding at a piece boundary are not parts.
                let sliver = phi > plo && phi - plo <= 1e-9 * pieces.width;
                if m > 0.0 && !sliver {
                    parts.push((plo, phi));
                    total += m;
                    moment += m * (plo + phi) / 2.0;
                    cumulative.push(total);
                }
            }
            if total > 0.0 {
                weighted.push((a, total));
                densities.push(PieceDensity {
                    direction: d,
                    parts,
                    cumulative,
                    mean: moment / total,
                });
            }
        }
        let set = ActionSet::new(weighted, pieces.space.len())
            .map_err(|e| ContinuousActionError::Format(e.to_string()))?;
        let mut local_of = vec![u32::MAX; pieces.space.len()];
        for (i, &a) in set.actions().iter().enumerate() {
            local_of[a] = i as u32;
        }
        Ok(Self {
            set,
            densities,
            local_of,
        })
    }

    /// The pieces as a discrete action set (what the learner is given).
    pub fn action_set(&self) -> &ActionSet {
        &self.set
    }

    /// The action a greedy policy takes for piece `a` (global index): its
    /// direction and the mean of the density on it.
    pub fn greedy_action(&self, a: usize) -> Option<PAction> {
        let i = *self.local_of.get(a)?;
        let d = self.densities.get(i as usize)?;
        Some(PAction {
            direction: d.direction,
            p: d.mean,
        })
    }
}

/// The continuous-action grid world stepped through the pieces of a set:
/// action `a` (a piece) executes `(d, p)` with `p` drawn from the set's
/// density on the piece (two draws), then the world's step (one draw). A
/// piece outside the set executes its own midpoint. Observations are
/// states; no state is terminal (absorbing cells keep stepping, as in the
/// discrete world).
#[derive(Debug, Clone)]
pub struct PieceEnv {
    task: Arc<ContinuousActionTask>,
    pieces: Arc<Pieces>,
    set: Arc<PieceSet>,
    space: ObservationSpace,
    state: usize,
}

impl PieceEnv {
    /// The action `(d, p)` that piece `a` executes now.
    #[inline]
    fn action(&self, a: usize, rng: &mut Stream) -> PAction {
        match self.set.local_of.get(a) {
            Some(&i) if i != u32::MAX => {
                let density = &self.set.densities[i as usize];
                PAction {
                    direction: density.direction,
                    p: density.draw(rng),
                }
            }
            _ => self.pieces.midpoint(a),
        }
    }
}

impl Environment for PieceEnv {
    type Observation = usize;
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.space
    }

    fn action_space(&self) -> &ActionSpace {
        self.pieces.space()
    }

    fn discount(&self) -> f64 {
        self.task.gamma()
    }

    fn reset(&mut self, rng: &mut Stream) -> (usize, ()) {
        self.state = rng.random_range(0..self.task.n_states());
        (self.state, ())
    }

    fn reset_to(&mut self, start: &usize) -> Result<usize, EnvError> {
        if *start >= self.task.n_states() {
            return Err(EnvError::BadStart(format!(
                "state {start} of {}",
                self.task.n_states()
            )));
        }
        self.state = *start;
        Ok(*start)
    }

    #[inline]
    fn step(&mut self, action: usize, rng: &mut Stream) -> Step<usize> {
        let a = self.action(action, rng);
        let (next, reward) = self.task.step(self.state, a, rng);
        self.state = next;
        Step {
            observation: next,
            reward,
            terminated: false,
            truncated: false,
            info: (),
        }
    }
}

/// Exact evaluation of a piece table's greedy policy (each piece's
/// `PieceSet::greedy_action`; a piece the set lacks, which a
/// re-admitting learner may take, executes its midpoint, as in
/// [`PieceEnv`]) on the continuous-action model.
#[derive(Debug, Clone)]
pub struct PieceEvaluator {
    task: Arc<ContinuousActionTask>,
    pieces: Arc<Pieces>,
    set: Arc<PieceSet>,
    last: Option<(Vec<usize>, f64)>,
}

impl PieceEvaluator {
    /// The greedy policy of a table, as continuous actions.
    pub fn policy(&self, table: &QTable) -> Vec<PAction> {
        self.actions(&table.greedy_policy())
    }

    /// Pieces, one per state, as continuous actions.
    fn actions(&self, pieces: &[usize]) -> Vec<PAction> {
        pieces
            .iter()
            .map(|&a| {
                self.set
                    .greedy_action(a)
                    .unwrap_or_else(|| self.pieces.midpoint(a))
            })
            .collect()
    }

    /// The average value of the policy that takes `pieces` (one per state),
    /// remembered for the next call.
    fn score(&mut self, pieces: Vec<usize>) -> f64 {
        if let Some((last, value)) = &self.last
            && *last == pieces
        {
            return *value;
        }
        let policy = self.actions(&pieces);
        let value = mean(&evaluate_policy(&self.task, &policy, SolveOptions::with_tolerance(1e-9)).values);
        self.last = Some((pieces, value));
        value
    }
}

impl Evaluator<QTable> for PieceEvaluator {
    fn evaluate(&mut self, table: &QTable) -> Result<f64, EnvError> {
        Ok(self.score(table.greedy_policy()))
    }
}

impl Evaluator<Readmit<QTable>> for PieceEvaluator {
    fn evaluate(&mut self, table: &Readmit<QTable>) -> Result<f64, EnvError> {
        Ok(self.score(table.greedy_policy(self.task.n_states())))
    }
}

/// A continuous-action task ready to learn with one continuous action set
/// (a [`Task`]: learning curves, observers and the learner are the generic
/// ones). Learn it with [`action_set`](Self::action_set).
#[derive(Debug, Clone)]
pub struct ContinuousActionLearning {
    task: Arc<ContinuousActionTask>,
    pieces: Arc<Pieces>,
    set: Arc<PieceSet>,
}

impl ContinuousActionLearning {
    /// `task` learned with `set`, over the pieces of the tile coding
    /// `pieces` (a learner's coding must be this one, or tabular over the
    /// pieces: see [`Task::learner`]).
    pub fn new(
        task: &ContinuousActionTask,
        set: &ContinuousActionSet,
        pieces: &ActionCoding,
    ) -> Result<Self, ContinuousActionError> {
        let w = task.world();
        if set.p_range() != (w.p_min, w.p_max) {
            return Err(ContinuousActionError::PRange(format!(
                "the set is over {:?}, the task's range is [{}, {}]",
                set.p_range(),
                w.p_min,
                w.p_max
            )));
        }
        let pieces = Pieces::new((w.p_min, w.p_max), pieces)?;
        let piece_set = PieceSet::new(set, &pieces)?;
        Ok(Self {
            task: Arc::new(task.clone()),
            pieces: Arc::new(pieces),
            set: Arc::new(piece_set),
        })
    }

    /// The discrete set of pieces to hand the learner.
    pub fn action_set(&self) -> &ActionSet {
        self.set.action_set()
    }

    /// The pieces.
    pub fn pieces(&self) -> &Pieces {
        &self.pieces
    }

    /// The continuous-action task.
    pub fn task(&self) -> &ContinuousActionTask {
        &self.task
    }

    /// The continuous set of a learned set of pieces (what
    /// [`learn_auxiliary`](crate::transfer::learn_auxiliary) returns for
    /// this task: the pieces its greedy policies use, with their relevance):
    /// each piece's greedy `p` (`PieceSet::greedy_action`) widened to
    /// `[p - width, p + width]`, carrying the piece's relevance.
    pub fn continuous_set(
        &self,
        learned: &ActionSet,
        width: f64,
    ) -> Result<ContinuousActionSet, ContinuousActionError> {
        check_width(width)?;
        let w = self.task.world();
        let mut segments = Vec::with_capacity(learned.len());
        for (&a, &mass) in learned.actions().iter().zip(learned.relevance()) {
            let action = self.set.greedy_action(a).ok_or_else(|| {
                ContinuousActionError::Mismatch(format!(
                    "piece {a} is not in the set this task was learned with"
                ))
            })?;
            segments.push(Segment {
                direction: action.direction,
                lo: (action.p - width).max(w.p_min),
                hi: (action.p + width).min(w.p_max),
                mass,
            });
        }
        let mut set = ContinuousActionSet::new((w.p_min, w.p_max), segments)?;
        set.provenance = learned.provenance.clone();
        set.provenance.insert("width".into(), width.into());
        Ok(set)
    }
}

/// Whether a learner's coding over `p` keeps `Q` constant on `pieces`:
/// tabular over the pieces, or the same tile coding's piece width.
fn coding_fits(coding: &ActionCoding, pieces: &Pieces) -> bool {
    match *coding {
        ActionCoding::Tabular => true,
        ActionCoding::TileCoded { tilings, tile_width } => {
            (tile_width / tilings as f64 - pieces.width).abs() <= 1e-12 * pieces.width
        }
        ActionCoding::Polynomial { .. } => false,
    }
}

impl Task for ContinuousActionLearning {
    /// The grid world's goal is absorbing: no episode terminates.
    fn terminates(&self) -> bool {
        false
    }

    type Observation = usize;
    type Env = PieceEnv;
    type Q = QTable;
    type Evaluator<'a> = PieceEvaluator;

    fn env(&self) -> PieceEnv {
        PieceEnv {
            task: Arc::clone(&self.task),
            pieces: Arc::clone(&self.pieces),
            set: Arc::clone(&self.set),
            space: ObservationSpace::Discrete(self.task.n_states()),
            state: 0,
        }
    }

    fn action_space(&self) -> &ActionSpace {
        self.pieces.space()
    }

    fn discount(&self) -> f64 {
        self.task.gamma()
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> QTable {
        QTable::new(
            self.pieces.space(),
            self.task.n_states(),
            set.actions(),
            &params.coding,
            params.initial_q,
        )
    }

    fn evaluator(&self) -> Result<PieceEvaluator, RunError> {
        Ok(PieceEvaluator {
            task: Arc::clone(&self.task),
            pieces: Arc::clone(&self.pieces),
            set: Arc::clone(&self.set),
            last: None,
        })
    }

    fn relevance_points(&self) -> Vec<usize> {
        self.task.decision_states()
    }

    /// The generic learner, once `params`' coding is checked to fit the
    /// pieces (tabular, or a tile coding with the pieces' width).
    fn learner(&self, set: &ActionSet, params: &Valid<QLearning>) -> Result<QLearner<QTable>, ParamError> {
        if !coding_fits(&params.coding, &self.pieces) {
            return Err(ParamError::new(
                "coding",
                format!(
                    "the learner's coding over p must be tabular or have the pieces' width {} (tile width / tilings)",
                    self.pieces.width
                ),
            ));
        }
        if set
            .actions()
            .last()
            .is_some_and(|&a| a >= self.pieces.space.len())
        {
            return Err(ParamError::new("set", "names a piece the task lacks"));
        }
        QLearner::new(self.table(set, params), set, self.discount(), params)
    }
}

/// Model-free RTP on the continuous-action task: `F` is a set of states, as
/// for a finite MDP, and `[v_min, v_max]` comes from the world's rewards.
impl Perturbable for ContinuousActionLearning {
    type Fixed = FixedStates;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<FixedStates, ParamError> {
        Ok(FixedStates::draw(self.task.n_states(), phi, range, rng))
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        Some(super::transfer::value_range(&self.task))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn set(segments: Vec<Segment>) -> ContinuousActionSet {
        ContinuousActionSet::new((0.5, 0.9), segments).unwrap()
    }

    #[test]
    fn the_default_coding_has_forty_pieces_of_width_one_hundredth() {
        let pieces = Pieces::new((0.5, 0.9), &ActionCoding::default()).unwrap();
        assert_eq!((pieces.count(), pieces.space().len()), (40, 160));
        assert!((pieces.width() - 0.01).abs() < 1e-15);
        let (d, lo, hi) = pieces.piece(40 + 7);
        assert_eq!(d, 1);
        assert!((lo - 0.57).abs() < 1e-12 && (hi - 0.58).abs() < 1e-12);
        // Every p of a piece is in that piece, the top end in the last one.
        for (p, k) in [
            (0.57, 7),
            (0.5799999, 7),
            (0.58, 8),
            (0.5, 0),
            (0.9, 39),
            (0.8999, 39),
        ] {
            assert_eq!(pieces.of(PAction { direction: 2, p }), 80 + k, "p = {p}");
        }
    }

    #[test]
    fn any_p_of_a_piece_falls_in_the_tiles_of_the_piece() {
        // tiles3 over p: tiling t puts p in tile (floor(x n) + t) div n, x =
        // (p - p_min) / w. Every p of piece k has floor(x n) = k, so its
        // tiles are those of the piece's lower end, the parameter the kernel
        // is built from: Q is constant on each piece.
        let (n, w) = (8i64, 0.08);
        let pieces = Pieces::new(
            (0.5, 0.9),
            &ActionCoding::TileCoded {
                tilings: 8,
                tile_width: w,
            },
        )
        .unwrap();
        let mut rng = stream(3, "pieces", 0);
        for _ in 0..10_000 {
            let p = 0.5 + 0.4 * rng.random::<f64>();
            let a = pieces.of(PAction { direction: 0, p });
            let lower = pieces.space().get(a).param.unwrap();
            let tiles = |p: f64| -> Vec<i64> {
                let q = ((p - 0.5) / w * n as f64 + 1e-9).floor() as i64;
                (0..n).map(|t| (q + t).div_euclid(n)).collect()
            };
            assert_eq!(tiles(p), tiles(lower), "p = {p}");
        }
    }

    #[test]
    fn a_set_meets_the_pieces_with_their_masses_and_means() {
        let pieces = Pieces::new((0.5, 0.9), &ActionCoding::default()).unwrap();
        // N: [0.553, 0.571] (mass 0.6); E: an atom at 0.7 (mass 0.4).
        let s = set(vec![
            Segment {
                direction: 0,
                lo: 0.553,
                hi: 0.571,
                mass: 0.6,
            },
            Segment {
                direction: 2,
                lo: 0.7,
                hi: 0.7,
                mass: 0.4,
            },
        ]);
        let ps = PieceSet::new(&s, &pieces).unwrap();
        assert_eq!(ps.action_set().actions(), &[5, 6, 7, 80 + 20]);
        let expected = [0.6 * 7.0 / 18.0, 0.6 * 10.0 / 18.0, 0.6 / 18.0, 0.4];
        for (r, e) in ps.action_set().relevance().iter().zip(expected) {
            assert!((r - e).abs() < 1e-9, "{r} vs {e}");
        }
        let means = [0.5565, 0.565, 0.5705, 0.7];
        for (&a, m) in ps.action_set().actions().iter().zip(means) {
            assert!((ps.greedy_action(a).unwrap().p - m).abs() < 1e-9);
        }
        assert_eq!(ps.greedy_action(0), None);
    }

    #[test]
    fn draws_follow_the_density_within_a_piece() {
        let pieces = Pieces::new((0.5, 0.9), &ActionCoding::default()).unwrap();
        // Piece [0.55, 0.56) holds [0.550, 0.552] with mass 0.3 and [0.558,
        // 0.560) with 0.7 of the piece's share.
        let s = set(vec![
            Segment {
                direction: 0,
                lo: 0.55,
                hi: 0.552,
                mass: 0.3,
            },
            Segment {
                direction: 0,
                lo: 0.558,
                hi: 0.562,
                mass: 1.4,
            },
        ]);
        let ps = PieceSet::new(&s, &pieces).unwrap();
        let local = ps.local_of[5] as usize;
        let density = &ps.densities[local];
        let mut rng = stream(5, "draws", 0);
        let n = 100_000;
        let mut low = 0;
        for _ in 0..n {
            let p = density.draw(&mut rng);
            let in_low = (0.55..=0.552).contains(&p);
            assert!(in_low || (0.558..0.56).contains(&p), "{p}");
            low += usize::from(in_low);
        }
        let share = low as f64 / n as f64;
        assert!((share - 0.3).abs() < 0.01, "{share}");
        assert!((density.mean - (0.3 * 0.551 + 0.7 * 0.559)).abs() < 1e-9);
    }
}
