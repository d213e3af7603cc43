//! Action transfer and RTP on mountain car, a domain with no model: learn an
//! auxiliary task (a stronger engine), transfer its actions (regular and
//! RTP), and learn the primary task (Sutton & Barto's car) with the full set
//! and with each transferred set. Prints each set's size and the curves'
//! final values (mean and standard error of the best-so-far Monte Carlo
//! value over the runs).
//!
//! `cargo run --release -p action-transfer --example mountain_car`

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::Runs;
use action_transfer::learn::BestSoFar;
use action_transfer::learn::{QLearning, Schedule, StateTiling};
use action_transfer::mountain_car::{MountainCar, MountainCarOptions, MountainCarTask};
use action_transfer::rng::stream;
use action_transfer::stats::Summary;
use action_transfer::transfer::{AuxiliaryRtp, Rtp, ValueRange, learn_auxiliary};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let primary = MountainCarTask::new(MountainCar::new(MountainCarOptions::default())?);
    let auxiliary = MountainCarTask::new(MountainCar::new(MountainCarOptions {
        power: 0.0015,
        ..MountainCarOptions::default()
    })?);

    // The auxiliary solver: tabular over the throttle, one state tiling of
    // 1/16 of each range, annealed; values are negative, so Q0 = 0 is
    // optimistic. (With Q0 = v_min = -100 no episode reached the goal in
    // 20,000 episodes of 1,000 steps.)
    let solver = QLearning {
        steps_per_episode: 1000,
        initial_q: 0.0,
        state_tiling: StateTiling {
            tilings: 1,
            tile_width: 0.5,
        },
        ..QLearning::annealed(20_000)
    };
    let rtp = AuxiliaryRtp {
        rtp: Rtp {
            value_range: ValueRange::Model,
            ..Rtp::paper()
        },
        clip_targets: false,
    };
    let solved = learn_auxiliary(
        &auxiliary,
        &solver,
        Some(&rtp),
        &mut stream(1, "aux", 0),
        &mut |_| {},
    )?;
    let regular = solved.regular;
    let rtp_set = solved.rtp.expect("RTP ran");
    println!(
        "auxiliary (power 0.0015): {} steps; regular transfer keeps {} of 41 throttles, RTP {}",
        solved.steps,
        regular.len(),
        rtp_set.len()
    );

    // The primary learner: the book's step size (0.5, divided over the 8
    // tilings of 8 x 8 tiles over (x, v)), epsilon 0.05, tile coding over
    // the throttle.
    let learner = QLearning {
        steps_per_episode: 1000,
        initial_q: 0.0,
        ..QLearning::paper(300)
    };
    let learner = QLearning {
        alpha: Schedule::Constant(0.5),
        epsilon: Schedule::Constant(0.05),
        ..learner
    };
    let full = ActionSet::full(41);
    for (name, set) in [("F", &full), ("T", &regular), ("R", &rtp_set)] {
        let curves = Runs {
            task: &primary,
            set,
            params: &learner,
            checkpoint_every: 50,
            seed: 1,
            label: name,
            readmit: None,
        }
        .run(0..8, &|_, _| {})?;
        let at = |i: usize| {
            Summary::of(
                &curves
                    .iter()
                    .map(|c| c.best(BestSoFar::Learned)[i])
                    .collect::<Vec<_>>(),
            )
        };
        let (early, last) = (at(2), at(curves[0].values.len() - 1));
        println!(
            "{name} ({:2} actions): best value after 100 episodes {:8.2} +- {:.2}, after 300 {:8.2} +- {:.2}",
            set.len(),
            early.mean,
            early.std_error,
            last.mean,
            last.std_error
        );
    }
    Ok(())
}
