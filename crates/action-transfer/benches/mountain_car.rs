//! Mountain car through the generic learner: the environment monomorphised
//! into the loop, and the same environment behind `dyn Environment` (as a
//! foreign environment would be plugged in). Full 41-throttle set, 8 state
//! tilings, tile coding over the throttle. Criterion reports time per batch
//! of 10 episodes of at most 500 steps from one fixed, warmed-up state, so
//! both take exactly the same steps, counted once up front: throughput is
//! in steps.

use std::hint::black_box;

use action_transfer::action_set::ActionSet;
use action_transfer::env::Environment;
use action_transfer::learn::{QLearning, Task};
use action_transfer::mountain_car::{MountainCar, MountainCarOptions, MountainCarTask};
use action_transfer::rng::stream;
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let task = MountainCarTask::new(MountainCar::new(MountainCarOptions::default()).expect("valid options"));
    let params = QLearning {
        steps_per_episode: 500,
        initial_q: 0.0,
        ..QLearning::paper(usize::MAX)
    }
    .check()
    .expect("valid parameters");
    let set = ActionSet::full(41);
    // Warm up past the first long episodes; every iteration then starts from
    // this same learner, environment and stream, so both benches take
    // exactly the same steps.
    let mut learner = task.learner(&set, &params).expect("a learner");
    let mut env = task.env();
    let mut rng = stream(1, "bench", 0);
    for _ in 0..200 {
        learner.run_episode(&mut env, &mut (), &mut rng);
    }
    let steps: u64 = {
        let (mut l, mut e, mut r) = (learner.clone(), env.clone(), rng.clone());
        (0..10)
            .map(|_| l.run_episode(&mut e, &mut (), &mut r) as u64)
            .sum()
    };

    let mut group = c.benchmark_group("mountain_car");
    group.throughput(Throughput::Elements(steps));
    group.bench_function("monomorphised_10_episodes", |b| {
        b.iter_batched(
            || (learner.clone(), env.clone(), rng.clone()),
            |(mut l, mut e, mut r)| {
                for _ in 0..10 {
                    l.run_episode(&mut e, &mut (), &mut r);
                }
                black_box(l.steps_done())
            },
            BatchSize::SmallInput,
        )
    });
    group.bench_function("dyn_environment_10_episodes", |b| {
        b.iter_batched(
            || {
                let boxed: Box<dyn Environment<Observation = [f64; 2], Info = ()>> = Box::new(env.clone());
                (learner.clone(), boxed, rng.clone())
            },
            |(mut l, mut e, mut r)| {
                for _ in 0..10 {
                    l.run_episode(&mut e, &mut (), &mut r);
                }
                black_box(l.steps_done())
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
