//! Regular transfer and RTP from the misleading corner map (the README's
//! library example): `cargo run --release --example corner_map`.

use std::error::Error;

use action_transfer::action_set::ActionSet;
use action_transfer::gridworld::{GridWorld, Map};
use action_transfer::learn::BestSoFar;
use action_transfer::learn::{QLearning, learning_curve};
use action_transfer::rng::stream;
use action_transfer::solve::SolveOptions;
use action_transfer::transfer::{Rtp, rtp_exact};

fn main() -> Result<(), Box<dyn Error>> {
    // Paths as from the crate's directory (its maps/ are the shipped maps),
    // wherever this runs.
    std::env::set_current_dir(env!("CARGO_MANIFEST_DIR"))?;
    // The library example of README.md and docs/guide/library.md, line for
    // line (a test checks it):
    let world = GridWorld::default();
    let read = |name: &str| std::fs::read_to_string(format!("maps/{name}.txt"));
    let (aux, _) = world.compile(&Map::parse(&read("aux_a")?, false)?)?;
    let (primary, _) = world.compile(&Map::parse(&read("primary")?, false)?)?;
    let regular = ActionSet::optimal(&aux, SolveOptions::default()); // only S and E
    let mut rng = stream(1, "example", 0);
    let rtp = rtp_exact(&aux, &Rtp::paper(), SolveOptions::default(), &mut rng)?; // all four directions
    let curve = learning_curve(&primary, &rtp, &QLearning::paper(5000), 1000, &mut rng)?;
    println!(
        "RTP set, one run: best average value {:.3}",
        curve.best(BestSoFar::Learned).last().unwrap()
    );
    // (end of the docs' example)

    let directions = |set: &ActionSet| {
        let mut d: Vec<&str> = set
            .actions()
            .iter()
            .map(|&a| aux.actions().group_name(a))
            .collect();
        d.dedup();
        d.join(" ")
    };
    println!(
        "regular transfer: {} actions, directions {}",
        regular.len(),
        directions(&regular)
    );
    println!(
        "RTP:              {} actions, directions {}",
        rtp.len(),
        directions(&rtp)
    );

    for (name, set) in [("regular", &regular), ("RTP", &rtp)] {
        let curve = learning_curve(&primary, set, &QLearning::paper(5000), 1000, &mut rng)?;
        println!(
            "primary with {name:<7}: best average value {:.3} after 5,000 episodes",
            curve.best(BestSoFar::Learned).last().unwrap()
        );
    }
    Ok(())
}
