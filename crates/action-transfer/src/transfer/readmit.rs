//! Learning with a transferred set that lets the excluded actions back in
//! (docs/method.md, "Re-admitting excluded actions"): a transferred set
//! that misses an action the task needs then costs time, not the result.

use serde::{Deserialize, Serialize};

use super::rtp::Perturbable;
use crate::action_set::ActionSet;
use crate::error::{ParamError, RunError, Valid};
use crate::learn::{LearningCurve, QLearner, QLearning, Readmit, task_curve};
use crate::mdp::ActionSpace;
use crate::rng::Stream;

/// How a learner with a transferred set re-admits the actions the set
/// excludes.
///
/// With `whole_groups` (the default), a group of several actions that the
/// set excludes entirely (a direction of the grid world none of whose `p`
/// values it keeps) is let in whole from the start: its actions join the
/// set, start at the learner's optimistic value as in the full set, and
/// together get the exploration of one of the set's groups (see
/// [`admit_whole_groups`]). The other excluded actions get a table of their
/// own, started at the pessimistic `initial_q`. A share `share` of the exploratory steps draws
/// an excluded action uniformly; the rest draw from the set by relevance,
/// as without re-admission. The greedy step and the bootstrap maximise over
/// both tables, so an excluded action is taken exactly where its learned
/// value beats every kept action's. Over discrete states an excluded
/// pair's `n`-th sample counts `margin (q0 - initial_q) / sqrt(n)` below
/// its target, `q0` the learner's optimistic start: few samples re-admit
/// an action only where it is clearly better (see
/// [`Readmit`](crate::learn::Readmit)). Configs spell it `readmit = true`
/// (the defaults) or `readmit = { share = S, margin = M, initial_q = Q,
/// whole_groups = B }`.
///
/// ```
/// use action_transfer::transfer::Readmission;
///
/// let r: Readmission = toml::from_str("share = 0.5").unwrap();
/// assert_eq!(r, Readmission { share: 0.5, ..Readmission::default() });
/// assert!(Readmission { share: 0.0, ..Readmission::default() }.check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Readmission {
    /// The share of exploratory steps that draw an excluded action, in
    /// `(0, 1]`. Constant, so every excluded action keeps being tried.
    #[serde(default = "Readmission::default_share")]
    pub share: f64,
    /// The margin of an excluded action's first sample, as a fraction of
    /// the spread between the learner's optimistic start and the excluded
    /// actions' pessimistic one, in `[0, 1]`; it shrinks as `1/sqrt(n)`
    /// with the samples.
    #[serde(default = "Readmission::default_margin")]
    pub margin: f64,
    /// The excluded actions' initial value: pessimistic, so that none is
    /// taken greedily before its own samples lift it above the kept
    /// actions. `None`: the smallest value of the task's reward model
    /// (`r_min / (1 - gamma)`; -16.2 for the paper's grid world); a task
    /// without a model needs it given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_q: Option<f64>,
    /// Whether a group of several actions that the set excludes entirely is
    /// let in whole from the start ([`admit_whole_groups`]) rather than
    /// action by action on evidence. Written only when `false`, so that a
    /// configuration stored before this key existed reads back unchanged.
    #[serde(
        default = "Readmission::default_whole_groups",
        skip_serializing_if = "is_true"
    )]
    pub whole_groups: bool,
}

impl Default for Readmission {
    fn default() -> Self {
        Self {
            share: Self::default_share(),
            margin: Self::default_margin(),
            initial_q: None,
            whole_groups: true,
        }
    }
}

impl Readmission {
    /// The default share of exploratory steps spent on excluded actions.
    pub(crate) const DEFAULT_SHARE: f64 = 0.1;

    /// The default margin of a first sample, as a fraction of the spread of
    /// the starting values.
    pub(crate) const DEFAULT_MARGIN: f64 = 0.15;

    fn default_share() -> f64 {
        Self::DEFAULT_SHARE
    }

    fn default_margin() -> f64 {
        Self::DEFAULT_MARGIN
    }

    fn default_whole_groups() -> bool {
        true
    }

    /// Checks `share` in `(0, 1]`, `margin` in `[0, 1]` and, if given, a
    /// finite `initial_q` within `[-1e6, 1e6]` (the learner's own limit on
    /// initial values).
    pub fn check(&self) -> Result<(), ParamError> {
        if !(self.share > 0.0 && self.share <= 1.0) {
            return Err(ParamError::new(
                "readmit.share",
                format!("must be in (0, 1], found {}", self.share),
            ));
        }
        if !(0.0..=1.0).contains(&self.margin) {
            return Err(ParamError::new(
                "readmit.margin",
                format!("must be in [0, 1], found {}", self.margin),
            ));
        }
        if let Some(q) = self.initial_q
            && !(q.is_finite() && q.abs() <= 1e6)
        {
            return Err(ParamError::new(
                "readmit.initial_q",
                format!("must be a number in [-1e6, 1e6], found {q}"),
            ));
        }
        Ok(())
    }

    /// Checks a given `initial_q` against the learner's start `optimistic`:
    /// it must be below it (pessimistic).
    pub fn check_start(&self, optimistic: f64) -> Result<(), ParamError> {
        match self.initial_q {
            Some(q) if q >= optimistic => Err(ParamError::new(
                "readmit.initial_q",
                format!("must be below the learner's initial_q {optimistic} (pessimistic), found {q}"),
            )),
            _ => Ok(()),
        }
    }

    /// The excluded actions' initial value on `task` for a learner that
    /// starts at `optimistic`: `initial_q`, or the bottom of the task's
    /// value range.
    ///
    /// # Errors
    /// Neither is there, or it is not below `optimistic`.
    pub(crate) fn initial_value<T: Perturbable + ?Sized>(
        &self,
        task: &T,
        optimistic: f64,
    ) -> Result<f64, ParamError> {
        let q = self.initial_q.or_else(|| task.value_range().map(|r| r.0)).ok_or_else(|| {
            ParamError::new(
                "readmit.initial_q",
                "the task has no reward model to take its smallest value from: give the smallest value an action can have",
            )
        })?;
        Readmission {
            initial_q: Some(q),
            ..*self
        }
        .check_start(optimistic)?;
        Ok(q)
    }
}

fn is_true(b: &bool) -> bool {
    *b
}

/// `set` with every group of several actions of `space` that it excludes
/// entirely added whole: a direction of the grid world none of whose `p`
/// values the set keeps comes back with all of them. The set's groups (those
/// with an action in `set`) and the added ones share the relevance equally,
/// group for group: with `k` groups in `set` and `d` added, `set`'s
/// relevance is scaled by `k / (k + d)` and each added group gets `1 / (k +
/// d)`, uniform over its actions. A group of one action (a plain action
/// space's) is never added, and `set` is returned as it is when no group is
/// added.
///
/// Why (docs/method.md, "Re-admitting excluded actions"): within a group the
/// auxiliary task ranks the parameter values the primary is likely to need;
/// a group it never used at all is one it says nothing about, and a set
/// that misses it fails wherever the primary needs that kind of move. A
/// whole group learned optimistically costs about what one kept group does,
/// since the coding over the parameter shares its samples.
///
/// ```
/// use action_transfer::action_set::ActionSet;
/// use action_transfer::gridworld::GridWorld;
/// use action_transfer::transfer::admit_whole_groups;
///
/// let space = GridWorld::default().action_space(); // N, S, E, W x 41 values of p
/// // Two S actions: N, E and W come back whole, a quarter of the relevance each.
/// let set = ActionSet::new(vec![(41, 3.0), (42, 1.0)], 164).unwrap();
/// let admitted = admit_whole_groups(&set, &space);
/// assert_eq!(admitted.len(), 2 + 3 * 41);
/// // Relevance in action order: N0.50 first, then the rest of N, then S0.50.
/// assert!((admitted.relevance()[0] - 0.25 / 41.0).abs() < 1e-12);
/// assert!((admitted.relevance()[41] - 0.25 * 0.75).abs() < 1e-12);
/// // A set with an action of every direction is left as it is.
/// let every = ActionSet::new(vec![(0, 1.0), (41, 1.0), (82, 1.0), (123, 1.0)], 164).unwrap();
/// assert_eq!(admit_whole_groups(&every, &space), every);
/// ```
pub fn admit_whole_groups(set: &ActionSet, space: &ActionSpace) -> ActionSet {
    let (size, kept) = group_census(set, space);
    let added = whole_excluded(&size, &kept);
    if added.is_empty() {
        return set.clone();
    }
    let k = kept.iter().filter(|&&kept| kept).count() as f64;
    let share = 1.0 / (k + added.len() as f64);
    let mut weighted: Vec<(usize, f64)> = set
        .actions()
        .iter()
        .zip(set.relevance())
        .map(|(&a, &r)| (a, r * k * share))
        .collect();
    for (a, action) in space.iter().enumerate() {
        if added.contains(&action.group) {
            weighted.push((a, share / size[action.group] as f64));
        }
    }
    ActionSet::from_relevance(weighted, space.len()).expect("a set with the added groups' actions")
}

/// The groups of `space` (indices into [`ActionSpace::groups`], ascending)
/// that have several actions and none of them in `set`: the ones
/// [`admit_whole_groups`] adds.
pub fn excluded_whole_groups(set: &ActionSet, space: &ActionSpace) -> Vec<usize> {
    let (size, kept) = group_census(set, space);
    whole_excluded(&size, &kept)
}

/// From a [`group_census`]: the groups of several actions none of which is
/// kept.
fn whole_excluded(size: &[usize], kept: &[bool]) -> Vec<usize> {
    (0..size.len()).filter(|&g| !kept[g] && size[g] >= 2).collect()
}

/// Per group of `space`: how many actions it has, and whether `set` keeps
/// one of them.
fn group_census(set: &ActionSet, space: &ActionSpace) -> (Vec<usize>, Vec<bool>) {
    let mut size = vec![0usize; space.groups().len()];
    let mut kept = vec![false; space.groups().len()];
    for (a, action) in space.iter().enumerate() {
        size[action.group] += 1;
        kept[action.group] |= set.contains(a);
    }
    (size, kept)
}

/// The set a re-admitting learner explores with: every action of
/// `0..n_actions`, the kept ones weighted `(1 - share)` times their
/// relevance in `set`, the excluded ones `share` uniformly.
///
/// # Errors
/// `set` excludes nothing (the full set: nothing to re-admit), or names an
/// action outside `0..n_actions`.
pub fn readmitting_exploration(
    set: &ActionSet,
    n_actions: usize,
    readmit: &Readmission,
) -> Result<ActionSet, ParamError> {
    let excluded = excluded_count(set, n_actions)?;
    let mut weights = vec![readmit.share / excluded as f64; n_actions];
    for (&a, &r) in set.actions().iter().zip(set.relevance()) {
        weights[a] = (1.0 - readmit.share) * r;
    }
    ActionSet::new(weights.into_iter().enumerate().collect(), n_actions)
        .map_err(|e| ParamError::new("readmit", e.to_string()))
}

/// How many actions of `0..n_actions` `set` excludes.
///
/// # Errors
/// None (the full set: nothing to re-admit), or `set` names an action
/// outside `0..n_actions`.
fn excluded_count(set: &ActionSet, n_actions: usize) -> Result<usize, ParamError> {
    if set.actions().last().is_some_and(|&a| a >= n_actions) {
        return Err(ParamError::new("set", "names an action the environment lacks"));
    }
    match n_actions - set.len() {
        0 => Err(ParamError::new(
            "readmit",
            "the full action set excludes no action to re-admit: re-admission needs a transferred set",
        )),
        excluded => Ok(excluded),
    }
}

/// A learner of `task` with `set` that re-admits the other actions as
/// `readmit` says: a [`Readmit`] table over every action, `task`'s own
/// learner's table over `set` (with every check `task` makes of a learner)
/// and one over the excluded actions started at the readmission's initial
/// value. With `whole_groups`, the groups [`admit_whole_groups`] adds join
/// the set first; if that leaves nothing excluded, the added groups make up
/// the second table instead, started and learned as the set's own.
///
/// # Errors
/// A bad `readmit`; `set` the full set; whatever [`Task::learner`](crate::learn::Task::learner)
/// refuses.
pub fn readmitting_learner<T: Perturbable + ?Sized>(
    task: &T,
    set: &ActionSet,
    params: &Valid<QLearning>,
    readmit: &Readmission,
) -> Result<QLearner<Readmit<T::Q>>, ParamError> {
    readmit.check()?;
    readmit.check_start(params.initial_q)?;
    let space = task.action_space();
    let n = space.len();
    excluded_count(set, n)?;
    let admitted = if readmit.whole_groups {
        admit_whole_groups(set, space)
    } else {
        set.clone()
    };
    let complement = |kept: &ActionSet| {
        let rest: Vec<(usize, f64)> = (0..n).filter(|&a| !kept.contains(a)).map(|a| (a, 1.0)).collect();
        ActionSet::new(rest, n).map_err(|e| ParamError::new("readmit", e.to_string()))
    };
    let (explore, table) = if admitted.len() == n {
        // Every excluded action is in a group let in whole: nothing is left
        // to re-admit on evidence.
        let kept = task.learner(set, params)?.table;
        let table = Readmit::open(kept, task.table(&complement(set)?, params));
        (admitted, table)
    } else {
        let explore = readmitting_exploration(&admitted, n, readmit)?;
        let kept = task.learner(&admitted, params)?.table;
        let initial_q = readmit.initial_value(task, params.initial_q)?;
        let pessimistic = QLearning {
            initial_q,
            ..(**params).clone()
        };
        let penalty = readmit.margin * (params.initial_q - initial_q);
        let table = Readmit::new(kept, task.table(&complement(&admitted)?, &pessimistic), penalty);
        (explore, table)
    };
    QLearner::new(table, &explore, task.discount(), params)
}

/// [`learning_curve`](crate::learn::learning_curve) of `set` with
/// re-admission: the greedy policy of both tables together, scored by the
/// task's evaluator before learning, every `checkpoint_every` episodes and
/// after the last.
///
/// ```
/// use action_transfer::action_set::ActionSet;
/// use action_transfer::gridworld::{GridWorld, Map};
/// use action_transfer::learn::QLearning;
/// use action_transfer::transfer::{Readmission, readmitting_curve};
///
/// let map = Map::parse("...\n..G\n", false).unwrap();
/// let (mdp, _) = GridWorld::default().compile(&map).unwrap();
/// let south_only = ActionSet::new((41..82).map(|a| (a, 1.0)).collect(), 164).unwrap();
/// let mut rng = action_transfer::rng::stream(7, "doc", 0);
/// let curve = readmitting_curve(&mdp, &south_only, &QLearning::paper(200), &Readmission::default(), 50, &mut rng)
///     .unwrap();
/// assert_eq!(curve.episodes, vec![0, 50, 100, 150, 200]);
/// ```
pub fn readmitting_curve<T: Perturbable + ?Sized>(
    task: &T,
    set: &ActionSet,
    params: &QLearning,
    readmit: &Readmission,
    checkpoint_every: usize,
    rng: &mut Stream,
) -> Result<LearningCurve, RunError> {
    let params = params.clone().check()?;
    let mut learner = readmitting_learner(task, set, &params, readmit)?;
    task_curve(task, &mut learner, checkpoint_every, rng)
}

/// An experiment's re-admitting curve (T+, R+) over `set`: as
/// [`readmitting_curve`] when `set` excludes an action of the task's, and
/// as the plain [`learning_curve`](crate::learn::learning_curve) when it
/// excludes none (an auxiliary task whose transferred set kept every
/// action): there is nothing to re-admit, so the curve is the plain
/// learner's on the curve's own stream, not an error that stops the
/// experiment.
pub fn experiment_readmitting_curve<T: Perturbable + ?Sized>(
    task: &T,
    set: &ActionSet,
    params: &QLearning,
    readmit: &Readmission,
    checkpoint_every: usize,
    rng: &mut Stream,
) -> Result<LearningCurve, RunError> {
    if set.len() >= task.action_space().len() {
        return crate::learn::learning_curve(task, set, params, checkpoint_every, rng);
    }
    readmitting_curve(task, set, params, readmit, checkpoint_every, rng)
}

/// How configurations spell an optional [`Readmission`]: absent or `false`
/// (none), `true` (the defaults) or a table of its keys. Written back as the
/// table, so that a stored configuration records every value. For serde's
/// `with`.
pub mod readmit_key {
    use std::fmt;

    use serde::de::{self, MapAccess, Visitor};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::Readmission;

    struct Spelling;

    impl<'de> Visitor<'de> for Spelling {
        type Value = Option<Readmission>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("true, false or a table { share = S, margin = M, initial_q = Q, whole_groups = B }")
        }

        fn visit_bool<E: de::Error>(self, on: bool) -> Result<Self::Value, E> {
            Ok(on.then(Readmission::default))
        }

        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
            Readmission::deserialize(de::value::MapAccessDeserializer::new(map)).map(Some)
        }
    }

    /// Reads `false`, `true` or the table (whose errors name its keys).
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Readmission>, D::Error> {
        d.deserialize_any(Spelling)
    }

    /// Writes the table (a `None` is skipped by the field's
    /// `skip_serializing_if`).
    pub fn serialize<S: Serializer>(r: &Option<Readmission>, s: S) -> Result<S::Ok, S::Error> {
        r.serialize(s)
    }
}
