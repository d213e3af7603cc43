//! What solving an auxiliary task by Q-learning gives back to Python: the
//! learned values with their greedy policy ([`Values`]), and the regular and
//! RTP sets with the run's diagnostics ([`Solution`]).
//!
//! The values are kept in the learner's own layout, so that `row` and
//! `greedy` compute exactly what the learner computed (the same sums in the
//! same order, ties to the lowest action), and they survive a round trip
//! through `layout()` and `q_bytes()` bit for bit.

use std::path::PathBuf;

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use serde::{Deserialize, Serialize};

use action_transfer::files;

use action_transfer::env::{BoxSpace, ObservationSpace};
use action_transfer::learn::{
    ActionValues, ActiveFeatures, MAX_TILINGS, QTable, StateTiles, StateTiling, TiledQ, argmax,
};

use crate::foreign::Obs;
use crate::sets::ActionSet;

/// Largest number of values a loaded solution may hold (as many as a
/// Python task may learn).
pub(crate) const MAX_VALUES: usize = 100_000_000;

/// How the values are laid out: one row per state, or one row per tile of
/// a tile coding over a `Box` (`StateTiles::with_units(tiling, box,
/// units)`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum Layout {
    /// `q[s][a]` over `n_states` states.
    Table {
        /// Number of states.
        n_states: usize,
    },
    /// `q[tile][a]`, `Q(x, a)` the sum over the tilings of `x`'s tiles.
    Tiles {
        /// Number of offset tilings.
        tilings: usize,
        /// Tile side in `units`.
        tile_width: f64,
        /// The box's lower corner.
        low: Vec<f64>,
        /// The box's upper corner.
        high: Vec<f64>,
        /// The unit of each dimension.
        units: Vec<f64>,
    },
    /// `q[feature][a]`, `Q(x, a)` the sum over the `active` features that
    /// the user's hook gives for `x`.
    Features {
        /// Number of features.
        n_features: usize,
        /// Features active at every observation.
        active: usize,
    },
}

/// A learned `Q` over the actions in use (every action, or a set), in the
/// learner's layout.
#[pyclass(module = "action_transfer._core", frozen)]
#[derive(Debug, Clone)]
pub struct Values {
    layout: Layout,
    /// The compiled tiles of a `Tiles` layout.
    tiles: Option<StateTiles>,
    /// The actions in use (indices into the action space), one per column.
    actions: Vec<usize>,
    /// Row-major: `q[row * k + column]`.
    q: Vec<f32>,
}

/// A value representation that can be read into [`Values`].
pub(crate) trait IntoValues {
    /// The values, laid out as the representation holds them.
    fn values(&self) -> Values;
}

impl IntoValues for QTable {
    fn values(&self) -> Values {
        let k = self.n_actions();
        Values {
            layout: Layout::Table {
                n_states: self.n_states(),
            },
            tiles: None,
            actions: (0..k).map(|a| self.global(a)).collect(),
            q: (0..self.n_states())
                .flat_map(|s| self.row(s).iter().copied())
                .collect(),
        }
    }
}

impl<O: AsRef<[f64]>> IntoValues for TiledQ<O> {
    fn values(&self) -> Values {
        let (tiling, space, units) = self.tiles().recipe();
        Values {
            layout: Layout::Tiles {
                tilings: tiling.tilings,
                tile_width: tiling.tile_width,
                low: space.low.clone(),
                high: space.high.clone(),
                units: units.to_vec(),
            },
            tiles: Some(self.tiles().clone()),
            actions: self.actions().iter().map(|&a| a as usize).collect(),
            q: self.weights().to_vec(),
        }
    }
}

impl IntoValues for TiledQ<Vec<u32>, ActiveFeatures> {
    fn values(&self) -> Values {
        Values {
            layout: Layout::Features {
                n_features: self.tiles().n(),
                active: self.tiles().active(),
            },
            tiles: None,
            actions: self.actions().iter().map(|&a| a as usize).collect(),
            q: self.weights().to_vec(),
        }
    }
}

/// `out = sum_t q[tiles[t]]`, tile by tile in order, as the learner sums
/// a tile-coded row.
fn summed_rows(q: &[f32], k: usize, tiles: &[u32]) -> Vec<f32> {
    let first = tiles[0] as usize * k;
    let mut row = q[first..first + k].to_vec();
    for &t in &tiles[1..] {
        for (r, w) in row.iter_mut().zip(&q[t as usize * k..(t as usize + 1) * k]) {
            *r += *w;
        }
    }
    row
}

impl Values {
    fn k(&self) -> usize {
        self.actions.len()
    }

    /// These values and `other`'s (the same layout, other actions) as one,
    /// the columns in ascending action order: re-admission's two tables,
    /// whose union the learner acts on. Each column keeps its values bit for
    /// bit, so a row sums as it summed in its own table.
    pub(crate) fn joined(self, other: Values) -> Values {
        debug_assert_eq!(self.layout, other.layout, "joined values share their layout");
        if other.actions.is_empty() {
            return self;
        }
        let (k1, k2) = (self.k(), other.k());
        let rows = self.q.len() / k1;
        // Each column: (action, table, column there).
        let mut columns: Vec<(usize, bool, usize)> = self
            .actions
            .iter()
            .enumerate()
            .map(|(j, &a)| (a, false, j))
            .chain(other.actions.iter().enumerate().map(|(j, &a)| (a, true, j)))
            .collect();
        columns.sort_unstable();
        let mut q = Vec::with_capacity(rows * (k1 + k2));
        for r in 0..rows {
            q.extend(columns.iter().map(|&(_, second, j)| {
                if second {
                    other.q[r * k2 + j]
                } else {
                    self.q[r * k1 + j]
                }
            }));
        }
        Values {
            actions: columns.iter().map(|c| c.0).collect(),
            q,
            ..self
        }
    }

    /// `Q(obs, ·)` over the actions in use.
    fn row_of(&self, obs: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
        let k = self.k();
        match (&self.layout, &self.tiles) {
            (Layout::Table { n_states }, _) => {
                let s: usize = obs.extract().map_err(|_| {
                    PyValueError::new_err(format!("obs: expected a state in 0..{n_states}, found {obs}"))
                })?;
                if s >= *n_states {
                    return Err(PyValueError::new_err(format!(
                        "obs: expected a state in 0..{n_states}, found {s}"
                    )));
                }
                Ok(self.q[s * k..(s + 1) * k].to_vec())
            }
            (Layout::Tiles { low, .. }, Some(tiles)) => {
                let x: Vec<f64> = obs.extract().map_err(|_| {
                    PyValueError::new_err(format!("obs: expected {} numbers, found {obs}", low.len()))
                })?;
                if x.len() != low.len() || !x.iter().all(|v| v.is_finite()) {
                    return Err(PyValueError::new_err(format!(
                        "obs: expected {} finite numbers, found {x:?}",
                        low.len()
                    )));
                }
                let mut at = [0u32; MAX_TILINGS];
                tiles.indices(&x, &mut at);
                Ok(summed_rows(&self.q, k, &at[..tiles.tilings()]))
            }
            (Layout::Features { n_features, active }, _) => {
                // The learner's own check of a hook's output.
                let features = ActiveFeatures::new(*n_features, *active).expect("checked when made");
                let at = <Vec<u32> as Obs>::extract(obs, &ObservationSpace::Features(features)).map_err(
                    |problem| PyValueError::new_err(format!("features: the observation {problem}")),
                )?;
                Ok(summed_rows(&self.q, k, &at))
            }
            (Layout::Tiles { .. }, None) => unreachable!("a tile layout is compiled when it is made"),
        }
    }
}

/// A finite box with positive units, as a tile layout needs.
fn checked_box(low: &[f64], high: &[f64], units: &[f64]) -> Result<BoxSpace, String> {
    if low.is_empty() || low.len() != high.len() || low.len() != units.len() {
        return Err("a tile layout needs as many low, high and units as dimensions, at least one".into());
    }
    for i in 0..low.len() {
        if !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i]) {
            return Err(format!("dimension {i} has bounds [{}, {}]", low[i], high[i]));
        }
        if !(units[i].is_finite() && units[i] > 0.0) {
            return Err(format!("dimension {i} has unit {}", units[i]));
        }
    }
    Ok(BoxSpace {
        low: low.to_vec(),
        high: high.to_vec(),
    })
}

#[pymethods]
impl Values {
    /// The layout as JSON: `{"kind": "table", "n_states": n}`, `{"kind":
    /// "tiles", "tilings", "tile_width", "low", "high", "units"}` with
    /// `"counts"` (tiles along each dimension of one tiling), or `{"kind":
    /// "features", "n_features", "active"}`.
    fn layout(&self) -> String {
        let mut doc = serde_json::to_value(&self.layout).expect("a layout serialises");
        if let Some(tiles) = &self.tiles {
            doc["counts"] = tiles.counts().into();
        }
        doc.to_string()
    }

    /// The actions in use (indices into the action space), one per column.
    #[getter]
    fn actions(&self) -> Vec<usize> {
        self.actions.clone()
    }

    /// The values as little-endian `float32` bytes, row-major (rows are
    /// states, features, or tiles: tiling-major, then the last dimension
    /// down to the first).
    fn q_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let bytes: Vec<u8> = self.q.iter().flat_map(|v| v.to_le_bytes()).collect();
        PyBytes::new(py, &bytes)
    }

    /// `Q(obs, ·)` over the actions in use: `obs` a state index, the
    /// numbers of a (flattened, clipped) `Box` observation, or the active
    /// feature indices the hook gives for an observation.
    fn row(&self, obs: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
        self.row_of(obs)
    }

    /// The greedy action at `obs` (an index into the action space; ties go
    /// to the lowest).
    fn greedy(&self, obs: &Bound<'_, PyAny>) -> PyResult<usize> {
        Ok(self.actions[argmax(&self.row_of(obs)?).1])
    }

    /// Values from their parts, as `layout()`, `actions` and `q_bytes()`
    /// give them (the values from byte `offset` of `q` on, so that they can
    /// be read from a larger buffer without a copy); every size and number
    /// is checked (a layout's `counts`, when given, must be the counts of
    /// its tiles).
    #[staticmethod]
    #[pyo3(signature = (layout, actions, q, offset=0))]
    fn from_parts(layout: &str, actions: Vec<usize>, q: &[u8], offset: usize) -> PyResult<Values> {
        let bad = |m: String| PyValueError::new_err(m);
        let (layout, tiles, rows) = parsed_layout(layout, actions.len()).map_err(bad)?;
        let q = q.get(offset..).unwrap_or_default();
        let k = actions.len();
        if q.len() != rows * k * 4 {
            return Err(bad(format!(
                "q: expected {rows} x {k} float32 values ({} bytes), found {} bytes",
                rows * k * 4,
                q.len()
            )));
        }
        let q: Vec<f32> = q
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if !q.iter().all(|v| v.is_finite()) {
            return Err(bad("q: values must be finite".into()));
        }
        Ok(Values {
            layout,
            tiles,
            actions,
            q,
        })
    }

    /// How many values a layout (JSON, as `layout()` gives it) holds for
    /// `k` actions, checked as `from_parts` checks it, before any value is
    /// read.
    #[staticmethod]
    fn size_of(layout: &str, k: usize) -> PyResult<usize> {
        let (_, _, rows) = parsed_layout(layout, k).map_err(PyValueError::new_err)?;
        Ok(rows * k)
    }

    /// How many of the values are not finite (NaN or infinite): 0 for
    /// values a learner kept in range.
    fn non_finite(&self) -> usize {
        self.q.iter().filter(|v| !v.is_finite()).count()
    }
}

/// A layout (JSON) for `k` actions, checked: the layout, its compiled
/// tiles, and its number of rows. At most [`MAX_VALUES`] values; a tile
/// layout's `counts`, when given, must be those of its tiles.
fn parsed_layout(layout: &str, k: usize) -> Result<(Layout, Option<StateTiles>, usize), String> {
    let mut doc: serde_json::Value = serde_json::from_str(layout).map_err(|e| format!("layout: {e}"))?;
    let counts = doc.as_object_mut().and_then(|o| o.remove("counts"));
    let layout: Layout = serde_json::from_value(doc).map_err(|e| format!("layout: {e}"))?;
    if k == 0 {
        return Err("actions: a solution has at least one action".into());
    }
    let tiles = match &layout {
        Layout::Table { n_states } => {
            if *n_states == 0 {
                return Err("layout: a table has at least one state, found n_states 0".into());
            }
            None
        }
        Layout::Features { n_features, active } => {
            ActiveFeatures::new(*n_features, *active).map_err(|e| format!("layout: {}", e.keyed()))?;
            None
        }
        Layout::Tiles {
            tilings,
            tile_width,
            low,
            high,
            units,
        } => {
            let tiling = StateTiling {
                tilings: *tilings,
                tile_width: *tile_width,
            };
            tiling.check().map_err(|e| format!("layout: {}", e.keyed()))?;
            let space = checked_box(low, high, units).map_err(|e| format!("layout: {e}"))?;
            // Tiles along dimension i, as `StateTiles` counts them.
            let n = *tilings as f64;
            let per_tiling: f64 = (0..low.len())
                .map(|i| {
                    let quanta = ((high[i] - low[i]) * n / (tile_width * units[i])).ceil();
                    ((quanta + (2 * i + 1) as f64 * (n - 1.0)) / n).floor() + 1.0
                })
                .product();
            if per_tiling * *tilings as f64 * k as f64 > MAX_VALUES as f64 {
                return Err(format!("layout: more than {MAX_VALUES} values"));
            }
            Some(
                StateTiles::try_with_units(&tiling, &space, units)
                    .map_err(|e| format!("layout: {}", e.keyed()))?,
            )
        }
    };
    match (&tiles, counts) {
        (_, None) => {}
        (Some(t), Some(c)) if c == serde_json::Value::from(t.counts()) => {}
        (Some(t), Some(c)) => {
            return Err(format!(
                "layout: counts {c} are not the tiles of this layout, {:?}",
                t.counts()
            ));
        }
        (None, Some(_)) => return Err("layout: only a tile layout has counts".into()),
    }
    let rows = match (&layout, &tiles) {
        (Layout::Table { n_states }, _) => *n_states,
        (Layout::Features { n_features, .. }, _) => *n_features,
        (_, Some(t)) => t.n_tiles(),
        (_, None) => unreachable!("compiled above"),
    };
    if rows as f64 * k as f64 > MAX_VALUES as f64 {
        return Err(format!(
            "layout: {rows} rows of {k} actions are more than {MAX_VALUES} values"
        ));
    }
    Ok((layout, tiles, rows))
}

/// The bytes of the saved solution at `path`, read as the library reads
/// every input file ([`files::read`]): only a regular file (a symbolic link
/// is followed to one), within [`files::SOLUTION`]'s limit, checked before
/// reading. A FIFO, a device, a directory or a file over the limit is a
/// `ValueError` starting with the path (`sol.npz: a FIFO, not a regular
/// file`); a file that cannot be opened is the system's `OSError`
/// (`FileNotFoundError` for a missing one), naming the file.
#[pyfunction]
pub fn read_solution_file(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyBytes>> {
    let bytes = py
        .detach(|| files::read(&path, &files::SOLUTION))
        .map_err(|e| read_error(&path, &e))?;
    Ok(PyBytes::new(py, &bytes))
}

/// A reading error as Python raises it: an error of the system (its errno
/// kept, so that a missing file is `FileNotFoundError`) as `OSError` with
/// the file name, anything else as a `ValueError` starting with the path.
fn read_error(path: &std::path::Path, e: &std::io::Error) -> PyErr {
    match e.raw_os_error() {
        Some(errno) => {
            let text = e.to_string();
            let text = text.split(" (os error").next().unwrap_or(&text).to_string();
            PyOSError::new_err((errno, text, path.display().to_string()))
        }
        None => PyValueError::new_err(format!("{}: {e}", path.display())),
    }
}

/// Writes the saved solution `contents` to `path` with the library's one
/// atomic writer, the one `atx` writes every output with
/// (`action_transfer::experiment::write_atomic`): a temporary file beside
/// the target, then a rename, so a reader sees the old file or the
/// complete new one. A symbolic link is followed (its target is replaced,
/// the link stays); a path that exists and is not a regular file (a
/// device, a FIFO, a directory) is refused with `atx`'s message as a
/// `ValueError`, and left as it is; so are contents over
/// [`files::SOLUTION`]'s limit, which [`read_solution_file`] would refuse.
/// A new file gets `0666` less the umask, a replaced one keeps its mode. A
/// write that fails (a full disk, a directory without write permission) is
/// an `OSError` naming the file, and leaves no temporary file.
#[pyfunction]
pub fn write_solution_file(py: Python<'_>, path: PathBuf, contents: &[u8]) -> PyResult<()> {
    files::within(contents.len() as u64, &files::SOLUTION)
        .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
    action_transfer::experiment::check_output(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.detach(|| action_transfer::experiment::write_atomic(&path, contents))
        .map_err(|e| PyOSError::new_err(e.to_string()))
}

/// Writes a mean learning curve to `path` as `atx learn -o CURVE.csv`
/// writes one (the same header and number formatting, so the same curves
/// give the same bytes), with the writer of [`write_solution_file`]: atomic,
/// a device, FIFO or directory refused with a `ValueError`, a failed write
/// an `OSError` naming the file.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn write_curve_csv(
    py: Python<'_>,
    path: PathBuf,
    episodes: Vec<usize>,
    mean: Vec<f64>,
    std_error: Vec<f64>,
    ci95_lower: Vec<f64>,
    ci95_upper: Vec<f64>,
    raw_mean: Vec<f64>,
) -> PyResult<()> {
    let columns = action_transfer_experiments::io::CurveColumns {
        episodes: &episodes,
        mean: &mean,
        std_error: &std_error,
        ci95_lower: &ci95_lower,
        ci95_upper: &ci95_upper,
        raw_mean: &raw_mean,
    };
    let text = action_transfer_experiments::io::curve_csv_of(&columns)
        .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
    action_transfer::experiment::check_output(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.detach(|| action_transfer::experiment::write_atomic(&path, text.as_bytes()))
        .map_err(|e| PyOSError::new_err(e.to_string()))
}

/// An auxiliary task solved by Q-learning: its regular set, RTP's set when
/// RTP ran in the same run, the learned values, and how the run went.
#[pyclass(module = "action_transfer._core", frozen)]
#[derive(Debug, Clone)]
pub struct Solution {
    /// The learned greedy policy's set.
    #[pyo3(get)]
    pub regular: ActionSet,
    /// RTP's set, if RTP ran.
    #[pyo3(get)]
    pub rtp: Option<ActionSet>,
    /// The learned values (None for an exact solution).
    #[pyo3(get)]
    pub values: Option<Values>,
}
