//! What several test binaries share.

use proptest::prelude::*;

/// A random `rows x cols` map of `.`, `#` and `~` with one `G`; any empty
/// cell may be walled off from the goal.
pub fn random_map(max_side: usize) -> impl Strategy<Value = String> {
    (3usize..=max_side, 3usize..=max_side)
        .prop_flat_map(|(rows, cols)| {
            let cell = prop_oneof![6 => Just('.'), 2 => Just('#'), 1 => Just('~')];
            (
                Just(rows),
                Just(cols),
                proptest::collection::vec(cell, rows * cols),
                0..rows * cols,
            )
        })
        .prop_map(|(rows, cols, mut cells, goal)| {
            cells[goal] = 'G';
            let mut text = String::new();
            for r in 0..rows {
                text.extend(&cells[r * cols..(r + 1) * cols]);
                text.push('\n');
            }
            text
        })
}
