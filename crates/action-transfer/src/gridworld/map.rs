//! Map files: one character per cell, row 0 is north.
//!
//! `.` empty, `#` wall, `~` quicksand, `G` goal. Exactly one goal. Trailing
//! blank lines, `\r` line endings and a leading UTF-8 byte-order mark are
//! accepted. At most [`MAX_CELLS`] cells and [`MAX_MAP_BYTES`] bytes,
//! both checked before the cells are stored.

use std::collections::VecDeque;
use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Most cells of a map or grid (rows x columns).
pub(crate) const MAX_CELLS: usize = 1_000_000;
/// Most bytes of map text (16 MiB). A map at the cell limit takes at most
/// about 3 MB (a byte per cell, and `\r\n` after each of up to a million
/// rows).
pub(crate) const MAX_MAP_BYTES: usize = 16 << 20;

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
    /// More than `MAX_CELLS` cells.
    #[error("{at}: the map has more than {MAX_CELLS} cells (the limit)")]
    TooLarge {
        /// The first cell beyond the limit.
        at: Position,
    },
    /// Text longer than `MAX_MAP_BYTES`.
    #[error("the map is {bytes} bytes; the limit is {MAX_MAP_BYTES} bytes (16 MiB)")]
    TooManyBytes {
        /// The text's length.
        bytes: usize,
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
        // Both limits hold before any work: the text's size at once, the
        // number of cells as each is read (a one-row map too).
        if text.len() > MAX_MAP_BYTES {
            return Err(MapError::TooManyBytes { bytes: text.len() });
        }
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut cells = Vec::new();
        let mut goal: Option<Position> = None;
        // Columns of line 1; lines read up to the last non-blank one; the
        // first of the blank lines since (dropped if nothing follows them).
        let mut cols: Option<usize> = None;
        let mut rows = 0;
        let mut blank_since: Option<usize> = None;
        for (row, line) in text.split('\n').enumerate() {
            let line = line.strip_suffix('\r').unwrap_or(line);
            let expected = *cols.get_or_insert_with(|| line.chars().count());
            if line.is_empty() {
                blank_since.get_or_insert(row);
                continue;
            }
            if let Some(blank) = blank_since.take()
                && expected != 0
            {
                return Err(MapError::Ragged {
                    at: Position {
                        line: blank + 1,
                        column: 1,
                    },
                    expected,
                    found: 0,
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
                if cells.len() == MAX_CELLS {
                    return Err(MapError::TooLarge { at });
                }
                cells.push(kind);
                count += 1;
            }
            if count != expected {
                return Err(MapError::Ragged {
                    at: Position {
                        line: row + 1,
                        column: count.min(expected) + 1,
                    },
                    expected,
                    found: count,
                });
            }
            rows = row + 1;
        }
        if rows == 0 {
            return Err(MapError::Empty);
        }
        let cols = cols.unwrap_or(0);
        if goal.is_none() {
            return Err(MapError::NoGoal);
        }
        let map = Self { rows, cols, cells };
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `rows` lines of `cols` cells, the goal first.
    fn open_map(rows: usize, cols: usize) -> String {
        let mut text = String::with_capacity(rows * (cols + 1));
        for r in 0..rows {
            for c in 0..cols {
                text.push(if r == 0 && c == 0 { 'G' } else { '.' });
            }
            text.push('\n');
        }
        text
    }

    #[test]
    fn the_cell_limit_is_exact_in_every_shape() {
        assert_eq!(Map::parse(&open_map(1000, 1000), true).unwrap().rows(), 1000);
        for (rows, cols, at) in [(1001, 1000, (1001, 1)), (1000, 1001, (1000, 2))] {
            let error = Map::parse(&open_map(rows, cols), true).unwrap_err();
            let at = Position {
                line: at.0,
                column: at.1,
            };
            assert_eq!(error, MapError::TooLarge { at }, "{rows} x {cols}");
        }
        // One row: refused at the first cell past the limit.
        let error = Map::parse(&open_map(1, 3_000_000), true).unwrap_err();
        let at = Position {
            line: 1,
            column: MAX_CELLS + 1,
        };
        assert_eq!(error, MapError::TooLarge { at });
    }

    #[test]
    fn text_over_the_byte_limit_is_refused_before_reading_cells() {
        let mut text = "G".to_string();
        text.push_str(&".".repeat(MAX_MAP_BYTES));
        let bytes = text.len();
        assert_eq!(Map::parse(&text, true), Err(MapError::TooManyBytes { bytes }));
        // Blank lines count too, although trailing ones are dropped.
        let mut text = "G\n".to_string();
        text.push_str(&"\n".repeat(MAX_MAP_BYTES));
        assert!(matches!(
            Map::parse(&text, true),
            Err(MapError::TooManyBytes { .. })
        ));
        text.truncate(1000);
        assert_eq!(Map::parse(&text, true).unwrap().rows(), 1);
    }

    #[test]
    fn blank_lines_inside_a_map_are_ragged_rows() {
        let at = |line, column| Position { line, column };
        assert_eq!(
            Map::parse("..G\n\n\n...\n\n", false),
            Err(MapError::Ragged {
                at: at(2, 1),
                expected: 3,
                found: 0
            })
        );
        assert_eq!(
            Map::parse("\n\nG\n", false),
            Err(MapError::Ragged {
                at: at(3, 1),
                expected: 0,
                found: 1
            })
        );
        assert_eq!(Map::parse("\r\n\n", false), Err(MapError::Empty));
    }
}
