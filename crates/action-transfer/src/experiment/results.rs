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
//! complete files; a run file is the unit of resumption. Each written file's
//! hash is appended to the manifest (one line per write; the last line for a
//! file counts; a torn last line is ignored) and the manifest is rewritten
//! sorted, one line per file, when a command completes. On reading, a run
//! file or set that does not parse, or a run file that does not match its
//! hash, is damaged: it is recomputed, and the run says so. An input (the
//! config, a map) or a well-formed set that does not match its hash was
//! edited: that is an error naming the file. Every file is read through
//! [`crate::files`]: only a regular file, within the limit of its kind; a
//! run file or set over its limit is damaged.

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
use crate::mdp::ActionSpace;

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
pub const MANIFEST: &str = "manifest.sha256";
/// The shard record's file name.
pub const SHARD: &str = "shard.json";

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

impl ResultsDir {
    /// The directory `dir` with its manifest read (an absent manifest is empty).
    pub fn at(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let hashes = match files::read(&path, &files::MANIFEST) {
            Ok(bytes) => parse_manifest(&String::from_utf8_lossy(&bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            hashes: Mutex::new(hashes),
            damaged: Mutex::new(Default::default()),
        })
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
        if dir.exists() && fs::read_dir(dir).map(|mut d| d.next().is_some()).unwrap_or(true) {
            return Err(StoreError(format!(
                "{} exists and is not an experiment's results directory",
                dir.display()
            )));
        }
        let store = Self::at(dir)?;
        for (name, contents) in maps {
            store.write(&format!("maps/{name}"), contents.as_bytes())?;
        }
        if let Some(s) = shard {
            let record = serde_json::json!({"index": s.index, "count": s.count});
            write_atomic(&dir.join(SHARD), json_text(&record).as_bytes())?;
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

    /// The shard recorded in the directory, if it is one.
    pub fn shard(&self) -> Result<Option<Shard>> {
        let path = self.dir.join(SHARD);
        let text = match files::read_text(&path, &files::RECORD) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreError(format!("cannot read {}: {e}", path.display()))),
        };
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
            let path = self.dir.join(relative);
            let bytes = files::read(&path, &files::MAP)
                .map_err(|e| StoreError(format!("cannot read map {}: {e}", path.display())))?;
            self.verify(relative, &bytes)?;
        }
        Ok(())
    }

    /// `relative` must match its manifest hash, if it has one.
    pub fn verify(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        if self.hash_differs(relative, bytes) {
            return Err(StoreError(format!(
                "{} was changed after the experiment started (it does not match its SHA-256 in {}); \
                 restore it, or start a new results directory",
                self.path(relative).display(),
                MANIFEST
            )));
        }
        Ok(())
    }

    fn hash_differs(&self, relative: &str, bytes: &[u8]) -> bool {
        let hashes = self.hashes.lock().expect("no poisoning");
        hashes.get(relative).is_some_and(|h| *h != sha256_hex(bytes))
    }

    /// Writes `relative` atomically and records its hash.
    pub fn write(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        write_atomic(&self.path(relative), bytes)?;
        self.record(relative, bytes)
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

    /// A completed run: `None` if its file is missing or damaged (does not
    /// parse, has not `checkpoints` rows, or does not match its hash); a
    /// damaged file is noted (see [`take_damaged`](Self::take_damaged)).
    pub fn load_run(&self, curve: &str, run: usize, checkpoints: usize) -> Result<Option<LearningCurve>> {
        let relative = Self::run_file(curve, run);
        Ok(self.check_run(&relative, checkpoints)?.map(|(curve, _)| curve))
    }

    /// The run at `relative` and its bytes, or `None` (see [`load_run`](Self::load_run)).
    pub fn check_run(&self, relative: &str, checkpoints: usize) -> Result<Option<(LearningCurve, Vec<u8>)>> {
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
        if self.hash_differs(relative, &bytes) {
            self.note_damaged(relative, format!("it does not match its SHA-256 in {MANIFEST}"));
            return Ok(None);
        }
        let parsed = std::str::from_utf8(&bytes)
            .map_err(|_| StoreError("not UTF-8 text".into()))
            .and_then(parse_run);
        match parsed {
            Ok(curve) if curve.episodes.len() == checkpoints => {
                // A file written before its hash was recorded (an interrupted
                // run, or a directory from before manifests).
                self.record(relative, &bytes)?;
                Ok(Some((curve, bytes)))
            }
            Ok(curve) => {
                self.note_damaged(
                    relative,
                    format!("{} checkpoints, expected {checkpoints}", curve.episodes.len()),
                );
                Ok(None)
            }
            Err(e) => {
                self.note_damaged(relative, e.to_string());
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
    /// a set of this action space; noted). A well-formed set that does not
    /// match its hash was edited: an error.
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
        let parsed = serde_json::from_slice::<serde_json::Value>(&bytes)
            .map_err(|e| StoreError(e.to_string()))
            .and_then(|doc| ActionSet::from_json(&doc, space).map_err(|e| StoreError(e.to_string())));
        match parsed {
            Ok(set) => {
                self.verify(&relative, &bytes)?;
                self.record(&relative, &bytes)?;
                Ok(Some(set))
            }
            Err(e) => {
                self.note_damaged(&relative, e.to_string());
                Ok(None)
            }
        }
    }

    /// Writes an action set.
    pub fn save_set(&self, curve: &str, set: &ActionSet, space: &ActionSpace) -> Result<()> {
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

/// Parses a run file (`episode,value` rows).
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
        curve.values.push(record[1].parse().map_err(|_| bad())?);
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
    /// Checkpoints of a complete run.
    pub checkpoints: usize,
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
