//! `atx export FILE`: the compiled MDP as JSON.

use std::path::PathBuf;

use anyhow::Result;

use crate::io::{TaskOptions, check_output, is_stdout, load_problem, status, write_output, write_stdout};

/// `atx export FILE`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A map file or a JSON MDP.
    pub file: PathBuf,
    /// Options for reading map files (gamma, unreachable cells).
    #[command(flatten)]
    pub task: TaskOptions,
    /// Write to this file instead of standard output (`-`: standard output).
    #[arg(short, long, value_name = "PATH")]
    pub output: Option<PathBuf>,
}

/// Runs `atx export`: writes the compiled task as a JSON MDP.
pub fn run(args: Args) -> Result<()> {
    if let Some(path) = &args.output {
        check_output(path)?;
    }
    let problem = load_problem(&args.file, &args.task)?;
    let text = serde_json::to_string(&problem.to_document())? + "\n";
    match &args.output {
        Some(path) if !is_stdout(path) => {
            write_output(path, text.as_bytes())?;
            status(&format!("wrote {}", path.display()))
        }
        _ => write_stdout(text.as_bytes()),
    }
}
