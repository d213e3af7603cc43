//! Parameters spelt in TOML and overridden from the command line with
//! `--set KEY=VALUE` (dotted keys, TOML values): `atx figure8`'s config,
//! and the learner of `atx learn` and `atx transfer`, which use the same
//! keys as the config's `[learner]` section (the library's
//! [`QLearning`], spelt once).

use serde::de::DeserializeOwned;

use crate::error::{ConfigError, ParamError, bail_config as bail};
use crate::learn::QLearning;
use crate::transfer::Readmission;

type Result<T> = std::result::Result<T, ConfigError>;

/// Splits `--set` arguments into `(key, value)` pairs.
pub fn parse_sets(items: &[String]) -> Result<Vec<(String, String)>> {
    items
        .iter()
        .map(|item| {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| ConfigError::new(format!("--set takes KEY=VALUE, found {item:?}")))?;
            Ok((k.trim().to_string(), v.trim().to_string()))
        })
        .collect()
}

/// Applies `overrides` to `table` in order; every key must already exist.
pub fn apply(table: &mut toml::Table, overrides: &[(String, String)]) -> Result<()> {
    for (key, value) in overrides {
        set_key(table, key, value).map_err(|e| e.context(format_args!("override {key}={value}")))?;
    }
    Ok(())
}

/// Deserialises `table`, naming the key that does not fit
/// (`rtp.phi: invalid type: string "abc", expected f64`); `source` names
/// where the text came from.
pub fn deserialize<T: DeserializeOwned>(table: toml::Table, source: &str) -> Result<T> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(
        |e: serde_path_to_error::Error<toml::de::Error>| {
            let path = e.path().to_string();
            let message = e.into_inner().message().to_string();
            if path == "." || message.contains(&format!("`{path}`")) {
                ConfigError::new(format!("{source}: {message}"))
            } else {
                ConfigError::new(format!("{source}: {path}: {message}"))
            }
        },
    )
}

/// A parameter error with its key under `section` (`learner.alpha`).
pub fn in_section(section: &str, e: ParamError) -> ConfigError {
    ConfigError::new(format!("invalid parameter `{section}.{}`: {}", e.name, e.message))
}

/// Checks a learner's parameters and sizes, naming keys under `section`
/// (`""`: the keys alone, as the Python package names its arguments).
pub fn check_learner(section: &str, learner: &QLearning) -> Result<()> {
    use super::limits::{MAX_EPISODES, MAX_STEPS, MAX_TILINGS, check_count};
    use crate::learn::ActionCoding;
    let key = |name: &str| {
        if section.is_empty() {
            name.to_string()
        } else {
            format!("{section}.{name}")
        }
    };
    check_count(&key("episodes"), learner.episodes, MAX_EPISODES)?;
    check_count(&key("steps_per_episode"), learner.steps_per_episode, MAX_STEPS)?;
    if let ActionCoding::TileCoded { tilings, .. } = learner.coding {
        check_count(&key("tilings"), tilings, MAX_TILINGS)?;
    }
    // The state tiling's own check names its keys (`state_tilings`, 1 to
    // 64; `state_tile_width`); how many tiles it makes depends on the
    // task's box, and is checked with the run's memory budget.
    learner.check_ref().map_err(|e| {
        if section.is_empty() {
            ConfigError::new(e.keyed())
        } else {
            in_section(section, e)
        }
    })
}

/// `default` with `--set learner.KEY=VALUE` overrides applied (the keys of
/// `atx figure8`'s `[learner]` section), checked.
pub fn learner(default: &QLearning, sets: &[String]) -> Result<QLearning> {
    Ok(learner_table(default, sets, None)?.0)
}

/// [`learner`] for a learner that may re-admit excluded actions (`atx
/// learn`): `readmit` says whether it does (`--readmit`), and `--set
/// readmit.KEY=VALUE` sets the [`Readmission`]'s keys (and so turns it on).
/// Returns the learner and the checked readmission.
pub fn learner_readmitting(
    default: &QLearning,
    sets: &[String],
    readmit: bool,
) -> Result<(QLearning, Option<Readmission>)> {
    let (learner, readmit) = learner_table(default, sets, Some(readmit))?;
    if let Some(r) = &readmit {
        r.check()
            .and_then(|()| r.check_start(learner.initial_q))
            .map_err(|e| ConfigError::new(e.keyed()))?;
    }
    Ok((learner, readmit))
}

/// The learner (and, if `readmit` is `Some`, the readmission switch) with
/// `sets` applied, the learner checked.
fn learner_table(
    default: &QLearning,
    sets: &[String],
    readmit: Option<bool>,
) -> Result<(QLearning, Option<Readmission>)> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Section {
        learner: QLearning,
        #[serde(default, with = "crate::transfer::readmit_key")]
        readmit: Option<Readmission>,
    }
    let sets = parse_sets(sets)?;
    if sets.iter().any(|(k, _)| k == "learner.episodes") {
        bail!("--set learner.episodes: give the number of episodes with --episodes");
    }
    if sets.iter().any(|(k, _)| k == "memory_limit") {
        bail!("--set memory_limit: give the limit with --memory-limit");
    }
    let mut table = toml::Table::new();
    table.insert(
        "learner".into(),
        toml::Value::try_from(default).expect("a learner serialises"),
    );
    if let Some(on) = readmit {
        table.insert("readmit".into(), toml::Value::Boolean(on));
    }
    apply(&mut table, &sets)?;
    let section = deserialize::<Section>(table, "--set")?;
    check_learner("learner", &section.learner)?;
    Ok((section.learner, section.readmit))
}

/// The keys of a config's `[gymnasium]` section that may be absent (and so
/// may be set by an override that finds no key to replace): its `bounds`.
const GYMNASIUM_OPTIONAL_KEYS: &[&str] = &["bounds"];

/// The config's top-level keys that may be absent (they take their
/// defaults, and are written only when they differ from them): its
/// `memory_limit`.
const TOP_OPTIONAL_KEYS: &[&str] = &["memory_limit"];

/// The switches that also take a table of options: `readmit = true`, or
/// `readmit.share = 0.2` (which turns it on).
const OPTION_TABLES: &[&str] = &["readmit"];

/// Sets `a.b.c = value` in a TOML table; the key must already exist (so a
/// typo is an error, not a silently ignored setting), or be one of a
/// learner's or the `[gymnasium]` section's optional keys (absent when at
/// their default; `deny_unknown_fields` still refuses them elsewhere).
fn set_key(table: &mut toml::Table, key: &str, value: &str) -> Result<()> {
    let parsed: toml::Value = match format!("x = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("x").expect("the key just parsed"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let mut parts = key.split('.').peekable();
    let mut current = table;
    // Below a table of options whose keys are all optional, any key goes
    // (the type's `deny_unknown_fields` still refuses a misspelt one).
    let mut open = false;
    let mut top = true;
    while let Some(part) = parts.next() {
        if parts.peek().is_none() {
            let optional = QLearning::OPTIONAL_KEYS.contains(&part)
                || GYMNASIUM_OPTIONAL_KEYS.contains(&part)
                || (top && TOP_OPTIONAL_KEYS.contains(&part));
            if !open && !current.contains_key(part) && !optional {
                bail!("unknown key {key:?}");
            }
            current.insert(part.to_string(), parsed);
            return Ok(());
        }
        // A switch spelt `true`/`false` that also takes a table of options
        // (`readmit`): a dotted key below it turns it into that table.
        if OPTION_TABLES.contains(&part) && current.contains_key(part) {
            open = true;
            if let Some(toml::Value::Boolean(_)) = current.get(part) {
                current.insert(part.to_string(), toml::Value::Table(toml::Table::new()));
            }
        }
        current = current
            .get_mut(part)
            .and_then(toml::Value::as_table_mut)
            .ok_or_else(|| ConfigError::new(format!("unknown key {key:?}")))?;
        top = false;
    }
    bail!("empty key")
}
