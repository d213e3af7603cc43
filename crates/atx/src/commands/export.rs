//! `atx export FILE`: the compiled MDP as JSON.

use std::path::PathBuf;

use anyhow::Result;

use crate::io::{TaskOptions, load_problem, write_atomic};

/// `atx export FILE`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A map file or a JSON MDP.
    pub file: PathBuf,
    #[command(flatten)]
    pub task: TaskOptions,
    /// Write to this file instead of standard output.
    #[arg(short, long, value_name = "PATH")]
    pub output: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let problem = load_problem(&args.file, &args.task)?;
    let text = serde_json::to_string(&problem.to_document())? + "\n";
    match &args.output {
        Some(path) => write_atomic(path, text.as_bytes()),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}
