//! The continuous-state extension (docs/method.md, section 7): dynamics against the
//! discrete domain, tile coding, RTP's fixed-value regions, Monte Carlo
//! evaluation against the exact solver, and the experiment building blocks.

use action_transfer::action_set::ActionSet;
use action_transfer::continuous::{
    ContinuousGridWorld, ContinuousOptions, ContinuousTask, Discretization, FixedRegions, RegionDraw,
    RegionRtp, own_action_set,
};
use action_transfer::env::{BoxSpace, Environment, FiniteEnv, ObservationSpace, TimeLimit};
use action_transfer::error::RunError;
use action_transfer::gridworld::{CellKind, GridWorld, Map};
use action_transfer::learn::BestSoFar;
use action_transfer::learn::{
    ActionCoding, Evaluation, MonteCarlo, QLearning, StateTiles, StateTiling, Task, TiledQ, learning_curve,
    monte_carlo_value,
};
use action_transfer::rng::Stream;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions, evaluate_policy};
use action_transfer::transfer::{
    AuxiliaryResult, FixedSet, Perturbed, PerturbedTables, Rtp, ValueRange, learn_auxiliary,
};
use rand::{RngExt, SeedableRng};
use statrs::distribution::{ChiSquared, ContinuousCDF};

const GAMMA: f64 = 0.95;

// ---------------------------------------------------------------- helpers

fn read_map(name: &str) -> String {
    let path = format!("{}/maps/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"))
}

fn world_with_noise(text: &str, noise: f64) -> ContinuousGridWorld {
    let map = Map::parse(text, false).unwrap();
    ContinuousGridWorld::new(
        &map,
        ContinuousOptions {
            noise,
            ..ContinuousOptions::default()
        },
    )
    .unwrap()
}

fn world(text: &str) -> ContinuousGridWorld {
    world_with_noise(text, ContinuousOptions::default().noise)
}

fn rng(seed: u64) -> Stream {
    Stream::seed_from_u64(seed)
}

/// Index of action `(direction, p)`, found by label (independent of layout).
fn action(world: &ContinuousGridWorld, direction: &str, p: f64) -> usize {
    world.action_space().find(&format!("{direction}{p:.2}")).unwrap()
}

/// The outcome distribution [N, S, E, W, STAY] of `(d, p)` in an empty cell,
/// written from the paper's definition.
fn expected_outcomes(direction: usize, p: f64) -> [f64; 5] {
    let mut probs = [0.0; 5];
    probs[direction] = p;
    let sides = if direction < 2 { [2, 3] } else { [0, 1] };
    for s in sides {
        probs[s] = (p - 0.5) / 8.0;
    }
    probs[4] = (9.0 - 10.0 * p) / 8.0;
    probs
}

/// A small auxiliary-style learner for tests: annealed, few episodes.
fn quick_params(episodes: usize, tilings: usize, coding: ActionCoding) -> QLearning {
    QLearning {
        coding,
        state_tiling: StateTiling {
            tilings,
            tile_width: 1.0,
        },
        ..QLearning::annealed(episodes)
    }
}

fn rtp(phi: f64, trials: usize) -> RegionRtp {
    RegionRtp {
        rtp: Rtp {
            phi,
            trials,
            value_range: ValueRange::Model,
        },
        ..RegionRtp::paper()
    }
}

/// The task of `world` with relevance counted (and policies evaluated) on
/// the lattice of `discretization`, and RTP's regions drawn as `regions`
/// says.
fn task(world: &ContinuousGridWorld, discretization: Discretization, regions: RegionRtp) -> ContinuousTask {
    ContinuousTask {
        regions,
        ..ContinuousTask::new(world.clone(), discretization).unwrap()
    }
}

/// The task of `world` scored by Monte Carlo from `evaluation`'s starts.
fn evaluated_task(world: &ContinuousGridWorld, evaluation: Evaluation) -> ContinuousTask {
    ContinuousTask {
        world: world.clone(),
        discretization: Discretization::default(),
        evaluation,
        regions: RegionRtp::paper(),
    }
}

/// Solves `world` by Q-learning over the full set, with RTP's perturbed
/// tables when `rtp` is given and relevance counted over `discretization`
/// (the generic auxiliary run on the continuous task).
fn learn_aux(
    world: &ContinuousGridWorld,
    params: &QLearning,
    rtp: Option<&RegionRtp>,
    discretization: Discretization,
    seed: u64,
) -> Result<AuxiliaryResult<TiledQ, FixedRegions>, RunError> {
    let task = task(
        world,
        discretization,
        rtp.copied().unwrap_or_else(RegionRtp::paper),
    );
    learn_auxiliary(
        &task,
        params,
        rtp.map(RegionRtp::auxiliary).as_ref(),
        &mut rng(seed),
        &mut |_| {},
    )
}

/// `Q+(x, ·)` as RTP's backups read it: the region's held value inside `F`
/// (for every action), the learned table elsewhere. The perturbed tables
/// never override their own output inside `F`; `PerturbedTables` reads
/// `FixedSet::value` instead of the table wherever the next point is in `F`.
fn q_plus(p: &Perturbed<TiledQ, FixedRegions>, x: [f64; 2]) -> Vec<f64> {
    let held = p.fixed.value(&x);
    if held.is_nan() {
        p.table.q_row(&x).into_iter().map(f64::from).collect()
    } else {
        vec![f64::from(held); p.table.q_row(&x).len()]
    }
}

/// Smallest and largest `Q+_k(x, a)` over the `points` outside `F_k`, all
/// actions and trials (`None` without RTP): the divergence check, since
/// every true value lies in `[v_min, v_max]`.
fn perturbed_range(perturbed: &[Perturbed<TiledQ, FixedRegions>], points: &[[f64; 2]]) -> Option<(f64, f64)> {
    let mut range: Option<(f64, f64)> = None;
    for p in perturbed {
        for x in points.iter().filter(|x| !FixedSet::contains(&p.fixed, x)) {
            for q in p.table.q_row(x) {
                let q = f64::from(q);
                range = Some(range.map_or((q, q), |(lo, hi)| (lo.min(q), hi.max(q))));
            }
        }
    }
    range
}

// ---------------------------------------------------------------- dynamics

/// (7d) Outcome frequencies from the middle of an open area match the
/// discrete probabilities (chi-square at the 0.999 quantile), and the same
/// test rejects a distribution with the lateral probability doubled.
#[test]
fn outcome_frequencies_match_the_discrete_probabilities() {
    let open = ".....\n.....\n.....\n.....\n....G\n";
    let world = world(open);
    let centre = [2.5, 2.5];
    let draws = 20_000;
    let mut rng = rng(20050709);
    for (d, name, p) in [(0, "N", 0.5), (2, "E", 0.7), (3, "W", 0.9), (1, "S", 0.62)] {
        let a = action(&world, name, p);
        let mut counts = [0usize; 5];
        for _ in 0..draws {
            let t = world.transition(centre, a, rng.random(), rng.random());
            assert!(!t.terminated);
            // Classify by where the agent went, not by the reported outcome.
            let (dx, dy) = (t.next[0] - centre[0], t.next[1] - centre[1]);
            let observed = match (dx.abs() > 0.5, dy.abs() > 0.5) {
                (false, false) => 4,
                (false, true) => usize::from(dy > 0.0),
                (true, false) => 2 + usize::from(dx < 0.0),
                (true, true) => panic!("a diagonal move"),
            };
            assert_eq!(observed, t.outcome, "reported outcome disagrees with the move");
            let length = dx.abs() + dy.abs();
            assert!(observed == 4 || (0.95 - 1e-12..=1.05 + 1e-12).contains(&length));
            counts[observed] += 1;
        }
        let chi_square = |probs: [f64; 5]| -> (f64, f64) {
            let mut stat = 0.0;
            let mut categories = 0;
            for (o, &q) in probs.iter().enumerate() {
                if q > 0.0 {
                    let e = q * draws as f64;
                    stat += (counts[o] as f64 - e).powi(2) / e;
                    categories += 1;
                } else if counts[o] > 0 {
                    return (f64::INFINITY, 1.0);
                }
            }
            let df = (categories - 1).max(1) as f64;
            (stat, ChiSquared::new(df).unwrap().inverse_cdf(0.999))
        };
        let right = expected_outcomes(d, p);
        let (stat, critical) = chi_square(right);
        assert!(
            stat < critical,
            "{name}{p}: chi2 {stat} >= {critical}, counts {counts:?}"
        );
        // Power: lateral probability doubled, STAY reduced to compensate.
        let mut wrong = right;
        let extra: f64 = (0..4).filter(|&o| o != d).map(|o| right[o]).sum();
        for o in (0..4).filter(|&o| o != d) {
            wrong[o] *= 2.0;
        }
        wrong[4] -= extra;
        if extra > 0.0 && wrong[4] >= 0.0 {
            let (stat, critical) = chi_square(wrong);
            assert!(
                stat > critical,
                "{name}{p}: a wrong distribution passed (chi2 {stat})"
            );
        }
    }
}

/// With noise 0, a move from any empty cell centre ends at the centre of
/// the discrete successor for that outcome, or is captured there.
#[test]
fn noiseless_dynamics_are_cell_exact_from_cell_centres() {
    let text = read_map("primary.txt");
    let map = Map::parse(&text, false).unwrap();
    let world = world_with_noise(&text, 0.0);
    let (task, layout) = GridWorld::default().task(&map);
    for s in 0..layout.n_states() {
        let (row, col) = layout.cell_of(s);
        if layout.kind(row, col) != CellKind::Empty {
            continue;
        }
        let centre = ContinuousGridWorld::centre(row, col);
        for (d, name) in ["N", "S", "E", "W"].iter().enumerate() {
            let a = action(&world, name, 0.7);
            let probs = expected_outcomes(d, 0.7);
            let mut lower = 0.0;
            for (o, &q) in probs.iter().enumerate() {
                if q == 0.0 {
                    continue;
                }
                let t = world.transition(centre, a, lower + q / 2.0, 0.5);
                lower += q;
                assert_eq!(t.outcome, o);
                let next = task.eta[s * 5 + o];
                let (nr, nc) = layout.cell_of(next);
                let expected_reward = -0.49
                    + match layout.kind(nr, nc) {
                        CellKind::Goal => GAMMA * 10.0,
                        CellKind::Quicksand => -GAMMA * 10.0,
                        _ => 0.0,
                    };
                assert!((t.reward - expected_reward).abs() < 1e-12);
                assert_eq!(t.terminated, layout.kind(nr, nc) != CellKind::Empty);
                if !t.terminated {
                    assert_eq!(
                        t.next,
                        ContinuousGridWorld::centre(nr, nc),
                        "state {s} outcome {o}"
                    );
                } else {
                    assert_eq!(world.cell_at(t.next), Some((nr, nc)));
                }
            }
        }
    }
}

#[test]
fn walls_and_edges_block_long_moves_and_absorbing_cells_capture_them() {
    // Noise 0.5: lengths in [0.5, 1.5], so a move can cross a whole cell.
    let world = world_with_noise(".#..\n.G..\n", 0.5);
    let east = action(&world, "E", 0.9); // outcomes E 0.9, N 0.05, S 0.05
    let u_east = 0.5; // inside [0.1, 1.0): cumulative order N, S, E
    // From (0.9, 0.5) with length 1.5 the segment crosses the wall at column 1.
    let t = world.transition([0.9, 0.5], east, u_east, 1.0 - 1e-12);
    assert_eq!((t.next, t.terminated), ([0.9, 0.5], false));
    // Off the west edge: blocked.
    let west = action(&world, "W", 0.9);
    let t = world.transition([0.4, 1.5], west, 0.5, 0.5);
    assert_eq!(t.next, [0.4, 1.5]);
    // A long move from (0.9, 1.5) to 2.4 passes through the goal: captured
    // there, reward -p^2 + gamma * 10.
    let t = world.transition([0.9, 1.5], east, u_east, 1.0 - 1e-12);
    assert!(t.terminated);
    assert_eq!(world.cell_at(t.next), Some((1, 1)));
    assert!((t.reward - (-0.81 + GAMMA * 10.0)).abs() < 1e-12);
    // A short move stays in the same cell.
    let t = world.transition([2.1, 0.5], east, u_east, 0.0);
    assert!((t.next[0] - 2.6).abs() < 1e-12 && !t.terminated);
}

#[test]
fn starts_are_uniform_over_empty_space_and_time_limits_truncate() {
    let mut world = world("..~\n.#.\n..G\n");
    let mut rng = rng(4);
    let mut per_cell = std::collections::HashMap::new();
    for _ in 0..6000 {
        let (x, ()) = world.reset(&mut rng);
        assert_eq!(world.kind_at(x), Some(CellKind::Empty), "{x:?}");
        *per_cell.entry(world.cell_at(x).unwrap()).or_insert(0usize) += 1;
    }
    assert_eq!(per_cell.len(), world.empty_cells().len());
    assert!(
        per_cell.values().all(|&n| (800..1200).contains(&n)),
        "{per_cell:?}"
    );
    assert_eq!(
        world.observation_space(),
        &ObservationSpace::Box(BoxSpace {
            low: vec![0.0, 0.0],
            high: vec![3.0, 3.0]
        })
    );

    // A finite MDP never terminates; the wrapper truncates at the limit.
    let (mdp, _) = GridWorld::default()
        .compile(&Map::parse(".G\n", false).unwrap())
        .unwrap();
    let mut env = TimeLimit::new(FiniteEnv::new(&mdp), 3);
    assert_eq!(env.reset_to(&1), Ok(1));
    let steps: Vec<_> = (0..3).map(|_| env.step(0, &mut rng)).collect();
    assert!(
        steps
            .iter()
            .all(|s| !s.terminated && s.observation == 1 && (s.reward - 0.5).abs() < 1e-6)
    );
    assert_eq!(
        steps.iter().map(|s| s.truncated).collect::<Vec<_>>(),
        vec![false, false, true]
    );
}

// ---------------------------------------------------------------- evaluation

/// (7e) With noise 0, a policy that always takes `(E, p)` has the Monte
/// Carlo value the discrete solver gives it, within 3 standard errors.
#[test]
fn monte_carlo_matches_the_discrete_solver_without_noise() {
    let mc = MonteCarlo {
        rollouts: 4000,
        ..MonteCarlo::default()
    };
    for (text, start_cell) in [(".G\n", (0, 0)), ("..G\n", (0, 0)), ("...\n..G\n", (0, 0))] {
        let map = Map::parse(text, false).unwrap();
        let (mdp, layout) = GridWorld::default().compile(&map).unwrap();
        let mut world = world_with_noise(text, 0.0);
        for p in [0.5, 0.7, 0.9] {
            let a = action(&world, "E", p);
            let exact = evaluate_policy(&mdp, &vec![a; mdp.n_states()], None, SolveOptions::default());
            let s = layout.state_at(start_cell.0, start_cell.1).unwrap();
            let start = ContinuousGridWorld::centre(start_cell.0, start_cell.1);
            let estimate = monte_carlo_value(&mut world, &[start], |_| a, &mc).unwrap();
            let diff = (estimate.mean - exact.values[s]).abs();
            assert!(
                diff <= 3.0 * estimate.std_error + 1e-3,
                "{text:?} E{p}: MC {} +- {} vs exact {}",
                estimate.mean,
                estimate.std_error,
                exact.values[s]
            );
            // The finite MDP as an environment gives the same value.
            let mut finite = FiniteEnv::new(&mdp);
            let finite_estimate = monte_carlo_value(&mut finite, &[s], |_| a, &mc).unwrap();
            let diff = (finite_estimate.mean - exact.values[s]).abs();
            assert!(
                diff <= 3.0 * finite_estimate.std_error + 1e-3,
                "finite env {text:?} E{p}"
            );
        }
    }
}

/// Rollouts draw from streams fixed by (start, rollout): the same policy
/// gives the same estimate, and two policies share their randomness.
#[test]
fn monte_carlo_uses_common_random_numbers() {
    let mut world = world("....\n....\n...G\n");
    let starts = Discretization::default().points(&world);
    let mc = MonteCarlo::default();
    let (e5, e6) = (action(&world, "E", 0.5), action(&world, "E", 0.6));
    let s5 = action(&world, "S", 0.5);
    let policy = |x: &[f64; 2]| if x[0] < 3.0 { e5 } else { s5 };
    let a = monte_carlo_value(&mut world, &starts, policy, &mc).unwrap();
    let b = monte_carlo_value(&mut world, &starts, policy, &mc).unwrap();
    assert_eq!(a, b);
    // E0.5 and S0.5 never move west or north, so no rollout from another
    // start enters cell (0, 0): changing the policy there leaves their
    // returns bit-identical, and changes the returns from (0, 0) itself.
    let other = |x: &[f64; 2]| if x[0] < 1.0 && x[1] < 1.0 { e6 } else { policy(x) };
    assert_eq!(starts[0], [0.5, 0.5]);
    let c = monte_carlo_value(&mut world, &starts[1..], policy, &mc).unwrap();
    let d = monte_carlo_value(&mut world, &starts[1..], other, &mc).unwrap();
    assert_eq!(c, d);
    let first = monte_carlo_value(&mut world, &starts[..1], policy, &mc).unwrap();
    let changed = monte_carlo_value(&mut world, &starts[..1], other, &mc).unwrap();
    assert_ne!(first.mean, changed.mean);
    assert!(a.std_error > 0.0 && a.std_error < 0.2, "{a:?}");
}

// ---------------------------------------------------------------- tile coding

#[test]
fn state_tiles_follow_tiles3_and_updates_generalise_by_shared_tiles() {
    let space = BoxSpace {
        low: vec![0.0, 0.0],
        high: vec![12.0, 12.0],
    };
    let tiling = StateTiling::default();
    let tiles = StateTiles::new(&tiling, &space);
    let n = tiling.tilings;
    let (mut a, mut b) = ([0u32; 8], [0u32; 8]);
    let x = [3.0 + 1.0 / 16.0, 5.0 + 3.0 / 16.0];
    tiles.indices(&x, &mut a);
    for k in 0..=n {
        for axis in 0..2 {
            let mut y = x;
            y[axis] += k as f64 / n as f64;
            tiles.indices(&y, &mut b);
            let shared = a.iter().zip(&b).filter(|(p, q)| p == q).count();
            assert_eq!(shared, n - k, "axis {axis}, shift {k}/{n}");
        }
    }
    assert!(a.iter().all(|&t| (t as usize) < tiles.n_tiles()));

    let world = world("....\n...G\n");
    let set = ActionSet::full(164);
    let mut q: TiledQ = TiledQ::new(
        world.action_space(),
        set.actions(),
        &ActionCoding::Tabular,
        &tiling,
        world.bounds(),
        10.0,
    );
    let x = [1.3, 0.4];
    let y = [1.3 + 3.0 / 8.0, 0.4];
    tiles.indices(&x, &mut a);
    let tiles_world = StateTiles::new(&tiling, world.bounds());
    tiles_world.indices(&x, &mut a);
    tiles_world.indices(&y, &mut b);
    let shared = a.iter().zip(&b).filter(|(p, q)| p == q).count();
    let (alpha, target) = (0.1f32, 2.0f32);
    let delta = alpha / n as f32 * (target - q.value(&a, 7));
    q.update(&a, 7, delta);
    let (qx, qy) = (q.q_row(&x), q.q_row(&y));
    assert!((qx[7] - (10.0 + alpha * (target - 10.0))).abs() < 1e-5);
    let expected_y = 10.0 + alpha * (target - 10.0) * shared as f32 / n as f32;
    assert!((qy[7] - expected_y).abs() < 1e-5, "{} vs {expected_y}", qy[7]);
    assert_eq!(qx[8], 10.0); // tabular over p: other actions untouched
}

// ---------------------------------------------------------------- RTP regions

/// (7b) The area of F: exact draws hit `phi` to within half a region; over
/// many independent draws the mean fraction is within 0.02 of `phi`; the
/// area is computed exactly from the regions.
#[test]
fn fixed_regions_cover_a_fraction_phi_of_empty_space() {
    let world = world(&read_map("primary.txt"));
    let range = world.value_range();
    let mut rng = rng(8);
    for per_cell in [1, 2] {
        let candidates = world.empty_cells().len() * per_cell * per_cell;
        for phi in [0.1, 0.3] {
            let mut fractions = Vec::new();
            for _ in 0..400 {
                let f = FixedRegions::draw(&world, per_cell, phi, RegionDraw::Independent, range, &mut rng)
                    .unwrap();
                fractions.push(f.fraction(&world));
            }
            let mean = fractions.iter().sum::<f64>() / fractions.len() as f64;
            assert!((mean - phi).abs() < 0.02, "independent, phi {phi}: mean {mean}");

            let f = FixedRegions::draw(&world, per_cell, phi, RegionDraw::Exact, range, &mut rng).unwrap();
            assert!((f.fraction(&world) - phi).abs() <= 0.5 / candidates as f64 + 1e-12);
            let regions = f.regions();
            assert_eq!(regions.len(), f.len());
            let area: f64 = regions
                .iter()
                .map(|r| (r.high[0] - r.low[0]) * (r.high[1] - r.low[1]))
                .sum();
            assert!((area - f.area()).abs() < 1e-9);
            for r in &regions {
                let centre = [(r.low[0] + r.high[0]) / 2.0, (r.low[1] + r.high[1]) / 2.0];
                assert_eq!(world.kind_at(centre), Some(CellKind::Empty));
                assert_eq!(f.value_at(centre), Some(r.value));
                assert!(range.0 <= r.value && r.value <= range.1);
            }
        }
    }
    let none = FixedRegions::draw(&world, 1, 0.0, RegionDraw::Exact, range, &mut rng).unwrap();
    assert!(none.is_empty() && none.area() == 0.0);
}

/// (7a) After learning, every point of every region of F has `Q+` equal to
/// the region's value for every action.
#[test]
fn fixed_regions_keep_their_values_after_learning() {
    let world = world("....\n.#..\n...G\n");
    let params = quick_params(400, 8, ActionCoding::default());
    let result = learn_aux(
        &world,
        &params,
        Some(&RegionRtp {
            regions_per_cell: 2,
            ..rtp(0.3, 3)
        }),
        Discretization::default(),
        1,
    )
    .unwrap();
    let mut rng = rng(2);
    let mut checked = 0;
    for p in &result.perturbed {
        assert!(!p.fixed.is_empty());
        for region in p.fixed.regions() {
            for _ in 0..20 {
                let x = [
                    region.low[0] + rng.random::<f64>() * (region.high[0] - region.low[0]),
                    region.low[1] + rng.random::<f64>() * (region.high[1] - region.low[1]),
                ];
                assert!(q_plus(p, x).iter().all(|&q| q == region.value), "{x:?}");
                checked += 1;
            }
        }
        // Outside F the table did learn.
        let outside = Discretization { per_cell: 2 }
            .points(&world)
            .into_iter()
            .find(|x| !FixedSet::contains(&p.fixed, x))
            .unwrap();
        assert!(q_plus(p, outside).iter().any(|&q| q != 10.0));
    }
    assert!(checked > 0);
}

/// The mechanism itself: a region next to the goal held at `v_min` is what
/// the cells behind it bootstrap from, and (one tiling, cell regions) the
/// weights inside F are never changed.
#[test]
fn perturbed_targets_bootstrap_from_fixed_values() {
    let mut world = world("....G\n");
    let params = quick_params(3000, 1, ActionCoding::Tabular);
    let full = ActionSet::full(164);
    let (v_min, _) = world.value_range();
    let f = FixedRegions::from_squares(&world, 1, &[(0, 3, v_min)]).unwrap();
    let task = task(&world, Discretization::default(), RegionRtp::paper());
    let mut learner = task.learner(&full, &params.clone().check().unwrap()).unwrap();
    let mut hook = PerturbedTables::new(&learner.table, vec![f], world.discount(), None, false);
    let mut rng = rng(3);
    for _ in 0..params.episodes {
        learner.run_episode(&mut world, &mut hook, &mut rng);
    }
    let perturbed = hook.into_perturbed().pop().unwrap();
    let in_f = [3.5, 0.5];
    assert!(q_plus(&perturbed, in_f).iter().all(|&q| q == v_min as f32 as f64));
    // The raw table inside F still holds its initial weights: never updated.
    assert!(perturbed.table.q_row(&in_f).iter().all(|&q| q == 10.0));
    // Behind the region, Q+ is far below Q (which heads for the goal).
    let behind = [2.5, 0.5];
    let q_best = learner.table.q_row(&behind).into_iter().fold(f32::MIN, f32::max);
    let q_plus_east = q_plus(&perturbed, behind)[action(&world, "E", 0.5)];
    assert!(q_best > 5.0, "Q at the cell behind: {q_best}");
    assert!(
        q_plus_east < 0.0,
        "Q+ of moving into the held region: {q_plus_east}"
    );
}

/// (7c) With phi = 0 the perturbed tables learn exactly `Q`, so RTP's set is
/// regular transfer's (with overlapping tilings and tile coding over p too).
#[test]
fn rtp_with_phi_zero_equals_regular_transfer() {
    let world = world("....\n.~..\n...G\n");
    for (tilings, coding) in [(1, ActionCoding::Tabular), (8, ActionCoding::default())] {
        let params = quick_params(300, tilings, coding);
        let result = learn_aux(
            &world,
            &params,
            Some(&rtp(0.0, 3)),
            Discretization { per_cell: 2 },
            5,
        )
        .unwrap();
        let set = result.rtp.unwrap();
        assert_eq!(set.actions(), result.regular.actions());
        for (a, b) in set.relevance().iter().zip(result.regular.relevance()) {
            assert!((a - b).abs() < 1e-12);
        }
        // The learner's experience does not depend on RTP.
        let plain = learn_aux(&world, &params, None, Discretization { per_cell: 2 }, 5).unwrap();
        assert_eq!(plain.regular, result.regular);
    }
}

#[test]
fn invalid_parameters_are_rejected() {
    let world = world("..G\n");
    let disc = Discretization::default();
    let bad_phi = rtp(1.5, 3);
    assert!(
        learn_aux(
            &world,
            &quick_params(10, 1, ActionCoding::Tabular),
            Some(&bad_phi),
            disc,
            0
        )
        .is_err()
    );
    let mut observed = rtp(0.1, 3);
    observed.rtp.value_range = ValueRange::Observed;
    assert!(observed.check().is_err());
    // No learner can be built with zero state tilings: a `QLearner` takes
    // only checked parameters (`Valid<QLearning>`), the check rejects them,
    // and so does every entry point that takes unchecked ones.
    let mut params = QLearning::paper(10);
    params.state_tiling.tilings = 0;
    assert!(params.check_ref().is_err());
    let full = ActionSet::full(164);
    let zero_tilings = task(&world, disc, RegionRtp::paper());
    assert!(learning_curve(&zero_tilings, &full, &params, 5, &mut rng(0)).is_err());
    assert!(learn_auxiliary(&zero_tilings, &params, None, &mut rng(0), &mut |_| {}).is_err());
    assert!(
        MonteCarlo {
            rollouts: 1,
            ..MonteCarlo::default()
        }
        .check()
        .is_err()
    );
    assert!(
        ContinuousGridWorld::new(
            &Map::parse("..G\n", false).unwrap(),
            ContinuousOptions {
                noise: 0.7,
                ..ContinuousOptions::default()
            }
        )
        .is_err()
    );
}

// ---------------------------------------------------------------- experiments

#[test]
fn learning_curves_are_reproducible_and_monotone() {
    let world = world("....\n....\n...G\n");
    let eval = Evaluation::lattice(&world, &Discretization::default(), MonteCarlo::default()).unwrap();
    let task = evaluated_task(&world, eval);
    let params = QLearning::paper(60);
    let set = ActionSet::full(164);
    let a = learning_curve(&task, &set, &params, 20, &mut rng(9)).unwrap();
    let b = learning_curve(&task, &set, &params, 20, &mut rng(9)).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.episodes, vec![0, 20, 40, 60]);
    assert!(a.best(BestSoFar::Learned)[1..].windows(2).all(|w| w[1] >= w[0]));
    assert!(learning_curve(&task, &set, &params, 0, &mut rng(9)).is_err());
}

/// Learning with the full set approaches the discrete optimum on a small
/// map (the cell-centre lattice makes the two averages comparable).
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn learning_approaches_the_discrete_optimum() {
    let text = ".....\n..#..\n.....\n....G\n";
    let world = world(text);
    let (mdp, _) = GridWorld::default()
        .compile(&Map::parse(text, false).unwrap())
        .unwrap();
    let optimal = OptimalSolution::solve(&mdp, Restriction::default(), SolveOptions::default());
    let decision = mdp.decision_states();
    let optimum = decision.iter().map(|&s| optimal.values()[s]).sum::<f64>() / decision.len() as f64;
    let eval = Evaluation::lattice(&world, &Discretization::default(), MonteCarlo::default()).unwrap();
    let curve = learning_curve(
        &evaluated_task(&world, eval),
        &ActionSet::full(164),
        &QLearning::paper(5000),
        1000,
        &mut rng(10),
    )
    .unwrap();
    let best = *curve.best(BestSoFar::Learned).last().unwrap();
    assert!(curve.values[0] < optimum - 1.0, "{curve:?}");
    assert!(
        best > optimum - 0.3 && best < optimum + 0.2,
        "best {best} vs optimum {optimum}"
    );
}

/// The perturbed tables of the default auxiliary solver (one tiling over the
/// state, tabular over p: an averager) stay within `[v_min, v_max]` on
/// `aux_a`, where overlapping tilings left the range; and RTP's set
/// contains regular transfer's.
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn perturbed_values_stay_bounded_on_a_shipped_map() {
    let world = world(&read_map("aux_a.txt"));
    let disc = Discretization { per_cell: 2 };
    let result = learn_aux(
        &world,
        &QLearning::annealed(20_000),
        Some(&RegionRtp::paper()),
        disc,
        11,
    )
    .unwrap();
    let (v_min, v_max) = world.value_range();
    let (lo, hi) = perturbed_range(&result.perturbed, &disc.points(&world)).unwrap();
    assert!(lo >= v_min - 1e-3 && hi <= v_max + 1e-3, "Q+ in [{lo}, {hi}]");
    let rtp = result.rtp.unwrap();
    assert!(rtp.len() >= result.regular.len());
    assert!(result.regular.actions().iter().all(|&a| rtp.contains(a)));
}

/// O, T and R as the CLI builds them, on small maps in the spirit of
/// Figure 8a: the auxiliary's goal is in the south-east corner, so its
/// optimal policy uses only SOUTH and EAST, while the primary's goal is in
/// the north-west. Regular transfer (T) then cannot reach the primary's
/// goal; RTP (R) and the primary's own set (O) can.
#[test]
#[cfg_attr(debug_assertions, ignore = "slow in debug; run with --release")]
fn building_blocks_reproduce_the_misleading_auxiliary_ordering() {
    let aux = world("......\n......\n......\n......\n......\n.....G\n");
    let primary = world("G.....\n......\n..#...\n......\n......\n......\n");
    let disc = Discretization::default();
    let solver = QLearning::annealed(50_000);
    let result = learn_aux(&aux, &solver, Some(&RegionRtp::paper()), disc, 12).unwrap();
    let own = own_action_set(&task(&primary, disc, RegionRtp::paper()), &solver, &mut rng(13)).unwrap();
    assert_eq!(own.provenance["method"], "own");
    let mass = |set: &ActionSet, groups: [usize; 2]| -> f64 {
        set.actions()
            .iter()
            .zip(set.relevance())
            .filter(|&(&a, _)| groups.contains(&primary.action_space().get(a).group))
            .map(|(_, r)| r)
            .sum()
    };
    let (north_west, south_east) = ([0, 3], [1, 2]);
    let (t_set, r_set) = (&result.regular, result.rtp.as_ref().unwrap());
    assert!(mass(t_set, south_east) > 0.85, "T: {t_set:?}");
    assert!(mass(r_set, north_west) > 0.1, "R: {r_set:?}");
    assert!(mass(&own, north_west) > 0.9, "O: {own:?}");

    let eval = Evaluation::lattice(&primary, &disc, MonteCarlo::default()).unwrap();
    let primary_task = ContinuousTask {
        discretization: disc,
        ..evaluated_task(&primary, eval)
    };
    let params = QLearning::paper(3000);
    let best = |set: &ActionSet| {
        let curve = learning_curve(&primary_task, set, &params, 500, &mut rng(14)).unwrap();
        *curve.best(BestSoFar::Learned).last().unwrap()
    };
    let (f, o, t, r) = (best(&ActionSet::full(164)), best(&own), best(t_set), best(r_set));
    assert!(
        t < f - 1.0 && t < r - 1.0 && t < o - 1.0,
        "F {f} O {o} T {t} R {r}"
    );
}
