//! Aggregation of a complete experiment: mean curves, the plot, REPORT.md.
//! Everything here is a function of the files in the results directory, so
//! a merged set of shards reports exactly what one machine would.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use action_transfer::experiment::MeanCurve;
use action_transfer::experiment::claims::{
    ClaimResult, ExperimentSummary, PairResult, PanelSummary, Verdict, paper_claims,
};
use action_transfer::experiment::compare::{Relation, holds_from, relation};
use action_transfer::learn::{ActionCoding, BestSoFar, Schedule};
use action_transfer::stats::Summary;
use action_transfer::transfer::{Solver, excluded_whole_groups};
use anyhow::{Context, Result, anyhow};

use super::Experiment;
use crate::io::curve_csv;
use crate::io::{json_text, write_atomic};
use crate::plot::{Curve, ImageFormat, Panel, write_panels};

fn legend(kind: &str, learned_own: bool) -> &'static str {
    match kind {
        "F" => "F (full)",
        "O" if learned_own => "O (own set, learned)",
        "O" => "O (optimal)",
        "T" => "T (regular transfer)",
        "R" => "R (RTP)",
        "T+" => "T+ (regular, re-admitting)",
        "R+" => "R+ (RTP, re-admitting)",
        _ => "random subset",
    }
}

/// The curves of one panel: `(kind, id)` pairs.
fn panel_curves(exp: &Experiment, aux: &str) -> Vec<(&'static str, String)> {
    let mut curves = vec![("F", "F".to_string()), ("O", "O".to_string())];
    curves.push(("T", format!("T-{aux}")));
    curves.push(("R", format!("R-{aux}")));
    if exp.config.random_subset {
        curves.push(("X", format!("X-{aux}")));
    }
    if exp.config.readmit.is_some() {
        curves.push(("T+", format!("T+-{aux}")));
        curves.push(("R+", format!("R+-{aux}")));
    }
    curves
}

struct Loaded {
    means: BTreeMap<String, MeanCurve>,
    sizes: BTreeMap<String, usize>,
    /// Per re-admitting curve whose set excludes whole groups of several
    /// actions: their names and action count, let in whole from the start.
    whole_groups: BTreeMap<String, (Vec<String>, usize)>,
}

fn load(exp: &Experiment) -> Result<Loaded> {
    let checkpoints = exp.checkpoints();
    let space = &exp.space;
    let mut means = BTreeMap::new();
    let mut sizes = BTreeMap::new();
    let mut whole_groups = BTreeMap::new();
    let admits_whole = exp.config.readmit.as_ref().is_some_and(|r| r.whole_groups);
    let plan = exp.plan();
    for curve in plan.curves() {
        let id = curve.name(&plan.aux_names);
        let runs = (0..exp.config.runs)
            .map(|r| {
                exp.store
                    .load_run(&id, r, &checkpoints)?
                    .ok_or_else(|| anyhow!("run {r} of curve {id} is missing"))
            })
            .collect::<Result<Vec<_>>>()?;
        means.insert(id.clone(), MeanCurve::of(&runs, exp.config.best_so_far));
        let set = exp
            .store
            .load_set(&id, space)?
            .ok_or_else(|| anyhow!("set {id} is missing"))?;
        if admits_whole && curve.readmits() {
            let groups = excluded_whole_groups(&set, space);
            if !groups.is_empty() {
                let added = space.iter().filter(|a| groups.contains(&a.group)).count();
                let names = groups.iter().map(|&g| space.groups()[g].clone()).collect();
                whole_groups.insert(id.clone(), (names, added));
            }
        }
        sizes.insert(id, set.len());
    }
    Ok(Loaded {
        means,
        sizes,
        whole_groups,
    })
}

/// Writes curves/*.csv, figure8.png/.svg, REPORT.md and summary.json.
pub fn aggregate(exp: &Experiment) -> Result<()> {
    let loaded = load(exp)?;
    for (id, mean) in &loaded.means {
        write_atomic(
            &exp.store.path(&format!("curves/{id}.csv")),
            curve_csv(mean)?.as_bytes(),
        )?;
    }
    let learned_own = exp.config.domain_section().learns_own_set();
    let panels: Vec<Panel> = exp
        .aux_names
        .iter()
        .map(|aux| Panel {
            title: format!(
                "auxiliary {} {}",
                exp.domain().task_noun(),
                aux.strip_prefix("aux_").unwrap_or(aux)
            ),
            optimum: exp.optimum,
            optimum_label: exp.domain().optimum_label().into(),
            value_label: exp.domain().value_label().into(),
            curves: panel_curves(exp, aux)
                .into_iter()
                .map(|(kind, id)| {
                    let m = &loaded.means[&id];
                    Curve {
                        name: legend(kind, learned_own).to_string(),
                        episodes: m.episodes.iter().map(|&e| e as f64).collect(),
                        mean: m.best.iter().map(|s| s.mean).collect(),
                        lower: m.best.iter().map(|s| s.lower).collect(),
                        upper: m.best.iter().map(|s| s.upper).collect(),
                    }
                })
                .collect(),
        })
        .collect();
    write_panels(&panels, &exp.store.path("figure8.png"), ImageFormat::Png)?;
    write_panels(&panels, &exp.store.path("figure8.svg"), ImageFormat::Svg)?;
    let (report, summary) = report(exp, &loaded);
    write_atomic(&exp.store.path("REPORT.md"), report.as_bytes())?;
    write_atomic(&exp.store.path("summary.json"), json_text(&summary)?.as_bytes())?;
    Ok(())
}

/// The experiment's summary, as `summary.json` holds it.
pub fn read_summary(exp: &Experiment) -> Result<ExperimentSummary> {
    let path = exp.store.path("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// One line for the terminal: the claims' verdicts.
pub fn summary_line(exp: &Experiment) -> Result<String> {
    let summary = read_summary(exp)?;
    let parts: Vec<String> = summary
        .panels
        .iter()
        .map(|panel| {
            if panel.claims.is_empty() {
                // No claims of the paper's here: how T and R end against F.
                let ends: Vec<String> = panel
                    .pairs
                    .iter()
                    .filter(|p| p.a == "F" && (p.b == "T" || p.b == "R"))
                    .map(|p| format!("F {} {}", p.end.symbol(), p.b))
                    .collect();
                return format!("{}: {} at the end", panel.map, ends.join(", "));
            }
            let held = panel
                .claims
                .iter()
                .filter(|c| c.verdict == Verdict::Reproduced)
                .count();
            format!("{}: {held}/{} claims reproduced", panel.map, panel.claims.len())
        })
        .collect();
    Ok(parts.join("; "))
}

/// A markdown table with a row per auxiliary map and a column per curve of
/// its panel.
fn table<'a>(
    out: &mut String,
    exp: &Experiment,
    columns: impl Iterator<Item = &'a str>,
    cell: impl Fn(&str) -> String,
) {
    let columns: Vec<&str> = columns.collect();
    let _ = writeln!(out, "| {} |", columns.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(columns.len()));
    for aux in &exp.aux_names {
        let _ = write!(out, "| {aux} |");
        for (_, id) in panel_curves(exp, aux) {
            let _ = write!(out, " {} |", cell(&id));
        }
        out.push('\n');
    }
}

fn fmt_summary(s: &Summary) -> String {
    format!("{:.4} ± {:.4}", s.mean, s.std_error)
}

fn report(exp: &Experiment, loaded: &Loaded) -> (String, ExperimentSummary) {
    let c = &exp.config;
    let episodes = &loaded.means["F"].episodes;
    let last = episodes.len() - 1;
    let mut out = String::new();
    let title = exp.domain().title();
    let _ = writeln!(out, "{title}");
    if c.quick {
        let _ = writeln!(out, "**{}.**\n", exp.domain().quick_report_note());
    }
    let evaluated = exp.domain().evaluated();
    let _ = writeln!(
        out,
        "Computed by {} from the runs in this directory. Primary {} `{}`; {} runs per curve; \
         {} episodes of {} steps; greedy policy evaluated {evaluated} every {} episodes; seed {}.",
        exp.domain().front_door(),
        exp.domain().task_noun(),
        exp.primary_name,
        c.runs,
        c.learner.episodes,
        c.learner.steps_per_episode,
        c.checkpoint_every,
        c.seed
    );
    let p = exp.domain().parameter();
    let _ = writeln!(
        out,
        "Learner: epsilon {}, alpha {}, Q initialised to {}, {}. Auxiliary tasks solved by {}{}; \
         RTP with phi = {}, {} trials, value range from the {}.\n",
        schedule(&c.learner.epsilon),
        schedule(&c.learner.alpha),
        c.learner.initial_q,
        match c.learner.coding {
            ActionCoding::Tabular => "tabular".to_string(),
            ActionCoding::TileCoded { tilings, tile_width } => {
                format!("{tilings} tilings of width {tile_width} over {p}")
            }
            ActionCoding::Polynomial { degree } => format!("a polynomial of degree {degree} in {p}"),
        },
        match c.auxiliary_solver.solver {
            Solver::Exact => "value iteration".to_string(),
            Solver::QLearning => match c.auxiliary_solver.learner.coding {
                ActionCoding::Tabular => "tabular Q-learning".to_string(),
                ActionCoding::TileCoded { tilings, tile_width } => {
                    format!("Q-learning with {tilings} tilings of width {tile_width} over {p}")
                }
                ActionCoding::Polynomial { degree } => {
                    format!("Q-learning with a polynomial of degree {degree} in {p}")
                }
            },
        },
        match c.auxiliary_solver.solver {
            Solver::Exact => String::new(),
            Solver::QLearning => {
                let a = &c.auxiliary_solver.learner;
                format!(
                    " ({} episodes, alpha {}, epsilon {})",
                    a.episodes,
                    schedule(&a.alpha),
                    schedule(&a.epsilon)
                )
            }
        },
        c.rtp.phi,
        c.rtp.trials,
        match c.rtp.value_range {
            action_transfer::transfer::ValueRange::Model => "model",
            action_transfer::transfer::ValueRange::Observed => "observed rewards",
        }
    );
    out.push_str(&exp.tasks.description(exp));
    out.push_str("![Figure 8](figure8.png)\n\n");

    // Action-set sizes and final values, one row per panel.
    let random = |name: &'static str| c.random_subset.then_some(name);
    let readmit = |names: [&'static str; 2]| c.readmit.is_some().then_some(names).into_iter().flatten();
    out.push_str("## Action-set sizes\n\n");
    let first = format!("auxiliary {}", exp.domain().task_noun());
    let columns = [first.as_str(), "F", "O", "T (regular)", "R (RTP)"];
    table(
        &mut out,
        exp,
        columns
            .into_iter()
            .chain(random("random subset"))
            .chain(readmit(["T+ (T's set)", "R+ (R's set)"])),
        |id| {
            let size = loaded.sizes.get(id).copied().unwrap_or(0);
            match loaded.whole_groups.get(id) {
                Some((names, added)) => format!("{size} + {added} ({} whole)", names.join(", ")),
                None => size.to_string(),
            }
        },
    );
    let _ = writeln!(out, "\n## Values at episode {}\n", episodes[last]);
    let columns = [first.as_str(), "F", "O", "T", "R"];
    table(
        &mut out,
        exp,
        columns
            .into_iter()
            .chain(random("random"))
            .chain(readmit(["T+", "R+"])),
        |id| fmt_summary(&loaded.means[id].best[last]),
    );
    if let Some(r) = &c.readmit {
        readmission_section(&mut out, exp, loaded, r);
    }

    // Claims.
    let mut panels = Vec::new();
    let judged = exp.domain().judges_paper_claims();
    if judged {
        out.push_str("\n## The paper's claims\n\n");
        out.push_str(
            "A claim `A < B from E` is reproduced when A is significantly below B at every checkpoint from episode \
             E to the end of the run. \"Holds from\" is the earliest checkpoint from which it holds to the end \
             here.\n\n",
        );
        out.push_str("| map | paper | relation | holds from (here) | at the paper's episode | verdict |\n");
        out.push_str("|---|---|---|---|---|---|\n");
    }
    for aux in &exp.aux_names {
        let mut claims = Vec::new();
        if let Some((caption, paper)) = paper_claims(aux).filter(|_| judged) {
            for claim in paper {
                let id = |kind: &str| {
                    if kind == "F" || kind == "O" {
                        kind.to_string()
                    } else {
                        format!("{kind}-{aux}")
                    }
                };
                let (a, b) = (&loaded.means[&id(claim.a)], &loaded.means[&id(claim.b)]);
                let (result, at) = ClaimResult::judge(&claim, a, b, c.significance);
                let at_text = at.map_or("—".to_string(), |at| {
                    format!(
                        "{} {} {} ({} vs {}, p = {:.2e})",
                        claim.a,
                        at.relation.symbol(),
                        claim.b,
                        fmt_summary(&a.best[at.index]),
                        fmt_summary(&b.best[at.index]),
                        at.test.p_value
                    )
                });
                let _ = writeln!(
                    out,
                    "| {aux} | {caption} | {} | {} | {at_text} | {} |",
                    result.relation,
                    result.holds_from.map_or("never".to_string(), |e| e.to_string()),
                    result.verdict.text(),
                );
                claims.push(result);
            }
        }
        panels.push(PanelSummary {
            claims,
            map: aux.clone(),
            pairs: Vec::new(),
        });
    }

    // Pairwise orderings.
    out.push_str("\n## All pairwise orderings\n\n");
    out.push_str(
        "For each pair, the relation at the last checkpoint (`<`, `>`, or `~` for not significant), its p-value, \
         and the earliest checkpoint from which that relation holds to the end.\n",
    );
    for (p, aux) in exp.aux_names.iter().enumerate() {
        let _ = writeln!(
            out,
            "\n### {aux}\n\n| pair | at the end | p | holds from |\n|---|---|---|---|"
        );
        let curves = panel_curves(exp, aux);
        let mut pairs = Vec::new();
        for i in 0..curves.len() {
            for j in i + 1..curves.len() {
                let (ka, kb) = (curves[i].0, curves[j].0);
                let (a, b) = (&loaded.means[&curves[i].1], &loaded.means[&curves[j].1]);
                let relations: Vec<Relation> = (0..episodes.len())
                    .map(|k| relation(&a.best[k], &b.best[k], c.significance).0)
                    .collect();
                let (end, test) = relation(&a.best[last], &b.best[last], c.significance);
                let from = holds_from(&relations, end).map(|k| episodes[k]);
                let name = |k: &str| if k == "X" { "random" } else { k }.to_string();
                let _ = writeln!(
                    out,
                    "| {} {} {} | {} vs {} | {:.2e} | {} |",
                    name(ka),
                    end.symbol(),
                    name(kb),
                    fmt_summary(&a.best[last]),
                    fmt_summary(&b.best[last]),
                    test.p_value,
                    from.map_or("—".into(), |e| e.to_string())
                );
                pairs.push(PairResult {
                    a: name(ka),
                    b: name(kb),
                    end,
                    from,
                    p: test.p_value,
                });
            }
        }
        panels[p].pairs = pairs;
    }

    out.push_str(&exp.tasks.checks(exp));
    let summary = ExperimentSummary {
        episodes: episodes[last],
        optimum: exp.optimum,
        panels,
        runs: c.runs,
    };
    (out, summary)
}

/// The re-admitting curves against F and their own set's curve: at the
/// last checkpoint whether T+ and R+ are below F, and early on how much of
/// T's and R's lead over F they keep.
fn readmission_section(
    out: &mut String,
    exp: &Experiment,
    loaded: &Loaded,
    r: &action_transfer::transfer::Readmission,
) {
    let c = &exp.config;
    let episodes = &loaded.means["F"].episodes;
    let last = episodes.len() - 1;
    let _ = writeln!(
        out,
        "\n## Re-admission\n\nT+ and R+ learn with T's and R's sets and re-admit the excluded actions \
         (docs/method.md, \"Re-admitting excluded actions\"): a share {} of the exploratory steps tries an \
         excluded action, excluded actions start at {} and their first samples count a margin of {} of the \
         spread of the starting values below their targets, shrinking as 1/sqrt(n).\n",
        r.share,
        r.initial_q
            .map_or("the smallest value of the task's reward model".to_string(), |q| q
                .to_string()),
        r.margin,
    );
    if !loaded.whole_groups.is_empty() {
        let which: Vec<String> = loaded
            .whole_groups
            .iter()
            .map(|(id, (names, _))| format!("{id} ({})", names.join(", ")))
            .collect();
        let _ = writeln!(
            out,
            "A group of several actions that a set excludes entirely is let in whole from the start, started \
             optimistically as in F and explored as one of the set's groups: {}.\n",
            which.join("; ")
        );
    }
    let early: Vec<usize> = [1_000, 5_000]
        .into_iter()
        .filter_map(|e| episodes.iter().position(|&x| x == e))
        .collect();
    let _ = write!(out, "| {} | curve | vs F at the end |", exp.domain().task_noun());
    for &k in &early {
        let _ = write!(out, " lead over F kept at {} |", episodes[k]);
    }
    out.push_str("\n|---|---|---|");
    out.push_str(&"---|".repeat(early.len()));
    out.push('\n');
    let f = &loaded.means["F"];
    for aux in &exp.aux_names {
        for kind in ["T", "R"] {
            let (plain, plus) = (
                &loaded.means[&format!("{kind}-{aux}")],
                &loaded.means[&format!("{kind}+-{aux}")],
            );
            let (end, test) = relation(&plus.best[last], &f.best[last], c.significance);
            let _ = write!(
                out,
                "| {aux} | {kind}+ | {kind}+ {} F ({} vs {}, p = {:.2e}) |",
                end.symbol(),
                fmt_summary(&plus.best[last]),
                fmt_summary(&f.best[last]),
                test.p_value
            );
            for &k in &early {
                let lead = plain.best[k].mean - f.best[k].mean;
                let kept = plus.best[k].mean - f.best[k].mean;
                let text = match relation(&plain.best[k], &f.best[k], c.significance).0 {
                    Relation::Above => format!("{:.0}% ({kept:.3} of {lead:.3})", 100.0 * kept / lead),
                    other => format!("no lead to keep ({kind} {} F)", other.symbol()),
                };
                let _ = write!(out, " {text} |");
            }
            out.push('\n');
        }
    }
}

/// A schedule as the report writes it: `0.1`, or `0.5 -> 0.005`.
fn schedule(s: &Schedule) -> String {
    match *s {
        Schedule::Constant(x) => x.to_string(),
        Schedule::Annealed { start, end } => format!("{start} -> {end}"),
    }
}

/// The auxiliary learner's representation over continuous states, in the
/// words of `domain` (its action parameter and its unit of state).
pub(super) fn auxiliary_tiling(
    learner: &action_transfer::learn::QLearning,
    domain: &dyn super::domain::Domain,
) -> String {
    let (p, (one, units)) = (domain.parameter(), domain.state_units());
    let state = match learner.state_tiling {
        t if t.tilings == 1 && t.tile_width == 1.0 => format!("one tiling of {one}"),
        t if t.tilings == 1 => format!("one tiling of width {} {units}", t.tile_width),
        t => format!("{} tilings of width {} {units}", t.tilings, t.tile_width),
    };
    let action = match learner.coding {
        ActionCoding::Tabular => format!("tabular over {p}"),
        ActionCoding::TileCoded { tilings, tile_width } => {
            format!("{tilings} tilings of width {tile_width} over {p}")
        }
        ActionCoding::Polynomial { degree } => format!("a polynomial of degree {degree} in {p}"),
    };
    format!("{state}, {action}")
}

/// Which policies the best-so-far curves count, in words.
pub(super) fn counted_policies(c: &action_transfer::experiment::config::Config) -> String {
    match c.best_so_far {
        BestSoFar::Learned => format!(
            "that learning has produced so far (checkpoints from episode {} on; the point at episode 0 is the \
             untrained policy, shown but not counted: early learned policies are worse than it, and counting it \
             would hide every difference until a learned policy beats it)",
            c.checkpoint_every.min(c.learner.episodes)
        ),
        BestSoFar::IncludingUntrained => {
            "seen so far, the untrained policy at episode 0 included (`best_so_far = \"including-untrained\"`)"
                .to_string()
        }
    }
}
