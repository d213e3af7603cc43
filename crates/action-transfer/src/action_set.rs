//! Action sets with relevance weights (Sherstov & Stone, "Relevance-weighted
//! action selection").

use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt;

use rand::Rng;
use rand::seq::index;
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mdp::{ActionSpace, FiniteMdp};
use crate::solve::{OptimalSolution, Restriction, SolveOptions};

/// Which actions a state's values `Q(s, ·)` keep in a transferred set
/// ([`ActionSet::of_values`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Keep<'a> {
    /// The greedy action alone: the first action holding the maximum, by
    /// exact comparison (numpy's `argmax`). The library's learned tables
    /// transfer their sets by this rule.
    Greedy,
    /// The greedy action alone under an action space's tie rule, the exact
    /// solver's: the actions within `ties` of the maximum are tied, and the
    /// first of them in the space's tie order (lowest parameter, then
    /// group, then index) is kept.
    GreedyInOrder {
        /// The space whose tie order decides.
        space: &'a ActionSpace,
        /// How close to the maximum a tied value is.
        ties: f64,
    },
    /// Every action within this much of the maximum (the maximum's own
    /// action included, whatever the value).
    Within(f64),
}

impl Keep<'_> {
    /// The actions `row` keeps, ascending; `None` if the row has no finite
    /// maximum (it is empty, or every value is NaN or infinite).
    pub fn kept(&self, row: &[impl Copy + Into<f64>]) -> Option<Vec<usize>> {
        let values = row.iter().map(|&v| v.into());
        let best = values
            .clone()
            .filter(|v| !v.is_nan())
            .fold(f64::NEG_INFINITY, f64::max);
        if !best.is_finite() {
            return None;
        }
        Some(match *self {
            Keep::Greedy => vec![values.clone().position(|v| v == best).expect("the maximum")],
            Keep::GreedyInOrder { space, ties } => vec![
                values
                    .enumerate()
                    .filter(|&(_, v)| v >= best - ties)
                    .min_by_key(|&(a, _)| space.tie_rank(a))
                    .expect("the maximum")
                    .0,
            ],
            Keep::Within(tolerance) => values
                .enumerate()
                .filter(|&(_, v)| v >= best - tolerance)
                .map(|(a, _)| a)
                .collect(),
        })
    }
}

/// A subset of a domain's actions, each with a relevance weight; weights sum
/// to one. Learners explore in proportion to relevance and act greedily
/// over the subset.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSet {
    actions: Vec<usize>,
    relevance: Vec<f64>,
    /// Free-form provenance written with the set (method, sources, ...).
    pub provenance: serde_json::Map<String, serde_json::Value>,
}

/// Relevance weights that sum to one within this tolerance are taken as
/// already normalised: [`ActionSet::from_relevance`] and
/// [`ActionSet::from_json`] keep them exactly as given (dividing by a sum
/// that is one up to rounding would change them in the last digit, so a set
/// read back from its own document would differ from the set written).
/// Far above the rounding of a sum of normalised weights (about `n * 1e-16`
/// for `n` actions), far below any meaningful difference in relevance.
pub(crate) const RELEVANCE_TOLERANCE: f64 = 1e-9;

/// Most JSON values (each number, string, boolean, null, array and object
/// counts one) that the provenance of a set read from JSON may hold: a
/// stored continuous set of the most pieces
/// ([`crate::continuous_actions::MAX_PIECES`]) takes about 500,000, the
/// sets the commands write a few dozen. It bounds the memory a set file's
/// provenance takes (about 100 bytes a value at most), which a file of
/// small values would otherwise make some 50 times the file's size.
pub const MAX_PROVENANCE_VALUES: usize = 1_000_000;

/// An action set that cannot be built or loaded.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ActionSetError {
    /// No actions.
    #[error("the action set is empty")]
    Empty,
    /// Relevance negative, not finite, or all zero.
    #[error("relevance must be non-negative with a positive sum: {0}")]
    Relevance(String),
    /// An action index or label that the domain does not have.
    #[error("action {0} is not in this MDP's action set")]
    UnknownAction(String),
    /// The same action twice.
    #[error("action {0} appears twice")]
    Duplicate(String),
    /// The JSON is not an action-set document.
    #[error("not an action set: {0}")]
    Format(String),
    /// Action values that give no set ([`ActionSet::of_values`]): a row of
    /// the wrong length, or one without a finite maximum.
    #[error("{0}")]
    Values(String),
    /// Sets that cannot be combined ([`ActionSet::union_of`]): no sets, or
    /// not one source name per set, or a set outside the action space.
    #[error("cannot combine the sets: {0}")]
    Union(String),
}

impl ActionSet {
    /// Builds a set from `(action, weight)` pairs; weights are normalised to
    /// sum to one and actions sorted by index.
    pub fn new(weighted: Vec<(usize, f64)>, n_actions: usize) -> Result<Self, ActionSetError> {
        Self::build(weighted, n_actions, false)
    }

    /// Builds a set from `(action, relevance)` pairs, as [`new`](Self::new)
    /// does, except that weights already summing to one within
    /// `RELEVANCE_TOLERANCE` are kept exactly as given: the set of another
    /// set's actions and relevance is that set.
    pub fn from_relevance(weighted: Vec<(usize, f64)>, n_actions: usize) -> Result<Self, ActionSetError> {
        Self::build(weighted, n_actions, true)
    }

    fn build(
        mut weighted: Vec<(usize, f64)>,
        n_actions: usize,
        keep_normalised: bool,
    ) -> Result<Self, ActionSetError> {
        if weighted.is_empty() {
            return Err(ActionSetError::Empty);
        }
        weighted.sort_by_key(|&(a, _)| a);
        for pair in weighted.windows(2) {
            if pair[0].0 == pair[1].0 {
                return Err(ActionSetError::Duplicate(pair[0].0.to_string()));
            }
        }
        if let Some(&(a, _)) = weighted.iter().find(|&&(a, _)| a >= n_actions) {
            return Err(ActionSetError::UnknownAction(format!("index {a}")));
        }
        if let Some(&(a, w)) = weighted.iter().find(|&&(_, w)| !w.is_finite() || w < 0.0) {
            return Err(ActionSetError::Relevance(format!("action {a} has weight {w}")));
        }
        let total: f64 = weighted.iter().map(|&(_, w)| w).sum();
        if total <= 0.0 {
            return Err(ActionSetError::Relevance("all weights are zero".into()));
        }
        if !total.is_finite() {
            // Dividing by an infinite sum would make every weight zero.
            return Err(ActionSetError::Relevance(format!(
                "the weights sum to more than the largest number ({:e}); give them on a smaller scale",
                f64::MAX
            )));
        }
        let keep = keep_normalised && (total - 1.0).abs() <= RELEVANCE_TOLERANCE;
        Ok(Self {
            actions: weighted.iter().map(|&(a, _)| a).collect(),
            relevance: weighted
                .iter()
                .map(|&(_, w)| if keep { w } else { w / total })
                .collect(),
            provenance: serde_json::Map::new(),
        })
    }

    /// **F**: every action, relevance `1/|A|` each.
    pub fn full(n_actions: usize) -> Self {
        Self::new((0..n_actions).map(|a| (a, 1.0)).collect(), n_actions)
            .expect("a non-empty action space")
            .with_method("full")
    }

    /// The action set of a policy: `{pi(s) : s counted}` with relevance
    /// `|{s counted : pi(s) = a}| / |counted|` (the paper's RELEVANCE).
    /// Counted states are the MDP's decision states (indifferent states are
    /// left out); if there are none, all states count.
    pub fn of_policy(mdp: &FiniteMdp, policy: &[usize]) -> Self {
        let mut counted = mdp.decision_states();
        if counted.is_empty() {
            counted = (0..mdp.n_states()).collect();
        }
        Self::from_counts(counted.iter().map(|&s| policy[s]), mdp.n_actions())
    }

    /// **O**: a task's optimal action set, `pi*` by value iteration with
    /// its tie rule, relevance from [`of_policy`](Self::of_policy).
    pub fn optimal(mdp: &FiniteMdp, options: SolveOptions) -> Self {
        let optimal = OptimalSolution::solve(mdp, Restriction::default(), options);
        Self::of_policy(mdp, &optimal.policy).with_method("optimal")
    }

    /// The set of the actions chosen, weighted by how often each is chosen.
    pub(crate) fn from_counts(choices: impl IntoIterator<Item = usize>, n_actions: usize) -> Self {
        let mut counts = vec![0.0; n_actions];
        for a in choices {
            counts[a] += 1.0;
        }
        Self::from_weights(&counts)
    }

    /// The set of actions with positive weight in a dense weight vector.
    /// Panics if no weight is positive.
    pub(crate) fn from_weights(weights: &[f64]) -> Self {
        let pairs = weights
            .iter()
            .enumerate()
            .filter(|&(_, &w)| w > 0.0)
            .map(|(a, &w)| (a, w))
            .collect();
        Self::new(pairs, weights.len()).expect("at least one positive weight")
    }

    /// The set that action values over states give: every state's kept
    /// actions ([`Keep`]) counted once, each action's relevance the share of
    /// states that keep it. `rows` holds one row of `Q(s, ·)` per state,
    /// over all `n_actions` actions. `None` when there are no rows.
    ///
    /// The library's learned tables give their sets through the same rule
    /// ([`Keep::Greedy`]); so does a value function from outside it.
    ///
    /// # Errors
    ///
    /// A row whose length is not `n_actions`, or one without a finite
    /// maximum ([`ActionSetError::Values`], naming the row).
    ///
    /// ```
    /// use action_transfer::action_set::{ActionSet, Keep};
    ///
    /// let q = [[1.0, 3.0, 2.9], [0.0, 0.0, 5.0], [4.0, 4.0, 1.0]];
    /// let greedy = ActionSet::of_values(&q, 3, Keep::Greedy).unwrap().unwrap();
    /// assert_eq!(greedy.actions(), &[0, 1, 2]); // ties go to the first
    /// let near = ActionSet::of_values(&q, 3, Keep::Within(0.2)).unwrap().unwrap();
    /// assert_eq!(near.relevance(), &[0.2, 0.4, 0.4]); // 1 of 5 kept: action 0
    /// ```
    pub fn of_values<R: AsRef<[V]>, V: Copy + Into<f64>>(
        rows: impl IntoIterator<Item = R>,
        n_actions: usize,
        keep: Keep<'_>,
    ) -> Result<Option<Self>, ActionSetError> {
        let mut counts = vec![0.0; n_actions];
        let mut any = false;
        for (i, row) in rows.into_iter().enumerate() {
            let row = row.as_ref();
            if row.len() != n_actions {
                return Err(ActionSetError::Values(format!(
                    "row {i} has {} values for {n_actions} actions",
                    row.len()
                )));
            }
            let kept = keep
                .kept(row)
                .ok_or_else(|| ActionSetError::Values(format!("row {i} has no finite maximum")))?;
            for a in kept {
                counts[a] += 1.0;
            }
            any = true;
        }
        Ok(any.then(|| Self::from_weights(&counts)))
    }

    /// The average of several sets' relevance vectors (union of their
    /// actions): the paper's combination over RTP trials or several
    /// auxiliary tasks.
    pub fn average(sets: &[ActionSet], n_actions: usize) -> Self {
        let mut weights = vec![0.0; n_actions];
        for set in sets {
            for (&a, &r) in set.actions.iter().zip(&set.relevance) {
                weights[a] += r / sets.len() as f64;
            }
        }
        Self::from_weights(&weights)
    }

    /// RTP's set: the regular set and the perturbed tasks' sets `trials`,
    /// relevances averaged over all of them (the unperturbed one first), with
    /// `phi` and the number of perturbed tasks drawn, `k`, in the provenance
    /// (a trial whose every point was fixed has no set, so `trials` may be
    /// fewer than `k`).
    pub fn rtp_union(
        regular: &ActionSet,
        trials: Vec<ActionSet>,
        phi: f64,
        k: usize,
        n_actions: usize,
    ) -> Self {
        let mut all = vec![regular.clone()];
        all.extend(trials);
        let mut set = Self::average(&all, n_actions).with_method("rtp");
        set.provenance.insert("phi".into(), phi.into());
        set.provenance.insert("trials".into(), k.into());
        set
    }

    /// The set transferred from several auxiliary tasks: the union of their
    /// sets `sets` (one per task, over `n_actions` actions) with relevances
    /// averaged ([`average`](Self::average)), named by `sources` (one name
    /// per set, in the same order). One set is returned as it is. The
    /// provenance is what the sets' provenances agree on; a key on which
    /// they differ holds the list of their values in source order (so a
    /// value is never claimed for a task that had another). `"sources"` is
    /// then set to the names. `atx transfer A B` and Python's `transfer` on
    /// a list of environments both make their sets with it.
    ///
    /// # Errors
    ///
    /// No sets, a name count other than the set count, or an action outside
    /// `n_actions` ([`ActionSetError::Union`]).
    pub fn union_of(
        sets: Vec<ActionSet>,
        sources: &[String],
        n_actions: usize,
    ) -> Result<Self, ActionSetError> {
        if sets.is_empty() {
            return Err(ActionSetError::Union("no sets".into()));
        }
        if sources.len() != sets.len() {
            return Err(ActionSetError::Union(format!(
                "{} source names for {} sets",
                sources.len(),
                sets.len()
            )));
        }
        for (set, source) in sets.iter().zip(sources) {
            if let Some(&a) = set.actions.iter().find(|&&a| a >= n_actions) {
                return Err(ActionSetError::Union(format!(
                    "the set of {source} has action {a}, outside the {n_actions} actions"
                )));
            }
        }
        let mut union = if sets.len() == 1 {
            sets.into_iter().next().expect("one set")
        } else {
            let mut union = Self::average(&sets, n_actions);
            union.provenance = common_provenance(&sets);
            union
        };
        union.provenance.insert(
            "sources".into(),
            sources
                .iter()
                .map(|s| serde_json::Value::from(s.as_str()))
                .collect(),
        );
        Ok(union)
    }

    /// A uniformly random subset of `size` actions of the full set, equal
    /// relevance (the paper's random baseline).
    pub fn random_subset(n_actions: usize, size: usize, rng: &mut impl Rng) -> Result<Self, ActionSetError> {
        if size == 0 || size > n_actions {
            return Err(ActionSetError::Format(format!(
                "a random subset needs 1 to {n_actions} actions, asked for {size}"
            )));
        }
        let chosen = index::sample(rng, n_actions, size);
        Ok(Self::new(chosen.into_iter().map(|a| (a, 1.0)).collect(), n_actions)?.with_method("random"))
    }

    /// Records the method in the provenance.
    pub fn with_method(mut self, method: &str) -> Self {
        self.provenance.insert("method".into(), method.into());
        self
    }

    /// Action indices, ascending.
    pub fn actions(&self) -> &[usize] {
        &self.actions
    }

    /// Relevance of each action in [`actions`](Self::actions) order.
    pub fn relevance(&self) -> &[f64] {
        &self.relevance
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Never true for a valid set.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Whether action `a` is in the set.
    pub fn contains(&self, a: usize) -> bool {
        self.actions.binary_search(&a).is_ok()
    }

    /// The JSON document: `{"actions": [{"index", "label", "direction", "p",
    /// "relevance"}], ...provenance}`. `direction` is the action's group and
    /// `p` its parameter (null if it has none).
    pub fn to_json(&self, space: &ActionSpace) -> serde_json::Value {
        let actions: Vec<ActionEntry> = self
            .actions
            .iter()
            .zip(&self.relevance)
            .map(|(&a, &relevance)| ActionEntry {
                index: Some(a),
                label: Some(Cow::Borrowed(space.get(a).label.as_str())),
                direction: Some(Cow::Borrowed(space.group_name(a))),
                p: space.get(a).param,
                relevance,
            })
            .collect();
        let mut doc = self.provenance.clone();
        doc.insert("size".into(), self.len().into());
        doc.insert(
            "actions".into(),
            serde_json::to_value(actions).expect("serialisable"),
        );
        serde_json::Value::Object(doc)
    }

    /// Reads the JSON document against an action space. Each entry is found
    /// by `label`, else by `direction` and `p`, else by `index`; an entry
    /// that names an action the space lacks is an error. Relevance that sums
    /// to one (within `RELEVANCE_TOLERANCE`) is kept as written, so a set
    /// read back from the document [`to_json`](Self::to_json) wrote is equal
    /// to the set written; other weights are normalised. The provenance (every
    /// key but `actions` and `size`) holds at most [`MAX_PROVENANCE_VALUES`]
    /// JSON values.
    pub fn from_json(doc: &serde_json::Value, space: &ActionSpace) -> Result<Self, ActionSetError> {
        if !doc.is_object() {
            return Err(ActionSetError::Format("expected a JSON object".into()));
        }
        Document { space }
            .deserialize(doc)
            .map_err(|e| ActionSetError::Format(e.to_string()))?
    }

    /// [`from_json`](Self::from_json) of JSON text (as UTF-8 bytes), read
    /// straight into the set: no tree of the document is built, so reading
    /// takes little more memory than the text (the entries, 16 bytes each,
    /// and the provenance). A syntax error is a [`ActionSetError::Format`]
    /// naming its line and column.
    pub fn from_json_slice(text: &[u8], space: &ActionSpace) -> Result<Self, ActionSetError> {
        let mut reader = serde_json::Deserializer::from_slice(text);
        Document { space }
            .deserialize(&mut reader)
            .and_then(|set| reader.end().map(|()| set))
            .map_err(|e| ActionSetError::Format(e.to_string()))?
    }
}

/// An action-set document read against `space` (the seed of
/// [`ActionSet::from_json`] and [`ActionSet::from_json_slice`]): `actions`
/// resolved entry by entry as they are read, the rest kept as provenance.
/// Errors in the JSON itself are the deserializer's; errors of the set
/// (an unknown action, a duplicate, bad relevance) are the inner result.
struct Document<'s> {
    space: &'s ActionSpace,
}

impl<'de> DeserializeSeed<'de> for Document<'_> {
    type Value = Result<ActionSet, ActionSetError>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for Document<'_> {
    type Value = Result<ActionSet, ActionSetError>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("an action set (a JSON object)")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut entries = None;
        let mut provenance = serde_json::Map::new();
        let mut left = MAX_PROVENANCE_VALUES;
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "actions" if entries.is_some() => return Err(de::Error::duplicate_field("actions")),
                "actions" => entries = Some(map.next_value_seed(Entries { space: self.space })?),
                "size" => {
                    map.next_value::<IgnoredAny>()?;
                }
                _ => {
                    let value = map.next_value_seed(Bounded { left: &mut left })?;
                    provenance.insert(key, value);
                }
            }
        }
        let Some(entries) = entries else {
            return Ok(Err(ActionSetError::Format(
                if provenance.contains_key("intervals") {
                    "this is a continuous action set (p-intervals per direction); this task's actions are discrete"
                    .into()
                } else {
                    "no \"actions\" key".into()
                },
            )));
        };
        let pairs = match entries {
            Ok(pairs) => pairs,
            // The pieces of a continuous set (as the continuous-action
            // experiment stores them) on a task without those pieces.
            Err(ActionSetError::UnknownAction(_)) if provenance.contains_key("continuous") => {
                return Ok(Err(ActionSetError::Format(
                    "this is a continuous action set (the pieces of p-intervals); this task's actions are discrete"
                        .into(),
                )));
            }
            Err(e) => return Ok(Err(e)),
        };
        Ok(ActionSet::from_relevance(pairs, self.space.len()).map(|mut set| {
            set.provenance = provenance;
            set
        }))
    }
}

/// The `actions` array: each entry resolved against the space as it is
/// read, so that only `(action, relevance)` pairs are kept. After the first
/// entry that names no action of the space, the rest are read and dropped.
struct Entries<'s> {
    space: &'s ActionSpace,
}

impl<'de> DeserializeSeed<'de> for Entries<'_> {
    type Value = Result<Vec<(usize, f64)>, ActionSetError>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for Entries<'_> {
    type Value = Result<Vec<(usize, f64)>, ActionSetError>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a list of actions")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut lookup = Lookup::new(self.space);
        let mut pairs = Vec::new();
        while let Some(entry) = seq.next_element::<ActionEntry<'de>>()? {
            match entry.resolve(&mut lookup) {
                Ok(action) => pairs.push((action, entry.relevance)),
                Err(e) => {
                    while seq.next_element::<IgnoredAny>()?.is_some() {}
                    return Ok(Err(e));
                }
            }
        }
        Ok(Ok(pairs))
    }
}

/// The provenance of several sets combined: a key every set has with the
/// same value keeps it; any other key (values that differ, or a key some
/// sets lack, `null` there) holds the list of the sets' values in order.
fn common_provenance(sets: &[ActionSet]) -> serde_json::Map<String, serde_json::Value> {
    let keys: std::collections::BTreeSet<&String> = sets.iter().flat_map(|s| s.provenance.keys()).collect();
    keys.into_iter()
        .map(|key| {
            let values: Vec<serde_json::Value> = sets
                .iter()
                .map(|s| s.provenance.get(key).cloned().unwrap_or(serde_json::Value::Null))
                .collect();
            let value = if values.iter().all(|v| *v == values[0])
                && sets.iter().all(|s| s.provenance.contains_key(key))
            {
                values[0].clone()
            } else {
                values.into()
            };
            (key.clone(), value)
        })
        .collect()
}

/// A provenance value, as `serde_json::Value` reads it, counting each value
/// read against the provenance's budget ([`MAX_PROVENANCE_VALUES`]).
struct Bounded<'b> {
    left: &'b mut usize,
}

impl Bounded<'_> {
    fn take<E: de::Error>(&mut self) -> Result<(), E> {
        if *self.left == 0 {
            return Err(E::custom(format!(
                "the provenance (every key but \"actions\" and \"size\") holds more than \
                 {MAX_PROVENANCE_VALUES} JSON values"
            )));
        }
        *self.left -= 1;
        Ok(())
    }
}

impl<'de> DeserializeSeed<'de> for Bounded<'_> {
    type Value = serde_json::Value;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Bounded<'_> {
    type Value = serde_json::Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E: de::Error>(mut self, v: bool) -> Result<Self::Value, E> {
        self.take()?;
        Ok(v.into())
    }

    fn visit_i64<E: de::Error>(mut self, v: i64) -> Result<Self::Value, E> {
        self.take()?;
        Ok(v.into())
    }

    fn visit_u64<E: de::Error>(mut self, v: u64) -> Result<Self::Value, E> {
        self.take()?;
        Ok(v.into())
    }

    fn visit_f64<E: de::Error>(mut self, v: f64) -> Result<Self::Value, E> {
        self.take()?;
        Ok(serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number))
    }

    fn visit_str<E: de::Error>(mut self, v: &str) -> Result<Self::Value, E> {
        self.take()?;
        Ok(v.into())
    }

    fn visit_string<E: de::Error>(mut self, v: String) -> Result<Self::Value, E> {
        self.take()?;
        Ok(v.into())
    }

    fn visit_unit<E: de::Error>(mut self) -> Result<Self::Value, E> {
        self.take()?;
        Ok(serde_json::Value::Null)
    }

    fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
        self.visit_unit()
    }

    fn visit_some<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_any(self)
    }

    fn visit_seq<A: SeqAccess<'de>>(mut self, mut seq: A) -> Result<Self::Value, A::Error> {
        self.take()?;
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(Bounded { left: self.left })? {
            items.push(item);
        }
        Ok(serde_json::Value::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(mut self, mut map: A) -> Result<Self::Value, A::Error> {
        self.take()?;
        let mut object = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let value = map.next_value_seed(Bounded { left: self.left })?;
            object.insert(key, value);
        }
        Ok(serde_json::Value::Object(object))
    }
}

/// The actions of a space by label, and by group name and parameter, for
/// resolving the entries of a document in time linear in its length. The
/// first [`Lookup::SCANS`] entries of each kind are found by a scan of the
/// space; an index is built for the rest, so a set of a few actions over a
/// large space takes no index, and a large set no quadratic time.
struct Lookup<'s> {
    space: &'s ActionSpace,
    /// Entries found by label, and by direction and `p`, so far.
    found: (usize, usize),
    /// Label -> the first action with it.
    labels: Option<HashMap<&'s str, usize>>,
    /// Group name -> `(parameter, first action with it)`, by parameter.
    params: Option<HashMap<&'s str, Vec<(f64, usize)>>>,
}

impl<'s> Lookup<'s> {
    /// Entries of each kind found by a scan before an index is built.
    const SCANS: usize = 8;

    fn new(space: &'s ActionSpace) -> Self {
        Self {
            space,
            found: (0, 0),
            labels: None,
            params: None,
        }
    }

    /// The first action labelled `label` (as [`ActionSpace::find`]).
    fn label(&mut self, label: &str) -> Option<usize> {
        let space = self.space;
        self.found.0 += 1;
        if self.labels.is_none() && self.found.0 <= Self::SCANS {
            return space.find(label);
        }
        let labels = self.labels.get_or_insert_with(|| {
            let mut labels = HashMap::with_capacity(space.len());
            for a in (0..space.len()).rev() {
                labels.insert(space.get(a).label.as_str(), a);
            }
            labels
        });
        labels.get(label).copied()
    }

    /// The first action of a group named `group` whose parameter is within
    /// `1e-9` of `p`.
    fn param(&mut self, group: &str, p: f64) -> Option<usize> {
        let space = self.space;
        self.found.1 += 1;
        if self.params.is_none() && self.found.1 <= Self::SCANS {
            return (0..space.len()).find(|&a| {
                space.group_name(a) == group && space.get(a).param.is_some_and(|q| (q - p).abs() < 1e-9)
            });
        }
        let params = self.params.get_or_insert_with(|| {
            let mut params: HashMap<&str, Vec<(f64, usize)>> = HashMap::new();
            for a in 0..space.len() {
                if let Some(q) = space.get(a).param {
                    params.entry(space.group_name(a)).or_default().push((q, a));
                }
            }
            for row in params.values_mut() {
                row.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                // Of equal parameters only the first action can be found.
                row.dedup_by(|later, first| later.0 == first.0);
            }
            params
        });
        let row = params.get(group)?;
        // `q - p` grows with `q`, so the parameters within 1e-9 of `p` are
        // one run of the sorted row.
        let from = row.partition_point(|&(q, _)| q - p <= -1e-9);
        row[from..]
            .iter()
            .take_while(|&&(q, _)| q - p < 1e-9)
            .filter(|&&(q, _)| (q - p).abs() < 1e-9)
            .map(|&(_, a)| a)
            .min()
    }
}

/// One entry of a document's `actions`.
#[derive(Debug, Serialize, Deserialize)]
struct ActionEntry<'a> {
    #[serde(default)]
    index: Option<usize>,
    #[serde(default, borrow)]
    label: Option<Cow<'a, str>>,
    #[serde(default, borrow)]
    direction: Option<Cow<'a, str>>,
    #[serde(default)]
    p: Option<f64>,
    relevance: f64,
}

impl ActionEntry<'_> {
    fn resolve(&self, lookup: &mut Lookup<'_>) -> Result<usize, ActionSetError> {
        if let Some(label) = &self.label {
            return lookup
                .label(label)
                .ok_or_else(|| ActionSetError::UnknownAction(format!("{label:?}")));
        }
        if let (Some(d), Some(p)) = (&self.direction, self.p) {
            return lookup
                .param(d, p)
                .ok_or_else(|| ActionSetError::UnknownAction(format!("{d} p={p}")));
        }
        match self.index {
            Some(i) if i < lookup.space.len() => Ok(i),
            Some(i) => Err(ActionSetError::UnknownAction(format!("index {i}"))),
            None => Err(ActionSetError::Format(
                "each action needs a label, a direction and p, or an index".into(),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(pairs: Vec<(usize, f64)>, provenance: serde_json::Value) -> ActionSet {
        let mut set = ActionSet::new(pairs, 4).expect("a valid set");
        set.provenance = provenance.as_object().expect("an object").clone();
        set
    }

    fn names(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn values_keep_the_first_maximum_or_every_near_one() {
        let rows: [&[f32]; 3] = [&[0.0, 2.0, 2.0], &[5.0, -1.0, 4.5], &[f32::NAN, 1.0, 0.0]];
        let greedy = ActionSet::of_values(rows, 3, Keep::Greedy).unwrap().unwrap();
        // Ties go to the first; a NaN is no maximum.
        assert_eq!(greedy.actions(), &[0, 1]);
        assert_eq!(greedy.relevance(), &[1.0 / 3.0, 2.0 / 3.0]);
        let near = ActionSet::of_values(rows, 3, Keep::Within(0.5)).unwrap().unwrap();
        assert_eq!(near.relevance(), &[0.2, 0.4, 0.4]);
        assert_eq!(
            ActionSet::of_values(Vec::<Vec<f64>>::new(), 3, Keep::Greedy).unwrap(),
            None
        );
    }

    #[test]
    fn values_in_a_spaces_tie_order_prefer_the_lowest_parameter() {
        use crate::mdp::Action;
        let space = ActionSpace::new(
            names(&["N", "S"]),
            vec![
                Action {
                    label: "N0.9".into(),
                    group: 0,
                    param: Some(0.9),
                },
                Action {
                    label: "S0.1".into(),
                    group: 1,
                    param: Some(0.1),
                },
            ],
        );
        let keep = Keep::GreedyInOrder {
            space: &space,
            ties: 1e-9,
        };
        let pick = |row: [f64; 2]| ActionSet::of_values([row], 2, keep).unwrap().unwrap().actions()[0];
        assert_eq!(pick([1.0, 1.0]), 1);
        assert_eq!(pick([1.0 + 1e-10, 1.0]), 1);
        assert_eq!(pick([1.0 + 1e-8, 1.0]), 0);
    }

    #[test]
    fn values_of_the_wrong_length_or_without_a_maximum_name_the_row() {
        let short: [&[f64]; 2] = [&[1.0, 2.0], &[1.0]];
        let e = ActionSet::of_values(short, 2, Keep::Greedy).unwrap_err();
        assert_eq!(e.to_string(), "row 1 has 1 values for 2 actions");
        let empty: [&[f64]; 1] = [&[f64::NAN, f64::INFINITY]];
        let e = ActionSet::of_values(empty, 2, Keep::Greedy).unwrap_err();
        assert_eq!(e.to_string(), "row 0 has no finite maximum");
    }

    #[test]
    fn union_of_averages_relevance_and_names_the_sources() {
        let a = set(
            vec![(0, 0.5), (1, 0.5)],
            serde_json::json!({"method": "rtp", "episodes": 10, "seed": 1, "sources": ["x"]}),
        );
        let b = set(
            vec![(1, 0.25), (3, 0.75)],
            serde_json::json!({"method": "rtp", "episodes": 12, "seed": 1, "sources": ["y"]}),
        );
        let union = ActionSet::union_of(vec![a.clone(), b.clone()], &names(&["A", "B"]), 4).expect("a union");
        assert_eq!(union.actions(), &[0, 1, 3]);
        assert_eq!(union.relevance(), &[0.25, 0.375, 0.375]);
        assert_eq!(union.actions(), ActionSet::average(&[a, b], 4).actions());
        // Agreed keys kept, differing ones listed per source, sources named.
        assert_eq!(
            serde_json::Value::Object(union.provenance),
            serde_json::json!({"method": "rtp", "episodes": [10, 12], "seed": 1, "sources": ["A", "B"]})
        );
    }

    #[test]
    fn union_of_lists_a_key_some_sets_lack() {
        let a = set(
            vec![(0, 1.0)],
            serde_json::json!({"method": "rtp", "form": "exact"}),
        );
        let b = set(vec![(0, 1.0)], serde_json::json!({"method": "rtp"}));
        let union = ActionSet::union_of(vec![a, b], &names(&["A", "B"]), 4).expect("a union");
        assert_eq!(union.provenance["form"], serde_json::json!(["exact", null]));
        assert_eq!(union.provenance["method"], serde_json::json!("rtp"));
    }

    #[test]
    fn union_of_one_set_is_that_set_with_its_source() {
        let a = set(vec![(0, 0.3), (2, 0.7)], serde_json::json!({"method": "regular"}));
        let union = ActionSet::union_of(vec![a.clone()], &names(&["A"]), 4).expect("a union");
        assert_eq!(union.actions(), a.actions());
        assert_eq!(union.relevance(), a.relevance());
        assert_eq!(union.provenance["sources"], serde_json::json!(["A"]));
        assert_eq!(union.provenance["method"], serde_json::json!("regular"));
    }

    #[test]
    fn union_of_refuses_no_sets_a_wrong_name_count_and_foreign_actions() {
        let e = ActionSet::union_of(Vec::new(), &[], 4).unwrap_err();
        assert_eq!(e.to_string(), "cannot combine the sets: no sets");
        let a = set(vec![(0, 1.0)], serde_json::json!({}));
        let e = ActionSet::union_of(vec![a.clone()], &names(&["A", "B"]), 4).unwrap_err();
        assert_eq!(
            e.to_string(),
            "cannot combine the sets: 2 source names for 1 sets"
        );
        let b = set(vec![(3, 1.0)], serde_json::json!({}));
        let e = ActionSet::union_of(vec![a, b], &names(&["A", "B"]), 3).unwrap_err();
        assert_eq!(
            e.to_string(),
            "cannot combine the sets: the set of B has action 3, outside the 3 actions"
        );
    }
}
