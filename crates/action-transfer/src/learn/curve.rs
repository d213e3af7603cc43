//! Learning curves: the greedy policy scored at checkpoints.
//!
//! docs/method.md, "Performance measure": a curve point at episode `n` is
//! the highest average state value of any greedy policy discovered up to
//! `n`, each policy evaluated externally (on the true model where there is
//! one, [`PolicyEvaluator`](super::PolicyEvaluator); by Monte Carlo rollouts otherwise,
//! [`MonteCarloEvaluator`](super::MonteCarloEvaluator)), never by the
//! learner's own estimates. Policies are observed at checkpoints, so
//! "discovered" means "greedy at a checkpoint" — and, by default
//! ([`BestSoFar::Learned`]), at a checkpoint after learning began: the
//! untrained greedy policy at episode 0 was produced by no learning, so it
//! is shown as the curve's first point but not carried forward. (Early
//! greedy policies are worse than the untrained one on the paper's primary
//! map, so a best-so-far that counts it hides every difference between
//! action sets until a learned policy beats it.)

use serde::{Deserialize, Serialize};

use super::evaluate::Evaluator;
use super::qlearning::{Observer, QLearner, QLearning};
use super::task::Task;
use super::values::ActionValues;
use crate::action_set::ActionSet;
use crate::env::{Environment, VectorEnvironment};
use crate::error::{ParamError, RunError};
use crate::rng::Stream;

/// Values recorded at each checkpoint of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningCurve {
    /// Episodes completed at each checkpoint (0 = before learning).
    pub episodes: Vec<usize>,
    /// Average state value of the greedy policy at the checkpoint.
    pub values: Vec<f64>,
}

impl LearningCurve {
    /// The best value of any policy discovered so far at each checkpoint
    /// (the curve the paper plots), under `convention`.
    pub fn best(&self, convention: BestSoFar) -> Vec<f64> {
        convention.apply(&self.values)
    }
}

/// Which greedy policies a best-so-far curve counts as discovered.
///
/// ```
/// use action_transfer::learn::BestSoFar;
/// let values = [-5.0, -8.0, -6.0, -4.0];
/// assert_eq!(BestSoFar::Learned.apply(&values), [-5.0, -8.0, -6.0, -4.0]);
/// assert_eq!(BestSoFar::IncludingUntrained.apply(&values), [-5.0, -5.0, -5.0, -4.0]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BestSoFar {
    /// Policies that learning produced: the running maximum starts at the
    /// first checkpoint after learning begins. The point at episode 0 is the
    /// untrained policy's value, shown but never carried forward.
    #[default]
    Learned,
    /// Also the untrained greedy policy at episode 0 (this project's
    /// convention before it was corrected; kept for comparison).
    IncludingUntrained,
}

impl BestSoFar {
    /// The conventions as configs spell them.
    pub const NAMES: [&'static str; 2] = ["learned", "including-untrained"];

    /// The best-so-far curve of per-checkpoint `values` (the first being
    /// the untrained policy's).
    pub fn apply(self, values: &[f64]) -> Vec<f64> {
        let mut best = Vec::with_capacity(values.len());
        for (i, &v) in values.iter().enumerate() {
            let carried = match (self, i) {
                (_, 0) | (BestSoFar::Learned, 1) => v,
                _ => best[i - 1],
            };
            best.push(v.max(carried));
        }
        best
    }
}

impl std::str::FromStr for BestSoFar {
    type Err = ParamError;

    fn from_str(s: &str) -> Result<Self, ParamError> {
        match s {
            "learned" => Ok(BestSoFar::Learned),
            "including-untrained" => Ok(BestSoFar::IncludingUntrained),
            _ => Err(ParamError::new(
                "best_so_far",
                format!("must be \"learned\" or \"including-untrained\", found {s:?}"),
            )),
        }
    }
}

/// Runs `learner` on `env` to its last episode, scoring the greedy policy
/// with `evaluator` before learning, every `checkpoint_every` episodes and
/// after the last episode; `observer` watches every step.
pub fn record_curve<E, Q, V, O>(
    env: &mut E,
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    evaluator: &mut V,
    observer: &mut O,
    rng: &mut Stream,
) -> Result<LearningCurve, RunError>
where
    E: Environment<Observation = Q::Observation> + ?Sized,
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
    O: Observer<Q>,
{
    record_curve_until(
        env,
        learner,
        checkpoint_every,
        evaluator,
        observer,
        rng,
        &mut |_| false,
    )
}

/// [`record_curve`] that also ends after the first episode at which
/// `ended(learner)` holds (a step budget, a callback's stop), scoring the
/// policy of that episode.
pub fn record_curve_until<E, Q, V, O>(
    env: &mut E,
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    evaluator: &mut V,
    observer: &mut O,
    rng: &mut Stream,
    ended: &mut dyn FnMut(&QLearner<Q>) -> bool,
) -> Result<LearningCurve, RunError>
where
    E: Environment<Observation = Q::Observation> + ?Sized,
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
    O: Observer<Q>,
{
    checkpoints(learner, checkpoint_every, evaluator, ended, |learner| {
        learner.run_episode(env, observer, rng);
    })
}

/// [`record_curve_until`] on the copies of a vector environment, learned
/// batch by batch (`QLearner::run_batch`). Several episodes end in one
/// batch, so a checkpoint is scored at the first batch by whose end that
/// many episodes have ended, and recorded at its own episode count (a
/// multiple of `checkpoint_every`; when one batch passes several, the
/// largest). The run ends at the batch that reaches `params.episodes`
/// (recorded as `params.episodes`) or at which `ended(learner)` holds
/// (recorded at the episodes actually done).
pub fn record_curve_vector_until<E, Q, V, O>(
    env: &mut E,
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    evaluator: &mut V,
    observer: &mut O,
    rng: &mut Stream,
    ended: &mut dyn FnMut(&QLearner<Q>) -> bool,
) -> Result<LearningCurve, RunError>
where
    E: VectorEnvironment<Observation = Q::Observation> + ?Sized,
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
    O: Observer<Q>,
{
    let mut run = None;
    checkpoints(learner, checkpoint_every, evaluator, ended, |learner| {
        let run = run.get_or_insert_with(|| learner.start_vector(env, rng));
        learner.run_batch(run, env, observer, rng)
    })
}

/// The checkpoints of a run that `advance` takes forward (an episode, or a
/// batch of a vector environment's copies), until `params.episodes`
/// episodes have ended or `ended(learner)` holds: the score before
/// learning, then one at the first advance by whose end a multiple of
/// `checkpoint_every` episodes have ended (recorded at that multiple; when
/// one advance passes several, the largest), and one at the end (recorded
/// at `params.episodes`, or at the episodes done when `ended` stopped it).
/// With one episode per advance this is every multiple and the last
/// episode.
fn checkpoints<Q, V>(
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    evaluator: &mut V,
    ended: &mut dyn FnMut(&QLearner<Q>) -> bool,
    mut advance: impl FnMut(&mut QLearner<Q>),
) -> Result<LearningCurve, RunError>
where
    Q: ActionValues,
    Q::Cursor: Clone,
    V: Evaluator<Q>,
{
    if checkpoint_every == 0 {
        return Err(ParamError::new("checkpoint_every", "must be at least 1").into());
    }
    let episodes = learner.params().episodes;
    let mut curve = LearningCurve {
        episodes: vec![0],
        values: vec![evaluator.evaluate(&learner.table)?],
    };
    let mut due = checkpoint_every;
    while learner.episodes_done() < episodes {
        advance(learner);
        let e = learner.episodes_done();
        let end = ended(learner);
        let at = if e >= episodes {
            Some(episodes)
        } else if end {
            Some(e)
        } else {
            (e >= due).then(|| e - e % checkpoint_every)
        };
        if let Some(at) = at {
            let value = evaluator.evaluate(&learner.table)?;
            if curve.episodes.last() == Some(&at) {
                // Stopped in a batch that ended no episode: the newer score.
                *curve.values.last_mut().expect("recorded") = value;
            } else {
                curve.episodes.push(at);
                curve.values.push(value);
            }
            due = at - at % checkpoint_every + checkpoint_every;
        }
        if end {
            break;
        }
    }
    Ok(curve)
}

/// Learns `task` with `set` for `params.episodes` episodes, evaluating the
/// greedy policy before learning and every `checkpoint_every` episodes (and
/// after the last episode).
///
/// ```
/// use action_transfer::action_set::ActionSet;
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::learn::{BestSoFar, QLearning, learning_curve};
///
/// let map = Map::parse("...\n..G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let mut rng = action_transfer::rng::stream(7, "doc", 0);
/// let curve = learning_curve(&mdp, &ActionSet::full(164), &QLearning::paper(200), 50, &mut rng).unwrap();
/// assert_eq!(curve.episodes, vec![0, 50, 100, 150, 200]);
/// let best = curve.best(BestSoFar::Learned);
/// assert!(best[1..].windows(2).all(|w| w[1] >= w[0]));
/// ```
pub fn learning_curve<T: Task + ?Sized>(
    task: &T,
    set: &ActionSet,
    params: &QLearning,
    checkpoint_every: usize,
    rng: &mut Stream,
) -> Result<LearningCurve, RunError> {
    let params = params.clone().check()?;
    let mut learner = task.learner(set, &params)?;
    task_curve(task, &mut learner, checkpoint_every, rng)
}

/// [`record_curve`] of `learner` on a fresh environment of `task`, scored by
/// the task's evaluator: the curve of a learner built from `task` (its own,
/// or a re-admitting one).
pub(crate) fn task_curve<T, Q>(
    task: &T,
    learner: &mut QLearner<Q>,
    checkpoint_every: usize,
    rng: &mut Stream,
) -> Result<LearningCurve, RunError>
where
    T: Task + ?Sized,
    Q: ActionValues<Observation = T::Observation, Cursor: Clone>,
    for<'a> T::Evaluator<'a>: Evaluator<Q>,
{
    let mut env = task.env();
    let mut evaluator = task.evaluator()?;
    record_curve(&mut env, learner, checkpoint_every, &mut evaluator, &mut (), rng)
}
