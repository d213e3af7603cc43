//! What several benches share.

/// A `size` x `size` map of empty cells with the goal a third of the way in:
/// the open map of the value-iteration targets.
pub fn open_map(size: usize) -> String {
    let mut text = String::new();
    for row in 0..size {
        for col in 0..size {
            text.push(if (row, col) == (size / 3, size / 3) {
                'G'
            } else {
                '.'
            });
        }
        text.push('\n');
    }
    text
}
