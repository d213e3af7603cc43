//! The grid worlds (discrete and continuous-state) as one Python object:
//! what the Gymnasium environments step, and the built-in task that
//! `transfer` and `learn` run in Rust without any Python callback.

use std::sync::Arc;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use action_transfer::continuous_states::{
    ContinuousGridWorld, ContinuousOptions, ContinuousTask, Discretization,
};
use action_transfer::env::{Environment, FiniteEnv};
use action_transfer::gridworld::{CellKind, GridLayout, GridWorld, Map};
use action_transfer::mdp::{ActionSpace as RustSpace, FiniteMdp};
use action_transfer::problem::Problem;
use action_transfer::rng::{Stream, stream};

use crate::sets::ActionSpace;

/// The shipped maps, compiled in.
pub const SHIPPED: [(&str, &str); 5] = [
    ("primary", include_str!("../../maps/primary.txt")),
    ("aux_a", include_str!("../../maps/aux_a.txt")),
    ("aux_b", include_str!("../../maps/aux_b.txt")),
    ("aux_c", include_str!("../../maps/aux_c.txt")),
    ("aux_d", include_str!("../../maps/aux_d.txt")),
];

/// The text of the shipped map `name` (`primary`, `aux_a` ... `aux_d`), or
/// None.
#[pyfunction]
pub fn shipped_map(name: &str) -> Option<&'static str> {
    SHIPPED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The text of the task file `path` (a map or a JSON MDP), read as `atx`
/// reads one: only a regular file, within the library's size limit for
/// tasks, UTF-8. Otherwise `ValueError` saying why (`map: cannot read PATH:
/// a FIFO, not a regular file`).
#[pyfunction]
pub fn read_task_file(path: std::path::PathBuf) -> PyResult<String> {
    action_transfer::files::read_text(&path, &action_transfer::files::TASK)
        .map_err(|e| PyValueError::new_err(format!("map: cannot read {}: {e}", path.display())))
}

/// What a world is.
#[derive(Debug, Clone)]
pub(crate) enum Kind {
    /// The paper's grid world: a finite MDP, states as observations.
    Discrete {
        mdp: Arc<FiniteMdp>,
        layout: Option<GridLayout>,
        env: FiniteEnv,
    },
    /// The continuous-state grid world: a point `(x, y)`.
    Continuous {
        task: Box<ContinuousTask>,
        env: ContinuousGridWorld,
        map: Map,
    },
}

/// A grid world (see the module docs). `text` is map text (or, for the
/// discrete world, a JSON MDP); `name` names its random streams as
/// `atx transfer` names a map file's (its stem).
#[pyclass(module = "action_transfer._core")]
#[derive(Debug, Clone)]
pub struct World {
    pub(crate) kind: Kind,
    pub(crate) name: String,
    pub(crate) space: Arc<RustSpace>,
    rng: Stream,
    terminated: bool,
}

impl World {
    /// The action space.
    pub(crate) fn action_space_arc(&self) -> &Arc<RustSpace> {
        &self.space
    }
}

fn cell_colour(kind: CellKind) -> [u8; 3] {
    match kind {
        CellKind::Empty => [245, 245, 240],
        CellKind::Wall => [60, 60, 60],
        CellKind::Quicksand => [176, 122, 60],
        CellKind::Goal => [70, 170, 80],
    }
}

#[pymethods]
impl World {
    /// A world from map text (`continuous=False` also takes a JSON MDP).
    /// `noise` is the continuous world's move-length noise.
    #[new]
    #[pyo3(signature = (text, name, continuous=false, noise=0.05))]
    fn py_new(text: &str, name: String, continuous: bool, noise: f64) -> PyResult<Self> {
        let world = GridWorld::default();
        let kind = if continuous {
            let map = Map::parse(text, false).map_err(|e| PyValueError::new_err(format!("map: {e}")))?;
            let env = ContinuousGridWorld::new(&map, ContinuousOptions { world, noise })
                .map_err(|e| PyValueError::new_err(format!("noise: {e}")))?;
            let task =
                ContinuousTask::new(env.clone(), Discretization::default()).map_err(crate::param_error)?;
            Kind::Continuous {
                task: Box::new(task),
                env,
                map,
            }
        } else {
            let problem = Problem::parse(text, false, &world).map_err(|e| {
                let e = e.to_string();
                let sep = if e.starts_with(|c: char| c.is_ascii_digit()) {
                    ":"
                } else {
                    ": "
                };
                PyValueError::new_err(format!("map{sep}{e}"))
            })?;
            let mdp = Arc::new(problem.mdp);
            Kind::Discrete {
                env: FiniteEnv::shared(Arc::clone(&mdp)),
                mdp,
                layout: problem.layout,
            }
        };
        let space = Arc::new(match &kind {
            Kind::Discrete { mdp, .. } => mdp.actions().clone(),
            Kind::Continuous { env, .. } => env.action_space().clone(),
        });
        Ok(Self {
            kind,
            name,
            space,
            rng: stream(0, "gymnasium", 0),
            terminated: false,
        })
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    /// Whether the state is continuous.
    #[getter]
    fn continuous(&self) -> bool {
        matches!(self.kind, Kind::Continuous { .. })
    }

    /// The name that labels the world's random streams.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// Number of states (discrete world), else None.
    #[getter]
    fn n_states(&self) -> Option<usize> {
        match &self.kind {
            Kind::Discrete { mdp, .. } => Some(mdp.n_states()),
            Kind::Continuous { .. } => None,
        }
    }

    /// `(rows, cols)` of the map, if the world has one.
    #[getter]
    fn shape(&self) -> Option<(usize, usize)> {
        match &self.kind {
            Kind::Discrete { layout, .. } => layout.as_ref().map(|l| (l.rows(), l.cols())),
            Kind::Continuous { map, .. } => Some((map.rows(), map.cols())),
        }
    }

    /// The discount factor.
    #[getter]
    fn gamma(&self) -> f64 {
        match &self.kind {
            Kind::Discrete { mdp, .. } => mdp.gamma(),
            Kind::Continuous { env, .. } => env.discount(),
        }
    }

    /// The action space.
    #[getter]
    fn action_space(&self) -> ActionSpace {
        ActionSpace {
            space: Arc::clone(&self.space),
        }
    }

    /// The average optimal state value (discrete world only), by value
    /// iteration: the ceiling of every learning curve.
    fn optimum(&self) -> Option<f64> {
        use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
        match &self.kind {
            Kind::Discrete { mdp, .. } => Some(
                OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default())
                    .solution
                    .average_value(),
            ),
            Kind::Continuous { .. } => None,
        }
    }

    /// `Q*` of the discrete world as little-endian `float64` bytes, one row
    /// of `n_actions` values per state (`Q*(s, a) = r + gamma E[V*(s')]`
    /// from value iteration's `V*`), or None for the continuous world.
    fn optimal_q<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyBytes>> {
        use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
        let Kind::Discrete { mdp, .. } = &self.kind else {
            return None;
        };
        let optimal = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default());
        let mut row = vec![0.0; mdp.n_actions()];
        let mut bytes = Vec::with_capacity(mdp.n_states() * mdp.n_actions() * 8);
        for s in 0..mdp.n_states() {
            mdp.q_row(s, optimal.values(), &mut row);
            bytes.extend(row.iter().flat_map(|v| v.to_le_bytes()));
        }
        Some(PyBytes::new(py, &bytes))
    }

    /// The discrete world's decision states (where not every action has the
    /// same value: the states an exact solver's sets are counted over), or
    /// None for the continuous world.
    fn decision_states(&self) -> Option<Vec<usize>> {
        match &self.kind {
            Kind::Discrete { mdp, .. } => Some(mdp.decision_states()),
            Kind::Continuous { .. } => None,
        }
    }

    /// Seeds the world's random stream.
    fn seed(&mut self, seed: u64) {
        self.rng = stream(seed, "gymnasium", 0);
    }

    /// Starts an episode: a uniform random state (discrete) or a uniform
    /// point of empty space (continuous); with `start`, from there.
    #[pyo3(signature = (start=None))]
    fn reset(&mut self, py: Python<'_>, start: Option<Bound<'_, PyAny>>) -> PyResult<Py<PyAny>> {
        self.terminated = false;
        match &mut self.kind {
            Kind::Discrete { env, .. } => {
                let s =
                    match start {
                        Some(s) => env
                            .reset_to(&s.extract::<usize>().map_err(|_| {
                                PyValueError::new_err("options['state']: expected a state index")
                            })?)
                            .map_err(|e| PyValueError::new_err(format!("options['state']: {e}")))?,
                        None => env.reset(&mut self.rng).0,
                    };
                Ok(s.into_pyobject(py)?.into_any().unbind())
            }
            Kind::Continuous { env, .. } => {
                let x = match start {
                    Some(s) => {
                        let p: (f64, f64) = s
                            .extract()
                            .map_err(|_| PyValueError::new_err("options['position']: expected (x, y)"))?;
                        env.reset_to(&[p.0, p.1])
                            .map_err(|e| PyValueError::new_err(format!("options['position']: {e}")))?
                    }
                    None => env.reset(&mut self.rng).0,
                };
                Ok((x[0], x[1]).into_pyobject(py)?.into_any().unbind())
            }
        }
    }

    /// Takes action `action`: `(observation, reward, terminated)`.
    fn step(&mut self, py: Python<'_>, action: usize) -> PyResult<(Py<PyAny>, f64, bool)> {
        if action >= self.space.len() {
            return Err(PyValueError::new_err(format!(
                "action: {action} is not in Discrete({})",
                self.space.len()
            )));
        }
        match &mut self.kind {
            Kind::Discrete { env, .. } => {
                let s = env.step(action, &mut self.rng);
                Ok((
                    s.observation.into_pyobject(py)?.into_any().unbind(),
                    s.reward,
                    false,
                ))
            }
            Kind::Continuous { env, .. } => {
                if self.terminated {
                    return Err(PyValueError::new_err(
                        "action: the episode has terminated; call reset() first",
                    ));
                }
                let s = env.step(action, &mut self.rng);
                self.terminated = s.terminated;
                let x = s.observation;
                Ok((
                    (x[0], x[1]).into_pyobject(py)?.into_any().unbind(),
                    s.reward,
                    s.terminated,
                ))
            }
        }
    }

    /// The map with the agent as `A`, one line per row.
    fn render_ansi(&self) -> String {
        let (cells, rows, cols, agent) = self.cells();
        let mut out = String::with_capacity(rows * (cols + 1));
        for r in 0..rows {
            for c in 0..cols {
                let here = agent.is_some_and(|(ar, ac)| ar.floor() as usize == r && ac.floor() as usize == c);
                out.push(if here { 'A' } else { cells[r * cols + c].symbol() });
            }
            out.push('\n');
        }
        out
    }

    /// An RGB image `(bytes, height, width)`: `px` pixels per cell, the agent
    /// as a blue disc (at its exact position in the continuous world).
    fn render_rgb<'py>(&self, py: Python<'py>, px: usize) -> PyResult<(Bound<'py, PyBytes>, usize, usize)> {
        if !(2..=64).contains(&px) {
            return Err(PyValueError::new_err("px: must be 2 to 64"));
        }
        let (cells, rows, cols, agent) = self.cells();
        let (h, w) = (rows * px, cols * px);
        let mut img = vec![0u8; h * w * 3];
        for y in 0..h {
            for x in 0..w {
                let (r, c) = (y / px, x / px);
                let mut colour = cell_colour(cells[r * cols + c]);
                if x % px == 0 || y % px == 0 {
                    colour = colour.map(|v| (f64::from(v) * 0.85) as u8);
                }
                if let Some((ar, ac)) = agent {
                    let (dy, dx) = (
                        (y as f64 + 0.5) / px as f64 - ar,
                        (x as f64 + 0.5) / px as f64 - ac,
                    );
                    if dx * dx + dy * dy <= 0.3 * 0.3 {
                        colour = [40, 90, 220];
                    }
                }
                img[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&colour);
            }
        }
        Ok((PyBytes::new(py, &img), h, w))
    }
}

impl World {
    /// Cell kinds row-major, rows, cols, and the agent's `(row, col)`
    /// position in cell units (cell centre in the discrete world).
    fn cells(&self) -> (Vec<CellKind>, usize, usize, Option<(f64, f64)>) {
        match &self.kind {
            Kind::Discrete { layout, env, .. } => match layout {
                Some(l) => {
                    let cells = (0..l.rows())
                        .flat_map(|r| (0..l.cols()).map(move |c| (r, c)))
                        .map(|(r, c)| l.kind(r, c))
                        .collect();
                    let (r, c) = l.cell_of(env.state());
                    (cells, l.rows(), l.cols(), Some((r as f64 + 0.5, c as f64 + 0.5)))
                }
                // A JSON MDP without a grid: one row of states.
                None => {
                    let n = env.mdp().n_states();
                    let s = env.state();
                    (vec![CellKind::Empty; n], 1, n, Some((0.5, s as f64 + 0.5)))
                }
            },
            Kind::Continuous { map, env, .. } => {
                let cells = (0..map.rows())
                    .flat_map(|r| (0..map.cols()).map(move |c| (r, c)))
                    .map(|(r, c)| map.cell(r, c))
                    .collect();
                let [x, y] = env.position();
                (cells, map.rows(), map.cols(), Some((y, x)))
            }
        }
    }
}
