//! The results directory of `atx figure8`: the library's
//! [`ResultsDir`] (layout, manifest, run files, atomic writes), opened for a
//! configuration here, where the configuration's TOML is known.

use std::path::Path;

use action_transfer::experiment::{ResultsDir, Shard, check_results_dir};
use action_transfer::files;
use anyhow::{Context, Result, bail};

use crate::io::read_input_text;

use action_transfer::experiment::config::{CheckedConfig, Config, stem};

/// Opens `dir` for `config` (already rewritten to point into
/// `dir/maps`) and `maps` (stored name, text), creating it if needed. A
/// directory that holds another configuration, other maps or another
/// shard is an error and is left untouched.
pub fn open(
    dir: &Path,
    config: &Config,
    maps: &[(String, String)],
    shard: Option<Shard>,
) -> Result<ResultsDir> {
    check_results_dir(dir).context("the results directory")?;
    let config_path = dir.join("config.toml");
    let text = config.to_toml();
    if config_path.exists() {
        let existing = read_input_text(&config_path, &files::CONFIG)?;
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
        let store = ResultsDir::at(dir)?;
        store.verify("config.toml", existing.as_bytes())?;
        if let Some(name) = store.differing_map(maps) {
            bail!("{} holds results for a different {name}", dir.display());
        }
        store.verify_inputs(&map_paths(config))?;
        store.check_shard(shard)?;
        Ok(store)
    } else {
        Ok(ResultsDir::create(dir, maps, shard, &text)?)
    }
}

/// An existing results directory (for `--resume` and `merge`): its
/// config, with the config and maps checked against the manifest.
pub fn existing(dir: &Path) -> Result<(ResultsDir, CheckedConfig)> {
    check_results_dir(dir).context("the results directory")?;
    let path = dir.join("config.toml");
    let text = match files::read_text(&path, &files::CONFIG) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            bail!("{} is not a results directory (no config.toml)", dir.display())
        }
        read => read.with_context(|| format!("cannot read {}", path.display()))?,
    };
    let store = ResultsDir::at(dir)?;
    store.verify("config.toml", text.as_bytes())?;
    let config = Config::parse(&text, &[], &path.display().to_string())?;
    store.verify_inputs(&map_paths(&config))?;
    Ok((store, config))
}

/// The maps of a stored config, relative to its directory.
fn map_paths(config: &Config) -> Vec<String> {
    std::iter::once(&config.primary)
        .chain(&config.auxiliary)
        .cloned()
        .collect()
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
pub fn rewrite_paths(config: &CheckedConfig, names: &(String, Vec<String>)) -> Result<CheckedConfig> {
    let mut stored = (**config).clone();
    stored.primary = format!("maps/{}.txt", names.0);
    stored.auxiliary = names.1.iter().map(|n| format!("maps/{n}.txt")).collect();
    Ok(stored.checked()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure8::shipped::DEFAULT_CONFIG;
    use action_transfer::experiment::{parse_manifest, parse_run, sha256_hex};

    /// docs/figure8 holds a run of the shipped configuration: if the
    /// configuration changes, the committed results must be made again.
    /// docs/figure8 and docs/figure8-exact hold runs of the shipped
    /// configurations: if one changes, its committed results must be made
    /// again.
    #[test]
    fn the_committed_results_come_from_the_shipped_configs() {
        for (text, committed, docs) in [
            (
                DEFAULT_CONFIG,
                include_str!("../../../../docs/figure8/config.toml"),
                "docs/figure8",
            ),
            (
                include_str!("../../experiments/figure8-exact.toml"),
                include_str!("../../../../docs/figure8-exact/config.toml"),
                "docs/figure8-exact",
            ),
            (
                include_str!("../../experiments/figure8-mountain-car.toml"),
                include_str!("../../../../docs/figure8-mountain-car/config.toml"),
                "docs/figure8-mountain-car",
            ),
        ] {
            let config = Config::parse(text, &[], "shipped").unwrap();
            let texts = vec![String::new(); 1 + config.auxiliary.len()];
            let shipped = rewrite_paths(&config, &stored_names(&config, &texts)).unwrap();
            assert_eq!(
                committed,
                shipped.to_toml(),
                "re-run `atx figure8` with the shipped config and copy its results to {docs}"
            );
        }
    }

    /// docs/figure8-continuous-actions holds a run of the shipped
    /// continuous-action configuration.
    #[test]
    fn the_committed_continuous_action_results_come_from_the_shipped_config() {
        let config =
            Config::parse(crate::figure8::shipped::CONTINUOUS_ACTIONS_CONFIG, &[], "shipped").unwrap();
        let texts = vec![String::new(); 1 + config.auxiliary.len()];
        let shipped = rewrite_paths(&config, &stored_names(&config, &texts)).unwrap();
        let committed = include_str!("../../../../docs/figure8-continuous-actions/config.toml");
        assert_eq!(
            committed,
            shipped.to_toml(),
            "re-run `atx figure8 --continuous-actions` and copy results/figure8-continuous-actions to \
             docs/figure8-continuous-actions"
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
            "episode,value\n0",
            "episode,value\n0,1",
            "x\n",
            "episode,value\n0,1,2\n",
            "episode,value,best\n0,1,2\n",
        ] {
            assert!(parse_run(bad).is_err(), "{bad:?}");
        }
        assert_eq!(parse_run("episode,value\n0,1\n").unwrap().values, [1.0]);
    }
}
