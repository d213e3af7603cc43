//! Truly continuous actions: the exact side against the discrete
//! solver and brute force, and Theorem 1 with continuous actions.

use std::path::PathBuf;

use action_transfer::continuous_actions::{
    Allowed, ContinuousActionError, ContinuousActionTask, ContinuousActionWorld, ContinuousOptimum, PAction,
    distance_to_grid, evaluate_policy, value_iteration,
};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::{dissimilarity, theorem1_bound};
use proptest::prelude::*;

mod common;

fn maps_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/maps/"))
}

fn shipped_maps() -> Vec<(String, Map)> {
    let mut names: Vec<String> = std::fs::read_dir(maps_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".txt"))
        .collect();
    names.sort();
    assert!(names.len() >= 5, "{names:?}");
    names
        .into_iter()
        .map(|n| {
            let text = std::fs::read_to_string(maps_dir().join(&n)).unwrap();
            let map = Map::parse(&text, false).unwrap();
            (n, map)
        })
        .collect()
}

/// Sets widened by `width`, solved with [`tight`] options.
fn widened(width: f64) -> SetOptions {
    SetOptions {
        width,
        solve: tight(),
    }
}

fn tight() -> SolveOptions {
    SolveOptions::with_tolerance(1e-12)
}

fn task(world: ContinuousActionWorld, text: &str) -> ContinuousActionTask {
    world.compile(&Map::parse(text, true).unwrap()).unwrap()
}

#[test]
fn continuous_optimum_is_at_least_the_discrete_one_on_every_shipped_map() {
    for (name, map) in shipped_maps() {
        let world = ContinuousActionWorld::default();
        let task = world.compile(&map).unwrap();
        let (mdp, _) = world.discrete().compile(&map).unwrap();
        let discrete = OptimalSolution::solve(&mdp, Restriction::default(), tight());
        let continuous = ContinuousOptimum::solve(&task, None, tight());
        assert!(continuous.solution.converged, "{name}");
        let mut strictly = 0;
        for s in 0..task.n_states() {
            let (c, d) = (continuous.values()[s], discrete.values()[s]);
            assert!(c >= d - 1e-9, "{name} state {s}: continuous {c} < discrete {d}");
            strictly += usize::from(c > d + 1e-9);
        }
        // Off-grid optimal p's exist on every shipped map, and they pay.
        let off_grid = continuous
            .optimal_p(&task)
            .iter()
            .filter(|&&(_, p)| distance_to_grid(p) > 1e-6)
            .count();
        assert!(
            off_grid > 0 && strictly > 0,
            "{name}: {off_grid} off-grid, {strictly} better"
        );
    }
}

#[test]
fn restricted_to_the_grid_the_closed_form_solver_is_the_discrete_one() {
    for (name, map) in shipped_maps() {
        let world = ContinuousActionWorld::default();
        let task = world.compile(&map).unwrap();
        let (mdp, _) = world.discrete().compile(&map).unwrap();
        let discrete = OptimalSolution::solve(&mdp, Restriction::default(), tight());
        let grid = ContinuousOptimum::solve(&task, Some(&Allowed::discrete_grid()), tight());
        for s in 0..task.n_states() {
            let (c, d) = (grid.values()[s], discrete.values()[s]);
            assert!((c - d).abs() <= 1e-9, "{name} state {s}: {c} vs {d}");
            if task.is_decision_state(s) {
                let a = mdp.actions().get(discrete.policy[s]);
                let chosen = grid.policy[s];
                assert_eq!(
                    (a.group, a.param.unwrap()),
                    (chosen.direction, chosen.p),
                    "{name} state {s}"
                );
            }
        }
    }
}

#[test]
fn where_every_optimal_p_is_on_the_grid_the_optima_are_equal() {
    // A low discount makes every optimal p the slowest, 0.5, on the grid.
    for (name, map) in shipped_maps() {
        let world = ContinuousActionWorld {
            gamma: 0.5,
            ..ContinuousActionWorld::default()
        };
        let task = world.compile(&map).unwrap();
        let continuous = ContinuousOptimum::solve(&task, None, tight());
        let on_grid = continuous
            .optimal_p(&task)
            .iter()
            .all(|&(_, p)| distance_to_grid(p) < 1e-12);
        assert!(on_grid, "{name}: the precondition failed");
        let (mdp, _) = world.discrete().compile(&map).unwrap();
        let discrete = OptimalSolution::solve(&mdp, Restriction::default(), tight());
        for (s, (c, d)) in continuous.values().iter().zip(discrete.values()).enumerate() {
            assert!((c - d).abs() <= 1e-9, "{name} state {s}: {c} vs {d}");
        }
    }
    // And on a map where the goal is next to every cell the optimum is 0.9
    // (always leave), on the grid too: the optima agree to 1e-9.
    let world = ContinuousActionWorld::default();
    let task = task(world, ".G.\n");
    let continuous = ContinuousOptimum::solve(&task, None, tight());
    let ps = continuous.optimal_p(&task);
    let (mdp, _) = world
        .discrete()
        .compile(&Map::parse(".G.\n", false).unwrap())
        .unwrap();
    let discrete = OptimalSolution::solve(&mdp, Restriction::default(), tight());
    if ps.iter().all(|&(_, p)| distance_to_grid(p) < 1e-12) {
        for (c, d) in continuous.values().iter().zip(discrete.values()) {
            assert!((c - d).abs() <= 1e-9);
        }
    } else {
        // Off the grid: strictly better than the discrete optimum there.
        for &(s, _) in &ps {
            assert!(continuous.values()[s] > discrete.values()[s] + 1e-12);
        }
    }
}

/// `max_p` of the plain Bellman backup over a fine grid of `p` (step 1e-6).
fn brute_force_backup(task: &ContinuousActionTask, s: usize, v: &[f64]) -> (f64, PAction) {
    let steps = 400_000;
    let mut best = (f64::NEG_INFINITY, PAction { direction: 0, p: 0.5 });
    for d in 0..4 {
        for i in 0..=steps {
            let p = 0.5 + 0.4 * i as f64 / steps as f64;
            let action = PAction { direction: d, p };
            let q = task.q_value(s, action, v);
            if q > best.0 {
                best = (q, action);
            }
        }
    }
    best
}

#[test]
fn the_optimum_agrees_with_brute_force_maximisation_over_p() {
    let maps = [
        "...\n.#G\n...\n",
        "..~.\n.#..\n...G\n",
        "G....\n.###.\n.....\n",
        "#.G\n.~.\n...\n",
    ];
    for text in maps {
        let task = task(ContinuousActionWorld::default(), text);
        let optimum = ContinuousOptimum::solve(&task, None, tight());
        let v = optimum.values();
        for s in task.decision_states() {
            let (value, action) = brute_force_backup(&task, s, v);
            // V* is the fixed point of the brute-force backup ...
            assert!(
                (value - v[s]).abs() <= 1e-9,
                "{text:?} state {s}: {value} vs {}",
                v[s]
            );
            // ... and the closed form's p is the brute-force maximiser's.
            let ours = optimum.policy[s];
            assert_eq!(ours.direction, action.direction, "{text:?} state {s}");
            assert!(
                (ours.p - action.p).abs() <= 2e-3,
                "{text:?} state {s}: {ours:?} vs {action:?}"
            );
            // and its Q is the maximum to 1e-9.
            assert!((task.q_value(s, ours, v) - value).abs() <= 1e-9);
        }
    }
}

#[test]
fn exact_policy_evaluation_of_the_optimal_policy_gives_v_star() {
    let (_, map) = shipped_maps()
        .into_iter()
        .find(|(n, _)| n == "primary.txt")
        .unwrap();
    let task = ContinuousActionWorld::default().compile(&map).unwrap();
    let optimum = ContinuousOptimum::solve(&task, None, tight());
    let evaluated = evaluate_policy(&task, &optimum.policy, tight());
    for (a, b) in evaluated.values.iter().zip(optimum.values()) {
        assert!((a - b).abs() <= 1e-9);
    }
    // A worse policy (every p at 0.9) is worse somewhere, never better.
    let fast: Vec<PAction> = optimum.policy.iter().map(|a| PAction { p: 0.9, ..*a }).collect();
    let worse = evaluate_policy(&task, &fast, tight());
    assert!(
        worse
            .values
            .iter()
            .zip(optimum.values())
            .all(|(w, v)| *w <= v + 1e-9)
    );
    assert!(worse.average_value() < optimum.solution.average_value() - 1e-3);
    // Evaluation matches the Bellman equation of the policy.
    for s in task.decision_states() {
        let q = task.q_value(s, fast[s], &worse.values);
        assert!((q - worse.values[s]).abs() <= 1e-9);
    }
}

#[test]
fn fixed_values_are_held() {
    let task = task(ContinuousActionWorld::default(), "....\n...G\n");
    let mut fixed = vec![None; task.n_states()];
    fixed[0] = Some(-7.0);
    let sol = value_iteration(&task, None, Some(&fixed), tight());
    assert_eq!(sol.values[0], -7.0);
    let free = value_iteration(&task, None, None, tight());
    assert!(sol.values[1] < free.values[1]);
}

#[test]
fn bad_worlds_are_rejected() {
    let map = Map::parse(".G\n", false).unwrap();
    let cases = [(0.0, 0.9), (0.5, 1.2), (0.8, 0.6), (0.4, 0.9), (f64::NAN, 0.9)];
    for (p_min, p_max) in cases {
        let world = ContinuousActionWorld {
            p_min,
            p_max,
            ..ContinuousActionWorld::default()
        };
        let err = world.compile(&map).unwrap_err();
        assert!(
            matches!(
                err,
                ContinuousActionError::PRange(_) | ContinuousActionError::Interval(_)
            ),
            "{err}"
        );
    }
}

use common::random_map;

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 24,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Theorem 1 with continuous actions: learning the primary with the
    /// (finitely many) actions the auxiliary task's continuous optimal
    /// policy uses loses at most `dissimilarity * 2 gamma / (1 - gamma)`,
    /// the OVVs taken from the continuous optima.
    #[test]
    fn theorem1_bound_holds_with_continuous_actions(primary in random_map(6), aux in random_map(6)) {
        let (p, a) = (Map::parse(&primary, true), Map::parse(&aux, true));
        prop_assume!(p.is_ok() && a.is_ok());
        let (p, a) = (p.unwrap(), a.unwrap());
        let world = ContinuousActionWorld::default();
        let (pt, at) = (world.compile(&p).unwrap(), world.compile(&a).unwrap());
        let (po, ao) = (ContinuousOptimum::solve(&pt, None, tight()), ContinuousOptimum::solve(&at, None, tight()));
        // The OVVs' structure (classes, successors) is the discrete world's.
        let grid = GridWorld::default();
        let (pm, _) = grid.compile(&p).unwrap();
        let (am, _) = grid.compile(&a).unwrap();
        let delta = dissimilarity(&pm, po.values(), &am, ao.values()).unwrap();
        let transferred: Vec<PAction> = at.decision_states().iter().map(|&s| ao.policy[s]).collect();
        prop_assume!(!transferred.is_empty());
        let restricted = value_iteration(&pt, Some(&Allowed::actions(&transferred)), None, tight());
        let max_loss = po.values().iter().zip(&restricted.values).map(|(v, w)| v - w).fold(f64::NEG_INFINITY, f64::max);
        prop_assert!(max_loss >= -1e-9, "{max_loss}");
        let bound = theorem1_bound(delta, world.gamma);
        prop_assert!(max_loss <= bound + 1e-6, "loss {max_loss} > bound {bound}\n{primary}\n{aux}");
    }
}

// ------------------------------------------------- learning and transfer

use action_transfer::action_set::ActionSet;
use action_transfer::continuous_actions::{
    ContinuousActionLearning, ContinuousActionSet, Segment, SetOptions, optimal_set, regular_transfer,
    restricted_optimum, union,
};
use action_transfer::learn::{ActionCoding, BestSoFar, QLearning, Task, learning_curve};
use action_transfer::rng::stream;
use action_transfer::transfer::{AuxiliaryRtp, Rtp, learn_auxiliary, rtp_exact};

fn shipped(name: &str) -> ContinuousActionTask {
    let (_, map) = shipped_maps().into_iter().find(|(n, _)| n == name).unwrap();
    ContinuousActionWorld::default().compile(&map).unwrap()
}

#[test]
fn the_learner_approaches_the_continuous_optimum_on_a_small_map() {
    let task = task(ContinuousActionWorld::default(), "....\n.#.G\n....\n");
    let optimum = ContinuousOptimum::solve(&task, None, tight())
        .solution
        .average_value();
    let full = ContinuousActionSet::full(task.world());
    let params = QLearning::paper(4000);
    let learning = ContinuousActionLearning::new(&task, &full, &params.coding).unwrap();
    assert_eq!(learning.action_set().len(), 160);
    let mut rng = stream(1, "small", 0);
    let curve = learning_curve(&learning, learning.action_set(), &params, 500, &mut rng).unwrap();
    let last = *curve.best(BestSoFar::Learned).last().unwrap();
    assert!(last <= optimum + 1e-9, "{last} > optimum {optimum}");
    assert!(
        last >= optimum - 0.1,
        "{last} far below {optimum}: {:?}",
        curve.values
    );
    assert!(curve.values[0] < last - 0.1, "{:?}", curve.values);
}

#[test]
fn a_narrow_set_learns_faster_than_the_full_one_and_is_reproducible() {
    let task = shipped("primary.txt");
    let params = QLearning::paper(3000);
    let o = optimal_set(&task, 0.01, tight()).unwrap();
    let f = ContinuousActionSet::full(task.world());
    let run = |set: &ContinuousActionSet, r: u64| {
        let learning = ContinuousActionLearning::new(&task, set, &params.coding).unwrap();
        let mut rng = stream(7, "narrow", r);
        *learning_curve(&learning, learning.action_set(), &params, 3000, &mut rng)
            .unwrap()
            .best(BestSoFar::Learned)
            .last()
            .unwrap()
    };
    let (o_value, f_value) = (run(&o, 0), run(&f, 0));
    assert!(o_value > f_value + 1.0, "O {o_value} vs F {f_value}");
    assert_eq!(run(&o, 0), o_value);
}

#[test]
fn learner_codings_that_do_not_fit_the_pieces_are_refused() {
    let task = task(ContinuousActionWorld::default(), "...\n..G\n");
    let full = ContinuousActionSet::full(task.world());
    let tabular = ContinuousActionLearning::new(&task, &full, &ActionCoding::Tabular).unwrap_err();
    assert!(tabular.to_string().contains("tile coding"), "{tabular}");
    let learning = ContinuousActionLearning::new(&task, &full, &ActionCoding::default()).unwrap();
    let coarse = QLearning {
        coding: ActionCoding::TileCoded {
            tilings: 4,
            tile_width: 0.08,
        },
        ..QLearning::paper(10)
    };
    let err = learning
        .learner(learning.action_set(), &coarse.check().unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("pieces' width"), "{err}");
    // Tabular over the pieces fits (the auxiliary solver's coding).
    let tab = QLearning::annealed(10).check().unwrap();
    assert!(learning.learner(learning.action_set(), &tab).is_ok());
}

#[test]
fn sets_of_policies_hold_their_actions_with_unit_mass() {
    let task = shipped("primary.txt");
    let optimum = ContinuousOptimum::solve(&task, None, tight());
    for width in [0.0, 0.005, 0.02] {
        let set = ContinuousActionSet::of_policy(&task, &optimum.policy, width).unwrap();
        let total: f64 = set.segments().iter().map(|s| s.mass).sum();
        assert!((total - 1.0).abs() < 1e-12);
        for s in task.decision_states() {
            assert!(set.contains(optimum.policy[s]), "width {width} state {s}");
        }
        let measure: f64 = set.measure().iter().sum();
        assert!(measure <= 2.0 * width * task.decision_states().len() as f64 + 1e-12);
        // Segments are disjoint, by direction then p.
        for w in set.segments().windows(2) {
            assert!(w[0].direction < w[1].direction || w[0].hi <= w[1].lo, "{w:?}");
        }
        // The set's best value on its own task is the optimum.
        let best = restricted_optimum(&task, &set, tight());
        for (a, b) in best.values().iter().zip(optimum.values()) {
            assert!((a - b).abs() <= 1e-9);
        }
    }
    // Width 0 keeps just the points: the finite set of Theorem 1.
    let points = ContinuousActionSet::of_policy(&task, &optimum.policy, 0.0).unwrap();
    assert!(points.segments().iter().all(|s| s.lo == s.hi));
    assert_eq!(points.measure(), [0.0; 4]);
}

#[test]
fn transfer_from_the_corner_map_misleads_and_rtp_repairs_it() {
    let primary = shipped("primary.txt");
    let aux = shipped("aux_a.txt");
    let opt = ContinuousOptimum::solve(&primary, None, tight())
        .solution
        .average_value();
    let t = regular_transfer(&aux, 0.01, tight()).unwrap();
    // Only S and E actions: the corner map's goal is south-east.
    assert_eq!((t.measure()[0], t.measure()[3]), (0.0, 0.0), "{:?}", t.measure());
    let t_best = restricted_optimum(&primary, &t, tight()).solution.average_value();
    assert!(t_best < opt - 1.0, "{t_best} vs {opt}");
    let mut rng = stream(1, "rtp", 0);
    let r = rtp_exact(&aux, &Rtp::paper(), widened(0.01), &mut rng).unwrap();
    assert!(r.measure().iter().all(|&m| m > 0.0), "{:?}", r.measure());
    for s in t.segments() {
        assert!(r.contains(PAction {
            direction: s.direction,
            p: (s.lo + s.hi) / 2.0
        }));
    }
    let r_best = restricted_optimum(&primary, &r, tight()).solution.average_value();
    assert!(r_best > t_best + 1.0 && r_best <= opt + 1e-9, "{r_best}");
    assert_eq!(r.provenance["method"], "rtp");
    // The same stream gives the same set.
    let again = rtp_exact(&aux, &Rtp::paper(), widened(0.01), &mut stream(1, "rtp", 0)).unwrap();
    assert_eq!(again, r);
    // The union over auxiliary tasks holds each of them.
    let c = regular_transfer(&shipped("aux_c.txt"), 0.01, tight()).unwrap();
    let u = union(&[t.clone(), c.clone()]).unwrap();
    for s in t.segments().iter().chain(c.segments()) {
        assert!(u.contains(PAction {
            direction: s.direction,
            p: s.lo
        }));
    }
    let total: f64 = u.segments().iter().map(|s| s.mass).sum();
    assert!((total - 1.0).abs() < 1e-12);
}

#[test]
fn model_free_rtp_runs_inside_the_generic_auxiliary_learner() {
    let aux = task(ContinuousActionWorld::default(), ".....\n..#..\n....G\n");
    let full = ContinuousActionSet::full(aux.world());
    let params = QLearning::annealed(3000);
    let learning = ContinuousActionLearning::new(&aux, &full, &ActionCoding::default()).unwrap();
    let rtp = AuxiliaryRtp {
        rtp: Rtp::paper(),
        clip_targets: false,
    };
    let mut rng = stream(2, "aux", 0);
    let solved = learn_auxiliary(&learning, &params, Some(&rtp), &mut rng, &mut |_| {}).unwrap();
    let regular = learning.continuous_set(&solved.regular, 0.01).unwrap();
    let rtp_set = learning
        .continuous_set(solved.rtp.as_ref().unwrap(), 0.01)
        .unwrap();
    assert_eq!(rtp_set.provenance["method"], "rtp");
    for s in regular.segments() {
        assert!(rtp_set.contains(PAction {
            direction: s.direction,
            p: (s.lo + s.hi) / 2.0
        }));
    }
    // The learned regular set is near-optimal on its own task.
    let opt = ContinuousOptimum::solve(&aux, None, tight())
        .solution
        .average_value();
    let best = restricted_optimum(&aux, &regular, tight())
        .solution
        .average_value();
    assert!(best >= opt - 0.05, "{best} vs {opt}");
    // A set of pieces the task was not learned with is refused.
    let stranger = ActionSet::new(vec![(3, 1.0)], 160).unwrap();
    let narrow = ContinuousActionSet::new(
        (0.5, 0.9),
        vec![Segment {
            direction: 0,
            lo: 0.6,
            hi: 0.605,
            mass: 1.0,
        }],
    )
    .unwrap();
    let narrow = ContinuousActionLearning::new(&aux, &narrow, &ActionCoding::default()).unwrap();
    assert!(narrow.continuous_set(&stranger, 0.01).is_err());
}

#[test]
fn continuous_sets_round_trip_through_json() {
    let task = shipped("aux_b.txt");
    let mut rng = stream(3, "json", 0);
    let set = rtp_exact(&task, &Rtp::paper(), widened(0.01), &mut rng).unwrap();
    let doc = set.to_json();
    assert_eq!(doc["kind"], "continuous");
    let text = serde_json::to_string_pretty(&doc).unwrap();
    let back = ContinuousActionSet::from_json(&serde_json::from_str(&text).unwrap(), task.world()).unwrap();
    assert_eq!(back.segments().len(), set.segments().len());
    for (a, b) in back.segments().iter().zip(set.segments()) {
        assert_eq!((a.direction, a.lo, a.hi), (b.direction, b.lo, b.hi));
        assert!((a.mass - b.mass).abs() < 1e-15);
    }
    assert_eq!(back.provenance, set.provenance);
}

#[test]
fn bad_continuous_sets_are_rejected_with_one_clear_error() {
    let world = ContinuousActionWorld::default();
    let seg = |lo, hi| Segment {
        direction: 1,
        lo,
        hi,
        mass: 1.0,
    };
    let cases: Vec<(Vec<Segment>, &str)> = vec![
        (vec![seg(0.7, 0.6)], "empty interval"),
        (vec![seg(0.0, 0.6)], "outside (0, 1]"),
        (vec![seg(0.6, 1.5)], "outside (0, 1]"),
        (vec![seg(f64::NAN, 0.6)], "outside (0, 1]"),
        (vec![seg(0.3, 0.6)], "leaves the world's range"),
        (vec![], "no intervals"),
        (
            vec![Segment {
                mass: -1.0,
                ..seg(0.6, 0.7)
            }],
            "non-negative",
        ),
    ];
    for (segments, expected) in cases {
        let err = ContinuousActionSet::new((0.5, 0.9), segments.clone()).unwrap_err();
        assert!(err.to_string().contains(expected), "{segments:?}: {err}");
    }
    let task = shipped("primary.txt");
    let policy = ContinuousOptimum::solve(&task, None, tight()).policy;
    for width in [-0.01, f64::NAN, f64::INFINITY] {
        let err = ContinuousActionSet::of_policy(&task, &policy, width).unwrap_err();
        assert!(matches!(err, ContinuousActionError::Width(_)), "{err}");
        assert!(err.to_string().contains("width"), "{err}");
    }
    assert!(optimal_set(&task, -1.0, tight()).is_err());
    // A continuous set read as a discrete one, and the reverse.
    let continuous = ContinuousActionSet::full(&world).to_json();
    let (mdp, _) = world
        .discrete()
        .compile(&Map::parse(".G\n", false).unwrap())
        .unwrap();
    let err = ActionSet::from_json(&continuous, mdp.actions()).unwrap_err();
    assert!(err.to_string().contains("continuous action set"), "{err}");
    let discrete = ActionSet::full(mdp.n_actions()).to_json(mdp.actions());
    let err = ContinuousActionSet::from_json(&discrete, &world).unwrap_err();
    assert!(
        matches!(err, ContinuousActionError::Mismatch(_)) && err.to_string().contains("discrete"),
        "{err}"
    );
    // A set over another range.
    let mut doc = continuous.clone();
    doc["p_range"] = serde_json::json!([0.5, 0.8]);
    let err = ContinuousActionSet::from_json(&doc, &world).unwrap_err();
    assert!(err.to_string().contains("range"), "{err}");
}

// ------------------------------------------------------- the experiment

use action_transfer::continuous_actions::{CONTINUOUS_KEY, ContinuousActionProtocol};
use action_transfer::experiment::{CurveId, MemoryStore, Plan, Protocol, Shard, execute};
use action_transfer::transfer::Solver;

fn experiment(solver: Solver) -> (ContinuousActionProtocol, Plan) {
    let world = ContinuousActionWorld::default();
    let aux_names: Vec<String> = vec!["corner".into(), "west".into()];
    let protocol = ContinuousActionProtocol {
        primary: task(world, "....\n.#..\n...G\n"),
        auxiliary: vec![
            task(world, "....\n....\n...G\n"),
            task(world, "G...\n....\n....\n"),
        ],
        sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
        aux_names: aux_names.clone(),
        learner: QLearning::paper(60),
        solver,
        auxiliary_learner: QLearning::annealed(300),
        rtp: AuxiliaryRtp {
            rtp: Rtp::paper(),
            clip_targets: false,
        },
        width: 0.01,
        seed: 3,
        checkpoint_every: 20,
        readmit: Default::default(),
    };
    let plan = Plan {
        aux_names,
        random_subset: true,
        readmit: true,
        runs: 3,
    };
    (protocol, plan)
}

#[test]
fn the_continuous_action_protocol_runs_through_the_experiment_runner() {
    for solver in [Solver::Exact, Solver::QLearning] {
        let (protocol, plan) = experiment(solver);
        let store = MemoryStore::new();
        assert!(execute(&plan, &protocol, &store, None, &()).unwrap());
        for curve in plan.curves() {
            assert_eq!(store.runs(curve).len(), 3, "{curve:?}");
            let stored = store.set(curve).unwrap();
            // Every transferred set is stored with its continuous set, and
            // reads back as the same typed set.
            if !matches!(curve, CurveId::Full | CurveId::RandomSubset(_)) {
                assert!(stored.provenance.contains_key(CONTINUOUS_KEY), "{curve:?}");
            }
            let set = protocol.read_stored(stored.clone()).unwrap();
            assert_eq!(
                set.continuous.is_some(),
                stored.provenance.contains_key(CONTINUOUS_KEY)
            );
            // Stored again, the pieces are the same (the continuous set's
            // densities are read back normalised, so equal to about 1e-16).
            let again = protocol.to_stored(&set);
            assert_eq!(
                (again.actions(), again.relevance()),
                (stored.actions(), stored.relevance()),
                "{curve:?}"
            );
            // Its pieces are those of its continuous set.
            let continuous = protocol.continuous_set(&set).unwrap();
            assert_eq!(
                protocol.curve_set(continuous).unwrap().pieces.actions(),
                set.pieces.actions(),
                "{curve:?}"
            );
        }
        // A run recomputed alone equals the stored one.
        let set = protocol.read_stored(store.set(CurveId::Rtp(0)).unwrap()).unwrap();
        let again = protocol.primary_run(CurveId::Rtp(0), &set, 1).unwrap();
        assert_eq!(again, store.runs(CurveId::Rtp(0))[1]);
        // The corner map's regular set has no N or W pieces; RTP's has all four.
        let regular = protocol
            .read_stored(store.set(CurveId::Regular(0)).unwrap())
            .unwrap();
        let corner = protocol.continuous_set(&regular).unwrap();
        let rtp = protocol.continuous_set(&set).unwrap();
        if solver == Solver::Exact {
            assert_eq!((corner.measure()[0], corner.measure()[3]), (0.0, 0.0));
            assert!(rtp.measure().iter().all(|&m| m > 0.0), "{:?}", rtp.measure());
        }
        // Shards make the whole.
        let sharded = MemoryStore::new();
        assert!(
            !execute(
                &plan,
                &protocol,
                &sharded,
                Some(Shard { index: 0, count: 2 }),
                &()
            )
            .unwrap()
        );
        assert!(
            execute(
                &plan,
                &protocol,
                &sharded,
                Some(Shard { index: 1, count: 2 }),
                &()
            )
            .unwrap()
        );
        for curve in plan.curves() {
            assert_eq!(sharded.runs(curve), store.runs(curve), "{curve:?}");
        }
    }
    // A stored set whose pieces disagree with its continuous set is refused.
    let (protocol, _) = experiment(Solver::Exact);
    let own = protocol.to_stored(&protocol.own_set().unwrap());
    let mut tampered = ActionSet::new(vec![(0, 1.0)], protocol.full_set().pieces.len()).unwrap();
    tampered.provenance = own.provenance;
    let err = protocol.read_stored(tampered).unwrap_err();
    assert!(err.to_string().contains("pieces"), "{err}");
}
