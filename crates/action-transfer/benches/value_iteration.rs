//! Value iteration to residual 1e-6 on a 100x100 open map (10,000 states,
//! 164 actions), with the search over each direction's p (the default) and
//! with the scan of every action (`full_scan`), which give the same values
//! bit for bit; and the greedy policy of the solution both ways.

use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions, value_iteration};
use criterion::{Criterion, criterion_group, criterion_main};

mod common;

use common::open_map;

fn bench(c: &mut Criterion) {
    let map = Map::parse(&open_map(100), false).expect("a valid map");
    let (mdp, _) = GridWorld::default().compile(&map).expect("a valid task");
    let options = SolveOptions::with_tolerance(1e-6);
    let solution = value_iteration(&mdp, Restriction::default(), options);
    eprintln!(
        "100x100 open map: {} sweeps to residual {:.1e}",
        solution.sweeps, solution.residual
    );
    let mut group = c.benchmark_group("value_iteration");
    group.sample_size(10);
    group.bench_function("open_100x100_tol1e-6", |b| {
        b.iter(|| value_iteration(&mdp, Restriction::default(), options))
    });
    let full = SolveOptions {
        full_scan: true,
        ..options
    };
    group.bench_function("open_100x100_tol1e-6_full_scan", |b| {
        b.iter(|| value_iteration(&mdp, Restriction::default(), full))
    });
    // Solve and policy at the default tolerance (what `atx solve` does).
    let default = SolveOptions::default();
    group.bench_function("open_100x100_solve_and_policy", |b| {
        b.iter(|| OptimalSolution::solve(&mdp, Restriction::default(), default))
    });
    let full = SolveOptions {
        full_scan: true,
        ..default
    };
    group.bench_function("open_100x100_solve_and_policy_full_scan", |b| {
        b.iter(|| OptimalSolution::solve(&mdp, Restriction::default(), full))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
