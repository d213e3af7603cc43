//! The experiment runner: every planned run is computed once, the results
//! do not depend on the thread count or on how shards split the jobs, and a
//! store that already holds results is only completed.

use action_transfer::experiment::{CurveId, MemoryStore, PaperProtocol, Plan, Shard, Store, execute};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::QLearning;
use action_transfer::mdp::FiniteMdp;
use action_transfer::transfer::{AuxiliaryRtp, Rtp, Solver};

fn grid(text: &str) -> FiniteMdp {
    GridWorld::default()
        .compile(&Map::parse(text, false).unwrap())
        .unwrap()
        .0
}

fn protocol(solver: Solver) -> PaperProtocol<FiniteMdp> {
    let aux_names: Vec<String> = vec!["corner".into(), "west".into()];
    PaperProtocol {
        primary: grid("....\n.#..\n...G\n"),
        primary_name: "primary".into(),
        auxiliary: vec![grid("....\n....\n...G\n"), grid("G...\n....\n....\n")],
        sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
        aux_names,
        learner: QLearning::paper(60),
        auxiliary_learner: QLearning::annealed(300),
        own_learner: QLearning::annealed(300),
        solver,
        rtp: AuxiliaryRtp {
            rtp: Rtp::paper(),
            clip_targets: false,
        },
        seed: 3,
        checkpoint_every: 20,
        readmit: Default::default(),
    }
}

fn plan(random_subset: bool) -> Plan {
    Plan {
        aux_names: vec!["corner".into(), "west".into()],
        random_subset,
        readmit: false,
        runs: 3,
    }
}

fn on_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(f)
}

fn everything(store: &MemoryStore, plan: &Plan) -> Vec<(CurveId, Vec<Vec<f64>>)> {
    plan.curves()
        .into_iter()
        .map(|c| (c, store.runs(c).into_iter().map(|r| r.values).collect()))
        .collect()
}

#[test]
fn every_run_once_and_the_same_on_any_thread_count() {
    for solver in [Solver::QLearning, Solver::Exact] {
        let (protocol, plan) = (protocol(solver), plan(true));
        let one = MemoryStore::new();
        assert!(on_threads(1, || execute(&plan, &protocol, &one, None, &())).unwrap());
        let two = MemoryStore::new();
        assert!(on_threads(2, || execute(&plan, &protocol, &two, None, &())).unwrap());
        for curve in plan.curves() {
            assert_eq!(one.runs(curve).len(), plan.runs, "{curve:?}");
            assert!(one.set(curve).is_some(), "{curve:?} has no set");
        }
        assert_eq!(everything(&one, &plan), everything(&two, &plan), "{solver:?}");
        // The seed matters, so the equality is not vacuous.
        let other = PaperProtocol {
            seed: 4,
            ..protocol.clone()
        };
        let three = MemoryStore::new();
        execute(&plan, &other, &three, None, &()).unwrap();
        assert_ne!(everything(&one, &plan), everything(&three, &plan));
    }
}

#[test]
fn shards_together_make_the_whole_and_a_stored_run_is_kept() {
    let (protocol, plan) = (protocol(Solver::QLearning), plan(false));
    let whole = MemoryStore::new();
    execute(&plan, &protocol, &whole, None, &()).unwrap();

    let sharded = MemoryStore::new();
    let first = execute(
        &plan,
        &protocol,
        &sharded,
        Some(Shard { index: 0, count: 2 }),
        &(),
    )
    .unwrap();
    assert!(!first, "one shard of two cannot complete the experiment");
    let runs_after_first: usize = plan.curves().iter().map(|&c| sharded.runs(c).len()).sum();
    assert_eq!(runs_after_first, plan.curves().len() * plan.runs / 2);
    let second = execute(
        &plan,
        &protocol,
        &sharded,
        Some(Shard { index: 1, count: 2 }),
        &(),
    )
    .unwrap();
    assert!(second);
    assert_eq!(everything(&whole, &plan), everything(&sharded, &plan));

    // A run already stored is not recomputed: plant a marker and resume.
    let store = MemoryStore::new();
    let mut marker = whole.runs(CurveId::Full)[0].clone();
    marker.values[0] = 123.0;
    store.save_run(CurveId::Full, 0, &marker).unwrap();
    execute(&plan, &protocol, &store, None, &()).unwrap();
    assert_eq!(store.runs(CurveId::Full)[0].values[0], 123.0);
    assert_eq!(store.runs(CurveId::Full)[1], whole.runs(CurveId::Full)[1]);
}
