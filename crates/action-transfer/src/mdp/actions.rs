//! Action sets whose actions may be parameterised, like the grid world's
//! `(direction, p)` pairs.

use serde::{Deserialize, Serialize};

/// One action: a member of a named group (the grid world's direction) with an
/// optional real parameter (the grid world's `p`).
///
/// The tile coder generalises over `param` within a group; an action with no
/// parameter is learned as its own tabular entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Human-readable name, unique within the action space (e.g. `N0.50`).
    pub label: String,
    /// Index into [`ActionSpace::groups`].
    pub group: usize,
    /// The continuous parameter, if the action has one.
    pub param: Option<f64>,
}

/// The shared action set `A` of a domain.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSpace {
    groups: Vec<String>,
    actions: Vec<Action>,
    tie_rank: Vec<usize>,
}

impl ActionSpace {
    /// Builds an action space. Panics if an action names a group that does
    /// not exist; loaders validate input before calling this.
    pub fn new(groups: Vec<String>, actions: Vec<Action>) -> Self {
        assert!(actions.iter().all(|a| a.group < groups.len()));
        // Deterministic tie rule: lowest parameter first, then group order,
        // then index. For the grid world: lowest p, then N, S, E, W.
        let mut order: Vec<usize> = (0..actions.len()).collect();
        order.sort_by(|&i, &j| {
            let (a, b) = (&actions[i], &actions[j]);
            let (pa, pb) = (a.param.unwrap_or(0.0), b.param.unwrap_or(0.0));
            pa.total_cmp(&pb).then(a.group.cmp(&b.group)).then(i.cmp(&j))
        });
        let mut tie_rank = vec![0; actions.len()];
        for (rank, &i) in order.iter().enumerate() {
            tie_rank[i] = rank;
        }
        Self {
            groups,
            actions,
            tie_rank,
        }
    }

    /// Unparameterised actions, each its own group, labelled by `labels`.
    pub fn plain(labels: Vec<String>) -> Self {
        let actions = labels
            .iter()
            .enumerate()
            .map(|(i, l)| Action {
                label: l.clone(),
                group: i,
                param: None,
            })
            .collect();
        Self::new(labels, actions)
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are no actions.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Group names (the grid world's `N`, `S`, `E`, `W`).
    pub fn groups(&self) -> &[String] {
        &self.groups
    }

    /// All actions in index order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &Action> {
        self.actions.iter()
    }

    /// Action `a`.
    pub fn get(&self, a: usize) -> &Action {
        &self.actions[a]
    }

    /// The group name of action `a`.
    pub fn group_name(&self, a: usize) -> &str {
        &self.groups[self.actions[a].group]
    }

    /// Position of `a` in the tie-breaking order (0 = preferred).
    pub(crate) fn tie_rank(&self, a: usize) -> usize {
        self.tie_rank[a]
    }

    /// Index of the action with this label.
    pub fn find(&self, label: &str) -> Option<usize> {
        self.actions.iter().position(|a| a.label == label)
    }
}
