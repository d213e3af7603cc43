//! End-to-end tests of `atx transfer` and `atx learn`: the sets they write,
//! unions over several auxiliary tasks, reproducible curves whatever the
//! thread count, and clean failures on bad input.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;

use serde_json::Value;
use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, display, run_ok, text};

fn map_path(name: &str) -> String {
    display(&common::map_path(name))
}

fn read_json(path: &Path) -> Value {
    let body =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("{} is not JSON ({e})", path.display()))
}

/// One entry of an action-set document.
#[derive(Debug, Clone)]
struct Entry {
    direction: String,
    relevance: f64,
}

/// The document's actions by label, after checking the document's shape.
fn entries(doc: &Value) -> BTreeMap<String, Entry> {
    let actions = doc["actions"].as_array().expect("an \"actions\" array");
    assert_eq!(
        doc["size"].as_u64(),
        Some(actions.len() as u64),
        "size disagrees with the list"
    );
    let mut out = BTreeMap::new();
    for a in actions {
        let label = a["label"].as_str().expect("a label").to_string();
        let entry = Entry {
            direction: a["direction"].as_str().expect("a direction").to_string(),
            relevance: a["relevance"].as_f64().expect("a relevance"),
        };
        assert!(entry.relevance > 0.0, "{label} has relevance {}", entry.relevance);
        assert!(out.insert(label.clone(), entry).is_none(), "{label} twice");
    }
    let total: f64 = out.values().map(|e| e.relevance).sum();
    assert!((total - 1.0).abs() < 1e-9, "relevances sum to {total}");
    out
}

fn directions(set: &BTreeMap<String, Entry>) -> Vec<String> {
    let mut d: Vec<String> = set.values().map(|e| e.direction.clone()).collect();
    d.sort();
    d.dedup();
    d
}

/// `atx transfer` with the exact solver; returns the set and stdout.
fn transfer_exact(
    dir: &TempDir,
    name: &str,
    aux: &[&str],
    method: &str,
) -> (BTreeMap<String, Entry>, String) {
    let out = dir.path().join(name);
    let target = display(&out);
    let mut args = vec!["transfer"];
    args.extend(aux);
    args.extend(["--method", method, "--solver", "exact", "-o", &target]);
    let stdout = run_ok(&args);
    (entries(&read_json(&out)), stdout)
}

// ------------------------------------------------------------ transfer

#[test]
fn transfer_from_the_corner_map() {
    let dir = TempDir::new().unwrap();
    let aux_a = map_path("aux_a.txt");
    let (regular, stdout) = transfer_exact(&dir, "regular.json", &[&aux_a], "regular");
    assert_eq!(directions(&regular), vec!["E", "S"], "{regular:?}");
    assert!(
        stdout.contains(&format!("{} actions", regular.len())),
        "stdout does not name the size {}:\n{stdout}",
        regular.len()
    );
    assert!(stdout.contains("regular.json"), "{stdout}");

    let (rtp, stdout) = transfer_exact(&dir, "rtp.json", &[&aux_a], "rtp");
    assert_eq!(directions(&rtp), vec!["E", "N", "S", "W"], "{rtp:?}");
    assert!(stdout.contains(&format!("{} actions", rtp.len())), "{stdout}");
    // RTP adds to the regular set; it never drops an action.
    for label in regular.keys() {
        assert!(rtp.contains_key(label), "RTP dropped {label}");
    }
}

#[test]
fn transfer_from_two_maps_averages_their_sets() {
    let dir = TempDir::new().unwrap();
    let (aux_a, aux_b) = (map_path("aux_a.txt"), map_path("aux_b.txt"));
    for method in ["regular", "rtp"] {
        let (a, _) = transfer_exact(&dir, &format!("{method}_a.json"), &[&aux_a], method);
        let (b, _) = transfer_exact(&dir, &format!("{method}_b.json"), &[&aux_b], method);
        let (union, _) = transfer_exact(&dir, &format!("{method}_ab.json"), &[&aux_a, &aux_b], method);
        let mut expected: BTreeMap<&str, f64> = BTreeMap::new();
        for set in [&a, &b] {
            for (label, e) in set {
                *expected.entry(label).or_insert(0.0) += e.relevance / 2.0;
            }
        }
        assert_eq!(
            union.keys().map(String::as_str).collect::<Vec<_>>(),
            expected.keys().copied().collect::<Vec<_>>(),
            "{method}: the union's actions"
        );
        for (label, e) in &union {
            let want = expected[label.as_str()];
            assert!(
                (e.relevance - want).abs() < 1e-12,
                "{method}: {label} has relevance {}, expected the mean {want}",
                e.relevance
            );
        }
        // The two maps' sets differ, so the union is a real union.
        assert!(
            union.len() > a.len().max(b.len()),
            "{method}: {} {} {}",
            a.len(),
            b.len(),
            union.len()
        );
    }
}

// --------------------------------------------------------------- learn

const HEADER: &str = "episode,mean,std_error,ci95_lower,ci95_upper,raw_mean";

/// Parses a curve CSV, checking its header; rows of six numbers.
fn curve_rows(body: &str) -> Vec<[f64; 6]> {
    let mut reader = csv::Reader::from_reader(body.as_bytes());
    let header: Vec<String> = reader.headers().unwrap().iter().map(str::to_string).collect();
    assert_eq!(header.join(","), HEADER);
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            assert_eq!(r.len(), 6, "{r:?}");
            std::array::from_fn(|i| r[i].parse::<f64>().unwrap_or_else(|e| panic!("{r:?}: {e}")))
        })
        .collect()
}

fn learn(primary: &str, actions: &str, episodes: &str, runs: &str, threads: &str, out: &Path) -> String {
    run_ok([
        "learn",
        primary,
        "--actions",
        actions,
        "--episodes",
        episodes,
        "--runs",
        runs,
        "--checkpoint-every",
        "50",
        "--threads",
        threads,
        "-o",
        &display(out),
    ])
}

#[test]
fn learn_writes_the_same_curve_with_any_thread_count() {
    let dir = TempDir::new().unwrap();
    let primary = map_path("primary.txt");
    let (one, two) = (dir.path().join("one.csv"), dir.path().join("two.csv"));
    let stdout = learn(&primary, "full", "200", "3", "1", &one);
    learn(&primary, "full", "200", "3", "2", &two);
    let body = std::fs::read_to_string(&one).unwrap();
    assert_eq!(
        body.as_bytes(),
        std::fs::read(&two).unwrap().as_slice(),
        "1 and 2 threads differ"
    );
    assert!(
        stdout.contains("3 runs of 200 episodes with 164 actions"),
        "{stdout}"
    );

    let rows = curve_rows(&body);
    let episodes: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(episodes, vec![0.0, 50.0, 100.0, 150.0, 200.0]);
    // Primary map values lie in [-0.81, 0.5] / (1 - 0.95).
    for (i, r) in rows.iter().enumerate() {
        let [_, mean, se, lower, upper, raw] = *r;
        assert!((-16.2..=10.0).contains(&mean), "row {i}: {r:?}");
        assert!(se >= 0.0 && lower <= mean && mean <= upper, "row {i}: {r:?}");
        assert!(
            raw <= mean + 1e-12,
            "row {i}: raw mean above the best-so-far mean: {r:?}"
        );
        // The untrained policy (row 0) is shown but not counted: the
        // best-so-far is the learned policies' running max from row 1 on.
        if i == 1 {
            assert_eq!(
                mean, raw,
                "row 1: the best of one learned policy is its value: {r:?}"
            );
        }
        if i > 1 {
            assert!(mean >= rows[i - 1][1], "row {i}: the best-so-far mean decreased");
        }
    }
    // Another seed gives another curve.
    let other = dir.path().join("other.csv");
    run_ok([
        "learn",
        &primary,
        "--episodes",
        "200",
        "--runs",
        "3",
        "--checkpoint-every",
        "50",
        "--seed",
        "2",
        "-o",
        &display(&other),
    ]);
    assert_ne!(body, std::fs::read_to_string(&other).unwrap());
}

#[test]
fn learner_keys_change_the_learner() {
    let dir = TempDir::new().unwrap();
    let primary = map_path("primary.txt");
    let run = |extra: &[&str], name: &str| {
        let out = dir.path().join(name);
        let mut args = vec![
            "learn",
            primary.as_str(),
            "--episodes",
            "200",
            "--runs",
            "2",
            "--checkpoint-every",
            "50",
        ];
        args.extend(extra);
        let out_s = display(&out);
        args.extend(["-o", out_s.as_str()]);
        run_ok(args);
        std::fs::read_to_string(&out).unwrap()
    };
    let default = run(&[], "default.csv");
    // The paper's values spelt out are the default.
    let spelt = run(
        &["--set", "learner.alpha=0.1", "--set", "learner.tile_width=0.08"],
        "spelt.csv",
    );
    assert_eq!(default, spelt);
    // Tabular over p learns a different curve.
    let tabular = run(&["--set", "learner.tile_width=0"], "tabular.csv");
    assert_ne!(default, tabular);
}

#[test]
fn learn_accepts_optimal_and_transferred_sets() {
    let dir = TempDir::new().unwrap();
    let primary = map_path("primary.txt");
    let set_path = dir.path().join("set.json");
    let (set, _) = transfer_exact(&dir, "set.json", &[&map_path("aux_c.txt")], "regular");
    for (actions, size) in [(display(&set_path), set.len()), ("optimal".to_string(), 0)] {
        let out = dir.path().join("curve.csv");
        let stdout = learn(&primary, &actions, "100", "2", "2", &out);
        let rows = curve_rows(&std::fs::read_to_string(&out).unwrap());
        assert_eq!(
            rows.iter().map(|r| r[0]).collect::<Vec<_>>(),
            vec![0.0, 50.0, 100.0]
        );
        if size > 0 {
            assert!(stdout.contains(&format!("with {size} actions")), "{stdout}");
        }
        assert!(stdout.contains("optimum"), "{stdout}");
    }
}

// ----------------------------------------------------------- bad input

/// A two-state JSON MDP whose actions are `stay` and `go`.
const OTHER_TASK: &str = r#"{
  "gamma": 0.9,
  "actions": [{"label": "stay"}, {"label": "go"}],
  "transitions": [[[[0, 1.0]], [[1, 1.0]]], [[[1, 1.0]], [[1, 1.0]]]],
  "rewards": [[0.0, -1.0], [1.0, 1.0]]
}"#;

#[test]
fn bad_input_fails_cleanly_and_writes_nothing() {
    let dir = TempDir::new().unwrap();
    let (aux_a, primary) = (map_path("aux_a.txt"), map_path("primary.txt"));
    let target = dir.path().join("out.file");
    let out = display(&target);
    let missing = display(&dir.path().join("missing.json"));

    // A set learned on another task names actions the primary lacks.
    let other = dir.path().join("other.json");
    std::fs::write(&other, OTHER_TASK).unwrap();
    let foreign = dir.path().join("foreign.json");
    run_ok([
        "transfer",
        &display(&other),
        "--method",
        "regular",
        "--solver",
        "exact",
        "-o",
        &display(&foreign),
    ]);
    let foreign = display(&foreign);
    let made_up = dir.path().join("made_up.json");
    std::fs::write(&made_up, r#"{"actions": [{"label": "X0.50", "relevance": 1.0}]}"#).unwrap();
    let made_up = display(&made_up);

    let transfer = |extra: &[&str]| {
        let mut args = vec!["transfer", aux_a.as_str(), "-o", out.as_str()];
        args.extend(extra);
        atx(args)
    };
    // Small runs, so that a command that wrongly succeeds still ends soon.
    let learn = |extra: &[&str]| {
        let mut args = vec!["learn", primary.as_str(), "-o", out.as_str()];
        for (flag, small) in [("--episodes", "10"), ("--runs", "1")] {
            if !extra.contains(&flag) {
                args.extend([flag, small]);
            }
        }
        args.extend(extra);
        atx(args)
    };
    let cases: Vec<(&str, Output, Vec<&str>)> = vec![
        ("--phi 1.5", transfer(&["--phi", "1.5"]), vec!["phi", "1.5"]),
        ("--phi=-0.1", transfer(&["--phi=-0.1"]), vec!["phi", "-0.1"]),
        ("--trials 0", transfer(&["--trials", "0"]), vec!["trials"]),
        (
            "transfer --episodes 0",
            transfer(&["--episodes", "0"]),
            vec!["episodes"],
        ),
        ("--runs 0", learn(&["--runs", "0"]), vec!["runs"]),
        (
            "learn --episodes 0",
            learn(&["--episodes", "0"]),
            vec!["episodes"],
        ),
        (
            "--actions missing.json",
            learn(&["--actions", &missing]),
            vec![&missing],
        ),
        (
            "--actions foreign.json",
            learn(&["--actions", &foreign]),
            vec![&foreign, "\"go\""],
        ),
        (
            "--actions made_up.json",
            learn(&["--actions", &made_up]),
            vec![&made_up, "X0.50"],
        ),
        // Learner keys are the config's `[learner]` keys.
        (
            "--set learner.alpha=2",
            learn(&["--set", "learner.alpha=2"]),
            vec!["learner.alpha", "[0, 1]"],
        ),
        (
            "--set learner.bogus=1",
            learn(&["--set", "learner.bogus=1"]),
            vec!["learner.bogus"],
        ),
        (
            "--set learner.tile_width=wide",
            learn(&["--set", "learner.tile_width=wide"]),
            vec!["learner.tile_width"],
        ),
        (
            "--set learner.episodes=5",
            learn(&["--set", "learner.episodes=5"]),
            vec!["--episodes"],
        ),
        (
            "transfer --set learner.epsilon=[0.5,0]",
            transfer(&["--set", "learner.epsilon=[0.5,0]"]),
            vec!["learner.epsilon", "positive"],
        ),
    ];
    for (what, output, mentions) in &cases {
        let line = assert_clean_failure(output, mentions);
        assert!(!target.exists(), "{what} created {out} ({line})");
    }
    // Nothing else was left behind either (no temporary files).
    let mut left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, vec!["foreign.json", "made_up.json", "other.json"]);
}

#[test]
fn a_negative_phi_after_a_space_fails_without_output() {
    // `--phi -0.1` is rejected by the argument parser rather than by the
    // range check; it must still fail cleanly and write nothing.
    let dir = TempDir::new().unwrap();
    let target = dir.path().join("out.json");
    let output = atx([
        "transfer",
        &map_path("aux_a.txt"),
        "--phi",
        "-0.1",
        "-o",
        &display(&target),
    ]);
    let (so, se) = (text(&output.stdout), text(&output.stderr));
    let code = output.status.code().expect("exited, not killed by a signal");
    assert!(
        code != 0 && code != 101 && !se.contains("panicked"),
        "{code}: {se}"
    );
    assert!(so.is_empty(), "{so}");
    assert_eq!(se.lines().filter(|l| l.starts_with("error:")).count(), 1, "{se}");
    assert!(!target.exists());
}

#[test]
fn a_negative_phi_after_a_space_names_phi() {
    let dir = TempDir::new().unwrap();
    let target = dir.path().join("out.json");
    let output = atx([
        "transfer",
        &map_path("aux_a.txt"),
        "--phi",
        "-0.1",
        "-o",
        &display(&target),
    ]);
    assert_clean_failure(&output, &["phi", "-0.1"]);
}

#[test]
fn readmit_learns_past_a_set_and_refuses_the_full_one() {
    let dir = TempDir::new().unwrap();
    let primary = map_path("primary.txt");
    let set = dir.path().join("south.json");
    let south: Vec<serde_json::Value> = (41..82)
        .map(|a| serde_json::json!({ "index": a, "relevance": 1.0 / 41.0 }))
        .collect();
    std::fs::write(&set, serde_json::json!({ "actions": south }).to_string()).unwrap();
    let set = display(&set);
    let run = |extra: &[&str], name: &str| {
        let out = dir.path().join(name);
        let out_s = display(&out);
        let mut args = vec![
            "learn",
            primary.as_str(),
            "--actions",
            set.as_str(),
            "--episodes",
            "300",
            "--runs",
            "2",
            "--checkpoint-every",
            "100",
            "-o",
            out_s.as_str(),
        ];
        args.extend(extra);
        let said = run_ok(args);
        (std::fs::read_to_string(&out).unwrap(), said)
    };
    let (plain, said) = run(&[], "plain.csv");
    assert!(
        said.starts_with("2 runs of 300 episodes with 41 actions ("),
        "{said}"
    );
    assert!(!said.contains("re-admitting"), "{said}");
    let (readmitting, said) = run(&["--readmit"], "plus.csv");
    assert_ne!(plain, readmitting);
    // The summary says that re-admission was on, and with what.
    assert!(
        said.contains(
            "), re-admitting the 123 excluded (share 0.1, margin 0.15, whole groups on): final best average value"
        ),
        "{said}"
    );
    // The defaults spelt out, and a key alone (which turns it on), agree.
    let (spelt, _) = run(
        &["--set", "readmit.share=0.1", "--set", "readmit.margin=0.15"],
        "spelt.csv",
    );
    assert_eq!(readmitting, spelt);
    let out = atx([
        "learn",
        primary.as_str(),
        "--readmit",
        "--episodes",
        "10",
        "--runs",
        "1",
        "-o",
        display(&dir.path().join("full.csv")).as_str(),
    ]);
    assert_clean_failure(&out, &["readmit", "full action set"]);
    assert!(!dir.path().join("full.csv").exists());
}
