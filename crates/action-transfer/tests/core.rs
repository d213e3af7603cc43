//! End-to-end properties of the library: compiled grid worlds, exact solution
//! against values worked out by hand, Theorem 1 on random maps, map errors,
//! the JSON MDP format and action sets.

use std::path::PathBuf;
use std::sync::OnceLock;

use action_transfer::action_set::{ActionSet, ActionSetError};
use action_transfer::error::MdpError;
use action_transfer::gridworld::{CellKind, GridLayout, GridWorld, Map, MapError, Position};
use action_transfer::mdp::FiniteMdp;
use action_transfer::problem::{Problem, ProblemError};
use action_transfer::solve::{
    OptimalSolution, Restriction, SolveOptions, TIE_TOLERANCE, evaluate_policy, greedy_policy,
    value_iteration,
};
use action_transfer::transfer::{dissimilarity, theorem1_bound, transfer_loss};
use proptest::prelude::*;

mod common;

const GAMMA: f64 = 0.95;

// ---------------------------------------------------------------- helpers

fn maps_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/maps/"))
}

fn read_map(name: &str) -> String {
    let path = maps_dir().join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// Every shipped map, by file name, sorted.
fn shipped_maps() -> Vec<(String, String)> {
    let mut names: Vec<String> = std::fs::read_dir(maps_dir())
        .expect("the maps folder")
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".txt"))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let text = read_map(&n);
            (n, text)
        })
        .collect()
}

fn compile(text: &str, allow_unreachable: bool) -> (FiniteMdp, GridLayout) {
    let map = Map::parse(text, allow_unreachable).unwrap_or_else(|e| panic!("{text:?}: {e}"));
    GridWorld::default().compile(&map).expect("a valid map compiles")
}

/// The shipped primary map, compiled and solved once for all tests (solving
/// it takes a second in debug builds).
fn primary() -> &'static (FiniteMdp, GridLayout, OptimalSolution) {
    static PRIMARY: OnceLock<(FiniteMdp, GridLayout, OptimalSolution)> = OnceLock::new();
    PRIMARY.get_or_init(|| {
        let (mdp, layout) = compile(&read_map("primary.txt"), false);
        let optimal = solve(&mdp);
        (mdp, layout, optimal)
    })
}

fn solve(mdp: &FiniteMdp) -> OptimalSolution {
    let optimal = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default());
    assert!(optimal.solution.converged, "value iteration did not converge");
    optimal
}

/// The 41 values of p, computed independently of the library: 0.50, ..., 0.90.
fn p_values() -> Vec<f64> {
    (50..=90).map(|k| k as f64 / 100.0).collect()
}

/// `(argmax p, max value)` of `f` over the 41 values of p.
fn best_p(f: impl Fn(f64) -> f64) -> (f64, f64) {
    let mut best = (f64::NAN, f64::NEG_INFINITY);
    for p in p_values() {
        let v = f(p);
        if v > best.1 {
            best = (p, v);
        }
    }
    best
}

fn label(mdp: &FiniteMdp, a: usize) -> &str {
    &mdp.actions().get(a).label
}

fn pos(line: usize, column: usize) -> Position {
    Position { line, column }
}

// ------------------------------------------------ 1. compiled shipped maps

#[test]
fn shipped_maps_compile_to_stochastic_rows_and_class_rewards() {
    let maps = shipped_maps();
    assert!(
        maps.len() >= 5,
        "expected primary and four auxiliary maps, found {maps:?}"
    );
    for (name, text) in &maps {
        let (mdp, layout) = compile(text, false);
        let n = mdp.n_states();
        assert_eq!(mdp.n_actions(), 164, "{name}");
        assert_eq!(mdp.gamma(), GAMMA, "{name}");
        assert_eq!(
            n,
            text.chars().filter(|c| matches!(c, '.' | '~' | 'G')).count(),
            "{name}"
        );
        for s in 0..n {
            let kind = layout.kind_of(s);
            for a in 0..mdp.n_actions() {
                let row = mdp.transition_row(s, a);
                assert!(!row.is_empty(), "{name}: state {s} action {a} has an empty row");
                for &(next, p) in &row {
                    assert!(next < n, "{name}: state {s} action {a} leads to {next}");
                    assert!(p >= 0.0 && p.is_finite(), "{name}: state {s} action {a}: {row:?}");
                }
                let total: f64 = row.iter().map(|&(_, p)| p).sum();
                assert!(
                    (total - 1.0).abs() <= 1e-12,
                    "{name}: state {s} action {a} sums to {total}"
                );
                let p = mdp.actions().get(a).param.expect("grid actions have p");
                let expected = match kind {
                    CellKind::Empty => -p * p,
                    CellKind::Goal => 0.5,
                    CellKind::Quicksand => -0.5,
                    CellKind::Wall => panic!("{name}: a wall is a state"),
                };
                assert_eq!(mdp.reward(s, a), expected, "{name}: R(state {s} {kind:?}, {a})");
                if kind != CellKind::Empty {
                    assert_eq!(row, vec![(s, 1.0)], "{name}: {kind:?} cells are absorbing");
                }
            }
        }
    }
}

#[test]
fn action_space_is_four_directions_times_41_p_values() {
    let space = GridWorld::default().action_space();
    assert_eq!(space.len(), 164);
    let ps = p_values();
    for (d, dir) in ["N", "S", "E", "W"].iter().enumerate() {
        for (i, p) in ps.iter().enumerate() {
            let a = GridWorld::default().action_index(d, i);
            let action = space.get(a);
            assert_eq!(action.label, format!("{dir}{p:.2}"));
            assert_eq!(space.group_name(a), *dir);
            assert!((action.param.unwrap() - p).abs() < 1e-12);
            assert_eq!(space.find(&action.label), Some(a));
        }
    }
}

#[test]
fn interior_cell_row_matches_the_spec_by_hand() {
    // The centre of a 3x3 map has four free neighbours; (NORTH, 0.7) gives
    // N 0.7, E and W (0.7 - 0.5) / 8 = 0.025 each, STAY (9 - 7) / 8 = 0.25.
    let (mdp, layout) = compile("...\n...\n..G\n", false);
    let at = |r, c| layout.state_at(r, c).unwrap();
    let centre = at(1, 1);
    let a = mdp.actions().find("N0.70").unwrap();
    let mut expected = vec![
        (at(0, 1), 0.7),
        (at(1, 2), 0.025),
        (at(1, 0), 0.025),
        (centre, 0.25),
    ];
    expected.sort_by_key(|&(s, _)| s);
    let row = mdp.transition_row(centre, a);
    assert_eq!(row.len(), 4, "{row:?}");
    for ((s, p), (t, q)) in row.iter().zip(&expected) {
        assert_eq!(s, t, "{row:?}");
        assert!((p - q).abs() < 1e-12, "{row:?}");
    }
    // (WEST, 0.9) from the north-west corner: WEST and NORTH are off the
    // grid, so the agent stays with 0.9 + 0.05 + (9 - 9) / 8 = 0.95 and goes
    // SOUTH with 0.05.
    let corner = at(0, 0);
    let a = mdp.actions().find("W0.90").unwrap();
    let row = mdp.transition_row(corner, a);
    assert_eq!(row.len(), 2, "{row:?}");
    assert_eq!(row[0].0, corner);
    assert!((row[0].1 - 0.95).abs() < 1e-12, "{row:?}");
    assert_eq!(row[1].0, at(1, 0));
    assert!((row[1].1 - 0.05).abs() < 1e-12, "{row:?}");
}

// ---------------------------------------------------- 2. solved by hand

/// V of the empty cell of `.G` under (EAST, p): the EAST outcome reaches the
/// goal (V = 10); NORTH, SOUTH and STAY stay put (grid edges); WEST has
/// probability 0. So V = -p^2 + 0.95 (10 p + (1 - p) V).
fn next_to_goal(p: f64) -> f64 {
    (-p * p + 9.5 * p) / (1.0 - GAMMA * (1.0 - p))
}

#[test]
fn corridor_next_to_the_goal_by_hand() {
    let (p_star, v_star) = best_p(next_to_goal);
    // The maximiser is strict by more than the tie tolerance, so the policy is
    // determined.
    for p in p_values() {
        if p != p_star {
            assert!(
                next_to_goal(p) < v_star - 1e-7,
                "p = {p} nearly ties p* = {p_star}"
            );
        }
    }
    assert!(
        (p_star - 0.66).abs() < 1e-12,
        "hand computation gives p* = 0.66, found {p_star}"
    );

    let (mdp, layout) = compile(".G", false);
    let optimal = solve(&mdp);
    let (cell, goal) = (layout.state_at(0, 0).unwrap(), layout.state_at(0, 1).unwrap());
    assert!(
        (optimal.values()[cell] - v_star).abs() < 1e-8,
        "{} vs {v_star}",
        optimal.values()[cell]
    );
    assert!((optimal.values()[goal] - 10.0).abs() < 1e-8);
    assert_eq!(label(&mdp, optimal.policy[cell]), format!("E{p_star:.2}"));

    // A quicksand cell to the west changes nothing for (EAST, p) (WEST has
    // probability 0), and its own value is -0.5 / (1 - 0.95) = -10.
    let (mdp, layout) = compile("~.G", false);
    let optimal = solve(&mdp);
    let at = |c| layout.state_at(0, c).unwrap();
    assert!(
        (optimal.values()[at(0)] + 10.0).abs() < 1e-8,
        "{:?}",
        optimal.values()
    );
    assert!(
        (optimal.values()[at(1)] - v_star).abs() < 1e-8,
        "{:?}",
        optimal.values()
    );
    assert!(
        (optimal.values()[at(2)] - 10.0).abs() < 1e-8,
        "{:?}",
        optimal.values()
    );
    assert_eq!(label(&mdp, optimal.policy[at(1)]), format!("E{p_star:.2}"));
}

#[test]
fn corridor_two_cells_from_the_goal_by_hand() {
    // `..G`: the middle cell is the `.G` case. From the first cell, (EAST, p)
    // reaches the middle cell with p and otherwise stays, so
    // V1 = max_p (-p^2 + 0.95 p V2) / (1 - 0.95 (1 - p)).
    let (p2, v2) = best_p(next_to_goal);
    let (p1, v1) = best_p(|p| (-p * p + GAMMA * p * v2) / (1.0 - GAMMA * (1.0 - p)));
    let (mdp, layout) = compile("..G\n", false);
    let optimal = solve(&mdp);
    let at = |c| layout.state_at(0, c).unwrap();
    assert!(
        (optimal.values()[at(0)] - v1).abs() < 1e-8,
        "{} vs {v1}",
        optimal.values()[at(0)]
    );
    assert!(
        (optimal.values()[at(1)] - v2).abs() < 1e-8,
        "{} vs {v2}",
        optimal.values()[at(1)]
    );
    assert_eq!(label(&mdp, optimal.policy[at(0)]), format!("E{p1:.2}"));
    assert_eq!(label(&mdp, optimal.policy[at(1)]), format!("E{p2:.2}"));
    // Farther from the goal the optimal action is no faster.
    assert!(p1 <= p2);
}

#[test]
fn walled_in_cell_by_hand() {
    // `.#G`: the empty cell can never move, so the best is the cheapest
    // action, p = 0.5, forever: V = -0.25 / (1 - 0.95) = -5. All four
    // directions at p = 0.5 tie; the tie rule picks N.
    assert!(matches!(
        Map::parse(".#G", false),
        Err(MapError::Unreachable { .. })
    ));
    let (mdp, layout) = compile(".#G", true);
    let optimal = solve(&mdp);
    let cell = layout.state_at(0, 0).unwrap();
    assert!(
        (optimal.values()[cell] + 5.0).abs() < 1e-8,
        "{}",
        optimal.values()[cell]
    );
    assert_eq!(label(&mdp, optimal.policy[cell]), "N0.50");
    assert!(
        mdp.is_decision_state(cell),
        "rewards differ across actions, so the choice matters"
    );
}

#[test]
fn policy_evaluation_by_hand() {
    // `.G` under (EAST, p) for every p: V(p) of `next_to_goal`. Under
    // (WEST, 0.5) the cell never moves: -0.25 / 0.05 = -5.
    let (mdp, layout) = compile(".G", false);
    let (cell, goal) = (layout.state_at(0, 0).unwrap(), layout.state_at(0, 1).unwrap());
    for p in p_values() {
        let east = mdp.actions().find(&format!("E{p:.2}")).unwrap();
        let mut policy = vec![0; mdp.n_states()];
        policy[cell] = east;
        let sol = evaluate_policy(&mdp, &policy, None, SolveOptions::default());
        assert!(sol.converged);
        assert!(
            (sol.values[cell] - next_to_goal(p)).abs() < 1e-8,
            "p = {p}: {:?}",
            sol.values
        );
        assert!((sol.values[goal] - 10.0).abs() < 1e-8);
    }
    let mut policy = vec![0; mdp.n_states()];
    policy[cell] = mdp.actions().find("W0.50").unwrap();
    let sol = evaluate_policy(&mdp, &policy, Some(&[3.0, 3.0]), SolveOptions::default());
    assert!((sol.values[cell] + 5.0).abs() < 1e-8, "{:?}", sol.values);
}

#[test]
fn evaluating_the_optimal_policy_gives_v_star() {
    let (mdp, _, optimal) = primary();
    let sol = evaluate_policy(mdp, &optimal.policy, None, SolveOptions::default());
    assert!(sol.converged);
    for (s, (v, w)) in optimal.values().iter().zip(&sol.values).enumerate() {
        assert!((v - w).abs() < 1e-8, "state {s}: {v} vs {w}");
    }
    // Warm-started from V*, it stays there.
    let warm = evaluate_policy(
        mdp,
        &optimal.policy,
        Some(optimal.values()),
        SolveOptions::default(),
    );
    assert!(warm.sweeps <= sol.sweeps);
    for (v, w) in optimal.values().iter().zip(&warm.values) {
        assert!((v - w).abs() < 1e-8);
    }
}

#[test]
fn fixed_values_are_held_by_hand() {
    // `.G` with the goal held at 0: moving costs -p^2 and reaching the goal
    // is worth nothing, so V = max_p -p^2 / (1 - 0.95 (1 - p)) is at p = 0.5:
    // -0.25 / 0.525 = -10/21.
    let (mdp, layout) = compile(".G", false);
    let (cell, goal) = (layout.state_at(0, 0).unwrap(), layout.state_at(0, 1).unwrap());
    let mut fixed = vec![None; mdp.n_states()];
    fixed[goal] = Some(0.0);
    let restriction = Restriction {
        actions: None,
        fixed: Some(&fixed),
    };
    let sol = value_iteration(&mdp, restriction, SolveOptions::default());
    assert_eq!(sol.values[goal], 0.0);
    assert!((sol.values[cell] + 10.0 / 21.0).abs() < 1e-8, "{:?}", sol.values);
    let (_, best) = best_p(|p| -p * p / (1.0 - GAMMA * (1.0 - p)));
    assert!((best + 10.0 / 21.0).abs() < 1e-12);
}

// ------------------------------------------ 3. restriction to the full set

#[test]
fn restricting_to_the_full_action_set_changes_nothing() {
    let (mdp, _, free) = primary();
    let all: Vec<usize> = (0..mdp.n_actions()).collect();
    let restriction = Restriction {
        actions: Some(&all),
        fixed: None,
    };
    let restricted = OptimalSolution::solve(mdp, restriction, SolveOptions::default());
    assert!(restricted.solution.converged);
    assert_eq!(restricted.values().len(), free.values().len());
    for (s, (v, w)) in free.values().iter().zip(restricted.values()).enumerate() {
        assert!((v - w).abs() <= 1e-12, "state {s}: {v} vs {w}");
    }
    assert_eq!(free.policy, restricted.policy);
    // The greedy policy over an explicit full set is the unrestricted one.
    assert_eq!(
        greedy_policy(mdp, free.values(), Some(&all), TIE_TOLERANCE),
        free.policy
    );
    assert_eq!(
        greedy_policy(mdp, free.values(), None, TIE_TOLERANCE),
        free.policy
    );
}

// --------------------------------------------------------- 4. Theorem 1

use common::random_map;

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 24,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn theorem1_bound_holds_on_random_pairs(primary in random_map(6), aux in random_map(6)) {
        let (p, a) = (Map::parse(&primary, true), Map::parse(&aux, true));
        prop_assume!(p.is_ok() && a.is_ok());
        let (p, a) = (p.unwrap(), a.unwrap());
        let world = GridWorld::default();
        let (p, _) = world.compile(&p).unwrap();
        let (a, _) = world.compile(&a).unwrap();
        let loss = transfer_loss(&p, &a, SolveOptions::default()).unwrap();
        prop_assert!(loss.dissimilarity >= 0.0, "{loss:?}");
        if loss.dissimilarity.is_finite() {
            let bound = theorem1_bound(loss.dissimilarity, GAMMA);
            prop_assert!((loss.bound - bound).abs() <= 1e-9 * bound.max(1.0), "{loss:?}");
        } else {
            // The auxiliary task has no empty cell to match the primary's.
            prop_assert!(loss.bound.is_infinite(), "{loss:?}");
        }
        prop_assert!(loss.max_loss <= loss.bound + 1e-6, "{loss:?}\n{primary}\n{aux}");
        prop_assert!(loss.mean_loss <= loss.max_loss + 1e-12, "{loss:?}");
        prop_assert!(loss.mean_loss >= -1e-9, "{loss:?}");
        prop_assert!(loss.transferred_actions >= 1);
    }

    #[test]
    fn random_maps_have_stochastic_rows(text in random_map(6)) {
        let (mdp, _) = compile(&text, true);
        for s in 0..mdp.n_states() {
            for a in 0..mdp.n_actions() {
                let total: f64 = mdp.transition_row(s, a).iter().map(|&(_, p)| p).sum();
                prop_assert!((total - 1.0).abs() <= 1e-12);
            }
        }
    }
}

#[test]
fn theorem1_bound_is_38_times_dissimilarity() {
    assert!((theorem1_bound(1.0, GAMMA) - 2.0 * 0.95 / 0.05).abs() < 1e-9);
    assert_eq!(theorem1_bound(0.0, GAMMA), 0.0);
}

#[test]
fn transfer_from_the_task_itself_loses_nothing() {
    let text = "......\n.#..~.\n.#....\n...#G.\n~.....\n";
    let (mdp, _) = compile(text, false);
    let loss = transfer_loss(&mdp, &mdp, SolveOptions::default()).unwrap();
    assert_eq!(loss.dissimilarity, 0.0, "{loss:?}");
    assert_eq!(loss.bound, 0.0, "{loss:?}");
    assert!(loss.max_loss.abs() <= 1e-8, "{loss:?}");
    assert!(loss.mean_loss.abs() <= 1e-8, "{loss:?}");
    let own = ActionSet::of_policy(&mdp, &solve(&mdp).policy);
    assert_eq!(loss.transferred_actions, own.len());
}

#[test]
fn mirrored_corridor_transfer_by_hand() {
    // Primary `.G`, auxiliary `G.`. Each has one empty cell with V* = v (the
    // `.G` case). OVVs over [NORTH, SOUTH, EAST, WEST, STAY]: primary
    // [v, v, 10, v, v], auxiliary [v, v, v, 10, v], so the dissimilarity is
    // sqrt(2) (10 - v). The transferred set is {W p*}; in the primary it
    // never moves the agent, so the restricted value is -p*^2 / 0.05 and the
    // loss there is v + p*^2 / 0.05 (0 at the goal; the mean is half that).
    let (p_star, v) = best_p(next_to_goal);
    let (primary, _) = compile(".G", false);
    let (aux, _) = compile("G.", false);
    let loss = transfer_loss(&primary, &aux, SolveOptions::default()).unwrap();
    let d = 2f64.sqrt() * (10.0 - v);
    assert!((loss.dissimilarity - d).abs() < 1e-8, "{loss:?} vs {d}");
    assert!((loss.bound - d * 2.0 * 0.95 / 0.05).abs() < 1e-6, "{loss:?}");
    let max = v + p_star * p_star / 0.05;
    assert!((loss.max_loss - max).abs() < 1e-8, "{loss:?} vs {max}");
    assert!((loss.mean_loss - max / 2.0).abs() < 1e-8, "{loss:?}");
    assert_eq!(loss.transferred_actions, 1);
    assert!(loss.max_loss <= loss.bound);
    // The same by the parts.
    let (a, b) = (solve(&primary), solve(&aux));
    let direct = dissimilarity(&primary, a.values(), &aux, b.values()).unwrap();
    assert!((direct - d).abs() < 1e-8);
    // Dissimilarity is not symmetric in general, but here it is.
    let back = dissimilarity(&aux, b.values(), &primary, a.values()).unwrap();
    assert!((back - d).abs() < 1e-8);
}

#[test]
fn dissimilarity_needs_structure() {
    let problem = Problem::from_json(&two_state_json("[[1, 0.5], [0, 0.5]]")).unwrap();
    let optimal = solve(&problem.mdp);
    assert!(dissimilarity(&problem.mdp, optimal.values(), &problem.mdp, optimal.values()).is_err());
    assert!(transfer_loss(&problem.mdp, &problem.mdp, SolveOptions::default()).is_err());
}

// ------------------------------------------------------- 5. map errors

#[test]
fn unknown_character_is_reported_at_its_line_and_column() {
    assert_eq!(
        Map::parse("..G\n.x.\n", false),
        Err(MapError::UnknownCharacter {
            at: pos(2, 2),
            found: 'x'
        })
    );
    let err = Map::parse("..G\n.x.\n", false).unwrap_err();
    assert!(err.to_string().starts_with("2:2:"), "{err}");
    // Columns count characters, not bytes.
    assert_eq!(
        Map::parse("é.G\n..ü\n", false),
        Err(MapError::UnknownCharacter {
            at: pos(1, 1),
            found: 'é'
        })
    );
    assert_eq!(
        Map::parse(".G.\n..ü\n", false),
        Err(MapError::UnknownCharacter {
            at: pos(2, 3),
            found: 'ü'
        })
    );
    // A space is not a cell.
    assert_eq!(
        Map::parse("..G \n", false),
        Err(MapError::UnknownCharacter {
            at: pos(1, 4),
            found: ' '
        })
    );
}

#[test]
fn ragged_rows_are_reported() {
    assert_eq!(
        Map::parse("..G\n..\n...\n", false),
        Err(MapError::Ragged {
            at: pos(2, 3),
            expected: 3,
            found: 2
        })
    );
    assert_eq!(
        Map::parse("..G\n...\n....\n", false),
        Err(MapError::Ragged {
            at: pos(3, 4),
            expected: 3,
            found: 4
        })
    );
    // A blank line inside the map is a row of length 0.
    assert_eq!(
        Map::parse("..G\n\n...\n", false),
        Err(MapError::Ragged {
            at: pos(2, 1),
            expected: 3,
            found: 0
        })
    );
    let err = Map::parse("..G\n..\n", false).unwrap_err();
    assert!(err.to_string().starts_with("2:3:"), "{err}");
}

#[test]
fn empty_maps_are_rejected() {
    for text in ["", "\n", "\n\n", "\r\n"] {
        assert_eq!(Map::parse(text, false), Err(MapError::Empty), "{text:?}");
        assert_eq!(Map::parse(text, true), Err(MapError::Empty), "{text:?}");
    }
}

#[test]
fn goal_count_must_be_one() {
    assert_eq!(Map::parse("...\n.#.\n", false), Err(MapError::NoGoal));
    assert_eq!(Map::parse("~~\n", true), Err(MapError::NoGoal));
    assert_eq!(
        Map::parse("G.\n.G\n", false),
        Err(MapError::SeveralGoals {
            first: pos(1, 1),
            second: pos(2, 2)
        })
    );
    let err = Map::parse("G.\n.G\n", false).unwrap_err();
    assert!(err.to_string().starts_with("2:2:"), "{err}");
}

#[test]
fn walled_off_cells_are_unreachable() {
    let text = ".G.\n###\n#.#\n";
    assert_eq!(
        Map::parse(text, false),
        Err(MapError::Unreachable {
            cells: vec![pos(3, 2)]
        })
    );
    let err = Map::parse(text, false).unwrap_err();
    assert!(err.to_string().starts_with("3:2:"), "{err}");
    let map = Map::parse(text, true).expect("accepted with allow_unreachable");
    assert_eq!((map.rows(), map.cols()), (3, 3));
    assert_eq!(map.cell(2, 1), CellKind::Empty);

    // Quicksand is absorbing, so a cell reachable only through it is
    // stranded; all such cells are listed in reading order.
    assert_eq!(
        Map::parse("G~..\n##.#\n", false),
        Err(MapError::Unreachable {
            cells: vec![pos(1, 3), pos(1, 4), pos(2, 3)]
        })
    );
    // A detour around the quicksand is a path.
    assert!(Map::parse("G~.\n...\n", false).is_ok());
}

#[test]
fn crlf_and_trailing_blank_lines_are_accepted() {
    let a = Map::parse("..G\r\n.#.\r\n\r\n\n", false).unwrap();
    let b = Map::parse("..G\n.#.", false).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.to_string(), "..G\n.#.\n");
}

// ------------------------------------------------------- 6. JSON MDPs

#[test]
fn json_round_trip_preserves_the_solution() {
    let world = GridWorld::default();
    let original = Problem::from_map(&read_map("primary.txt"), false, &world).unwrap();
    let text = serde_json::to_string(&original.to_document()).unwrap();
    let loaded = Problem::from_json(&text).unwrap();
    assert_eq!(loaded.mdp.n_states(), original.mdp.n_states());
    assert_eq!(loaded.mdp.actions(), original.mdp.actions());
    assert_eq!(loaded.mdp.gamma(), original.mdp.gamma());
    assert_eq!(loaded.layout, original.layout);
    for s in 0..original.mdp.n_states() {
        for a in (0..original.mdp.n_actions()).step_by(7) {
            // serde_json's default float parser may be off by one ulp, so the
            // round trip is exact only to rounding.
            let (x, y) = (loaded.mdp.transition_row(s, a), original.mdp.transition_row(s, a));
            assert_eq!(x.len(), y.len(), "state {s} action {a}: {x:?} vs {y:?}");
            for (&(i, p), &(j, q)) in x.iter().zip(&y) {
                assert!(
                    i == j && (p - q).abs() <= 1e-15,
                    "state {s} action {a}: {x:?} vs {y:?}"
                );
            }
            assert!((loaded.mdp.reward(s, a) - original.mdp.reward(s, a)).abs() <= 1e-15);
        }
    }
    let (a, b) = (&primary().2, solve(&loaded.mdp));
    for (s, (v, w)) in a.values().iter().zip(b.values()).enumerate() {
        assert!((v - w).abs() <= 1e-12, "state {s}: {v} vs {w}");
    }
    assert_eq!(a.policy, b.policy);
    // Through `Problem::parse` too (JSON is recognised by its leading brace).
    let parsed = Problem::parse(&format!("  \n{text}"), false, &world).unwrap();
    assert_eq!(parsed.mdp.n_states(), original.mdp.n_states());
}

#[test]
fn json_without_structure_solves_like_the_map() {
    // The explicit transitions alone (a sparse MDP) give the same V* and pi*.
    let world = GridWorld::default();
    let original = Problem::from_map("....\n.#~.\n...G\n", false, &world).unwrap();
    let mut doc = original.to_document();
    doc.structure = None;
    let loaded = Problem::from_json(&serde_json::to_string(&doc).unwrap()).unwrap();
    assert!(loaded.mdp.factored().is_none());
    let (a, b) = (solve(&original.mdp), solve(&loaded.mdp));
    for (s, (v, w)) in a.values().iter().zip(b.values()).enumerate() {
        assert!((v - w).abs() <= 1e-8, "state {s}: {v} vs {w}");
    }
    assert_eq!(a.policy, b.policy);
    assert_eq!(loaded.mdp.decision_states(), original.mdp.decision_states());
}

/// Two states, actions `stay` and `go`. In state 0, `stay` earns 0 and stays;
/// `go` costs 1 and reaches state 1 with probability 0.5 (the row lists the
/// move as two halves, which must be merged). State 1 is absorbing with
/// reward 1 whatever the action. `go_row` is P(.|0, go).
fn two_state_json(go_row: &str) -> String {
    format!(
        r#"{{
  "gamma": 0.9,
  "actions": [{{"label": "stay"}}, {{"label": "go"}}],
  "transitions": [
    [[[0, 1.0]], {go_row}],
    [[[1, 1.0]], [[1, 1.0]]]
  ],
  "rewards": [[0.0, -1.0], [1.0, 1.0]]
}}"#
    )
}

#[test]
fn hand_written_sparse_json_mdp_by_hand() {
    // V(1) = 1 / (1 - 0.9) = 10. In state 0, `stay` forever is worth 0;
    // `go` is worth V = -1 + 0.9 (0.5 * 10 + 0.5 V), so V = 3.5 / 0.55 = 70/11.
    let problem = Problem::from_json(&two_state_json("[[1, 0.25], [0, 0.5], [1, 0.25]]")).unwrap();
    let mdp = &problem.mdp;
    assert!(problem.layout.is_none());
    assert!(mdp.factored().is_none());
    assert_eq!((mdp.n_states(), mdp.n_actions()), (2, 2));
    assert_eq!(mdp.transition_row(0, 1), vec![(0, 0.5), (1, 0.5)]);
    let optimal = solve(mdp);
    assert!(
        (optimal.values()[0] - 70.0 / 11.0).abs() < 1e-8,
        "{:?}",
        optimal.values()
    );
    assert!(
        (optimal.values()[1] - 10.0).abs() < 1e-8,
        "{:?}",
        optimal.values()
    );
    assert_eq!(label(mdp, optimal.policy[0]), "go");
    // State 1 is indifferent, so the optimal action set is {go} alone.
    assert!(mdp.is_decision_state(0) && !mdp.is_decision_state(1));
    let set = ActionSet::of_policy(mdp, &optimal.policy);
    assert_eq!(set.actions(), &[mdp.actions().find("go").unwrap()]);
    assert_eq!(set.relevance(), &[1.0]);
    let (lo, hi) = mdp.value_range();
    assert!((lo + 10.0).abs() < 1e-9 && (hi - 10.0).abs() < 1e-9, "{lo} {hi}");
}

#[test]
fn json_row_that_does_not_sum_to_one_is_rejected() {
    let err = Problem::from_json(&two_state_json("[[1, 0.4], [0, 0.5]]")).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, ProblemError::Mdp(MdpError::Probability(_))),
        "{err:?}"
    );
    assert!(text.contains("state 0"), "{text}");
    assert!(text.contains("action 1"), "{text}");
    assert!(text.contains("0.9"), "{text}");
    // Negative entries and out-of-range successors are rejected too.
    let err = Problem::from_json(&two_state_json("[[1, 1.5], [0, -0.5]]")).unwrap_err();
    assert!(
        matches!(err, ProblemError::Mdp(MdpError::Probability(_))),
        "{err:?}"
    );
    let err = Problem::from_json(&two_state_json("[[2, 1.0]]")).unwrap_err();
    assert!(matches!(err, ProblemError::Mdp(MdpError::Shape(_))), "{err:?}");
    // And gamma outside [0, 1).
    let text = two_state_json("[[1, 1.0]]").replace("0.9,", "1.0,");
    let err = Problem::from_json(&text).unwrap_err();
    assert!(
        matches!(err, ProblemError::Mdp(MdpError::Gamma(g)) if g == 1.0),
        "{err:?}"
    );
}

// ------------------------------------------------------- 7. action sets

#[test]
fn action_set_of_policy_leaves_out_indifferent_states() {
    // `~.G`: only the empty cell counts; the goal and quicksand would add the
    // tie rule's N0.50 with relevance 1/3 each if they were counted.
    let (mdp, layout) = compile("~.G", false);
    let optimal = solve(&mdp);
    for s in 0..mdp.n_states() {
        assert_eq!(mdp.is_decision_state(s), layout.kind_of(s) == CellKind::Empty);
    }
    let set = ActionSet::of_policy(&mdp, &optimal.policy);
    assert_eq!(set.actions(), &[mdp.actions().find("E0.66").unwrap()]);
    assert_eq!(set.relevance(), &[1.0]);
    // With no decision state at all, every state counts.
    let (mdp, _) = compile("G", false);
    assert!(mdp.decision_states().is_empty());
    let set = ActionSet::of_policy(&mdp, &solve(&mdp).policy);
    assert_eq!(set.actions(), &[mdp.actions().find("N0.50").unwrap()]);
}

#[test]
fn action_set_relevance_counts_decision_states() {
    let (mdp, layout, optimal) = primary();
    let set = ActionSet::of_policy(mdp, &optimal.policy);
    let empty: Vec<usize> = (0..mdp.n_states())
        .filter(|&s| layout.kind_of(s) == CellKind::Empty)
        .collect();
    assert_eq!(mdp.decision_states(), empty);
    let total: f64 = set.relevance().iter().sum();
    assert!((total - 1.0).abs() < 1e-12, "{total}");
    // Relevance is the fraction of empty cells choosing the action.
    let mut used: Vec<usize> = empty.iter().map(|&s| optimal.policy[s]).collect();
    used.sort();
    used.dedup();
    assert_eq!(set.actions(), &used[..]);
    for (&a, &r) in set.actions().iter().zip(set.relevance()) {
        let count = empty.iter().filter(|&&s| optimal.policy[s] == a).count();
        assert!(
            (r - count as f64 / empty.len() as f64).abs() < 1e-12,
            "{}",
            label(mdp, a)
        );
    }
    assert!(set.len() < 164);
}

#[test]
fn action_set_json_round_trip() {
    let space = GridWorld::default().action_space();
    let n = space.len();
    let set = ActionSet::new(vec![(3, 1.0), (45, 2.0), (163, 0.5)], n)
        .unwrap()
        .with_method("optimal");
    let text = serde_json::to_string(&set.to_json(&space)).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(doc["size"], 3);
    assert_eq!(doc["method"], "optimal");
    assert_eq!(doc["actions"][1]["label"], space.get(45).label.as_str());
    let back = ActionSet::from_json(&doc, &space).unwrap();
    // Exactly the set written: relevance is not renormalised on reading.
    assert_eq!(back, set);
    assert!((set.relevance()[1] - 2.0 / 3.5).abs() < 1e-12);
    // Likewise for sets whose relevance does not sum to one exactly in
    // floating point (dividing again by that sum would change the last
    // digit of some weights).
    for k in 2..40 {
        let weighted = (0..k).map(|i| (i * 4 % n, 1.0 / (i as f64 + 3.0))).collect();
        let set = ActionSet::new(weighted, n).unwrap();
        let text = serde_json::to_string(&set.to_json(&space)).unwrap();
        let back = ActionSet::from_json(&serde_json::from_str(&text).unwrap(), &space).unwrap();
        assert_eq!(back, set, "{k} actions");
        let again = ActionSet::from_relevance(
            set.actions()
                .iter()
                .copied()
                .zip(set.relevance().iter().copied())
                .collect(),
            n,
        );
        assert_eq!(again.unwrap(), set, "{k} actions");
    }
    // Weights that do not sum to one are normalised, as by `new`.
    let doc =
        serde_json::json!({"actions": [{"index": 0, "relevance": 1.0}, {"index": 1, "relevance": 3.0}]});
    assert_eq!(
        ActionSet::from_json(&doc, &space).unwrap().relevance(),
        [0.25, 0.75]
    );

    // Entries may name actions by direction and p, or by index.
    let doc = serde_json::json!({"actions": [
        {"direction": "E", "p": 0.66, "relevance": 1.0},
        {"index": 0, "relevance": 3.0},
    ]});
    let set = ActionSet::from_json(&doc, &space).unwrap();
    assert_eq!(set.actions(), &[0, space.find("E0.66").unwrap()]);
    assert_eq!(set.relevance(), &[0.75, 0.25]);
}

#[test]
fn action_set_json_rejects_unknown_actions() {
    let space = GridWorld::default().action_space();
    for entry in [
        serde_json::json!({"label": "X0.50", "relevance": 1.0}),
        serde_json::json!({"label": "N0.95", "relevance": 1.0}),
        serde_json::json!({"direction": "Q", "p": 0.5, "relevance": 1.0}),
        serde_json::json!({"direction": "N", "p": 0.505, "relevance": 1.0}),
        serde_json::json!({"index": 164, "relevance": 1.0}),
    ] {
        let doc = serde_json::json!({ "actions": [entry] });
        let err = ActionSet::from_json(&doc, &space).unwrap_err();
        assert!(
            matches!(err, ActionSetError::UnknownAction(_)),
            "{entry}: {err:?}"
        );
    }
    let duplicate = serde_json::json!({"actions": [
        {"label": "N0.50", "relevance": 1.0}, {"index": 0, "relevance": 1.0}
    ]});
    assert!(matches!(
        ActionSet::from_json(&duplicate, &space),
        Err(ActionSetError::Duplicate(_))
    ));
    let negative = serde_json::json!({"actions": [{"label": "N0.50", "relevance": -1.0}]});
    assert!(matches!(
        ActionSet::from_json(&negative, &space),
        Err(ActionSetError::Relevance(_))
    ));
    let empty = serde_json::json!({"actions": []});
    assert_eq!(ActionSet::from_json(&empty, &space), Err(ActionSetError::Empty));
    assert!(matches!(
        ActionSet::from_json(&serde_json::json!([1]), &space),
        Err(ActionSetError::Format(_))
    ));
}

#[test]
fn full_action_set_is_uniform() {
    let set = ActionSet::full(164);
    assert_eq!(set.len(), 164);
    assert!(set.relevance().iter().all(|&r| (r - 1.0 / 164.0).abs() < 1e-15));
}
