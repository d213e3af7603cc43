//! Map files: one character per cell, row 0 is north.
//!
//! `.` empty, `#` wall, `~` quicksand, `G` goal. Exactly one goal. Trailing
//! blank lines, `\r` line endings and a leading UTF-8 byte-order mark are
//! accepted. At most [`MAX_CELLS`] cells.

use std::collections::VecDeque;
use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Most cells of a map or grid (rows x columns).
pub const MAX_CELLS: usize = 1_000_000;

/// What a map cell holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CellKind {
    /// Free cell, reward `-p^2` per step.
    Empty,
    /// Not a state; moves into it leave the agent where it is.
    Wall,
    /// Absorbing, reward `-0.5` per step.
    Quicksand,
    /// Absorbing, reward `+0.5` per step.
    Goal,
}

impl CellKind {
    /// The map character of this kind.
    pub fn symbol(self) -> char {
        match self {
            CellKind::Empty => '.',
            CellKind::Wall => '#',
            CellKind::Quicksand => '~',
            CellKind::Goal => 'G',
        }
    }

    fn from_symbol(c: char) -> Option<Self> {
        Some(match c {
            '.' => CellKind::Empty,
            '#' => CellKind::Wall,
            '~' => CellKind::Quicksand,
            'G' => CellKind::Goal,
            _ => return None,
        })
    }
}

/// A 1-based position in a map file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    /// 1-based line (row + 1).
    pub line: usize,
    /// 1-based column (col + 1).
    pub column: usize,
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// Why a map file was rejected. Displayed as `LINE:COL: problem`; the CLI
/// prefixes the file name.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MapError {
    /// The file has no rows.
    #[error("the map is empty")]
    Empty,
    /// A character other than `.`, `#`, `~`, `G`.
    #[error("{at}: unknown character {found:?} (expected '.', '#', '~' or 'G')")]
    UnknownCharacter {
        /// Where.
        at: Position,
        /// The character found.
        found: char,
    },
    /// A row of a different length from the first.
    #[error("{at}: ragged rows: this line has {found} cells, line 1 has {expected}")]
    Ragged {
        /// Where the row first departs from the first row's length.
        at: Position,
        /// Length of the first row.
        expected: usize,
        /// Length of this row.
        found: usize,
    },
    /// No `G` anywhere.
    #[error("the map has no goal ('G')")]
    NoGoal,
    /// More than one `G`.
    #[error("{second}: a second goal (the first is at {first}); a map has exactly one goal")]
    SeveralGoals {
        /// The first goal.
        first: Position,
        /// The next one.
        second: Position,
    },
    /// More than [`MAX_CELLS`] cells.
    #[error("{at}: the map has more than {MAX_CELLS} cells (the limit)")]
    TooLarge {
        /// Where the limit was passed.
        at: Position,
    },
    /// Empty cells from which the goal cannot be reached.
    #[error(
        "{}: {} empty cell(s) cannot reach the goal: {} (use --allow-unreachable to accept)",
        cells[0],
        cells.len(),
        list_positions(cells)
    )]
    Unreachable {
        /// The cells, in reading order.
        cells: Vec<Position>,
    },
}

fn list_positions(cells: &[Position]) -> String {
    const SHOWN: usize = 12;
    let mut text: Vec<String> = cells
        .iter()
        .take(SHOWN)
        .map(|p| format!("line {} col {}", p.line, p.column))
        .collect();
    if cells.len() > SHOWN {
        text.push(format!("and {} more", cells.len() - SHOWN));
    }
    text.join(", ")
}

/// A parsed, validated grid-world map.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Map {
    rows: usize,
    cols: usize,
    cells: Vec<CellKind>,
}

impl Map {
    /// Parses map text, rejecting maps with empty cells that cannot reach the
    /// goal unless `allow_unreachable`.
    ///
    /// ```
    /// use action_transfer::gridworld::Map;
    /// let map = Map::parse("..G\n.#.\n", false).unwrap();
    /// assert_eq!((map.rows(), map.cols()), (2, 3));
    /// assert!(Map::parse("..G\n.#\n", false).is_err());
    /// ```
    pub fn parse(text: &str, allow_unreachable: bool) -> Result<Self, MapError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines: Vec<&str> = text
            .split('\n')
            .map(|l| l.strip_suffix('\r').unwrap_or(l))
            .collect();
        while lines.last().is_some_and(|l| l.is_empty()) {
            lines.pop();
        }
        if lines.is_empty() {
            return Err(MapError::Empty);
        }
        let cols = lines[0].chars().count();
        let mut cells = Vec::with_capacity(lines.len().saturating_mul(cols).min(MAX_CELLS));
        let mut goal: Option<Position> = None;
        for (row, line) in lines.iter().enumerate() {
            if cells.len() > MAX_CELLS {
                return Err(MapError::TooLarge {
                    at: Position {
                        line: row + 1,
                        column: 1,
                    },
                });
            }
            let mut count = 0;
            for (col, ch) in line.chars().enumerate() {
                let at = Position {
                    line: row + 1,
                    column: col + 1,
                };
                let kind = CellKind::from_symbol(ch).ok_or(MapError::UnknownCharacter { at, found: ch })?;
                if kind == CellKind::Goal {
                    if let Some(first) = goal {
                        return Err(MapError::SeveralGoals { first, second: at });
                    }
                    goal = Some(at);
                }
                cells.push(kind);
                count += 1;
            }
            if count != cols {
                return Err(MapError::Ragged {
                    at: Position {
                        line: row + 1,
                        column: count.min(cols) + 1,
                    },
                    expected: cols,
                    found: count,
                });
            }
        }
        if goal.is_none() {
            return Err(MapError::NoGoal);
        }
        let map = Self {
            rows: lines.len(),
            cols,
            cells,
        };
        if !allow_unreachable {
            let stranded = map.unreachable_cells();
            if !stranded.is_empty() {
                return Err(MapError::Unreachable { cells: stranded });
            }
        }
        Ok(map)
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The kind of cell `(row, col)`.
    pub fn cell(&self, row: usize, col: usize) -> CellKind {
        self.cells[row * self.cols + col]
    }

    /// The neighbour of `(row, col)` in direction `(dr, dc)`, if on the grid.
    pub fn neighbour(&self, row: usize, col: usize, (dr, dc): (isize, isize)) -> Option<(usize, usize)> {
        let r = row.checked_add_signed(dr)?;
        let c = col.checked_add_signed(dc)?;
        (r < self.rows && c < self.cols).then_some((r, c))
    }

    /// Empty cells with no path of empty cells to the goal. Any move between
    /// free neighbours has positive probability under some action, and
    /// quicksand is absorbing, so this is exact reachability.
    fn unreachable_cells(&self) -> Vec<Position> {
        let mut reached = vec![false; self.cells.len()];
        let mut queue = VecDeque::new();
        if let Some(g) = self.cells.iter().position(|&k| k == CellKind::Goal) {
            reached[g] = true;
            queue.push_back(g);
        }
        while let Some(i) = queue.pop_front() {
            for dir in super::DIRECTION_STEPS {
                if let Some((r, c)) = self.neighbour(i / self.cols, i % self.cols, dir) {
                    let j = r * self.cols + c;
                    if !reached[j] && self.cells[j] == CellKind::Empty {
                        reached[j] = true;
                        queue.push_back(j);
                    }
                }
            }
        }
        (0..self.cells.len())
            .filter(|&i| self.cells[i] == CellKind::Empty && !reached[i])
            .map(|i| Position {
                line: i / self.cols + 1,
                column: i % self.cols + 1,
            })
            .collect()
    }
}

impl fmt::Display for Map {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for row in self.cells.chunks(self.cols) {
            let line: String = row.iter().map(|k| k.symbol()).collect();
            writeln!(f, "{line}")?;
        }
        Ok(())
    }
}
