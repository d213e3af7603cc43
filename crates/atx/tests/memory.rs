//! End-to-end tests of the memory budget: every command estimates its
//! largest job before any work and refuses one over the limit in one line
//! (no file, no results directory); the limit is set with `--memory-limit`
//! or the configuration key `memory_limit`; and the state tile count is an
//! error naming its key, not a panic or an abort.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, binary, display, run_ok};

fn map(name: &str) -> String {
    display(&common::map_path(name))
}

/// An open `rows x cols` map in `dir`, the goal in its last cell.
fn open_map(dir: &Path, rows: usize, cols: usize) -> PathBuf {
    let mut text = String::new();
    for r in 0..rows {
        let mut row = ".".repeat(cols);
        if r + 1 == rows {
            row.replace_range(cols - 1.., "G");
        }
        text.push_str(&row);
        text.push('\n');
    }
    let path = dir.join(format!("open{rows}x{cols}.txt"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `atx ARGS` with its address space limited to `kib` KiB (`ulimit -v`): a
/// command that tried to allocate past it would abort.
fn atx_within(kib: usize, args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
        .arg(binary())
        .args(args)
        .output()
        .expect("sh runs")
}

/// `atx transfer` of a 600 x 600 map (within the map limits) with RTP
/// learned made a 3.78 GB allocation for the perturbed tables alone; it is
/// refused under the default limit from the map's size, before anything is
/// learned or written (run here with a 512 MiB address space: the refusal
/// allocates nothing like the tables).
#[test]
fn a_learned_rtp_run_too_large_for_the_default_limit_is_refused_before_work() {
    let tmp = TempDir::new().unwrap();
    let big = display(&open_map(tmp.path(), 600, 600));
    let out = tmp.path().join("set.json");
    let run = atx_within(
        1 << 19,
        &[
            "transfer",
            &big,
            "--method",
            "rtp",
            "--solver",
            "q-learning",
            "--trials",
            "10",
            "-o",
            &display(&out),
        ],
    );
    let line = assert_clean_failure(
        &run,
        &[
            "the auxiliary run on",
            "open600x600.txt needs about 7.3 GiB for 29 tables of 59,040,000 values and 10 fixed sets of 360,000 \
             states; the limit is 4 GiB (--memory-limit)",
        ],
    );
    assert!(!line.contains("panicked"), "{line}");
    assert!(!out.exists());
}

/// Exact RTP with 1,000 trials drew every trial's fixed set up front (about
/// 7 MB per trial on a 600 x 600 map, 7 GB in all; 1.8 GB on this 300 x
/// 300 one) and aborted, even with `--time-limit`; it now holds one trial
/// at a time, so in a 512 MiB address space it runs until the time limit
/// stops it, with that error.
#[test]
fn exact_rtp_with_many_trials_holds_one_trial_at_a_time() {
    let tmp = TempDir::new().unwrap();
    let big = display(&open_map(tmp.path(), 300, 300));
    let out = tmp.path().join("set.json");
    let run = atx_within(
        1 << 19,
        &[
            "-q",
            "transfer",
            &big,
            "--solver",
            "exact",
            "--trials",
            "1000",
            "--time-limit",
            "4",
            "-o",
            &display(&out),
        ],
    );
    assert_clean_failure(&run, &["time limit of 4 s"]);
    assert!(!out.exists());
}

/// `--memory-limit` on `transfer` and `learn`: a low limit refuses the run
/// before it starts, with the estimate and the flag; a limit that holds it
/// lets it run and changes nothing; a value that is not a size is one error
/// naming the flag.
#[test]
fn memory_limit_bounds_transfer_and_learn() {
    let tmp = TempDir::new().unwrap();
    let set = tmp.path().join("set.json");
    let set_arg = display(&set);
    let aux = map("aux_a.txt");
    let small = ["--episodes", "200", "--trials", "2"];
    for limit in ["64KiB", "65536"] {
        let mut args = vec!["transfer", &aux, "--memory-limit", limit, "-o", &set_arg];
        args.extend(small);
        let line = assert_clean_failure(
            &atx(&args),
            &["needs about", "the limit is 64 KiB (--memory-limit)"],
        );
        assert!(
            line.contains("for 13 tables of 22,468 values and 2 fixed sets of 137 states"),
            "{line}"
        );
        assert!(!set.exists());
    }
    let mut args = vec!["-q", "transfer", &aux, "-o", &set_arg];
    args.extend(small);
    run_ok(&args);
    let plain = std::fs::read(&set).unwrap();
    args.extend(["--memory-limit", "8GiB"]);
    run_ok(&args);
    assert_eq!(std::fs::read(&set).unwrap(), plain, "the limit changed the set");
    let curve = tmp.path().join("curve.csv");
    let primary = map("primary.txt");
    let learn = |extra: &[&str]| {
        let mut args = vec![
            "learn",
            primary.as_str(),
            "--episodes",
            "100",
            "--runs",
            "2",
            "-o",
        ];
        let out = display(&curve);
        args.push(&out);
        args.extend(extra);
        atx(&args)
    };
    assert_clean_failure(
        &learn(&["--memory-limit", "100KiB"]),
        &[
            "learning ",
            "primary.txt needs about",
            "the limit is 100 KiB (--memory-limit)",
        ],
    );
    assert!(!curve.exists());
    assert!(learn(&["--memory-limit", "1GiB"]).status.success());
    for bad in ["8GB", "0", "-1", "lots", "2PiB"] {
        assert_clean_failure(&learn(&["--memory-limit", bad]), &["--memory-limit: "]);
        let mut args = vec!["transfer", &aux, "--memory-limit", bad, "-o", &set_arg];
        args.extend(small);
        assert_clean_failure(&atx(&args), &["--memory-limit: "]);
    }
    assert_clean_failure(
        &learn(&["--set", "memory_limit=1GiB"]),
        &["--set memory_limit: give the limit with --memory-limit"],
    );
}

/// The continuous experiment with a state tile width so fine that its
/// tiles pass 2^32 panicked (the count wrapped in `u32`) or aborted on a
/// 76 TB allocation, after creating the results directory; both are one
/// error naming `learner.state_tile_width`, and no directory.
#[test]
fn a_state_tiling_beyond_32_bit_tiles_is_an_error_naming_its_key() {
    let tmp = TempDir::new().unwrap();
    let out = tmp.path().join("results");
    for (tilings, width) in [("1", "0.0001983642578125"), ("64", "1e-4")] {
        let run = atx([
            "figure8",
            "--continuous",
            "--quick",
            "--set",
            &format!("learner.state_tilings={tilings}"),
            "--set",
            &format!("learner.state_tile_width={width}"),
            "-o",
            &display(&out),
        ]);
        assert_clean_failure(
            &run,
            &[
                "invalid parameter `learner.state_tile_width`",
                "the limit is 4294967295",
            ],
        );
        assert!(!out.exists(), "{tilings} x {width} left {}", out.display());
    }
    let run = atx([
        "figure8",
        "--continuous",
        "--quick",
        "--set",
        "learner.state_tilings=65",
        "-o",
        &display(&out),
    ]);
    let line = assert_clean_failure(&run, &["`learner.state_tilings`: must be 1 to 64, found 65"]);
    assert!(!line.contains("`learner.tilings`"), "{line}");
    assert!(!out.exists());
}

/// `figure8` and `sweep` take the configuration key `memory_limit`: a low
/// one refuses the experiment (its largest job named) before any results
/// or sweep directory exists; a bad one is a configuration error naming the
/// key.
#[test]
fn memory_limit_bounds_figure8_and_sweep_before_any_directory_exists() {
    let tmp = TempDir::new().unwrap();
    let out = tmp.path().join("results");
    for domain in [
        None,
        Some("--continuous"),
        Some("--mountain-car"),
        Some("--continuous-actions"),
    ] {
        let mut args = vec!["figure8", "--quick", "--set", "memory_limit=16KiB", "-o"];
        let dir = display(&out);
        args.push(&dir);
        args.extend(domain);
        assert_clean_failure(
            &atx(&args),
            &["needs about", "the limit is 16 KiB (memory_limit)"],
        );
        assert!(!out.exists(), "{domain:?}");
    }
    let line = assert_clean_failure(
        &atx([
            "figure8",
            "--quick",
            "--set",
            "readmit=true",
            "--set",
            "memory_limit=1KiB",
            "-o",
            &display(&out),
        ]),
        &["the limit is 1 KiB (memory_limit)"],
    );
    assert!(line.contains("needs about"), "{line}");
    for bad in ["\"8GB\"", "0", "true", "\"2PiB\""] {
        assert_clean_failure(
            &atx([
                "figure8",
                "--quick",
                "--set",
                &format!("memory_limit={bad}"),
                "-o",
                &display(&out),
            ]),
            &["memory_limit: "],
        );
        assert!(!out.exists());
    }
    let sweep = tmp.path().join("sweep");
    assert_clean_failure(
        &atx([
            "sweep",
            "--quick",
            "--grid",
            "rtp.phi=0.1,0.2",
            "--set",
            "memory_limit=1MiB",
            "-o",
            &display(&sweep),
        ]),
        &[
            "cell 00-rtp.phi=0.1: ",
            "needs about",
            "the limit is 1 MiB (memory_limit)",
        ],
    );
    assert!(!sweep.exists());
}

/// A results directory stores `memory_limit` only when it differs from the
/// default, reads it back on `--resume`, and computes the same results.
#[test]
fn the_stored_configuration_keeps_memory_limit_only_when_set() {
    let tmp = TempDir::new().unwrap();
    let small = [
        "--quick",
        "--set",
        "runs=2",
        "--set",
        "learner.episodes=200",
        "--set",
        "auxiliary_solver.learner.episodes=2000",
    ];
    let run = |dir: &Path, extra: &[&str]| {
        let mut args = vec!["-q", "figure8", "--threads", "2", "-o"];
        let d = display(dir);
        args.push(&d);
        args.extend(small);
        args.extend(extra);
        run_ok(&args);
    };
    let plain = tmp.path().join("plain");
    let raised = tmp.path().join("raised");
    run(&plain, &[]);
    run(&raised, &["--set", "memory_limit=8GiB"]);
    let config = |dir: &Path| std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(!config(&plain).contains("memory_limit"), "{}", config(&plain));
    assert!(
        config(&raised).contains("memory_limit = \"8 GiB\""),
        "{}",
        config(&raised)
    );
    run_ok(["-q", "figure8", "--resume", &display(&raised)]);
    for file in ["summary.json", "runs/F/0000.csv", "sets/T-aux_a.json"] {
        assert_eq!(
            std::fs::read(plain.join(file)).unwrap(),
            std::fs::read(raised.join(file)).unwrap(),
            "{file}"
        );
    }
}
