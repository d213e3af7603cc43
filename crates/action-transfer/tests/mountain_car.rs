//! Mountain car: the book's dynamics, and the generic pipeline (learner,
//! Monte Carlo curves, regular transfer and RTP) on a domain with no model,
//! monomorphised and through `dyn Environment`.

use action_transfer::action_set::ActionSet;
use action_transfer::env::{Environment, Step};
use action_transfer::learn::BestSoFar;
use action_transfer::learn::{QLearning, StateTiling, Task, learning_curve};
use action_transfer::mountain_car::{MountainCar, MountainCarOptions, MountainCarTask};
use action_transfer::rng::{Stream, stream};
use action_transfer::transfer::{AuxiliaryRtp, Rtp, learn_auxiliary};

fn car() -> MountainCar {
    MountainCar::new(MountainCarOptions::default()).unwrap()
}

#[test]
fn one_step_follows_the_book() {
    let car = car();
    let full = car.action_space().find("+1.00").unwrap();
    let coast = car.action_space().find("+0.00").unwrap();
    // v' = v + 0.001 a - 0.0025 cos(3x), x' = x + v'.
    let ([x, v], done) = car.transition([-0.5, 0.01], full);
    let v_expected = 0.01 + 0.001 - 0.0025 * (-1.5f64).cos();
    assert!((v - v_expected).abs() < 1e-15 && (x - (-0.5 + v_expected)).abs() < 1e-15 && !done);
    // The left wall stops the car.
    let ([x, v], _) = car.transition([-1.19, -0.05], coast);
    assert_eq!((x, v), (-1.2, 0.0));
    // Velocity is bounded.
    let (_, v) = (
        car.transition([0.0, 0.07], full).0[0],
        car.transition([0.0, 0.07], full).0[1],
    );
    assert!(v <= 0.07);
    // Crossing the goal terminates.
    assert!(car.transition([0.49, 0.05], full).1);
    assert_eq!(car.throttle(0), -1.0);
    assert_eq!(car.throttle(40), 1.0);
}

#[test]
fn bad_options_are_refused() {
    for options in [
        MountainCarOptions {
            power: 0.0,
            ..Default::default()
        },
        MountainCarOptions {
            levels: 1,
            ..Default::default()
        },
        MountainCarOptions {
            gamma: 1.0,
            ..Default::default()
        },
        MountainCarOptions {
            goal: 2.0,
            ..Default::default()
        },
    ] {
        assert!(MountainCar::new(options).is_err(), "{options:?}");
    }
}

/// Swinging (throttle with the velocity's sign) reaches the goal; the
/// returned reward is -1 per step.
#[test]
fn an_energy_pumping_policy_reaches_the_goal() {
    let mut car = car();
    let mut rng = stream(1, "mc", 0);
    let (mut s, ()) = car.reset(&mut rng);
    let (back, forward) = (0, 40);
    let mut steps = 0;
    loop {
        let a = if s[1] < 0.0 { back } else { forward };
        let step: Step<[f64; 2]> = car.step(a, &mut rng);
        assert_eq!(step.reward, -1.0);
        steps += 1;
        if step.terminated {
            break;
        }
        s = step.observation;
        assert!(steps < 400, "did not reach the goal");
    }
    assert!(steps > 50, "{steps} steps is too fast for this hill");
}

fn small_task() -> MountainCarTask {
    let mut task = MountainCarTask::new(car());
    task.evaluation.starts.truncate(3);
    task
}

fn primary_params(episodes: usize) -> QLearning {
    QLearning {
        steps_per_episode: 500,
        initial_q: 0.0,
        alpha: action_transfer::learn::Schedule::Constant(0.5),
        epsilon: action_transfer::learn::Schedule::Constant(0.05),
        ..QLearning::paper(episodes)
    }
}

#[test]
fn learning_improves_and_does_not_depend_on_dispatch() {
    let task = small_task();
    let set = ActionSet::full(41);
    let params = primary_params(150);
    let curve = learning_curve(&task, &set, &params, 50, &mut stream(3, "mc", 0)).unwrap();
    assert_eq!(curve.episodes, vec![0, 50, 100, 150]);
    assert!(
        curve.best(BestSoFar::Learned)[1..]
            .windows(2)
            .all(|w| w[1] >= w[0])
    );
    // The untrained greedy policy never reaches the goal within 1,000 steps
    // (value -(1 - 0.99^1000) / 0.01 = -99.996); a learned one does.
    assert!(curve.values[0] < -99.99, "{curve:?}");
    assert!(
        curve.best(BestSoFar::Learned)[3] > -95.0,
        "no improvement: {curve:?}"
    );

    // The same run through `dyn Environment` gives the same table.
    let valid = params.clone().check().unwrap();
    let mut direct = task.learner(&set, &valid).unwrap();
    let mut boxed = task.learner(&set, &valid).unwrap();
    let mut env = task.env();
    let mut dyn_env: Box<dyn Environment<Observation = [f64; 2], Info = ()>> = Box::new(task.env());
    let (mut r1, mut r2): (Stream, Stream) = (stream(4, "mc", 0), stream(4, "mc", 0));
    direct.train(&mut env, &mut (), &mut r1);
    boxed.train(&mut dyn_env, &mut (), &mut r2);
    assert_eq!(direct.steps_done(), boxed.steps_done());
    for p in task.relevance_points() {
        assert_eq!(direct.table.q_row(&p), boxed.table.q_row(&p));
    }
}

#[test]
fn rtp_runs_without_a_model_and_keeps_the_regular_set() {
    let task = small_task();
    let params = QLearning {
        steps_per_episode: 500,
        initial_q: 0.0,
        state_tiling: StateTiling {
            tilings: 1,
            tile_width: 0.5,
        },
        ..QLearning::annealed(200)
    };
    let rtp = AuxiliaryRtp {
        rtp: Rtp::paper(),
        clip_targets: false,
    };
    let solved = learn_auxiliary(&task, &params, Some(&rtp), &mut stream(5, "mc", 0), &mut |_| {}).unwrap();
    let set = solved.rtp.unwrap();
    assert!(solved.regular.actions().iter().all(|&a| set.contains(a)));
    assert!((set.relevance().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert_eq!(solved.perturbed.len(), 10);
    // Each F covers round(0.1 * 100) = 10 of the 10 x 10 cells.
    for p in &solved.perturbed {
        let held = p.fixed.fixed_values().iter().filter(|v| v.is_some()).count();
        assert_eq!(held, 10);
        let (lo, hi) = (-100.0, 0.0);
        assert!(
            p.fixed
                .fixed_values()
                .iter()
                .flatten()
                .all(|v| (lo..=hi).contains(v))
        );
        assert!(task.relevance_points().iter().any(|x| p.fixed.contains(x)));
    }
}
