//! `atx learn PRIMARY`: learning curves of one action set, many runs.

use std::path::PathBuf;

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::{MeanCurve, Runs, memory};
use action_transfer::learn::{BestSoFar, QLearning};
use action_transfer::problem::Problem;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use anyhow::{Result, anyhow};
use clap::builder::TypedValueParser as _;

use crate::io::{TaskOptions, check_output, is_stdout, json_text, load_problem, status, write_output};
use crate::progress::Progress;

/// `atx learn PRIMARY --actions ... -o CURVE.csv`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The task to learn (map or JSON MDP).
    pub primary: PathBuf,
    /// `full`, `optimal` (the task's own optimal set: an oracle), or an
    /// action-set file from `atx transfer`.
    #[arg(long, default_value = "full")]
    pub actions: String,
    /// Episodes per run.
    #[arg(long, default_value_t = 30_000)]
    pub episodes: usize,
    /// Independent runs (averaged point-wise).
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Episodes between exact evaluations of the greedy policy.
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: usize,
    /// Override a learner parameter, with the keys of `atx figure8`'s
    /// `[learner]` section: `--set learner.alpha=0.2`, `--set
    /// learner.tile_width=0` (tabular over p). Repeatable. Defaults: the
    /// paper's learner (epsilon 0.1, alpha 0.1, Q0 10, 100-step episodes, 8
    /// tilings of width 0.08 over p).
    /// `--set readmit.share=0.2` (or `readmit.margin`, `readmit.initial_q`,
    /// `readmit.whole_groups`) sets a key of re-admission and turns it on.
    #[arg(long = "set", value_name = "learner.KEY=VALUE")]
    pub set: Vec<String>,
    /// Let the actions the set excludes back in while learning (docs/method.md,
    /// "Re-admitting excluded actions"): a direction none of whose actions
    /// the set keeps joins it whole from the start; of the other excluded
    /// actions a share of the exploratory steps tries one, and one is taken
    /// where its learned value beats the kept actions'. Needs a set that
    /// excludes actions (not `full`).
    #[arg(long)]
    pub readmit: bool,
    /// Options for reading map files (gamma, unreachable cells).
    #[command(flatten)]
    pub task: TaskOptions,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to write the mean curve (CSV; `-`: standard output).
    #[arg(short, long, value_name = "CURVE.csv")]
    pub output: PathBuf,
    /// Which greedy policies the best-so-far curve counts: `learned` (from
    /// the first checkpoint after learning begins; the point at episode 0
    /// is the untrained policy) or `including-untrained`.
    #[arg(long, default_value = "learned", value_parser = clap::builder::PossibleValuesParser::new(BestSoFar::NAMES).map(|s| s.parse::<BestSoFar>().expect("a listed name")))]
    pub best_so_far: BestSoFar,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
    /// The most memory one learning run may take (its tables and the
    /// scoring of its policies, with every run's curve), in bytes or with a
    /// binary unit: `8GiB`. Runs estimated to need more are refused before
    /// any work. Default 4GiB.
    #[arg(long, value_name = "SIZE", allow_negative_numbers = true)]
    pub memory_limit: Option<String>,
}

/// Resolves `full`, `optimal` or a set file against a task.
pub(crate) fn resolve_actions(spec: &str, problem: &Problem) -> Result<ActionSet> {
    let mdp = &problem.mdp;
    match spec {
        "full" => Ok(ActionSet::full(mdp.n_actions())),
        "optimal" => Ok(ActionSet::optimal(mdp, SolveOptions::default())),
        path => {
            let text =
                crate::io::read_input_text(std::path::Path::new(path), &action_transfer::files::ACTION_SET)?;
            ActionSet::from_json_slice(text.as_bytes(), mdp.actions()).map_err(|e| anyhow!("{path}: {e}"))
        }
    }
}

/// Runs `atx learn`: learns the task `runs` times with the action set and
/// writes the mean learning curve.
pub fn run(args: Args) -> Result<()> {
    if args.runs == 0 {
        return Err(anyhow!("--runs must be at least 1"));
    }
    action_transfer::experiment::limits::check_count(
        "--runs",
        args.runs,
        action_transfer::experiment::limits::MAX_RUNS,
    )?;
    action_transfer::experiment::limits::check_count(
        "--episodes",
        args.episodes,
        action_transfer::experiment::limits::MAX_EPISODES,
    )?;
    if args.checkpoint_every > 0 {
        action_transfer::experiment::limits::check_curve_size(
            args.runs,
            args.episodes,
            args.checkpoint_every,
        )?;
    }
    crate::threads::check_threads(args.threads)?;
    check_output(&args.output)?;
    if args.json && is_stdout(&args.output) {
        return Err(anyhow!(
            "--json and -o - would both write to standard output; give -o a file"
        ));
    }
    let problem = load_problem(&args.primary, &args.task)?;
    let set = resolve_actions(&args.actions, &problem)?;
    let (params, readmit) = action_transfer::experiment::overrides::learner_readmitting(
        &QLearning::paper(args.episodes),
        &args.set,
        args.readmit,
    )?;
    let mdp = &problem.mdp;
    let limit = super::transfer::memory_limit(args.memory_limit.as_deref())?;
    let what = format!("learning {}", args.primary.display());
    let mut footprint = memory::learning_run(mdp, Some(set.len()), &params, readmit.is_some(), &what)
        .map_err(|e| anyhow!("--set learner.{}: {}", e.name, e.message))?;
    let checkpoints = args.episodes / args.checkpoint_every.max(1);
    footprint.add_bytes(memory::curves_bytes(args.runs, checkpoints));
    footprint.check(limit, "--memory-limit")?;
    let optimum = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default())
        .solution
        .average_value();
    // A set file's stream is named by its stem, so the same set read from
    // another path gives the same curves.
    let label = format!(
        "learn/{}",
        crate::io::task_label(std::path::Path::new(&args.actions))
    );
    let runs = Runs {
        task: mdp,
        set: &set,
        params: &params,
        checkpoint_every: args.checkpoint_every,
        seed: args.seed,
        label: &label,
        readmit: readmit.as_ref(),
    };
    let progress = Progress::new(args.runs as u64, "learning runs");
    let curves =
        crate::threads::with_threads(args.threads, || runs.run(0..args.runs, &|_, _| progress.inc()))??;
    progress.finish();
    let mean = MeanCurve::of(&curves, args.best_so_far);
    write_output(&args.output, crate::io::curve_csv(&mean)?.as_bytes())?;
    let last = mean.best.last().expect("a checkpoint");
    if args.json {
        let mut summary = serde_json::json!({
            "runs": args.runs,
            "episodes": args.episodes,
            "actions": args.actions,
            "set_size": set.len(),
            "final_mean": last.mean,
            "final_std_error": last.std_error,
            "optimum": optimum,
            "output": args.output.display().to_string(),
        });
        if let Some(r) = &readmit {
            summary["readmit"] = serde_json::to_value(r)?;
        }
        crate::out!("{}", json_text(&summary)?)?;
    } else if !is_stdout(&args.output) && !crate::io::quiet() {
        crate::outln!(
            "{} runs of {} episodes with {} actions ({}){}: final best average value {:.4} +- {:.4} (s.e.); optimum {:.4}",
            args.runs,
            args.episodes,
            set.len(),
            args.actions,
            readmit.as_ref().map_or(String::new(), |r| format!(
                ", re-admitting the {} excluded (share {}, margin {}, whole groups {})",
                mdp.n_actions() - set.len(),
                r.share,
                r.margin,
                if r.whole_groups { "on" } else { "off" }
            )),
            last.mean,
            last.std_error,
            optimum
        )?;
        status(&format!("wrote {}", args.output.display()))?;
    }
    Ok(())
}
