//! The Figure 8 experiment from the library alone, on the shipped grid
//! world maps: the paper's protocol, the runner and an in-memory store, then
//! the Welch ordering of T and R against F at the last checkpoint. A small
//! configuration (10 runs, 3,000 episodes, auxiliary tasks solved exactly)
//! so that it finishes in seconds: `cargo run --release --example
//! figure8_library`.

use std::error::Error;

use action_transfer::experiment::compare::relation;
use action_transfer::experiment::{CurveId, MemoryStore, PaperProtocol, Plan, execute};
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::BestSoFar;
use action_transfer::learn::QLearning;
use action_transfer::stats::Summary;
use action_transfer::transfer::{AuxiliaryRtp, Rtp, Solver};

fn main() -> Result<(), Box<dyn Error>> {
    std::env::set_current_dir(env!("CARGO_MANIFEST_DIR"))?;
    let world = GridWorld::default();
    let load = |name: &str| -> Result<_, Box<dyn Error>> {
        let text = std::fs::read_to_string(format!("maps/{name}.txt"))?;
        Ok(world.compile(&Map::parse(&text, false)?)?.0)
    };
    let aux_names: Vec<String> = ["aux_a", "aux_b", "aux_c", "aux_d"].map(String::from).to_vec();
    let protocol = PaperProtocol {
        primary: load("primary")?,
        primary_name: "primary".into(),
        auxiliary: aux_names.iter().map(|n| load(n)).collect::<Result<_, _>>()?,
        aux_names: aux_names.clone(),
        sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
        learner: QLearning::paper(3000),
        auxiliary_learner: QLearning::annealed(1),
        own_learner: QLearning::annealed(1),
        solver: Solver::Exact,
        rtp: AuxiliaryRtp {
            rtp: Rtp::paper(),
            clip_targets: false,
        },
        seed: 1,
        checkpoint_every: 100,
        readmit: Default::default(),
    };
    let plan = Plan {
        aux_names: aux_names.clone(),
        random_subset: false,
        readmit: false,
        runs: 10,
    };
    let store = MemoryStore::new();
    let complete = execute(&plan, &protocol, &store, None, &())?;
    assert!(complete);
    let last = |curve: CurveId| {
        let runs = store.runs(curve);
        Summary::of(
            &runs
                .iter()
                .map(|r| *r.best(BestSoFar::Learned).last().unwrap())
                .collect::<Vec<_>>(),
        )
    };
    let full = last(CurveId::Full);
    println!(
        "F: {:.3} +- {:.3} (O: {:.3})",
        full.mean,
        full.std_error,
        last(CurveId::Own).mean
    );
    for i in 0..aux_names.len() {
        for curve in [CurveId::Regular(i), CurveId::Rtp(i)] {
            let s = last(curve);
            let (rel, test) = relation(&s, &full, 0.01);
            println!(
                "{:8} {:.3} +- {:.3}  {} F (p = {:.1e}, {} actions)",
                curve.name(&plan.aux_names),
                s.mean,
                s.std_error,
                rel.symbol(),
                test.p_value,
                store.set(curve).map_or(0, |set| set.len()),
            );
        }
    }
    Ok(())
}
