//! Learning curves of a continuous task: the greedy policy evaluated by Monte
//! Carlo at checkpoints (SPEC section 4's performance measure without a
//! model).

use rand::Rng;

use super::env::Environment;
use super::evaluate::{Evaluation, ValueEstimate, monte_carlo_value};
use super::learner::{ContinuousLearner, ContinuousLearning};
use super::tiling::TiledQ;
use crate::error::ParamError;
use crate::learn::LearningCurve;
use crate::transfer::ActionSet;

/// The Monte Carlo estimate of `table`'s greedy policy on `env`.
pub fn evaluate_greedy<E>(env: &E, table: &TiledQ, evaluation: &Evaluation) -> ValueEstimate
where
    E: Environment<Observation = [f64; 2]> + Clone,
{
    let mut greedy = table.greedy();
    let mut env = env.clone();
    monte_carlo_value(
        &mut env,
        &evaluation.starts,
        |&x| greedy.action(x),
        &evaluation.monte_carlo,
    )
}

/// Learns `env` with `set` for `params.q.episodes` episodes, evaluating the
/// greedy policy before learning, every `checkpoint_every` episodes and
/// after the last. `values` are Monte Carlo estimates of the greedy
/// policy's average value over `evaluation.starts`; `best` is their running
/// maximum (the curve the paper plots; with noisy estimates the running
/// maximum is biased upward by up to a few standard errors, equally for
/// every action set since the rollouts share their random numbers).
///
/// ```
/// use action_transfer::continuous::{ContinuousGridWorld, ContinuousLearning, ContinuousOptions,
///     Discretization, Evaluation, MonteCarlo, learning_curve};
/// use action_transfer::gridworld::Map;
/// use action_transfer::transfer::ActionSet;
/// use rand::SeedableRng;
///
/// let world = ContinuousGridWorld::new(&Map::parse("...\n..G\n", false).unwrap(),
///     ContinuousOptions::default()).unwrap();
/// let eval = Evaluation::lattice(&world, &Discretization::default(), MonteCarlo::default()).unwrap();
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
/// let curve = learning_curve(&world, &ActionSet::full(164), &ContinuousLearning::paper(100), 50,
///     &eval, &mut rng).unwrap();
/// assert_eq!(curve.episodes, vec![0, 50, 100]);
/// assert!(curve.best.windows(2).all(|w| w[1] >= w[0]));
/// ```
pub fn learning_curve<E>(
    env: &E,
    set: &ActionSet,
    params: &ContinuousLearning,
    checkpoint_every: usize,
    evaluation: &Evaluation,
    rng: &mut impl Rng,
) -> Result<LearningCurve, ParamError>
where
    E: Environment<Observation = [f64; 2]> + Clone,
{
    if checkpoint_every == 0 {
        return Err(ParamError::new("checkpoint_every", "must be at least 1"));
    }
    evaluation.monte_carlo.check()?;
    if evaluation.starts.is_empty() {
        return Err(ParamError::new("starts", "the evaluation needs start points"));
    }
    let mut learner = ContinuousLearner::new(env, set, params)?;
    let mut learning_env = env.clone();
    let mut curve = LearningCurve {
        episodes: Vec::new(),
        values: Vec::new(),
        best: Vec::new(),
    };
    let record = |learner: &ContinuousLearner, curve: &mut LearningCurve| {
        let value = evaluate_greedy(env, &learner.table, evaluation).mean;
        let best = curve.best.last().map_or(value, |&b: &f64| b.max(value));
        curve.episodes.push(learner.episodes_done());
        curve.values.push(value);
        curve.best.push(best);
    };
    record(&learner, &mut curve);
    let episodes = params.q.episodes;
    for e in 1..=episodes {
        learner.run_episode(&mut learning_env, &mut (), rng);
        if e % checkpoint_every == 0 || e == episodes {
            record(&learner, &mut curve);
        }
    }
    Ok(curve)
}
