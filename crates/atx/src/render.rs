//! The policy drawn in the terminal: an arrow and `p` per cell.

use action_transfer::gridworld::{CellKind, GridLayout};

/// One line per map row; each cell is five characters wide.
pub fn policy_text(layout: &GridLayout, actions: &[Option<(usize, f64)>]) -> String {
    const ARROWS: [char; 4] = ['↑', '↓', '→', '←'];
    let mut out = String::new();
    for row in 0..layout.rows() {
        let mut line = String::new();
        for col in 0..layout.cols() {
            let cell = match (layout.kind(row, col), layout.state_at(row, col)) {
                (CellKind::Wall, _) => "#####".to_string(),
                (CellKind::Goal, _) => "  G  ".to_string(),
                (CellKind::Quicksand, _) => "  ~  ".to_string(),
                (CellKind::Empty, Some(s)) => match actions[s] {
                    Some((d, p)) => format!("{}{:.2} ", ARROWS[d], p).replace("0.", "."),
                    None => "  ?  ".to_string(),
                },
                (CellKind::Empty, None) => unreachable!("empty cells are states"),
            };
            line.push_str(&cell);
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}
