//! One memory budget per run: what a run's value tables, RTP's perturbed
//! copies and fixed sets, and its exact solutions will hold, estimated from
//! the tasks' sizes before anything is allocated, against one limit
//! ([`MemoryLimit`], 4 GiB unless raised).
//!
//! The other limits bound one size at a time (a table's state-action
//! pairs, a setting's count); a run holds many things at once. An
//! auxiliary run with RTP keeps the learner's table, the `k` perturbed
//! tables (side by side in lanes of eight for a table over states, so ten
//! copies take sixteen), RTP's `k` fixed sets, a count of the actions tried
//! per cell, and at its end the `k` copies as tables; a re-admitting run
//! keeps a second table over the excluded actions; a tile coding's table
//! has a row per tile, counted with checked arithmetic
//! ([`StateTiles::tile_counts`](crate::learn::StateTiles::tile_counts)); an
//! exact RTP holds one trial's fixed set at a time beside its solve. A
//! [`Footprint`] adds these up for one job (an auxiliary run, an exact
//! solution, a primary run), and [`Footprint::check`] refuses it over the
//! limit with one line: what needs the memory, about how much, for which
//! tables, and the limit with the setting that raises it (`the auxiliary
//! run on big needs about 7.3 GiB for 29 tables of 59,040,000 values and 10
//! fixed sets of 360,000 states; the limit is 4 GiB (memory_limit)`).
//! Besides the tables and sets, the estimate counts what a job allocates in
//! proportion to the task (a run's copy of the model, the exact evaluation
//! of its policies, its relevance points). It is meant to bound what the
//! job allocates from above, within about half as much again (the tests
//! measure both on grid worlds and tile codings).
//!
//! The estimate does not depend on the machine, so the same configuration
//! is accepted or refused everywhere: it counts one job. Jobs that run at
//! once on several worker threads (an experiment's primary runs, `atx
//! learn`'s runs) each hold their own tables; `--threads` bounds how many.
//!
//! Every front door checks its run here before it allocates: `atx
//! transfer` and `atx learn` (`--memory-limit`), `atx figure8` and `atx
//! sweep` (the configuration key `memory_limit`, `--set memory_limit=8GiB`)
//! and the Python package's functions (`memory_limit=`).
//!
//! ```
//! use action_transfer::experiment::memory::{self, MemoryLimit};
//! use action_transfer::gridworld::{GridWorld, Map};
//! use action_transfer::learn::QLearning;
//! use action_transfer::transfer::Solver;
//!
//! let map = Map::parse("....\n...G\n", false).unwrap();
//! let (mdp, _) = GridWorld::default().compile(&map).unwrap();
//! let run = memory::transfer(&mdp, Solver::QLearning, &QLearning::annealed(100), Some(10), "the auxiliary run").unwrap();
//! assert!(run.check(MemoryLimit::default(), "memory_limit").is_ok());
//! let tight: MemoryLimit = "64KiB".parse().unwrap();
//! let e = run.check(tight, "memory_limit").unwrap_err().to_string();
//! assert!(e.starts_with("the auxiliary run needs about"), "{e}");
//! assert!(e.ends_with("; the limit is 64 KiB (memory_limit)"), "{e}");
//! ```

use std::fmt;
use std::str::FromStr;

use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::PaperProtocol;
use super::overrides::in_section;
use crate::continuous_actions::{ContinuousActionLearning, ContinuousActionProtocol};
use crate::continuous_states::ContinuousTask;
use crate::error::{ConfigError, ParamError};
use crate::learn::{ActionCoding, Kernel, QLearning, StateTiles, Task};
use crate::mdp::{ActionSpace, Dynamics, FiniteMdp};
use crate::mountain_car::MountainCarTask;
use crate::transfer::Solver;

/// The default limit of a run's memory: 4 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 4 << 30;

/// The largest limit that may be set: 1 PiB (a larger one is a typo).
pub const MAX_MEMORY_LIMIT: u64 = 1 << 50;

/// Bytes of a value, a weight or a count (`f32`, `u32`).
const WORD: u128 = 4;
/// Bytes per entry of a fixed set (`Option<f64>` and `f32`).
const FIXED_ENTRY: u128 = 20;
/// Bytes per state of an exact solution beside the model: the values, the
/// policy and the backup's row of each state (`f64`, `usize`, `usize`).
const SOLVE_PER_STATE: u128 = 24;
/// Bytes per cell of a learned run beside its tables: its relevance
/// points, the greedy choices over them, a policy.
const PER_CELL: u128 = 64;
/// Bytes per action of a set (an index and a relevance, and room for the
/// counts it is made from).
const PER_ACTION: u128 = 32;

/// The most memory a run may take, in bytes: 4 GiB by default
/// ([`DEFAULT_MEMORY_LIMIT`]), at most [`MAX_MEMORY_LIMIT`]. Spelt as a
/// number of bytes or with a binary unit (`"8GiB"`, `"512 MiB"`,
/// `"1.5GiB"`); shown as `4 GiB` (or `3000000000 bytes` when no unit
/// divides it).
///
/// ```
/// use action_transfer::experiment::memory::MemoryLimit;
/// let limit: MemoryLimit = "8GiB".parse().unwrap();
/// assert_eq!(limit.bytes(), 8 << 30);
/// assert_eq!(limit.to_string(), "8 GiB");
/// assert_eq!("1.5 GiB".parse::<MemoryLimit>().unwrap().to_string(), "1536 MiB");
/// assert_eq!("3000000000".parse::<MemoryLimit>().unwrap().to_string(), "3000000000 bytes");
/// assert!("8GB".parse::<MemoryLimit>().unwrap_err().contains("binary unit"));
/// assert_eq!(MemoryLimit::default().to_string(), "4 GiB");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct MemoryLimit(u64);

impl Default for MemoryLimit {
    fn default() -> Self {
        Self(DEFAULT_MEMORY_LIMIT)
    }
}

/// The binary units a limit is spelt with, largest first.
const UNITS: [(&str, u64); 5] = [
    ("PiB", 1 << 50),
    ("TiB", 1 << 40),
    ("GiB", 1 << 30),
    ("MiB", 1 << 20),
    ("KiB", 1 << 10),
];

impl MemoryLimit {
    /// A limit of `bytes`: 1 to [`MAX_MEMORY_LIMIT`].
    pub fn new(bytes: u64) -> Result<Self, String> {
        if bytes == 0 || bytes > MAX_MEMORY_LIMIT {
            return Err(format!(
                "must be 1 byte to {}, found {bytes}",
                Self(MAX_MEMORY_LIMIT)
            ));
        }
        Ok(Self(bytes))
    }

    /// The limit in bytes.
    pub fn bytes(self) -> u64 {
        self.0
    }

    /// Whether this is the default limit (a configuration stores the key
    /// only when it is not).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl FromStr for MemoryLimit {
    type Err = String;

    /// A number of bytes (bare, or with `B` or `bytes`), or a number (with
    /// an optional fraction) and a binary unit, `KiB`, `MiB`, `GiB`, `TiB`
    /// or `PiB` (any case, a space allowed before it).
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "{text:?}: give a number of bytes or a size with a binary unit (KiB, MiB, GiB, TiB), such as \"8GiB\""
            )
        };
        let t = text.trim();
        let split = t
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(t.len());
        let (number, unit) = (&t[..split], t[split..].trim_start());
        let scale: u64 = if unit.is_empty()
            || ["b", "byte", "bytes"]
                .iter()
                .any(|b| unit.eq_ignore_ascii_case(b))
        {
            1
        } else {
            UNITS
                .iter()
                .find(|(name, _)| unit.eq_ignore_ascii_case(name))
                .map(|&(_, scale)| scale)
                .ok_or_else(bad)?
        };
        let (whole, fraction) = number.split_once('.').unwrap_or((number, ""));
        if whole.is_empty()
            || !whole.bytes().all(|b| b.is_ascii_digit())
            || !fraction.bytes().all(|b| b.is_ascii_digit())
        {
            return Err(bad());
        }
        if number.ends_with('.') {
            return Err(bad());
        }
        let whole: u128 = whole.parse().unwrap_or(u128::MAX);
        let mut bytes = whole.saturating_mul(u128::from(scale));
        if !fraction.is_empty() {
            // The fraction of the unit, rounded down to a byte.
            let digits = &fraction[..fraction.len().min(18)];
            let numerator: u128 = digits.parse().unwrap_or(0);
            bytes = bytes.saturating_add(numerator * u128::from(scale) / 10u128.pow(digits.len() as u32));
        }
        match u64::try_from(bytes) {
            Ok(bytes) if bytes > 0 && bytes <= MAX_MEMORY_LIMIT => Ok(Self(bytes)),
            _ => Err(format!("{text:?}: must be 1 byte to {}", Self(MAX_MEMORY_LIMIT))),
        }
    }
}

impl fmt::Display for MemoryLimit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match UNITS.iter().find(|&&(_, scale)| self.0.is_multiple_of(scale)) {
            Some(&(name, scale)) => write!(f, "{} {name}", self.0 / scale),
            None if self.0 == 1 => f.write_str("1 byte"),
            None => write!(f, "{} bytes", self.0),
        }
    }
}

impl Serialize for MemoryLimit {
    /// As shown (`"8 GiB"`), or a number of bytes when no unit divides it.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if UNITS.iter().any(|&(_, scale)| self.0.is_multiple_of(scale)) {
            s.serialize_str(&self.to_string())
        } else {
            s.serialize_u64(self.0)
        }
    }
}

impl<'de> Deserialize<'de> for MemoryLimit {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(LimitVisitor)
    }
}

struct LimitVisitor;

impl Visitor<'_> for LimitVisitor {
    type Value = MemoryLimit;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number of bytes or a size such as \"8GiB\"")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<MemoryLimit, E> {
        MemoryLimit::new(v).map_err(E::custom)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<MemoryLimit, E> {
        let bytes = u64::try_from(v).map_err(|_| E::invalid_value(de::Unexpected::Signed(v), &self))?;
        self.visit_u64(bytes)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<MemoryLimit, E> {
        v.parse().map_err(E::custom)
    }
}

/// About how much `bytes` is, in the largest binary unit it reaches, to
/// one decimal (`7.5 GiB`; `300 bytes`).
pub fn about(bytes: u128) -> String {
    match UNITS.iter().find(|&&(_, scale)| bytes >= u128::from(scale)) {
        Some(&(name, scale)) => format!("{:.1} {name}", bytes as f64 / scale as f64),
        None => format!("{bytes} bytes"),
    }
}

/// `59,040,000`.
fn grouped(n: u128) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// What one job (an auxiliary run, an exact solution, a primary run) will
/// hold at its peak: its tables and fixed sets, and their bytes with
/// everything else it allocates in proportion to the task.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Footprint {
    what: String,
    bytes: u128,
    /// `(count, noun, size, unit)`: `29 tables of 59,040,000 values`.
    parts: Vec<(u128, &'static str, u128, &'static str)>,
}

impl Footprint {
    /// Nothing yet, for `what` (`the auxiliary run on aux_a`).
    pub fn new(what: impl Into<String>) -> Self {
        Self {
            what: what.into(),
            ..Self::default()
        }
    }

    /// What needs the memory.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// The estimate, in bytes.
    pub fn bytes(&self) -> u128 {
        self.bytes
    }

    /// The tables of the estimate: `(tables, values each)`, by size.
    pub fn tables(&self) -> Vec<(u128, u128)> {
        self.parts
            .iter()
            .filter(|p| p.1 == "table")
            .map(|&(count, _, size, _)| (count, size))
            .collect()
    }

    /// Adds `count` things of `size` `unit` (`tables` of `values`) taking
    /// `bytes` in all.
    fn add(&mut self, count: u128, noun: &'static str, size: u128, unit: &'static str, bytes: u128) {
        self.bytes = self.bytes.saturating_add(bytes);
        if count == 0 {
            return;
        }
        match self
            .parts
            .iter_mut()
            .find(|p| p.1 == noun && p.2 == size && p.3 == unit)
        {
            Some(p) => p.0 += count,
            None => self.parts.push((count, noun, size, unit)),
        }
    }

    /// Adds `bytes` that no table or set accounts for (counts, curves,
    /// solves).
    pub fn add_bytes(&mut self, bytes: u128) {
        self.bytes = self.bytes.saturating_add(bytes);
    }

    /// The larger of two jobs that do not run at once (its own words).
    pub fn max(self, other: Self) -> Self {
        if other.bytes > self.bytes { other } else { self }
    }

    /// `needs about 7.5 GiB for 29 tables of 59,040,000 values and 10
    /// fixed sets of 360,000 states`.
    pub fn needs(&self) -> String {
        let mut out = format!("needs about {}", about(self.bytes));
        let parts: Vec<String> = self
            .parts
            .iter()
            .map(|&(count, noun, size, unit)| {
                format!(
                    "{count} {noun}{} of {} {unit}",
                    if count == 1 { "" } else { "s" },
                    grouped(size)
                )
            })
            .collect();
        if let Some((last, rest)) = parts.split_last() {
            out.push_str(" for ");
            if !rest.is_empty() {
                out.push_str(&rest.join(", "));
                out.push_str(" and ");
            }
            out.push_str(last);
        }
        out
    }

    /// The same job followed by the comparison of its learned solution of
    /// `task` with the exact one ([`AuxiliaryQuality::of`], while the
    /// learned tables are held): exact solutions one at a time and, with
    /// `trials`, a copy of RTP's fixed sets for the exact RTP with the same
    /// `F`.
    ///
    /// [`AuxiliaryQuality::of`]: crate::transfer::quality::AuxiliaryQuality::of
    pub fn with_exact_comparison<T: TaskMemory>(mut self, task: &T, trials: Option<usize>) -> Self {
        let (entries, unit) = task.fixed_entries();
        self.add_bytes(task.evaluation_bytes().max(task.exact_bytes().unwrap_or(0)));
        if let Some(k) = trials {
            let k = k as u128;
            self.add(
                k,
                "fixed set",
                entries,
                unit,
                entries.saturating_mul(FIXED_ENTRY).saturating_mul(k),
            );
            self.add_bytes(entries.saturating_mul(16));
        }
        self
    }

    /// Refuses the job over `limit`, in one line that names `key`, the
    /// setting that raises the limit as the front door spells it
    /// (`memory_limit`, `--memory-limit`).
    pub fn check(&self, limit: MemoryLimit, key: &str) -> Result<(), ConfigError> {
        match self.over(limit) {
            Some(refusal) => Err(ConfigError::new(format!("{refusal} ({key})"))),
            None => Ok(()),
        }
    }

    /// Over `limit`, why the job is refused (`the auxiliary run on aux_a
    /// needs about ...; the limit is 4 GiB`), for a front door that names
    /// the setting its own way; `None` within it.
    pub fn over(&self, limit: MemoryLimit) -> Option<String> {
        (self.bytes > u128::from(limit.bytes()))
            .then(|| format!("{} {}; the limit is {limit}", self.what, self.needs()))
    }
}

/// The rows of a learner's table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rows {
    /// A row per state of a `Discrete` observation space (a
    /// [`QTable`](crate::learn::QTable); RTP's copies side by side).
    States(u128),
    /// A row per tile over all tilings (a
    /// [`TiledQ`](crate::learn::TiledQ); RTP's copies separate), and the
    /// tiles of the first tiling (the cells in which tried actions are
    /// counted).
    Tiles {
        /// Tiles over all tilings.
        tiles: u128,
        /// Tiles of the first tiling.
        first: u128,
    },
}

impl Rows {
    fn count(self) -> u128 {
        match self {
            Rows::States(n) => n,
            Rows::Tiles { tiles, .. } => tiles,
        }
    }

    fn cells(self) -> u128 {
        match self {
            Rows::States(n) => n,
            Rows::Tiles { first, .. } => first,
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Rows::States(_) => "values",
            Rows::Tiles { .. } => "weights",
        }
    }
}

/// What a task's tables take: the sizes the budget is estimated from.
pub trait TaskMemory: Task {
    /// The rows of the learner's table with `params`' codings. Errors name
    /// the learner's keys (`state_tile_width`).
    fn table_rows(&self, params: &QLearning) -> Result<Rows, ParamError>;

    /// The entries of one of RTP's fixed sets over the task's observations,
    /// and what they are (`states`, `regions`).
    fn fixed_entries(&self) -> (u128, &'static str);

    /// Bytes a learning run spends scoring its greedy policies beside its
    /// table (by default none: a Monte Carlo score keeps only its starts).
    fn evaluation_bytes(&self) -> u128 {
        0
    }

    /// Bytes of one exact solution of the task beside its model, if it has
    /// one (value iteration's values, policy and backup).
    fn exact_bytes(&self) -> Option<u128> {
        None
    }

    /// Bytes of the environment a run steps beside the task (by default
    /// none: a world small beside its tables).
    fn environment_bytes(&self) -> u128 {
        0
    }
}

impl TaskMemory for FiniteMdp {
    fn table_rows(&self, _: &QLearning) -> Result<Rows, ParamError> {
        Ok(Rows::States(self.n_states() as u128))
    }

    fn fixed_entries(&self) -> (u128, &'static str) {
        (self.n_states() as u128, "states")
    }

    /// The exact evaluation of a policy: the solve's arrays, the greedy
    /// policy, the last policy and values kept, and the policy's backup
    /// laid out per state.
    fn evaluation_bytes(&self) -> u128 {
        let n = self.n_states() as u128;
        let outcomes = match self.dynamics() {
            Dynamics::Factored(f) => f.n_outcomes() as u128,
            Dynamics::Sparse(_) => 4,
        };
        self.exact_bytes().unwrap_or(0) + n * (96 + 16 * outcomes)
    }

    /// Values, policy and the backup's rows per state; a sparse model's
    /// backup also keeps a scale per state-action pair.
    fn exact_bytes(&self) -> Option<u128> {
        let n = self.n_states() as u128;
        let scales = match self.dynamics() {
            Dynamics::Factored(_) => 0,
            Dynamics::Sparse(_) => n * self.n_actions() as u128 * 8,
        };
        Some(n * SOLVE_PER_STATE + scales)
    }

    /// A run's environment holds a copy of the model and a sampler of its
    /// outcomes (for a sparse model, every stored transition twice).
    fn environment_bytes(&self) -> u128 {
        let (n, m) = (self.n_states() as u128, self.n_actions() as u128);
        match self.dynamics() {
            Dynamics::Factored(f) => {
                let (classes, outcomes) = (f.n_classes() as u128, f.n_outcomes() as u128);
                // The model (classes, successors, t twice, r) and the
                // sampler (classes, successors, cumulative t, r).
                n * (8 + 8 * outcomes) + classes * m * (outcomes * 24 + 12)
            }
            Dynamics::Sparse(sp) => {
                let stored: u128 = (0..self.n_states())
                    .map(|s| {
                        (0..self.n_actions())
                            .map(|a| sp.transition_row(s, a).count() as u128)
                            .sum::<u128>()
                    })
                    .sum();
                // The model (row starts, successors, probabilities,
                // rewards) and the sampler (the same in 32 bits).
                n * m * 24 + stored * 24
            }
        }
    }
}

impl TaskMemory for ContinuousTask {
    fn table_rows(&self, params: &QLearning) -> Result<Rows, ParamError> {
        let bounds = self.world.bounds();
        let (first, tiles) = StateTiles::tile_counts(&params.state_tiling, bounds, &vec![1.0; bounds.dim()])?;
        Ok(Rows::Tiles {
            tiles: tiles as u128,
            first: first as u128,
        })
    }

    fn fixed_entries(&self) -> (u128, &'static str) {
        let per_cell = self.regions.regions_per_cell.max(1) as u128;
        let cells = self.world.rows() as u128 * self.world.cols() as u128;
        (cells * per_cell * per_cell, "regions")
    }
}

impl TaskMemory for MountainCarTask {
    fn table_rows(&self, params: &QLearning) -> Result<Rows, ParamError> {
        let (first, tiles) = StateTiles::tile_counts(&params.state_tiling, self.car.bounds(), &self.units())?;
        Ok(Rows::Tiles {
            tiles: tiles as u128,
            first: first as u128,
        })
    }

    fn fixed_entries(&self) -> (u128, &'static str) {
        let cells = self.region_cells as u128;
        (cells * cells, "regions")
    }
}

impl TaskMemory for ContinuousActionLearning {
    fn table_rows(&self, _: &QLearning) -> Result<Rows, ParamError> {
        Ok(Rows::States(self.task().n_states() as u128))
    }

    fn fixed_entries(&self) -> (u128, &'static str) {
        (self.task().n_states() as u128, "states")
    }

    fn evaluation_bytes(&self) -> u128 {
        self.task().n_states() as u128 * 64
    }
}

/// The bytes of one table of `values` over `rows`, with its cached row
/// maxima (over states) and a generalisation kernel of `kernel` entries.
fn table_bytes(rows: Rows, values: u128, actions: u128, kernel: u128) -> u128 {
    let maxima = match rows {
        Rows::States(n) => n * 8,
        Rows::Tiles { .. } => 0,
    };
    values
        .saturating_mul(WORD)
        .saturating_add(maxima)
        .saturating_add(kernel.saturating_mul(8))
        .saturating_add(actions * WORD * 2)
}

/// The kernel entries of `coding` over the actions `0..actions` of `space`
/// (the whole space if it has no more).
fn kernel_entries(coding: &ActionCoding, space: &ActionSpace, actions: usize) -> u128 {
    let all: Vec<usize> = (0..actions.min(space.len())).collect();
    Kernel::entries_bound(coding, space, &all)
}

/// A learner's table over `actions` actions of `space` (the set in use).
fn add_table(fp: &mut Footprint, rows: Rows, space: &ActionSpace, actions: usize, params: &QLearning) {
    let values = rows.count().saturating_mul(actions as u128);
    let kernel = kernel_entries(&params.coding, space, actions);
    fp.add(
        1,
        "table",
        values,
        rows.unit(),
        table_bytes(rows, values, actions as u128, kernel),
    );
    if params.alpha_by_visits.is_some() && matches!(rows, Rows::States(_)) {
        // A visit count per state-action pair.
        fp.add_bytes(values.saturating_mul(WORD));
    }
}

/// An auxiliary run over every action of `space` with `params` and, with
/// `trials`, RTP's perturbed tables and fixed sets (`fixed` entries each).
fn auxiliary_run(
    what: &str,
    rows: Rows,
    space: &ActionSpace,
    params: &QLearning,
    trials: Option<usize>,
    fixed: (u128, &'static str),
) -> Footprint {
    let mut fp = Footprint::new(what);
    let a = space.len();
    let values = rows.count().saturating_mul(a as u128);
    let kernel = kernel_entries(&params.coding, space, a);
    let one = table_bytes(rows, values, a as u128, kernel);
    add_table(&mut fp, rows, space, a, params);
    // The diagnostics count the actions tried in each cell; the relevance
    // points and the greedy choices over them, and the sets.
    fp.add_bytes(rows.cells().saturating_mul(a as u128).saturating_mul(WORD));
    fp.add_bytes(rows.cells().saturating_mul(PER_CELL) + a as u128 * PER_ACTION);
    let Some(k) = trials else {
        return fp;
    };
    let k = k as u128;
    // Each trial's set.
    fp.add_bytes(k * a as u128 * PER_ACTION);
    match rows {
        Rows::States(n) => {
            // The copies side by side in lanes of eight (padding lanes
            // included), with per-block and per-row maxima and tie counts,
            // the held values laid out the same way, and the table they
            // were made from; at the end of the run the copies become `k`
            // tables, one more being built, while the lanes still exist.
            let lanes = k.div_ceil(8).max(1) * 8;
            let blocks = (a as u128).div_ceil(16);
            let stack = values
                .saturating_mul(lanes)
                .saturating_add(n.saturating_mul(blocks).saturating_mul(lanes) * 2)
                .saturating_add(n.saturating_mul(lanes) * 3)
                .saturating_mul(WORD);
            fp.add(lanes, "table", values, rows.unit(), stack);
            fp.add(k + 2, "table", values, rows.unit(), one.saturating_mul(k + 2));
        }
        Rows::Tiles { .. } => fp.add(k, "table", values, rows.unit(), one.saturating_mul(k)),
    }
    let (entries, unit) = fixed;
    fp.add(
        k,
        "fixed set",
        entries,
        unit,
        entries.saturating_mul(FIXED_ENTRY).saturating_mul(k),
    );
    fp
}

/// An exact solution taking `solve` bytes and, with `trials`, RTP's
/// perturbed solutions one at a time, each holding its fixed set of
/// `states` (drawn, and its held values) beside its solve.
fn exact_run(what: &str, solve: u128, trials: Option<usize>, states: u128, actions: usize) -> Footprint {
    let mut fp = Footprint::new(what);
    fp.add_bytes(solve + actions as u128 * PER_ACTION);
    if let Some(k) = trials {
        fp.add(
            1,
            "fixed set",
            states,
            "states",
            states.saturating_mul(FIXED_ENTRY + 16),
        );
        // Each trial's set, kept until they are averaged.
        fp.add_bytes(k as u128 * actions as u128 * PER_ACTION);
    }
    fp
}

/// An auxiliary task solved by Q-learning ([`learn_auxiliary`]) with
/// `params`, with RTP's `trials` perturbed tables if given.
///
/// [`learn_auxiliary`]: crate::transfer::learn_auxiliary
pub fn learned_auxiliary<T: TaskMemory>(
    task: &T,
    params: &QLearning,
    trials: Option<usize>,
    what: &str,
) -> Result<Footprint, ParamError> {
    let rows = task.table_rows(params)?;
    let mut fp = auxiliary_run(
        what,
        rows,
        task.action_space(),
        params,
        trials,
        task.fixed_entries(),
    );
    fp.add_bytes(task.environment_bytes());
    Ok(fp)
}

/// An auxiliary task's transfer as [`transferred_sets`] computes it: by
/// value iteration (with RTP's `trials` perturbed tasks one at a time), or
/// learned with `params`. A task without a model has no exact solution:
/// its estimate is empty (the transfer itself refuses it).
///
/// [`transferred_sets`]: crate::transfer::transferred_sets
pub fn transfer<T: TaskMemory>(
    task: &T,
    solver: Solver,
    params: &QLearning,
    trials: Option<usize>,
    what: &str,
) -> Result<Footprint, ParamError> {
    match solver {
        Solver::Exact => Ok(task.exact_bytes().map_or_else(
            || Footprint::new(what),
            |solve| {
                exact_run(
                    what,
                    solve,
                    trials,
                    task.fixed_entries().0,
                    task.action_space().len(),
                )
            },
        )),
        Solver::QLearning => learned_auxiliary(task, params, trials, what),
    }
}

/// One learning run of `task` over a set of `set` actions (`None`: any
/// set, so the whole action space) with `params`, re-admitting the
/// excluded actions if `readmit`: the set's table (and the excluded
/// actions' table with its visit counts) and the scoring of its policies.
pub fn learning_run<T: TaskMemory>(
    task: &T,
    set: Option<usize>,
    params: &QLearning,
    readmit: bool,
    what: &str,
) -> Result<Footprint, ParamError> {
    let rows = task.table_rows(params)?;
    let mut fp = Footprint::new(what);
    learning_parts(&mut fp, rows, task.action_space(), set, params, readmit);
    fp.add_bytes(task.evaluation_bytes() + task.environment_bytes());
    Ok(fp)
}

/// The tables of a learning run (see [`learning_run`]).
fn learning_parts(
    fp: &mut Footprint,
    rows: Rows,
    space: &ActionSpace,
    set: Option<usize>,
    params: &QLearning,
    readmit: bool,
) {
    let all = space.len();
    let kept = set.unwrap_or(all).min(all);
    add_table(fp, rows, space, kept, params);
    if readmit {
        // With the set unknown, the excluded actions may be all but one.
        let excluded = set.map_or(all, |s| all - s.min(all));
        add_table(fp, rows, space, excluded, params);
        if matches!(rows, Rows::States(_)) {
            fp.add_bytes(rows.count().saturating_mul(excluded as u128).saturating_mul(WORD));
        }
    }
}

/// The learning curves of `runs` runs of `checkpoints` points, all held
/// until they are averaged.
pub fn curves_bytes(runs: usize, checkpoints: usize) -> u128 {
    runs as u128 * (checkpoints as u128 + 1) * 16
}

/// The largest job of the paper's protocol on these tasks: O (the
/// primary's exact solution, or the long run that learns it), each
/// auxiliary task's transfer, and a primary run over the full set
/// (re-admitting too, if `readmit`). Errors name the configuration's keys
/// (`learner.state_tile_width`).
pub fn paper_protocol<T: TaskMemory>(p: &PaperProtocol<T>, readmit: bool) -> Result<Footprint, ConfigError> {
    let primary = &p.primary;
    let (learner, auxiliary) = ("learner", "auxiliary_solver.learner");
    let own = match primary.exact_bytes() {
        Some(solve) => exact_run(
            &format!("the exact solution of {}", p.primary_name),
            solve,
            None,
            0,
            primary.action_space().len(),
        ),
        None => learned_auxiliary(
            primary,
            &p.own_learner,
            None,
            &format!("the long run on {} that estimates O", p.primary_name),
        )
        .map_err(|e| in_section(auxiliary, e))?,
    };
    let mut largest = own;
    for (task, name) in p.auxiliary.iter().zip(&p.aux_names) {
        let what = match p.solver {
            Solver::Exact => format!("the exact RTP of {name}"),
            Solver::QLearning => format!("the auxiliary run on {name}"),
        };
        let job = transfer(
            task,
            p.solver,
            &p.auxiliary_learner,
            Some(p.rtp.rtp.trials),
            &what,
        )
        .map_err(|e| in_section(auxiliary, e))?;
        largest = largest.max(job);
    }
    let what = format!("a primary run on {}", p.primary_name);
    let run = learning_run(primary, None, &p.learner, false, &what).map_err(|e| in_section(learner, e))?;
    largest = largest.max(run);
    if readmit {
        let what = format!("a re-admitting primary run on {}", p.primary_name);
        let run = learning_run(primary, None, &p.learner, true, &what).map_err(|e| in_section(learner, e))?;
        largest = largest.max(run);
    }
    Ok(largest)
}

/// [`paper_protocol`] for the continuous-action protocol: tables over the
/// primary learner's pieces of `p`.
pub fn continuous_action_protocol(
    p: &ContinuousActionProtocol,
    readmit: bool,
) -> Result<Footprint, ConfigError> {
    let pieces = p
        .pieces()
        .map_err(|e| ConfigError::new(format!("learner: {e}")))?;
    let space = pieces.space();
    let n = |task: &crate::continuous_actions::ContinuousActionTask| task.n_states() as u128;
    let primary = n(&p.primary);
    let mut largest = exact_run(
        "the exact solution of the primary task",
        primary * 64,
        None,
        0,
        space.len(),
    );
    for (task, name) in p.auxiliary.iter().zip(&p.aux_names) {
        let states = n(task);
        let job = match p.solver {
            Solver::Exact => exact_run(
                &format!("the exact RTP of {name}"),
                states * 64,
                Some(p.rtp.rtp.trials),
                states,
                space.len(),
            ),
            Solver::QLearning => auxiliary_run(
                &format!("the auxiliary run on {name}"),
                Rows::States(states),
                space,
                &p.auxiliary_learner,
                Some(p.rtp.rtp.trials),
                (states, "states"),
            ),
        };
        largest = largest.max(job);
    }
    for readmits in [false, true].into_iter().filter(|&r| r <= readmit) {
        let what = if readmits {
            "a re-admitting primary run"
        } else {
            "a primary run"
        };
        let mut run = Footprint::new(what);
        learning_parts(&mut run, Rows::States(primary), space, None, &p.learner, readmits);
        run.add_bytes(primary * 64);
        largest = largest.max(run);
    }
    Ok(largest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_parse_in_bytes_and_binary_units_and_show_back() {
        for (text, bytes) in [
            ("1", 1),
            ("4294967296", 4 << 30),
            ("8GiB", 8 << 30),
            ("8 gib", 8 << 30),
            ("512MiB", 512 << 20),
            ("1.5GiB", 3 << 29),
            ("0.5 KiB", 512),
            ("100 B", 100),
            ("1PiB", 1 << 50),
        ] {
            let limit: MemoryLimit = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(limit.bytes(), bytes, "{text}");
            assert_eq!(limit.to_string().parse::<MemoryLimit>().unwrap(), limit, "{text}");
        }
        for bad in [
            "",
            "0",
            "GiB",
            "8GB",
            "8 G",
            "-1",
            "1e9",
            "1.",
            ".5GiB",
            "2PiB",
            "8 GiB x",
            "99999999999999999999999",
        ] {
            assert!(bad.parse::<MemoryLimit>().is_err(), "{bad:?} was accepted");
        }
    }

    #[test]
    fn sizes_are_shown_in_the_largest_unit_they_reach() {
        assert_eq!(about(300), "300 bytes");
        assert_eq!(about(1536), "1.5 KiB");
        assert_eq!(about(7 << 30), "7.0 GiB");
        assert_eq!(grouped(59_040_000), "59,040,000");
        assert_eq!(grouped(999), "999");
    }
}
