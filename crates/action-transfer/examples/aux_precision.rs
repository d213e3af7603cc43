//! What precision solving an auxiliary task model-free demands.
//!
//! A greedy policy whose action at every state is within `delta` of the
//! best `Q*` loses at most `delta / (1 - gamma)` of value anywhere, so a
//! mean loss of 1e-3 is guaranteed by `delta = 1e-3 (1 - gamma) = 5e-5`
//! (and little larger a `delta` can reach it: losses add up along the
//! paths). For every decision state of each map given (default: the
//! shipped auxiliary maps) this computes, from the exact solution: the gap
//! between the optimal action's `Q*` and the best other action's (mostly
//! the same direction one step of p away: `Q*(s, d, p)` is a concave
//! quadratic in p, so that gap is at most about `1e-4`), the standard
//! deviation `sigma` of the Q-learning target `r + gamma V*(s')` under the
//! optimal action (the noise of one sample), the number of actions within
//! `10 delta` of the best (the contenders a learner must tell apart), and
//! the samples per contender a tabular estimate needs for the difference of
//! two estimates to have a standard deviation of `delta / 2`: `n = 2 (2
//! sigma / delta)^2`. It prints medians over states and the total (every
//! contender of every state) against the budget: 10^8 steps.
//!
//! ```text
//! cargo run --release --example aux_precision [MAP...]
//! ```

use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};

fn main() {
    let mut paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        let maps = concat!(env!("CARGO_MANIFEST_DIR"), "/maps/");
        paths = ["aux_a", "aux_b", "aux_c", "aux_d"]
            .iter()
            .map(|m| format!("{maps}{m}.txt"))
            .collect();
    }
    let delta = 1e-3 * (1.0 - 0.95);
    println!(
        "map | decision states | gap to the runner-up, median | sigma, median | contenders per state, median | samples per contender, median | samples needed, total"
    );
    for path in &paths {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
        let map = Map::parse(&text, false).unwrap_or_else(|e| panic!("{path}: {e}"));
        let (mdp, _) = GridWorld::default().compile(&map).expect("a valid map");
        let optimal = OptimalSolution::solve(&mdp, Restriction::default(), SolveOptions::default());
        let v = optimal.values();
        let f = mdp.factored().expect("grid worlds are factored");
        let mut q = vec![0.0; mdp.n_actions()];
        let (mut gaps, mut sigmas, mut needs, mut contenders) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut total = 0.0;
        for s in mdp.decision_states() {
            mdp.q_row(s, v, &mut q);
            let best = optimal.policy[s];
            let second = (0..q.len())
                .filter(|&a| a != best)
                .map(|a| q[a])
                .fold(f64::NEG_INFINITY, f64::max);
            let gap = q[best] - second;
            let probabilities = f.outcome_probabilities(f.class_of(s), best);
            let next: Vec<f64> = f.successors(s).map(|n| mdp.gamma() * v[n]).collect();
            let mean: f64 = probabilities.iter().zip(&next).map(|(p, x)| p * x).sum();
            let variance: f64 = probabilities
                .iter()
                .zip(&next)
                .map(|(p, x)| p * (x - mean).powi(2))
                .sum();
            let sigma = variance.sqrt();
            let near = q.iter().filter(|&&x| x >= q[best] - 10.0 * delta).count();
            let need = 2.0 * (2.0 * sigma / delta).powi(2);
            total += need * near as f64;
            gaps.push(gap);
            sigmas.push(sigma);
            needs.push(need);
            contenders.push(near as f64);
        }
        let median = |xs: &mut Vec<f64>| {
            xs.sort_by(f64::total_cmp);
            xs[xs.len() / 2]
        };
        let name = std::path::Path::new(path)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        println!(
            "{name} | {} | {:.1e} | {:.3} | {} | {:.1e} | {:.1e}",
            gaps.len(),
            median(&mut gaps),
            median(&mut sigmas),
            median(&mut contenders),
            median(&mut needs),
            total
        );
    }
}
