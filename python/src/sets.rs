//! Action spaces and action sets as Python objects.

use std::sync::Arc;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyString};
use rand::SeedableRng;

use action_transfer::action_set::ActionSet as RustSet;
use action_transfer::mdp::{Action, ActionSpace as RustSpace};
use action_transfer::rng::Stream;

/// The shared action set `A` of a domain: per action a label, a group (the
/// grid world's direction) and an optional real parameter (the grid world's
/// `p`), over which the learner generalises.
///
/// Args:
///     groups: The group names.
///     actions: Per action `(label, group index, parameter or None)`;
///         labels must be unique.
///
/// Raises:
///     ValueError: no actions, a group index out of range, a repeated label
///         or a parameter that is not finite.
#[pyclass(module = "action_transfer._core", frozen, from_py_object)]
#[derive(Debug, Clone)]
pub struct ActionSpace {
    pub(crate) space: Arc<RustSpace>,
}

#[pymethods]
impl ActionSpace {
    /// `groups` names the groups; each action is `(label, group index,
    /// parameter or None)`. Labels must be unique.
    #[new]
    fn py_new(groups: Vec<String>, actions: Vec<(String, usize, Option<f64>)>) -> PyResult<Self> {
        if actions.is_empty() {
            return Err(PyValueError::new_err("actions: the action space is empty"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (label, group, param) in &actions {
            if *group >= groups.len() {
                return Err(PyValueError::new_err(format!(
                    "actions: {label:?} names group {group} of {}",
                    groups.len()
                )));
            }
            if !seen.insert(label.clone()) {
                return Err(PyValueError::new_err(format!(
                    "actions: label {label:?} appears twice"
                )));
            }
            if param.is_some_and(|p| !p.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "actions: {label:?} has a parameter that is not a finite number"
                )));
            }
        }
        let actions = actions
            .into_iter()
            .map(|(label, group, param)| Action { label, group, param })
            .collect();
        Ok(Self {
            space: Arc::new(RustSpace::new(groups, actions)),
        })
    }

    /// `n` unstructured actions labelled `"0"`, `"1"`, ..., each its own group.
    #[staticmethod]
    fn plain(n: usize) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("n: the action space is empty"));
        }
        Ok(Self {
            space: Arc::new(RustSpace::plain((0..n).map(|i| i.to_string()).collect())),
        })
    }

    fn __len__(&self) -> usize {
        self.space.len()
    }

    /// Pickling: the constructor's arguments.
    #[allow(clippy::type_complexity)]
    fn __getnewargs__(&self) -> (Vec<String>, Vec<(String, usize, Option<f64>)>) {
        let actions = self
            .space
            .iter()
            .map(|a| (a.label.clone(), a.group, a.param))
            .collect();
        (self.space.groups().to_vec(), actions)
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    /// The group names.
    #[getter]
    fn groups(&self) -> Vec<String> {
        self.space.groups().to_vec()
    }

    /// Per action, `(label, group name, parameter or None)`.
    #[getter]
    fn actions(&self) -> Vec<(String, String, Option<f64>)> {
        (0..self.space.len())
            .map(|a| {
                let action = self.space.get(a);
                (
                    action.label.clone(),
                    self.space.group_name(a).to_string(),
                    action.param,
                )
            })
            .collect()
    }

    /// The index of the action labelled `label`, or None.
    fn find(&self, label: &str) -> Option<usize> {
        self.space.find(label)
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.space == other.space
    }

    fn __repr__(&self) -> String {
        format!(
            "ActionSpace({} actions in groups {:?})",
            self.space.len(),
            self.space.groups()
        )
    }
}

/// A subset of a domain's actions, each with a relevance weight (weights sum
/// to one), as regular transfer and RTP produce it.
///
/// Args:
///     space: The action space the set is over.
///     actions: The kept actions, indices into `space`.
///     relevance: Their weights (non-negative, normalised to sum to one;
///         weights that already sum to one within 1e-9, such as another
///         set's `relevance`, are kept exactly), or None (default) for
///         uniform weights.
///
/// Raises:
///     ValueError: no actions, an action listed twice or outside `space`,
///         `relevance` of another length than `actions`, or weights that are
///         negative, not finite or sum to zero.
#[pyclass(module = "action_transfer._core", frozen, from_py_object)]
#[derive(Debug, Clone)]
pub struct ActionSet {
    pub(crate) set: RustSet,
    pub(crate) space: Arc<RustSpace>,
    /// How the learned auxiliary run that made the set went, as JSON
    /// (`transfer`'s sets only; not part of the set's value).
    pub(crate) diagnostics: Option<String>,
}

impl ActionSet {
    /// `set` over `space`.
    pub(crate) fn wrap(set: RustSet, space: &Arc<RustSpace>) -> Self {
        Self {
            set,
            space: Arc::clone(space),
            diagnostics: None,
        }
    }

    /// The same set, carrying `diagnostics` (JSON) of the run that made it.
    pub(crate) fn with_diagnostics(self, diagnostics: Option<String>) -> Self {
        Self { diagnostics, ..self }
    }
}

#[pymethods]
impl ActionSet {
    /// A set of `actions` (indices into `space`) with `relevance` weights
    /// (non-negative, normalised to sum to one unless they already do;
    /// uniform if omitted).
    #[new]
    #[pyo3(signature = (space, actions, relevance=None))]
    fn py_new(space: ActionSpace, actions: Vec<usize>, relevance: Option<Vec<f64>>) -> PyResult<Self> {
        let weights = relevance.unwrap_or_else(|| vec![1.0; actions.len()]);
        if weights.len() != actions.len() {
            return Err(PyValueError::new_err(format!(
                "relevance: {} weights for {} actions",
                weights.len(),
                actions.len()
            )));
        }
        let set = RustSet::from_relevance(actions.into_iter().zip(weights).collect(), space.space.len())
            .map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        Ok(Self::wrap(set, &space.space))
    }

    /// Every action of `space`, uniform relevance.
    #[staticmethod]
    fn full(space: ActionSpace) -> Self {
        Self::wrap(RustSet::full(space.space.len()), &space.space)
    }

    /// `size` actions of `space` drawn uniformly without replacement
    /// (stream `seed`, an integer from 0 to 2**64 - 1, or None for one drawn
    /// from the operating system's entropy; the seed used is the set's
    /// `seed`), uniform relevance: the paper's random-subset control.
    #[staticmethod]
    #[pyo3(signature = (space, size, seed=None))]
    fn random_subset(
        py: Python<'_>,
        space: ActionSpace,
        size: usize,
        seed: Option<Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        // The package's one seed check (and its draw for None).
        let seed: u64 = py
            .import("action_transfer._checks")?
            .getattr("seed")?
            .call1(("seed", seed))?
            .extract()?;
        let mut rng = Stream::seed_from_u64(seed);
        let mut set = RustSet::random_subset(space.space.len(), size, &mut rng)
            .map_err(|e| PyValueError::new_err(format!("size: {e}")))?;
        set.provenance.insert("seed".into(), seed.into());
        Ok(Self::wrap(set, &space.space))
    }

    /// The set transferred from several auxiliary tasks, as `atx transfer
    /// A B` makes it: the union of `sets` (over one action space) with
    /// relevances averaged, one set as it is; the provenance is what the
    /// sets' provenances agree on (a key on which they differ holds the list
    /// of their values), with `"sources"` the names `sources` (one per set,
    /// distinct). When any set carries diagnostics, the union's are
    /// `{"sources": {name: that set's diagnostics or None}, "warnings":
    /// ["name: warning", ...]}`.
    #[staticmethod]
    fn union(sets: Vec<PyRef<'_, ActionSet>>, sources: Vec<String>) -> PyResult<Self> {
        let Some(first) = sets.first() else {
            return Err(PyValueError::new_err("sets: no sets to combine"));
        };
        if sources.len() != sets.len() {
            return Err(PyValueError::new_err(format!(
                "sources: {} names for {} sets",
                sources.len(),
                sets.len()
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        for source in &sources {
            if !seen.insert(source.as_str()) {
                return Err(PyValueError::new_err(format!(
                    "sources: {source:?} names two sets"
                )));
            }
        }
        let space = Arc::clone(&first.space);
        if let Some(i) = sets.iter().position(|s| s.space != space) {
            return Err(PyValueError::new_err(format!(
                "sets[{i}]: over another action space than sets[0]'s"
            )));
        }
        let diagnostics = sets.iter().any(|s| s.diagnostics.is_some()).then(|| {
            let mut by_source = serde_json::Map::new();
            let mut warnings = Vec::new();
            for (set, source) in sets.iter().zip(&sources) {
                let doc: serde_json::Value = set
                    .diagnostics
                    .as_deref()
                    .map(|d| serde_json::from_str(d).expect("diagnostics are JSON"))
                    .unwrap_or_default();
                if let Some(list) = doc.get("warnings").and_then(|w| w.as_array()) {
                    warnings.extend(
                        list.iter()
                            .filter_map(|w| w.as_str())
                            .map(|w| serde_json::Value::from(format!("{source}: {w}"))),
                    );
                }
                by_source.insert(source.clone(), doc);
            }
            serde_json::json!({"sources": by_source, "warnings": warnings}).to_string()
        });
        let union = RustSet::union_of(
            sets.iter().map(|s| s.set.clone()).collect(),
            &sources,
            space.len(),
        )
        .map_err(|e| PyValueError::new_err(format!("sets: {e}")))?;
        Ok(Self::wrap(union, &space).with_diagnostics(diagnostics))
    }

    /// Reads an action-set JSON document (as `atx transfer` writes it;
    /// `text` a str, or UTF-8 bytes) against `space`: each entry is matched
    /// by label, else by direction and p, else by index. Anything else is
    /// one `ValueError` starting `text: ` (`text: not an action set: no
    /// "actions" key`).
    #[staticmethod]
    fn from_json(text: &Bound<'_, PyAny>, space: ActionSpace) -> PyResult<Self> {
        let bad = |m: String| PyValueError::new_err(format!("text: {m}"));
        let set = if let Ok(s) = text.cast::<PyString>() {
            let s = s
                .to_cow()
                .map_err(|_| bad("the text is not valid Unicode (it holds a lone surrogate)".into()))?;
            RustSet::from_json_slice(s.as_bytes(), &space.space)
        } else if let Ok(b) = text.cast::<PyBytes>() {
            RustSet::from_json_slice(b.as_bytes(), &space.space)
        } else if let Ok(b) = text.cast::<PyByteArray>() {
            RustSet::from_json_slice(&b.to_vec(), &space.space)
        } else {
            return Err(bad(format!(
                "expected JSON text (a str or bytes), found {}",
                text.get_type().name()?
            )));
        };
        Ok(Self::wrap(set.map_err(|e| bad(e.to_string()))?, &space.space))
    }

    /// The JSON document, exactly as `atx transfer -o SET.json` writes it.
    fn to_json(&self) -> String {
        let doc = self.set.to_json(&self.space);
        serde_json::to_string_pretty(&doc).expect("serialisable") + "\n"
    }

    /// The kept actions: indices into the original action space, ascending.
    #[getter]
    fn actions(&self) -> Vec<usize> {
        self.set.actions().to_vec()
    }

    /// Relevance of each kept action (sums to one).
    #[getter]
    fn relevance(&self) -> Vec<f64> {
        self.set.relevance().to_vec()
    }

    /// Labels of the kept actions.
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.set
            .actions()
            .iter()
            .map(|&a| self.space.get(a).label.clone())
            .collect()
    }

    /// Group names (directions) of the kept actions.
    #[getter]
    fn groups(&self) -> Vec<String> {
        self.set
            .actions()
            .iter()
            .map(|&a| self.space.group_name(a).to_string())
            .collect()
    }

    /// Parameters (p) of the kept actions.
    #[getter]
    fn params(&self) -> Vec<Option<f64>> {
        self.set
            .actions()
            .iter()
            .map(|&a| self.space.get(a).param)
            .collect()
    }

    /// How the set was made (`"regular"`, `"rtp"`, ...), if recorded.
    #[getter]
    fn method(&self) -> Option<String> {
        self.set
            .provenance
            .get("method")
            .and_then(|m| m.as_str())
            .map(str::to_string)
    }

    /// The seed the set was made from (recorded in its provenance by
    /// `transfer` with the Q-learning solver and by `random_subset`), or
    /// None.
    #[getter]
    fn seed(&self) -> Option<u64> {
        self.set
            .provenance
            .get("seed")
            .and_then(serde_json::Value::as_u64)
    }

    /// The provenance recorded with the set, as JSON text.
    #[getter]
    fn provenance_json(&self) -> String {
        serde_json::to_string(&self.set.provenance).expect("serialisable")
    }

    /// The action space the set is over.
    /// How the learned auxiliary run that made this set went (a dict:
    /// `episodes`, `steps`, `terminated` episodes, whether the task
    /// `terminates` at all, a `curve` of about 100 blocks with
    /// `episode`, `mean_return`, `mean_steps`, `terminated`, and the
    /// `warnings` it gives), or None (a set not made by a learned run, or
    /// read back from JSON or a pickle: the diagnostics describe the run,
    /// not the set, and are not part of its value).
    #[getter]
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.diagnostics {
            Some(text) => Ok(Some(py.import("json")?.call_method1("loads", (text.as_str(),))?)),
            None => Ok(None),
        }
    }

    #[getter]
    fn space(&self) -> ActionSpace {
        ActionSpace {
            space: Arc::clone(&self.space),
        }
    }

    fn __len__(&self) -> usize {
        self.set.len()
    }

    /// Pickling: the document and its action space.
    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, (String, ActionSpace))> {
        let py = slf.py();
        let this = slf.get();
        let from_json = py.get_type::<Self>().getattr("from_json")?.unbind();
        Ok((from_json, (this.to_json(), this.space())))
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    fn __contains__(&self, action: usize) -> bool {
        self.set.contains(action)
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.set == other.set && self.space == other.space
    }

    fn __repr__(&self) -> String {
        let mut groups: Vec<&str> = self
            .set
            .actions()
            .iter()
            .map(|&a| self.space.group_name(a))
            .collect();
        groups.dedup();
        format!(
            "ActionSet({} of {} actions, method={}, groups={:?})",
            self.set.len(),
            self.space.len(),
            self.method().unwrap_or_else(|| "None".into()),
            groups
        )
    }
}

/// The set that action values over states give (the library's
/// `ActionSet::of_values`): `q` holds `rows` rows of `len(space)`
/// little-endian `float64` values; `keep` is `"greedy"` (the first maximum
/// in index order), `"space"` (the first in `space`'s tie order among the
/// values within `tolerance` of the maximum: the exact solver's rule at its
/// tie tolerance) or
/// `"within"` (every action within `tolerance` of the maximum). None when
/// there are no rows; ValueError naming the row when one has no finite
/// maximum.
#[pyfunction]
#[pyo3(signature = (space, q, rows, keep, tolerance))]
pub fn values_set(
    space: ActionSpace,
    q: &[u8],
    rows: usize,
    keep: &str,
    tolerance: f64,
) -> PyResult<Option<ActionSet>> {
    use action_transfer::action_set::Keep;
    let n = space.space.len();
    if n == 0 || q.len() != rows * n * 8 {
        return Err(PyValueError::new_err(format!(
            "q: {} bytes for {rows} rows of {n} float64 values",
            q.len()
        )));
    }
    let keep = match keep {
        "greedy" => Keep::Greedy,
        "space" => Keep::GreedyInOrder {
            space: &space.space,
            ties: tolerance,
        },
        "within" => Keep::Within(tolerance),
        other => return Err(PyValueError::new_err(format!("keep: unknown rule {other:?}"))),
    };
    let values: Vec<f64> = q
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    let set = RustSet::of_values(values.chunks_exact(n), n, keep)
        .map_err(|e| PyValueError::new_err(format!("q: {e}")))?;
    Ok(set.map(|set| ActionSet::wrap(set, &space.space)))
}

/// RTP's set from the regular set and the perturbed heads' sets (the
/// library's `ActionSet::rtp_union`): relevances averaged over all of them,
/// `phi` and the `k` heads drawn in the provenance.
#[pyfunction]
pub fn rtp_union(
    regular: PyRef<'_, ActionSet>,
    trials: Vec<PyRef<'_, ActionSet>>,
    phi: f64,
    k: usize,
) -> ActionSet {
    let sets = trials.iter().map(|t| t.set.clone()).collect();
    ActionSet::wrap(
        RustSet::rtp_union(&regular.set, sets, phi, k, regular.space.len()),
        &regular.space,
    )
}

/// The exact solver's tie tolerance: actions whose `Q` is within this of the
/// best are tied (the library's `solve::TIE_TOLERANCE`).
#[pyfunction]
pub fn tie_tolerance() -> f64 {
    action_transfer::solve::TIE_TOLERANCE
}
