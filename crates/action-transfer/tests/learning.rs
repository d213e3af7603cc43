//! Learning and transfer end to end: tabular Q-learning against value
//! iteration, the tile-coding kernel against an explicit tile coder, RTP's
//! invariants, relevance-weighted exploration, reproducibility across thread
//! counts, learning curves, and MDPs without grid structure.
//!
//! Everything runs on small tasks in a few seconds in debug builds; the
//! tests that need real learning on the shipped maps are gated to release
//! builds (`cargo test --release --test learning`).

use std::collections::HashMap;
use std::path::PathBuf;

use action_transfer::action_set::ActionSet;
use action_transfer::domain::{Domain, TaskStructure};
use action_transfer::env::FiniteEnv;
use action_transfer::experiment::Runs;
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::BestSoFar;
use action_transfer::learn::{
    ActionCoding, Experience, Kernel, LearningCurve, Observer, QLearner, QLearning, QTable, Schedule,
    Task as _, VisitAlpha, learning_curve,
};
use action_transfer::mdp::{ActionSpace, FiniteMdp};
use action_transfer::problem::Problem;
use action_transfer::rng::{Stream, stream};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::{
    AuxiliaryResult, AuxiliaryRtp, FixedSet, FixedStates, Rtp, ValueRange, learn_auxiliary, rtp_exact,
};
use rand::{RngExt, SeedableRng};
use statrs::distribution::{ChiSquared, ContinuousCDF};

// ---------------------------------------------------------------- helpers

fn maps_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/maps/"))
}

fn shipped(name: &str) -> FiniteMdp {
    let path = maps_dir().join(name);
    let text =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    grid(&text)
}

fn grid(text: &str) -> FiniteMdp {
    let map = Map::parse(text, false).unwrap_or_else(|e| panic!("{text:?}: {e}"));
    GridWorld::default()
        .compile(&map)
        .expect("a valid map compiles")
        .0
}

/// A 3x4 grid with quicksand: small enough to learn in debug builds.
const SMALL_MAP: &str = "....\n.~..\n...G\n";

fn solve(mdp: &FiniteMdp) -> OptimalSolution {
    let optimal = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default());
    assert!(optimal.solution.converged, "value iteration did not converge");
    optimal
}

fn rng(seed: u64) -> Stream {
    Stream::seed_from_u64(seed)
}

/// Runs `episodes` episodes of `learner` on `mdp`, every step seen by `hook`.
fn run_episodes<H: Observer<QTable>>(
    learner: &mut QLearner<QTable>,
    mdp: &FiniteMdp,
    hook: &mut H,
    episodes: usize,
    rng: &mut Stream,
) {
    let mut env = FiniteEnv::new(mdp);
    for _ in 0..episodes {
        learner.run_episode(&mut env, hook, rng);
    }
}

/// A learner of `mdp` over `set`.
fn learner(mdp: &FiniteMdp, set: &ActionSet, params: &QLearning) -> QLearner<QTable> {
    mdp.learner(set, &params.clone().check().unwrap()).unwrap()
}

/// RTP inside the auxiliary run, as the paper runs it (no clipping).
fn inside(rtp: Option<&Rtp>) -> Option<AuxiliaryRtp> {
    rtp.map(|&rtp| AuxiliaryRtp {
        rtp,
        clip_targets: false,
    })
}

fn no_progress() -> impl FnMut(usize) {
    |_| {}
}

/// The direction names (groups) used by a set, sorted and deduplicated.
fn directions(mdp: &FiniteMdp, set: &ActionSet) -> Vec<String> {
    let mut names: Vec<String> = set
        .actions()
        .iter()
        .map(|&a| mdp.actions().group_name(a).to_string())
        .collect();
    names.sort();
    names.dedup();
    names
}

fn assert_same_set(a: &ActionSet, b: &ActionSet, tolerance: f64, what: &str) {
    assert_eq!(a.actions(), b.actions(), "{what}: different actions");
    for (i, (x, y)) in a.relevance().iter().zip(b.relevance()).enumerate() {
        assert!(
            (x - y).abs() <= tolerance,
            "{what}: relevance of action {} differs: {x} vs {y}",
            a.actions()[i]
        );
    }
}

// ------------------------------------ 1. tabular Q-learning converges to V*

/// A four-state chain in the related-task formalism: classes `far` (states 0
/// and 1), `near` (state 2) and `home` (state 3); outcomes stay, forward,
/// back. Slow, cheap steps are best far from home and the fast step is best
/// next to it. From home every action earns 5 and restarts at state 0, so the
/// task is continuing and every state is visited often.
fn chain_mdp() -> FiniteMdp {
    // t[class][action][outcome], outcomes [stay, forward, back].
    let far = [[0.3, 0.7, 0.0], [0.1, 0.8, 0.1], [0.2, 0.0, 0.8]];
    let near = [[0.6, 0.4, 0.0], [0.05, 0.95, 0.0], [0.2, 0.0, 0.8]];
    let home = [[0.0, 1.0, 0.0]; 3];
    let transition: Vec<f64> = [far, near, home].iter().flatten().flatten().copied().collect();
    let reward = vec![-0.05, -0.6, 0.0, -0.05, -0.1, 0.0, 5.0, 5.0, 5.0];
    let domain = Domain {
        actions: ActionSpace::plain(vec!["slow".into(), "fast".into(), "retreat".into()]),
        classes: vec!["far".into(), "near".into(), "home".into()],
        outcomes: vec!["stay".into(), "forward".into(), "back".into()],
        transition,
        reward,
        gamma: 0.9,
    };
    let task = TaskStructure {
        kappa: vec![0, 0, 1, 2],
        eta: vec![0, 1, 0, 1, 2, 0, 2, 3, 1, 3, 0, 3],
    };
    domain.compile(&task).expect("a valid domain and task")
}

#[test]
fn tabular_q_learning_finds_the_value_iteration_policy() {
    let mdp = chain_mdp();
    let optimal = solve(&mdp);
    let v = optimal.values();
    // The optimal actions are clearly separated (so a near-optimal learner
    // must agree with value iteration) and not all the same.
    let mut q = vec![0.0; mdp.n_actions()];
    for s in mdp.decision_states() {
        mdp.q_row(s, v, &mut q);
        let best = q[optimal.policy[s]];
        let second = (0..q.len())
            .filter(|&a| a != optimal.policy[s])
            .map(|a| q[a])
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(best - second > 0.3, "state {s}: Q* = {q:?}");
    }
    assert_eq!(mdp.decision_states(), vec![0, 1, 2]);
    assert_ne!(optimal.policy[0], optimal.policy[2], "{:?}", optimal.policy);

    let params = QLearning {
        episodes: 3000,
        steps_per_episode: 50,
        alpha: Schedule::Annealed {
            start: 0.5,
            end: 0.001,
        },
        epsilon: Schedule::Constant(0.3),
        initial_q: 0.0,
        coding: ActionCoding::Tabular,
        ..QLearning::paper(0)
    };
    let full = ActionSet::full(mdp.n_actions());
    let mut learner = learner(&mdp, &full, &params);
    run_episodes(&mut learner, &mdp, &mut (), params.episodes, &mut rng(11));
    let learned = learner.table.greedy_policy();
    for s in mdp.decision_states() {
        assert_eq!(
            learned[s], optimal.policy[s],
            "state {s}: learned {learned:?}, optimal {:?}",
            optimal.policy
        );
    }
    // V* ranges over 7.8..12.1. Over seeds 0..30 the largest error of this
    // learner was 0.076; allow twice that (1.5% of V*).
    const TOLERANCE: f64 = 0.15;
    for (s, &v_star) in v.iter().enumerate() {
        let best = learner.table.best(s) as f64;
        assert!(
            (best - v_star).abs() < TOLERANCE,
            "state {s}: max Q = {best}, V* = {v_star}"
        );
    }
}

/// The largest `|Q(s, a) - Q*(s, a)|` over the decision states and actions.
fn q_error(mdp: &FiniteMdp, table: &QTable, v_star: &[f64]) -> f64 {
    let mut q = vec![0.0; mdp.n_actions()];
    let mut worst: f64 = 0.0;
    for s in mdp.decision_states() {
        mdp.q_row(s, v_star, &mut q);
        for (a, &q_star) in q.iter().enumerate() {
            worst = worst.max((f64::from(table.row(s)[a]) - q_star).abs());
        }
    }
    worst
}

/// Step sizes by visit count (`alpha_by_visits`, `c / n^omega` with no
/// floor): every `Q(s, a)` of the chain converges to `Q*` (with the floor
/// alone, alpha = 0, nothing would be learned: errors of 7-12).
#[test]
fn visit_count_step_sizes_converge_to_the_exact_q() {
    let mdp = chain_mdp();
    let v = solve(&mdp).values().to_vec();
    let params = QLearning {
        episodes: 10_000,
        steps_per_episode: 50,
        alpha: Schedule::Constant(0.0),
        alpha_by_visits: Some(VisitAlpha { c: 1.0, omega: 0.6 }),
        epsilon: Schedule::Constant(0.3),
        initial_q: 0.0,
        coding: ActionCoding::Tabular,
        ..QLearning::paper(0)
    };
    let full = ActionSet::full(mdp.n_actions());
    let mut learner = learner(&mdp, &full, &params);
    run_episodes(&mut learner, &mdp, &mut (), params.episodes, &mut rng(11));
    let error = q_error(&mdp, &learner.table, &v);
    // Q* ranges over 7-12. Over seeds 0..20 the largest error was 0.079;
    // allow twice that.
    assert!(error < 0.16, "max |Q - Q*| = {error}");
}

// ------------------------ 2. the tile kernel equals explicit tile weights

/// Sutton's `tiles3` in one dimension with explicit weights, in exact
/// integer arithmetic: `p` and the width are whole hundredths, so
/// `floor(x * n)` with `x = (p - 0.5) / width` is `((p - 50) * n) div width`.
struct TileCoder {
    tilings: i64,
    width_hundredths: i64,
    initial: f64,
    weights: HashMap<(usize, i64, i64), f64>,
}

impl TileCoder {
    fn new(tilings: usize, width_hundredths: i64, q0: f64) -> Self {
        Self {
            tilings: tilings as i64,
            width_hundredths,
            initial: q0 / tilings as f64,
            weights: HashMap::new(),
        }
    }

    /// `(group, tiling, tile)` of every tiling for a grid action.
    fn tiles(&self, space: &ActionSpace, a: usize) -> Vec<(usize, i64, i64)> {
        let action = space.get(a);
        let hundredths = (action.param.expect("grid actions have p") * 100.0).round() as i64;
        let q = ((hundredths - 50) * self.tilings).div_euclid(self.width_hundredths);
        (0..self.tilings)
            .map(|t| (action.group, t, (q + t).div_euclid(self.tilings)))
            .collect()
    }

    fn q(&self, space: &ActionSpace, a: usize) -> f64 {
        self.tiles(space, a)
            .iter()
            .map(|k| self.weights.get(k).copied().unwrap_or(self.initial))
            .sum()
    }

    fn update(&mut self, space: &ActionSpace, a: usize, target: f64, alpha: f64) {
        let delta = target - self.q(space, a);
        let step = alpha / self.tilings as f64 * delta;
        for k in self.tiles(space, a) {
            *self.weights.entry(k).or_insert(self.initial) += step;
        }
    }

    /// Number of tilings in which `a` and `b` share a tile.
    fn shared(&self, space: &ActionSpace, a: usize, b: usize) -> usize {
        let (ta, tb) = (self.tiles(space, a), self.tiles(space, b));
        ta.iter().zip(&tb).filter(|(x, y)| x == y).count()
    }
}

#[test]
fn tile_kernel_matches_an_explicit_tile_coder() {
    let mdp = grid(".G\n");
    let space = mdp.actions();
    let mut picker = rng(2);
    let subset = ActionSet::random_subset(mdp.n_actions(), 40, &mut picker).unwrap();
    let sets: [(&str, Vec<usize>); 2] = [
        ("full", (0..mdp.n_actions()).collect()),
        ("random 40", subset.actions().to_vec()),
    ];
    for tilings in [1usize, 4, 8] {
        for width_hundredths in [3i64, 8] {
            let coding = ActionCoding::TileCoded {
                tilings,
                tile_width: width_hundredths as f64 / 100.0,
            };
            for (name, actions) in &sets {
                let what = format!("{tilings} tilings of width 0.{width_hundredths:02}, {name} set");
                let q0 = 1.0;
                let mut coder = TileCoder::new(tilings, width_hundredths, q0);

                // The kernel: self weight 1, neighbours only within a direction,
                // and weight shared / n exactly as the explicit coder counts.
                let kernel = Kernel::new(&coding, space, actions);
                assert_eq!(kernel.len(), actions.len(), "{what}");
                for (i, &a) in actions.iter().enumerate() {
                    let (neighbours, weights) = kernel.row(i);
                    let row: HashMap<usize, f32> = neighbours
                        .iter()
                        .map(|&j| j as usize)
                        .zip(weights.iter().copied())
                        .collect();
                    assert_eq!(row.len(), neighbours.len(), "{what}: repeated neighbour");
                    assert_eq!(
                        row.get(&i),
                        Some(&1.0),
                        "{what}: self weight of {}",
                        space.get(a).label
                    );
                    for (j, &b) in actions.iter().enumerate() {
                        let expected = if space.get(a).group == space.get(b).group {
                            coder.shared(space, a, b)
                        } else {
                            0
                        };
                        let found = row.get(&j).copied().unwrap_or(0.0);
                        assert_eq!(
                            found,
                            expected as f32 / tilings as f32,
                            "{what}: kernel({}, {})",
                            space.get(a).label,
                            space.get(b).label
                        );
                        if space.get(a).group != space.get(b).group {
                            assert!(!row.contains_key(&j), "{what}: different directions share");
                        }
                    }
                }

                // The same 500 updates through the table and the explicit coder.
                let mut table = QTable::new(mdp.actions(), mdp.n_states(), actions, &coding, q0);
                let mut updates = rng(7 + tilings as u64 * 100 + width_hundredths as u64);
                for _ in 0..500 {
                    let local = updates.random_range(0..actions.len());
                    let target = updates.random_range(-2.0..2.0);
                    let alpha = updates.random_range(0.01..0.5);
                    table.update(0, local, target as f32, alpha as f32);
                    coder.update(space, actions[local], target, alpha);
                }
                for (j, &a) in actions.iter().enumerate() {
                    let (lib, explicit) = (table.row(0)[j] as f64, coder.q(space, a));
                    assert!(
                        (lib - explicit).abs() < 1e-5,
                        "{what}: Q({}) = {lib} through the kernel, {explicit} explicitly",
                        space.get(a).label
                    );
                }
                // Wide tiles must actually generalise, or the check is vacuous.
                let changed = table.row(0).iter().filter(|&&x| x != q0 as f32).count();
                assert_eq!(changed, actions.len(), "{what}: some action never moved");
                assert!(
                    table.row(1).iter().all(|&x| x == q0 as f32),
                    "{what}: another state moved"
                );
                let (m, i) = action_transfer::learn::argmax(table.row(0));
                assert_eq!(
                    (table.best(0), table.greedy_local(0)),
                    (m, i),
                    "{what}: stale cache"
                );
            }
        }
    }
}

// ------------------------------------- 3. phi = 0 gives the regular set

fn learn_small(
    rtp: Option<&Rtp>,
    episodes: usize,
    seed: u64,
) -> (FiniteMdp, AuxiliaryResult<QTable, FixedStates>) {
    let mdp = grid(SMALL_MAP);
    let result = learn_auxiliary(
        &mdp,
        &QLearning::annealed(episodes),
        inside(rtp).as_ref(),
        &mut rng(seed),
        &mut no_progress(),
    )
    .expect("valid parameters");
    (mdp, result)
}

#[test]
fn rtp_with_phi_zero_is_the_regular_set() {
    let rtp = Rtp {
        phi: 0.0,
        trials: 3,
        value_range: ValueRange::Model,
    };
    let (mdp, result) = learn_small(Some(&rtp), 300, 5);
    let set = result.rtp.as_ref().expect("RTP ran");
    assert_same_set(set, &result.regular, 1e-12, "model-free RTP with phi = 0");
    assert_eq!(result.perturbed.len(), 3);
    for task in &result.perturbed {
        assert!(
            task.fixed.fixed_values().iter().all(Option::is_none),
            "phi = 0 fixed a state"
        );
        // With F empty every Q+ sees exactly Q's updates.
        assert_eq!(task.table.greedy_policy(), result.table.greedy_policy());
    }

    let optimal = solve(&mdp);
    let exact = rtp_exact(&mdp, &rtp, SolveOptions::default(), &mut rng(5)).unwrap();
    assert_same_set(
        &exact,
        &ActionSet::of_policy(&mdp, &optimal.policy),
        1e-12,
        "exact RTP with phi = 0",
    );
}

#[test]
fn regular_transfer_does_not_depend_on_running_rtp() {
    let rtp = Rtp {
        phi: 0.3,
        trials: 4,
        value_range: ValueRange::Model,
    };
    let (_, with) = learn_small(Some(&rtp), 300, 9);
    let (_, without) = learn_small(None, 300, 9);
    assert_eq!(with.table.greedy_policy(), without.table.greedy_policy());
    assert_same_set(&with.regular, &without.regular, 0.0, "regular transfer");
    assert!(without.rtp.is_none() && without.perturbed.is_empty());
    // The seed matters, so the equality above is not vacuous.
    let (_, other) = learn_small(None, 300, 10);
    assert_ne!(other.table.greedy_policy(), without.table.greedy_policy());
}

// --------------------------------------- 4. states in F keep their values

#[test]
fn fixed_states_keep_their_values() {
    let mut fixed_by_range = Vec::new();
    for value_range in [ValueRange::Model, ValueRange::Observed] {
        let rtp = Rtp {
            phi: 0.3,
            trials: 5,
            value_range,
        };
        let params = QLearning::annealed(300);
        let (mdp, result) = learn_small(Some(&rtp), params.episodes, 21);
        let (v_min, v_max) = mdp.value_range();
        let initial = params.initial_q as f32;
        let mut n_fixed = 0;
        let mut values = Vec::new();
        for (k, task) in result.perturbed.iter().enumerate() {
            assert_eq!(task.fixed.fixed_values().len(), mdp.n_states());
            for (s, fixed) in task.fixed.fixed_values().iter().enumerate() {
                let row = task.table.row(s);
                match *fixed {
                    Some(v) => {
                        n_fixed += 1;
                        values.push(v);
                        assert!(
                            row.iter().all(|&q| q == initial),
                            "{value_range:?}, trial {k}: fixed state {s} was updated: {row:?}"
                        );
                        // What every backup reads at a state in F.
                        assert_eq!(
                            task.fixed.value(&s),
                            v as f32,
                            "{value_range:?}, trial {k}, state {s}"
                        );
                        assert!(
                            (v_min..=v_max).contains(&v),
                            "{value_range:?}: fixed value {v} outside [{v_min}, {v_max}]"
                        );
                    }
                    // Learned states did learn (so the check above can fail).
                    None if mdp.is_decision_state(s) => {
                        assert!(
                            row.iter().any(|&q| q != initial),
                            "trial {k}: state {s} never learned"
                        );
                    }
                    None => {}
                }
            }
        }
        assert!(n_fixed > 0, "{value_range:?}: F was always empty");
        // The values are spread over the range, not pinned to one point.
        let spread = values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - values.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(spread > 1.0, "{value_range:?}: fixed values {values:?}");
        fixed_by_range.push(
            result
                .perturbed
                .into_iter()
                .map(|t| t.fixed.fixed_values())
                .collect::<Vec<_>>(),
        );
    }
    // Both runs draw the same F and the same u per state. This run takes a
    // p = 0.9 step (r = -0.81, the smallest reward) and reaches the goal
    // (r = 0.5, the largest), so by the end the observed range is the
    // model's and so are the fixed values (up to f32 rounding of gamma).
    let (model, observed) = (&fixed_by_range[0], &fixed_by_range[1]);
    for (k, (m, o)) in model.iter().zip(observed).enumerate() {
        for (s, (m, o)) in m.iter().zip(o).enumerate() {
            match (m, o) {
                (Some(m), Some(o)) => assert!((m - o).abs() < 1e-4, "trial {k}, state {s}: {m} vs {o}"),
                (None, None) => {}
                _ => panic!("trial {k}, state {s}: F differs between value ranges"),
            }
        }
    }
}

// ------------------------------------ 5. the south-east-corner map (aux_a)

fn assert_only_south_and_east(mdp: &FiniteMdp, set: &ActionSet, what: &str) {
    assert_eq!(directions(mdp, set), vec!["E", "S"], "{what}");
}

fn assert_all_directions(mdp: &FiniteMdp, set: &ActionSet, what: &str) {
    assert_eq!(directions(mdp, set), vec!["E", "N", "S", "W"], "{what}");
}

#[test]
fn exact_rtp_on_the_corner_map_covers_every_direction() {
    let mdp = shipped("aux_a.txt");
    let optimal = solve(&mdp);
    let regular = ActionSet::of_policy(&mdp, &optimal.policy);
    assert_only_south_and_east(&mdp, &regular, "exact regular transfer from aux_a");
    let set = rtp_exact(
        &mdp,
        &Rtp::paper(),
        SolveOptions::default(),
        &mut stream(1, "aux/aux_a", 0),
    )
    .unwrap();
    assert_all_directions(&mdp, &set, "exact RTP from aux_a");
    assert!(
        regular.actions().iter().all(|&a| set.contains(a)),
        "RTP dropped a regular action"
    );
    assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn learned_rtp_on_the_corner_map_covers_every_direction() {
    let mdp = shipped("aux_a.txt");
    let result = learn_auxiliary(
        &mdp,
        &QLearning::annealed(AUX_A_EPISODES),
        inside(Some(&Rtp::paper())).as_ref(),
        &mut stream(1, "aux/aux_a", 0),
        &mut no_progress(),
    )
    .unwrap();
    assert_only_south_and_east(&mdp, &result.regular, "learned regular transfer from aux_a");
    assert_all_directions(&mdp, result.rtp.as_ref().unwrap(), "learned RTP from aux_a");
}

/// The learned greedy policy uses only S and E from 200,000 episodes on
/// (seeds 1-3 all did; at 150,000 every seed still used N or W somewhere,
/// and at 100,000 or fewer all four directions). The paper ran 1 million.
const AUX_A_EPISODES: usize = 200_000;

// --------------------------- 6. exploration follows relevance; greedy steps

/// Counts the local actions taken and records every step.
#[derive(Default)]
struct Recorder {
    counts: Vec<usize>,
    steps: Vec<(usize, usize, f32, usize, f32)>,
}

impl Observer<QTable> for Recorder {
    fn transition(&mut self, e: &Experience<'_, QTable>) {
        let (s, local, r, next, alpha) = (*e.from, e.local, e.reward, *e.next, e.alpha);
        if self.counts.len() <= local {
            self.counts.resize(local + 1, 0);
        }
        self.counts[local] += 1;
        self.steps.push((s, local, r, next, alpha));
    }
}

fn chi_square(counts: &[usize], probabilities: &[f64]) -> f64 {
    let n: usize = counts.iter().sum();
    counts
        .iter()
        .zip(probabilities)
        .map(|(&c, &p)| {
            let expected = n as f64 * p;
            (c as f64 - expected).powi(2) / expected
        })
        .sum()
}

#[test]
fn exploration_frequencies_follow_relevance() {
    let mdp = grid(SMALL_MAP);
    let space = mdp.actions();
    let labels = ["N0.50", "S0.60", "E0.70", "W0.80"];
    let weights = [0.1, 0.2, 0.3, 0.4];
    let pairs = labels
        .iter()
        .zip(weights)
        .map(|(l, w)| (space.find(l).unwrap(), w))
        .collect();
    let set = ActionSet::new(pairs, mdp.n_actions()).unwrap();
    assert_eq!(set.relevance(), &weights[..]);
    let params = QLearning {
        epsilon: Schedule::Constant(1.0),
        ..QLearning::paper(200)
    };
    let mut learner = learner(&mdp, &set, &params);
    let mut recorder = Recorder::default();
    run_episodes(&mut learner, &mdp, &mut recorder, params.episodes, &mut rng(3));
    let counts = &recorder.counts;
    assert_eq!(counts.iter().sum::<usize>(), 200 * 100);
    let critical = ChiSquared::new(3.0).unwrap().inverse_cdf(0.999);
    let fit = chi_square(counts, set.relevance());
    assert!(
        fit < critical,
        "counts {counts:?} do not fit {weights:?}: chi2 = {fit} >= {critical}"
    );
    // The test has power: uniform exploration is rejected on the same counts.
    let uniform = chi_square(counts, &[0.25; 4]);
    assert!(
        uniform > critical,
        "counts {counts:?} do not reject uniform: chi2 = {uniform}"
    );
}

#[test]
fn greedy_steps_take_the_greedy_action() {
    // Replay the recorded steps on a copy of the initial table: with
    // epsilon = 0, each step must take the copy's greedy action, and the
    // copy, updated the same way, must end equal to the learner's table.
    let mdp = grid(SMALL_MAP);
    let set = ActionSet::full(mdp.n_actions());
    let params = QLearning {
        epsilon: Schedule::Constant(0.0),
        ..QLearning::paper(20)
    };
    let mut learner = learner(&mdp, &set, &params);
    let mut replay = learner.table.clone();
    let mut recorder = Recorder::default();
    run_episodes(&mut learner, &mdp, &mut recorder, params.episodes, &mut rng(4));
    let gamma = mdp.gamma() as f32;
    for (i, &(s, local, r, next, alpha)) in recorder.steps.iter().enumerate() {
        assert_eq!(
            local,
            replay.greedy_local(s),
            "step {i} in state {s} was not greedy"
        );
        let target = r + gamma * replay.best(next);
        replay.update(s, local, target, alpha);
    }
    for s in 0..mdp.n_states() {
        assert_eq!(replay.row(s), learner.table.row(s), "state {s}");
    }
    // Optimism makes the greedy learner try many actions.
    let distinct = recorder.counts.iter().filter(|&&c| c > 0).count();
    assert!(distinct > 10, "only {distinct} actions were ever greedy");
}

// ------------------------------- 7. thread count does not change results

#[test]
fn runs_do_not_depend_on_the_thread_count() {
    let mdp = grid(SMALL_MAP);
    let set = ActionSet::full(mdp.n_actions());
    let params = QLearning::paper(100);
    let runs = |seed: u64| Runs {
        task: &mdp,
        set: &set,
        params: &params,
        checkpoint_every: 25,
        seed,
        label: "test/F",
        readmit: None,
    };
    let in_pool = |threads: usize, seed: u64| -> Vec<LearningCurve> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| runs(seed).run(0..4, &|_, _| {})).unwrap()
    };
    let one = in_pool(1, 42);
    let two = in_pool(2, 42);
    assert_eq!(one.len(), 4);
    assert_eq!(one, two, "curves differ between 1 and 2 threads");
    // Runs within a batch differ (each has its own stream), and so does a seed.
    assert_ne!(one[0], one[1]);
    let other = in_pool(2, 43);
    assert_ne!(one, other, "a different seed gave the same curves");
    // Run i alone is run i of the batch.
    assert_eq!(runs(42).one(3).unwrap(), one[3]);
}

// --------------------------------------------------- 8. learning curves

#[test]
fn learning_curves_have_the_documented_shape() {
    let mdp = grid(SMALL_MAP);
    let (v_min, v_max) = mdp.value_range();
    let optimum = solve(&mdp).solution.average_value();
    for (episodes, every, expected) in [
        (200, 50, vec![0, 50, 100, 150, 200]),
        (230, 50, vec![0, 50, 100, 150, 200, 230]),
        (7, 10, vec![0, 7]),
    ] {
        let curve = learning_curve(
            &mdp,
            &ActionSet::full(mdp.n_actions()),
            &QLearning::paper(episodes),
            every,
            &mut rng(8),
        )
        .unwrap();
        assert_eq!(curve.episodes, expected);
        assert_eq!(curve.values.len(), expected.len());
        // Counting the untrained policy: the running max of every value;
        // counting learned policies only: the running max from checkpoint
        // 1 on, the untrained value standing alone at checkpoint 0.
        let (all, learned) = (
            curve.best(BestSoFar::IncludingUntrained),
            curve.best(BestSoFar::Learned),
        );
        let (mut running, mut running_learned) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (i, &value) in curve.values.iter().enumerate() {
            running = running.max(value);
            assert_eq!(all[i], running, "checkpoint {i}: best is not the running max");
            running_learned = if i == 0 { value } else { running_learned.max(value) };
            if i == 1 {
                running_learned = value;
            }
            assert_eq!(learned[i], running_learned, "checkpoint {i}: learned best");
            assert!(
                (v_min - 1e-6..=v_max + 1e-6).contains(&value),
                "value {value} outside [{v_min}, {v_max}]"
            );
            // No policy beats the optimal one.
            assert!(
                value <= optimum + 1e-6,
                "value {value} above the optimum {optimum}"
            );
        }
    }
    assert!(learning_curve(&mdp, &ActionSet::full(164), &QLearning::paper(10), 0, &mut rng(1)).is_err());
}

#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn learning_with_the_optimal_set_approaches_the_optimum() {
    let mdp = shipped("primary.txt");
    let optimal = solve(&mdp);
    let optimum = optimal.solution.average_value();
    let set = ActionSet::of_policy(&mdp, &optimal.policy);
    let params = QLearning::paper(PRIMARY_EPISODES);
    let runs = Runs {
        task: &mdp,
        set: &set,
        params: &params,
        checkpoint_every: 500,
        seed: 1,
        label: "test/O",
        readmit: None,
    };
    let curves = runs.run(0..4, &|_, _| {}).unwrap();
    for (i, curve) in curves.iter().enumerate() {
        let last = *curve.best(BestSoFar::Learned).last().unwrap();
        assert!(
            last > optimum - 0.05,
            "run {i}: best {last} after {PRIMARY_EPISODES} episodes, optimum {optimum}"
        );
        // Far from the optimum at first: the property is about learning.
        assert!(
            curve.episodes[10] == 5000 && curve.best(BestSoFar::Learned)[10] < optimum - 0.5,
            "run {i}"
        );
    }
}

/// These four runs got within 0.05 of the optimum between 23,500 and 39,500
/// episodes; their gaps at 50,000 were 0.039 to 0.045.
const PRIMARY_EPISODES: usize = 50_000;

// ------------------------------------------ 9. MDPs without grid structure

/// Four states, three unparameterised actions, explicit transitions: no
/// classes, outcomes or cells. State 3 restarts at state 0 whatever the
/// action, so it is indifferent.
const SPARSE_MDP: &str = r#"{
  "gamma": 0.9,
  "actions": [{"label": "walk"}, {"label": "run"}, {"label": "rest"}],
  "transitions": [
    [[[1, 0.9], [0, 0.1]], [[1, 0.5], [2, 0.5]], [[0, 1.0]]],
    [[[3, 0.8], [1, 0.2]], [[3, 0.95], [2, 0.05]], [[0, 1.0]]],
    [[[1, 1.0]], [[3, 0.5], [2, 0.5]], [[2, 1.0]]],
    [[[0, 1.0]], [[0, 1.0]], [[0, 1.0]]]
  ],
  "rewards": [[-0.1, -0.05, 0.0], [-0.1, -0.2, 0.0], [-0.5, -0.5, -1.0], [1.0, 1.0, 1.0]]
}"#;

#[test]
fn generic_mdps_learn_and_transfer() {
    let problem = Problem::from_json(SPARSE_MDP).unwrap();
    let mdp = problem.mdp;
    assert!(problem.layout.is_none() && mdp.factored().is_none());
    assert_eq!(mdp.decision_states(), vec![0, 1, 2]);
    let optimal = solve(&mdp);
    let optimum = optimal.solution.average_value();

    // Actions without a parameter are tabular even under tile coding.
    let all: Vec<usize> = (0..3).collect();
    let kernel = Kernel::new(&ActionCoding::default(), mdp.actions(), &all);
    for a in all {
        assert_eq!(kernel.row(a), (&[a as u32][..], &[1.0f32][..]));
    }

    let curve = learning_curve(&mdp, &ActionSet::full(3), &QLearning::paper(300), 50, &mut rng(6)).unwrap();
    assert_eq!(curve.episodes, vec![0, 50, 100, 150, 200, 250, 300]);
    let last = *curve.best(BestSoFar::Learned).last().unwrap();
    assert!((last - optimum).abs() < 1e-6, "best {last}, optimum {optimum}");

    // Exact RTP needs only the model, not classes or outcomes.
    let regular = ActionSet::of_policy(&mdp, &optimal.policy);
    let set = rtp_exact(&mdp, &Rtp::paper(), SolveOptions::default(), &mut rng(6)).unwrap();
    assert!(regular.actions().iter().all(|&a| set.contains(a)));
    assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // Its documented failure: observed value ranges need the model-free form.
    let observed = Rtp {
        value_range: ValueRange::Observed,
        ..Rtp::paper()
    };
    let err = rtp_exact(&mdp, &observed, SolveOptions::default(), &mut rng(6)).unwrap_err();
    assert_eq!(err.name, "value_range");

    let result = learn_auxiliary(
        &mdp,
        &QLearning::annealed(500),
        inside(Some(&Rtp::paper())).as_ref(),
        &mut rng(6),
        &mut no_progress(),
    )
    .unwrap();
    for s in mdp.decision_states() {
        assert_eq!(result.table.greedy_policy()[s], optimal.policy[s], "state {s}");
    }
    assert_same_set(&result.regular, &regular, 1e-12, "learned regular transfer");
    let learned_rtp = result.rtp.unwrap();
    assert!(regular.actions().iter().all(|&a| learned_rtp.contains(a)));
}

#[test]
fn value_ranges_parse_as_the_configuration_spells_them() {
    for range in [ValueRange::Model, ValueRange::Observed] {
        let spelled = serde_json::to_value(range).unwrap();
        assert_eq!(spelled.as_str().unwrap().parse::<ValueRange>(), Ok(range));
    }
    let err = "Model".parse::<ValueRange>().unwrap_err();
    assert!(
        err.contains("\"model\" or \"observed\"") && err.contains("\"Model\""),
        "{err}"
    );
}
