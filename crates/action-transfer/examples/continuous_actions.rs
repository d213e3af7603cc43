//! Truly continuous actions on the shipped maps: the continuous optimum
//! beside the discrete one, the transferred sets (O, T and RTP from each
//! auxiliary map, width 0.01), the best value each set allows on the
//! primary, and short learning curves with F, O, T and R.
//!
//! `cargo run --release -p action-transfer --example continuous_actions [RUNS] [EPISODES]`

use action_transfer::continuous_actions::{
    ContinuousActionLearning, ContinuousActionSet, ContinuousActionWorld, ContinuousOptimum,
    distance_to_grid, optimal_set, regular_transfer, restricted_optimum, rtp_exact,
};
use action_transfer::gridworld::Map;
use action_transfer::learn::{QLearning, learning_curve};
use action_transfer::rng::stream;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::stats::Summary;
use action_transfer::transfer::Rtp;

const MAPS: [(&str, &str); 5] = [
    ("primary", include_str!("../../../maps/primary.txt")),
    ("aux_a", include_str!("../../../maps/aux_a.txt")),
    ("aux_b", include_str!("../../../maps/aux_b.txt")),
    ("aux_c", include_str!("../../../maps/aux_c.txt")),
    ("aux_d", include_str!("../../../maps/aux_d.txt")),
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let runs: usize = args.next().map_or(Ok(5), |a| a.parse())?;
    let episodes: usize = args.next().map_or(Ok(5000), |a| a.parse())?;
    let world = ContinuousActionWorld::default();
    let options = SolveOptions::with_tolerance(1e-10);
    let width = 0.01;
    let mut tasks = Vec::new();
    println!("map      states  discrete  continuous  off-grid p (of decision states)  largest distance");
    for (name, text) in MAPS {
        let map = Map::parse(text, false)?;
        let task = world.compile(&map)?;
        let (mdp, _) = world.discrete().compile(&map)?;
        let d = OptimalSolution::solve(&mdp, Restriction::default(), options);
        let c = ContinuousOptimum::solve(&task, None, options);
        let ps = c.optimal_p(&task);
        let off = ps.iter().filter(|&&(_, p)| distance_to_grid(p) > 1e-6).count();
        let far = ps.iter().map(|&(_, p)| distance_to_grid(p)).fold(0.0, f64::max);
        println!(
            "{name:8} {:6}  {:.6}  {:.6}    {off}/{}  {far:.4}",
            task.n_states(),
            d.solution.average_value(),
            c.solution.average_value(),
            ps.len()
        );
        tasks.push((name, task));
    }
    let primary = &tasks[0].1;
    let mut sets = vec![
        ("F".to_string(), ContinuousActionSet::full(&world)),
        ("O".to_string(), optimal_set(primary, width, options)?),
    ];
    for (i, (name, aux)) in tasks.iter().enumerate().skip(1) {
        sets.push((format!("T-{name}"), regular_transfer(aux, width, options)?));
        let mut rng = stream(1, &format!("rtp/{name}"), i as u64);
        sets.push((
            format!("R-{name}"),
            rtp_exact(aux, &Rtp::paper(), width, options, &mut rng)?,
        ));
    }
    let params = QLearning::paper(episodes);
    println!(
        "\nset       intervals  measure(N,S,E,W)          best on primary  learned (mean +- se over {runs} runs, {episodes} episodes)"
    );
    for (name, set) in &sets {
        let best = restricted_optimum(primary, set, options);
        let task = ContinuousActionLearning::new(primary, set, &params.coding)?;
        let finals: Vec<f64> = (0..runs)
            .map(|r| {
                let mut rng = stream(1, name, r as u64);
                let curve =
                    learning_curve(&task, task.action_set(), &params, episodes, &mut rng).expect("valid");
                *curve.best.last().expect("a point")
            })
            .collect();
        let summary = Summary::of(&finals);
        let m = set.measure();
        println!(
            "{name:9} {:9}  {:.3},{:.3},{:.3},{:.3}  {:15.4}  {:.3} +- {:.3}",
            set.segments().len(),
            m[0],
            m[1],
            m[2],
            m[3],
            best.solution.average_value(),
            summary.mean,
            summary.std_error
        );
    }
    Ok(())
}
