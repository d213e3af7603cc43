//! docs/limits.md's table of settings gives every limit the code enforces,
//! with its value.

use action_transfer::continuous_actions::MAX_PIECES;
use action_transfer::experiment::{limits, memory};
use action_transfer::mdp::MAX_VALUE_BOUND;
use action_transfer::solve::SolveOptions;
use action_transfer::transfer::Rtp;

/// `1,000,000`.
fn grouped(n: usize) -> String {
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

#[test]
fn every_setting_limit_has_its_row() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/limits.md")).unwrap();
    let rows: &[(&str, String)] = &[
        ("runs per curve", grouped(limits::MAX_RUNS)),
        ("episodes of one learning run", grouped(limits::MAX_EPISODES)),
        ("checkpoints of one run", grouped(limits::MAX_CHECKPOINTS)),
        ("curve points of one curve", grouped(limits::MAX_POINTS)),
        ("steps of one episode", grouped(limits::MAX_STEPS)),
        ("tilings over the action parameter", grouped(limits::MAX_TILINGS)),
        (
            "degree of a polynomial coding over the action parameter",
            grouped(action_transfer::learn::MAX_DEGREE),
        ),
        (
            "tilings over the state",
            grouped(action_transfer::learn::MAX_TILINGS),
        ),
        ("RTP trials", grouped(Rtp::MAX_TRIALS)),
        (
            "evaluation episodes of a greedy policy",
            grouped(limits::MAX_EVALUATION_EPISODES),
        ),
        ("worker threads", grouped(limits::MAX_THREADS)),
        ("cells of a sweep's grid", grouped(limits::MAX_SWEEP_CELLS)),
        (
            "sweeps of one value iteration",
            grouped(SolveOptions::default().max_sweeps),
        ),
        (
            "seconds of exact solving",
            grouped(limits::MAX_SOLVE_SECONDS as usize),
        ),
        ("pieces of a continuous-action coding", grouped(MAX_PIECES)),
        ("a value bound of a task", format!("{MAX_VALUE_BOUND:e}")),
        (
            "tiles of a tile coding over the state",
            grouped(limits::MAX_STATE_TILES),
        ),
        (
            "memory of one job, by default",
            memory::MemoryLimit::default().to_string(),
        ),
        (
            "memory of one job, at most",
            memory::MemoryLimit::new(memory::MAX_MEMORY_LIMIT)
                .unwrap()
                .to_string(),
        ),
    ];
    for (what, value) in rows {
        let row = doc
            .lines()
            .find(|l| l.starts_with(&format!("| {what} |")))
            .unwrap_or_else(|| panic!("docs/limits.md has no row for {what}"));
        assert!(
            row.starts_with(&format!("| {what} | {value} |")),
            "{row}: expected {value}"
        );
    }
}

#[test]
fn every_input_file_limit_has_its_row() {
    use action_transfer::files;
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/limits.md")).unwrap();
    for limit in [
        files::MAP,
        files::TASK,
        files::CONFIG,
        files::ACTION_SET,
        files::SOLUTION,
        files::RECORD,
    ] {
        let row = format!("\n| {} | {} |", limit.what, limit.human());
        assert!(doc.contains(&row), "docs/limits.md lacks the row {row:?}");
    }
}
