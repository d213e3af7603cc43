//! `atx learn --actions FILE`: a set file that cannot be a set is one error
//! line naming the file, before any learning.

use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, display, map_path};

/// `atx learn` on the primary map with the set file `set` (small runs).
fn learn_with(dir: &TempDir, set: &str, contents: &str) -> std::process::Output {
    let path = dir.path().join(set);
    std::fs::write(&path, contents).unwrap();
    let curve = display(&dir.path().join("curve.csv"));
    atx([
        "learn",
        display(&map_path("primary.txt")).as_str(),
        "--actions",
        display(&path).as_str(),
        "--episodes",
        "10",
        "--runs",
        "1",
        "-o",
        curve.as_str(),
    ])
}

#[test]
fn relevance_that_overflows_when_summed_is_refused_naming_the_file() {
    let dir = TempDir::new().unwrap();
    // Normalised by an infinite sum, both weights became 0, and the
    // learner failed later with an error that named no file.
    let out = learn_with(
        &dir,
        "huge.json",
        r#"{"actions": [{"label": "N0.50", "relevance": 1e308}, {"label": "S0.50", "relevance": 1e308}]}"#,
    );
    assert_clean_failure(
        &out,
        &["huge.json: ", "the weights sum to more than the largest number"],
    );
    assert!(!dir.path().join("curve.csv").exists());
}

#[test]
fn a_provenance_of_more_than_a_million_values_is_refused_naming_the_file() {
    let dir = TempDir::new().unwrap();
    let zeros = vec!["0"; 1_000_000].join(",");
    let out = learn_with(
        &dir,
        "padded.json",
        &format!(r#"{{"actions": [{{"label": "N0.50", "relevance": 1}}], "notes": [{zeros}]}}"#),
    );
    assert_clean_failure(
        &out,
        &[
            "padded.json: not an action set: ",
            "holds more than 1000000 JSON values at line 1",
        ],
    );
    // At the limit it is read, and its provenance kept out of the way.
    let zeros = vec!["0"; 999_999].join(",");
    let out = learn_with(
        &dir,
        "padded.json",
        &format!(r#"{{"actions": [{{"label": "N0.50", "relevance": 1}}], "notes": [{zeros}]}}"#),
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
