//! The search over each group's parameter against the scan of every
//! action: the same values, sweeps, residuals and policies, bit for bit.

use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

use super::shape::{Shape, certified_max};
use super::*;
use crate::gridworld::{GridWorld, Map};
use crate::mdp::FiniteMdp;

fn shipped_maps() -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../maps");
    let mut maps: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("the maps directory")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("a readable map");
            (p.file_name().unwrap().to_string_lossy().into_owned(), text)
        })
        .collect();
    maps.sort();
    assert!(maps.len() >= 5, "the shipped maps");
    maps
}

fn full(options: SolveOptions) -> SolveOptions {
    SolveOptions {
        full_scan: true,
        ..options
    }
}

fn bits(xs: &[f64]) -> Vec<u64> {
    xs.iter().map(|x| x.to_bits()).collect()
}

/// Solves `mdp` both ways and asserts everything is identical.
fn assert_same(mdp: &FiniteMdp, restriction: Restriction<'_>, options: SolveOptions, what: &str) {
    let searched = OptimalSolution::solve(mdp, restriction, options);
    let scanned = OptimalSolution::solve(mdp, restriction, full(options));
    assert_eq!(
        bits(searched.values()),
        bits(scanned.values()),
        "{what}: values differ"
    );
    assert_eq!(
        searched.solution.sweeps, scanned.solution.sweeps,
        "{what}: sweeps"
    );
    assert_eq!(
        searched.solution.residual.to_bits(),
        scanned.solution.residual.to_bits(),
        "{what}: residual"
    );
    assert_eq!(searched.policy, scanned.policy, "{what}: policies differ");
    // The greedy policy of values that are not a fixed point (ties and near
    // ties of a mid-solve iterate included).
    let early = value_iteration(
        mdp,
        restriction,
        SolveOptions {
            max_sweeps: 3,
            ..full(options)
        },
    );
    for tie in [TIE_TOLERANCE, 0.0, 1e-3] {
        let a = greedy_policy_with(mdp, &early.values, restriction.actions, tie, true);
        let b = greedy_policy_with(mdp, &early.values, restriction.actions, tie, false);
        assert_eq!(
            a, b,
            "{what}: greedy policy of an early iterate, tie tolerance {tie}"
        );
    }
}

fn compile(text: &str, world: GridWorld) -> FiniteMdp {
    GridWorld::compile(&world, &Map::parse(text, true).expect("a valid map"))
        .expect("a valid task")
        .0
}

#[test]
fn the_grid_world_has_the_shape_in_its_empty_cells_only() {
    let mdp = compile(&shipped_maps()[0].1, GridWorld::default());
    let shape = Shape::detect(mdp.factored().unwrap(), mdp.actions()).expect("the grid world's shape");
    // Classes: empty, goal, quicksand (absorbing: every action alike).
    assert!(shape.has_class(0));
    assert!(!shape.has_class(1) && !shape.has_class(2));
    assert_eq!(shape.groups().len(), 4);
    assert!(shape.groups().iter().all(|g| g.actions.len() == 41));
}

#[test]
fn search_equals_the_full_scan_on_every_shipped_map() {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    for (name, text) in shipped_maps() {
        for gamma in [0.95, 0.5, 0.99] {
            let mdp = compile(&text, GridWorld::with_gamma(gamma));
            let options = SolveOptions::default();
            assert_same(
                &mdp,
                Restriction::default(),
                options,
                &format!("{name}, gamma {gamma}"),
            );
            // RTP's perturbed tasks: values held in some states.
            let (lo, hi) = mdp.value_range();
            let fixed: Vec<Option<f64>> = (0..mdp.n_states())
                .map(|_| (rng.random::<f64>() < 0.1).then(|| lo + rng.random::<f64>() * (hi - lo)))
                .collect();
            let held = Restriction {
                actions: None,
                fixed: Some(&fixed),
            };
            assert_same(
                &mdp,
                held,
                options,
                &format!("{name}, gamma {gamma}, held values"),
            );
            // Restricted action sets: a random subset, and one action per
            // direction.
            let mut subset: Vec<usize> = (0..mdp.n_actions())
                .filter(|_| rng.random::<f64>() < 0.2)
                .collect();
            if subset.is_empty() {
                subset.push(3);
            }
            let restricted = Restriction {
                actions: Some(&subset),
                fixed: None,
            };
            assert_same(
                &mdp,
                restricted,
                options,
                &format!("{name}, gamma {gamma}, a subset"),
            );
            let sparse = [5, 41 + 30, 82 + 40, 123];
            let restricted = Restriction {
                actions: Some(&sparse),
                fixed: Some(&fixed),
            };
            assert_same(
                &mdp,
                restricted,
                options,
                &format!("{name}, gamma {gamma}, four actions"),
            );
        }
    }
}

#[test]
fn search_equals_the_full_scan_on_other_parameter_grids() {
    let text = &shipped_maps()[0].1;
    for (p_min, p_count, p_step) in [(0.5, 5, 0.1), (0.6, 2, 0.3), (0.5, 1, 0.01), (0.5, 401, 0.001)] {
        let world = GridWorld {
            p_min,
            p_count,
            p_step,
            gamma: 0.95,
        };
        let mdp = compile(text, world);
        assert_same(
            &mdp,
            Restriction::default(),
            SolveOptions::default(),
            &format!("{p_count} values of p from {p_min} by {p_step}"),
        );
    }
}

/// The random maps the integration tests use.
#[path = "../../tests/common/mod.rs"]
mod common;

fn random_map() -> impl Strategy<Value = String> {
    common::random_map(12)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn search_equals_the_full_scan_on_random_maps(
        text in random_map(),
        gamma in prop_oneof![Just(0.95), 0.0f64..0.999],
        seed in any::<u64>(),
    ) {
        let mdp = compile(&text, GridWorld::with_gamma(gamma));
        assert_same(&mdp, Restriction::default(), SolveOptions::default(), "random map");
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        let (lo, hi) = mdp.value_range();
        let fixed: Vec<Option<f64>> = (0..mdp.n_states())
            .map(|_| (rng.random::<f64>() < 0.2).then(|| lo + rng.random::<f64>() * (hi - lo)))
            .collect();
        let subset: Vec<usize> = (0..mdp.n_actions()).filter(|_| rng.random::<f64>() < 0.3).collect();
        let restriction = Restriction {
            actions: (!subset.is_empty()).then_some(&subset[..]),
            fixed: Some(&fixed),
        };
        assert_same(&mdp, restriction, SolveOptions::with_tolerance(1e-6), "random map, restricted");
    }

    /// The certified search finds the maximum of any sequence that rises and
    /// then falls (plateaus and ties included), from any start.
    #[test]
    fn certified_search_finds_the_maximum_of_unimodal_sequences(
        rise in proptest::collection::vec(0u8..3, 0..20),
        fall in proptest::collection::vec(0u8..3, 0..20),
        start in any::<prop::sample::Index>(),
    ) {
        let mut xs = vec![0.0f64];
        for &d in &rise {
            xs.push(xs.last().unwrap() + f64::from(d));
        }
        for &d in &fall {
            xs.push(xs.last().unwrap() - f64::from(d));
        }
        let n = xs.len();
        let (m, l, u) = certified_max(n, start.index(n), 0.0, |i| xs[i]);
        prop_assert_eq!(m, xs.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        prop_assert!(l <= u && u < n);
    }
}

/// `mdp` with the same transitions and rewards as explicit sparse rows.
fn as_sparse(mdp: &FiniteMdp) -> FiniteMdp {
    let (n, m) = (mdp.n_states(), mdp.n_actions());
    let pairs = (0..n).flat_map(|s| (0..m).map(move |a| (s, a)));
    let rows: Vec<Vec<(usize, f64)>> = pairs.clone().map(|(s, a)| mdp.transition_row(s, a)).collect();
    let rewards = pairs.map(|(s, a)| mdp.reward(s, a)).collect();
    let sparse = crate::mdp::SparseDynamics::from_rows(n, m, &rows, rewards).expect("valid rows");
    FiniteMdp::new(mdp.actions().clone(), mdp.gamma(), Dynamics::Sparse(sparse)).expect("a valid MDP")
}

/// The evaluation of a policy through its laid-out backup gives, bit for
/// bit, the values, sweeps and residual of sweeps that back up each state
/// by [`Backup::action`], on every shipped map, factored and sparse, with
/// held values and warm starts.
#[test]
fn a_policy_evaluates_bit_for_bit_as_by_its_actions_backups() {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    for (name, text) in shipped_maps() {
        let factored = compile(&text, GridWorld::default());
        for mdp in [as_sparse(&factored), factored] {
            let (n, m) = (mdp.n_states(), mdp.n_actions());
            let backup = Backup::new(&mdp, None, false);
            let evaluation = PolicyEvaluation::new(&mdp);
            let options = SolveOptions::with_tolerance(1e-9);
            for trial in 0..4 {
                let policy: Vec<usize> = (0..n).map(|_| rng.random_range(0..m)).collect();
                let fixed: Vec<Option<f64>> = (0..n)
                    .map(|_| (rng.random::<f64>() < 0.1).then(|| -rng.random::<f64>()))
                    .collect();
                let start: Vec<f64> = (0..n).map(|_| -5.0 * rng.random::<f64>()).collect();
                let fixed = (trial % 2 == 1).then_some(&fixed[..]);
                let initial = (trial >= 2).then_some(&start[..]);
                let by_actions = {
                    let held = |s: usize| fixed.and_then(|f| f[s]);
                    let mut values = initial.map_or_else(|| vec![0.0; n], <[f64]>::to_vec);
                    for (s, v) in values.iter_mut().enumerate() {
                        if let Some(x) = held(s) {
                            *v = x;
                        }
                    }
                    sweep(values, options, |s, v| {
                        held(s).is_none().then(|| backup.action(s, policy[s], v))
                    })
                };
                let laid_out = evaluation.evaluate(&policy, fixed, initial, options);
                let what = format!(
                    "{name}, {:?}, trial {trial}",
                    std::mem::discriminant(mdp.dynamics())
                );
                assert!(laid_out.converged, "{what}");
                assert_eq!(bits(&laid_out.values), bits(&by_actions.values), "{what}");
                assert_eq!(laid_out.sweeps, by_actions.sweeps, "{what}");
                assert_eq!(
                    laid_out.residual.to_bits(),
                    by_actions.residual.to_bits(),
                    "{what}"
                );
            }
        }
    }
}
