//! `atx bound PRIMARY AUX`: both sides of Theorem 1.

use std::path::PathBuf;

use action_transfer::solve::SolveOptions;
use action_transfer::transfer::transfer_loss;
use anyhow::{Result, anyhow};

use crate::io::{SolveLimits, TaskOptions, json_text, load_problem};

/// `atx bound PRIMARY AUX`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The primary task (map or JSON MDP).
    pub primary: PathBuf,
    /// The auxiliary task whose optimal action set is transferred.
    pub aux: PathBuf,
    /// Options for reading map files (gamma, unreachable cells).
    #[command(flatten)]
    pub task: TaskOptions,
    /// Bounds on exact solving.
    #[command(flatten)]
    pub limits: SolveLimits,
    /// Value-iteration tolerance.
    #[arg(long, default_value_t = 1e-10, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `atx bound`: prints the dissimilarity, Theorem 1's bound and the
/// true loss of transferring the auxiliary task's optimal set.
pub fn run(args: Args) -> Result<()> {
    let limits = args.limits.clone();
    limits.within(|| run_within(args))
}

/// [`run`] within the solve limits.
fn run_within(args: Args) -> Result<()> {
    let options = SolveOptions::with_tolerance(args.tolerance);
    options.check()?;
    let primary = load_problem(&args.primary, &args.task)?;
    let aux = load_problem(&args.aux, &args.task)?;
    if primary.mdp.actions() != aux.mdp.actions() {
        return Err(anyhow!(
            "{} and {} do not share an action set",
            args.primary.display(),
            args.aux.display()
        ));
    }
    for (path, problem) in [(&args.primary, &primary), (&args.aux, &aux)] {
        if problem.mdp.factored().is_none() {
            return Err(anyhow!(
                "{}: the bound needs outcome value vectors, so the MDP needs classes and outcomes (a \"structure\" section)",
                path.display()
            ));
        }
    }
    let loss = transfer_loss(&primary.mdp, &aux.mdp, options)
        .map_err(|e| anyhow!("{} and {}: {e}", args.primary.display(), args.aux.display()))?;
    if args.json {
        crate::out!("{}", json_text(&loss)?)?;
    } else {
        crate::outln!(
            "primary {}, auxiliary {}",
            args.primary.display(),
            args.aux.display()
        )?;
        crate::outln!(
            "transferred actions (auxiliary optimal set): {}",
            loss.transferred_actions
        )?;
        crate::outln!("dissimilarity:     {:.6}", loss.dissimilarity)?;
        crate::outln!(
            "Theorem 1 bound:   {:.6}  (dissimilarity * 2 gamma / (1 - gamma))",
            loss.bound
        )?;
        crate::outln!("true loss, mean:   {:.6}  (over all states)", loss.mean_loss)?;
        crate::outln!("true loss, max:    {:.6}", loss.max_loss)?;
    }
    Ok(())
}
