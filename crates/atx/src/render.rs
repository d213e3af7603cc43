//! Text for the terminal: the policy (an arrow and `p` per cell) and action
//! sets by direction.

use std::fmt::Write as _;

use action_transfer::action_set::ActionSet;
use action_transfer::gridworld::{CellKind, GridLayout};
use action_transfer::mdp::FiniteMdp;

/// One line per map row; each cell is five characters wide.
pub(crate) fn policy_text(layout: &GridLayout, actions: &[Option<(usize, f64)>]) -> String {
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

/// The set grouped by direction: `N  0.50 (12.1%)  0.55 (3.2%)`.
pub(crate) fn action_set_text(mdp: &FiniteMdp, set: &ActionSet, title: &str) -> String {
    let space = mdp.actions();
    let mut out = String::new();
    let _ = writeln!(out, "{title}: {} of {} actions", set.len(), mdp.n_actions());
    for (g, group) in space.groups().iter().enumerate() {
        let members: Vec<String> = set
            .actions()
            .iter()
            .zip(set.relevance())
            .filter(|&(&a, _)| space.get(a).group == g)
            .map(|(&a, &r)| match space.get(a).param {
                Some(p) => format!("{p:.2} ({:.1}%)", 100.0 * r),
                None => format!("{} ({:.1}%)", space.get(a).label, 100.0 * r),
            })
            .collect();
        if !members.is_empty() {
            let _ = writeln!(out, "  {group:<3} {}", members.join("  "));
        }
    }
    out
}

/// Size, directions and p range of a set, then the set by direction.
pub(crate) fn summary(mdp: &FiniteMdp, set: &ActionSet) -> String {
    let space = mdp.actions();
    let params: Vec<f64> = set.actions().iter().filter_map(|&a| space.get(a).param).collect();
    let mut groups: Vec<&str> = set.actions().iter().map(|&a| space.group_name(a)).collect();
    groups.dedup();
    let range = match (
        params.iter().copied().reduce(f64::min),
        params.iter().copied().reduce(f64::max),
    ) {
        (Some(lo), Some(hi)) => format!(", p from {lo:.2} to {hi:.2}"),
        _ => String::new(),
    };
    format!(
        "{} actions, directions {}{range}\n{}",
        set.len(),
        groups.join(" "),
        action_set_text(mdp, set, "action set")
    )
}
