//! Q-learning step rate on the shipped primary map (tile-coded over p, and
//! polynomial in p of degree 2; full 164-action set), and the auxiliary run
//! with k = 10 RTP tables (tabular and polynomial over p). Criterion reports
//! time per 10-episode batch (1,000 steps): steps/s = 1000 / time.

use std::hint::black_box;

use action_transfer::action_set::ActionSet;
use action_transfer::env::FiniteEnv;
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::{ActionCoding, QLearning, Task};
use action_transfer::rng::Stream;
use action_transfer::transfer::{AuxiliaryRtp, Rtp, learn_auxiliary};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;

const PRIMARY: &str = include_str!("../maps/primary.txt");

fn bench(c: &mut Criterion) {
    let map = Map::parse(PRIMARY, false).expect("the shipped map");
    let (mdp, _) = GridWorld::default().compile(&map).expect("a valid task");
    let full = ActionSet::full(mdp.n_actions());
    let mut env = FiniteEnv::new(&mdp);

    let mut group = c.benchmark_group("q_learning");
    group.throughput(Throughput::Elements(1000));
    let polynomial = ActionCoding::Polynomial { degree: 2 };
    for (name, coding) in [
        ("primary_full_tile_coded_1000_steps", ActionCoding::default()),
        ("primary_full_polynomial_1000_steps", polynomial),
    ] {
        let params = QLearning {
            coding,
            ..QLearning::paper(usize::MAX)
        }
        .check()
        .expect("valid parameters");
        let mut learner = mdp.learner(&full, &params).expect("valid parameters");
        let mut rng = Stream::seed_from_u64(1);
        // Warm up past the optimistic start so the bench measures steady state.
        for _ in 0..2000 {
            learner.run_episode(&mut env, &mut (), &mut rng);
        }
        group.bench_function(name, |b| {
            b.iter(|| {
                for _ in 0..10 {
                    learner.run_episode(&mut env, &mut (), &mut rng);
                }
                black_box(learner.table.best(0))
            })
        });
    }
    group.sample_size(10);
    group.throughput(Throughput::Elements(100 * 1000));
    for (name, coding) in [
        ("auxiliary_rtp_k10_100000_steps", None),
        ("auxiliary_rtp_k10_polynomial_100000_steps", Some(polynomial)),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut params = QLearning::annealed(1000);
                if let Some(coding) = coding {
                    params.coding = coding;
                }
                let rtp = AuxiliaryRtp {
                    rtp: Rtp::paper(),
                    clip_targets: false,
                };
                let mut rng = Stream::seed_from_u64(2);
                black_box(learn_auxiliary(&mdp, &params, Some(&rtp), &mut rng, &mut |_| {}).expect("valid"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
