//! `atx`: the command-line face of the `action-transfer` library.

use std::process::ExitCode;

use atx::{commands, io};

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// Action transfer with randomized task perturbation (Sherstov & Stone,
/// AAAI-05): solve tasks, bound and measure transfer, learn, and reproduce
/// the paper's Figure 8.
#[derive(Debug, Parser)]
#[command(name = "atx", version, about, max_term_width = 100)]
struct Cli {
    /// No progress on stderr and no status lines (`wrote ...`) on stdout;
    /// results and errors are still printed.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve a task exactly: average optimal value, optimal action set, policy.
    Solve(commands::solve::Args),
    /// Theorem 1: dissimilarity, the bound, and the true loss of transfer.
    Bound(commands::bound::Args),
    /// Write a task as a JSON MDP (the format every command also reads).
    Export(commands::export::Args),
    /// Transfer an action set from auxiliary tasks (regular or RTP).
    Transfer(commands::transfer::Args),
    /// Learn a task with an action set; write the mean learning curve.
    Learn(commands::learn::Args),
    /// Reproduce the paper's Figure 8 (the main job).
    Figure8(commands::figure8::Args),
    /// Combine the shards of a Figure 8 experiment.
    Merge(commands::merge::Args),
    /// Figure 8 over a grid of config values: claims reproduced per cell.
    Sweep(commands::sweep::Args),
}

fn main() -> ExitCode {
    // NO_COLOR (https://no-color.org): no colour in help and errors either.
    let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
    let command = Cli::command().color(if no_color {
        clap::ColorChoice::Never
    } else {
        clap::ColorChoice::Auto
    });
    let cli = match Cli::from_arg_matches(&command.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    io::set_quiet(cli.quiet);
    let result = match cli.command {
        Command::Solve(args) => commands::solve::run(args),
        Command::Bound(args) => commands::bound::run(args),
        Command::Export(args) => commands::export::run(args),
        Command::Transfer(args) => commands::transfer::run(args),
        Command::Learn(args) => commands::learn::run(args),
        Command::Figure8(args) => commands::figure8::run(args),
        Command::Merge(args) => commands::merge::run(args),
        Command::Sweep(args) => commands::sweep::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output has gone: nothing more to say.
        Err(err) if err.downcast_ref::<io::ClosedPipe>().is_some() => ExitCode::SUCCESS,
        Err(err) => {
            // If standard error is closed or full the line is lost, not a
            // panic: the exit status still says the command failed.
            io::stderr_line(&format!("error: {}", io::one_line(&err)));
            ExitCode::FAILURE
        }
    }
}
