//! Action sets with relevance weights (Sherstov & Stone, "Relevance-weighted
//! action selection").

use rand::Rng;
use rand::seq::index;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mdp::{ActionSpace, FiniteMdp};
use crate::solve::{OptimalSolution, Restriction, SolveOptions};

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
                label: Some(space.get(a).label.clone()),
                direction: Some(space.group_name(a).to_string()),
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
    /// to the set written; other weights are normalised.
    pub fn from_json(doc: &serde_json::Value, space: &ActionSpace) -> Result<Self, ActionSetError> {
        let object = doc
            .as_object()
            .ok_or_else(|| ActionSetError::Format("expected a JSON object".into()))?;
        if object.contains_key("intervals") && !object.contains_key("actions") {
            return Err(ActionSetError::Format(
                "this is a continuous action set (p-intervals per direction); this task's actions are discrete"
                    .into(),
            ));
        }
        let entries = object
            .get("actions")
            .ok_or_else(|| ActionSetError::Format("no \"actions\" key".into()))?;
        let entries: Vec<ActionEntry> =
            serde_json::from_value(entries.clone()).map_err(|e| ActionSetError::Format(e.to_string()))?;
        let mut pairs = Vec::with_capacity(entries.len());
        for entry in &entries {
            let action = entry.resolve(space).map_err(|e| match e {
                // The pieces of a continuous set (as the continuous-action
                // experiment stores them) on a task without those pieces.
                ActionSetError::UnknownAction(_) if object.contains_key("continuous") => ActionSetError::Format(
                    "this is a continuous action set (the pieces of p-intervals); this task's actions are discrete"
                        .into(),
                ),
                e => e,
            })?;
            pairs.push((action, entry.relevance));
        }
        let mut set = Self::from_relevance(pairs, space.len())?;
        set.provenance = object
            .iter()
            .filter(|(k, _)| k.as_str() != "actions" && k.as_str() != "size")
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(set)
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct ActionEntry {
    #[serde(default)]
    index: Option<usize>,
    #[serde(default)]
    label: Option<String>,
    #[serde(default)]
    direction: Option<String>,
    #[serde(default)]
    p: Option<f64>,
    relevance: f64,
}

impl ActionEntry {
    fn resolve(&self, space: &ActionSpace) -> Result<usize, ActionSetError> {
        if let Some(label) = &self.label {
            return space
                .find(label)
                .ok_or_else(|| ActionSetError::UnknownAction(format!("{label:?}")));
        }
        if let (Some(d), Some(p)) = (&self.direction, self.p) {
            return (0..space.len())
                .find(|&a| {
                    space.group_name(a) == d && space.get(a).param.is_some_and(|q| (q - p).abs() < 1e-9)
                })
                .ok_or_else(|| ActionSetError::UnknownAction(format!("{d} p={p}")));
        }
        match self.index {
            Some(i) if i < space.len() => Ok(i),
            Some(i) => Err(ActionSetError::UnknownAction(format!("index {i}"))),
            None => Err(ActionSetError::Format(
                "each action needs a label, a direction and p, or an index".into(),
            )),
        }
    }
}
