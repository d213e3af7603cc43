//! End-to-end tests of `atx figure8` and `atx merge` on a tiny configuration.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::process::{Command, Output};

use tempfile::TempDir;

mod common;
use common::{repo, tree};

/// A configuration small enough for a debug build: 3 runs of 300 episodes,
/// auxiliary tasks solved exactly, so the whole experiment takes a second;
/// with the random-subset curves.
const TINY: &[&str] = &[
    "--set",
    "random_subset=true",
    "--set",
    "runs=3",
    "--set",
    "learner.episodes=300",
    "--set",
    "checkpoint_every=100",
    "--set",
    "auxiliary_solver.solver=\"exact\"",
];

fn atx(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_atx"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("atx runs")
}

fn figure8(dir: &Path, extra: &[&str]) -> Output {
    let out = dir.display().to_string();
    let mut args = vec!["figure8", "-o", out.as_str()];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    atx(&args)
}

fn ok(output: &Output) {
    assert!(
        output.status.success(),
        "atx failed: {}\n{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
}

fn fails_cleanly(output: &Output, mentions: &str) {
    assert!(!output.status.success(), "expected failure");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one error line expected, got {stderr:?}");
    assert!(lines[0].starts_with("error:"), "{stderr}");
    assert!(
        lines[0].contains(mentions),
        "{:?} does not mention {mentions:?}",
        lines[0]
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// The results that must agree between ways of computing them (the
/// pictures embed nothing run-specific either, but PNG bytes are compared
/// too: they are a function of the curves).
fn results(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    tree(dir)
}

#[test]
fn a_tiny_experiment_writes_every_output() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("f8");
    let first = figure8(&dir, &[]);
    ok(&first);
    // The closing line names everything the directory holds...
    let d = dir.display();
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        stdout.contains(&format!(
            "\nwrote {d}/: REPORT.md, summary.json, figure8.png, figure8.svg, curves/, sets/, runs/, maps/, \
             config.toml, manifest.sha256\n"
        )),
        "{stdout}"
    );
    let mut listed: Vec<String> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    listed.sort();
    assert_eq!(
        listed,
        [
            "REPORT.md",
            "config.toml",
            "curves",
            "figure8.png",
            "figure8.svg",
            "manifest.sha256",
            "maps",
            "runs",
            "sets",
            "summary.json"
        ]
    );
    // ...and running it again says it was complete.
    let again = figure8(&dir, &[]);
    ok(&again);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        stdout.contains(&format!("\n{d} was already complete: nothing recomputed; ")),
        "{stdout}"
    );
    for file in [
        "config.toml",
        "REPORT.md",
        "summary.json",
        "figure8.png",
        "figure8.svg",
        "curves/F.csv",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let ids = [
        "F", "O", "T-aux_a", "R-aux_a", "X-aux_a", "T-aux_d", "R-aux_d", "X-aux_d",
    ];
    for id in ids {
        assert!(dir.join(format!("sets/{id}.json")).is_file(), "set {id} missing");
        for run in 0..3 {
            assert!(
                dir.join(format!("runs/{id}/{run:04}.csv")).is_file(),
                "run {run} of {id} missing"
            );
        }
    }
    let curve = fs::read_to_string(dir.join("curves/O.csv")).unwrap();
    let episodes: Vec<&str> = curve
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(episodes, ["0", "100", "200", "300"]);
    let report = fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for needle in [
        "T < F < {R, O} from 5,000",
        "F < T < {R, O} from 17,000",
        "| aux_c |",
        "0.8089",
    ] {
        assert!(report.contains(needle), "REPORT.md lacks {needle:?}");
    }
    // The random subset has the RTP set's size.
    let size = |id: &str| -> u64 {
        let doc: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join(format!("sets/{id}.json"))).unwrap()).unwrap();
        doc["size"].as_u64().unwrap()
    };
    assert_eq!(size("X-aux_b"), size("R-aux_b"));
    assert_eq!(size("F"), 164);
}

#[test]
fn shards_merged_equal_the_unsharded_run_and_threads_do_not_matter() {
    let tmp = TempDir::new().unwrap();
    let whole = tmp.path().join("whole");
    ok(&figure8(&whole, &["--threads", "2"]));
    let (s0, s1) = (tmp.path().join("s0"), tmp.path().join("s1"));
    ok(&figure8(&s0, &["--shard", "0/2", "--threads", "1"]));
    ok(&figure8(&s1, &["--shard", "1/2", "--threads", "1"]));
    // A shard holds only its own runs and no aggregate.
    assert!(!s0.join("REPORT.md").exists());
    let runs = |d: &Path| tree(d).keys().filter(|k| k.starts_with("runs/")).count();
    assert_eq!(runs(&s0) + runs(&s1), runs(&whole));
    assert!(runs(&s0) > 0 && runs(&s1) > 0);
    let merged = tmp.path().join("merged");
    let (a, b, m) = (
        s0.display().to_string(),
        s1.display().to_string(),
        merged.display().to_string(),
    );
    ok(&atx(&["merge", a.as_str(), b.as_str(), "-o", m.as_str()]));
    assert_eq!(results(&merged), results(&whole));
}

/// Simulates an interruption that lost the `gone` files of `dir`, then
/// resumes it (which must succeed).
fn resume_without(dir: &Path, gone: &[&str]) {
    for file in gone {
        fs::remove_file(dir.join(file)).unwrap();
    }
    let d = dir.display().to_string();
    ok(&atx(&["figure8", "--resume", d.as_str()]));
}

#[test]
fn an_interrupted_run_resumes_to_identical_results() {
    let tmp = TempDir::new().unwrap();
    let reference = tmp.path().join("reference");
    ok(&figure8(&reference, &[]));
    // Simulate an interruption: some runs, a set and every aggregate gone.
    let dir = tmp.path().join("resumed");
    ok(&figure8(&dir, &[]));
    resume_without(
        &dir,
        &[
            "runs/F/0001.csv",
            "runs/R-aux_b/0002.csv",
            "sets/T-aux_c.json",
            "REPORT.md",
            "curves/F.csv",
        ],
    );
    assert_eq!(results(&dir), results(&reference));
}

#[test]
fn bad_input_fails_with_one_clear_error_and_overwrites_nothing() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("f8");
    fails_cleanly(&figure8(&dir, &["--set", "bogus=1"]), "bogus");
    fails_cleanly(&figure8(&dir, &["--set", "rtp.phi=1.5"]), "phi");
    fails_cleanly(&figure8(&dir, &["--set", "runs=0"]), "runs");
    // A value of the wrong type names its key.
    fails_cleanly(&figure8(&dir, &["--set", "rtp.phi=abc"]), "rtp.phi: invalid type");
    fails_cleanly(
        &figure8(&dir, &["--set", "learner.tilings=-3"]),
        "learner.tilings",
    );
    fails_cleanly(&figure8(&dir, &["--shard", "3/2"]), "3/2");
    assert!(!dir.exists(), "nothing is written for bad input");

    let config = tmp.path().join("missing-map.toml");
    let maps = format!("{}/maps/", repo().display());
    let shipped = fs::read_to_string(repo().join("experiments/figure8.toml"))
        .unwrap()
        .replace("../maps/", &maps);
    fs::write(
        &config,
        shipped.replace(&format!("{maps}aux_b.txt"), "nowhere/aux_b.txt"),
    )
    .unwrap();
    let c = config.display().to_string();
    fails_cleanly(&figure8(&dir, &["--config", c.as_str()]), "aux_b.txt");
    let unknown = tmp.path().join("unknown.toml");
    fs::write(&unknown, format!("{shipped}\ncolour = \"red\"\n")).unwrap();
    let u = unknown.display().to_string();
    fails_cleanly(&figure8(&dir, &["--config", u.as_str()]), "colour");
    assert!(!dir.exists());

    ok(&figure8(&dir, &[]));
    let before = tree(&dir);
    fails_cleanly(&figure8(&dir, &["--set", "seed=2"]), "another configuration");
    assert_eq!(
        tree(&dir),
        before,
        "a directory holding another config is left untouched"
    );
}

#[test]
fn the_continuous_experiment_writes_the_same_outputs() {
    let tmp = TempDir::new().unwrap();
    let dir = tmp.path().join("cont");
    let d = dir.display().to_string();
    let tiny = [
        "figure8",
        "--continuous",
        "-o",
        d.as_str(),
        "--set",
        "runs=2",
        "--set",
        "learner.episodes=200",
        "--set",
        "checkpoint_every=100",
        "--set",
        "auxiliary_solver.learner.episodes=300",
        "--set",
        "continuous.own_episodes=300",
        "--set",
        "continuous.rollouts=2",
        "--set",
        "continuous.horizon=60",
    ];
    ok(&atx(&tiny));
    for file in [
        "REPORT.md",
        "figure8.png",
        "curves/R-aux_a.csv",
        "sets/O.json",
        "runs/X-aux_d/0001.csv",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let report = fs::read_to_string(dir.join("REPORT.md")).unwrap();
    assert!(report.contains("Continuous states"), "{report}");
    assert!(report.contains("T < F < {R, O} from 5,000"));
    // Same seed, same results: a second run into a fresh directory agrees.
    let again = tmp.path().join("again");
    let a = again.display().to_string();
    let mut second = tiny;
    second[3] = a.as_str();
    ok(&atx(&second));
    assert_eq!(tree(&again), tree(&dir));
    // A model-based auxiliary solver is refused: there is no model.
    let bad = tmp.path().join("bad");
    let b = bad.display().to_string();
    let out = atx(&[
        "figure8",
        "--continuous",
        "-o",
        b.as_str(),
        "--set",
        "auxiliary_solver.solver=\"exact\"",
    ]);
    fails_cleanly(&out, "no model");
}

#[test]
fn the_continuous_action_experiment_resumes_shards_and_merges() {
    let tmp = TempDir::new().unwrap();
    let run = |dir: &Path, extra: &[&str]| {
        let d = dir.display().to_string();
        let mut args = vec![
            "figure8",
            "--continuous-actions",
            "-o",
            d.as_str(),
            "--set",
            "runs=3",
            "--set",
            "learner.episodes=300",
            "--set",
            "checkpoint_every=100",
            "--set",
            "random_subset=true",
        ];
        args.extend_from_slice(extra);
        atx(&args)
    };
    let whole = tmp.path().join("whole");
    ok(&run(&whole, &[]));
    let report = fs::read_to_string(whole.join("REPORT.md")).unwrap();
    assert!(
        report.starts_with("# Figure 8 with continuous actions"),
        "{report}"
    );
    assert!(report.contains("T < F < {R, O} from 5,000"), "{report}");
    // Each transferred set keeps its p-intervals beside its pieces.
    let set: serde_json::Value =
        serde_json::from_slice(&fs::read(whole.join("sets/R-aux_a.json")).unwrap()).unwrap();
    assert_eq!(set["continuous"]["kind"], "continuous");
    assert!(set["continuous"]["intervals"].as_array().unwrap().len() > 4);
    assert!(whole.join("runs/X-aux_d/0002.csv").is_file());
    // A stored continuous set given to the discrete learner: one clear error.
    let (set_file, curve) = (whole.join("sets/R-aux_a.json"), tmp.path().join("c.csv"));
    let (s, c) = (set_file.display().to_string(), curve.display().to_string());
    let out = atx(&[
        "learn",
        "maps/primary.txt",
        "--actions",
        s.as_str(),
        "--episodes",
        "10",
        "-o",
        c.as_str(),
    ]);
    fails_cleanly(&out, "continuous action set");
    assert!(!curve.exists());
    // Shards merge to the whole.
    let (s0, s1) = (tmp.path().join("s0"), tmp.path().join("s1"));
    ok(&run(&s0, &["--shard", "0/2", "--threads", "1"]));
    ok(&run(&s1, &["--shard", "1/2", "--threads", "2"]));
    let merged = tmp.path().join("merged");
    let (a, b, m) = (
        s0.display().to_string(),
        s1.display().to_string(),
        merged.display().to_string(),
    );
    ok(&atx(&["merge", a.as_str(), b.as_str(), "-o", m.as_str()]));
    assert_eq!(results(&merged), results(&whole));
    // An interrupted run resumes to the same results.
    let resumed = tmp.path().join("resumed");
    ok(&run(&resumed, &[]));
    resume_without(
        &resumed,
        &[
            "runs/F/0001.csv",
            "runs/R-aux_b/0002.csv",
            "sets/T-aux_c.json",
            "REPORT.md",
        ],
    );
    assert_eq!(results(&resumed), results(&whole));
    // Bad input: one clear error, nothing written.
    let bad = tmp.path().join("bad");
    fails_cleanly(
        &run(&bad, &["--set", "continuous_actions.width=-0.5"]),
        "continuous_actions.width",
    );
    fails_cleanly(&run(&bad, &["--set", "learner.tile_width=0"]), "tile coding");
    assert!(!bad.exists());
    let both = atx(&["figure8", "--continuous", "--continuous-actions"]);
    assert!(!both.status.success());
}

#[test]
fn readmission_adds_its_curves_and_changes_no_other_result() {
    let tmp = TempDir::new().unwrap();
    let (plain, plus) = (tmp.path().join("plain"), tmp.path().join("plus"));
    ok(&figure8(&plain, &[]));
    ok(&figure8(&plus, &["--set", "readmit=true"]));
    let (a, b) = (results(&plain), results(&plus));
    // Every run, set and mean curve of the plain experiment is unchanged.
    for (name, bytes) in &a {
        if name.starts_with("runs/") || name.starts_with("sets/") || name.starts_with("curves/") {
            assert_eq!(b.get(name), Some(bytes), "{name} changed");
        }
    }
    for id in ["T+-aux_a", "R+-aux_a", "T+-aux_d", "R+-aux_d"] {
        assert!(b.contains_key(&format!("curves/{id}.csv")), "curve {id} missing");
        assert!(
            b.contains_key(&format!("runs/{id}/0002.csv")),
            "runs of {id} missing"
        );
        // The set a re-admitting curve starts from is its plain curve's.
        let own = id.replace('+', "");
        assert_eq!(
            b[&format!("sets/{id}.json")],
            b[&format!("sets/{own}.json")],
            "{id}"
        );
    }
    assert_ne!(b["curves/T+-aux_a.csv"], b["curves/T-aux_a.csv"]);
    let report = String::from_utf8(b["REPORT.md"].clone()).unwrap();
    assert!(report.contains("## Re-admission"), "{report}");
    assert!(report.contains("| aux_a | T+ | T+ "), "{report}");
    assert!(report.contains("T+ (T's set)"), "{report}");
    // The directions T's set lacks entirely come back whole, and the report
    // says which.
    let set: serde_json::Value = serde_json::from_slice(&b["sets/T-aux_a.json"]).unwrap();
    let kept: Vec<&str> = set["actions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["direction"].as_str().unwrap())
        .collect();
    let missing: Vec<&str> = ["N", "S", "E", "W"]
        .into_iter()
        .filter(|d| !kept.contains(d))
        .collect();
    let line = format!("({} whole)", missing.join(", "));
    assert_eq!(report.contains(&line), !missing.is_empty(), "{line}: {report}");
    // The stored configuration records the readmission's values.
    let config = String::from_utf8(b["config.toml"].clone()).unwrap();
    assert!(
        config.contains("[readmit]") && config.contains("share = 0.1"),
        "{config}"
    );
    // An option key turns it on; bad values are one error naming the key.
    fails_cleanly(
        &figure8(&tmp.path().join("bad"), &["--set", "readmit.share=0"]),
        "readmit.share",
    );
    fails_cleanly(
        &figure8(&tmp.path().join("bad"), &["--set", "readmit.shar=0.2"]),
        "unknown field `shar`",
    );
    fails_cleanly(
        &figure8(&tmp.path().join("bad"), &["--set", "readmit.initial_q=10"]),
        "readmit.initial_q",
    );
    assert!(!tmp.path().join("bad").exists());
}

/// Mountain car: the cars are defined by the configuration (their options
/// stored as maps/NAME.txt), O is learned, and an interrupted run resumes
/// to identical results, with one thread or two.
#[test]
fn the_mountain_car_experiment_runs_resumes_and_checks_its_cars() {
    let tmp = TempDir::new().unwrap();
    let small = [
        "--mountain-car",
        "--set",
        "runs=2",
        "--set",
        "learner.episodes=40",
        "--set",
        "checkpoint_every=20",
        "--set",
        "auxiliary_solver.learner.episodes=300",
        "--set",
        "mountain_car.own_episodes=300",
        "--set",
        "mountain_car.starts=3",
        "--set",
        "mountain_car.horizon=300",
    ];
    let run = |dir: &Path, threads: &str, extra: &[&str]| {
        let out = dir.display().to_string();
        let mut args = vec!["-q", "figure8", "--threads", threads, "-o", out.as_str()];
        args.extend_from_slice(&small);
        args.extend_from_slice(extra);
        atx(&args)
    };
    let a = tmp.path().join("a");
    ok(&run(&a, "1", &[]));
    let maps: Vec<String> = ["book", "strong", "weak"]
        .iter()
        .map(|n| fs::read_to_string(a.join(format!("maps/{n}.txt"))).unwrap())
        .collect();
    assert!(
        maps[1].contains("power = 0.0015") && maps[2].contains("power = 0.0008"),
        "{maps:?}"
    );
    let report = fs::read_to_string(a.join("REPORT.md")).unwrap();
    assert!(report.starts_with("# Figure 8 on mountain car"), "{report}");
    assert!(!report.contains("The paper's claims"));
    for curve in [
        "F", "O", "T-strong", "R-strong", "X-strong", "T-weak", "R-weak", "X-weak",
    ] {
        assert!(a.join(format!("curves/{curve}.csv")).exists(), "{curve}");
    }
    let b = tmp.path().join("b");
    ok(&run(&b, "2", &[]));
    assert_eq!(results(&a), results(&b));
    resume_without(
        &b,
        &["runs/T-weak/0001.csv", "sets/R-strong.json", "curves/F.csv"],
    );
    assert_eq!(results(&a), results(&b));
    // A car's power is checked, and named.
    let c = tmp.path().join("c");
    fails_cleanly(
        &run(&c, "1", &["--set", "mountain_car.power.weak=0.5"]),
        "mountain_car.power.weak",
    );
    fails_cleanly(
        &run(&c, "1", &["--set", "auxiliary=[\"strong\", \"fast\"]"]),
        "mountain_car.power.fast",
    );
    assert!(!c.exists());
}
