//! `atx solve`: value iteration, the optimal policy and its action set.

use std::fmt::Write as _;
use std::path::PathBuf;

use action_transfer::action_set::ActionSet;
use action_transfer::gridworld::CellKind;
use action_transfer::mdp::FiniteMdp;
use action_transfer::problem::Problem;
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use anyhow::{Result, bail};
use serde_json::{Value, json};

use crate::io::{
    Created, SolveLimits, TaskOptions, check_output, json_text, load_problem, resolve_target, write_stdout,
};
use crate::render::policy_text;
use action_transfer_experiments::plot::{ImageFormat, PolicyMap, write_policy_map};

/// `atx solve FILE`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A map file or a JSON MDP.
    pub file: PathBuf,
    /// Options for reading map files (gamma, unreachable cells).
    #[command(flatten)]
    pub task: TaskOptions,
    /// Bounds on exact solving.
    #[command(flatten)]
    pub limits: SolveLimits,
    /// Stop value iteration when the largest change in a sweep is below this.
    #[arg(long, default_value_t = 1e-10, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Draw the policy on the map in the terminal.
    #[arg(long)]
    pub render: bool,
    /// Write a value heat map with the policy's arrows as SVG.
    #[arg(long, value_name = "PATH")]
    pub svg: Option<PathBuf>,
    /// Write the same picture as PNG.
    #[arg(long, value_name = "PATH")]
    pub png: Option<PathBuf>,
}

/// Runs `atx solve`: solves the task exactly and prints (or draws) the
/// optimal values, action set and policy.
pub fn run(args: Args) -> Result<()> {
    let limits = args.limits.clone();
    limits.within(|| run_within(args))
}

/// [`run`] within the solve limits.
fn run_within(args: Args) -> Result<()> {
    let options = SolveOptions::with_tolerance(args.tolerance);
    options.check()?;
    let problem = load_problem(&args.file, &args.task)?;
    if (args.render || args.svg.is_some() || args.png.is_some()) && problem.layout.is_none() {
        bail!(
            "{}: --render, --svg and --png need a grid world (a map, or a JSON MDP with \"grid\")",
            args.file.display()
        );
    }
    let optimal = OptimalSolution::solve(&problem.mdp, Restriction::default(), options);
    let set = ActionSet::of_policy(&problem.mdp, &optimal.policy);
    let shown = shown_actions(&problem, &optimal.policy);
    // Pictures: both paths checked before either is drawn, and the first
    // removed again if the second fails.
    let pictures = [(&args.svg, ImageFormat::Svg), (&args.png, ImageFormat::Png)];
    for (path, _) in pictures {
        if let Some(path) = path {
            check_output(path)?;
        }
    }
    let mut created = Created::new();
    for (path, format) in pictures {
        if let Some(path) = path {
            let name = args.file.display().to_string();
            let title = format!("{name}: optimal values and policy");
            let map = PolicyMap {
                layout: problem.layout.as_ref().expect("checked above"),
                values: optimal.values(),
                actions: &shown,
                title: &title,
            };
            created.note_if_new(&resolve_target(path)?);
            write_policy_map(&map, path, format)?;
        }
    }
    created.keep();
    let mut text = String::new();
    if args.json {
        text = json_text(&solution_json(&problem, &optimal, &set, &shown))?;
    } else {
        text.push_str(&solution_text(
            &args.file.display().to_string(),
            &problem,
            &optimal,
            &set,
        ));
        if args.render {
            text.push('\n');
            text.push_str(&policy_text(
                problem.layout.as_ref().expect("checked above"),
                &shown,
            ));
        }
    }
    write_stdout(text.as_bytes())?;
    if !args.json {
        for path in pictures.iter().filter_map(|(path, _)| path.as_ref()) {
            crate::io::status(&format!("wrote {}", path.display()))?;
        }
    }
    Ok(())
}

/// The action to draw per state: `None` where the choice does not matter.
pub(crate) fn shown_actions(problem: &Problem, policy: &[usize]) -> Vec<Option<(usize, f64)>> {
    let mdp = &problem.mdp;
    (0..mdp.n_states())
        .map(|s| {
            let a = mdp.actions().get(policy[s]);
            mdp.is_decision_state(s)
                .then(|| (a.group, a.param.unwrap_or(f64::NAN)))
        })
        .collect()
}

fn action_json(mdp: &FiniteMdp, a: usize) -> Value {
    let action = mdp.actions().get(a);
    json!({"direction": mdp.actions().group_name(a), "p": action.param, "label": action.label})
}

fn solution_json(
    problem: &Problem,
    optimal: &OptimalSolution,
    set: &ActionSet,
    shown: &[Option<(usize, f64)>],
) -> Value {
    let mdp = &problem.mdp;
    let per_state: Vec<Value> = (0..mdp.n_states())
        .map(|s| {
            let action = match shown[s] {
                Some(_) => action_json(mdp, optimal.policy[s]),
                None => Value::Null,
            };
            match &problem.layout {
                Some(layout) => {
                    let (row, col) = layout.cell_of(s);
                    json!({"row": row, "col": col, "kind": layout.kind_of(s), "value": optimal.values()[s], "action": action})
                }
                None => json!({"state": s, "value": optimal.values()[s], "action": action}),
            }
        })
        .collect();
    let key = if problem.layout.is_some() {
        "cells"
    } else {
        "states"
    };
    let action_set: Vec<Value> = set
        .actions()
        .iter()
        .zip(set.relevance())
        .map(|(&a, &r)| {
            let mut v = action_json(mdp, a);
            v["relevance"] = r.into();
            v
        })
        .collect();
    json!({
        "average_value": optimal.solution.average_value(),
        "sweeps": optimal.solution.sweeps,
        "residual": optimal.solution.residual,
        key: per_state,
        "action_set": action_set,
    })
}

fn solution_text(name: &str, problem: &Problem, optimal: &OptimalSolution, set: &ActionSet) -> String {
    let mdp = &problem.mdp;
    let mut out = String::new();
    let decision = mdp.decision_states().len();
    let _ = writeln!(
        out,
        "{name}: {} state{} ({decision} decision state{}), {} actions, gamma {}",
        mdp.n_states(),
        if mdp.n_states() == 1 { "" } else { "s" },
        if decision == 1 { "" } else { "s" },
        mdp.n_actions(),
        mdp.gamma()
    );
    let _ = writeln!(
        out,
        "average optimal state value: {:.4}",
        optimal.solution.average_value()
    );
    let _ = writeln!(
        out,
        "value iteration: {} sweeps, final residual {:.1e}",
        optimal.solution.sweeps, optimal.solution.residual
    );
    if let Some(layout) = &problem.layout {
        let count = |k: CellKind| (0..layout.n_states()).filter(|&s| layout.kind_of(s) == k).count();
        let _ = writeln!(
            out,
            "cells: {} empty, {} quicksand, 1 goal",
            count(CellKind::Empty),
            count(CellKind::Quicksand)
        );
    }
    out.push_str(&crate::render::action_set_text(mdp, set, "optimal action set"));
    out
}
