//! Issue 11's performance target: value iteration with the closed-form `p`
//! on the 100x100 open map to residual 1e-6, beside the discrete value
//! iteration (164 actions) on the same map in the same run; target at most
//! 1.5 times the discrete time.

use action_transfer::continuous_actions::{ContinuousActionWorld, value_iteration as continuous_vi};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::solve::{Restriction, SolveOptions, value_iteration};
use criterion::{Criterion, criterion_group, criterion_main};

fn open_map(size: usize) -> String {
    let mut text = String::new();
    for row in 0..size {
        for col in 0..size {
            text.push(if (row, col) == (size / 3, size / 3) {
                'G'
            } else {
                '.'
            });
        }
        text.push('\n');
    }
    text
}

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
}

criterion_group!(benches, bench);
criterion_main!(benches);
