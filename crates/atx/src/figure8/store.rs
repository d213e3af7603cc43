//! The results directory: a self-contained, resumable record of one
//! configuration's runs.
//!
//! ```text
//! DIR/config.toml            the effective config (map paths point into DIR/maps)
//! DIR/maps/*.txt             the maps used
//! DIR/sets/<curve>.json      the action sets
//! DIR/runs/<curve>/<i>.csv   one file per completed run (episode,value,best)
//! DIR/curves/<curve>.csv     mean curves with standard error and 95% intervals
//! DIR/figure8.png, .svg      the four-panel plot
//! DIR/REPORT.md              orderings, claims, sizes
//! ```
//!
//! Every file is written atomically, so an interrupted run leaves only
//! complete files; a run file is the unit of resumption.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use action_transfer::learn::LearningCurve;
use action_transfer::mdp::ActionSpace;
use action_transfer::transfer::ActionSet;
use anyhow::{Context, Result, anyhow, bail};

use super::config::{Config, stem};
use crate::io::{json_text, write_atomic};

/// A results directory.
pub struct Store {
    dir: PathBuf,
}

impl Store {
    /// Opens `dir` for `config` (already rewritten to point into
    /// `dir/maps`), creating it if needed. A directory that holds another
    /// configuration or other maps is an error and is left untouched.
    pub fn open(dir: &Path, config: &Config, maps: &[(String, String)]) -> Result<Self> {
        let store = Self {
            dir: dir.to_path_buf(),
        };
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
        } else {
            if dir.exists() && fs::read_dir(dir).map(|mut d| d.next().is_some()).unwrap_or(false) {
                bail!(
                    "{} exists and is not an experiment's results directory",
                    dir.display()
                );
            }
            for (name, contents) in maps {
                write_atomic(&dir.join("maps").join(name), contents.as_bytes())?;
            }
            write_atomic(&config_path, text.as_bytes())?;
        }
        Ok(store)
    }

    /// An existing results directory (for `--resume` and `merge`).
    pub fn existing(dir: &Path) -> Result<(Self, Config)> {
        let path = dir.join("config.toml");
        let text = fs::read_to_string(&path)
            .with_context(|| format!("{} is not a results directory (no config.toml)", dir.display()))?;
        let config = Config::parse(&text, &[], &path.display().to_string())?;
        Ok((
            Self {
                dir: dir.to_path_buf(),
            },
            config,
        ))
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// A file inside the folder.
    pub fn path(&self, relative: &str) -> PathBuf {
        self.dir.join(relative)
    }

    fn run_path(&self, curve: &str, run: usize) -> PathBuf {
        self.dir.join("runs").join(curve).join(format!("{run:04}.csv"))
    }

    /// A completed run, if its file is there and has `checkpoints` rows.
    pub fn load_run(&self, curve: &str, run: usize, checkpoints: usize) -> Result<Option<LearningCurve>> {
        let path = self.run_path(curve, run);
        if !path.exists() {
            return Ok(None);
        }
        let text = fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let curve = parse_run(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        if curve.episodes.len() != checkpoints {
            bail!(
                "{}: {} checkpoints, expected {checkpoints}",
                path.display(),
                curve.episodes.len()
            );
        }
        Ok(Some(curve))
    }

    /// Writes a completed run.
    pub fn save_run(&self, curve_id: &str, run: usize, curve: &LearningCurve) -> Result<()> {
        let mut text = String::from("episode,value,best\n");
        for ((e, v), b) in curve.episodes.iter().zip(&curve.values).zip(&curve.best) {
            writeln!(text, "{e},{v},{b}")?;
        }
        write_atomic(&self.run_path(curve_id, run), text.as_bytes())
    }

    /// A stored action set.
    pub fn load_set(&self, curve: &str, space: &ActionSpace) -> Result<Option<ActionSet>> {
        let path = self.dir.join("sets").join(format!("{curve}.json"));
        if !path.exists() {
            return Ok(None);
        }
        let text = fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let doc: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Ok(Some(
            ActionSet::from_json(&doc, space).map_err(|e| anyhow!("{}: {e}", path.display()))?,
        ))
    }

    /// Writes an action set.
    pub fn save_set(&self, curve: &str, set: &ActionSet, space: &ActionSpace) -> Result<()> {
        let path = self.dir.join("sets").join(format!("{curve}.json"));
        write_atomic(&path, json_text(&set.to_json(space))?.as_bytes())
    }
}

fn parse_run(text: &str) -> Result<LearningCurve> {
    let mut lines = text.lines();
    if lines.next() != Some("episode,value,best") {
        bail!("not a run file (bad header)");
    }
    let mut curve = LearningCurve {
        episodes: Vec::new(),
        values: Vec::new(),
        best: Vec::new(),
    };
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let bad = || anyhow!("line {}: expected episode,value,best", i + 2);
        if fields.len() != 3 {
            return Err(bad());
        }
        curve.episodes.push(fields[0].parse().map_err(|_| bad())?);
        curve.values.push(fields[1].parse().map_err(|_| bad())?);
        curve.best.push(fields[2].parse().map_err(|_| bad())?);
    }
    Ok(curve)
}

/// Names the first top-level key where two configs differ.
fn first_difference(a: &Config, b: &Config) -> String {
    let (ta, tb): (toml::Table, toml::Table) = (
        toml::Table::try_from(a).expect("serialisable"),
        toml::Table::try_from(b).expect("serialisable"),
    );
    for (key, value) in &ta {
        if tb.get(key) != Some(value) {
            return format!("`{key}` differs");
        }
    }
    "the configurations differ".into()
}

/// The config as stored in a results directory: map paths point into
/// `maps/`, so the directory is self-contained.
pub fn rewrite_paths(config: &Config) -> Config {
    let mut stored = config.clone();
    stored.primary = format!("maps/{}.txt", stem(&config.primary));
    stored.auxiliary = config
        .auxiliary
        .iter()
        .map(|p| format!("maps/{}.txt", stem(p)))
        .collect();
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
        let shipped = rewrite_paths(&Config::parse(DEFAULT_CONFIG, &[], "shipped").unwrap());
        let committed = include_str!("../../../../docs/figure8/config.toml");
        assert_eq!(
            committed,
            shipped.to_toml(),
            "re-run `atx figure8` and copy results/figure8 to docs/figure8"
        );
    }
}
