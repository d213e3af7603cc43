//! Evaluation without a model: Monte Carlo rollouts of a policy from fixed
//! start points, on any environment that can start from a given state.
//!
//! **Estimator.** From each start point `x_i` (`N` of them), `R` rollouts of
//! the policy, each cut at `horizon` steps, give discounted returns `G_ij`.
//! The estimate of the average value is `mean_i mean_j G_ij`; its standard
//! error, with the lattice fixed, is `sqrt(sum_i s_i^2 / R) / N` (`s_i^2` the
//! sample variance of start `i`'s returns), so only the rollouts' noise
//! counts, not the spread of values over the lattice.
//!
//! **Truncation bias.** Cutting a return after `H` steps changes it by at
//! most `gamma^H max |V|`: for `H = 200`, `0.95^200 * 16.2 = 5.7e-4`.
//!
//! **Common random numbers.** Rollout `j` from start `i` draws from
//! `stream(seed, "continuous/monte-carlo", i R + j)`, which depends on
//! neither the policy nor anything else, and the environments here draw a
//! fixed number of values per step; so at every step of every rollout two
//! compared policies face the same randomness, and the difference of their
//! estimates is far less noisy than either.
//!
//! # References
//! A. A. Sherstov and P. Stone, AAAI-05: relevance "over a suitable
//! discretization of the state space" and the performance measure (the
//! average state value of the learner's greedy policy, computed externally).

use serde::{Deserialize, Serialize};

use super::values::{ActionValues, QTable, Readmit};
use crate::env::Environment;
use crate::error::EnvError;
use crate::error::ParamError;
use crate::mdp::FiniteMdp;
use crate::rng::stream;
use crate::solve::{PolicyEvaluation, SolveOptions, mean};

/// Options of the Monte Carlo evaluator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarlo {
    /// Rollouts per start point (at least 2, for the standard error). 8 by
    /// default.
    pub rollouts: usize,
    /// Steps per rollout before the return is cut. 200 by default (bias
    /// below 1e-3, see the module docs).
    pub horizon: usize,
    /// Seed of the evaluator's streams (independent of any learner's).
    pub seed: u64,
}

impl Default for MonteCarlo {
    fn default() -> Self {
        Self {
            rollouts: 8,
            horizon: 200,
            seed: 0x5eed_e7a1,
        }
    }
}

impl MonteCarlo {
    /// Validates `rollouts >= 2` and `horizon >= 1`.
    pub fn check(&self) -> Result<(), ParamError> {
        if self.rollouts < 2 {
            return Err(ParamError::new("rollouts", "must be at least 2"));
        }
        if self.horizon == 0 {
            return Err(ParamError::new("horizon", "must be at least 1"));
        }
        Ok(())
    }
}

/// A Monte Carlo estimate of a policy's average value over the start points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValueEstimate {
    /// `mean_i mean_j G_ij`.
    pub mean: f64,
    /// `sqrt(sum_i s_i^2 / R) / N`.
    pub std_error: f64,
    /// `N`.
    pub starts: usize,
    /// `R`.
    pub rollouts: usize,
}

/// Estimates the average value of `policy` (observation -> global action)
/// over `starts` by rollouts on `env` (see the module docs). Panics if
/// `starts` is empty or `options` are invalid (check them first); fails if
/// `env` cannot start from a start point.
pub fn monte_carlo_value<E: Environment + ?Sized>(
    env: &mut E,
    starts: &[E::Observation],
    mut policy: impl FnMut(&E::Observation) -> usize,
    options: &MonteCarlo,
) -> Result<ValueEstimate, EnvError> {
    options.check().expect("valid Monte Carlo options");
    assert!(!starts.is_empty(), "Monte Carlo needs start points");
    let gamma = env.discount();
    let r = options.rollouts;
    let (mut total, mut variance) = (0.0, 0.0);
    for (i, start) in starts.iter().enumerate() {
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for j in 0..r {
            let mut rng = stream(options.seed, "continuous/monte-carlo", (i * r + j) as u64);
            let mut observation = env.reset_to(start)?;
            let (mut ret, mut discount) = (0.0, 1.0);
            for _ in 0..options.horizon {
                let step = env.step(policy(&observation), &mut rng);
                ret += discount * step.reward;
                discount *= gamma;
                if step.terminated || step.truncated {
                    break;
                }
                observation = step.observation;
            }
            sum += ret;
            sum_sq += ret * ret;
        }
        let mean = sum / r as f64;
        total += mean;
        variance += ((sum_sq - r as f64 * mean * mean) / (r - 1) as f64).max(0.0);
    }
    let n = starts.len() as f64;
    Ok(ValueEstimate {
        mean: total / n,
        std_error: (variance / r as f64).sqrt() / n,
        starts: starts.len(),
        rollouts: r,
    })
}

/// What a learning curve is evaluated with, without a model: start points
/// and the Monte Carlo options.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation<O = [f64; 2]> {
    /// Start points of the rollouts.
    pub starts: Vec<O>,
    /// Rollouts, horizon and seed.
    pub monte_carlo: MonteCarlo,
}

impl<O> Evaluation<O> {
    /// Validates the options and that there are start points.
    pub fn check(&self) -> Result<(), ParamError> {
        self.monte_carlo.check()?;
        if self.starts.is_empty() {
            return Err(ParamError::new("starts", "the evaluation needs start points"));
        }
        Ok(())
    }
}

/// How a learning curve scores the learner's greedy policy.
pub trait Evaluator<Q> {
    /// The score of `table`'s greedy policy (an average state value).
    fn evaluate(&mut self, table: &Q) -> Result<f64, EnvError>;

    /// The share of the scoring episodes of the last [`evaluate`] that
    /// reached the task's goal, for an evaluator whose environment says so
    /// (a success flag it reports, or a rule given with it); None when it
    /// cannot tell, as for an average state value. It changes no score.
    ///
    /// [`evaluate`]: Evaluator::evaluate
    fn last_success(&self) -> Option<f64> {
        None
    }
}

/// Monte Carlo evaluation of a table's greedy policy on a copy of `env`.
#[derive(Debug, Clone)]
pub struct MonteCarloEvaluator<E: Environment> {
    /// The environment rolled out (a copy of the learner's).
    pub env: E,
    /// Start points and options.
    pub evaluation: Evaluation<E::Observation>,
}

impl<E, Q> Evaluator<Q> for MonteCarloEvaluator<E>
where
    E: Environment,
    Q: ActionValues<Observation = E::Observation>,
{
    fn evaluate(&mut self, table: &Q) -> Result<f64, EnvError> {
        let mut at = table.cursor();
        Ok(monte_carlo_value(
            &mut self.env,
            &self.evaluation.starts,
            |x| table.greedy_action(x, &mut at),
            &self.evaluation.monte_carlo,
        )?
        .mean)
    }
}

/// Exact evaluation of successive greedy policies, warm-started from the
/// previous one's values and skipped when the policy has not changed.
#[derive(Debug, Clone)]
pub struct PolicyEvaluator<'a> {
    mdp: &'a FiniteMdp,
    evaluation: PolicyEvaluation<'a>,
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
            evaluation: PolicyEvaluation::new(mdp),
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
            let solution = self.evaluation.evaluate(policy, None, initial, self.options);
            self.last_average = mean(&solution.values);
            self.last_values = solution.values;
            self.last_policy = policy.to_vec();
        }
        self.last_average
    }
}

impl Evaluator<QTable> for PolicyEvaluator<'_> {
    fn evaluate(&mut self, table: &QTable) -> Result<f64, EnvError> {
        Ok(self.average_value(&table.greedy_policy()))
    }
}

impl Evaluator<Readmit<QTable>> for PolicyEvaluator<'_> {
    fn evaluate(&mut self, table: &Readmit<QTable>) -> Result<f64, EnvError> {
        Ok(self.average_value(&table.greedy_policy(self.mdp.n_states())))
    }
}
