//! `atx transfer --solver q-learning` names a failed auxiliary run on
//! stderr and in `--json`, as the library's diagnostics do: a small JSON
//! MDP built to fail (no reward anywhere, so every value stays where it
//! started) and a corridor map learned well that gives no warning.

use std::path::Path;
use std::process::Output;

use serde_json::Value;
use tempfile::TempDir;

mod common;

use common::{atx, display, text};

/// `n` states in a ring and three actions that all step forward, with no
/// reward anywhere.
fn rewardless(dir: &Path, n: usize) -> String {
    let transitions: Vec<Value> = (0..n)
        .map(|s| serde_json::json!([[[(s + 1) % n, 1.0]], [[(s + 1) % n, 1.0]], [[(s + 1) % n, 1.0]]]))
        .collect();
    let doc = serde_json::json!({
        "format": "action-transfer-mdp/1",
        "gamma": 0.9,
        "actions": [{"label": "a"}, {"label": "b"}, {"label": "c"}],
        "transitions": transitions,
        "rewards": vec![[0.0, 0.0, 0.0]; n],
    });
    let path = dir.join("rewardless.json");
    std::fs::write(&path, doc.to_string()).unwrap();
    display(&path)
}

/// `atx transfer TASK --json` with `extra`: the run's entry of `auxiliary`
/// and the stderr lines, after checking that the set file was written.
fn transfer(dir: &Path, task: &str, extra: &[&str]) -> (Value, Vec<String>) {
    let out = display(&dir.join("set.json"));
    let mut args = vec!["transfer", task, "-o", out.as_str(), "--json"];
    args.extend_from_slice(extra);
    let output: Output = atx(&args);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(dir.join("set.json").is_file());
    let doc: Value = serde_json::from_str(&text(&output.stdout)).unwrap();
    let stderr = text(&output.stderr).lines().map(str::to_string).collect();
    (doc["auxiliary"][0].clone(), stderr)
}

#[test]
fn values_tied_across_every_action_are_named_on_stderr_and_in_json() {
    let tmp = TempDir::new().unwrap();
    let task = rewardless(tmp.path(), 5);
    let (run, stderr) = transfer(
        tmp.path(),
        &task,
        &["--episodes", "200", "--set", "learner.initial_q=0"],
    );
    let ties = &run["diagnostics"]["ties"];
    assert_eq!(
        (ties["points"].as_u64(), ties["tied"].as_u64()),
        (Some(5), Some(5))
    );
    assert_eq!(ties["spread"], 0.0);
    assert_eq!(ties["step_size"].as_f64(), Some(f64::from(0.005f32)));
    let warnings: Vec<&str> = run["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].starts_with(
            "at 5 of the 5 states the set is taken over (100%) every action's value is within the learner's \
             resolution of the greedy one (spread at most 0.000;"
        ),
        "{warnings:?}"
    );
    assert!(warnings[0].contains("the step size 5.00e-3"), "{warnings:?}");
    // The same message on stderr, naming the file.
    assert_eq!(stderr, vec![format!("atx: warning: {task}: {}", warnings[0])]);
    // A JSON MDP cannot terminate: no rollouts, no collapse in a flat curve.
    assert_eq!(run["diagnostics"]["rollouts"]["episodes"], 0);
    assert_eq!(run["diagnostics"]["collapse"], Value::Null);
}

#[test]
fn a_set_of_all_three_actions_is_named() {
    // Optimistic values (the default 10) decaying with no reward: the
    // greedy action is whichever decayed least, a different one from state
    // to state, so the set keeps all three.
    let tmp = TempDir::new().unwrap();
    let task = rewardless(tmp.path(), 5);
    let (run, stderr) = transfer(tmp.path(), &task, &["--episodes", "500"]);
    let expected = "the set keeps 3 of 3 actions (100%), so it transfers little";
    assert!(
        run["warnings"][0].as_str().unwrap().starts_with(expected),
        "{run}"
    );
    assert!(
        stderr
            .iter()
            .any(|l| l.starts_with(&format!("atx: warning: {task}: {expected}"))),
        "{stderr:?}"
    );
}

#[test]
fn a_corridor_learned_well_gives_no_warning() {
    let tmp = TempDir::new().unwrap();
    let map = tmp.path().join("corridor.txt");
    std::fs::write(&map, "....G\n").unwrap();
    let (run, stderr) = transfer(tmp.path(), &display(&map), &["--episodes", "2000"]);
    assert_eq!(run["warnings"], serde_json::json!([]), "{run}");
    assert!(stderr.is_empty(), "{stderr:?}");
    let d = &run["diagnostics"];
    assert_eq!(d["collapse"], Value::Null);
    assert_eq!(d["ties"]["tied"], 0);
    assert_eq!(d["ties"]["points"], 4);
}
