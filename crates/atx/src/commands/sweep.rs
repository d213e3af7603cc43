//! `atx sweep`: Figure 8 over a grid of configuration values
//! ([`action_transfer_experiments::sweep`]).

use std::path::PathBuf;
use std::time::Instant;

use action_transfer::experiment::Watch;
use action_transfer_experiments::figure8::{Experiment, Monitor, QUICK_NOTE, parse_shard};

use super::figure8::Bars;
use action_transfer::experiment::overrides::parse_sets;
use action_transfer_experiments::sweep::{self, AuxiliarySource, Outcome, Request};
use anyhow::Result;

use crate::io::{json_text, status};

/// `atx sweep`
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A sweep file (TOML): `config` (the base figure8 config, relative to
    /// the file), `[set]` (keys set in every cell) and `[grid]` (each key's
    /// values). Without it the base is the shipped experiments/figure8.toml
    /// and the grid comes from --grid alone.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A grid axis: `KEY=V1,V2,...` with TOML values (repeatable; adds to the
    /// file's grid), e.g. `--grid learner.tile_width=0.03,0.05 --grid
    /// auxiliary_solver.solver='"exact","q-learning"'`.
    #[arg(long = "grid", value_name = "KEY=V1,V2,...")]
    pub grid: Vec<String>,
    /// Set a config key in every cell (repeatable; adds to the file's `[set]`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Every cell with figure8's --quick settings (applied after --set and
    /// the file's `[set]`, before the grid): a smoke test.
    #[arg(long)]
    pub quick: bool,
    /// Run only the cells of shard I of N (cell j belongs to shard j mod N);
    /// shards may share the sweep directory.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
    /// The sweep directory.
    #[arg(short, long, value_name = "DIR", default_value = "results/sweep")]
    pub output: PathBuf,
}

/// Runs `atx sweep`.
pub fn run(args: Args) -> Result<()> {
    let shard = parse_shard(args.shard.as_deref())?;
    crate::threads::check_threads(args.threads)?;
    let request = Request {
        config: args.config.clone(),
        grid: args.grid.clone(),
        set: parse_sets(&args.set)?,
        quick: args.quick,
    };
    let started = Instant::now();
    let (threads, outcome) = crate::threads::with_threads(args.threads, || {
        (
            rayon::current_num_threads(),
            sweep::run(&request, &args.output, shard, &Notes::default()),
        )
    })?;
    let Outcome {
        cells,
        complete,
        ran,
        summary,
        quick,
    } = outcome?;
    let elapsed = started.elapsed().as_secs_f64();
    if args.json {
        let doc = serde_json::json!({
            "dir": args.output.display().to_string(),
            "cells": cells,
            "complete_cells": complete.iter().filter(|&&c| c).count(),
            "ran": ran.iter().map(|r| serde_json::to_value(r).expect("serialisable")).collect::<Vec<_>>(),
            "threads": threads,
            "wall_seconds": elapsed,
            "summary": summary,
        });
        return crate::out!("{}", json_text(&doc)?);
    }
    let reused = ran
        .iter()
        .filter(|r| r.auxiliary == AuxiliarySource::Reused)
        .count();
    let solved = ran
        .iter()
        .filter(|r| r.auxiliary == AuxiliarySource::Solved)
        .count();
    status(&format!(
        "ran {} cell{} ({solved} solving their auxiliary tasks, {reused} reusing another cell's)",
        ran.len(),
        if ran.len() == 1 { "" } else { "s" }
    ))?;
    let dir = args.output.display();
    match summary {
        Some(s) => {
            let counts: Vec<usize> = s["cells"]
                .as_array()
                .expect("cells")
                .iter()
                .map(|c| c["reproduced"].as_u64().expect("a count") as usize)
                .collect();
            crate::outln!(
                "sweep of {} cells: {}-{} of {} claims reproduced per cell",
                cells,
                counts.iter().min().expect("a cell"),
                counts.iter().max().expect("a cell"),
                s["claims"]
            )?;
            if quick {
                crate::outln!("note: {}", QUICK_NOTE)?;
            }
            status(&format!(
                "wrote {dir}/SUMMARY.md, {dir}/summary.json, {dir}/heatmap.png, {dir}/heatmap.svg"
            ))?;
        }
        None => status(&format!(
            "{} of {} cells complete in {dir}; the summary is written when all are (run again without --shard)",
            complete.iter().filter(|&&c| c).count(),
            cells
        ))?,
    }
    let plural = if threads == 1 { "thread" } else { "threads" };
    status(&format!("wall time {elapsed:.1} s on {threads} {plural}"))
}

/// The figure8 progress bars of each cell, and cells starting as status
/// lines.
#[derive(Default)]
struct Notes {
    bars: Bars,
}

impl Monitor for Notes {
    fn watch(&self) -> &dyn Watch {
        self.bars.watch()
    }

    fn begin(&self, exp: &Experiment) {
        self.bars.begin(exp);
    }

    fn finished(&self) {
        self.bars.finished();
    }

    fn note(&self, line: &str) {
        self.bars.note(line);
    }

    fn status(&self, line: &str) {
        let _ = status(line);
    }
}
