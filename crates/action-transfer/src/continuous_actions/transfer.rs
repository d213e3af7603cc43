//! Transfer of continuous actions: O, regular transfer, RTP (model-based)
//! and the union over several auxiliary tasks, each a
//! [`ContinuousActionSet`] built from the `p` values a greedy policy uses,
//! widened by `width` (docs/method.md, section 8).

use super::ContinuousActionError;
use super::set::{ContinuousActionSet, check_width};
use super::solve::{ContinuousOptimum, greedy_policy, value_iteration};
use super::world::ContinuousActionTask;
use crate::solve::SolveOptions;
use crate::transfer::{ExactRtp, FixedSet, FixedStates};

/// **O** (of the primary) or **T** (of an auxiliary task): the set of the
/// task's own optimal policy, widened by `width`.
pub fn optimal_set(
    task: &ContinuousActionTask,
    width: f64,
    options: SolveOptions,
) -> Result<ContinuousActionSet, ContinuousActionError> {
    check_width(width)?;
    let optimum = ContinuousOptimum::solve(task, None, options);
    Ok(ContinuousActionSet::of_policy(task, &optimum.policy, width)?.with_method("optimal"))
}

/// Regular transfer: the auxiliary task's optimal set (as [`optimal_set`]),
/// marked as a transfer.
pub fn regular_transfer(
    aux: &ContinuousActionTask,
    width: f64,
    options: SolveOptions,
) -> Result<ContinuousActionSet, ContinuousActionError> {
    Ok(optimal_set(aux, width, options)?.with_method("transfer"))
}

/// `[v_min, v_max] = [r_min, r_max] / (1 - gamma)` of the world: the
/// rewards are `-p^2` over the range of `p`, `+0.5` and `-0.5`.
pub fn value_range(task: &ContinuousActionTask) -> (f64, f64) {
    let w = task.world();
    let r_min = (-w.p_max * w.p_max).min(-0.5);
    let r_max = (-w.p_min * w.p_min).max(0.5);
    (r_min / (1.0 - w.gamma), r_max / (1.0 - w.gamma))
}

/// How a continuous-action set is formed from an exact solution: every `p`
/// a greedy policy uses widened to `[p - width, p + width]`, the task
/// solved with `solve`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetOptions {
    /// How far each used `p` is widened.
    pub width: f64,
    /// The solver's options.
    pub solve: SolveOptions,
}

/// RTP by exact solution ([`rtp_exact`](crate::transfer::rtp_exact)) with
/// `p` real: each perturbed task is solved exactly with `p` maximised in
/// closed form, and each trial's set is its greedy policy's `(d, p)` over
/// the decision states outside `F`, widened by `width`; the RTP set averages
/// the densities (as the discrete form averages relevances). The draws are
/// the discrete form's, so a stream gives the same `F`s to both.
impl ExactRtp for ContinuousActionTask {
    type Set = ContinuousActionSet;
    type Options = SetOptions;
    type Error = ContinuousActionError;

    fn n_states(&self) -> usize {
        ContinuousActionTask::n_states(self)
    }

    fn value_range(&self) -> (f64, f64) {
        value_range(self)
    }

    fn optimal_set(&self, options: SetOptions) -> Result<ContinuousActionSet, ContinuousActionError> {
        optimal_set(self, options.width, options.solve)
    }

    fn perturbed_set(
        &self,
        fixed: &FixedStates,
        options: SetOptions,
    ) -> Result<Option<ContinuousActionSet>, ContinuousActionError> {
        let values = fixed.fixed_values();
        let solution = value_iteration(self, None, Some(&values), options.solve);
        let policy = greedy_policy(self, &solution.values, None);
        let counted: Vec<usize> = self
            .decision_states()
            .into_iter()
            .filter(|s| values[*s].is_none())
            .collect();
        if counted.is_empty() {
            return Ok(None);
        }
        ContinuousActionSet::of_policy_at(self, &policy, &counted, options.width).map(Some)
    }

    fn rtp_set(
        &self,
        sets: &[ContinuousActionSet],
        provenance: serde_json::Map<String, serde_json::Value>,
        options: SetOptions,
    ) -> Result<ContinuousActionSet, ContinuousActionError> {
        let mut set = ContinuousActionSet::average(sets)?;
        set.provenance.extend(provenance);
        set.provenance.insert("width".into(), options.width.into());
        Ok(set)
    }
}

/// The union over several auxiliary tasks' sets (densities averaged).
pub fn union(sets: &[ContinuousActionSet]) -> Result<ContinuousActionSet, ContinuousActionError> {
    Ok(ContinuousActionSet::average(sets)?.with_method("union"))
}

/// The best value attainable with only `set`'s actions: the task solved
/// exactly over the set's intervals (its average value is what the set
/// costs at best).
pub fn restricted_optimum(
    task: &ContinuousActionTask,
    set: &ContinuousActionSet,
    options: SolveOptions,
) -> ContinuousOptimum {
    ContinuousOptimum::solve(task, Some(&set.allowed()), options)
}
