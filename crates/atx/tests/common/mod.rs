//! Helpers shared by the end-to-end tests: run the real `atx` binary and
//! check how it succeeds or fails.

#![allow(dead_code, reason = "each test file uses a different subset")]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub const ATX: &str = env!("CARGO_BIN_EXE_atx");

/// The binary the tests run: [`ATX`], or `ATX_TEST_BINARY` if set (to show
/// that a test fails on an older build).
pub fn binary() -> String {
    std::env::var("ATX_TEST_BINARY").unwrap_or_else(|_| ATX.to_string())
}

/// A shipped map.
pub fn map_path(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../maps/")).join(name)
}

/// Runs `atx` with `args`.
pub fn atx<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(binary())
        .args(args)
        .output()
        .expect("the atx binary runs")
}

/// Output bytes as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8(bytes.to_vec()).expect("UTF-8 output")
}

/// Runs a command that must succeed and returns its standard output.
pub fn run_ok<I, S>(args: I) -> String
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let out = atx(args);
    assert!(
        out.status.success(),
        "atx failed ({:?}):\n{}",
        out.status,
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// A path as text.
pub fn display(p: &Path) -> String {
    p.display().to_string()
}

/// A command that must fail cleanly: a non-zero exit (not a panic's 101),
/// nothing on stdout, and exactly one `error: ` line on stderr that contains
/// every string in `mentions`. Returns the error line.
pub fn assert_clean_failure(out: &Output, mentions: &[&str]) -> String {
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert!(!se.contains("panicked"), "panic:\n{se}");
    let code = out.status.code().expect("exited, not killed by a signal");
    assert_ne!(code, 0, "expected failure; stdout:\n{so}");
    assert_ne!(code, 101, "exit code 101 is a panic:\n{se}");
    assert!(so.is_empty(), "stdout must be empty on failure, found:\n{so}");
    let lines: Vec<&str> = se.lines().collect();
    assert_eq!(lines.len(), 1, "expected one stderr line, found:\n{se}");
    let line = lines[0];
    assert!(line.starts_with("error: "), "{line}");
    for m in mentions {
        assert!(line.contains(m), "error line does not mention {m:?}: {line}");
    }
    line.to_string()
}

/// Every file below `dir` (relative path -> bytes).
pub fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for entry in fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let rel = path.strip_prefix(root).unwrap().display().to_string();
                out.insert(rel, fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}
