//! A task to work on: an MDP and, for grid worlds, where its states sit.

use thiserror::Error;

use crate::error::MdpError;
use crate::gridworld::{GridLayout, GridWorld, Map, MapError};
use crate::mdp::FiniteMdp;
pub mod json;

use json::{GridDoc, MdpDocument, StateDoc};

/// An MDP with an optional grid layout (for drawing and cell output).
#[derive(Debug, Clone)]
pub struct Problem {
    /// The MDP.
    pub mdp: FiniteMdp,
    /// Where each state sits, for grid worlds.
    pub layout: Option<GridLayout>,
}

/// Why a problem file could not be read.
#[derive(Debug, Error)]
pub enum ProblemError {
    /// A malformed map.
    #[error(transparent)]
    Map(#[from] MapError),
    /// Malformed JSON (with serde's line and column).
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// A well-formed document describing an invalid MDP.
    #[error(transparent)]
    Mdp(#[from] MdpError),
    /// Cells that do not form a grid.
    #[error("{0}")]
    Layout(String),
}

impl Problem {
    /// A grid world from map text.
    pub fn from_map(text: &str, allow_unreachable: bool, world: &GridWorld) -> Result<Self, ProblemError> {
        let map = Map::parse(text, allow_unreachable)?;
        let (mdp, layout) = world.compile(&map)?;
        Ok(Self {
            mdp,
            layout: Some(layout),
        })
    }

    /// An MDP from the JSON format of [`json`].
    pub fn from_json(text: &str) -> Result<Self, ProblemError> {
        let doc: MdpDocument = serde_json::from_str(text)?;
        let mdp = doc.to_mdp()?;
        let layout = match doc.grid {
            Some(GridDoc { rows, cols }) => {
                let cells = doc
                    .states
                    .iter()
                    .enumerate()
                    .map(|(s, st)| match (st.row, st.col, st.kind) {
                        (Some(r), Some(c), Some(k)) => Ok((r, c, k)),
                        _ => Err(ProblemError::Layout(format!(
                            "with \"grid\", every state needs row, col and kind; state {s} lacks one"
                        ))),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                if cells.len() != mdp.n_states() {
                    return Err(ProblemError::Layout(format!(
                        "\"grid\" needs one entry in \"states\" per state ({} for {})",
                        cells.len(),
                        mdp.n_states()
                    )));
                }
                Some(GridLayout::from_cells(rows, cols, &cells).map_err(ProblemError::Layout)?)
            }
            None => None,
        };
        Ok(Self { mdp, layout })
    }

    /// Reads either format: JSON if the text starts with `{` or `[` (after
    /// white space and an optional UTF-8 byte-order mark), a map otherwise.
    pub fn parse(text: &str, allow_unreachable: bool, world: &GridWorld) -> Result<Self, ProblemError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        if text.trim_start().starts_with(['{', '[']) {
            Self::from_json(text)
        } else {
            Self::from_map(text, allow_unreachable, world)
        }
    }

    /// The JSON document (`atx export`), with cells when there is a layout.
    pub fn to_document(&self) -> MdpDocument {
        let mut doc = MdpDocument::from_mdp(&self.mdp);
        if let Some(layout) = &self.layout {
            doc.grid = Some(GridDoc {
                rows: layout.rows(),
                cols: layout.cols(),
            });
            doc.states = (0..layout.n_states())
                .map(|s| {
                    let (r, c) = layout.cell_of(s);
                    StateDoc {
                        label: Some(format!("r{r}c{c}")),
                        row: Some(r),
                        col: Some(c),
                        kind: Some(layout.kind_of(s)),
                    }
                })
                .collect();
        }
        doc
    }
}
