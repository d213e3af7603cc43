//! Reading problems and writing results.
//!
//! Every file of a results directory is written through [`write_atomic`],
//! so every front door treats an output path the same way:
//!
//! * a path that exists and is not a regular file (a device, a FIFO, a
//!   directory, a socket) is refused, never replaced;
//! * a symbolic link is followed: the file it points to is replaced, the link
//!   stays;
//! * the new file appears atomically (a temporary file beside the target,
//!   then a rename), with the mode of the file it replaces, or `0666` less
//!   the umask (`0644` under the usual `022`) for a new one.

use std::fmt;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use action_transfer::experiment;
use action_transfer::files;
use action_transfer::gridworld::GridWorld;
use action_transfer::problem::Problem;
use anyhow::{Context, Result, anyhow, bail};

/// How a task file is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskOptions {
    /// Accept maps with empty cells that cannot reach the goal.
    pub allow_unreachable: bool,
    /// Discount factor for map files (JSON MDPs carry their own).
    pub gamma: f64,
}

/// Reads a map file or a JSON MDP file (a regular file within
/// [`files::TASK`]'s limit; a map is then held to [`files::MAP`]'s); errors
/// name the file.
pub fn load_problem(path: &Path, options: &TaskOptions) -> Result<Problem> {
    let bytes = read_input(path, &files::TASK)?;
    let name = path.display().to_string();
    match String::from_utf8(bytes) {
        Ok(text) => parse_problem(&name, &text, options),
        Err(e) => bail!(
            "{name}:{}: the file is not UTF-8 text",
            utf8_position(e.as_bytes(), e.utf8_error())
        ),
    }
}

/// The bytes of the input file `path`: a regular file within `limit`
/// ([`files::read`]); the error names the file and says what it is
/// otherwise.
pub fn read_input(path: &Path, limit: &files::Limit) -> Result<Vec<u8>> {
    files::read(path, limit).with_context(|| format!("cannot read {}", path.display()))
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_text(path: &Path, limit: &files::Limit) -> Result<String> {
    files::read_text(path, limit).with_context(|| format!("cannot read {}", path.display()))
}

/// Parses map or JSON MDP text; errors begin with `name`.
pub fn parse_problem(name: &str, text: &str, options: &TaskOptions) -> Result<Problem> {
    let world = GridWorld::with_gamma(options.gamma);
    Problem::parse(text, options.allow_unreachable, &world).map_err(|e| {
        // Map errors begin with "LINE:COL:", which reads as "FILE:LINE:COL:".
        let text = e.to_string();
        let sep = if text.starts_with(|c: char| c.is_ascii_digit()) {
            ":"
        } else {
            ": "
        };
        anyhow!("{name}{sep}{text}")
    })
}

/// `LINE:COL` (1-based, columns in characters) of the first invalid UTF-8 byte.
fn utf8_position(bytes: &[u8], error: std::str::Utf8Error) -> String {
    let valid = std::str::from_utf8(&bytes[..error.valid_up_to()]).unwrap_or_default();
    let line = valid.matches('\n').count() + 1;
    let column = valid.rsplit('\n').next().unwrap_or("").chars().count() + 1;
    format!("{line}:{column}")
}

// ------------------------------------------------------------ output paths

/// Whether `path` names standard output (`-o -`).
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// The file that writing to `path` replaces: `path` itself, or the end of
/// its chain of symbolic links (the library's [`experiment::resolve_target`]).
pub fn resolve_target(path: &Path) -> Result<PathBuf> {
    Ok(experiment::resolve_target(path)?)
}

/// Checks, before any work, that `path` can take an output: `-`, or absent
/// or a regular file after following links ([`experiment::check_output`]).
pub fn check_output(path: &Path) -> Result<()> {
    if is_stdout(path) {
        return Ok(());
    }
    Ok(experiment::check_output(path)?)
}

/// Writes `contents` to `path`, or to standard output for `-`.
pub fn write_output(path: &Path, contents: &[u8]) -> Result<()> {
    if is_stdout(path) {
        write_stdout(contents)
    } else {
        write_atomic(path, contents)
    }
}

// ---------------------------------------------------------- standard output

/// The error of a write to a closed pipe: the reader has gone, so the
/// command ends quietly with exit status 0 (as `yes | head` does).
#[derive(Debug)]
pub struct ClosedPipe;

impl fmt::Display for ClosedPipe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("standard output was closed")
    }
}

impl std::error::Error for ClosedPipe {}

/// Writes to standard output, returning errors instead of panicking like
/// `print!`: a closed pipe is [`ClosedPipe`], anything else (a full disk) a
/// one-line error.
pub fn write_stdout(bytes: &[u8]) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(ClosedPipe.into()),
        Err(e) => Err(anyhow!("cannot write to standard output: {e}")),
    }
}

// ------------------------------------------------------------ writing

/// Writes `contents` to `path` atomically, with the mode rules above
/// ([`experiment::write_atomic`]).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    Ok(experiment::write_atomic(path, contents)?)
}

/// Files and folders a command created, removed again unless the command
/// succeeds ([`Created::keep`]): a failed command leaves nothing behind.
#[derive(Debug, Default)]
pub struct Created {
    paths: Vec<PathBuf>,
    kept: bool,
}

impl Created {
    /// Nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Notes `path` if it does not exist yet (call before creating it).
    pub fn note_if_new(&mut self, path: &Path) {
        if fs::symlink_metadata(path).is_err() {
            self.paths.push(path.to_path_buf());
        }
    }

    /// The command succeeded: keep everything.
    pub fn keep(mut self) {
        self.kept = true;
    }
}

impl Drop for Created {
    fn drop(&mut self) {
        if self.kept {
            return;
        }
        for path in self.paths.iter().rev() {
            let _ = if path.is_dir() {
                fs::remove_dir_all(path)
            } else {
                fs::remove_file(path)
            };
        }
    }
}

/// Pretty JSON with a trailing newline.
pub fn json_text(value: &impl serde::Serialize) -> Result<String> {
    Ok(serde_json::to_string_pretty(value)? + "\n")
}

/// `episode,mean,std_error,ci95_lower,ci95_upper,raw_mean`. Numbers are
/// written with Rust's shortest round-trip formatting (`Display`).
pub fn curve_csv(mean: &action_transfer::experiment::MeanCurve) -> Result<String> {
    let column = |f: fn(&action_transfer::stats::Summary) -> f64| mean.best.iter().map(f).collect::<Vec<_>>();
    curve_csv_of(&CurveColumns {
        episodes: &mean.episodes,
        mean: &column(|s| s.mean),
        std_error: &column(|s| s.std_error),
        ci95_lower: &column(|s| s.lower),
        ci95_upper: &column(|s| s.upper),
        raw_mean: &mean.raw_mean,
    })
}

/// The columns of a mean curve's CSV, one entry per checkpoint.
#[derive(Debug, Clone, Copy)]
pub struct CurveColumns<'a> {
    /// The checkpoints' episodes.
    pub episodes: &'a [usize],
    /// The mean of the runs' best-so-far values.
    pub mean: &'a [f64],
    /// Its standard error.
    pub std_error: &'a [f64],
    /// The lower end of its 95% t interval.
    pub ci95_lower: &'a [f64],
    /// The upper end of its 95% t interval.
    pub ci95_upper: &'a [f64],
    /// The mean of the runs' current (not best-so-far) values.
    pub raw_mean: &'a [f64],
}

/// The CSV of a mean curve from its columns, as [`curve_csv`] writes it
/// (the Python package's `Curves.to_csv` writes the same bytes); an error
/// if the columns differ in length.
pub fn curve_csv_of(c: &CurveColumns<'_>) -> Result<String> {
    let n = c.episodes.len();
    let lengths = [
        c.mean.len(),
        c.std_error.len(),
        c.ci95_lower.len(),
        c.ci95_upper.len(),
        c.raw_mean.len(),
    ];
    if lengths.iter().any(|&l| l != n) {
        anyhow::bail!("a curve's columns differ in length: {n} episodes, {lengths:?} values");
    }
    let mut out = csv::Writer::from_writer(Vec::new());
    out.write_record([
        "episode",
        "mean",
        "std_error",
        "ci95_lower",
        "ci95_upper",
        "raw_mean",
    ])?;
    for i in 0..n {
        out.write_record([
            c.episodes[i].to_string(),
            c.mean[i].to_string(),
            c.std_error[i].to_string(),
            c.ci95_lower[i].to_string(),
            c.ci95_upper[i].to_string(),
            c.raw_mean[i].to_string(),
        ])?;
    }
    Ok(String::from_utf8(out.into_inner()?)?)
}

/// Seconds between plain progress lines, wherever a run reports them in
/// lines (`atx` writing to a log, the Python package): the environment
/// variable `ATX_PROGRESS_INTERVAL`, a number of seconds from 0 to 10^6,
/// else 5.
pub fn progress_interval() -> f64 {
    std::env::var("ATX_PROGRESS_INTERVAL")
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(5.0)
        .min(1e6)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_position_of_bad_utf8_is_line_and_column() {
        let bytes: Vec<u8> = b"..G\n.\xffx\n".to_vec();
        let bytes = bytes.as_slice();
        let e = std::str::from_utf8(bytes).unwrap_err();
        assert_eq!(utf8_position(bytes, e), "2:2");
    }

    #[cfg(unix)]
    #[test]
    fn atomic_writes_keep_modes_and_follow_links() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.txt");
        fs::write(&file, "old").unwrap();
        fs::set_permissions(&file, fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&file, b"new").unwrap();
        assert_eq!(fs::metadata(&file).unwrap().permissions().mode() & 0o777, 0o640);
        let link = dir.path().join("link.txt");
        std::os::unix::fs::symlink("a.txt", &link).unwrap();
        write_atomic(&link, b"through").unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(fs::read_to_string(&file).unwrap(), "through");
        assert!(write_atomic(dir.path(), b"x").is_err());
    }
}
