//! Re-admission of excluded actions: the combined table's arithmetic worked
//! out by hand, the exploration distribution, a set that misses the action
//! a task needs repaired during learning, and the errors for what cannot be
//! re-admitted.

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::{CurveId, MemoryStore, PaperProtocol, Plan, Runs, execute};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::{
    ActionCoding, ActionValues, BestSoFar, QLearning, QTable, Readmit, learning_curve,
};
use action_transfer::mdp::{ActionSpace, FiniteMdp};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::{
    AuxiliaryRtp, Readmission, Rtp, Solver, admit_whole_groups, excluded_whole_groups, readmitting_curve,
    readmitting_exploration, readmitting_learner,
};

fn grid(text: &str) -> FiniteMdp {
    GridWorld::default()
        .compile(&Map::parse(text, false).unwrap())
        .unwrap()
        .0
}

/// The actions of one direction of the paper's grid world (N, S, E, W:
/// 41 values of p each).
fn direction(d: usize) -> ActionSet {
    ActionSet::new((41 * d..41 * (d + 1)).map(|a| (a, 1.0)).collect(), 164).unwrap()
}

#[test]
fn the_two_tables_act_and_learn_as_one_worked_by_hand() {
    // Two states, four plain actions: 0 and 2 kept (start 10), 1 and 3
    // excluded (start -10), a first-sample margin of 4.
    let space = ActionSpace::plain((0..4).map(|i| i.to_string()).collect());
    let kept = QTable::new(&space, 2, &[0, 2], &ActionCoding::Tabular, 10.0);
    let excluded = QTable::new(&space, 2, &[1, 3], &ActionCoding::Tabular, -10.0);
    let mut q = Readmit::new(kept, excluded, 4.0);
    let mut at = q.cursor();
    q.locate(&0, &mut at);
    assert_eq!(q.n_actions(), 4);
    assert_eq!((q.best(&at), q.greedy(&at)), (10.0, 0));
    assert_eq!(q.q_values(&0, &mut at), vec![10.0, -10.0, 10.0, -10.0]);
    // A kept action learns with the learner's step size: 10 + 0.5 (2 - 10).
    q.learn(&at, 0, 2.0, 0.5, None);
    q.locate(&0, &mut at);
    assert_eq!((q.best(&at), q.greedy(&at)), (10.0, 2));
    // An excluded action's first sample replaces its start, less the
    // margin 4 / sqrt(1): 30 - 4 = 26, and it is now greedy.
    q.learn(&at, 3, 30.0, 0.1, None);
    q.locate(&0, &mut at);
    assert_eq!(q.q_values(&0, &mut at), vec![6.0, -10.0, 10.0, 26.0]);
    assert_eq!((q.best(&at), q.greedy(&at)), (26.0, 3));
    // The second averages with step 1/2 towards 30 - 4 / sqrt(2).
    q.learn(&at, 3, 30.0, 0.1, None);
    let want = 26.0 + 0.5 * (30.0 - 4.0 / 2f32.sqrt() - 26.0);
    assert_eq!(q.q_values(&0, &mut at)[3], want);
    // State 1 is untouched; the greedy policy is in global indices, and the
    // re-admitted actions are the excluded ones it takes.
    assert_eq!(q.greedy_policy(2), vec![3, 0]);
    assert_eq!(q.readmitted(&[0, 1]), vec![3]);
    assert!(q.is_excluded(1) && !q.is_excluded(2));
}

#[test]
fn exploration_gives_the_excluded_actions_their_share_and_sums_to_one() {
    let set = ActionSet::new(vec![(0, 3.0), (5, 1.0)], 8).unwrap();
    let r = Readmission {
        share: 0.2,
        ..Readmission::default()
    };
    let explore = readmitting_exploration(&set, 8, &r).unwrap();
    assert_eq!(explore.actions(), (0..8).collect::<Vec<_>>().as_slice());
    let p = explore.relevance();
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!((p[0] - 0.8 * 0.75).abs() < 1e-12 && (p[5] - 0.8 * 0.25).abs() < 1e-12);
    for a in [1, 2, 3, 4, 6, 7] {
        assert!((p[a] - 0.2 / 6.0).abs() < 1e-12, "action {a}: {}", p[a]);
    }
}

/// The goal is east of every start, and the set keeps only W: without
/// re-admission no learner can do better than the set's own optimum.
fn east_task() -> (FiniteMdp, ActionSet, f64, f64) {
    let mdp = grid(".....\n....G\n.....\n");
    let west = direction(3);
    let options = SolveOptions::default();
    let optimum = OptimalSolution::solve(&mdp, Restriction::default(), options)
        .solution
        .average_value();
    let only_west = Restriction {
        actions: Some(west.actions()),
        fixed: None,
    };
    let restricted = OptimalSolution::solve(&mdp, only_west, options)
        .solution
        .average_value();
    (mdp, west, optimum, restricted)
}

/// Re-admission on evidence alone: no group is let in whole.
fn by_evidence() -> Readmission {
    Readmission {
        whole_groups: false,
        ..Readmission::default()
    }
}

#[test]
fn a_set_that_misses_the_needed_direction_is_repaired_on_evidence_while_learning() {
    let (mdp, west, optimum, restricted) = east_task();
    assert!(restricted < 0.0 && optimum > 5.0, "{restricted} {optimum}");
    let params = QLearning::paper(3_000);
    let mut rng = action_transfer::rng::stream(2, "test/T", 0);
    let plain = learning_curve(&mdp, &west, &params, 500, &mut rng).unwrap();
    let mut rng = action_transfer::rng::stream(2, "test/T+", 0);
    let readmitting = readmitting_curve(&mdp, &west, &params, &by_evidence(), 500, &mut rng).unwrap();
    let last = |c: &action_transfer::learn::LearningCurve| *c.best(BestSoFar::Learned).last().unwrap();
    // Without re-admission the set's optimum bounds every policy.
    assert!(last(&plain) <= restricted + 1e-9);
    // With it, the policy goes east and ends close to the full optimum.
    assert!(last(&readmitting) > restricted + 5.0, "{}", last(&readmitting));
    assert!(
        optimum - last(&readmitting) < 1.0,
        "{} vs {optimum}",
        last(&readmitting)
    );
    // The learned policy really takes excluded actions.
    let params = params.check().unwrap();
    let mut learner = readmitting_learner(&mdp, &west, &params, &by_evidence()).unwrap();
    assert_eq!(learner.table.kept().n_actions(), 41);
    let mut env = action_transfer::env::FiniteEnv::new(&mdp);
    learner.train(
        &mut env,
        &mut (),
        &mut action_transfer::rng::stream(2, "test/T+", 1),
    );
    let readmitted = learner.table.readmitted(&(0..mdp.n_states()).collect::<Vec<_>>());
    assert!(readmitted.iter().all(|&a| !west.contains(a)) && !readmitted.is_empty());
}

#[test]
fn groups_the_set_excludes_entirely_come_back_whole_sharing_the_relevance() {
    let space = GridWorld::default().action_space();
    // Three W actions, W0.50 twice as relevant as the others.
    let set = ActionSet::new(vec![(123, 2.0), (124, 1.0), (125, 1.0)], 164).unwrap();
    assert_eq!(excluded_whole_groups(&set, &space), vec![0, 1, 2]);
    let admitted = admit_whole_groups(&set, &space);
    assert_eq!(admitted.len(), 3 + 3 * 41);
    let p = admitted.relevance();
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // Four groups, a quarter each: the set's own relevance scaled by 1/4,
    // each added group's spread evenly over its 41 actions.
    let group = |g: usize| -> f64 {
        admitted
            .actions()
            .iter()
            .zip(p)
            .filter(|&(&a, _)| space.get(a).group == g)
            .map(|(_, &r)| r)
            .sum()
    };
    for g in 0..4 {
        assert!((group(g) - 0.25).abs() < 1e-12, "group {g}: {}", group(g));
    }
    assert!((p[admitted.actions().iter().position(|&a| a == 123).unwrap()] - 0.125).abs() < 1e-12);
    assert!((p[0] - 0.25 / 41.0).abs() < 1e-12);
    // A plain action space has no group of several actions to add.
    let plain = ActionSpace::plain((0..4).map(|i| i.to_string()).collect());
    let one = ActionSet::new(vec![(2, 1.0)], 4).unwrap();
    assert!(excluded_whole_groups(&one, &plain).is_empty());
    assert_eq!(admit_whole_groups(&one, &plain), one);
}

#[test]
fn the_learner_lets_whole_groups_in_and_readmits_the_rest_on_evidence() {
    let (mdp, _, optimum, _) = east_task();
    let params = QLearning::paper(3_000);
    // Three W actions: N, S and E come back whole, the other 38 W actions
    // are re-admitted on evidence.
    let few_west = ActionSet::new(vec![(123, 1.0), (124, 1.0), (125, 1.0)], 164).unwrap();
    let checked = params.clone().check().unwrap();
    let learner = readmitting_learner(&mdp, &few_west, &checked, &Readmission::default()).unwrap();
    assert_eq!(
        (
            learner.table.kept().n_actions(),
            learner.table.excluded().n_actions()
        ),
        (3 + 3 * 41, 38)
    );
    let learner = readmitting_learner(&mdp, &few_west, &checked, &by_evidence()).unwrap();
    assert_eq!(
        (
            learner.table.kept().n_actions(),
            learner.table.excluded().n_actions()
        ),
        (3, 161)
    );
    // The set's directions are repaired: the greedy policy goes east.
    let mut rng = action_transfer::rng::stream(5, "test/T+", 0);
    let curve = readmitting_curve(&mdp, &few_west, &params, &Readmission::default(), 500, &mut rng).unwrap();
    let whole = *curve.best(BestSoFar::Learned).last().unwrap();
    assert!(optimum - whole < 1.0, "{whole} vs {optimum}");
}

#[test]
fn a_set_of_whole_groups_leaves_nothing_to_readmit_on_evidence() {
    // W alone: N, S and E come back whole, so nothing is left excluded; the
    // second table is N, S and E, started and learned as the set's own.
    let (mdp, west, _, _) = east_task();
    let params = QLearning::paper(10).check().unwrap();
    let learner = readmitting_learner(&mdp, &west, &params, &Readmission::default()).unwrap();
    let (kept, excluded) = (learner.table.kept(), learner.table.excluded());
    assert_eq!((kept.n_actions(), excluded.n_actions()), (41, 123));
    let mut at = learner.table.cursor();
    assert!(learner.table.q_values(&0, &mut at).iter().all(|&q| q == 10.0));
    // By hand, on plain actions: the second table's update is the
    // learner's own, 10 + 0.1 (30 - 10) = 12, with no margin and no
    // first-sample replacement.
    let space = ActionSpace::plain((0..4).map(|i| i.to_string()).collect());
    let kept = QTable::new(&space, 1, &[0, 2], &ActionCoding::Tabular, 10.0);
    let excluded = QTable::new(&space, 1, &[1, 3], &ActionCoding::Tabular, 10.0);
    let mut q = Readmit::open(kept, excluded);
    let mut at = q.cursor();
    q.locate(&0, &mut at);
    q.learn(&at, 3, 30.0, 0.1, None);
    assert_eq!(q.q_values(&0, &mut at), vec![10.0, 10.0, 10.0, 12.0]);
    assert_eq!(q.greedy(&at), 3);
}

#[test]
fn readmitting_runs_do_not_depend_on_the_thread_count() {
    let (mdp, west, _, _) = east_task();
    let params = QLearning::paper(300);
    let r = Readmission::default();
    let runs = Runs {
        task: &mdp,
        set: &west,
        params: &params,
        checkpoint_every: 100,
        seed: 9,
        label: "test/T+",
        readmit: Some(&r),
    };
    let on = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| runs.run(0..4, &|_, _| {}))
            .unwrap()
    };
    let (one, two) = (on(1), on(2));
    assert_eq!(
        one.iter().map(|c| &c.values).collect::<Vec<_>>(),
        two.iter().map(|c| &c.values).collect::<Vec<_>>()
    );
    // Re-admission changes the runs (so the equality is not vacuous).
    let plain = Runs {
        readmit: None,
        ..runs
    }
    .run(0..4, &|_, _| {})
    .unwrap();
    assert_ne!(plain[0].values, one[0].values);
}

#[test]
fn what_cannot_be_readmitted_is_one_error_naming_the_key() {
    let (mdp, west, _, _) = east_task();
    let params = QLearning::paper(10).check().unwrap();
    let error = |set: &ActionSet, r: Readmission| {
        let e = readmitting_learner(&mdp, set, &params, &r).unwrap_err();
        e.keyed()
    };
    let full = ActionSet::full(164);
    assert!(
        error(&full, Readmission::default()).starts_with("readmit: the full action set excludes no action")
    );
    let share = Readmission {
        share: 1.5,
        ..Readmission::default()
    };
    assert_eq!(error(&west, share), "readmit.share: must be in (0, 1], found 1.5");
    let margin = Readmission {
        margin: -0.1,
        ..Readmission::default()
    };
    assert_eq!(
        error(&west, margin),
        "readmit.margin: must be in [0, 1], found -0.1"
    );
    let optimistic = Readmission {
        initial_q: Some(10.0),
        ..Readmission::default()
    };
    assert_eq!(
        error(&west, optimistic),
        "readmit.initial_q: must be below the learner's initial_q 10 (pessimistic), found 10"
    );
    let nan = Readmission {
        initial_q: Some(f64::NAN),
        ..Readmission::default()
    };
    assert!(error(&west, nan).starts_with("readmit.initial_q: must be a number"));
}

#[test]
fn readmitting_curves_join_an_experiment_and_change_no_other_curve() {
    let aux_names: Vec<String> = vec!["corner".into()];
    let protocol = PaperProtocol {
        primary: grid("....\n.#..\n...G\n"),
        primary_name: "primary".into(),
        auxiliary: vec![grid("G...\n....\n....\n")],
        sources: vec!["corner.txt".into()],
        aux_names: aux_names.clone(),
        learner: QLearning::paper(60),
        auxiliary_learner: QLearning::annealed(300),
        own_learner: QLearning::annealed(300),
        solver: Solver::Exact,
        rtp: AuxiliaryRtp {
            rtp: Rtp::paper(),
            clip_targets: false,
        },
        seed: 3,
        checkpoint_every: 20,
        readmit: Readmission::default(),
    };
    let plan = Plan {
        aux_names,
        random_subset: false,
        readmit: false,
        runs: 2,
    };
    let with = Plan {
        readmit: true,
        ..plan.clone()
    };
    let (a, b) = (MemoryStore::new(), MemoryStore::new());
    assert!(execute(&plan, &protocol, &a, None, &()).unwrap());
    assert!(execute(&with, &protocol, &b, None, &()).unwrap());
    for curve in plan.curves() {
        assert_eq!(a.runs(curve), b.runs(curve), "{curve:?}");
    }
    // T+ and R+ learn with T's and R's sets, stored under their own names.
    for (plus, own) in [
        (CurveId::RegularReadmitting(0), CurveId::Regular(0)),
        (CurveId::RtpReadmitting(0), CurveId::Rtp(0)),
    ] {
        assert_eq!(b.set(plus), b.set(own));
        assert_eq!(b.runs(plus).len(), 2);
        assert_ne!(b.runs(plus), b.runs(own));
    }
}

/// An experiment's T+ over a set that excludes nothing (an auxiliary task
/// that kept every action) is the plain learner's curve, not an error; over
/// a set that excludes actions it is the re-admitting learner's.
#[test]
fn an_experiments_readmitting_curve_over_the_full_set_learns_plainly() {
    use action_transfer::transfer::experiment_readmitting_curve;
    let (mdp, west, _, _) = east_task();
    let params = QLearning::paper(600);
    let full = ActionSet::full(mdp.actions().len());
    let r = Readmission::default();
    let rng = || action_transfer::rng::stream(4, "test/T+", 0);
    assert!(readmitting_curve(&mdp, &full, &params, &r, 200, &mut rng()).is_err());
    let plain = learning_curve(&mdp, &full, &params, 200, &mut rng()).unwrap();
    let curve = experiment_readmitting_curve(&mdp, &full, &params, &r, 200, &mut rng()).unwrap();
    assert_eq!(curve.values, plain.values);
    let readmitting = readmitting_curve(&mdp, &west, &params, &r, 200, &mut rng()).unwrap();
    let curve = experiment_readmitting_curve(&mdp, &west, &params, &r, 200, &mut rng()).unwrap();
    assert_eq!(curve.values, readmitting.values);
}

#[test]
fn whole_groups_is_on_by_default_and_written_only_when_off() {
    use action_transfer::experiment::overrides::learner_readmitting;
    let on: Readmission = toml::from_str("share = 0.2").unwrap();
    assert!(on.whole_groups);
    // A configuration stored before the key existed reads back unchanged.
    assert_eq!(toml::to_string(&on).unwrap(), "share = 0.2\nmargin = 0.15\n");
    let off: Readmission = toml::from_str("whole_groups = false").unwrap();
    let text = toml::to_string(&off).unwrap();
    assert!(text.contains("whole_groups = false"), "{text}");
    assert_eq!(toml::from_str::<Readmission>(&text).unwrap(), off);
    // The command line's --set spells it as the config does.
    let sets = ["readmit.whole_groups=false".to_string()];
    let (_, r) = learner_readmitting(&QLearning::paper(10), &sets, false).unwrap();
    assert_eq!(r, Some(off));
    let bad = ["readmit.whole_groups=1".to_string()];
    let e = learner_readmitting(&QLearning::paper(10), &bad, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("whole_groups"), "{e}");
}
