//! Figure 8 with truly continuous actions, from the library alone: the
//! continuous optimum beside the discrete one on the shipped maps, the sets
//! (F; O from the primary's optimum; T and R from each auxiliary map, R by
//! exact RTP with the paper's phi = 0.1 and k = 10; width 0.01), the best
//! value each set allows on the primary, and learning curves of the primary
//! with each set (the generic Q-learner with the paper's parameters, tile
//! coding over p), compared by Welch's t-test at level 0.01.
//!
//! `cargo run --release -p action-transfer --example continuous_actions [RUNS] [EPISODES]`
//! (default 20 runs of 30,000 episodes, checkpoints every 500 episodes).

use action_transfer::continuous_actions::{
    ContinuousActionLearning, ContinuousActionSet, ContinuousActionWorld, ContinuousOptimum, SetOptions,
    distance_to_grid, optimal_set, regular_transfer, restricted_optimum,
};
use action_transfer::experiment::compare::{Relation, holds_from, relation};
use action_transfer::experiment::{MeanCurve, Runs};
use action_transfer::gridworld::Map;
use action_transfer::learn::{BestSoFar, QLearning};
use action_transfer::rng::stream;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::{Rtp, rtp_exact};

const MAPS: [(&str, &str); 5] = [
    ("primary", include_str!("../maps/primary.txt")),
    ("aux_a", include_str!("../maps/aux_a.txt")),
    ("aux_b", include_str!("../maps/aux_b.txt")),
    ("aux_c", include_str!("../maps/aux_c.txt")),
    ("aux_d", include_str!("../maps/aux_d.txt")),
];
const SEED: u64 = 1;
const WIDTH: f64 = 0.01;
const CHECKPOINT: usize = 500;
const ALPHA: f64 = 0.01;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let runs: usize = args.next().map_or(Ok(20), |a| a.parse())?;
    let episodes: usize = args.next().map_or(Ok(30_000), |a| a.parse())?;
    let world = ContinuousActionWorld::default();
    let options = SolveOptions::with_tolerance(1e-10);
    let mut tasks = Vec::new();
    println!("## Optima (average state value over all states)\n");
    println!(
        "| map | states | discrete | continuous | gain | optimal p off the 0.01 grid | largest distance |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, text) in MAPS {
        let map = Map::parse(text, false)?;
        let task = world.compile(&map)?;
        let (mdp, _) = world.discrete().compile(&map)?;
        let d = OptimalSolution::solve(&mdp, Restriction::default(), options)
            .solution
            .average_value();
        let c = ContinuousOptimum::solve(&task, None, options);
        let ps = c.optimal_p(&task);
        let off = ps.iter().filter(|&&(_, p)| distance_to_grid(p) > 1e-6).count();
        let far = ps.iter().map(|&(_, p)| distance_to_grid(p)).fold(0.0, f64::max);
        let cv = c.solution.average_value();
        println!(
            "| {name} | {} | {d:.6} | {cv:.6} | {:.1e} | {off} of {} | {far:.4} |",
            task.n_states(),
            cv - d,
            ps.len()
        );
        tasks.push((name, task));
    }
    let primary = &tasks[0].1;
    let optimum = ContinuousOptimum::solve(primary, None, options)
        .solution
        .average_value();
    let mut sets = vec![
        ("F".to_string(), ContinuousActionSet::full(&world)),
        ("O".to_string(), optimal_set(primary, WIDTH, options)?),
    ];
    for (i, (name, aux)) in tasks.iter().enumerate().skip(1) {
        sets.push((format!("T-{name}"), regular_transfer(aux, WIDTH, options)?));
        let mut rng = stream(SEED, &format!("aux/{name}"), i as u64);
        sets.push((
            format!("R-{name}"),
            rtp_exact(
                aux,
                &Rtp::paper(),
                SetOptions {
                    width: WIDTH,
                    solve: options,
                },
                &mut rng,
            )?,
        ));
    }
    let params = QLearning::paper(episodes);
    println!("\n## Sets and curves ({runs} runs of {episodes} episodes; optimum {optimum:.4})\n");
    println!(
        "| set | intervals | measure of p per direction (N, S, E, W) | best value on the primary | final value, mean ± s.e. |"
    );
    println!("|---|---|---|---|---|");
    let mut curves = Vec::new();
    for (name, set) in &sets {
        let best = restricted_optimum(primary, set, options).solution.average_value();
        let task = ContinuousActionLearning::new(primary, set, &params.coding)?;
        let label = format!("primary/{name}");
        let batch = Runs {
            task: &task,
            set: task.action_set(),
            params: &params,
            checkpoint_every: CHECKPOINT,
            seed: SEED,
            label: &label,
            readmit: None,
        };
        let mean = MeanCurve::of(&batch.run(0..runs, &|_, _| {})?, BestSoFar::Learned);
        let last = mean.best.last().expect("a checkpoint");
        let m = set.measure();
        println!(
            "| {name} | {} | {:.3}, {:.3}, {:.3}, {:.3} | {best:.4} | {:.3} ± {:.3} |",
            set.segments().len(),
            m[0],
            m[1],
            m[2],
            m[3],
            last.mean,
            last.std_error
        );
        curves.push((name.clone(), mean));
    }
    let find = |n: &str| &curves.iter().find(|(c, _)| c == n).expect("a curve").1;
    println!(
        "\n## Orderings at level {ALPHA} (Welch), at the last episode and from which episode they hold\n"
    );
    println!("| auxiliary map | pair | at the end | holds from episode |");
    println!("|---|---|---|---|");
    for (name, _) in tasks.iter().skip(1) {
        let (t, r) = (format!("T-{name}"), format!("R-{name}"));
        for (a, b) in [
            ("F", t.as_str()),
            ("F", r.as_str()),
            ("F", "O"),
            (t.as_str(), r.as_str()),
            (r.as_str(), "O"),
        ] {
            let (ca, cb) = (find(a), find(b));
            let rels: Vec<Relation> = ca
                .best
                .iter()
                .zip(&cb.best)
                .map(|(x, y)| relation(x, y, ALPHA).0)
                .collect();
            let end = *rels.last().expect("a checkpoint");
            let from = holds_from(&rels, end).map_or("-".to_string(), |i| ca.episodes[i].to_string());
            println!("| {name} | {a} vs {b} | {a} {} {b} | {from} |", end.symbol());
        }
    }
    Ok(())
}
