//! The JSON MDP format, for users who bring their own MDPs.
//!
//! ```json
//! {
//!   "format": "action-transfer-mdp/1",
//!   "gamma": 0.95,
//!   "actions": [{"label": "N0.50", "group": "N", "param": 0.5}, ...],
//!   "states": [{"label": "r0c0", "row": 0, "col": 0, "kind": "empty"}, ...],
//!   "grid": {"rows": 13, "cols": 13},
//!   "transitions": [[[[next, prob], ...], ...one list per action], ...one per state],
//!   "rewards": [[R(s, a) for each action], ...one list per state],
//!   "structure": {"classes": [...], "outcomes": [...], "t": [[[t(c,a,o)]]],
//!                 "r": [[r(c,a)]], "kappa": [class per state], "eta": [[next per outcome]]}
//! }
//! ```
//!
//! Only `gamma`, `actions` and either `transitions` + `rewards` or
//! `structure` are required. `group` and `param` are optional (an action
//! without them is learned tabularly); `states`, `grid` and the cell fields
//! are optional and only used for drawing. When both `structure` and
//! `transitions` are given they must agree.

use std::collections::{HashMap, HashSet};

use serde::{Deserialize, Serialize};

use crate::error::MdpError;
use crate::mdp::{Action, ActionSpace, Dynamics, FactoredDynamics, FiniteMdp, SparseDynamics};

/// The `format` tag written by [`MdpDocument::from_mdp`].
pub(crate) const FORMAT: &str = "action-transfer-mdp/1";

/// The serialised form of a finite MDP.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdpDocument {
    /// Format tag; optional on input.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// Discount factor in `[0, 1)`.
    pub gamma: f64,
    /// The shared action set.
    pub actions: Vec<ActionDoc>,
    /// Optional per-state labels and cells.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub states: Vec<StateDoc>,
    /// Grid size, when states sit on a grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<GridDoc>,
    /// `transitions[s][a]` = list of `[next, probability]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transitions: Option<Vec<Vec<SuccessorList>>>,
    /// `rewards[s][a]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rewards: Option<Vec<Vec<f64>>>,
    /// The related-task structure, if the MDP has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structure: Option<StructureDoc>,
}

/// `[[next, probability], ...]` for one `(s, a)`.
pub type SuccessorList = Vec<(usize, f64)>;

/// One action.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionDoc {
    /// Unique name.
    pub label: String,
    /// Group name (e.g. a direction); defaults to the label.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// Continuous parameter within the group.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param: Option<f64>,
}

/// One state.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateDoc {
    /// Name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Grid row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row: Option<usize>,
    /// Grid column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub col: Option<usize>,
    /// Cell kind: `empty`, `goal` or `quicksand`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<crate::gridworld::CellKind>,
}

/// Grid dimensions.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridDoc {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
}

/// The domain/task structure (Definitions 1-2).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureDoc {
    /// Class names.
    pub classes: Vec<String>,
    /// Outcome names.
    pub outcomes: Vec<String>,
    /// `t[c][a][o]`.
    pub t: Vec<Vec<Vec<f64>>>,
    /// `r[c][a]`.
    pub r: Vec<Vec<f64>>,
    /// `kappa[s]`.
    pub kappa: Vec<usize>,
    /// `eta[s][o]`.
    pub eta: Vec<Vec<usize>>,
}

impl MdpDocument {
    /// Serialises an MDP (always with explicit transitions; with the
    /// structure too when it has one).
    pub(crate) fn from_mdp(mdp: &FiniteMdp) -> Self {
        let space = mdp.actions();
        let actions = space
            .iter()
            .map(|a| ActionDoc {
                label: a.label.clone(),
                group: Some(space.groups()[a.group].clone()),
                param: a.param,
            })
            .collect();
        let (n, m) = (mdp.n_states(), mdp.n_actions());
        let transitions = (0..n)
            .map(|s| (0..m).map(|a| mdp.transition_row(s, a)).collect())
            .collect();
        let rewards = (0..n)
            .map(|s| (0..m).map(|a| mdp.reward(s, a)).collect())
            .collect();
        let structure = mdp.factored().map(|f| StructureDoc {
            classes: f.class_names().to_vec(),
            outcomes: f.outcome_names().to_vec(),
            t: (0..f.n_classes())
                .map(|c| (0..m).map(|a| f.outcome_probabilities(c, a).to_vec()).collect())
                .collect(),
            r: (0..f.n_classes()).map(|c| f.class_rewards(c).to_vec()).collect(),
            kappa: (0..n).map(|s| f.class_of(s)).collect(),
            eta: (0..n).map(|s| f.successors(s).collect()).collect(),
        });
        Self {
            format: Some(FORMAT.into()),
            gamma: mdp.gamma(),
            actions,
            states: Vec::new(),
            grid: None,
            transitions: Some(transitions),
            rewards: Some(rewards),
            structure,
        }
    }

    /// Builds and validates the MDP.
    pub(crate) fn to_mdp(&self) -> Result<FiniteMdp, MdpError> {
        if let Some(f) = &self.format
            && f != FORMAT
        {
            return Err(MdpError::Shape(format!(
                "unknown format {f:?}, expected {FORMAT:?}"
            )));
        }
        let space = self.action_space()?;
        let m = space.len();
        let sparse = match (&self.transitions, &self.rewards) {
            (Some(t), Some(r)) => Some(sparse_from_doc(t, r, m)?),
            (None, None) => None,
            _ => {
                return Err(MdpError::Shape(
                    "\"transitions\" and \"rewards\" go together".into(),
                ));
            }
        };
        let dynamics = match (&self.structure, sparse) {
            (Some(st), sparse) => {
                let factored = factored_from_doc(st, m)?;
                let mdp = FiniteMdp::new(space.clone(), self.gamma, Dynamics::Factored(factored))?;
                if let Some(sp) = sparse {
                    check_agreement(&mdp, &sp)?;
                }
                return self.check_states(mdp);
            }
            (None, Some(sp)) => Dynamics::Sparse(sp),
            (None, None) => {
                return Err(MdpError::Shape(
                    "the MDP needs \"transitions\" and \"rewards\", or \"structure\"".into(),
                ));
            }
        };
        self.check_states(FiniteMdp::new(space, self.gamma, dynamics)?)
    }

    fn check_states(&self, mdp: FiniteMdp) -> Result<FiniteMdp, MdpError> {
        if !self.states.is_empty() && self.states.len() != mdp.n_states() {
            return Err(MdpError::Shape(format!(
                "\"states\" lists {} states but the MDP has {}",
                self.states.len(),
                mdp.n_states()
            )));
        }
        Ok(mdp)
    }

    /// The actions, checked (labels unique, parameters finite), with the
    /// groups in order of first appearance. Linear in the number of
    /// actions: labels and group names are looked up in hash tables.
    fn action_space(&self) -> Result<ActionSpace, MdpError> {
        let mut groups: Vec<String> = Vec::new();
        let mut group_index: HashMap<&str, usize> = HashMap::new();
        let mut labels: HashSet<&str> = HashSet::with_capacity(self.actions.len());
        let mut actions = Vec::with_capacity(self.actions.len());
        for a in &self.actions {
            if !labels.insert(&a.label) {
                return Err(MdpError::Shape(format!(
                    "action label {:?} appears twice",
                    a.label
                )));
            }
            if a.param.is_some_and(|p| !p.is_finite()) {
                return Err(MdpError::Shape(format!(
                    "action {:?} has a non-finite param",
                    a.label
                )));
            }
            let name = a.group.as_deref().unwrap_or(&a.label);
            let group = *group_index.entry(name).or_insert_with(|| {
                groups.push(name.to_string());
                groups.len() - 1
            });
            actions.push(Action {
                label: a.label.clone(),
                group,
                param: a.param,
            });
        }
        Ok(ActionSpace::new(groups, actions))
    }
}

fn sparse_from_doc(
    t: &[Vec<Vec<(usize, f64)>>],
    r: &[Vec<f64>],
    m: usize,
) -> Result<SparseDynamics, MdpError> {
    if t.len() != r.len() {
        return Err(MdpError::Shape(format!(
            "\"transitions\" has {} states but \"rewards\" has {}",
            t.len(),
            r.len()
        )));
    }
    for (s, (ts, rs)) in t.iter().zip(r).enumerate() {
        if ts.len() != m || rs.len() != m {
            return Err(MdpError::Shape(format!(
                "state {s} has {} transition rows and {} rewards; there are {m} actions",
                ts.len(),
                rs.len()
            )));
        }
    }
    let rows: Vec<Vec<(usize, f64)>> = t.iter().flatten().cloned().collect();
    SparseDynamics::from_rows(t.len(), m, &rows, r.iter().flatten().copied().collect())
}

fn factored_from_doc(st: &StructureDoc, m: usize) -> Result<FactoredDynamics, MdpError> {
    let n_o = st.outcomes.len();
    let shape_ok = st.t.len() == st.classes.len()
        && st.r.len() == st.classes.len()
        && st
            .t
            .iter()
            .all(|c| c.len() == m && c.iter().all(|row| row.len() == n_o))
        && st.r.iter().all(|c| c.len() == m)
        && st.eta.len() == st.kappa.len()
        && st.eta.iter().all(|e| e.len() == n_o);
    if !shape_ok {
        return Err(MdpError::Shape(format!(
            "\"structure\" must have t[class][action][outcome], r[class][action] and eta[state][outcome] \
             with {} classes, {m} actions and {n_o} outcomes",
            st.classes.len()
        )));
    }
    FactoredDynamics::new(
        st.classes.clone(),
        st.outcomes.clone(),
        m,
        st.t.iter().flatten().flatten().copied().collect(),
        st.r.iter().flatten().copied().collect(),
        st.kappa.clone(),
        st.eta.iter().flatten().copied().collect(),
    )
}

fn check_agreement(mdp: &FiniteMdp, sparse: &SparseDynamics) -> Result<(), MdpError> {
    if sparse.n_states() != mdp.n_states() {
        return Err(MdpError::Shape(format!(
            "\"transitions\" has {} states but \"structure\" has {}",
            sparse.n_states(),
            mdp.n_states()
        )));
    }
    for s in 0..mdp.n_states() {
        for a in 0..mdp.n_actions() {
            let given = crate::mdp::merge_successors(sparse.transition_row(s, a).collect());
            let compiled = mdp.transition_row(s, a);
            let same = given.len() == compiled.len()
                && given
                    .iter()
                    .zip(&compiled)
                    .all(|(x, y)| x.0 == y.0 && (x.1 - y.1).abs() < 1e-9)
                && (sparse.reward(s, a) - mdp.reward(s, a)).abs() < 1e-12;
            if !same {
                return Err(MdpError::Shape(format!(
                    "\"transitions\"/\"rewards\" disagree with \"structure\" at state {s} action {a}"
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(actions: &[(&str, Option<&str>)]) -> MdpDocument {
        MdpDocument {
            format: None,
            gamma: 0.9,
            actions: actions
                .iter()
                .map(|&(label, group)| ActionDoc {
                    label: label.into(),
                    group: group.map(Into::into),
                    param: None,
                })
                .collect(),
            states: Vec::new(),
            grid: None,
            transitions: None,
            rewards: None,
            structure: None,
        }
    }

    #[test]
    fn groups_come_in_order_of_first_appearance_and_labels_are_unique() {
        let space = doc(&[("x", Some("B")), ("y", Some("A")), ("z", Some("B")), ("w", None)])
            .action_space()
            .unwrap();
        assert_eq!(space.groups(), ["B", "A", "w"]);
        let groups: Vec<usize> = space.iter().map(|a| a.group).collect();
        assert_eq!(groups, [0, 1, 0, 2]);
        let err = doc(&[("x", None), ("y", None), ("x", Some("G"))])
            .action_space()
            .unwrap_err();
        assert!(err.to_string().contains("\"x\" appears twice"), "{err}");
    }
}
