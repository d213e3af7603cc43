//! Pictures: policy heat maps (`atx solve --svg/--png`) and learning-curve
//! panels (`atx figure8`), drawn with plotters and a bundled font so PNG
//! text needs no system font libraries.

use std::path::Path;

use action_transfer::gridworld::GridLayout;
use anyhow::{Result, bail};

/// Picture formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

/// What a policy heat map shows.
pub struct PolicyMap<'a> {
    /// The grid.
    pub layout: &'a GridLayout,
    /// `V(s)` per state.
    pub values: &'a [f64],
    /// Per state: the action's direction index (0 N, 1 S, 2 E, 3 W) and `p`,
    /// or `None` for goal and quicksand cells.
    pub actions: &'a [Option<(usize, f64)>],
    /// Title above the map.
    pub title: &'a str,
}

/// Draws the value heat map with an arrow and `p` per cell.
pub fn write_policy_map(_map: &PolicyMap<'_>, _path: &Path, _format: ImageFormat) -> Result<()> {
    bail!("drawing is not built yet")
}
