//! End-to-end tests of hardening: outputs never damage what is not ours,
//! bad input never panics, failures leave nothing behind, results
//! directories detect damage and edits, and first-use output says what a
//! run shows. `ATX_TEST_BINARY=/path/to/old/atx` runs them on another build.

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use serde_json::Value;
use tempfile::TempDir;

mod common;

use common::{assert_clean_failure, atx, binary, display, map_path, repo, run_ok, text, tree};

/// 3 runs of 300 episodes, auxiliary tasks solved exactly: about a second.
const TINY: &[&str] = &[
    "--set",
    "runs=3",
    "--set",
    "learner.episodes=300",
    "--set",
    "checkpoint_every=100",
    "--set",
    "auxiliary_solver.solver=\"exact\"",
];

/// `atx` run in `dir` with extra environment.
fn atx_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut command = Command::new(binary());
    command.args(args).current_dir(dir);
    for (k, v) in env {
        command.env(k, v);
    }
    command.output().expect("atx runs")
}

fn figure8(out: &Path, extra: &[&str]) -> Output {
    let o = display(out);
    let mut args = vec!["figure8", "-o", o.as_str()];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    atx_in(&repo(), &args, &[])
}

fn ok(output: &Output) -> String {
    assert!(
        output.status.success(),
        "atx failed ({:?}): {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    text(&output.stdout)
}

#[cfg(unix)]
fn mode(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    fs::metadata(path).unwrap().permissions().mode() & 0o777
}

fn mkfifo(path: &Path) -> bool {
    Command::new("mkfifo")
        .arg(path)
        .status()
        .is_ok_and(|s| s.success())
}

/// A character device like /dev/null, where we may make one (root).
fn mknod_null(path: &Path) -> bool {
    Command::new("mknod")
        .arg(path)
        .args(["c", "1", "3"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

// ------------------------------------------------------------- 1. -o

#[cfg(unix)]
#[test]
fn outputs_refuse_devices_fifos_and_directories() {
    let tmp = TempDir::new().unwrap();
    let fifo = tmp.path().join("fifo");
    assert!(mkfifo(&fifo), "mkfifo works here");
    let dev = tmp.path().join("mynull");
    let have_dev = mknod_null(&dev);
    let dir = tmp.path().join("adir");
    fs::create_dir(&dir).unwrap();
    let aux = display(&map_path("aux_a.txt"));
    let primary = display(&map_path("primary.txt"));
    let mut targets = vec![fifo.clone(), dir.clone()];
    if have_dev {
        targets.push(dev.clone());
    }
    for target in &targets {
        let t = display(target);
        let commands: Vec<Vec<&str>> = vec![
            vec!["export", &aux, "-o", &t],
            vec![
                "transfer", &aux, "--method", "regular", "--solver", "exact", "-o", &t,
            ],
            vec!["learn", &primary, "--episodes", "100", "--runs", "1", "-o", &t],
            vec!["solve", &aux, "--svg", &t],
            vec!["solve", &aux, "--png", &t],
        ];
        for args in commands {
            let out = atx(&args);
            assert_clean_failure(&out, &["not a regular file"]);
        }
    }
    use std::os::unix::fs::FileTypeExt;
    assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    if have_dev {
        assert!(fs::symlink_metadata(&dev).unwrap().file_type().is_char_device());
    }
    assert!(dir.is_dir() && fs::read_dir(&dir).unwrap().next().is_none());
}

#[cfg(unix)]
#[test]
fn outputs_follow_symlinks_honour_the_umask_and_keep_modes() {
    let tmp = TempDir::new().unwrap();
    let aux = display(&map_path("aux_a.txt"));
    // Through a link: the target is replaced, the link stays.
    let target = tmp.path().join("real.json");
    fs::write(&target, "old").unwrap();
    let link = tmp.path().join("link.json");
    std::os::unix::fs::symlink("real.json", &link).unwrap();
    run_ok(["export", aux.as_str(), "-o", display(&link).as_str()]);
    assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert!(fs::read_to_string(&target).unwrap().starts_with('{'));
    // New files get 0666 less the umask.
    let fresh = tmp.path().join("fresh.json");
    let script = format!(
        "umask 022; exec '{}' export '{aux}' -o '{}'",
        binary(),
        display(&fresh)
    );
    assert!(
        Command::new("sh")
            .args(["-c", &script])
            .status()
            .unwrap()
            .success()
    );
    assert_eq!(mode(&fresh), 0o644);
    let script = format!(
        "umask 022; exec '{}' transfer '{aux}' --method regular --solver exact -o '{}'",
        binary(),
        display(&tmp.path().join("set.json"))
    );
    assert!(
        Command::new("sh")
            .args(["-c", &script])
            .output()
            .unwrap()
            .status
            .success()
    );
    assert_eq!(mode(&tmp.path().join("set.json")), 0o644);
    // An existing file keeps its mode.
    use std::os::unix::fs::PermissionsExt;
    fs::set_permissions(&fresh, fs::Permissions::from_mode(0o640)).unwrap();
    run_ok(["export", aux.as_str(), "-o", display(&fresh).as_str()]);
    assert_eq!(mode(&fresh), 0o640);
    // A figure8 results directory is readable by others under umask 022.
    let results = tmp.path().join("f8");
    let mut args = vec!["figure8".to_string(), "-o".to_string(), display(&results)];
    args.extend(TINY.iter().map(|s| s.to_string()));
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    let script = format!("umask 022; exec '{}' {}", binary(), quoted.join(" "));
    let out = Command::new("sh")
        .args(["-c", &script])
        .current_dir(repo())
        .output()
        .unwrap();
    ok(&out);
    for file in [
        "REPORT.md",
        "curves/F.csv",
        "runs/F/0000.csv",
        "sets/O.json",
        "summary.json",
    ] {
        assert_eq!(mode(&results.join(file)), 0o644, "{file}");
    }
}

#[test]
fn dash_means_standard_output() {
    let tmp = TempDir::new().unwrap();
    let aux = display(&map_path("aux_a.txt"));
    let out = atx_in(tmp.path(), &["export", &aux, "-o", "-"], &[]);
    let doc: Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(doc["format"], "action-transfer-mdp/1");
    let out = atx_in(
        tmp.path(),
        &[
            "transfer", &aux, "--method", "regular", "--solver", "exact", "-o", "-",
        ],
        &[],
    );
    let doc: Value = serde_json::from_str(&ok(&out)).unwrap();
    assert!(doc["size"].as_u64().unwrap() > 0);
    assert!(!tmp.path().join("-").exists(), "no file named -");
}

// ------------------------------------------------- 2. JSON MDP sizes

fn grid_doc(rows: &str, cols: &str) -> String {
    format!(
        r#"{{"gamma": 0.9, "actions": [{{"label": "a"}}],
  "transitions": [[[[0, 1.0]]]], "rewards": [[0.0]],
  "states": [{{"row": 0, "col": 0, "kind": "empty"}}],
  "grid": {{"rows": {rows}, "cols": {cols}}}}}"#
    )
}

#[test]
fn huge_grids_and_rewards_fail_cleanly() {
    let tmp = TempDir::new().unwrap();
    for (i, (rows, cols)) in [
        ("4294967296", "4294967296"),
        ("4294967297", "4294967295"),
        ("100000", "100000"),
    ]
    .iter()
    .enumerate()
    {
        let path = tmp.path().join(format!("grid{i}.json"));
        fs::write(&path, grid_doc(rows, cols)).unwrap();
        let p = display(&path);
        assert_clean_failure(&atx(["solve", p.as_str()]), &[&p, "limit"]);
    }
    // A reward of 1e308 makes the values infinite: refused up front.
    let exported = run_ok(["export", display(&map_path("aux_a.txt")).as_str()]);
    let mut doc: Value = serde_json::from_str(&exported).unwrap();
    doc["structure"]["r"][0][0] = 1e308.into();
    doc.as_object_mut().unwrap().remove("transitions");
    doc.as_object_mut().unwrap().remove("rewards");
    let big = tmp.path().join("big.json");
    fs::write(&big, doc.to_string()).unwrap();
    let b = display(&big);
    let primary = display(&map_path("primary.txt"));
    assert_clean_failure(&atx(["solve", b.as_str()]), &[&b, "1 - gamma"]);
    assert_clean_failure(&atx(["bound", primary.as_str(), b.as_str()]), &[&b, "limit"]);
    let out = tmp.path().join("c.csv");
    let o = display(&out);
    assert_clean_failure(
        &atx([
            "learn",
            b.as_str(),
            "--episodes",
            "10",
            "--runs",
            "1",
            "-o",
            o.as_str(),
        ]),
        &[&b],
    );
    assert!(!out.exists());
    // The sparse form too.
    let sparse = tmp.path().join("sparse.json");
    fs::write(
        &sparse,
        r#"{"gamma": 0.95, "actions": [{"label": "a"}], "transitions": [[[[0, 1.0]]]], "rewards": [[1e308]]}"#,
    )
    .unwrap();
    let s = display(&sparse);
    assert_clean_failure(&atx(["solve", s.as_str()]), &[&s, "limit"]);
}

// ------------------------------------- 3, 5, 9. results directories

/// The shipped config with absolute map paths, written to `dir`, with
/// `primary` as the primary map.
fn config_with_primary(dir: &Path, primary: &Path) -> PathBuf {
    let maps = format!("{}/maps/", repo().display());
    let shipped = fs::read_to_string(repo().join("experiments/figure8.toml"))
        .unwrap()
        .replace("../maps/", &maps)
        .replace(&format!("{maps}primary.txt"), &display(primary));
    let path = dir.join("config.toml");
    fs::write(&path, shipped).unwrap();
    path
}

#[test]
fn a_primary_named_like_an_auxiliary_map_is_stored_apart() {
    let tmp = TempDir::new().unwrap();
    let alt = tmp.path().join("alt");
    fs::create_dir(&alt).unwrap();
    let primary = alt.join("aux_a.txt");
    fs::copy(map_path("primary.txt"), &primary).unwrap();
    let config = config_with_primary(tmp.path(), &primary);
    let c = display(&config);
    let reference = tmp.path().join("reference");
    ok(&figure8(&reference, &["--config", &c]));
    let stored = fs::read_to_string(reference.join("config.toml")).unwrap();
    let stored: toml::Table = stored.parse().unwrap();
    let stored_primary = stored["primary"].as_str().unwrap().to_string();
    let stored_aux: Vec<&str> = stored["auxiliary"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(!stored_aux.contains(&stored_primary.as_str()), "{stored_primary}");
    assert_eq!(
        fs::read(reference.join(&stored_primary)).unwrap(),
        fs::read(map_path("primary.txt")).unwrap()
    );
    assert_eq!(
        fs::read(reference.join("maps/aux_a.txt")).unwrap(),
        fs::read(map_path("aux_a.txt")).unwrap()
    );
    let report = fs::read_to_string(reference.join("REPORT.md")).unwrap();
    assert!(report.contains("**0.8089**"), "the primary's optimum");
    // Resuming after a lost run gives the same results.
    let resumed = tmp.path().join("resumed");
    ok(&figure8(&resumed, &["--config", &c]));
    fs::remove_file(resumed.join("runs/T-aux_a/0001.csv")).unwrap();
    ok(&atx_in(
        &repo(),
        &["figure8", "--resume", &display(&resumed)],
        &[],
    ));
    assert_eq!(tree(&resumed), tree(&reference));
}

#[test]
fn damaged_run_files_are_recomputed_and_edited_inputs_refused() {
    let tmp = TempDir::new().unwrap();
    let reference = tmp.path().join("reference");
    ok(&figure8(&reference, &[]));
    assert!(reference.join("manifest.sha256").is_file());
    let dir = tmp.path().join("damaged");
    ok(&figure8(&dir, &[]));
    let run = |name: &str| dir.join("runs").join(name);
    let full = fs::read_to_string(run("F/0000.csv")).unwrap();
    fs::write(run("F/0000.csv"), &full[..full.len() / 2]).unwrap();
    fs::write(run("O/0001.csv"), "").unwrap();
    fs::write(run("T-aux_a/0002.csv"), b"episode,value\n0,\xff\xfe\n").unwrap();
    let edited = fs::read_to_string(run("R-aux_b/0000.csv")).unwrap();
    let last = edited.lines().last().unwrap().to_string();
    let changed = last.replacen(',', ",9", 1);
    fs::write(run("R-aux_b/0000.csv"), edited.replace(&last, &changed)).unwrap();
    let d = display(&dir);
    let out = atx_in(&repo(), &["figure8", "--resume", &d], &[]);
    ok(&out);
    let stderr = text(&out.stderr);
    assert!(stderr.contains("recomputing 4 damaged files"), "{stderr}");
    for name in ["F/0000.csv", "O/0001.csv", "T-aux_a/0002.csv", "R-aux_b/0000.csv"] {
        assert!(stderr.contains(name), "{name} not named: {stderr}");
    }
    assert_eq!(tree(&dir), tree(&reference));

    // Edited inputs and sets are errors naming the file.
    let map = dir.join("maps/aux_b.txt");
    let original = fs::read_to_string(&map).unwrap();
    fs::write(&map, original.replacen('.', "#", 1)).unwrap();
    let out = atx_in(&repo(), &["figure8", "--resume", &d], &[]);
    assert_clean_failure(&out, &["maps/aux_b.txt", "changed"]);
    fs::write(&map, &original).unwrap();
    let set = dir.join("sets/O.json");
    let original = fs::read_to_string(&set).unwrap();
    let mut doc: Value = serde_json::from_str(&original).unwrap();
    doc["actions"][0]["relevance"] = 0.5.into();
    fs::write(&set, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    let out = atx_in(&repo(), &["figure8", "--resume", &d], &[]);
    assert_clean_failure(&out, &["sets/O.json", "changed"]);
    fs::write(&set, &original).unwrap();
    ok(&atx_in(&repo(), &["figure8", "--resume", &d], &[]));
    assert_eq!(tree(&dir), tree(&reference));
}

/// `command.output()` for a binary this test has just written: while another
/// test thread forks a child, the child holds the copy's write descriptor
/// open until it execs, and running the copy in that window fails with
/// ETXTBSY ("text file busy"), so that error is waited out.
fn output_of_fresh_binary(command: &mut Command) -> Output {
    for _ in 0..100 {
        match command.output() {
            Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            result => return result.unwrap(),
        }
    }
    command.output().unwrap()
}

#[test]
fn the_shipped_config_file_is_the_config_and_the_builtin_copy_a_fallback() {
    let tmp = TempDir::new().unwrap();
    // A copy of the repository's experiments/ and maps/ with phi = 5.
    let copy = tmp.path().join("copy");
    fs::create_dir_all(copy.join("experiments")).unwrap();
    fs::create_dir_all(copy.join("maps")).unwrap();
    for name in ["primary", "aux_a", "aux_b", "aux_c", "aux_d"] {
        fs::copy(
            map_path(&format!("{name}.txt")),
            copy.join(format!("maps/{name}.txt")),
        )
        .unwrap();
    }
    let shipped = fs::read_to_string(repo().join("experiments/figure8.toml")).unwrap();
    let edited = shipped.replace("phi = 0.1", "phi = 5.0");
    assert_ne!(edited, shipped);
    fs::write(copy.join("experiments/figure8.toml"), &edited).unwrap();
    let sub = copy.join("maps");
    let out = atx_in(&sub, &["figure8", "--quick", "-o", "q"], &[]);
    assert_clean_failure(&out, &["experiments/figure8.toml", "phi"]);
    assert!(!sub.join("q").exists());
    // With the file fixed, it runs from a subdirectory and says which config it used.
    fs::write(copy.join("experiments/figure8.toml"), &shipped).unwrap();
    let mut args = vec!["figure8", "-o", "r"];
    args.extend_from_slice(TINY);
    let out = atx_in(&sub, &args, &[]);
    ok(&out);
    let stderr = text(&out.stderr);
    assert!(stderr.contains("copy/experiments/figure8.toml"), "{stderr}");
    // A binary outside any repository, run outside one, uses its built-in copy.
    let bin = tmp.path().join("bin");
    fs::create_dir(&bin).unwrap();
    fs::copy(binary(), bin.join("atx")).unwrap();
    let empty = tmp.path().join("empty");
    fs::create_dir(&empty).unwrap();
    let out = output_of_fresh_binary(Command::new(bin.join("atx")).args(&args).current_dir(&empty));
    ok(&out);
    assert!(
        text(&out.stderr).contains("built-in copy"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(
        fs::read(empty.join("r/REPORT.md")).unwrap(),
        fs::read(sub.join("r/REPORT.md")).unwrap()
    );
}

// ---------------------------------------------------- 4. stdout

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_device_is_one_error() {
    let primary = display(&map_path("primary.txt"));
    for args in [
        vec!["export", primary.as_str()],
        vec!["solve", primary.as_str(), "--render"],
    ] {
        let mut child = Command::new(binary())
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut head = [0u8; 10];
        child.stdout.take().unwrap().read_exact(&mut head).unwrap();
        // The reader is gone now.
        let out = child.wait_with_output().unwrap();
        let stderr = text(&out.stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(out.status.success(), "{:?}: {stderr}", out.status);
        assert!(stderr.is_empty(), "{stderr}");
    }
    if Path::new("/dev/full").exists() {
        let full = fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let out = Command::new(binary())
            .args(["solve", primary.as_str()])
            .stdout(full)
            .output()
            .unwrap();
        let stderr = text(&out.stderr);
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!out.status.success());
        assert_ne!(out.status.code(), Some(101));
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("error: ") && stderr.contains("standard output"),
            "{stderr}"
        );
    }
}

// ---------------------------------------- 6. failures leave nothing

#[test]
fn failed_merges_and_runs_leave_nothing_behind() {
    let tmp = TempDir::new().unwrap();
    let shard = |i: usize, n: usize| {
        let dir = tmp.path().join(format!("s{i}of{n}"));
        ok(&figure8(&dir, &["--shard", &format!("{i}/{n}")]));
        display(&dir)
    };
    let (a, b, c) = (shard(0, 3), shard(1, 3), shard(2, 3));
    let other = shard(1, 2);
    let m = display(&tmp.path().join("m"));
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec![a.as_str(), b.as_str()], "2/3"),
        (vec![a.as_str(), b.as_str(), b.as_str(), c.as_str()], "twice"),
        (vec![a.as_str(), other.as_str(), c.as_str()], "1/2"),
    ];
    for (shards, mention) in cases {
        let mut args = vec!["merge"];
        args.extend(shards);
        args.extend(["-o", m.as_str()]);
        assert_clean_failure(&atx(&args), &[mention]);
        assert!(!Path::new(&m).exists(), "merge left {m} behind");
    }
    let mut args = vec!["merge", a.as_str(), b.as_str(), c.as_str(), "-o", m.as_str()];
    ok(&atx(&args));
    let whole = tmp.path().join("whole");
    ok(&figure8(&whole, &[]));
    assert_eq!(tree(Path::new(&m)), tree(&whole));
    // A damaged shard is refused, naming the file.
    fs::write(Path::new(&b).join("runs/F/0001.csv"), "").unwrap();
    let m2 = display(&tmp.path().join("m2"));
    args[5] = m2.as_str();
    assert_clean_failure(&atx(&args), &["runs/F/0001.csv", "damaged"]);
    assert!(!Path::new(&m2).exists());

    let d = tmp.path().join("D");
    let out = atx_in(
        &repo(),
        &["figure8", "--quick", "--threads", "0", "-o", &display(&d)],
        &[],
    );
    assert_clean_failure(&out, &["--threads"]);
    assert!(!d.exists());

    let svg = tmp.path().join("a.svg");
    let blocked = tmp.path().join("plain");
    fs::write(&blocked, "x").unwrap();
    let aux = display(&map_path("aux_a.txt"));
    for png in [blocked.join("x.png"), PathBuf::from("/proc/x.png")] {
        let out = atx([
            "solve",
            aux.as_str(),
            "--svg",
            &display(&svg),
            "--png",
            &display(&png),
        ]);
        assert_clean_failure(&out, &["x.png"]);
        assert!(!svg.exists(), "the SVG of a failed solve is left");
    }
}

// ---------------------------------------------------- 8. limits

#[test]
fn sizes_beyond_the_limits_are_refused_at_once() {
    let tmp = TempDir::new().unwrap();
    let d = tmp.path().join("f8");
    let started = std::time::Instant::now();
    let out = atx_in(
        &repo(),
        &["figure8", "-o", &display(&d), "--set", "runs=1000000000000"],
        &[],
    );
    assert_clean_failure(&out, &["runs", "limit"]);
    assert!(!d.exists());
    let primary = display(&map_path("primary.txt"));
    let o = display(&tmp.path().join("c.csv"));
    for threads in ["10000", "257"] {
        let out = atx(["learn", primary.as_str(), "--threads", threads, "-o", o.as_str()]);
        assert_clean_failure(&out, &["--threads", "256"]);
    }
    let out = atx([
        "learn",
        primary.as_str(),
        "--runs",
        "1000000000",
        "-o",
        o.as_str(),
    ]);
    assert_clean_failure(&out, &["--runs", "limit"]);
    assert!(started.elapsed().as_secs() < 20);
}

// ---------------------------------------------------- 10. smaller

#[test]
fn smaller_input_defects() {
    let tmp = TempDir::new().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = tmp.path().join(name);
        fs::write(&path, bytes).unwrap();
        display(&path)
    };
    // Non-UTF-8 maps: line and column.
    let bad = write("bad.txt", b"..G\n.\xff.\n");
    assert_clean_failure(&atx(["solve", bad.as_str()]), &[&format!("{bad}:2:2:"), "UTF-8"]);
    // A BOM is accepted, on maps and JSON.
    let bom = write("bom.txt", "\u{feff}..G\n...\n".as_bytes());
    run_ok(["solve", bom.as_str()]);
    let exported = run_ok(["export", display(&map_path("aux_a.txt")).as_str()]);
    let bom_json = write("bom.json", format!("\u{feff}{exported}").as_bytes());
    run_ok(["solve", bom_json.as_str()]);
    // A JSON array is JSON, not a map.
    let array = write("array.json", b"[1, 2]");
    let line = assert_clean_failure(&atx(["solve", array.as_str()]), &[&array]);
    assert!(!line.contains("unknown character"), "{line}");
    // An empty transition row says so.
    let empty = write(
        "empty.json",
        br#"{"gamma": 0.9, "actions": [{"label": "a"}], "transitions": [[[]]], "rewards": [[0.0]]}"#,
    );
    let line = assert_clean_failure(&atx(["solve", empty.as_str()]), &["no successors"]);
    assert!(!line.contains("-0"), "{line}");
    // --resume with another -o; observed values with the exact solver.
    let d = display(&tmp.path().join("d"));
    let out = atx(["figure8", "--resume", d.as_str(), "-o", "/tmp/other"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("--output") || text(&out.stderr).contains("-o"));
    let aux = display(&map_path("aux_a.txt"));
    let set = display(&tmp.path().join("set.json"));
    let out = atx([
        "transfer",
        aux.as_str(),
        "--solver",
        "exact",
        "--value-range",
        "observed",
        "-o",
        set.as_str(),
    ]);
    assert_clean_failure(&out, &["observed", "q-learning"]);
    // learn checks -o before computing.
    let started = std::time::Instant::now();
    let primary = display(&map_path("primary.txt"));
    let out = atx([
        "learn",
        primary.as_str(),
        "--episodes",
        "1000000",
        "--runs",
        "8",
        "-o",
        display(tmp.path()).as_str(),
    ]);
    assert_clean_failure(&out, &["not a regular file"]);
    assert!(started.elapsed().as_secs() < 10);
    // Huge numbers in errors are short.
    let f8 = display(&tmp.path().join("f8"));
    let out = atx_in(
        &repo(),
        &["figure8", "-o", &f8, "--set", "learner.initial_q=1e308"],
        &[],
    );
    let line = assert_clean_failure(&out, &["initial_q", "1e308"]);
    assert!(line.len() < 200, "{line}");
    // One thread, not "1 threads".
    let out = figure8(&tmp.path().join("one"), &["--threads", "1"]);
    let stdout = ok(&out);
    assert!(stdout.contains("on 1 thread\n"), "{stdout}");
}

// ---------------------------------------------------- first use

#[test]
fn quick_says_it_is_a_smoke_test() {
    let tmp = TempDir::new().unwrap();
    let d = tmp.path().join("q");
    let mut args = vec!["figure8", "--quick", "-o"];
    let ds = display(&d);
    args.push(&ds);
    // Small enough to be quick in a test, still marked as --quick.
    args.extend_from_slice(TINY);
    let out = atx_in(&repo(), &args, &[]);
    let stdout = ok(&out);
    assert!(stdout.contains("smoke test"), "{stdout}");
    let report = fs::read_to_string(d.join("REPORT.md")).unwrap();
    assert!(report.lines().nth(2).unwrap().contains("smoke test"), "{report}");
    // The continuous report describes its evaluation.
    let committed = fs::read_to_string(repo().join("docs/figure8-continuous/REPORT.md")).unwrap();
    let third = committed.lines().nth(2).unwrap();
    assert!(
        third.contains("evaluated by Monte Carlo") && !third.contains("exactly"),
        "{third}"
    );
}

#[test]
fn progress_lines_quiet_mode_and_no_color() {
    let tmp = TempDir::new().unwrap();
    let primary = display(&map_path("primary.txt"));
    let o = display(&tmp.path().join("c.csv"));
    let args = [
        "learn",
        primary.as_str(),
        "--episodes",
        "300",
        "--runs",
        "3",
        "--threads",
        "1",
        "-o",
        o.as_str(),
    ];
    // Not a terminal: plain lines on stderr.
    let out = atx_in(tmp.path(), &args, &[("ATX_PROGRESS_INTERVAL", "0")]);
    ok(&out);
    let stderr = text(&out.stderr);
    assert!(stderr.contains("atx: learning runs: "), "{stderr}");
    assert!(stderr.contains("3/3 (100%) done"), "{stderr}");
    // -q: nothing but results and errors.
    let mut quiet = args.to_vec();
    quiet.push("-q");
    let out = atx_in(tmp.path(), &quiet, &[("ATX_PROGRESS_INTERVAL", "0")]);
    assert!(ok(&out).is_empty());
    assert!(out.stderr.is_empty(), "{}", text(&out.stderr));
    // NO_COLOR wins over forced colour.
    let coloured = atx_in(tmp.path(), &["solve", "--bogus"], &[("CLICOLOR_FORCE", "1")]);
    let plain = atx_in(
        tmp.path(),
        &["solve", "--bogus"],
        &[("CLICOLOR_FORCE", "1"), ("NO_COLOR", "1")],
    );
    assert!(coloured.stderr.contains(&0x1b), "colour is forced");
    assert!(!plain.stderr.contains(&0x1b), "{}", text(&plain.stderr));
}

/// figure8's progress: the auxiliary phase's closing line comes when that
/// phase ends (the transferred curves' runs, which need its sets, report
/// after it), and the primary runs' time left is an estimate from measured
/// costs, shown from the first run on.
#[test]
fn figure8_progress_closes_each_phase_when_it_ends() {
    let tmp = TempDir::new().unwrap();
    let out = display(&tmp.path().join("r"));
    let args = [
        "figure8",
        "--quick",
        "--set",
        "runs=4",
        "--threads",
        "2",
        "-o",
        out.as_str(),
    ];
    let run = atx_in(tmp.path(), &args, &[("ATX_PROGRESS_INTERVAL", "0")]);
    ok(&run);
    let stderr = text(&run.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    let aux_done = lines
        .iter()
        .position(|l| l.starts_with("atx: auxiliary tasks: ") && l.contains(" done,"))
        .unwrap_or_else(|| panic!("no closing line of the auxiliary phase:\n{stderr}"));
    let runs_after: Vec<&&str> = lines[aux_done..]
        .iter()
        .filter(|l| l.starts_with("atx: primary runs: ") && !l.contains(" done,"))
        .collect();
    assert!(
        !runs_after.is_empty(),
        "the auxiliary phase closed only with the run:\n{stderr}"
    );
    assert!(runs_after.iter().any(|l| l.contains(", eta ")), "{stderr}");
}

#[test]
fn json_summaries_on_transfer_learn_figure8_and_merge() {
    let tmp = TempDir::new().unwrap();
    let aux = display(&map_path("aux_a.txt"));
    let set = display(&tmp.path().join("set.json"));
    let doc: Value = serde_json::from_str(&run_ok([
        "transfer",
        aux.as_str(),
        "--method",
        "regular",
        "--solver",
        "exact",
        "--json",
        "-o",
        set.as_str(),
    ]))
    .unwrap();
    assert_eq!(doc["directions"], serde_json::json!(["S", "E"]));
    let primary = display(&map_path("primary.txt"));
    let curve = display(&tmp.path().join("c.csv"));
    let doc: Value = serde_json::from_str(&run_ok([
        "learn",
        primary.as_str(),
        "--actions",
        set.as_str(),
        "--episodes",
        "200",
        "--runs",
        "2",
        "--json",
        "-o",
        curve.as_str(),
    ]))
    .unwrap();
    assert!(
        doc["final_mean"].is_number() && doc["optimum"].is_number(),
        "{doc}"
    );
    let whole = tmp.path().join("whole");
    let doc: Value = serde_json::from_str(&ok(&figure8(&whole, &["--json"]))).unwrap();
    assert_eq!(doc["complete"], true);
    assert!(doc["summary"]["panels"].is_array(), "{doc}");
    let s0 = tmp.path().join("s0");
    let s1 = tmp.path().join("s1");
    ok(&figure8(&s0, &["--shard", "0/2"]));
    ok(&figure8(&s1, &["--shard", "1/2"]));
    let m = tmp.path().join("m");
    let doc: Value = serde_json::from_str(&run_ok([
        "merge",
        display(&s0).as_str(),
        display(&s1).as_str(),
        "-o",
        display(&m).as_str(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        doc["summary"],
        serde_json::from_str::<Value>(&fs::read_to_string(whole.join("summary.json")).unwrap()).unwrap()
    );
}

// ---------------------------------------------------- the docs' examples

/// The JSON MDP example of the CLI guide works as printed.
#[test]
fn the_docs_json_mdp_example_solves() {
    let guide = fs::read_to_string(repo().join("docs/guide/cli.md")).unwrap();
    let section = guide
        .split("## Your own MDPs")
        .nth(1)
        .expect("docs/guide/cli.md has a section \"Your own MDPs\"");
    let example = section
        .split("```json\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("a ```json block in it");
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("example.json");
    fs::write(&path, example).unwrap();
    let p = display(&path);
    let stdout = run_ok(["solve", p.as_str()]);
    assert!(stdout.contains("average optimal state value"), "{stdout}");
    let doc: Value = serde_json::from_str(&run_ok(["solve", p.as_str(), "--json"])).unwrap();
    assert!(doc["average_value"].as_f64().unwrap().is_finite());
}

/// Every Rust block of README.md and of the library guide is, line for
/// line, part of `examples/corner_map.rs`, which the build compiles (and CI
/// runs clippy on).
#[test]
fn the_docs_library_examples_are_the_compiled_example() {
    let example = fs::read_to_string(repo().join("crates/action-transfer/examples/corner_map.rs")).unwrap();
    let lines: Vec<&str> = example.lines().map(str::trim).collect();
    for doc in ["README.md", "docs/guide/library.md"] {
        let text = fs::read_to_string(repo().join(doc)).unwrap();
        let snippets: Vec<&str> = text
            .split("```rust\n")
            .skip(1)
            .filter_map(|rest| rest.split("```").next())
            .collect();
        assert!(!snippets.is_empty(), "{doc} has a ```rust block");
        for snippet in snippets {
            let mut at = 0;
            for line in snippet.lines().map(str::trim).filter(|l| !l.is_empty()) {
                let found = lines[at..].iter().position(|l| *l == line);
                assert!(
                    found.is_some(),
                    "{doc}: line not in examples/corner_map.rs (in order): {line}"
                );
                at += found.unwrap() + 1;
            }
        }
    }
}

// ------------------------------------------- closed logs never stop a run

/// Runs `atx args` in the repository with standard output and standard
/// error in one pipe (`2>&1 | head -1`), closed after its first line;
/// returns how it exited.
fn with_log_closed_after_one_line(args: &[&str]) -> std::process::ExitStatus {
    use std::io::BufRead;
    let (reader, writer) = std::io::pipe().unwrap();
    let mut child = {
        let mut command = Command::new(binary());
        command
            .args(args)
            .current_dir(repo())
            .env("ATX_PROGRESS_INTERVAL", "0")
            .stdout(writer.try_clone().unwrap())
            .stderr(writer);
        command.spawn().unwrap()
        // The command, holding our copies of the write end, is dropped here.
    };
    let mut first = String::new();
    std::io::BufReader::new(reader).read_line(&mut first).unwrap();
    assert!(!first.is_empty(), "atx printed nothing");
    // The reader is gone now: every later write fails with a broken pipe.
    child.wait().unwrap()
}

#[test]
fn a_closed_log_pipe_never_stops_a_run() {
    let tmp = TempDir::new().unwrap();
    let reference = tmp.path().join("reference");
    ok(&figure8(&reference, &["-q"]));
    let dir = tmp.path().join("closed");
    let d = display(&dir);
    let mut args = vec!["figure8", "-o", d.as_str()];
    args.extend_from_slice(TINY);
    let status = with_log_closed_after_one_line(&args);
    assert!(status.success(), "{status:?}");
    assert_eq!(tree(&dir), tree(&reference), "complete, identical results");

    // Status lines on standard output are not what was asked for: a sweep
    // whose stdout closes after "cell 1/2" still runs every cell.
    let sweep = display(&tmp.path().join("sweep"));
    let mut args = vec!["sweep", "-o", sweep.as_str(), "--grid", "rtp.phi=0.1,0.2"];
    args.extend_from_slice(TINY);
    let status = with_log_closed_after_one_line(&args);
    assert!(status.success(), "{status:?}");
    assert!(
        Path::new(&sweep).join("SUMMARY.md").is_file(),
        "the sweep stopped"
    );

    // An error on a full standard error still exits with the error status.
    if Path::new("/dev/full").exists() {
        let full = fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let out = Command::new(binary())
            .args(["solve", "/nonexistent"])
            .stderr(full)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{:?}", out.status);
        assert!(out.stdout.is_empty());
    }
}

// ------------------------------------------------- bounded time on input

/// Runs `atx args`, killing it if it has not ended after `limit` seconds: a
/// guard against a hang (or a quadratic reader) with a wide margin, not a
/// measurement of speed. Returns its output, or `None` if it was killed.
fn output_within(args: &[&str], limit: u64) -> Option<Output> {
    let mut child = Command::new(binary())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain the pipes while waiting, so that a full pipe cannot stall it.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut buf = Vec::new();
        stdout.read_to_end(&mut buf).map(|_| buf)
    });
    let err = std::thread::spawn(move || {
        let mut buf = Vec::new();
        stderr.read_to_end(&mut buf).map(|_| buf)
    });
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(limit);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let (stdout, stderr) = (out.join().unwrap().unwrap(), err.join().unwrap().unwrap());
    status.map(|status| Output {
        status,
        stdout,
        stderr,
    })
}

/// One state with `m` distinctly labelled actions (each its own group),
/// all leading back to it; the last action labelled `last`.
fn many_actions(m: usize, last: &str) -> String {
    let mut actions: Vec<String> = (0..m - 1).map(|i| format!("{{\"label\":\"a{i}\"}}")).collect();
    actions.push(format!("{{\"label\":\"{last}\"}}"));
    format!(
        "{{\"gamma\":0.9,\"actions\":[{}],\"transitions\":[[{}]],\"rewards\":[[{}]]}}",
        actions.join(","),
        vec!["[[0,1.0]]"; m].join(","),
        vec!["0.0"; m].join(",")
    )
}

/// Checking a JSON MDP's actions is linear: 300,000 actions in one state
/// (well inside the 1e8 state-action limit) take about a second; with the
/// quadratic check of labels and groups they took over five minutes.
#[test]
fn a_json_mdp_with_many_actions_is_read_in_linear_time() {
    const M: usize = 300_000;
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("wide.json");
    fs::write(&path, many_actions(M, "last")).unwrap();
    let p = display(&path);
    let out = output_within(&["solve", p.as_str()], 120).expect("solved within two minutes");
    let stdout = ok(&out);
    assert!(
        stdout.contains(&format!("1 state (0 decision states), {M} actions")),
        "{stdout}"
    );
    // A duplicate label at the very end is found as quickly, and named.
    fs::write(&path, many_actions(M, "a0")).unwrap();
    let out = output_within(&["solve", p.as_str()], 120).expect("refused within two minutes");
    assert_clean_failure(&out, &[p.as_str(), "\"a0\" appears twice"]);
}

/// A one-row map is held to the cell limit as it is read, and a map file
/// over the byte limit is refused before its cells are read (it took 21.7 s
/// and 3.0 GB when the cells were counted only at the start of each row).
#[test]
fn one_row_maps_are_held_to_the_limits() {
    let tmp = TempDir::new().unwrap();
    let path = tmp.path().join("row.txt");
    let p = display(&path);
    let mut row = String::from("G");
    row.push_str(&".".repeat(20_000_000));
    fs::write(&path, &row).unwrap();
    let out = output_within(&["solve", p.as_str()], 60).expect("refused within a minute");
    assert_clean_failure(&out, &[p.as_str(), "20000001 bytes", "16 MiB"]);
    row.truncate(2_000_000);
    fs::write(&path, &row).unwrap();
    let out = output_within(&["solve", p.as_str()], 60).expect("refused within a minute");
    assert_clean_failure(&out, &[&format!("{p}:1:1000001:"), "1000000 cells"]);
}

// --------------------------------------------- readers read regular files

/// Every reader opens only regular files, saying in one line what it found
/// instead, and holds files to a size limit before reading them. The FIFO
/// cases come first: where readers block on them, the hang guard fails the
/// test before it reaches `/dev/zero`, which such readers would read until
/// memory ran out.
#[cfg(unix)]
#[test]
fn readers_refuse_fifos_devices_directories_and_huge_files() {
    let tmp = TempDir::new().unwrap();
    let fail = |args: &[&str], mentions: &[&str]| {
        let out = output_within(args, 60).unwrap_or_else(|| panic!("atx {args:?} hung"));
        assert_clean_failure(&out, mentions)
    };
    let fifo = tmp.path().join("fifo");
    assert!(mkfifo(&fifo), "mkfifo works here");
    let f = display(&fifo);
    let zero = tmp.path().join("zero");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let z = display(&zero);
    let primary = display(&map_path("primary.txt"));
    let csv = display(&tmp.path().join("c.csv"));

    // A results directory whose files are replaced one at a time.
    let dir = tmp.path().join("f8");
    ok(&figure8(&dir, &["-q"]));
    let d = display(&dir);
    let resume = ["figure8", "--resume", d.as_str()];
    let replace = |relative: &str, with: &Path| {
        let path = dir.join(relative);
        let saved = tmp.path().join("saved");
        fs::rename(&path, &saved).unwrap();
        std::os::unix::fs::symlink(with, &path).unwrap();
        move || {
            fs::remove_file(&path).unwrap();
            fs::rename(&saved, &path).unwrap();
        }
    };
    for relative in [
        "runs/F/0002.csv",
        "config.toml",
        "manifest.sha256",
        "sets/O.json",
        "maps/aux_a.txt",
    ] {
        let restore = replace(relative, &fifo);
        fail(&resume, &[relative, "a FIFO, not a regular file"]);
        restore();
    }
    let restore = replace("runs/T-aux_b/0001.csv", &fifo);
    let m = display(&tmp.path().join("merged"));
    fail(
        &["merge", d.as_str(), "-o", m.as_str()],
        &["runs/T-aux_b/0001.csv", "a FIFO"],
    );
    assert!(!Path::new(&m).exists());
    restore();
    fail(
        &["solve", f.as_str()],
        &[f.as_str(), "a FIFO, not a regular file"],
    );
    fail(
        &["figure8", "--config", f.as_str(), "-o", m.as_str()],
        &[f.as_str(), "a FIFO"],
    );
    fail(
        &["sweep", "--config", f.as_str(), "-o", m.as_str()],
        &[f.as_str(), "a FIFO"],
    );
    fail(
        &[
            "learn",
            primary.as_str(),
            "--actions",
            f.as_str(),
            "-o",
            csv.as_str(),
        ],
        &[f.as_str(), "a FIFO"],
    );
    let config = tmp.path().join("fifo-map.toml");
    let shipped = fs::read_to_string(repo().join("experiments/figure8.toml")).unwrap();
    let maps = display(&map_path(""));
    let with_fifo = shipped
        .replace("\"../maps/aux_b.txt\"", &format!("{f:?}"))
        .replace("\"../maps/", &format!("\"{maps}"));
    assert_ne!(with_fifo, shipped);
    fs::write(&config, with_fifo).unwrap();
    fail(
        &["figure8", "--config", &display(&config), "-o", m.as_str()],
        &["cannot read map", f.as_str(), "a FIFO"],
    );
    assert!(!Path::new(&m).exists());

    // Devices, links to them, directories.
    fail(
        &["solve", "/dev/zero"],
        &["/dev/zero", "a device, not a regular file"],
    );
    fail(&["solve", z.as_str()], &[z.as_str(), "a device"]);
    fail(
        &["solve", &display(tmp.path())],
        &["a directory, not a regular file"],
    );
    fail(
        &["figure8", "--config", z.as_str(), "-o", m.as_str()],
        &[z.as_str(), "a device"],
    );
    fail(
        &["sweep", "--config", "/dev/zero", "-o", m.as_str()],
        &["/dev/zero", "a device"],
    );
    let restore = replace("runs/F/0001.csv", &zero);
    fail(&resume, &["runs/F/0001.csv", "a device"]);
    restore();
    ok(&atx(["figure8", "--resume", d.as_str(), "-q"]));

    // Files over their limit, refused before reading (sparse: no space used).
    let sparse = |name: &str, bytes: u64| {
        let path = tmp.path().join(name);
        fs::File::create(&path).unwrap().set_len(bytes).unwrap();
        display(&path)
    };
    let big_config = sparse("big.toml", (16 << 20) + 1);
    fail(
        &["figure8", "--config", big_config.as_str(), "-o", m.as_str()],
        &[
            big_config.as_str(),
            "16777217 bytes, over the limit of 16 MiB for a configuration",
        ],
    );
    let big_task = sparse("big.json", (4 << 30) + 1);
    fail(
        &["solve", big_task.as_str()],
        &[big_task.as_str(), "over the limit of 4 GiB"],
    );
    // A run file too large to be one is damage: recomputed.
    let run = dir.join("runs/R-aux_c/0000.csv");
    let good = fs::read(&run).unwrap();
    fs::File::options()
        .write(true)
        .open(&run)
        .unwrap()
        .set_len((16 << 20) + 1)
        .unwrap();
    let out = atx(["figure8", "--resume", d.as_str()]);
    let stderr = text(&out.stderr);
    ok(&out);
    assert!(
        stderr.contains("recomputing 1 damaged file") && stderr.contains("runs/R-aux_c/0000.csv"),
        "{stderr}"
    );
    assert_eq!(fs::read(&run).unwrap(), good);
}

// ------------------------------------------- the manifest vouches for all

/// Writes `files` (relative path -> bytes) into a new directory `dir`.
fn write_tree(dir: &Path, files: &std::collections::BTreeMap<String, Vec<u8>>) {
    for (relative, bytes) in files {
        let path = dir.join(relative);
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, bytes).unwrap();
    }
}

/// The manifest of `dir` without the line of `relative`.
fn unlist(dir: &Path, relative: &str) {
    let path = dir.join("manifest.sha256");
    let manifest = fs::read_to_string(&path).unwrap();
    let kept: String = manifest
        .lines()
        .filter(|l| !l.ends_with(&format!("  {relative}")))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(kept, manifest, "{relative} was listed");
    fs::write(path, kept).unwrap();
}

/// Replaces the file `relative` of `dir` by `edit` of its text and, if
/// `listed`, updates its manifest line to match (as `sha256sum` would).
fn tamper(dir: &Path, relative: &str, edit: impl Fn(&str) -> String, listed: bool) {
    let path = dir.join(relative);
    let old = fs::read_to_string(&path).unwrap();
    let new = edit(&old);
    assert_ne!(new, old, "{relative} unchanged");
    fs::write(&path, &new).unwrap();
    if listed {
        let hash = action_transfer::experiment::sha256_hex(new.as_bytes());
        let manifest = dir.join("manifest.sha256");
        let mut text = fs::read_to_string(&manifest).unwrap();
        text.push_str(&format!("{hash}  {relative}\n"));
        fs::write(manifest, text).unwrap();
    } else {
        unlist(dir, relative);
    }
}

/// The last value of a run file replaced by `value`.
fn last_value(value: &'static str) -> impl Fn(&str) -> String {
    move |text: &str| {
        let last = text.lines().last().unwrap();
        let (episode, _) = last.split_once(',').unwrap();
        text.replace(last, &format!("{episode},{value}"))
    }
}

/// Once a results directory has a manifest, resume and merge require it,
/// and every file they read must be listed in it with its hash: a missing
/// line is damage, not permission. Run values that are not finite or beyond
/// the value bound, or runs at the wrong checkpoints, are damage named by
/// their file (they reached the curves, or a panic, before).
#[test]
fn the_manifest_is_required_and_vouches_for_every_file() {
    let tmp = TempDir::new().unwrap();
    let reference = tmp.path().join("reference");
    ok(&figure8(&reference, &["-q"]));
    let pristine = tree(&reference);
    let mut fresh_count = 0;
    let mut fresh = || {
        fresh_count += 1;
        let dir = tmp.path().join(format!("case{fresh_count}"));
        write_tree(&dir, &pristine);
        dir
    };
    let resume = |dir: &Path| atx_in(&repo(), &["figure8", "--resume", &display(dir)], &[]);
    let merge = |dir: &Path| {
        let out = tmp.path().join("merged");
        let result = atx(["merge", display(dir).as_str(), "-o", display(&out).as_str()]);
        assert!(
            !out.exists(),
            "merge wrote {} (it succeeded, or left its output)",
            display(&out)
        );
        result
    };
    // Damage that resume recomputes (naming the file and why) and merge refuses.
    type Edit = Box<dyn Fn(&str) -> String>;
    // (file, edit, whether its manifest line is updated to match, why)
    let damage: Vec<(&str, Edit, bool, &str)> = vec![
        (
            "runs/F/0000.csv",
            Box::new(last_value("0.5")),
            false,
            "not listed",
        ),
        (
            "runs/O/0001.csv",
            Box::new(last_value("NaN")),
            true,
            "not a finite number",
        ),
        (
            "runs/T-aux_a/0002.csv",
            Box::new(last_value("1e308")),
            true,
            "within +-1e30",
        ),
        (
            "runs/R-aux_b/0000.csv",
            Box::new(last_value("-inf")),
            true,
            "not a finite number",
        ),
        (
            "runs/R-aux_c/0001.csv",
            Box::new(|t: &str| t.replace("\n100,", "\n101,")),
            true,
            "checkpoint 2 is at episode 101, expected 100",
        ),
        (
            "sets/O.json",
            Box::new(|t: &str| t.replacen("\"relevance\": 0.", "\"relevance\": 0.9", 1)),
            false,
            "not listed",
        ),
    ];
    for (relative, edit, listed, why) in &damage {
        let dir = fresh();
        tamper(&dir, relative, edit, *listed);
        assert_clean_failure(&merge(&dir), &[relative, "damaged", why]);
        let out = resume(&dir);
        let stderr = text(&out.stderr);
        ok(&out);
        assert!(
            stderr.contains("recomputing 1 damaged file")
                && stderr.contains(relative)
                && stderr.contains(why),
            "{relative}: {stderr}"
        );
        assert_eq!(tree(&dir), pristine, "{relative} recomputed");
    }
    // Inputs that are not listed are refused, naming them.
    for relative in ["config.toml", "maps/aux_a.txt"] {
        let dir = fresh();
        unlist(&dir, relative);
        for out in [resume(&dir), merge(&dir)] {
            assert_clean_failure(&out, &[relative, "not listed in manifest.sha256"]);
        }
    }
    // No manifest: refused, even with the config edited to match a new run.
    let dir = fresh();
    fs::remove_file(dir.join("manifest.sha256")).unwrap();
    let config = dir.join("config.toml");
    let edited = fs::read_to_string(&config)
        .unwrap()
        .replace("phi = 0.1", "phi = 0.3");
    fs::write(&config, edited).unwrap();
    for out in [
        resume(&dir),
        merge(&dir),
        figure8(&dir, &["--set", "rtp.phi=0.3"]),
    ] {
        assert_clean_failure(&out, &[&display(&dir), "no manifest.sha256"]);
    }
    let mut untouched = pristine.clone();
    untouched.remove("manifest.sha256");
    untouched.insert("config.toml".into(), fs::read(&config).unwrap());
    assert_eq!(tree(&dir), untouched, "nothing was recomputed");
    // A shard's record is an input too.
    let shard = tmp.path().join("shard");
    ok(&figure8(&shard, &["-q", "--shard", "0/2"]));
    unlist(&shard, "shard.json");
    let out = atx_in(
        &repo(),
        &["figure8", "--resume", &display(&shard), "--shard", "0/2"],
        &[],
    );
    assert_clean_failure(&out, &["shard.json", "not listed in manifest.sha256"]);
}

/// An MDP that value iteration needs hours for: 200 states x 20 actions
/// with gamma 1 - 1e-9 and a reward on every step (values near 1e9,
/// approached at rate gamma per sweep).
fn slow_mdp(dir: &Path) -> String {
    let n = 200;
    let actions: Vec<Value> = (0..20)
        .map(|a| serde_json::json!({"label": format!("a{a}")}))
        .collect();
    let transitions: Vec<Value> = (0..n)
        .map(|s| {
            let row: Vec<Value> = (0..20)
                .map(|a| serde_json::json!([[s, 0.5], [(s + 1 + a) % n, 0.5]]))
                .collect();
            Value::from(row)
        })
        .collect();
    let rewards: Vec<Vec<f64>> = (0..n)
        .map(|s| (0..20).map(|a| 1.0 + (s * a % 7) as f64).collect())
        .collect();
    let doc = serde_json::json!({
        "format": "action-transfer-mdp/1",
        "gamma": 0.999_999_999,
        "actions": actions,
        "transitions": transitions,
        "rewards": rewards,
    });
    let path = dir.join("slow.json");
    fs::write(&path, doc.to_string()).unwrap();
    display(&path)
}

/// Value iteration is bounded in sweeps and time: `--max-sweeps` and
/// `--time-limit` end it with one error line naming the limit, and no
/// output file, long before it would converge; a long solve shows progress.
#[test]
fn value_iteration_is_bounded_in_sweeps_and_time() {
    let tmp = TempDir::new().unwrap();
    let mdp = slow_mdp(tmp.path());
    let out = display(&tmp.path().join("set.json"));
    let cases: &[(&[&str], &[&str])] = &[
        (&["--max-sweeps", "10"], &["did not converge in 10 sweeps"]),
        (&["--time-limit", "1"], &["time limit of 1 s"]),
        (&["--max-sweeps", "0"], &["--max-sweeps", "1 to 1000000"]),
        (&["--max-sweeps", "2000000"], &["--max-sweeps"]),
        (&["--time-limit", "-1"], &["--time-limit"]),
        (&["--time-limit", "nan"], &["--time-limit"]),
    ];
    for (limits, mentions) in cases {
        let mut args = vec!["solve", mdp.as_str(), "--json"];
        args.extend(*limits);
        let started = std::time::Instant::now();
        let output = atx_in(tmp.path(), &args, &[]);
        // A hang guard, not a speed claim: unbounded, this solve takes hours.
        assert!(started.elapsed().as_secs() < 60, "{limits:?} was not bounded");
        assert_clean_failure(&output, mentions);
        let mut transfer = vec!["transfer", mdp.as_str(), "--solver", "exact", "-o", out.as_str()];
        transfer.extend(*limits);
        assert_clean_failure(&atx_in(tmp.path(), &transfer, &[]), mentions);
        assert!(!Path::new(&out).exists());
    }
    // A long solve shows progress; the error closes it.
    let output = atx_in(
        tmp.path(),
        &["solve", mdp.as_str(), "--time-limit", "1"],
        &[("ATX_PROGRESS_INTERVAL", "0.2")],
    );
    let stderr = text(&output.stderr);
    assert!(stderr.starts_with("atx: value iteration: sweep "), "{stderr}");
    let last = stderr.trim_end().lines().last().unwrap_or_default();
    assert!(last.starts_with("error: value iteration stopped"), "{stderr}");
    assert!(output.stdout.is_empty());
}

/// `--time-limit` bounds the auxiliary learning of `--solver q-learning`
/// as it bounds value iteration: one error line naming the limit and the
/// episodes done, and no output file, long before the run would end.
#[test]
fn the_time_limit_bounds_auxiliary_learning() {
    let tmp = TempDir::new().unwrap();
    let aux = display(&common::map_path("aux_a.txt"));
    let out = display(&tmp.path().join("set.json"));
    for method in ["regular", "rtp"] {
        let args = [
            "transfer",
            aux.as_str(),
            "--solver",
            "q-learning",
            "--method",
            method,
            "--episodes",
            "1000000000",
            "--time-limit",
            "1",
            "-o",
            out.as_str(),
        ];
        let started = std::time::Instant::now();
        let output = atx_in(tmp.path(), &args, &[("ATX_PROGRESS_INTERVAL", "1000")]);
        // A hang guard, not a speed claim: unbounded, this run takes hours.
        assert!(
            started.elapsed().as_secs() < 60,
            "{method}: --time-limit was ignored"
        );
        let line = assert_clean_failure(&output, &["learning stopped at the time limit of 1 s after "]);
        assert!(line.contains(" episodes; raise the time limit"), "{line}");
        assert!(!Path::new(&out).exists());
    }
}

/// A learned auxiliary solution reports how its run went (--json:
/// episodes, steps, a learning curve) and warns on stderr about a set
/// that transfers nothing; the set file is written as before.
#[test]
fn a_learned_auxiliary_reports_its_run_and_warns_about_a_useless_set() {
    let tmp = TempDir::new().unwrap();
    let mdp = slow_mdp(tmp.path());
    let out = display(&tmp.path().join("set.json"));
    let args = [
        "transfer",
        mdp.as_str(),
        "--episodes",
        "200",
        "-o",
        out.as_str(),
        "--json",
    ];
    let output = atx_in(tmp.path(), &args, &[]);
    let doc: Value = serde_json::from_str(&ok(&output)).unwrap();
    let run = &doc["auxiliary"][0];
    assert_eq!(run["diagnostics"]["episodes"], 200);
    assert_eq!(run["diagnostics"]["curve"].as_array().unwrap().len(), 100);
    // A JSON MDP has no terminal state: no warning about termination.
    assert_eq!(run["diagnostics"]["terminates"], false);
    let warnings = run["warnings"].as_array().unwrap();
    assert!(
        warnings[0]
            .as_str()
            .unwrap()
            .starts_with("the set keeps 20 of 20 actions"),
        "{warnings:?}"
    );
    // 200 episodes of a 200-state task: some states were left before every
    // one of the 20 actions was tried there, and the coverage says how many.
    let coverage = &run["diagnostics"]["coverage"];
    assert_eq!(coverage["points"], 200);
    let rarely = coverage["rarely_visited"].as_u64().unwrap();
    assert_eq!(warnings.len(), if rarely >= 20 { 2 } else { 1 }, "{warnings:?}");
    if rarely >= 20 {
        let expected = format!("{rarely} of the 200 states the set is taken over");
        assert!(
            warnings[1].as_str().unwrap().starts_with(&expected),
            "{warnings:?}"
        );
    }
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("atx: warning: ") && stderr.contains("keeps 20 of 20 actions"),
        "{stderr}"
    );
    assert!(Path::new(&out).is_file());
}
