//! Combining the shards of one experiment (`atx merge DIR... -o OUT`).
//!
//! Everything is checked before anything is written: the shards ran the
//! same configuration, they are distinct shards of one `--shard I/N` split
//! with none missing, their inputs, sets and runs match their manifests,
//! they agree on every action set, and together they hold every run. If
//! writing `OUT` then fails, what this command created is removed.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, anyhow, bail};

use crate::figure8::{Experiment, report, resume_experiment};
use crate::io::Created;
use action_transfer::experiment::ResultsDir;
use action_transfer::files;

/// Combines the shard directories `shards` into a complete results
/// directory `output` (its curves, plot and report written) and returns it.
pub fn merge(shards: &[PathBuf], output: &Path) -> Result<Experiment> {
    action_transfer::experiment::check_results_dir(output).context("the merged results directory")?;
    let args = Args { shards, output };
    let shards: Vec<Experiment> = args
        .shards
        .iter()
        .map(|dir| resume_experiment(dir))
        .collect::<Result<_>>()?;
    check_shards(&args, &shards)?;
    let files = collect(&args, &shards)?;
    let first = &shards[0];
    let config = &first.config;
    let mut maps = Vec::new();
    for relative in std::iter::once(&config.primary).chain(&config.auxiliary) {
        let path = first.store.path(relative);
        let bytes = first.store.read_listed(relative, &files::MAP)?;
        let text =
            String::from_utf8(bytes).map_err(|_| anyhow!("map {} is not UTF-8 text", path.display()))?;
        let name = relative.strip_prefix("maps/").unwrap_or(relative).to_string();
        maps.push((name, text));
    }
    if args.output.exists() && !args.output.is_dir() {
        bail!("{} exists and is not a directory", args.output.display());
    }

    let mut created = Created::new();
    created.note_if_new(args.output);
    let store = crate::figure8::store::open(args.output, config, &maps, None)?;
    for (relative, bytes) in &files {
        store.save_copy(relative, bytes)?;
    }
    let experiment = resume_experiment(args.output)?;
    report::aggregate(&experiment)?;
    experiment.store.compact_manifest()?;
    created.keep();
    Ok(experiment)
}

/// The shards and where they go.
struct Args<'a> {
    shards: &'a [PathBuf],
    output: &'a Path,
}

/// Same configuration, no directory twice, and a complete, consistent
/// `I/N` split when the shards record theirs.
fn check_shards(args: &Args<'_>, shards: &[Experiment]) -> Result<()> {
    let config = shards[0].config.to_toml();
    let mut seen: Vec<PathBuf> = Vec::new();
    for (dir, shard) in args.shards.iter().zip(shards) {
        if shard.config.to_toml() != config {
            bail!(
                "{} ran another configuration than {}",
                dir.display(),
                args.shards[0].display()
            );
        }
        let canonical = fs::canonicalize(dir).unwrap_or_else(|_| dir.clone());
        if seen.contains(&canonical) {
            bail!("{} is given twice", dir.display());
        }
        seen.push(canonical);
    }
    let specs = shards
        .iter()
        .map(|s| s.store.shard().map_err(anyhow::Error::from))
        .collect::<Result<Vec<_>>>()?;
    if specs.iter().all(Option::is_none) {
        // Shards from before shard.json: the run check below still applies.
        return Ok(());
    }
    let mut count = None;
    let mut indices = Vec::new();
    for (dir, spec) in args.shards.iter().zip(&specs) {
        let Some(spec) = spec else {
            bail!("{} is not a shard (it has no shard.json)", dir.display());
        };
        match count {
            None => count = Some(spec.count),
            Some(n) if n != spec.count => bail!(
                "{} is shard {}/{}, but {} is one of {n} shards",
                dir.display(),
                spec.index,
                spec.count,
                args.shards[0].display()
            ),
            Some(_) => {}
        }
        if indices.contains(&spec.index) {
            bail!(
                "two directories hold shard {}/{} ({} is one)",
                spec.index,
                spec.count,
                dir.display()
            );
        }
        indices.push(spec.index);
    }
    let count = count.expect("at least one shard");
    let missing: Vec<String> = (0..count)
        .filter(|i| !indices.contains(i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "shard {} is missing: give every shard of the experiment",
            missing.join(", ")
        );
    }
    Ok(())
}

/// Every set and run file to write, checked: sets present, intact and the
/// same in every shard; every run present and intact in some shard.
fn collect(args: &Args<'_>, shards: &[Experiment]) -> Result<Vec<(String, Vec<u8>)>> {
    let first = &shards[0];
    let mut files = Vec::new();
    for id in first.curve_ids() {
        let relative = format!("sets/{id}.json");
        let mut agreed: Option<Vec<u8>> = None;
        for (dir, shard) in args.shards.iter().zip(shards) {
            let set = shard.store.load_set(&id, &shard.space)?;
            damaged(dir, shard)?;
            if set.is_none() {
                bail!(
                    "{} lacks {relative}: complete that shard with --resume",
                    dir.display()
                );
            }
            let bytes = shard.store.read_listed(&relative, &files::ACTION_SET)?;
            match &agreed {
                Some(b) if *b != bytes => bail!("the shards disagree about {relative}"),
                _ => agreed = Some(bytes),
            }
        }
        files.push((relative, agreed.expect("one shard at least")));
    }
    let checkpoints = first.checkpoints();
    let mut missing = 0;
    for id in first.curve_ids() {
        for run in 0..first.config.runs {
            let relative = ResultsDir::run_file(&id, run);
            let mut found: Option<Vec<u8>> = None;
            for (dir, shard) in args.shards.iter().zip(shards) {
                if let Some((_, bytes)) = shard.store.check_run(&relative, &checkpoints)? {
                    match &found {
                        Some(b) if *b != bytes => bail!("the shards disagree about {relative}"),
                        _ => found = Some(bytes),
                    }
                }
                damaged(dir, shard)?;
            }
            match found {
                Some(bytes) => files.push((relative, bytes)),
                None => missing += 1,
            }
        }
    }
    if missing > 0 {
        bail!("{missing} runs are missing: are all shards there and complete?");
    }
    Ok(files)
}

/// A damaged file in a shard is an error here: merge does not compute.
fn damaged(dir: &std::path::Path, shard: &Experiment) -> Result<()> {
    if let Some((file, why)) = shard.store.take_damaged().into_iter().next() {
        bail!(
            "{}/{file} is damaged ({why}): recompute it with `atx figure8 --resume {}`{}",
            dir.display(),
            dir.display(),
            match shard.store.shard()? {
                Some(s) => format!(" --shard {}/{}", s.index, s.count),
                None => String::new(),
            }
        );
    }
    Ok(())
}
