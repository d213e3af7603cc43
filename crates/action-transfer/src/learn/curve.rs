//! Learning curves: the greedy policy evaluated exactly at checkpoints.
//!
//! SPEC section 4: a curve point at episode `n` is the highest average state
//! value of any greedy policy discovered up to `n`, each policy evaluated on
//! the true model (not the learner's own estimates). Policies are observed
//! at checkpoints, so "discovered" means "greedy at a checkpoint".

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::model::{Sampler, StepModel};
use super::qlearning::{QLearner, QLearning};
use crate::error::ParamError;
use crate::mdp::FiniteMdp;
use crate::solve::{SolveOptions, evaluate_policy, mean};
use crate::transfer::ActionSet;

/// Values recorded at each checkpoint of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningCurve {
    /// Episodes completed at each checkpoint (0 = before learning).
    pub episodes: Vec<usize>,
    /// Average state value of the greedy policy at the checkpoint.
    pub values: Vec<f64>,
    /// Running maximum of `values`: the curve the paper plots.
    pub best: Vec<f64>,
}

/// Exact evaluation of successive greedy policies, warm-started from the
/// previous one's values and skipped when the policy has not changed.
#[derive(Debug, Clone)]
pub struct PolicyEvaluator<'a> {
    mdp: &'a FiniteMdp,
    options: SolveOptions,
    last_policy: Vec<usize>,
    last_values: Vec<f64>,
    last_average: f64,
}

impl<'a> PolicyEvaluator<'a> {
    /// Evaluates to a residual of 1e-9 (values within 2e-8 of exact).
    pub fn new(mdp: &'a FiniteMdp) -> Self {
        Self {
            mdp,
            options: SolveOptions::with_tolerance(1e-9),
            last_policy: Vec::new(),
            last_values: Vec::new(),
            last_average: f64::NAN,
        }
    }

    /// Average over all states of `V^pi`.
    pub fn average_value(&mut self, policy: &[usize]) -> f64 {
        if policy != self.last_policy.as_slice() {
            let initial = (!self.last_values.is_empty()).then_some(self.last_values.as_slice());
            let solution = evaluate_policy(self.mdp, policy, initial, self.options);
            self.last_average = mean(&solution.values);
            self.last_values = solution.values;
            self.last_policy = policy.to_vec();
        }
        self.last_average
    }
}

/// Learns `mdp` with `set` for `params.episodes` episodes, evaluating the
/// greedy policy before learning and every `checkpoint_every` episodes (and
/// after the last episode).
///
/// ```
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::learn::{QLearning, learning_curve};
/// use action_transfer::transfer::ActionSet;
/// use rand::SeedableRng;
///
/// let map = Map::parse("...\n..G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
/// let curve = learning_curve(&mdp, &ActionSet::full(164), &QLearning::paper(200), 50, &mut rng).unwrap();
/// assert_eq!(curve.episodes, vec![0, 50, 100, 150, 200]);
/// assert!(curve.best.windows(2).all(|w| w[1] >= w[0]));
/// ```
pub fn learning_curve(
    mdp: &FiniteMdp,
    set: &ActionSet,
    params: &QLearning,
    checkpoint_every: usize,
    rng: &mut impl Rng,
) -> Result<LearningCurve, ParamError> {
    if checkpoint_every == 0 {
        return Err(ParamError::new("checkpoint_every", "must be at least 1"));
    }
    let learner = QLearner::new(mdp, set, params)?;
    Ok(match Sampler::new(mdp) {
        Sampler::Factored(model) => run(mdp, learner, &model, checkpoint_every, rng),
        Sampler::Sparse(model) => run(mdp, learner, &model, checkpoint_every, rng),
    })
}

fn run<M: StepModel>(
    mdp: &FiniteMdp,
    mut learner: QLearner,
    model: &M,
    checkpoint_every: usize,
    rng: &mut impl Rng,
) -> LearningCurve {
    let episodes = learner.params().episodes;
    let mut evaluator = PolicyEvaluator::new(mdp);
    let mut curve = LearningCurve {
        episodes: Vec::new(),
        values: Vec::new(),
        best: Vec::new(),
    };
    let mut record = |learner: &QLearner, curve: &mut LearningCurve| {
        let value = evaluator.average_value(&learner.table.greedy_policy());
        let best = curve.best.last().map_or(value, |&b: &f64| b.max(value));
        curve.episodes.push(learner.episodes_done());
        curve.values.push(value);
        curve.best.push(best);
    };
    record(&learner, &mut curve);
    for e in 1..=episodes {
        learner.run_episode(model, &mut (), rng);
        if e % checkpoint_every == 0 || e == episodes {
            record(&learner, &mut curve);
        }
    }
    curve
}
