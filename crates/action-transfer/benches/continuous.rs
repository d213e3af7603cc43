//! Continuous-state Q-learning step rate on the shipped primary map: full
//! 164-action set, default tilings (8 of one cell over `(x, y)`, 8 of width
//! 0.08 over `p`), noise 0.05. Criterion reports time per 20-episode batch
//! and, through the throughput, elements (= environment steps) per second.
//! Also: the auxiliary solver with k = 10 RTP tables, and one Monte Carlo
//! evaluation of a greedy policy.

use std::hint::black_box;
use std::time::Instant;

use action_transfer::action_set::ActionSet;
use action_transfer::continuous::{
    ContinuousGridWorld, ContinuousOptions, ContinuousTask, Discretization, FixedRegions, RegionDraw,
    RegionRtp,
};
use action_transfer::env::Environment;
use action_transfer::gridworld::Map;
use action_transfer::learn::{Evaluator, QLearner, QLearning, Task, TiledQ};
use action_transfer::rng::Stream;
use action_transfer::transfer::PerturbedTables;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;

const PRIMARY: &str = include_str!("../maps/primary.txt");

fn world() -> ContinuousGridWorld {
    let map = Map::parse(PRIMARY, false).expect("the shipped map");
    ContinuousGridWorld::new(&map, ContinuousOptions::default()).expect("a valid world")
}

/// Steps in `batch` episodes from the learner's current state (measured once
/// so the throughput is in steps, not episodes).
fn steps_per_batch(learner: &QLearner<TiledQ>, env: &mut ContinuousGridWorld, batch: usize) -> u64 {
    let mut probe = learner.clone();
    let mut rng = Stream::seed_from_u64(99);
    let before = probe.steps_done();
    for _ in 0..batch {
        probe.run_episode(env, &mut (), &mut rng);
    }
    probe.steps_done() - before
}

fn bench(c: &mut Criterion) {
    let task = ContinuousTask::new(world(), Discretization::default()).expect("a valid task");
    let world = task.world.clone();
    let full = ActionSet::full(164);
    let params = QLearning::paper(usize::MAX).check().expect("valid parameters");
    let mut env = task.env();
    let mut learner = task.learner(&full, &params).expect("valid parameters");
    let mut rng = Stream::seed_from_u64(1);
    // Warm up past the optimistic start so the bench measures steady state.
    let start = Instant::now();
    for _ in 0..3000 {
        learner.run_episode(&mut env, &mut (), &mut rng);
    }
    let elapsed = start.elapsed().as_secs_f64();
    eprintln!(
        "warm-up: {} steps in {elapsed:.3} s = {:.2} M steps/s",
        learner.steps_done(),
        learner.steps_done() as f64 / elapsed / 1e6
    );

    let batch = 20;
    let mut group = c.benchmark_group("continuous_q_learning");
    group.throughput(Throughput::Elements(steps_per_batch(&learner, &mut env, batch)));
    group.bench_function("primary_full_default_tilings_20_episodes", |b| {
        b.iter(|| {
            for _ in 0..batch {
                learner.run_episode(&mut env, &mut (), &mut rng);
            }
            black_box(learner.steps_done())
        })
    });

    // The auxiliary solver's step: tabular over p, plus k = 10 perturbed tables.
    let aux_params = QLearning::annealed(usize::MAX).check().expect("valid parameters");
    let rtp = RegionRtp::paper();
    let mut region_rng = Stream::seed_from_u64(3);
    let regions = (0..rtp.rtp.trials)
        .map(|_| {
            FixedRegions::draw(
                &world,
                1,
                0.1,
                RegionDraw::Exact,
                world.value_range(),
                &mut region_rng,
            )
            .expect("valid")
        })
        .collect();
    let mut aux = task.learner(&full, &aux_params).expect("valid parameters");
    let mut hook = PerturbedTables::new(&aux.table, regions, world.discount(), None, false);
    for _ in 0..300 {
        aux.run_episode(&mut env, &mut hook, &mut rng);
    }
    let mut probe = aux.clone();
    let mut probe_hook = hook.clone();
    let before = probe.steps_done();
    for _ in 0..batch {
        probe.run_episode(&mut env, &mut probe_hook, &mut rng);
    }
    group.throughput(Throughput::Elements(probe.steps_done() - before));
    group.sample_size(20);
    group.bench_function("auxiliary_rtp_k10_20_episodes", |b| {
        b.iter(|| {
            for _ in 0..batch {
                aux.run_episode(&mut env, &mut hook, &mut rng);
            }
            black_box(aux.steps_done())
        })
    });

    // Rollouts from the cell centres with the default options (8 per start,
    // horizon 200).
    let mut evaluator = task.evaluator().expect("valid options");
    group.throughput(Throughput::Elements(1));
    group.bench_function("monte_carlo_evaluation", |b| {
        b.iter(|| black_box(evaluator.evaluate(&learner.table).expect("starts in empty cells")))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
