//! Value iteration with the closed-form `p`
//! on the 100x100 open map to residual 1e-6, beside the discrete value
//! iteration (164 actions) on the same map in the same run; target at most
//! 1.5 times the discrete time. Then Q-learning's step rate on the shipped
//! primary map with continuous `p` (the full set F over the 160 pieces of
//! the default tile coding) beside the discrete learner (164 actions):
//! criterion reports time per 10-episode batch (1,000 steps).

use action_transfer::continuous_actions::{ContinuousActionWorld, value_iteration as continuous_vi};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::solve::{Restriction, SolveOptions, value_iteration};
use std::hint::black_box;

use action_transfer::action_set::ActionSet;
use action_transfer::continuous_actions::{ContinuousActionLearning, ContinuousActionSet};
use action_transfer::learn::{QLearning, Task};
use action_transfer::rng::Stream;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;

const PRIMARY: &str = include_str!("../maps/primary.txt");

mod common;

use common::open_map;

fn bench(c: &mut Criterion) {
    let map = Map::parse(&open_map(100), false).expect("a valid map");
    let (mdp, _) = GridWorld::default().compile(&map).expect("a valid task");
    let task = ContinuousActionWorld::default()
        .compile(&map)
        .expect("a valid task");
    let options = SolveOptions::with_tolerance(1e-6);
    let d = value_iteration(&mdp, Restriction::default(), options);
    let k = continuous_vi(&task, None, None, options);
    eprintln!(
        "100x100 open map: discrete {} sweeps (average value {:.6}), continuous {} sweeps (average value {:.6})",
        d.sweeps,
        d.average_value(),
        k.sweeps,
        k.average_value()
    );
    let mut group = c.benchmark_group("value_iteration_100x100_tol1e-6");
    group.sample_size(10);
    group.bench_function("discrete_164_actions", |b| {
        b.iter(|| value_iteration(&mdp, Restriction::default(), options))
    });
    group.bench_function("continuous_closed_form_p", |b| {
        b.iter(|| continuous_vi(&task, None, None, options))
    });
    group.finish();

    let map = Map::parse(PRIMARY, false).expect("the shipped map");
    let (mdp, _) = GridWorld::default().compile(&map).expect("a valid task");
    let world = ContinuousActionWorld::default();
    let task = world.compile(&map).expect("a valid task");
    let params = QLearning::paper(usize::MAX).check().expect("valid parameters");
    let learning = ContinuousActionLearning::new(&task, &ContinuousActionSet::full(&world), &params.coding)
        .expect("valid parameters");
    let mut group = c.benchmark_group("q_learning_primary_1000_steps");
    group.throughput(Throughput::Elements(1000));
    let full = ActionSet::full(mdp.n_actions());
    let mut discrete = mdp.learner(&full, &params).expect("valid parameters");
    let mut env = mdp.env();
    let mut continuous = learning
        .learner(learning.action_set(), &params)
        .expect("valid parameters");
    let mut piece_env = learning.env();
    let mut rng = Stream::seed_from_u64(1);
    // Warm up past the optimistic start so the bench measures steady state.
    for _ in 0..2000 {
        discrete.run_episode(&mut env, &mut (), &mut rng);
        continuous.run_episode(&mut piece_env, &mut (), &mut rng);
    }
    group.bench_function("discrete_164_actions", |b| {
        b.iter(|| {
            for _ in 0..10 {
                discrete.run_episode(&mut env, &mut (), &mut rng);
            }
            black_box(discrete.table.best(0))
        })
    });
    group.bench_function("continuous_p_160_pieces", |b| {
        b.iter(|| {
            for _ in 0..10 {
                continuous.run_episode(&mut piece_env, &mut (), &mut rng);
            }
            black_box(continuous.table.best(0))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
