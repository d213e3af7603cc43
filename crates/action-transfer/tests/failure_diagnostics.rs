//! An auxiliary run that fails names its failure: small tasks built to fail
//! one way each (a collapse, a greedy policy that never terminates, values
//! tied across the actions, a set of every action), and a corridor learned
//! well that gives none of these warnings. The greedy rollouts that judge
//! termination leave the learner's stream and every learned value as they
//! would be without them.

use action_transfer::action_set::ActionSet;
use action_transfer::env::{Environment, ObservationSpace, Step, VectorEnvironment, VectorStep};
use action_transfer::error::{EnvError, ParamError, RunError};
use action_transfer::learn::{ActionValues, Evaluator, QLearning, QTable, Task};
use action_transfer::mdp::ActionSpace;
use action_transfer::rng::{Stream, stream};
use action_transfer::transfer::diagnostics::{Block, Collapse, Diagnostics, ROLLOUTS};
use action_transfer::transfer::{FixedStates, Perturbable, learn_auxiliary, learn_auxiliary_vector};
use rand::RngExt;

/// What each action of a [`Corridor`] does.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Move {
    Left,
    Stay,
    Right,
}

/// A corridor of `n` cells, episodes from cell 0: each action moves as
/// `moves` says, reaching the last cell ends the episode with `goal` (only
/// for the first `pays_for` episodes of an environment, then 0), every
/// other step gives `step`.
#[derive(Debug, Clone)]
struct Corridor {
    n: usize,
    moves: Vec<Move>,
    goal: f64,
    step: f64,
    pays_for: usize,
    gamma: f64,
    initial_q: f64,
    space: ActionSpace,
    observations: ObservationSpace,
    /// Episodes started by this environment.
    resets: usize,
    state: usize,
}

impl Corridor {
    fn new(n: usize, moves: Vec<Move>, goal: f64, step: f64, gamma: f64, initial_q: f64) -> Self {
        let labels = (0..moves.len()).map(|a| format!("a{a}")).collect();
        Self {
            n,
            moves,
            goal,
            step,
            pays_for: usize::MAX,
            gamma,
            initial_q,
            space: ActionSpace::plain(labels),
            observations: ObservationSpace::Discrete(n),
            resets: 0,
            state: 0,
        }
    }

    /// Left, stay, right, then `extra` actions that stay.
    fn with_extra(extra: usize) -> Vec<Move> {
        let mut moves = vec![Move::Left, Move::Stay, Move::Right];
        moves.extend(std::iter::repeat_n(Move::Stay, extra));
        moves
    }
}

impl Environment for Corridor {
    type Observation = usize;
    type Info = ();

    fn observation_space(&self) -> &ObservationSpace {
        &self.observations
    }

    fn action_space(&self) -> &ActionSpace {
        &self.space
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn reset(&mut self, _: &mut Stream) -> (usize, ()) {
        self.resets += 1;
        self.state = 0;
        (0, ())
    }

    fn step(&mut self, action: usize, _: &mut Stream) -> Step<usize> {
        self.state = match self.moves[action] {
            Move::Left => self.state.saturating_sub(1),
            Move::Stay => self.state,
            Move::Right => (self.state + 1).min(self.n - 1),
        };
        let terminated = self.state == self.n - 1;
        let reward = match terminated {
            true if self.resets <= self.pays_for => self.goal,
            true => 0.0,
            false => self.step,
        };
        Step {
            observation: self.state,
            reward,
            terminated,
            truncated: false,
            info: (),
        }
    }
}

/// Learning curves are not scored here.
struct Unscored;

impl<Q> Evaluator<Q> for Unscored {
    fn evaluate(&mut self, _: &Q) -> Result<f64, EnvError> {
        Ok(0.0)
    }
}

impl Task for Corridor {
    type Observation = usize;
    type Env = Corridor;
    type Q = QTable;
    type Evaluator<'a> = Unscored;

    fn env(&self) -> Corridor {
        self.clone()
    }

    fn action_space(&self) -> &ActionSpace {
        &self.space
    }

    fn discount(&self) -> f64 {
        self.gamma
    }

    fn table(&self, set: &ActionSet, params: &QLearning) -> QTable {
        QTable::new(
            &self.space,
            self.n,
            set.actions(),
            &params.coding,
            params.initial_q,
        )
    }

    fn evaluator(&self) -> Result<Unscored, RunError> {
        Ok(Unscored)
    }

    /// Every cell but the terminal one.
    fn relevance_points(&self) -> Vec<usize> {
        (0..self.n - 1).collect()
    }
}

impl Perturbable for Corridor {
    type Fixed = FixedStates;

    fn draw_fixed(&self, phi: f64, range: (f64, f64), rng: &mut Stream) -> Result<FixedStates, ParamError> {
        Ok(FixedStates::draw(self.n, phi, range, rng))
    }

    fn value_range(&self) -> Option<(f64, f64)> {
        None
    }
}

/// The default auxiliary learner (annealed), with the task's initial value.
fn learner(task: &Corridor, episodes: usize, steps: usize) -> QLearning {
    QLearning {
        initial_q: task.initial_q,
        steps_per_episode: steps,
        ..QLearning::annealed(episodes)
    }
}

/// The run's diagnostics and its warnings about its regular set.
fn run(task: &Corridor, episodes: usize, steps: usize) -> (Diagnostics, Vec<String>) {
    let mut rng = stream(7, "failure-diagnostics", 0);
    let solved = learn_auxiliary(task, &learner(task, episodes, steps), None, &mut rng, &mut |_| {}).unwrap();
    let warnings = solved.diagnostics.warnings(&solved.regular, &task.space);
    (solved.diagnostics, warnings)
}

fn named(warnings: &[String], start: &str) -> bool {
    warnings.iter().any(|w| w.starts_with(start))
}

const COLLAPSED: &str = "the auxiliary run collapsed";
const NEVER_TERMINATES: &str = "the learned greedy policy reached no terminal state";
const TIED: &str = "at ";
const NEARLY_ALL: &str = "the set keeps";

#[test]
fn a_corridor_learned_well_gives_none_of_the_warnings() {
    let task = Corridor::new(6, Corridor::with_extra(5), 1.0, -0.1, 0.9, 1.0);
    let (d, warnings) = run(&task, 2000, 50);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(d.collapse, None);
    assert_eq!((d.rollouts.episodes, d.rollouts.terminated), (ROLLOUTS, ROLLOUTS));
    // The shortest way: 4 steps of -0.1, then the goal's +1.
    assert_eq!(d.rollouts.mean_steps, 5.0);
    assert!((d.rollouts.mean_return - 0.6).abs() < 1e-9, "{:?}", d.rollouts);
    assert_eq!(d.rollouts.max_steps, 50);
    assert_eq!((d.ties.points, d.ties.tied), (5, 0));
    assert!(d.terminated_return.is_some_and(|r| r > 0.0));
}

#[test]
fn a_run_whose_return_falls_far_below_its_best_is_named_collapsed() {
    // The goal pays 10 for the first 1000 episodes, then nothing: the
    // return reaches 9.6 and ends at -0.4.
    let mut task = Corridor::new(6, Corridor::with_extra(0), 10.0, -0.1, 0.9, 1.0);
    task.pays_for = 1000;
    let (d, warnings) = run(&task, 2000, 50);
    let c = d.collapse.as_ref().expect("collapsed");
    assert_eq!(c.window, 10);
    assert!(c.best_return > 9.0 && c.last_return < 0.0, "{c:?}");
    // The best window ends before the goal stopped paying; the last is the
    // run's last tenth.
    assert!(c.best_episodes[1] <= 1000, "{c:?}");
    assert_eq!(c.last_episodes, [1801, 2000]);
    let w = warnings.iter().find(|w| w.starts_with(COLLAPSED)).expect("named");
    assert!(
        w.contains(&format!("episodes {}-{}", c.best_episodes[0], c.best_episodes[1])),
        "{w}"
    );
    assert!(w.contains("episodes 1801-2000"), "{w}");
    assert!(w.contains(&format!("reached {:.3}", c.best_return)), "{w}");
    // The same run with a goal that always pays does not collapse.
    task.pays_for = usize::MAX;
    let (d, warnings) = run(&task, 2000, 50);
    assert_eq!(d.collapse, None);
    assert!(!named(&warnings, COLLAPSED), "{warnings:?}");
}

/// A curve of 100 blocks of 10 episodes with these returns.
fn curve(returns: impl Fn(usize) -> f64) -> Diagnostics {
    Diagnostics {
        episodes: 1000,
        curve: (0..100)
            .map(|i| Block {
                episode: 10 * (i + 1),
                mean_return: returns(i),
                mean_steps: 10.0,
                terminated: 1.0,
            })
            .collect(),
        ..Diagnostics::default()
    }
}

#[test]
fn the_collapse_rule_is_relative_to_the_run_and_above_its_noise() {
    // Noise: a deterministic, zero-mean wobble of +-0.5 around a flat 1.0,
    // or around a rise from 0 to 1: no collapse.
    let wobble = |i: usize| 0.5 * (((i * 7919) % 13) as f64 / 6.0 - 1.0);
    for d in [
        curve(|i| 1.0 + wobble(i)),
        curve(|i| (i as f64 / 30.0).min(1.0) + wobble(i)),
    ] {
        assert_eq!(Collapse::of(&d.curve), None, "{:?}", d.curve);
    }
    // A rise from 0.225 (the first window's mean) to 1, then a fall to 0.65,
    // has lost 45% of its gain: no collapse; a fall to 0.5 has lost 65%.
    let fall = |to: f64| move |i: usize| if i < 50 { (i as f64 / 20.0).min(1.0) } else { to };
    assert_eq!(Collapse::of(&curve(fall(0.65)).curve), None);
    let c = Collapse::of(&curve(fall(0.5)).curve).expect("collapsed");
    assert_eq!((c.first_return, c.best_return, c.last_return), (0.225, 1.0, 0.5));
    assert_eq!(c.best_episodes, [201, 300]);
    assert_eq!(c.last_episodes, [901, 1000]);
    // On a scale of thousands as of hundredths.
    for scale in [1e-2, 1e3] {
        let c = Collapse::of(&curve(|i| scale * fall(0.5)(i)).curve).expect("collapsed");
        assert!((c.best_return - scale).abs() < 1e-9 * scale, "{c:?}");
    }
    // Blocks of independent noise (sums of four uniforms, as a block's mean
    // of a few episodes), flat or after a rise: the best of the 91 windows
    // lies above the last by chance, and never far enough, in 500 curves.
    let mut x = 0x9e37_79b9_7f4a_7c15_u64;
    let mut uniform = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    for k in 0..500 {
        let noise: Vec<f64> = (0..100)
            .map(|_| (0..4).map(|_| uniform()).sum::<f64>() - 2.0)
            .collect();
        let rise = if k % 2 == 0 { 0.0 } else { 3.0 };
        let d = curve(|i| -40.0 + rise * (i as f64 / 30.0).min(1.0) + 5.0 * noise[i]);
        assert_eq!(Collapse::of(&d.curve), None, "curve {k}");
        // The same noise over a rise of 20 that falls back by the end.
        let fell = curve(|i| {
            -40.0
                + if i < 70 {
                    20.0 * (i as f64 / 30.0).min(1.0)
                } else {
                    0.0
                }
                + 5.0 * noise[i]
        });
        let c = Collapse::of(&fell.curve).unwrap_or_else(|| panic!("curve {k}"));
        assert!(c.best_return > -25.0 && c.last_return < -35.0, "{c:?}");
    }
    // A flat run with two lucky blocks is no collapse after them.
    let lucky = |i: usize| match i {
        44 => -32.0,
        46 => -27.0,
        _ => -40.0,
    };
    assert_eq!(Collapse::of(&curve(lucky).curve), None);
    // A flat curve, a curve too short to judge, a fall within the noise.
    assert_eq!(Collapse::of(&curve(|_| 3.0).curve), None);
    assert_eq!(Collapse::of(&curve(fall(0.0)).curve[..5]), None);
    let noisy = |i: usize| if i < 50 { 1.0 } else { 0.7 } + 4.0 * wobble(i);
    assert_eq!(Collapse::of(&curve(noisy).curve), None);
}

#[test]
fn a_greedy_policy_that_never_terminates_is_named() {
    // Values far above any return (10 where the goal pays 1) and a discount
    // near 1: staying keeps its optimistic value while the way into the
    // goal learns its true one, so the greedy policy loops. Exploration
    // reaches the goal in training.
    let task = Corridor::new(6, Corridor::with_extra(0), 1.0, 0.0, 0.999, 10.0);
    let (d, warnings) = run(&task, 300, 50);
    assert!(d.terminated > 0, "{d:?}");
    assert_eq!(d.terminated_return, Some(1.0));
    assert_eq!(d.rollouts.episodes, ROLLOUTS);
    assert_eq!(d.rollouts.terminated, 0);
    assert_eq!((d.rollouts.mean_return, d.rollouts.mean_steps), (0.0, 50.0));
    let w = warnings
        .iter()
        .find(|w| w.starts_with(NEVER_TERMINATES))
        .expect("named");
    assert!(
        w.contains(&format!("in {ROLLOUTS} evaluation rollouts of up to 50 steps")),
        "{w}"
    );
    assert!(
        w.contains("mean return 0.000, where the run's episodes that did terminate averaged 1.000"),
        "{w}"
    );
}

#[test]
fn rollouts_that_never_terminate_are_no_failure_when_terminating_paid_less() {
    // Reaching the end costs -1 and staying is free: a greedy policy that
    // stays is right, as CartPole's that never drops the pole.
    let task = Corridor::new(4, Corridor::with_extra(0), -1.0, 0.0, 0.9, 0.0);
    let (d, warnings) = run(&task, 500, 30);
    assert_eq!(d.rollouts.terminated, 0, "{:?}", d.rollouts);
    assert_eq!(d.terminated_return, Some(-1.0));
    assert!(!named(&warnings, NEVER_TERMINATES), "{warnings:?}");
}

#[test]
fn values_tied_across_the_actions_are_named() {
    // Four actions that all move right, and no reward: every value stays 0.
    let task = Corridor::new(5, vec![Move::Right; 4], 0.0, 0.0, 0.9, 0.0);
    let (d, warnings) = run(&task, 200, 50);
    assert_eq!((d.ties.points, d.ties.tied, d.ties.spread), (4, 4, 0.0));
    assert_eq!(d.ties.step_size, f64::from(0.005f32));
    let w = warnings.iter().find(|w| w.starts_with(TIED)).expect("named");
    assert!(
        w.starts_with("at 4 of the 4 states the set is taken over (100%) every action's value"),
        "{w}"
    );
    // Identical actions, with a reward: their values converge to the same
    // targets.
    let task = Corridor::new(5, vec![Move::Right; 4], 1.0, -0.1, 0.9, 1.0);
    let (d, warnings) = run(&task, 2000, 50);
    assert_eq!((d.ties.points, d.ties.tied), (4, 4), "{:?}", d.ties);
    assert!(d.ties.spread < 1e-4, "{:?}", d.ties);
    assert!(named(&warnings, "at 4 of the 4 states"), "{warnings:?}");
}

#[test]
fn a_set_of_nearly_every_action_is_named_at_any_action_count() {
    let warns = |n: usize, kept: usize| {
        let space = ActionSpace::plain((0..n).map(|a| format!("a{a}")).collect());
        let set = ActionSet::new((0..kept).map(|a| (a, 1.0)).collect(), n).unwrap();
        let d = Diagnostics {
            episodes: 100,
            terminates: false,
            ..Diagnostics::default()
        };
        d.warnings(&set, &space)
    };
    for (n, kept, warned) in [
        (7, 7, true),
        (7, 6, false),
        (2, 2, true),
        (2, 1, false),
        (1, 1, false),
        (164, 148, true),
    ] {
        let w = warns(n, kept);
        assert_eq!(named(&w, NEARLY_ALL), warned, "{kept} of {n}: {w:?}");
        if warned {
            assert!(
                w[0].starts_with(&format!("the set keeps {kept} of {n} actions")),
                "{w:?}"
            );
        }
    }
}

/// Copies of a task's environment as a vector environment that restarts a
/// copy only when asked.
struct Copies(Vec<Corridor>);

impl VectorEnvironment for Copies {
    type Observation = usize;

    fn copies(&self) -> usize {
        self.0.len()
    }

    fn observation_space(&self) -> &ObservationSpace {
        self.0[0].observation_space()
    }

    fn action_space(&self) -> &ActionSpace {
        &self.0[0].space
    }

    fn discount(&self) -> f64 {
        self.0[0].gamma
    }

    fn reset(&mut self, rng: &mut Stream) -> Vec<usize> {
        self.0.iter_mut().map(|e| e.reset(rng).0).collect()
    }

    fn step(&mut self, actions: &[usize], rng: &mut Stream) -> Vec<VectorStep<usize>> {
        self.0
            .iter_mut()
            .zip(actions)
            .map(|(e, &a)| VectorStep {
                step: e.step(a, rng),
                restart: None,
            })
            .collect()
    }

    fn restart(&mut self, which: &[bool], rng: &mut Stream) -> Vec<Option<usize>> {
        self.0
            .iter_mut()
            .zip(which)
            .map(|(e, &w)| w.then(|| e.reset(rng).0))
            .collect()
    }
}

#[test]
fn on_a_vector_environment_each_copy_rolls_out_once() {
    let looping = Corridor::new(6, Corridor::with_extra(0), 1.0, 0.0, 0.999, 10.0);
    let sound = Corridor::new(6, Corridor::with_extra(5), 1.0, -0.1, 0.9, 1.0);
    for (task, terminated) in [(&looping, 0), (&sound, 3)] {
        let mut env = Copies(vec![task.clone(); 3]);
        let mut rng = stream(7, "failure-diagnostics", 0);
        let params = learner(task, 2000, 50);
        let solved = learn_auxiliary_vector(task, &mut env, &params, None, &mut rng, &mut |_| {}).unwrap();
        let r = &solved.diagnostics.rollouts;
        assert_eq!(
            (r.episodes, r.terminated, r.max_steps),
            (3, terminated, 50),
            "{r:?}"
        );
        let warnings = solved.diagnostics.warnings(&solved.regular, &task.space);
        assert_eq!(
            named(&warnings, NEVER_TERMINATES),
            terminated == 0,
            "{warnings:?}"
        );
    }
}

#[test]
fn the_rollouts_change_no_learned_value_and_leave_the_learners_stream_alone() {
    // The auxiliary run against the same learner trained by hand: the same
    // draws in the same order (the perturbations' seed, then the episodes),
    // so the same values and the same stream after.
    for task in [
        Corridor::new(6, Corridor::with_extra(5), 1.0, -0.1, 0.9, 1.0),
        Corridor::new(6, Corridor::with_extra(0), 1.0, 0.0, 0.999, 10.0),
    ] {
        let params = learner(&task, 500, 50);
        let mut rng = stream(3, "rollouts", 0);
        let mut by_hand = rng.clone();
        let solved = learn_auxiliary(&task, &params, None, &mut rng, &mut |_| {}).unwrap();
        assert_eq!(solved.diagnostics.rollouts.episodes, ROLLOUTS);
        let _perturbation_seed: u64 = by_hand.random();
        let full = ActionSet::full(task.space.len());
        let mut learner = task.learner(&full, &params.clone().check().unwrap()).unwrap();
        learner.train(&mut task.env(), &mut (), &mut by_hand);
        assert_eq!(rng, by_hand, "the learner's stream moved");
        let mut at = (solved.table.cursor(), learner.table.cursor());
        for s in 0..task.n {
            let (a, b) = (
                solved.table.q_values(&s, &mut at.0),
                learner.table.q_values(&s, &mut at.1),
            );
            let bits = |q: &[f32]| q.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "state {s}");
        }
        assert_eq!(solved.diagnostics.steps, learner.steps_done());
    }
}
