//! Truly continuous actions (issue 11): the exact side against the discrete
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

fn maps_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../maps/"))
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

fn random_map(max_side: usize) -> impl Strategy<Value = String> {
    (3usize..=max_side, 3usize..=max_side)
        .prop_flat_map(|(rows, cols)| {
            let cell = prop_oneof![6 => Just('.'), 2 => Just('#'), 1 => Just('~')];
            (
                Just(rows),
                Just(cols),
                proptest::collection::vec(cell, rows * cols),
                0..rows * cols,
            )
        })
        .prop_map(|(rows, cols, mut cells, goal)| {
            cells[goal] = 'G';
            let mut text = String::new();
            for r in 0..rows {
                text.extend(&cells[r * cols..(r + 1) * cols]);
                text.push('\n');
            }
            text
        })
}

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
