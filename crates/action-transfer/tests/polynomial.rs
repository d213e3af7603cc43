//! The polynomial coding over the action parameter: that degree 2 holds
//! the grid world's `Q*` exactly, that its kernel is normalised least mean
//! squares on explicit weights, that the learners use it through the same
//! keys as tile coding, and that the continuous greedy parameter is exact.

use std::path::PathBuf;

use action_transfer::action_set::ActionSet;
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::{
    ActionCoding, ActionValues, Kernel, MAX_DEGREE, Polynomial, QLearning, QTable, Task, coordinates,
    legendre,
};
use action_transfer::mdp::{Action, ActionSpace, FiniteMdp};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use rand::RngExt;

fn shipped(name: &str) -> FiniteMdp {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/maps/")).join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let map = Map::parse(&text, false).unwrap();
    GridWorld::default().compile(&map).unwrap().0
}

/// The largest residual of the least-squares polynomial of `degree`
/// through `Q*(s, group, ·)`, over every decision state and group.
fn worst_residual(mdp: &FiniteMdp, degree: usize) -> f64 {
    let optimal = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default());
    let v = optimal.values();
    let space = mdp.actions();
    let x = coordinates(space);
    let mut worst: f64 = 0.0;
    for s in mdp.decision_states() {
        for g in 0..space.groups().len() {
            let points: Vec<(f64, f64)> = (0..space.len())
                .filter(|&a| space.get(a).group == g)
                .map(|a| (x[a].unwrap(), mdp.q_value(s, a, v)))
                .collect();
            let f = Polynomial::fit(&points, degree).unwrap();
            for &(x, q) in &points {
                worst = worst.max((f.value(x) - q).abs());
            }
        }
    }
    worst
}

/// Every outcome probability is affine in p and the reward is -p^2, so
/// `Q*(s, direction, ·)` is a quadratic: degree 2 reproduces it on every
/// shipped map, and degree 1 does not (the curvature is real).
#[test]
fn q_star_of_every_shipped_map_is_a_quadratic_in_p() {
    for name in ["aux_a.txt", "aux_b.txt", "aux_c.txt", "aux_d.txt", "primary.txt"] {
        let mdp = shipped(name);
        let quadratic = worst_residual(&mdp, 2);
        assert!(quadratic < 1e-9, "{name}: degree 2 misses Q* by {quadratic}");
        let affine = worst_residual(&mdp, 1);
        assert!(affine > 1e-4, "{name}: degree 1 fits Q* to {affine}");
    }
}

/// Two groups of nine parameters (on different ranges) and one action
/// without a parameter.
fn space() -> ActionSpace {
    let mut actions = Vec::new();
    for (g, (lo, step)) in [(0.5, 0.05), (-2.0, 0.5)].into_iter().enumerate() {
        for i in 0..9 {
            let p = lo + step * i as f64;
            actions.push(Action {
                label: format!("{g}:{p}"),
                group: g,
                param: Some(p),
            });
        }
    }
    actions.push(Action {
        label: "stay".into(),
        group: 2,
        param: None,
    });
    ActionSpace::new(vec!["a".into(), "b".into(), "stay".into()], actions)
}

/// Keeping `Q` as a row and applying the kernel is the same learner as
/// normalised LMS on each group's weights `w`, `Q(a) = w . phi(x_a)`.
#[test]
fn the_kernel_is_normalised_lms_on_explicit_weights() {
    let space = space();
    for degree in [1, 2, 4] {
        let coding = ActionCoding::Polynomial { degree };
        let features = coding.features(&space);
        let actions: Vec<usize> = (0..space.len()).collect();
        let kernel = Kernel::new(&coding, &space, &actions);
        let mut row = vec![0.0f32; space.len()];
        let mut w = vec![vec![0.0f64; degree + 1]; 2];
        let mut stay = 0.0f64;
        let mut rng = action_transfer::rng::stream(degree as u64, "polynomial", 0);
        for _ in 0..300 {
            let a = rng.random_range(0..space.len());
            let step = rng.random_range(-1.0..1.0);
            kernel.apply(&mut row, a, step as f32);
            match &features[a] {
                Some(phi) => {
                    let norm: f64 = phi.iter().map(|v| v * v).sum();
                    for (wi, p) in w[space.get(a).group].iter_mut().zip(phi) {
                        *wi += step * p / norm;
                    }
                }
                None => stay += step,
            }
        }
        for b in 0..space.len() {
            let explicit = match &features[b] {
                Some(phi) => w[space.get(b).group].iter().zip(phi).map(|(x, y)| x * y).sum(),
                None => stay,
            };
            assert!(
                (row[b] as f64 - explicit).abs() < 1e-4,
                "degree {degree}, action {b}: row {} vs weights {explicit}",
                row[b]
            );
        }
        // An update moves its own action by exactly the step.
        let mut row = vec![0.0f32; space.len()];
        kernel.apply(&mut row, 3, 0.25);
        assert_eq!(row[3], 0.25);
    }
}

/// A learned row stays a polynomial over each group, and its greedy
/// action is the best of that polynomial over the set's parameters; the
/// cached maximum and greedy action stay exact.
#[test]
fn a_polynomial_table_stays_a_polynomial_and_acts_on_its_maximum() {
    let space = space();
    for degree in [2, 4, 8] {
        let coding = ActionCoding::Polynomial { degree };
        let set: Vec<usize> = (0..space.len()).collect();
        let mut table = QTable::new(&space, 1, &set, &coding, 1.0);
        let mut at = table.cursor();
        let mut rng = action_transfer::rng::stream(7, "polynomial", 0);
        for _ in 0..2000 {
            table.locate(&0, &mut at);
            let local = rng.random_range(0..set.len());
            let target = rng.random_range(-3.0f32..3.0);
            table.learn(&at.clone(), local, target, 0.3, Some(&mut at));
            let row = table.q_values(&0, &mut at.clone());
            let (m, i) = action_transfer::learn::argmax(&row);
            assert_eq!(
                (ActionValues::best(&table, &0), ActionValues::greedy(&table, &0)),
                (m, i),
                "degree {degree}"
            );
        }
        let row = table.q_values(&0, &mut at);
        let x = coordinates(&space);
        for g in 0..2 {
            let points: Vec<(f64, f64)> = (0..set.len())
                .filter(|&j| space.get(set[j]).group == g)
                .map(|j| (x[set[j]].unwrap(), row[j] as f64))
                .collect();
            let f = Polynomial::fit(&points, degree.min(8)).unwrap();
            for &(x, q) in &points {
                assert!(
                    (f.value(x) - q).abs() < 1e-3,
                    "degree {degree}, group {g}: {q} off by {}",
                    f.value(x) - q
                );
            }
        }
    }
}

/// The continuous greedy parameter is the maximum over the interval: no
/// point of a fine scan beats it, for random polynomials of every degree.
#[test]
fn the_continuous_argmax_beats_every_point_of_a_fine_scan() {
    let mut rng = action_transfer::rng::stream(3, "polynomial", 0);
    for trial in 0..200 {
        let degree = 1 + trial % MAX_DEGREE;
        let f = Polynomial {
            coefficients: (0..=degree).map(|_| rng.random_range(-1.0..1.0)).collect(),
        };
        let (lo, hi) = if trial % 3 == 0 { (-1.0, 1.0) } else { (-0.4, 0.7) };
        let (x, v) = f.argmax_in(lo, hi);
        assert!((lo..=hi).contains(&x));
        assert_eq!(v, f.value(x));
        let scan = (0..=20_000)
            .map(|i| f.value(lo + (hi - lo) * i as f64 / 20_000.0))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            v >= scan - 1e-12,
            "degree {degree}: argmax {v} at {x}, scan {scan}"
        );
    }
    // A concave quadratic's vertex, clipped into the interval.
    let f = Polynomial::fit(&[(-1.0, -1.69), (0.0, -0.09), (1.0, -0.49)], 2).unwrap();
    let (x, _) = f.argmax_in(-1.0, 1.0);
    assert!((x - 0.3).abs() < 1e-12);
    assert_eq!(f.argmax_in(0.5, 1.0).0, 0.5);
}

#[test]
fn legendre_features_follow_bonnets_recursion() {
    let p = legendre(0.5, 3);
    assert_eq!(p[..2], [1.0, 0.5]);
    assert!((p[2] - (3.0 * 0.25 - 1.0) / 2.0).abs() < 1e-15);
    assert!((p[3] - (5.0 * 0.125 - 3.0 * 0.5) / 2.0).abs() < 1e-15);
}

#[test]
fn the_coding_is_spelled_by_one_key_and_checked() {
    let text = "episodes = 100\nsteps_per_episode = 100\nalpha = 0.1\nepsilon = 0.1\ninitial_q = 0.0\n\
                polynomial_degree = 2\n";
    let learner: QLearning = toml::from_str(text).unwrap();
    assert_eq!(learner.coding, ActionCoding::Polynomial { degree: 2 });
    assert_eq!(toml::to_string(&learner).unwrap(), text);
    // Beside a tile coding's keys (a config switched with --set), the degree decides.
    let switched: QLearning = toml::from_str(&format!("{text}tilings = 8\ntile_width = 0.08\n")).unwrap();
    assert_eq!(switched.coding, ActionCoding::Polynomial { degree: 2 });
    for degree in [0, MAX_DEGREE + 1] {
        let e = ActionCoding::Polynomial { degree }.check().unwrap_err();
        assert_eq!(e.name, "polynomial_degree", "{e:?}");
    }
    let plain = ActionSpace::plain(vec!["a".into(), "b".into()]);
    let e = ActionCoding::Polynomial { degree: 2 }
        .check_space(&plain)
        .unwrap_err();
    assert_eq!(e.name, "polynomial_degree");
    assert!(
        ActionCoding::Polynomial { degree: 2 }
            .check_space(&space())
            .is_ok()
    );
}

/// The learners take it as they take tile coding: a learner over a grid
/// world with a polynomial coding runs, and over a space without
/// parameters it is refused by name.
#[test]
fn learners_take_the_polynomial_coding() {
    let mdp = shipped("aux_a.txt");
    let params = QLearning {
        coding: ActionCoding::Polynomial { degree: 2 },
        ..QLearning::paper(10)
    }
    .check()
    .unwrap();
    let full = ActionSet::full(mdp.n_actions());
    let mut learner = mdp.learner(&full, &params).unwrap();
    let mut env = action_transfer::env::FiniteEnv::new(&mdp);
    let mut rng = action_transfer::rng::stream(1, "test", 0);
    for _ in 0..10 {
        learner.run_episode(&mut env, &mut (), &mut rng);
    }
    assert!(learner.table.best(0).is_finite());
}

/// RTP's perturbed tables learn off-policy; under a coding that generalises
/// over p their targets are clipped into `[v_min, v_max]`, so they cannot
/// run away.
#[test]
fn perturbed_tables_of_a_generalising_coding_stay_in_the_value_range() {
    use action_transfer::transfer::{AuxiliaryRtp, Rtp, learn_auxiliary};
    let mdp = shipped("aux_a.txt");
    let params = QLearning {
        coding: ActionCoding::Polynomial { degree: 2 },
        ..QLearning::annealed(20_000)
    };
    let rtp = AuxiliaryRtp {
        rtp: Rtp::paper(),
        clip_targets: false,
    };
    let mut rng = action_transfer::rng::stream(1, "aux/aux_a", 0);
    let result = learn_auxiliary(&mdp, &params, Some(&rtp), &mut rng, &mut |_| {}).unwrap();
    assert!(!result.table.is_averager());
    let (lo, hi) = mdp.value_range();
    let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &result.perturbed {
        for s in 0..mdp.n_states() {
            let best = p.table.best(s) as f64;
            (low, high) = (low.min(best), high.max(best));
        }
    }
    // Clipped targets still generalise past the range while the step size
    // is large (a quadratic through values at most 10 can peak above 10):
    // 14.4 here after 20,000 episodes, 10.0 after 1,000,000. Unclipped they
    // ran away: 51.5 after 20,000 episodes, 438 after 100,000.
    let span = hi - lo;
    assert!(
        high <= hi + 0.5 * span && low >= lo - 0.5 * span,
        "max Q+ over [{low}, {high}], far outside [{lo}, {hi}]"
    );
}
