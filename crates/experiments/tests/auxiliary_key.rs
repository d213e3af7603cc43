//! The sweep reuses a cell's auxiliary sets in another cell only when their
//! [`Config::auxiliary_key`]s agree. That key must change whenever the sets
//! can: for every key of every shipped configuration, a changed value either
//! changes the auxiliary key or leaves the sets (T and R of an auxiliary
//! map, and the continuous version's learned O) exactly as they were. A key
//! that the auxiliary tasks read but the key leaves out fails here.

use std::path::{Path, PathBuf};

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::config::Config;
use action_transfer_experiments::figure8::shipped::ConfigSource;
use action_transfer_experiments::figure8::{Experiment, map_texts, open_new};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The sets an auxiliary key must determine: T and R of the first
/// auxiliary map, and O where it is learned (continuous states).
fn auxiliary_sets(exp: &Experiment) -> Vec<ActionSet> {
    exp.tasks.auxiliary_sets(0).expect("the auxiliary task solves")
}

/// Another valid-looking value for a leaf, if there is one to try.
fn another(key: &str, value: &toml::Value) -> Option<toml::Value> {
    use toml::Value;
    Some(match value {
        Value::Boolean(b) => Value::Boolean(!b),
        Value::Integer(i) => Value::Integer(if key == "seed" {
            i + 1
        } else {
            (i * 3 / 2).max(i + 1)
        }),
        Value::Float(x) if *x == 0.0 => Value::Float(0.01),
        Value::Float(x) => Value::Float(x * if *x >= 0.5 && *x < 1.0 { 0.9 } else { 1.5 }),
        Value::Array(items) => {
            let mut items = items.clone();
            items[0] = another(key, &items[0])?;
            Value::Array(items)
        }
        Value::String(s) => Value::String(
            match s.as_str() {
                "q-learning" => "exact",
                "exact" => "q-learning",
                "model" => "observed",
                "observed" => "model",
                "learned" => "including-untrained",
                "including-untrained" => "learned",
                _ => return None, // map paths: their contents are in the key
            }
            .to_string(),
        ),
        _ => return None,
    })
}

fn leaves(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => leaves(&key, t, out),
            _ => out.push((key, v.clone())),
        }
    }
}

fn open(file: &str, overrides: &[(String, String)], dir: &Path) -> Option<Experiment> {
    let path = repo().join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let config = Config::parse(&text, overrides, file).ok()?;
    open_new(config, &ConfigSource::File(path), dir, None).ok()
}

fn check(file: &str, small: &[(&str, &str)]) {
    let tmp = tempfile::tempdir().unwrap();
    let small: Vec<(String, String)> = small
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let base = open(file, &small, &tmp.path().join("base")).expect("the small config opens");
    let (key, sets) = (
        base.config.auxiliary_key(&map_texts(&base).unwrap()),
        auxiliary_sets(&base),
    );
    let table: toml::Table = base.config.to_toml().parse().unwrap();
    let mut all = Vec::new();
    leaves("", &table, &mut all);
    let (mut tried, mut changed_sets) = (0, 0);
    for (i, (leaf, value)) in all.iter().enumerate() {
        let Some(other) = another(leaf, value) else {
            continue;
        };
        let mut overrides = small.clone();
        overrides.push((leaf.clone(), other.to_string()));
        let Some(exp) = open(file, &overrides, &tmp.path().join(format!("{i}"))) else {
            continue; // not a valid configuration
        };
        tried += 1;
        let sets_now = auxiliary_sets(&exp);
        if sets_now != sets {
            changed_sets += 1;
            assert_ne!(
                exp.config.auxiliary_key(&map_texts(&exp).unwrap()),
                key,
                "{file}: {leaf} = {other} changes the auxiliary sets but not the auxiliary key"
            );
        }
    }
    // The test means something only if it tried most keys and some of
    // them changed the sets.
    assert!(
        tried * 3 >= all.len() * 2,
        "{file}: tried {tried} of {} keys",
        all.len()
    );
    assert!(
        changed_sets >= 3,
        "{file}: only {changed_sets} keys changed the sets"
    );
}

#[test]
fn every_key_that_changes_the_auxiliary_sets_changes_the_key() {
    check(
        "experiments/figure8.toml",
        &[
            ("auxiliary_solver.learner.episodes", "300"),
            ("learner.episodes", "200"),
        ],
    );
}

#[test]
fn every_key_that_changes_the_continuous_action_sets_changes_the_key() {
    check(
        "experiments/figure8-continuous-actions.toml",
        &[
            ("auxiliary_solver.learner.episodes", "300"),
            ("learner.episodes", "200"),
        ],
    );
}

#[test]
fn every_key_that_changes_the_continuous_state_sets_changes_the_key() {
    check(
        "experiments/figure8-continuous.toml",
        &[
            ("auxiliary_solver.learner.episodes", "300"),
            ("continuous.own_episodes", "300"),
            ("learner.episodes", "200"),
        ],
    );
}
