//! `atx transfer AUX...`: the action set transferred from auxiliary tasks.

use std::path::{Path, PathBuf};

use action_transfer::action_set::ActionSet;
use action_transfer::experiment::memory::{self, Footprint, MemoryLimit};
use action_transfer::learn::QLearning;
use action_transfer::mdp::FiniteMdp;
use action_transfer::rng::stream;
use action_transfer::transfer::diagnostics::Diagnostics;
use action_transfer::transfer::quality::{AuxiliaryQuality, SetComparison};
use action_transfer::transfer::{
    AuxiliaryRtp, Method, Rtp, Solver, ValueRange, learn_auxiliary, transferred_sets,
};
use anyhow::{Context, Result, bail};
use clap::builder::TypedValueParser as _;

use crate::io::{
    SolveLimits, TaskOptions, check_output, is_stdout, json_text, load_problem, status, write_output,
};
use crate::progress::Progress;
use crate::render::summary;

/// `atx transfer AUX... -o SET.json`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Auxiliary tasks (maps or JSON MDPs); several give the union of their
    /// sets with relevances averaged.
    #[arg(required = true)]
    pub aux: Vec<PathBuf>,
    /// Regular transfer (the auxiliary task's optimal set) or RTP.
    #[arg(long, default_value = "rtp", value_parser = clap::builder::PossibleValuesParser::new(Method::NAMES).map(|s| s.parse::<Method>().expect("a listed name")))]
    pub method: Method,
    /// Solve the auxiliary tasks exactly or by Q-learning.
    #[arg(long, default_value = "q-learning", value_parser = clap::builder::PossibleValuesParser::new(Solver::NAMES).map(|s| s.parse::<Solver>().expect("a listed name")))]
    pub solver: Solver,
    /// RTP: probability that a state's value is held fixed.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub phi: f64,
    /// RTP: number of perturbed tasks.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    /// RTP: take [v_min, v_max] from the model's rewards or from observed rewards.
    #[arg(long, default_value = "model", value_parser = clap::builder::PossibleValuesParser::new(ValueRange::NAMES).map(|s| s.parse::<ValueRange>().expect("a listed name")))]
    pub value_range: ValueRange,
    /// Q-learning episodes per auxiliary task (annealed alpha 0.5->0.005, epsilon 0.5->0.05).
    #[arg(long, default_value_t = 1_000_000)]
    pub episodes: usize,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override a parameter of the auxiliary Q-learner, with the keys of
    /// `atx figure8`'s `[auxiliary_solver.learner]` section, spelt
    /// `learner.KEY=VALUE`: `--set learner.alpha=[0.5,0.01]`. Repeatable.
    #[arg(long = "set", value_name = "learner.KEY=VALUE")]
    pub set: Vec<String>,
    /// Options for reading map files (gamma, unreachable cells).
    #[command(flatten)]
    pub task: TaskOptions,
    /// Bounds on exact solving.
    #[command(flatten)]
    pub limits: SolveLimits,
    /// Where to write the action set (JSON; `-`: standard output).
    #[arg(short, long, value_name = "SET.json")]
    pub output: PathBuf,
    /// Also measure each learned auxiliary solution against the exact one
    /// (q-learning only): the greedy policy's value loss, the regular set
    /// against the optimal set, and with RTP each perturbed table's policy
    /// loss and the set against model-based RTP with the same F.
    #[arg(long)]
    pub compare_exact: bool,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
    /// The most memory solving one auxiliary task may take (its tables,
    /// RTP's perturbed copies and fixed sets), in bytes or with a binary
    /// unit: `8GiB`. A task estimated to need more is refused before any
    /// work. Default 4GiB.
    #[arg(long, value_name = "SIZE", allow_negative_numbers = true)]
    pub memory_limit: Option<String>,
}

/// `--memory-limit`, or the default limit.
pub(crate) fn memory_limit(given: Option<&str>) -> Result<MemoryLimit> {
    match given {
        None => Ok(MemoryLimit::default()),
        Some(text) => text.parse().map_err(|e| anyhow::anyhow!("--memory-limit: {e}")),
    }
}

/// Runs `atx transfer`: solves or learns the auxiliary tasks and writes the
/// transferred action set.
pub fn run(args: Args) -> Result<()> {
    let limits = args.limits.clone();
    limits.within(|| run_within(args))
}

/// [`run`] within the solve limits.
fn run_within(args: Args) -> Result<()> {
    let rtp = Rtp {
        phi: args.phi,
        trials: args.trials,
        value_range: args.value_range,
    };
    rtp.check()?;
    args.solver.check_rtp(&rtp)?;
    let learner =
        action_transfer::experiment::overrides::learner(&QLearning::annealed(args.episodes), &args.set)?;
    check_output(&args.output)?;
    if args.json && is_stdout(&args.output) {
        bail!("--json and -o - would both write to standard output; give -o a file");
    }
    action_transfer::experiment::limits::check_count(
        "--episodes",
        args.episodes,
        action_transfer::experiment::limits::MAX_EPISODES,
    )?;
    if args.compare_exact && args.solver != Solver::QLearning {
        bail!("--compare-exact measures a learned solution: it needs --solver q-learning");
    }
    let limit = memory_limit(args.memory_limit.as_deref())?;
    // Every task is read and its solve checked against the memory limit
    // before any is solved.
    let mut tasks: Vec<FiniteMdp> = Vec::new();
    for path in &args.aux {
        let problem = load_problem(path, &args.task)?;
        if let Some(first) = tasks.first()
            && first.actions() != problem.mdp.actions()
        {
            bail!("{} does not share the first task's action set", path.display());
        }
        footprint(&problem.mdp, path, &args, &rtp, &learner)?.check(limit, "--memory-limit")?;
        tasks.push(problem.mdp);
    }
    let mut sets = Vec::new();
    let mut qualities = Vec::new();
    let mut runs = Vec::new();
    for (path, mdp) in args.aux.iter().zip(&tasks) {
        let (set, quality, diagnostics) = transfer_one(mdp, path, &args, &rtp, &learner)?;
        sets.push(set);
        qualities.extend(quality.map(|q| (crate::io::task_label(path), q)));
        runs.extend(diagnostics.map(|(d, w)| (crate::io::task_label(path), d, w)));
    }
    let mdp = tasks.swap_remove(0);
    let sources: Vec<String> = args.aux.iter().map(|p| p.display().to_string()).collect();
    let mut set = ActionSet::union_of(sets, &sources, mdp.n_actions())?;
    set.provenance
        .insert("solver".into(), serde_json::to_value(args.solver)?);
    if args.solver == Solver::QLearning {
        set.provenance.insert("episodes".into(), args.episodes.into());
        set.provenance.insert("seed".into(), args.seed.into());
    }
    write_output(&args.output, json_text(&set.to_json(mdp.actions()))?.as_bytes())?;
    if args.json {
        let mut doc = summary_json(&mdp, &set, &args.output);
        if !runs.is_empty() {
            doc["auxiliary"] = runs
                .iter()
                .map(|(label, d, warnings)| {
                    serde_json::json!({"auxiliary": label, "diagnostics": d, "warnings": warnings})
                })
                .collect();
        }
        if args.compare_exact {
            doc["compare_exact"] = qualities
                .iter()
                .map(|(label, q)| {
                    let mut entry = serde_json::to_value(q).expect("serialisable");
                    entry["auxiliary"] = label.as_str().into();
                    entry
                })
                .collect();
        }
        crate::out!("{}", json_text(&doc)?)?;
    } else if !is_stdout(&args.output) {
        crate::out!("{}", summary(&mdp, &set))?;
        for (label, q) in &qualities {
            crate::outln!("{}", quality_line(label, q))?;
        }
        status(&format!("wrote {}", args.output.display()))?;
    }
    Ok(())
}

/// What solving `mdp` (read from `path`) as `args` ask takes, with the
/// exact solutions `--compare-exact` adds.
fn footprint(mdp: &FiniteMdp, path: &Path, args: &Args, rtp: &Rtp, learner: &QLearning) -> Result<Footprint> {
    let trials = (args.method == Method::Rtp).then_some(rtp.trials);
    let what = match args.solver {
        Solver::Exact => format!("solving {} exactly", path.display()),
        Solver::QLearning => format!("the auxiliary run on {}", path.display()),
    };
    let mut footprint = memory::transfer(mdp, args.solver, learner, trials, &what)
        .map_err(|e| anyhow::anyhow!("--set learner.{}: {}", e.name, e.message))?;
    if args.compare_exact {
        footprint = footprint.with_exact_comparison(mdp, trials);
    }
    Ok(footprint)
}

/// One auxiliary task's learned solution against the exact one, in words.
fn quality_line(label: &str, q: &AuxiliaryQuality) -> String {
    let set = |s: &SetComparison| {
        format!(
            "{} learned vs {} exact ({} in both)",
            s.learned, s.exact, s.common
        )
    };
    let mut line = format!(
        "{label} against the exact solution: greedy policy's value loss mean {:.2e}, max {:.2e}; regular set {}",
        q.loss.mean,
        q.loss.max,
        set(&q.regular)
    );
    if let (Some(loss), Some(rtp)) = (&q.perturbed_loss, &q.rtp) {
        line.push_str(&format!(
            "; perturbed tasks' loss mean {:.2e}, max {:.2e}; RTP set {}",
            loss.mean,
            loss.max,
            set(rtp)
        ));
    }
    line
}

/// One auxiliary task's set, its comparison with the exact solution
/// (`--compare-exact`), and a learned run's diagnostics with their warnings.
type Transferred = (
    ActionSet,
    Option<AuxiliaryQuality>,
    Option<(Diagnostics, Vec<String>)>,
);

fn transfer_one(
    mdp: &FiniteMdp,
    path: &Path,
    args: &Args,
    rtp: &Rtp,
    learner: &QLearning,
) -> Result<Transferred> {
    let label = crate::io::task_label(path);
    let mut rng = stream(args.seed, &format!("aux/{label}"), 0);
    let progress = (args.solver == Solver::QLearning)
        .then(|| Progress::new(learner.episodes as u64, &format!("learning {label}")));
    let wanted = (args.method == Method::Rtp).then_some(AuxiliaryRtp {
        rtp: *rtp,
        clip_targets: false,
    });
    let mut tick = |e: usize| {
        if let Some(p) = &progress {
            p.set(e as u64);
        }
    };
    let (regular, rtp_set, quality, diagnostics) = if args.compare_exact {
        let result = learn_auxiliary(mdp, learner, wanted.as_ref(), &mut rng, &mut tick)
            .with_context(|| format!("{}", path.display()))?;
        let quality = AuxiliaryQuality::of(mdp, &result, wanted.as_ref().map(|w| &w.rtp));
        (
            result.regular,
            result.rtp,
            Some(quality),
            Some(result.diagnostics),
        )
    } else {
        let sets = transferred_sets(mdp, args.solver, learner, wanted.as_ref(), &mut rng, &mut tick)
            .with_context(|| format!("{}", path.display()))?;
        (sets.regular, sets.rtp, None, sets.diagnostics)
    };
    if let Some(p) = &progress {
        p.finish();
    }
    let set = rtp_set.unwrap_or(regular);
    let warnings = diagnostics
        .as_ref()
        .map(|d| d.warnings(&set, mdp.actions()))
        .unwrap_or_default();
    for warning in &warnings {
        crate::io::stderr_line(&format!("atx: warning: {}: {warning}", path.display()));
    }
    Ok((set, quality, diagnostics.map(|d| (d, warnings))))
}

/// `--json`: size, directions, p range and the actions of a set.
fn summary_json(mdp: &FiniteMdp, set: &ActionSet, output: &Path) -> serde_json::Value {
    let space = mdp.actions();
    let params: Vec<f64> = set.actions().iter().filter_map(|&a| space.get(a).param).collect();
    let mut groups: Vec<&str> = set.actions().iter().map(|&a| space.group_name(a)).collect();
    groups.dedup();
    serde_json::json!({
        "size": set.len(),
        "of": mdp.n_actions(),
        "directions": groups,
        "p_min": params.iter().copied().reduce(f64::min),
        "p_max": params.iter().copied().reduce(f64::max),
        "method": set.provenance.get("method"),
        "output": output.display().to_string(),
    })
}
