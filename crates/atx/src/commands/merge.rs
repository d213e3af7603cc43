//! `atx merge DIR... -o OUT`: combine the shards of one experiment
//! ([`action_transfer_experiments::figure8::merge`]).

use std::path::PathBuf;

use action_transfer_experiments::figure8::{merge, report};
use anyhow::Result;

use crate::io::{json_text, status};

/// `atx merge DIR... -o OUT`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Shard results directories (from `atx figure8 --shard I/N`).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The combined results directory.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `atx merge`.
pub fn run(args: Args) -> Result<()> {
    let experiment = merge::merge(&args.shards, &args.output)?;
    if args.json {
        let text = std::fs::read_to_string(experiment.store.path("summary.json"))?;
        let doc = serde_json::json!({
            "dir": args.output.display().to_string(),
            "shards": args.shards.len(),
            "summary": serde_json::from_str::<serde_json::Value>(&text)?,
        });
        return crate::out!("{}", json_text(&doc)?);
    }
    crate::outln!("{}", report::summary_line(&experiment)?)?;
    status(&format!(
        "merged {} shards into {}",
        args.shards.len(),
        args.output.display()
    ))
}
