//! The results directory: a self-contained, resumable record of one
//! configuration's runs.
//!
//! ```text
//! DIR/config.toml            the effective config (map paths point into DIR/maps)
//! DIR/maps/*.txt             the maps used
//! DIR/manifest.sha256        SHA-256 of every input, set and run (`sha256sum -c` reads it)
//! DIR/shard.json             which shard this is (--shard runs only)
//! DIR/sets/<curve>.json      the action sets
//! DIR/runs/<curve>/<i>.csv   one file per completed run (episode,value,best)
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
//! edited: that is an error naming the file.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use action_transfer::learn::LearningCurve;
use action_transfer::mdp::ActionSpace;
use action_transfer::transfer::ActionSet;
use anyhow::{Context, Result, anyhow, bail};
use sha2::{Digest, Sha256};

use super::Shard;
use super::config::{Config, stem};
use crate::io::{json_text, write_atomic};

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.sha256";
/// The shard record's file name.
pub const SHARD: &str = "shard.json";

/// A results directory.
pub struct Store {
    dir: PathBuf,
    /// Relative path -> SHA-256 (hex) of its contents when written.
    hashes: Mutex<BTreeMap<String, String>>,
    /// Files found damaged.
    damaged: Mutex<Damaged>,
}

/// Damaged files: found and not reported yet (relative path, why), and
/// every file reported so far.
#[derive(Default)]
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

impl Store {
    fn at(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let hashes = match fs::read(&path) {
            Ok(bytes) => parse_manifest(&String::from_utf8_lossy(&bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(anyhow!("cannot read {}: {e}", path.display())),
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            hashes: Mutex::new(hashes),
            damaged: Mutex::new(Default::default()),
        })
    }

    /// Opens `dir` for `config` (already rewritten to point into
    /// `dir/maps`) and `maps` (stored name, text), creating it if needed. A
    /// directory that holds another configuration, other maps or another
    /// shard is an error and is left untouched.
    pub fn open(
        dir: &Path,
        config: &Config,
        maps: &[(String, String)],
        shard: Option<Shard>,
    ) -> Result<Self> {
        let config_path = dir.join("config.toml");
        let text = config.to_toml();
        if config_path.exists() {
            let existing = fs::read_to_string(&config_path)
                .with_context(|| format!("cannot read {}", config_path.display()))?;
            if existing != text {
                let theirs = Config::parse(&existing, &[], &config_path.display().to_string());
                let detail = match theirs {
                    Ok(theirs) => first_difference(&theirs, config),
                    Err(_) => "it does not parse as a config".into(),
                };
                bail!(
                    "{} holds results of another configuration ({detail}); choose another -o directory, \
                     or continue it with --resume {}",
                    dir.display(),
                    dir.display()
                );
            }
            for (name, contents) in maps {
                let path = dir.join("maps").join(name);
                let stored = fs::read_to_string(&path).unwrap_or_default();
                if stored != *contents {
                    bail!("{} holds results for a different {name}", dir.display());
                }
            }
            let store = Self::at(dir)?;
            store.verify_inputs(config)?;
            store.check_shard(shard)?;
            Ok(store)
        } else {
            if dir.exists() && fs::read_dir(dir).map(|mut d| d.next().is_some()).unwrap_or(true) {
                bail!(
                    "{} exists and is not an experiment's results directory",
                    dir.display()
                );
            }
            let store = Self::at(dir)?;
            for (name, contents) in maps {
                store.write(&format!("maps/{name}"), contents.as_bytes())?;
            }
            if let Some(s) = shard {
                let record = serde_json::json!({"index": s.index, "count": s.count});
                write_atomic(&dir.join(SHARD), json_text(&record)?.as_bytes())?;
            }
            store.write("config.toml", text.as_bytes())?;
            Ok(store)
        }
    }

    /// An existing results directory (for `--resume` and `merge`): its
    /// config, with the config and maps checked against the manifest.
    pub fn existing(dir: &Path) -> Result<(Self, Config)> {
        let path = dir.join("config.toml");
        let text = fs::read_to_string(&path)
            .with_context(|| format!("{} is not a results directory (no config.toml)", dir.display()))?;
        let store = Self::at(dir)?;
        store.verify("config.toml", text.as_bytes())?;
        let config = Config::parse(&text, &[], &path.display().to_string())?;
        store.verify_inputs(&config)?;
        Ok((store, config))
    }

    /// The shard recorded in the directory, if it is one.
    pub fn shard(&self) -> Result<Option<Shard>> {
        let path = self.dir.join(SHARD);
        let text = match fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(anyhow!("cannot read {}: {e}", path.display())),
        };
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        match (doc["index"].as_u64(), doc["count"].as_u64()) {
            (Some(i), Some(n)) if i < n => Ok(Some(Shard {
                index: i as usize,
                count: n as usize,
            })),
            _ => bail!(
                "{}: expected {{\"index\": I, \"count\": N}} with I < N",
                path.display()
            ),
        }
    }

    fn check_shard(&self, wanted: Option<Shard>) -> Result<()> {
        let stored = self.shard()?;
        if stored != wanted {
            let name = |s: Option<Shard>| {
                s.map_or("the whole experiment".to_string(), |s| {
                    format!("shard {}/{}", s.index, s.count)
                })
            };
            bail!(
                "{} holds {}, not {}; run it with {}",
                self.dir.display(),
                name(stored),
                name(wanted),
                stored.map_or("no --shard".to_string(), |s| format!(
                    "--shard {}/{}",
                    s.index, s.count
                ))
            );
        }
        Ok(())
    }

    /// Checks the maps of `config` against the manifest.
    fn verify_inputs(&self, config: &Config) -> Result<()> {
        for relative in std::iter::once(&config.primary).chain(&config.auxiliary) {
            let path = self.dir.join(relative);
            let bytes = fs::read(&path).with_context(|| format!("cannot read map {}", path.display()))?;
            self.verify(relative, &bytes)?;
        }
        Ok(())
    }

    /// `relative` must match its manifest hash, if it has one.
    fn verify(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        if self.hash_differs(relative, bytes) {
            bail!(
                "{} was changed after the experiment started (it does not match its SHA-256 in {}); \
                 restore it, or start a new results directory",
                self.path(relative).display(),
                MANIFEST
            );
        }
        Ok(())
    }

    fn hash_differs(&self, relative: &str, bytes: &[u8]) -> bool {
        let hashes = self.hashes.lock().expect("no poisoning");
        hashes.get(relative).is_some_and(|h| *h != sha256_hex(bytes))
    }

    /// Writes `relative` atomically and records its hash.
    fn write(&self, relative: &str, bytes: &[u8]) -> Result<()> {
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
        append().with_context(|| format!("cannot write {}", path.display()))?;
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
        let bytes = match fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(anyhow!("cannot read {}: {e}", path.display())),
        };
        if self.hash_differs(relative, &bytes) {
            self.note_damaged(relative, format!("it does not match its SHA-256 in {MANIFEST}"));
            return Ok(None);
        }
        let parsed = std::str::from_utf8(&bytes)
            .map_err(|_| anyhow!("not UTF-8 text"))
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
        out.write_record(["episode", "value", "best"])?;
        for ((e, v), b) in curve.episodes.iter().zip(&curve.values).zip(&curve.best) {
            out.write_record([e.to_string(), v.to_string(), b.to_string()])?;
        }
        self.write(&Self::run_file(curve_id, run), &out.into_inner()?)
    }

    /// A stored action set: `None` if missing or damaged (does not parse as
    /// a set of this action space; noted). A well-formed set that does not
    /// match its hash was edited: an error.
    pub fn load_set(&self, curve: &str, space: &ActionSpace) -> Result<Option<ActionSet>> {
        let relative = format!("sets/{curve}.json");
        let path = self.path(&relative);
        let bytes = match fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(anyhow!("cannot read {}: {e}", path.display())),
        };
        let parsed = serde_json::from_slice::<serde_json::Value>(&bytes)
            .map_err(|e| anyhow!("{e}"))
            .and_then(|doc| ActionSet::from_json(&doc, space).map_err(|e| anyhow!("{e}")));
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
            json_text(&set.to_json(space))?.as_bytes(),
        )
    }

    /// Writes a file copied from another results directory (`merge`).
    pub fn save_copy(&self, relative: &str, bytes: &[u8]) -> Result<()> {
        self.write(relative, bytes)
    }
}

/// Parses a run file (`episode,value,best` rows).
pub fn parse_run(text: &str) -> Result<LearningCurve> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let header = reader
        .headers()
        .map_err(|_| anyhow!("not a run file (bad header)"))?;
    if header != vec!["episode", "value", "best"] {
        bail!("not a run file (bad header)");
    }
    let mut curve = LearningCurve {
        episodes: Vec::new(),
        values: Vec::new(),
        best: Vec::new(),
    };
    for (i, record) in reader.records().enumerate() {
        let bad = || anyhow!("line {}: expected episode,value,best", i + 2);
        let record = record.map_err(|_| bad())?;
        if record.len() != 3 {
            return Err(bad());
        }
        curve.episodes.push(record[0].parse().map_err(|_| bad())?);
        curve.values.push(record[1].parse().map_err(|_| bad())?);
        curve.best.push(record[2].parse().map_err(|_| bad())?);
    }
    if !text.ends_with('\n') {
        bail!("truncated (no final newline)");
    }
    Ok(curve)
}

/// Names the first top-level key where two configs differ.
fn first_difference(a: &Config, b: &Config) -> String {
    let (ta, tb): (toml::Table, toml::Table) = (
        toml::Table::try_from(a).expect("serialisable"),
        toml::Table::try_from(b).expect("serialisable"),
    );
    for key in ta.keys().chain(tb.keys()) {
        if ta.get(key) != tb.get(key) {
            return format!("`{key}` differs");
        }
    }
    "the configurations differ".into()
}

/// The names the maps get in `maps/`: each map's file stem, except that a
/// primary whose stem is also an auxiliary map's, with other contents, is
/// stored as `primary` (or `primary-2`, ...: the first name no auxiliary map
/// has), so that two inputs never share a file.
pub fn stored_names(config: &Config, texts: &[String]) -> (String, Vec<String>) {
    let aux: Vec<String> = config.auxiliary.iter().map(|p| stem(p)).collect();
    let collides = |name: &str| {
        aux.iter()
            .zip(&texts[1..])
            .any(|(a, text)| a == name && *text != texts[0])
    };
    let mut primary = stem(&config.primary);
    if collides(&primary) {
        primary = std::iter::once("primary".to_string())
            .chain((2..).map(|i| format!("primary-{i}")))
            .find(|name| !aux.contains(name))
            .expect("a free name");
    }
    (primary, aux)
}

/// The config as stored in a results directory: map paths point into
/// `maps/`, so the directory is self-contained. `names` from
/// [`stored_names`].
pub fn rewrite_paths(config: &Config, names: &(String, Vec<String>)) -> Config {
    let mut stored = config.clone();
    stored.primary = format!("maps/{}.txt", names.0);
    stored.auxiliary = names.1.iter().map(|n| format!("maps/{n}.txt")).collect();
    stored
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure8::config::DEFAULT_CONFIG;

    /// docs/figure8 holds a run of the shipped configuration: if the
    /// configuration changes, the committed results must be made again.
    #[test]
    fn the_committed_results_come_from_the_shipped_config() {
        let config = Config::parse(DEFAULT_CONFIG, &[], "shipped").unwrap();
        let texts = vec![String::new(); 1 + config.auxiliary.len()];
        let shipped = rewrite_paths(&config, &stored_names(&config, &texts));
        let committed = include_str!("../../../../docs/figure8/config.toml");
        assert_eq!(
            committed,
            shipped.to_toml(),
            "re-run `atx figure8` and copy results/figure8 to docs/figure8"
        );
    }

    #[test]
    fn a_primary_named_like_an_auxiliary_map_gets_another_name() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let config = Config::parse(DEFAULT_CONFIG, &o("primary", "\"../alt/aux_a.txt\""), "x").unwrap();
        let mut texts = vec!["aux".to_string(); 1 + config.auxiliary.len()];
        texts[0] = "primary".into();
        let (primary, aux) = stored_names(&config, &texts);
        assert_eq!(primary, "primary");
        assert!(!aux.contains(&primary));
        // The same file used as both shares its name.
        texts[0] = "aux".into();
        assert_eq!(stored_names(&config, &texts).0, "aux_a");
    }

    #[test]
    fn manifests_keep_the_last_line_and_skip_torn_ones() {
        let h = |c: char| c.to_string().repeat(64);
        let text = format!("{}  a\n{}  b\n{}  a\n{}", h('1'), h('2'), h('3'), &h('4')[..10]);
        let m = parse_manifest(&text);
        assert_eq!(m.len(), 2);
        assert_eq!(m["a"], h('3'));
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn damaged_run_files_are_recognised() {
        for bad in [
            "",
            "episode,value,best\n0,1",
            "x\n",
            "episode,value,best\n0,1,2,3\n",
        ] {
            assert!(parse_run(bad).is_err(), "{bad:?}");
        }
        assert_eq!(parse_run("episode,value,best\n0,1,2\n").unwrap().best, [2.0]);
    }
}
