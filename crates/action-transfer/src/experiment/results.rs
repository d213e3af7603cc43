//! The results directory: a self-contained, resumable record of one
//! experiment's runs, and the atomic writer every result goes through.
//!
//! ```text
//! DIR/config.toml            the effective config (map paths point into DIR/maps)
//! DIR/maps/*.txt             the maps used
//! DIR/manifest.sha256        SHA-256 of every input, set and run (`sha256sum -c` reads it)
//! DIR/shard.json             which shard this is (--shard runs only)
//! DIR/sets/<curve>.json      the action sets
//! DIR/runs/<curve>/<i>.csv   one file per completed run (episode,value: the greedy policy's value at each checkpoint)
//! DIR/curves/<curve>.csv     mean curves with standard error and 95% intervals
//! DIR/figure8.png, .svg      the four-panel plot
//! DIR/REPORT.md              orderings, claims, sizes
//! ```
//!
//! Every file is written atomically, so an interrupted run leaves only
//! complete files; a run file is the unit of resumption. Each file's hash
//! is appended to the manifest before the file is written (one line per
//! write; the last line for a file counts; a torn last line is ignored), and
//! the manifest is rewritten sorted, one line per file, when a command
//! completes.
//!
//! The manifest is what makes the directory trustworthy, so reading
//! requires it: a directory without one is refused (not recomputed: an
//! edited `config.toml` would silently become the experiment), and every
//! file read must be listed in it with its hash; a missing line is damage,
//! never permission. A run file or set that is not listed, does not parse,
//! or (a run file) does not match its hash is damaged: it is recomputed,
//! and the run says so (`merge`, which does not compute, refuses it). So is
//! a run with a value that is not finite or beyond the value bound, or not
//! evaluated at the configuration's checkpoints. An input (the config, a
//! map, the shard record) that is not listed or does not match its hash,
//! or a well-formed set that does not match its hash, was edited: that is
//! an error naming the file. Every file is read through [`crate::files`]:
//! only a regular file, within the limit of its kind; a run file or set
//! over its limit is damaged.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use sha2::{Digest, Sha256};

use super::plan::{CurveId, Shard};
use super::runner::Store;
use crate::action_set::ActionSet;
use crate::error::RunError;
use crate::files;
use crate::learn::LearningCurve;
use crate::mdp::{ActionSpace, MAX_VALUE_BOUND};

/// Why the results directory could not be read or written (one line,
/// naming the file).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct StoreError(pub String);

impl From<RunError> for StoreError {
    fn from(e: RunError) -> Self {
        StoreError(e.to_string())
    }
}

type Result<T> = std::result::Result<T, StoreError>;

/// Pretty JSON with a final newline.
fn json_text(value: &serde_json::Value) -> String {
    serde_json::to_string_pretty(value).expect("a JSON value serialises") + "\n"
}

/// Checks that `dir` names a directory to keep results in. An empty path
/// names none: joined with a file name it is a file of the current
/// directory, so a run given one would write, and replace, files among
/// whatever the current directory holds.
pub fn check_results_dir(dir: &Path) -> Result<()> {
    if dir.as_os_str().is_empty() {
        return Err(StoreError("an empty path names no directory".into()));
    }
    Ok(())
}

/// The file that writing to `path` replaces: `path` itself, or the end of
/// its chain of symbolic links (which need not exist yet).
pub fn resolve_target(path: &Path) -> Result<PathBuf> {
    let mut current = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&current) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let link = fs::read_link(&current)
                    .map_err(|e| StoreError(format!("cannot read {}: {e}", current.display())))?;
                current = match current.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(current),
        }
    }
    Err(StoreError(format!(
        "{}: too many levels of symbolic links",
        path.display()
    )))
}

/// Checks, before any work, that `path` can take an output: it is absent or
/// a regular file (after following links).
pub fn check_output(path: &Path) -> Result<()> {
    let target = resolve_target(path)?;
    match fs::metadata(&target) {
        Ok(meta) if !meta.is_file() => Err(StoreError(format!(
            "{} exists and is not a regular file ({}); refusing to replace it",
            path.display(),
            crate::files::kind_of(&meta)
        ))),
        _ => Ok(()),
    }
}

/// Writes `contents` to `path` atomically: a temporary file beside the
/// target, then a rename, so neither a reader nor an interrupted or killed
/// process ever sees a half-written file. A symbolic link is followed (its
/// target is replaced); anything that exists and is not a regular file is
/// refused. The file gets the replaced file's mode, or `0666` less the
/// umask. (No fsync: results are safe against interruption, not power loss;
/// a run file damaged by one fails its manifest check and is recomputed on
/// resume.)
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    check_output(path)?;
    let target = resolve_target(path)?;
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir).map_err(|e| StoreError(format!("cannot create {}: {e}", dir.display())))?;
    let existing = fs::metadata(&target).ok().map(|m| m.permissions());
    let mut builder = tempfile::Builder::new();
    builder.prefix(".atx-tmp-");
    #[cfg(unix)]
    {
        // Temporary files are private by default; the result should get the
        // usual permissions (0666 less the umask, applied by the system).
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(fs::Permissions::from_mode(0o666));
    }
    let failed = |e: &dyn std::fmt::Display| StoreError(format!("cannot write {}: {e}", path.display()));
    let mut tmp = builder
        .tempfile_in(dir)
        .map_err(|e| StoreError(format!("cannot write in {}: {e}", dir.display())))?;
    tmp.write_all(contents).map_err(|e| failed(&e))?;
    if let Some(permissions) = existing {
        fs::set_permissions(tmp.path(), permissions).map_err(|e| failed(&e))?;
    }
    tmp.persist(&target).map_err(|e| failed(&e))?;
    Ok(())
}

/// The manifest's file name.
pub(crate) const MANIFEST: &str = "manifest.sha256";
/// The shard record's file name.
pub(crate) const SHARD: &str = "shard.json";

/// A results directory.
#[derive(Debug)]
pub struct ResultsDir {
    dir: PathBuf,
    /// Relative path -> SHA-256 (hex) of its contents when written.
    hashes: Mutex<BTreeMap<String, String>>,
    /// Files found damaged.
    damaged: Mutex<Damaged>,
}

/// Damaged files: found and not reported yet (relative path, why), and
/// every file reported so far.
#[derive(Debug, Default)]
struct Damaged {
    pending: Vec<(String, String)>,
    reported: std::collections::BTreeSet<String>,
}

/// SHA-256 of `bytes`, in hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Parses manifest text: `<64 hex digits>  <path>` per line; the last line
/// for a path counts; malformed lines (a torn append) are skipped.
pub fn parse_manifest(text: &str) -> BTreeMap<String, String> {
    let mut hashes = BTreeMap::new();
    for line in text.lines() {
        if let Some((hash, path)) = line.split_once("  ")
            && hash.len() == 64
            && hash.bytes().all(|b| b.is_ascii_hexdigit())
            && !path.is_empty()
        {
            hashes.insert(path.to_string(), hash.to_ascii_lowercase());
        }
    }
    hashes
}

/// Whether a file is listed in the manifest with the hash of its contents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Listed {
    /// Listed, with this hash.
    Matches,
    /// Listed with another hash: changed since it was written.
    Differs,
    /// Not listed: nothing vouches for it.
    Unlisted,
}

impl ResultsDir {
    /// An existing results directory `dir`, with its manifest read. The
    /// manifest is required: without it no file in the directory can be
    /// checked against what the experiment wrote (an edited `config.toml`
    /// would silently become the experiment), so a directory without one
    /// is refused rather than recomputed.
    pub fn at(dir: &Path) -> Result<Self> {
        check_results_dir(dir)?;
        let path = dir.join(MANIFEST);
        let hashes = match files::read(&path, &files::MANIFEST) {
            Ok(bytes) => parse_manifest(&String::from_utf8_lossy(&bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(StoreError(format!(
                    "{} has no {MANIFEST}, so its files cannot be checked against what the experiment \
                     wrote; restore it, or start a new results directory",
                    dir.display()
                )));
            }
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
        Ok(Self::with_hashes(dir, hashes))
    }

    fn with_hashes(dir: &Path, hashes: BTreeMap<String, String>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            hashes: Mutex::new(hashes),
            damaged: Mutex::new(Default::default()),
        }
    }

    /// Makes a new results directory `dir` (absent or empty) holding `maps`
    /// (stored name, text) under `maps/`, the shard record, and
    /// `config.toml` = `config_text`, each hashed into the manifest.
    pub fn create(
        dir: &Path,
        maps: &[(String, String)],
        shard: Option<Shard>,
        config_text: &str,
    ) -> Result<Self> {
        check_results_dir(dir)?;
        if dir.exists() && fs::read_dir(dir).map(|mut d| d.next().is_some()).unwrap_or(true) {
            return Err(StoreError(format!(
                "{} exists and is not an experiment's results directory",
                dir.display()
            )));
        }
        fs::create_dir_all(dir).map_err(|e| StoreError(format!("cannot create {}: {e}", dir.display())))?;
        let store = Self::with_hashes(dir, BTreeMap::new());
        for (name, contents) in maps {
            store.write(&format!("maps/{name}"), contents.as_bytes())?;
        }
        if let Some(s) = shard {
            let record = serde_json::json!({"index": s.index, "count": s.count});
            store.write(SHARD, json_text(&record).as_bytes())?;
        }
        store.write("config.toml", config_text.as_bytes())?;
        Ok(store)
    }

    /// The first of `maps` (stored name, text) whose stored copy differs.
    pub fn differing_map<'m>(&self, maps: &'m [(String, String)]) -> Option<&'m str> {
        maps.iter()
            .find(|(name, contents)| {
                files::read_text(&self.path(&format!("maps/{name}")), &files::MAP).unwrap_or_default()
                    != *contents
            })
            .map(|(name, _)| name.as_str())
    }

    /// The shard recorded in the directory, if it is one (its record must
    /// match the manifest).
    pub fn shard(&self) -> Result<Option<Shard>> {
        let path = self.dir.join(SHARD);
        let bytes = match files::read(&path, &files::RECORD) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
        self.verify(SHARD, &bytes)?;
        let text = String::from_utf8_lossy(&bytes);
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| StoreError(format!("{}: {e}", path.display())))?;
        match (doc["index"].as_u64(), doc["count"].as_u64()) {
            (Some(i), Some(n)) if i < n => Ok(Some(Shard {
                index: i as usize,
                count: n as usize,
            })),
            _ => Err(StoreError(format!(
                "{}: expected {{\"index\": I, \"count\": N}} with I < N",
                path.display()
            ))),
        }
    }

    /// The directory must hold `wanted` (a shard, or the whole experiment).
    pub fn check_shard(&self, wanted: Option<Shard>) -> Result<()> {
        let stored = self.shard()?;
        if stored != wanted {
            let name = |s: Option<Shard>| {
                s.map_or("the whole experiment".to_string(), |s| {
                    format!("shard {}/{}", s.index, s.count)
                })
            };
            return Err(StoreError(format!(
                "{} holds {}, not {}; run it with {}",
                self.dir.display(),
                name(stored),
                name(wanted),
                stored.map_or("no --shard".to_string(), |s| format!(
                    "--shard {}/{}",
                    s.index, s.count
                ))
            )));
        }
        Ok(())
    }

    /// Checks the input files `relatives` (the maps) against the manifest.
    pub fn verify_inputs(&self, relatives: &[String]) -> Result<()> {
        for relative in relatives {
            self.read_listed(relative, &files::MAP)?;
        }
        Ok(())
    }

    /// The contents of `relative` (within `limit`), which must be listed
    /// in the manifest with their hash: an input, or a file copied from
    /// this directory into another.
    pub fn read_listed(&self, relative: &str, limit: &files::Limit) -> Result<Vec<u8>> {
        let path = self.path(relative);
        let bytes = files::read(&path, limit)
            .map_err(|e| StoreError(format!("cannot read {}: {e}", path.display())))?;
        self.verify(relative, &bytes)?;
        Ok(bytes)
    }

    /// `relative` must be listed in the manifest with the hash of `bytes`:
    /// a file the manifest does not list is not trusted, and one that does
    /// not match was changed.
    pub fn verify(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        match self.listed(relative, bytes) {
            Listed::Matches => Ok(()),
            listed => Err(self.untrusted(relative, listed)),
        }
    }

    /// The error for a file that is not listed, or does not match.
    fn untrusted(&self, relative: &str, listed: Listed) -> StoreError {
        let path = self.path(relative);
        StoreError(if listed == Listed::Unlisted {
            format!(
                "{} is not listed in {MANIFEST}, so it cannot be checked; restore the manifest, or start a \
                 new results directory",
                path.display()
            )
        } else {
            format!(
                "{} was changed after the experiment started (it does not match its SHA-256 in {MANIFEST}); \
                 restore it, or start a new results directory",
                path.display()
            )
        })
    }

    fn listed(&self, relative: &str, bytes: &[u8]) -> Listed {
        let hashes = self.hashes.lock().expect("no poisoning");
        match hashes.get(relative) {
            Some(h) if *h == sha256_hex(bytes) => Listed::Matches,
            Some(_) => Listed::Differs,
            None => Listed::Unlisted,
        }
    }

    /// Records `relative`'s hash in the manifest, then writes it
    /// atomically. In this order an interrupted write leaves a file that is
    /// absent or does not match its line (recomputed), never a file that
    /// the manifest does not list.
    pub fn write(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        self.record(relative, bytes)?;
        write_atomic(&self.path(relative), bytes)
    }

    /// Appends `relative`'s hash to the manifest.
    fn record(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        let hash = sha256_hex(bytes);
        let mut hashes = self.hashes.lock().expect("no poisoning");
        if hashes.get(relative) == Some(&hash) {
            return Ok(());
        }
        let path = self.dir.join(MANIFEST);
        let append = || -> std::io::Result<()> {
            let mut file = fs::OpenOptions::new().create(true).append(true).open(&path)?;
            file.write_all(format!("{hash}  {relative}\n").as_bytes())
        };
        append().map_err(|e| StoreError(format!("cannot write {}: {e}", path.display())))?;
        hashes.insert(relative.to_string(), hash);
        Ok(())
    }

    /// Rewrites the manifest with one line per existing file, sorted.
    pub fn compact_manifest(&self) -> Result<()> {
        let hashes = self.hashes.lock().expect("no poisoning");
        let mut text = String::new();
        for (relative, hash) in hashes.iter() {
            if self.path(relative).is_file() {
                text.push_str(&format!("{hash}  {relative}\n"));
            }
        }
        write_atomic(&self.dir.join(MANIFEST), text.as_bytes())
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A file inside the folder.
    pub fn path(&self, relative: &str) -> PathBuf {
        self.dir.join(relative)
    }

    /// The relative path of a run file.
    pub fn run_file(curve: &str, run: usize) -> String {
        format!("runs/{curve}/{run:04}.csv")
    }

    fn note_damaged(&self, relative: &str, why: String) {
        let mut damaged = self.damaged.lock().expect("no poisoning");
        if !damaged.reported.contains(relative) && !damaged.pending.iter().any(|(f, _)| f == relative) {
            damaged.pending.push((relative.to_string(), why));
        }
    }

    /// Damaged files found since the last call (relative path, why); each
    /// file is returned once.
    pub fn take_damaged(&self) -> Vec<(String, String)> {
        let mut damaged = self.damaged.lock().expect("no poisoning");
        let new = std::mem::take(&mut damaged.pending);
        damaged.reported.extend(new.iter().map(|(f, _)| f.clone()));
        new
    }

    /// A completed run: `None` if its file is missing or damaged (not
    /// listed in the manifest or not matching its hash, does not parse, has
    /// a value that is not finite or beyond the value bound, or is not
    /// evaluated at the episodes `checkpoints`); a damaged file is noted
    /// (see [`take_damaged`](Self::take_damaged)).
    pub fn load_run(&self, curve: &str, run: usize, checkpoints: &[usize]) -> Result<Option<LearningCurve>> {
        let relative = Self::run_file(curve, run);
        Ok(self.check_run(&relative, checkpoints)?.map(|(curve, _)| curve))
    }

    /// The run at `relative` and its bytes, or `None` (see [`load_run`](Self::load_run)).
    pub fn check_run(
        &self,
        relative: &str,
        checkpoints: &[usize],
    ) -> Result<Option<(LearningCurve, Vec<u8>)>> {
        let path = self.path(relative);
        let bytes = match files::read(&path, &files::RUN) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            // A regular file too large to be one is damaged; anything else
            // in its place (a FIFO, a device) is not ours to replace.
            Err(e) if e.kind() == std::io::ErrorKind::FileTooLarge => {
                self.note_damaged(relative, e.to_string());
                return Ok(None);
            }
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
        let checked = match self.listed(relative, &bytes) {
            Listed::Matches => std::str::from_utf8(&bytes)
                .map_err(|_| "not UTF-8 text".to_string())
                .and_then(|text| parse_run(text).map_err(|e| e.to_string()))
                .and_then(|curve| check_checkpoints(&curve.episodes, checkpoints).map(|()| curve)),
            Listed::Differs => Err(format!("it does not match its SHA-256 in {MANIFEST}")),
            Listed::Unlisted => Err(format!("it is not listed in {MANIFEST}")),
        };
        match checked {
            Ok(curve) => Ok(Some((curve, bytes))),
            Err(why) => {
                self.note_damaged(relative, why);
                Ok(None)
            }
        }
    }

    /// Writes a completed run.
    pub fn save_run(&self, curve_id: &str, run: usize, curve: &LearningCurve) -> Result<()> {
        let mut out = csv::Writer::from_writer(Vec::new());
        let csv_error = |e: csv::Error| StoreError(format!("cannot write a run: {e}"));
        out.write_record(["episode", "value"]).map_err(csv_error)?;
        for (e, v) in curve.episodes.iter().zip(&curve.values) {
            out.write_record([e.to_string(), v.to_string()])
                .map_err(csv_error)?;
        }
        let bytes = out
            .into_inner()
            .map_err(|e| StoreError(format!("cannot write a run: {e}")))?;
        self.write(&Self::run_file(curve_id, run), &bytes)
    }

    /// A stored action set: `None` if missing or damaged (does not parse as
    /// a set of this action space, or is not listed in the manifest;
    /// noted). A well-formed set that does not match its hash was edited:
    /// an error.
    pub fn load_set(&self, curve: &str, space: &ActionSpace) -> Result<Option<ActionSet>> {
        let relative = format!("sets/{curve}.json");
        let path = self.path(&relative);
        let bytes = match files::read(&path, &files::ACTION_SET) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            // A regular file too large to be one is damaged; anything else
            // in its place (a FIFO, a device) is not ours to replace.
            Err(e) if e.kind() == std::io::ErrorKind::FileTooLarge => {
                self.note_damaged(&relative, e.to_string());
                return Ok(None);
            }
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
        let parsed = ActionSet::from_json_slice(&bytes, space).map_err(|e| StoreError(e.to_string()));
        match (parsed, self.listed(&relative, &bytes)) {
            (Ok(set), Listed::Matches) => Ok(Some(set)),
            (Ok(_), Listed::Differs) => Err(self.untrusted(&relative, Listed::Differs)),
            (Ok(_), Listed::Unlisted) => {
                self.note_damaged(&relative, format!("it is not listed in {MANIFEST}"));
                Ok(None)
            }
            (Err(e), _) => {
                self.note_damaged(&relative, e.to_string());
                Ok(None)
            }
        }
    }

    /// Writes an action set.
    pub(crate) fn save_set(&self, curve: &str, set: &ActionSet, space: &ActionSpace) -> Result<()> {
        self.write(
            &format!("sets/{curve}.json"),
            json_text(&set.to_json(space)).as_bytes(),
        )
    }

    /// Writes a file copied from another results directory (`merge`).
    pub fn save_copy(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        self.write(relative, bytes)
    }
}

/// The episodes at which a run of `episodes` episodes, evaluated every
/// `every` episodes, is evaluated: before learning, every `every`
/// episodes, and after the last ([`crate::learn::record_curve`]).
pub fn checkpoint_episodes(episodes: usize, every: usize) -> Vec<usize> {
    let every = every.max(1);
    let mut at: Vec<usize> = (0..=episodes).step_by(every).collect();
    if !episodes.is_multiple_of(every) {
        at.push(episodes);
    }
    at
}

/// A run evaluated at `episodes` must be evaluated at `expected`.
fn check_checkpoints(episodes: &[usize], expected: &[usize]) -> std::result::Result<(), String> {
    if episodes.len() != expected.len() {
        return Err(format!(
            "{} checkpoints, expected {}",
            episodes.len(),
            expected.len()
        ));
    }
    match episodes.iter().zip(expected).position(|(e, x)| e != x) {
        Some(i) => Err(format!(
            "checkpoint {} is at episode {}, expected {}",
            i + 1,
            episodes[i],
            expected[i]
        )),
        None => Ok(()),
    }
}

/// Parses a run file (`episode,value` rows; every value finite and within
/// the value bound, [`MAX_VALUE_BOUND`]).
pub fn parse_run(text: &str) -> Result<LearningCurve> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let header = reader
        .headers()
        .map_err(|_| StoreError("not a run file (bad header)".into()))?;
    if header != vec!["episode", "value"] {
        return Err(StoreError("not a run file (bad header)".into()));
    }
    let mut curve = LearningCurve {
        episodes: Vec::new(),
        values: Vec::new(),
    };
    for (i, record) in reader.records().enumerate() {
        let bad = || StoreError(format!("line {}: expected episode,value", i + 2));
        let record = record.map_err(|_| bad())?;
        if record.len() != 2 {
            return Err(bad());
        }
        curve.episodes.push(record[0].parse().map_err(|_| bad())?);
        let value: f64 = record[1].parse().map_err(|_| bad())?;
        if !value.is_finite() || value.abs() > MAX_VALUE_BOUND {
            return Err(StoreError(format!(
                "line {}: the value {} is not a finite number within +-{}",
                i + 2,
                crate::error::number(value),
                crate::error::number(MAX_VALUE_BOUND)
            )));
        }
        curve.values.push(value);
    }
    if !text.ends_with('\n') {
        return Err(StoreError("truncated (no final newline)".into()));
    }
    Ok(curve)
}

/// A [`ResultsDir`] as the runner's [`Store`]: curves by name, sets in the
/// experiment's action space, runs with their expected checkpoints.
#[derive(Debug)]
pub struct DirStore<'a> {
    /// The directory.
    pub dir: &'a ResultsDir,
    /// The shared action space (sets are stored by label).
    pub space: &'a ActionSpace,
    /// The auxiliary tasks' names (curve names).
    pub aux_names: &'a [String],
    /// The episodes at which a complete run is evaluated
    /// ([`checkpoint_episodes`]).
    pub checkpoints: &'a [usize],
}

impl Store for DirStore<'_> {
    type Error = StoreError;

    fn load_set(&self, curve: CurveId) -> Result<Option<ActionSet>> {
        self.dir.load_set(&curve.name(self.aux_names), self.space)
    }

    fn save_set(&self, curve: CurveId, set: &ActionSet) -> Result<()> {
        self.dir.save_set(&curve.name(self.aux_names), set, self.space)
    }

    fn has_run(&self, curve: CurveId, run: usize) -> Result<bool> {
        Ok(self
            .dir
            .load_run(&curve.name(self.aux_names), run, self.checkpoints)?
            .is_some())
    }

    fn save_run(&self, curve: CurveId, run: usize, learned: &LearningCurve) -> Result<()> {
        self.dir.save_run(&curve.name(self.aux_names), run, learned)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::{GridWorld, Map};
    use crate::learn::{QLearning, learning_curve};

    #[test]
    fn checkpoint_episodes_are_where_learning_curves_are_evaluated() {
        let map = Map::parse("...\n..G\n", false).unwrap();
        let (mdp, _) = GridWorld::default().compile(&map).unwrap();
        let full = ActionSet::full(mdp.n_actions());
        for (episodes, every) in [(200, 50), (250, 100), (7, 3), (3, 10), (1, 1)] {
            let mut rng = crate::rng::stream(1, "test", 0);
            let curve = learning_curve(&mdp, &full, &QLearning::paper(episodes), every, &mut rng).unwrap();
            assert_eq!(
                checkpoint_episodes(episodes, every),
                curve.episodes,
                "{episodes}/{every}"
            );
        }
    }

    #[test]
    fn run_values_must_be_finite_and_within_the_value_bound() {
        assert_eq!(parse_run("episode,value\n0,-1e30\n").unwrap().values, [-1e30]);
        for bad in ["NaN", "inf", "-inf", "1e31", "-1.5e30", "1e308"] {
            let e = parse_run(&format!("episode,value\n0,1\n100,{bad}\n")).unwrap_err();
            assert!(e.0.starts_with("line 3: the value"), "{bad}: {e}");
        }
        assert_eq!(
            check_checkpoints(&[0, 100, 150], &[0, 100, 200]),
            Err("checkpoint 3 is at episode 150, expected 200".into())
        );
        assert_eq!(
            check_checkpoints(&[0, 100], &[0, 100, 200]),
            Err("2 checkpoints, expected 3".into())
        );
        assert_eq!(check_checkpoints(&[0, 100], &[0, 100]), Ok(()));
    }

    #[test]
    fn a_directory_without_its_manifest_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let store =
            ResultsDir::create(dir.path(), &[("a.txt".into(), "G\n".into())], None, "x = 1\n").unwrap();
        store.verify_inputs(&["maps/a.txt".into()]).unwrap();
        // Written files are listed before they are written.
        let listed = parse_manifest(&fs::read_to_string(dir.path().join(MANIFEST)).unwrap());
        assert_eq!(listed.keys().collect::<Vec<_>>(), ["config.toml", "maps/a.txt"]);
        fs::write(dir.path().join("maps/b.txt"), "G\n").unwrap();
        let e = ResultsDir::at(dir.path())
            .unwrap()
            .verify_inputs(&["maps/b.txt".into()])
            .unwrap_err();
        assert!(e.0.contains("maps/b.txt is not listed in manifest.sha256"), "{e}");
        fs::remove_file(dir.path().join(MANIFEST)).unwrap();
        let e = ResultsDir::at(dir.path()).unwrap_err();
        assert!(e.0.contains("has no manifest.sha256"), "{e}");
    }

    #[test]
    fn an_empty_path_is_no_results_directory() {
        // Joined with a file name, "" is a file of the current directory:
        // neither creating nor reading may start there.
        let empty = Path::new("");
        let e = ResultsDir::create(empty, &[("a.txt".into(), "G\n".into())], None, "x = 1\n").unwrap_err();
        assert_eq!(e.0, "an empty path names no directory");
        assert_eq!(
            ResultsDir::at(empty).unwrap_err().0,
            "an empty path names no directory"
        );
        assert!(check_results_dir(Path::new(".")).is_ok());
    }
}
