//! `atx merge DIR... -o OUT`: combine the shards of one experiment.

use std::fs;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::figure8::store::Store;
use crate::figure8::{Experiment, report};
use crate::io::write_atomic;

/// `atx merge DIR... -o OUT`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Shard results directories (from `atx figure8 --shard I/N`).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The combined results directory.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let (first, config) = Store::existing(&args.shards[0])?;
    let config_text = fs::read_to_string(first.path("config.toml"))?;
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    for dir in &args.shards {
        let (shard, _) = Store::existing(dir)?;
        if fs::read_to_string(shard.path("config.toml"))? != config_text {
            bail!(
                "{} ran another configuration than {}",
                dir.display(),
                args.shards[0].display()
            );
        }
        for sub in ["maps", "sets", "runs"] {
            collect(&shard.path(sub), sub, &mut files)?;
        }
    }
    // Sets and maps are written by every shard and must agree; runs are
    // written by one shard each.
    files.sort_by(|a, b| a.0.cmp(&b.0));
    for pair in files.windows(2) {
        if pair[0].0 == pair[1].0 && pair[0].1 != pair[1].1 {
            bail!("the shards disagree about {}", pair[0].0);
        }
    }
    files.dedup_by(|a, b| a.0 == b.0);
    let maps: Vec<(String, String)> = files
        .iter()
        .filter_map(|(name, bytes)| {
            name.strip_prefix("maps/")
                .map(|n| (n.to_string(), String::from_utf8_lossy(bytes).into_owned()))
        })
        .collect();
    let store = Store::open(&args.output, &config, &maps)?;
    for (name, bytes) in &files {
        write_atomic(&store.path(name), bytes)?;
    }
    let experiment = crate::figure8::resume_experiment(&args.output)?;
    check_complete(&experiment)?;
    report::aggregate(&experiment)?;
    println!("{}", report::summary_line(&experiment)?);
    println!(
        "merged {} shards into {}",
        args.shards.len(),
        args.output.display()
    );
    Ok(())
}

fn collect(dir: &std::path::Path, prefix: &str, files: &mut Vec<(String, Vec<u8>)>) -> Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    for entry in fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let entry = entry?;
        let name = format!("{prefix}/{}", entry.file_name().to_string_lossy());
        if name.contains(".atx-tmp") || entry.file_name().to_string_lossy().starts_with(".tmp") {
            continue;
        }
        if entry.file_type()?.is_dir() {
            collect(&entry.path(), &name, files)?;
        } else {
            files.push((name, fs::read(entry.path())?));
        }
    }
    Ok(())
}

fn check_complete(exp: &Experiment) -> Result<()> {
    let mut missing = 0;
    for id in exp.curve_ids() {
        for run in 0..exp.config.runs {
            if exp.store.load_run(&id, run, exp.checkpoints())?.is_none() {
                missing += 1;
            }
        }
    }
    if missing > 0 {
        bail!("{missing} runs are missing: are all shards there?");
    }
    Ok(())
}
