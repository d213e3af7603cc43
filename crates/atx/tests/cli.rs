//! End-to-end tests of the `atx` binary: JSON and text output of `solve`,
//! `bound` and `export`, and clean failures on bad input.

use std::path::PathBuf;

use serde_json::Value;
use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, display, map_path, run_ok};

fn primary() -> PathBuf {
    map_path("primary.txt")
}

fn run_json<I, S>(args: I) -> Value
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let text = run_ok(args);
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("not JSON ({e}):\n{text}"))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

fn write(dir: &TempDir, name: &str, contents: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

/// A two-state sparse JSON MDP whose row P(.|state 0, action 1) is `go_row`.
fn two_state_json(go_row: &str) -> String {
    format!(
        r#"{{
  "gamma": 0.9,
  "actions": [{{"label": "stay"}}, {{"label": "go"}}],
  "transitions": [
    [[[0, 1.0]], {go_row}],
    [[[1, 1.0]], [[1, 1.0]]]
  ],
  "rewards": [[0.0, -1.0], [1.0, 1.0]]
}}"#
    )
}

// ------------------------------------------------------------- solve

#[test]
fn solve_json_has_cells_and_action_set() {
    let map_text = std::fs::read_to_string(primary()).unwrap();
    let grid: Vec<Vec<char>> = map_text.lines().map(|l| l.chars().collect()).collect();
    let doc = run_json(["solve", display(&primary()).as_str(), "--json"]);
    for key in ["average_value", "sweeps", "residual", "cells", "action_set"] {
        assert!(doc.get(key).is_some(), "missing {key}");
    }
    assert!(doc["sweeps"].as_u64().unwrap() >= 1);
    let residual = num(&doc, "residual");
    assert!((0.0..1e-10).contains(&residual), "{residual}");

    let cells = doc["cells"].as_array().expect("cells is an array");
    let n_free = map_text.chars().filter(|c| matches!(c, '.' | '~' | 'G')).count();
    assert_eq!(cells.len(), n_free);
    let mut values = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for cell in cells {
        let (row, col) = (
            cell["row"].as_u64().unwrap() as usize,
            cell["col"].as_u64().unwrap() as usize,
        );
        assert!(seen.insert((row, col)), "cell {row},{col} twice");
        let kind = cell["kind"].as_str().unwrap();
        let expected = match grid[row][col] {
            '.' => "empty",
            '~' => "quicksand",
            'G' => "goal",
            c => panic!("cell {row},{col} is {c:?} in the map"),
        };
        assert_eq!(kind, expected, "cell {row},{col}");
        let value = num(cell, "value");
        values.push(value);
        match kind {
            "goal" => {
                assert!(cell["action"].is_null(), "{cell}");
                assert!((value - 10.0).abs() < 1e-8, "{cell}");
            }
            "quicksand" => {
                assert!(cell["action"].is_null(), "{cell}");
                assert!((value + 10.0).abs() < 1e-8, "{cell}");
            }
            _ => {
                let action = &cell["action"];
                assert!(action.is_object(), "{cell}");
                let dir = action["direction"].as_str().unwrap();
                assert!(["N", "S", "E", "W"].contains(&dir), "{cell}");
                let p = num(action, "p");
                assert!((0.5 - 1e-12..=0.9 + 1e-12).contains(&p), "{cell}");
                assert_eq!(action["label"].as_str().unwrap(), format!("{dir}{p:.2}"));
                assert!((-10.0..10.0).contains(&value), "{cell}");
            }
        }
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    assert!((num(&doc, "average_value") - mean).abs() < 1e-9, "{mean}");

    let set = doc["action_set"].as_array().expect("action_set is an array");
    assert!(!set.is_empty() && set.len() < 164);
    let total: f64 = set.iter().map(|a| num(a, "relevance")).sum();
    assert!((total - 1.0).abs() < 1e-9, "{total}");
    // Every cell's action is in the set, and only those.
    let used: std::collections::BTreeSet<&str> = cells
        .iter()
        .filter_map(|c| c["action"]["label"].as_str())
        .collect();
    let listed: std::collections::BTreeSet<&str> = set.iter().map(|a| a["label"].as_str().unwrap()).collect();
    assert_eq!(used, listed);
}

#[test]
fn solve_render_draws_one_line_per_row() {
    let map_text = std::fs::read_to_string(primary()).unwrap();
    let rows: Vec<&str> = map_text.lines().filter(|l| !l.is_empty()).collect();
    let out = run_ok(["solve", display(&primary()).as_str(), "--render"]);
    // The drawing is the block after the last blank line.
    let lines: Vec<&str> = out.lines().collect();
    let blank = lines
        .iter()
        .rposition(|l| l.trim().is_empty())
        .expect("a blank line before the drawing");
    let drawing = &lines[blank + 1..];
    assert_eq!(drawing.len(), rows.len(), "{out}");
    let goal_row = rows.iter().position(|r| r.contains('G')).unwrap();
    for (i, line) in drawing.iter().enumerate() {
        assert_eq!(line.contains('G'), i == goal_row, "row {i}: {line}");
        // Quicksand and walls are drawn where the map has them.
        assert_eq!(line.contains('~'), rows[i].contains('~'), "row {i}: {line}");
        assert_eq!(line.contains('#'), rows[i].contains('#'), "row {i}: {line}");
    }
    // The text summary comes first.
    assert!(out.contains("average optimal state value"), "{out}");
}

#[test]
fn solve_text_summarises_the_task() {
    let dir = TempDir::new().unwrap();
    let map = write(&dir, "corridor.txt", "~.G\n");
    let out = run_ok(["solve", display(&map).as_str()]);
    assert!(out.contains("3 states (1 decision state), 164 actions"), "{out}");
    // One empty cell taking (EAST, 0.66): relevance 100%.
    assert!(out.contains("1 of 164 actions"), "{out}");
    assert!(out.contains("0.66 (100.0%)"), "{out}");
}

// ------------------------------------------------------------- bound

#[test]
fn bound_json_respects_theorem1() {
    let doc = run_json([
        "bound",
        display(&primary()).as_str(),
        display(&map_path("aux_a.txt")).as_str(),
        "--json",
    ]);
    let (d, bound, mean, max) = (
        num(&doc, "dissimilarity"),
        num(&doc, "bound"),
        num(&doc, "mean_loss"),
        num(&doc, "max_loss"),
    );
    assert!(d > 0.0, "{doc}");
    assert!((bound - d * 2.0 * 0.95 / 0.05).abs() < 1e-9, "{doc}");
    assert!(max <= bound, "{doc}");
    assert!(mean <= max + 1e-12 && mean >= -1e-9, "{doc}");
    // Map a's goal is in the south-east corner, so its set misses actions the
    // primary needs: the loss is real.
    assert!(max > 0.0, "{doc}");
    assert!(doc["transferred_actions"].as_u64().unwrap() >= 1);
}

#[test]
fn bound_of_a_task_against_itself_is_zero() {
    let p = display(&primary());
    let doc = run_json(["bound", p.as_str(), p.as_str(), "--json"]);
    assert_eq!(num(&doc, "dissimilarity"), 0.0, "{doc}");
    assert_eq!(num(&doc, "bound"), 0.0, "{doc}");
    assert!(num(&doc, "mean_loss").abs() < 1e-8, "{doc}");
    assert!(num(&doc, "max_loss").abs() < 1e-8, "{doc}");
}

// ------------------------------------------------------------- export

#[test]
fn export_then_solve_gives_the_same_answer() {
    let dir = TempDir::new().unwrap();
    let exported = dir.path().join("primary.json");
    let out = run_ok([
        "export",
        display(&primary()).as_str(),
        "-o",
        display(&exported).as_str(),
    ]);
    // A file written says so, and prints nothing else.
    assert_eq!(out, format!("wrote {}\n", display(&exported)));
    let text = std::fs::read_to_string(&exported).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(doc["format"], "action-transfer-mdp/1");
    assert_eq!(doc["gamma"].as_f64(), Some(0.95));
    assert_eq!(doc["actions"].as_array().unwrap().len(), 164);

    let direct = run_json(["solve", display(&primary()).as_str(), "--json"]);
    let via_json = run_json(["solve", display(&exported).as_str(), "--json"]);
    let (a, b) = (num(&direct, "average_value"), num(&via_json, "average_value"));
    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    assert_eq!(direct["action_set"], via_json["action_set"]);
    // The exported file keeps the grid, so cells come back too.
    let (ca, cb) = (
        direct["cells"].as_array().unwrap(),
        via_json["cells"].as_array().unwrap(),
    );
    assert_eq!(ca.len(), cb.len());
    for (x, y) in ca.iter().zip(cb) {
        for key in ["row", "col", "kind", "action"] {
            assert_eq!(x[key], y[key], "{x} vs {y}");
        }
        assert!((num(x, "value") - num(y, "value")).abs() < 1e-12, "{x} vs {y}");
    }

    // Without -o the same document goes to stdout.
    let printed = run_ok(["export", display(&primary()).as_str()]);
    let printed: Value = serde_json::from_str(&printed).unwrap();
    assert_eq!(printed, doc);
}

// ------------------------------------------------------------- bad input

#[test]
fn missing_file_fails_cleanly() {
    let dir = TempDir::new().unwrap();
    let missing = display(&dir.path().join("missing.txt"));
    for args in [vec!["solve", missing.as_str()], vec!["export", missing.as_str()]] {
        assert_clean_failure(&atx(&args), &[&missing]);
    }
    let p = display(&primary());
    assert_clean_failure(&atx(["bound", p.as_str(), missing.as_str()]), &[&missing]);
}

#[test]
fn unknown_character_fails_with_its_position() {
    let dir = TempDir::new().unwrap();
    let bad = display(&write(&dir, "bad.txt", "..G\n.x.\n"));
    let line = assert_clean_failure(&atx(["solve", bad.as_str()]), &[&format!("{bad}:2:2")]);
    assert!(line.contains("'x'"), "{line}");
}

#[test]
fn ragged_rows_fail_with_their_position() {
    let dir = TempDir::new().unwrap();
    let bad = display(&write(&dir, "ragged.txt", "..G\n..\n...\n"));
    let line = assert_clean_failure(&atx(["solve", bad.as_str(), "--json"]), &[&format!("{bad}:2:3")]);
    assert!(line.contains("ragged"), "{line}");
}

#[test]
fn unreachable_cells_fail_with_their_position() {
    let dir = TempDir::new().unwrap();
    let bad = display(&write(&dir, "walled.txt", ".G.\n###\n#.#\n"));
    assert_clean_failure(
        &atx(["solve", bad.as_str()]),
        &[&format!("{bad}:3:2"), "--allow-unreachable"],
    );
    let out = run_ok(["solve", bad.as_str(), "--allow-unreachable"]);
    assert!(out.contains("4 states"), "{out}");
}

#[test]
fn gamma_out_of_range_fails_cleanly() {
    let dir = TempDir::new().unwrap();
    let map = display(&write(&dir, "small.txt", "..G\n...\n"));
    for gamma in ["1.0", "1.5", "-0.1", "NaN"] {
        let arg = format!("--gamma={gamma}");
        let line = assert_clean_failure(&atx(["solve", map.as_str(), arg.as_str()]), &[&map]);
        assert!(line.contains("gamma"), "{line}");
    }
    let line = assert_clean_failure(
        &atx(["bound", map.as_str(), map.as_str(), "--gamma", "1.0"]),
        &[&map],
    );
    assert!(line.contains("gamma"), "{line}");
}

#[test]
fn bad_tolerance_fails_cleanly() {
    let dir = TempDir::new().unwrap();
    let map = display(&write(&dir, "small.txt", "..G\n...\n"));
    for tolerance in ["0", "-1", "NaN", "inf"] {
        let arg = format!("--tolerance={tolerance}");
        let line = assert_clean_failure(&atx(["solve", map.as_str(), arg.as_str()]), &[]);
        assert!(line.contains("tolerance"), "{line}");
    }
}

#[test]
fn json_mdp_with_a_bad_probability_fails_cleanly() {
    let dir = TempDir::new().unwrap();
    let good = display(&write(&dir, "good.json", &two_state_json("[[1, 0.5], [0, 0.5]]")));
    let doc = run_json(["solve", good.as_str(), "--json"]);
    // V(0) = -1 + 0.9 (0.5 * 10 + 0.5 V(0)) = 70/11 with `go`.
    assert!(
        (num(&doc["states"][0], "value") - 70.0 / 11.0).abs() < 1e-8,
        "{doc}"
    );
    assert_eq!(doc["states"][0]["action"]["label"], "go");

    let bad = display(&write(&dir, "bad.json", &two_state_json("[[1, 0.4], [0, 0.5]]")));
    let line = assert_clean_failure(&atx(["solve", bad.as_str()]), &[&bad, "state 0", "action 1"]);
    assert!(line.contains("0.9"), "{line}");
    let negative = display(&write(
        &dir,
        "negative.json",
        &two_state_json("[[1, 1.5], [0, -0.5]]"),
    ));
    assert_clean_failure(&atx(["solve", negative.as_str(), "--json"]), &[&negative]);
    // Malformed JSON names the file and serde's position.
    let truncated = display(&write(
        &dir,
        "truncated.json",
        "{\"gamma\": 0.9, \"actions\": [\n",
    ));
    assert_clean_failure(&atx(["solve", truncated.as_str()]), &[&truncated, "line"]);
}

#[test]
fn export_of_a_bad_map_writes_nothing() {
    let dir = TempDir::new().unwrap();
    let bad = display(&write(&dir, "bad.txt", "..G\n.x.\n"));
    let target = dir.path().join("out.json");
    assert_clean_failure(
        &atx(["export", bad.as_str(), "-o", display(&target).as_str()]),
        &[&format!("{bad}:2:2")],
    );
    assert!(!target.exists(), "export created {}", target.display());
    // Nor does it leave temporary files behind.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("bad.txt")]);
}

#[test]
fn other_bad_inputs_fail_cleanly() {
    let dir = TempDir::new().unwrap();
    let sparse = display(&write(
        &dir,
        "sparse.json",
        &two_state_json("[[1, 0.5], [0, 0.5]]"),
    ));
    let empty = display(&write(&dir, "empty.txt", ""));
    let p = display(&primary());
    // Drawing needs a grid.
    assert_clean_failure(&atx(["solve", sparse.as_str(), "--render"]), &[&sparse, "grid"]);
    // An empty map file.
    assert_clean_failure(&atx(["solve", empty.as_str()]), &[&empty, "empty"]);
    // A folder where a file is expected, for reading and for writing.
    let folder = display(dir.path());
    assert_clean_failure(&atx(["solve", folder.as_str()]), &[&folder]);
    assert_clean_failure(&atx(["export", p.as_str(), "-o", folder.as_str()]), &[&folder]);
    // Tasks with different action sets cannot be compared.
    assert_clean_failure(&atx(["bound", p.as_str(), sparse.as_str()]), &[&p, &sparse]);
    // Theorem 1 needs the class/outcome structure.
    assert_clean_failure(
        &atx(["bound", sparse.as_str(), sparse.as_str()]),
        &["classes and outcomes"],
    );
}

#[test]
fn bound_without_structure_names_the_file() {
    let dir = TempDir::new().unwrap();
    let sparse = display(&write(
        &dir,
        "sparse.json",
        &two_state_json("[[1, 0.5], [0, 0.5]]"),
    ));
    assert_clean_failure(&atx(["bound", sparse.as_str(), sparse.as_str()]), &[&sparse]);
}

#[test]
fn solve_draws_the_policy_as_png_and_svg() {
    let dir = TempDir::new().unwrap();
    let (png, svg) = (dir.path().join("policy.png"), dir.path().join("policy.svg"));
    let map = display(&primary());
    let out = run_ok([
        "solve",
        map.as_str(),
        "--png",
        &display(&png),
        "--svg",
        &display(&svg),
    ]);
    // Each picture written says so, after the solution (SVG first, then PNG).
    assert!(
        out.ends_with(&format!("\nwrote {}\nwrote {}\n", display(&svg), display(&png))),
        "{out}"
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    let (width, height) = (
        u32::from_be_bytes(bytes[16..20].try_into().unwrap()),
        u32::from_be_bytes(bytes[20..24].try_into().unwrap()),
    );
    assert!(
        width > 13 * 20 && height > 13 * 20,
        "{width}x{height} is too small for a 13x13 map"
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("optimal values and policy"));
    // A JSON MDP without a grid cannot be drawn: one clear error, no file.
    let sparse = write(&dir, "sparse.json", &two_state_json("[[1, 0.5], [0, 0.5]]"));
    let out_png = dir.path().join("none.png");
    let out = atx([
        "solve",
        display(&sparse).as_str(),
        "--png",
        display(&out_png).as_str(),
    ]);
    assert_clean_failure(&out, &["grid"]);
    assert!(!out_png.exists());
}

/// RTP's trials are bounded in every command, not only in figure8's
/// config: a million perturbed tables is one error line, not an
/// allocation failure.
#[test]
fn rtp_trials_beyond_the_limit_are_refused() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("t.json");
    let aux = display(&map_path("aux_a.txt"));
    let failed = atx([
        "transfer",
        &aux,
        "--method",
        "rtp",
        "--trials",
        "1000000",
        "--episodes",
        "10",
        "-o",
        &display(&out),
    ]);
    assert_clean_failure(&failed, &["trials", "1000"]);
    assert!(!out.exists());
}
