//! Transfer of continuous actions: O, regular transfer, RTP (model-based)
//! and the union over several auxiliary tasks, each a
//! [`ContinuousActionSet`] built from the `p` values a greedy policy uses,
//! widened by `width` (docs/method.md, section 8).

use rand::Rng;

use super::ContinuousActionError;
use super::set::{ContinuousActionSet, check_width};
use super::solve::{ContinuousOptimum, greedy_policy, value_iteration};
use super::world::ContinuousActionTask;
use crate::solve::SolveOptions;
use crate::transfer::{FixedStates, Rtp, ValueRange};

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

/// RTP by exact solution (the model-based form): `k` perturbed tasks, each
/// with a random set F of states (each state in F with probability `phi`)
/// held at values uniform in `[v_min, v_max]` and the rest solved exactly
/// with `p` real; each trial's set is its greedy policy's `(d, p)` over the
/// decision states outside F, widened by `width`; the RTP set averages the
/// densities of the unperturbed set and the `k` trials' (as the discrete
/// `rtp_exact` averages relevances). The draws are the discrete form's
/// ([`FixedStates::draw`]), so a stream gives the same F's to both.
pub fn rtp_exact(
    aux: &ContinuousActionTask,
    rtp: &Rtp,
    width: f64,
    options: SolveOptions,
    rng: &mut impl Rng,
) -> Result<ContinuousActionSet, ContinuousActionError> {
    rtp.check()?;
    check_width(width)?;
    if rtp.value_range == ValueRange::Observed {
        return Err(crate::error::ParamError::new(
            "value_range",
            "observed reward ranges need the model-free form; the exact form uses the model's",
        )
        .into());
    }
    let regular = optimal_set(aux, width, options)?;
    let range = value_range(aux);
    let mut all = vec![regular];
    for _ in 0..rtp.trials {
        let fixed = FixedStates::draw(aux.n_states(), rtp.phi, range, rng);
        let values = fixed.values_f64(range);
        let solution = value_iteration(aux, None, Some(&values), options);
        let policy = greedy_policy(aux, &solution.values, None);
        let counted: Vec<usize> = aux
            .decision_states()
            .into_iter()
            .filter(|s| values[*s].is_none())
            .collect();
        if counted.is_empty() {
            continue;
        }
        all.push(ContinuousActionSet::of_policy_at(aux, &policy, &counted, width)?);
    }
    let mut set = ContinuousActionSet::average(&all)?.with_method("rtp");
    set.provenance.insert("phi".into(), rtp.phi.into());
    set.provenance.insert("trials".into(), rtp.trials.into());
    set.provenance.insert("form".into(), "exact".into());
    set.provenance.insert("width".into(), width.into());
    Ok(set)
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
