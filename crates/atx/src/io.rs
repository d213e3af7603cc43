//! Reading problems, writing results atomically, and error text.

use std::fs;
use std::io::Write;
use std::path::Path;

use action_transfer::gridworld::GridWorld;
use action_transfer::problem::Problem;
use anyhow::{Context, Result, anyhow};

/// Options shared by every command that reads a task.
#[derive(Debug, Clone, clap::Args)]
pub struct TaskOptions {
    /// Accept maps with empty cells that cannot reach the goal.
    #[arg(long)]
    pub allow_unreachable: bool,
    /// Discount factor for map files (JSON MDPs carry their own).
    #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
    pub gamma: f64,
}

/// Reads a map file or a JSON MDP file; errors name the file.
pub fn load_problem(path: &Path, options: &TaskOptions) -> Result<Problem> {
    let text = fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let world = GridWorld::with_gamma(options.gamma);
    Problem::parse(&text, options.allow_unreachable, &world).map_err(|e| {
        // Map errors begin with "LINE:COL:", which reads as "FILE:LINE:COL:".
        let text = e.to_string();
        let sep = if text.starts_with(|c: char| c.is_ascii_digit()) {
            ":"
        } else {
            ": "
        };
        anyhow!("{}{sep}{text}", path.display())
    })
}

/// Writes `contents` to `path` atomically: a temporary file in the same
/// folder, then a rename, so neither a reader nor an interrupted or killed
/// process ever leaves a half-written file at `path`. (No fsync: results are
/// safe against interruption, not power loss; a run file damaged by one is
/// recomputed on resume.)
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut tmp =
        tempfile::NamedTempFile::new_in(dir).with_context(|| format!("cannot write in {}", dir.display()))?;
    tmp.write_all(contents)
        .with_context(|| format!("cannot write {}", path.display()))?;
    tmp.persist(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Pretty JSON with a trailing newline.
pub fn json_text(value: &impl serde::Serialize) -> Result<String> {
    Ok(serde_json::to_string_pretty(value)? + "\n")
}

/// An error and its causes on one line.
pub fn one_line(err: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !parts.iter().any(|p| p.contains(&text)) {
            parts.push(text);
        }
    }
    parts.join(": ").replace('\n', " ")
}
