//! What the machine does with the memory patterns of the three hot loops,
//! stripped of everything else (docs/performance.md, "Where the limit is"):
//!
//! * `draws`: `f32` draws from the project's stream (xoshiro256++);
//! * `primary_pattern`: one primary Q-learning step's unavoidable work: two
//!   draws, the cached maximum of a random next row read, and 15 contiguous
//!   `f32` of a random row of a 169 x 164 table read, updated and written
//!   (the tile kernel's neighbours), plus that row's cached maximum;
//! * `auxiliary_pattern`: one auxiliary step with k = 10 perturbed tables:
//!   two draws, the learner's entry and maxima as above with one entry, and
//!   for the 10 tables side by side (16 lanes, one 64-byte line per entry)
//!   the line of the next state's maxima read and the line of `Q(s, a)` and
//!   of the state's maxima read, updated and written;
//! * `value_iteration_pattern`: one Gauss-Seidel sweep of a 100 x 100 grid
//!   where each state reads its four neighbours' values and evaluates two
//!   actions per direction (the fewest that decide a concave quadratic's
//!   maximum over a grid: the points either side of its vertex), five
//!   outcome terms each, from a table in L1.
//!
//! Throughput is per step (or per state backup); divide a real loop's rate
//! by the pattern's for the fraction of the limit reached.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const STATES: usize = 169;
const ACTIONS: usize = 164;
const STEPS: usize = 1000;

/// `u` in `[0, 1)` to an index below `n`.
#[inline(always)]
fn index(u: f32, n: usize) -> usize {
    ((u * n as f32) as usize).min(n - 1)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("limits");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);

    group.throughput(Throughput::Elements(STEPS as u64));
    group.bench_function("draws_1000", |b| {
        b.iter(|| {
            let mut x = 0.0f32;
            for _ in 0..STEPS {
                x += rng.random::<f32>();
            }
            black_box(x)
        })
    });

    let mut q = vec![10.0f32; STATES * ACTIONS];
    let mut best = vec![10.0f32; STATES];
    group.bench_function("primary_pattern_1000_steps", |b| {
        b.iter(|| {
            for _ in 0..STEPS {
                let u = rng.random::<f32>();
                let v = rng.random::<f32>();
                let s = index(u, STATES);
                let next = index(v, STATES);
                let a = index(v, ACTIONS - 15);
                let target = -0.5 + 0.95 * best[next];
                let row = &mut q[s * ACTIONS + a..s * ACTIONS + a + 15];
                let step = 0.1 * (target - row[7]);
                let mut m = f32::NEG_INFINITY;
                for x in row.iter_mut() {
                    *x += step * 0.125;
                    m = m.max(*x);
                }
                best[s] = best[s].max(m);
            }
            black_box(best[0])
        })
    });

    const LANES: usize = 16;
    let mut learner = vec![10.0f32; STATES * ACTIONS];
    let mut learner_best = vec![10.0f32; STATES];
    let mut stack = vec![10.0f32; STATES * ACTIONS * LANES];
    let mut stack_best = vec![10.0f32; STATES * LANES];
    group.bench_function("auxiliary_pattern_1000_steps", |b| {
        b.iter(|| {
            for _ in 0..STEPS {
                let u = rng.random::<f32>();
                let v = rng.random::<f32>();
                let s = index(u, STATES);
                let next = index(v, STATES);
                let a = index(v, ACTIONS);
                let e = &mut learner[s * ACTIONS + a];
                *e += 0.1 * (-0.5 + 0.95 * learner_best[next] - *e);
                learner_best[s] = learner_best[s].max(*e);
                let next_best: [f32; LANES] = stack_best[next * LANES..][..LANES].try_into().unwrap();
                let entry = &mut stack[(s * ACTIONS + a) * LANES..][..LANES];
                let here = &mut stack_best[s * LANES..][..LANES];
                for j in 0..LANES {
                    entry[j] += 0.1 * (-0.5 + 0.95 * next_best[j] - entry[j]);
                    here[j] = here[j].max(entry[j]);
                }
            }
            black_box(stack_best[0])
        })
    });

    // Value iteration: per direction, two actions (p_lo, p_lo + 0.01) of
    // five outcome probabilities affine in p.
    let side = 100;
    let n = side * side;
    let mut values = vec![0.0f64; n];
    let t: Vec<[f64; 5]> = (0..41)
        .map(|i| {
            let p = 0.5 + 0.01 * i as f64;
            let q = (1.0 - p) / 3.0;
            [p, q, q, q, 0.0]
        })
        .collect();
    let r: Vec<f64> = (0..41).map(|i| -(0.5 + 0.01 * i as f64).powi(2)).collect();
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("value_iteration_pattern_100x100_sweep", |b| {
        b.iter(|| {
            for s in 0..n {
                let (row, col) = (s / side, s % side);
                let up = if row > 0 { s - side } else { s };
                let down = if row + 1 < side { s + side } else { s };
                let right = if col + 1 < side { s + 1 } else { s };
                let left = if col > 0 { s - 1 } else { s };
                let w = [values[up], values[down], values[right], values[left], values[s]].map(|x| 0.95 * x);
                let mut m = f64::NEG_INFINITY;
                for d in 0..4 {
                    // A guess of the vertex from the values (as a search must).
                    let lo = (((w[d] - w[(d + 1) % 4]).abs() * 7.0) as usize).min(39);
                    for a in [lo, lo + 1] {
                        let mut x = r[a];
                        for o in 0..5 {
                            x += t[a][(o + d) % 5] * w[o];
                        }
                        m = m.max(x);
                    }
                }
                values[s] = if s == n / 3 { 10.0 } else { m };
            }
            black_box(values[0])
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
