//! End-to-end tests of `atx sweep`: a cell that reuses another cell's
//! auxiliary solutions is byte-identical to a standalone `atx figure8` of
//! its configuration; shards sharing a directory give the same cells as one
//! process; bad grids fail cleanly and write nothing.

use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, display, run_ok, tree};

/// Small cells: 2 runs of 200 episodes, auxiliary tasks learned in 2,000
/// episodes (so reuse has something to save).
const SMALL: &[&str] = &[
    "--set",
    "runs=2",
    "--set",
    "learner.episodes=200",
    "--set",
    "checkpoint_every=100",
    "--set",
    "auxiliary_solver.learner.episodes=2000",
];

fn sweep(out: &str, extra: &[&str]) -> String {
    let mut args = vec!["-q", "sweep", "-o", out, "--threads", "2"];
    args.extend(SMALL);
    args.extend(extra);
    run_ok(args)
}

#[test]
fn a_cell_that_reuses_auxiliary_solutions_equals_a_standalone_run() {
    let dir = TempDir::new().unwrap();
    let out = display(&dir.path().join("sweep"));
    sweep(&out, &["--grid", "learner.tile_width=0.05,0.08", "--json"]);
    let timings = |i: usize| {
        let text = std::fs::read_to_string(dir.path().join(format!("sweep/timings/{i}.json"))).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()["auxiliary"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!((timings(0), timings(1)), ("solved".into(), "reused".into()));
    let alone = display(&dir.path().join("alone"));
    let mut args = vec!["-q", "figure8", "-o", &alone, "--threads", "1"];
    args.extend(SMALL);
    args.extend(["--set", "learner.tile_width=0.08"]);
    run_ok(args);
    let cell = tree(&dir.path().join("sweep/cells/01-learner.tile_width=0.08"));
    let standalone = tree(&dir.path().join("alone"));
    assert_eq!(
        cell.keys().collect::<Vec<_>>(),
        standalone.keys().collect::<Vec<_>>()
    );
    for (file, bytes) in &cell {
        assert!(
            bytes == &standalone[file],
            "{file} differs from the standalone run"
        );
    }
    let summary = std::fs::read_to_string(dir.path().join("sweep/SUMMARY.md")).unwrap();
    assert!(
        summary.contains("1 cell(s) solved their auxiliary tasks, 1 reused"),
        "{summary}"
    );
}

#[test]
fn shards_sharing_a_directory_give_the_cells_of_one_process() {
    let dir = TempDir::new().unwrap();
    let grid = ["--grid", "rtp.phi=0.1,0.2", "--grid", "learner.alpha=0.1,0.2"];
    let one = display(&dir.path().join("one"));
    sweep(&one, &grid);
    let shared = display(&dir.path().join("shared"));
    for shard in ["0/3", "1/3", "2/3"] {
        let mut extra = grid.to_vec();
        extra.extend(["--shard", shard]);
        sweep(&shared, &extra);
    }
    // Every cell is done; running again only writes the summary.
    let again = sweep(&shared, &grid);
    assert!(again.contains("sweep of 4 cells"), "{again}");
    let (a, b) = (
        tree(&dir.path().join("one/cells")),
        tree(&dir.path().join("shared/cells")),
    );
    assert_eq!(a, b, "sharded cells differ from one process's");
    for file in ["summary.json", "heatmap.svg"] {
        let read = |d: &str| std::fs::read(dir.path().join(d).join(file)).unwrap();
        // summary.json holds timings, which differ; compare without them.
        if file == "summary.json" {
            let strip = |bytes: Vec<u8>| {
                let mut doc: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                for cell in doc["cells"].as_array_mut().unwrap() {
                    cell["timing"] = serde_json::Value::Null;
                }
                doc
            };
            assert_eq!(strip(read("one")), strip(read("shared")));
        } else {
            assert_eq!(read("one"), read("shared"));
        }
    }
}

#[test]
fn bad_grids_fail_cleanly_and_write_nothing() {
    let dir = TempDir::new().unwrap();
    // A million cells: refused before any is planned.
    let values = |key: &str| {
        let list: Vec<String> = (1..=1000).map(|i| format!("{}", i as f64 / 1000.0)).collect();
        format!("{key}={}", list.join(","))
    };
    let (wide, wide_too) = (values("--grid=rtp.phi"), values("--grid=learner.alpha"));
    let target = dir.path().join("out");
    let out = display(&target);
    let cases: &[(&[&str], &[&str])] = &[
        (&[], &["no grid"]),
        (&["--grid", "rtp.psi=0.1,0.2"], &["rtp.psi"]),
        (&["--grid", "rtp.phi="], &["rtp.phi", "empty"]),
        (&["--grid", "rtp.phi=abc,0.1"], &["rtp.phi", "invalid type"]),
        (&["--grid", "rtp.phi=0.1,1.5"], &["rtp.phi"]),
        (
            &["--grid", "primary=\"a.txt\",\"b.txt\""],
            &["primary", "cannot be swept"],
        ),
        (&["--grid", "learner=1,2"], &["learner"]),
        (&["--grid", "rtp.phi=0.1,0.1"], &["rtp.phi", "twice"]),
        // The same value in two spellings is the same cell.
        (
            &["--grid", "rtp.phi=0.1,0.10"],
            &["rtp.phi=0.10", "same configuration"],
        ),
        (&[&wide, &wide_too], &["1000000 cells", "limit is 10000"]),
        (&["--grid", "runs=2,3"], &["runs", "also set"]),
        (&["--grid", "rtp.phi"], &["KEY=V1,V2"]),
    ];
    for (extra, mentions) in cases {
        let mut args = vec!["sweep", "-o", out.as_str()];
        args.extend(SMALL);
        args.extend(*extra);
        let line = assert_clean_failure(&atx(&args), mentions);
        assert!(!target.exists(), "{extra:?} created {out} ({line})");
    }
}

/// A value of 301 digits gives a cell directory whose name the file
/// system takes (the name is cut after the index and 120 bytes).
#[test]
fn a_long_value_gives_a_usable_cell_directory() {
    let dir = TempDir::new().unwrap();
    let out = display(&dir.path().join("sweep"));
    let long = format!("rtp.phi=0.1,0.{}1", "0".repeat(298));
    sweep(&out, &["--grid", &long]);
    let names: Vec<String> = std::fs::read_dir(dir.path().join("sweep/cells"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names.iter().all(|n| n.len() <= 3 + 120), "{names:?}");
    assert!(dir.path().join("sweep/SUMMARY.md").is_file());
}

/// Shards started at the same moment into a new directory: each finds the
/// other's sweep.toml (or its temporary file) and goes on, never "not
/// empty".
#[test]
fn shards_started_together_into_a_new_directory_all_run() {
    let dir = TempDir::new().unwrap();
    // The moment another shard is publishing sweep.toml.
    let publishing = dir.path().join("publishing");
    std::fs::create_dir(&publishing).unwrap();
    std::fs::write(publishing.join(".sweep.toml.x1y2z3"), "").unwrap();
    sweep(&display(&publishing), &["--grid", "rtp.phi=0.1,0.2"]);
    for trial in 0..4 {
        let out = display(&dir.path().join(format!("race{trial}")));
        let children: Vec<_> = ["0/2", "1/2"]
            .iter()
            .map(|shard| {
                let mut args = vec!["-q", "sweep", "-o", &out, "--threads", "1", "--shard", shard];
                args.extend(SMALL);
                args.extend(["--grid", "rtp.phi=0.1,0.2"]);
                std::process::Command::new(common::binary())
                    .args(&args)
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            let output = child.wait_with_output().unwrap();
            assert!(
                output.status.success(),
                "trial {trial}: {}",
                common::text(&output.stderr)
            );
        }
    }
}

/// A continuous-action sweep over the width of the sets: every cell gets
/// the sets that a standalone run of its configuration gets (the width
/// changes them, so no cell may take another's).
#[test]
fn continuous_action_cells_never_take_sets_of_another_width() {
    let dir = TempDir::new().unwrap();
    let file = dir.path().join("sweep.toml");
    let base = display(&common::repo().join("experiments/figure8-continuous-actions.toml"));
    std::fs::write(
        &file,
        format!(
            "config = {base:?}\n[set]\nruns = 2\n\"learner.episodes\" = 200\ncheckpoint_every = 100\n\
             [grid]\n\"continuous_actions.width\" = [0.01, 0.05]\n"
        ),
    )
    .unwrap();
    let out = display(&dir.path().join("sweep"));
    run_ok(["-q", "sweep", "--config", &display(&file), "-o", &out]);
    let alone = display(&dir.path().join("alone"));
    run_ok([
        "-q",
        "figure8",
        "--continuous-actions",
        "--set",
        "runs=2",
        "--set",
        "learner.episodes=200",
        "--set",
        "checkpoint_every=100",
        "--set",
        "continuous_actions.width=0.05",
        "-o",
        &alone,
    ]);
    let cell = tree(
        &dir.path()
            .join("sweep/cells/01-continuous_actions.width=0.05/sets"),
    );
    let standalone = tree(&dir.path().join("alone/sets"));
    assert_eq!(cell, standalone);
    let other = tree(
        &dir.path()
            .join("sweep/cells/00-continuous_actions.width=0.01/sets"),
    );
    assert_ne!(cell["T-aux_a.json"], other["T-aux_a.json"]);
}

/// A donor cell's set that no longer matches its manifest line (edited
/// after the cell ran) is not copied: the next cell solves its own, and
/// says why on one line.
#[test]
fn an_edited_set_is_never_reused() {
    let dir = TempDir::new().unwrap();
    let out = display(&dir.path().join("sweep"));
    sweep(&out, &["--grid", "significance=0.01,0.05"]);
    let cells = dir.path().join("sweep/cells");
    let donor = cells.join("00-significance=0.01/sets/T-aux_a.json");
    let pristine = std::fs::read(cells.join("01-significance=0.05/sets/T-aux_a.json")).unwrap();
    assert_eq!(
        std::fs::read(&donor).unwrap(),
        pristine,
        "the second cell reused the first's set"
    );
    let text = std::fs::read_to_string(&donor).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let first = doc["actions"][0].clone();
    doc["actions"] = serde_json::json!([first]);
    std::fs::write(&donor, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    std::fs::remove_dir_all(cells.join("01-significance=0.05")).unwrap();
    let mut args = vec![
        "sweep",
        "-o",
        &out,
        "--threads",
        "2",
        "--grid",
        "significance=0.01,0.05",
    ];
    args.extend(SMALL);
    let output = atx(&args);
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let notes: Vec<&str> = stderr.lines().filter(|l| l.contains("not reusing")).collect();
    assert_eq!(notes.len(), 1, "{stderr}");
    assert!(
        notes[0].contains("sets/T-aux_a.json") && notes[0].contains("does not match"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(cells.join("01-significance=0.05/sets/T-aux_a.json")).unwrap(),
        pristine
    );
}
