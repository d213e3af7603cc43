//! Sweeps (`atx sweep`): Figure 8 over a grid of configuration values — one complete
//! `atx figure8` results directory per cell, auxiliary solutions reused
//! across cells whose keys do not affect them, and a summary of which of
//! the paper's claims each cell reproduces.
//!
//! Layout of the sweep directory:
//!
//! ```text
//! DIR/sweep.toml            the sweep: base config text, the keys set in every cell, the grid
//! DIR/cells/NN-KEY=V_.../   one figure8 results directory per cell (resumable, self-contained)
//! DIR/timings/NN.json       wall time of the invocation that completed the cell, and whether
//!                           its auxiliary tasks were solved, reused or already on disk
//! DIR/SUMMARY.md            the table of cells and claims (when every cell is complete)
//! DIR/summary.json          the same, for programs
//! DIR/heatmap.png, .svg     claims reproduced per cell
//! ```

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

use action_transfer::experiment::claims::{ExperimentSummary, Verdict};
use action_transfer::experiment::{CurveId, Shard, check_results_dir};
use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use crate::figure8::domain::DomainOf as _;
use crate::figure8::shipped::ConfigSource;
use crate::figure8::{self, Experiment, Monitor};
use crate::io::{Created, json_text, read_input_text, write_atomic};
use crate::plot::{CountMap, ImageFormat, write_count_map};
use action_transfer::experiment::config::{CheckedConfig, Config};
use action_transfer::experiment::limits::MAX_SWEEP_CELLS;
use action_transfer::files;

/// What defines a sweep, from a front door's arguments.
#[derive(Debug, Clone, Default)]
pub struct Request {
    /// A sweep file (TOML): `config` (the base figure8 config, relative to
    /// the file), `[set]` (keys set in every cell) and `[grid]` (each key's
    /// values). Without it the base is the shipped experiments/figure8.toml
    /// and the grid comes from `grid` alone.
    pub config: Option<PathBuf>,
    /// Grid axes `KEY=V1,V2,...` with TOML values (added to the file's grid).
    pub grid: Vec<String>,
    /// `KEY=VALUE` set in every cell (added to the file's `[set]`).
    pub set: Vec<(String, String)>,
    /// Every cell with figure8's quick settings (applied after the sets,
    /// before the grid): a smoke test.
    pub quick: bool,
}

/// What one invocation of [`run`] did.
#[derive(Debug)]
pub struct Outcome {
    /// Number of cells of the sweep.
    pub cells: usize,
    /// Which cells are complete now, in cell order.
    pub complete: Vec<bool>,
    /// The cells this invocation ran.
    pub ran: Vec<Ran>,
    /// The sweep's summary.json, once every cell is complete.
    pub summary: Option<serde_json::Value>,
    /// Whether the cells are smoke tests.
    pub quick: bool,
}

/// A sweep file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// The base figure8 config, relative to the sweep file.
    config: String,
    /// Keys set in every cell.
    #[serde(default)]
    set: toml::Table,
    /// Each swept key's values.
    #[serde(default)]
    grid: toml::Table,
}

/// One swept key and its values (TOML text).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// The dotted config key.
    pub key: String,
    /// Its values, as TOML text.
    pub values: Vec<String>,
}

/// The sweep as stored in `DIR/sweep.toml`: what determines every cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    /// Every cell with figure8's --quick settings.
    quick: bool,
    /// `KEY=VALUE` set in every cell, in order.
    set: Vec<(String, String)>,
    /// The grid axes, in order (the last varies fastest).
    axis: Vec<Axis>,
    /// The base figure8 config's text.
    base: String,
}

/// One cell: its index, its values (one per axis) and its directory name.
#[derive(Debug, Clone)]
struct Cell {
    index: usize,
    values: Vec<String>,
    dir: String,
    config: CheckedConfig,
}

/// Keys that define the experiment's panels rather than a setting of it.
const FIXED_KEYS: &[&str] = &["primary", "auxiliary", "quick"];

/// Runs the cells of `request` in `dir` that `shard` owns (all, if
/// `None`) and are not complete yet, then writes the summary if every cell
/// is complete.
pub fn run(request: &Request, dir: &Path, shard: Option<Shard>, monitor: &dyn Monitor) -> Result<Outcome> {
    check_results_dir(dir).context("the sweep directory")?;
    let (stored, source) = read_sweep(request)?;
    let cells = plan_cells(&stored, &source)?;
    // Every cell left to run is read and checked (its maps, its tasks,
    // their memory) before the sweep directory is made or any cell runs.
    for cell in &cells {
        if shard.is_none_or(|s| cell.index % s.count == s.index) && !is_complete(&cell_dir(dir, cell)) {
            figure8::check_new(&cell.config, &source).with_context(|| format!("cell {}", cell.dir))?;
        }
    }
    let mut created = Created::new();
    created.note_if_new(dir);
    open_dir(dir, &stored)?;
    created.keep();
    let mine: Vec<&Cell> = cells
        .iter()
        .filter(|c| shard.is_none_or(|s| c.index % s.count == s.index))
        .collect();
    let ran = run_cells(dir, &source, &cells, &mine, monitor)?;
    let complete: Vec<bool> = cells.iter().map(|c| is_complete(&cell_dir(dir, c))).collect();
    let summary = if complete.iter().all(|&c| c) {
        Some(write_summary(dir, &stored, &cells)?)
    } else {
        None
    };
    Ok(Outcome {
        cells: cells.len(),
        complete,
        ran,
        summary,
        quick: stored.quick,
    })
}

/// Reads and checks a sweep as [`run`] does (the sweep file, `--grid`,
/// `--set`, `--quick`) and plans its cells, writing nothing; returns the
/// number of cells. The fuzz harness feeds its parsers through this.
pub fn plan(request: &Request) -> Result<usize> {
    let args = request;
    let (stored, source) = read_sweep(args)?;
    Ok(plan_cells(&stored, &source)?.len())
}

/// Reads the sweep file and the command line into what determines the cells.
fn read_sweep(args: &Request) -> Result<(Stored, ConfigSource)> {
    let (file, base_path) = match &args.config {
        Some(path) => {
            let text = read_input_text(path, &files::CONFIG)?;
            let file: SweepFile = action_transfer::experiment::overrides::deserialize(
                text.parse::<toml::Table>()
                    .map_err(|e| anyhow!("{}: {e}", path.display()))?,
                &path.display().to_string(),
            )?;
            let base = path.parent().unwrap_or(Path::new(".")).join(&file.config);
            (Some(file), Some(base))
        }
        None => (None, None),
    };
    // Without a base configuration, the paper's grid world.
    let (base, source) = figure8::config_text(base_path.as_deref(), &figure8::domain::Grid)?;
    let mut set: Vec<(String, String)> = Vec::new();
    let mut axes: Vec<Axis> = Vec::new();
    if let Some(file) = &file {
        for (key, value) in &file.set {
            set.push((key.clone(), value.to_string()));
        }
        for (key, values) in &file.grid {
            let values = values
                .as_array()
                .ok_or_else(|| anyhow!("grid key {key:?}: give a list of values, found {values}"))?;
            axes.push(Axis {
                key: key.clone(),
                values: values.iter().map(toml::Value::to_string).collect(),
            });
        }
    }
    set.extend(args.set.iter().cloned());
    for item in &args.grid {
        let (key, values) = item
            .split_once('=')
            .ok_or_else(|| anyhow!("--grid takes KEY=V1,V2,..., found {item:?}"))?;
        axes.push(Axis {
            key: key.trim().to_string(),
            values: split_values(values),
        });
    }
    check_axes(&axes, &set)?;
    Ok((
        Stored {
            quick: args.quick,
            set,
            axis: axes,
            base,
        },
        source,
    ))
}

/// Splits `a,b,[c,d],"e,f"` at the commas outside brackets and quotes.
fn split_values(text: &str) -> Vec<String> {
    let (mut out, mut current, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None::<char>);
    for c in text.chars() {
        match (quote, c) {
            (Some(q), _) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(current.trim().to_string());
                current.clear();
                continue;
            }
            _ => {}
        }
        current.push(c);
    }
    if !current.trim().is_empty() || !out.is_empty() {
        out.push(current.trim().to_string());
    }
    out
}

/// Refuses an empty grid, an axis without values or with a value twice, a
/// key swept twice or both set and swept, and keys that cannot vary.
fn check_axes(axes: &[Axis], set: &[(String, String)]) -> Result<()> {
    if axes.is_empty() {
        bail!("the sweep has no grid: give --grid KEY=V1,V2,... or a [grid] table in the sweep file");
    }
    let mut seen = BTreeSet::new();
    for axis in axes {
        if !seen.insert(axis.key.as_str()) {
            bail!("grid key {:?} is given twice", axis.key);
        }
        if axis.values.is_empty() || axis.values.iter().any(String::is_empty) {
            bail!(
                "grid key {:?} has an empty value list or an empty value",
                axis.key
            );
        }
        let distinct: BTreeSet<&String> = axis.values.iter().collect();
        if distinct.len() != axis.values.len() {
            bail!("grid key {:?} lists a value twice", axis.key);
        }
        if FIXED_KEYS.contains(&axis.key.as_str()) {
            bail!(
                "grid key {:?} cannot be swept: the maps and --quick define the experiment, not a setting of it",
                axis.key
            );
        }
        if set.iter().any(|(k, _)| *k == axis.key) {
            bail!("grid key {:?} is also set for every cell", axis.key);
        }
    }
    Ok(())
}

/// Every cell's config, checked (so a bad value fails before anything is
/// written); cells in row-major order, the last axis fastest.
fn plan_cells(stored: &Stored, source: &ConfigSource) -> Result<Vec<Cell>> {
    let count = stored
        .axis
        .iter()
        .try_fold(1usize, |n, axis| n.checked_mul(axis.values.len()))
        .unwrap_or(usize::MAX);
    if count > MAX_SWEEP_CELLS {
        bail!("the grid has {count} cells; the limit is {MAX_SWEEP_CELLS}");
    }
    let mut combos: Vec<Vec<String>> = vec![Vec::new()];
    for axis in &stored.axis {
        combos = combos
            .into_iter()
            .flat_map(|prefix| {
                axis.values.iter().map(move |v| {
                    let mut c = prefix.clone();
                    c.push(v.clone());
                    c
                })
            })
            .collect();
    }
    let width = combos.len().to_string().len().max(2);
    combos
        .into_iter()
        .enumerate()
        .map(|(index, values)| {
            // --quick last but for the grid, so that it stays a smoke test.
            let mut overrides = stored.set.clone();
            if stored.quick {
                overrides.extend(figure8::quick_overrides(&figure8::domain::Grid));
            }
            let assignments: Vec<(String, String)> = stored
                .axis
                .iter()
                .map(|a| a.key.clone())
                .zip(values.iter().cloned())
                .collect();
            overrides.extend(assignments.iter().cloned());
            let config = Config::parse(&stored.base, &overrides, &source.name())
                .with_context(|| format!("cell {}", describe(&assignments)))?
                .with_quick(stored.quick);
            if table_valued(&stored.base, &assignments) {
                bail!("a grid key names a table, not a value: sweep its keys one by one");
            }
            let name: String = assignments
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join("_");
            let safe: String = name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || "._=-".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            Ok(Cell {
                index,
                values,
                dir: format!("{index:0width$}-{}", &safe[..safe.len().min(MAX_NAME)]),
                config,
            })
        })
        .collect::<Result<Vec<Cell>>>()
        .and_then(distinct_cells)
}

/// Most bytes of a cell directory's name after its index: longer names
/// are cut (the index keeps them apart), so that a long value never makes
/// a name the file system refuses.
const MAX_NAME: usize = 120;

/// Refuses two cells with the same configuration: a value listed twice in
/// two spellings (`0.1` and `0.10`, `1` and `1.0`) computes the same cell
/// twice.
fn distinct_cells(cells: Vec<Cell>) -> Result<Vec<Cell>> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    for cell in &cells {
        let canonical = serde_json::to_string(&*cell.config).expect("a config serialises");
        if let Some(&first) = seen.get(&canonical) {
            bail!(
                "grid cells {} and {} have the same configuration: a value is listed twice \
                 (as {:?} and {:?})",
                cells[first].dir,
                cell.dir,
                cells[first].values.join(", "),
                cell.values.join(", ")
            );
        }
        seen.insert(canonical, cell.index);
    }
    Ok(cells)
}

/// Whether any assigned key names a table in the base config.
fn table_valued(base: &str, assignments: &[(String, String)]) -> bool {
    let Ok(table) = base.parse::<toml::Table>() else {
        return false;
    };
    assignments.iter().any(|(key, _)| {
        let mut current = Some(&table);
        let mut value = None;
        for part in key.split('.') {
            value = current.and_then(|t| t.get(part));
            current = value.and_then(toml::Value::as_table);
        }
        value.is_some_and(toml::Value::is_table)
    })
}

/// `k1=v1, k2=v2`.
fn describe(assignments: &[(String, String)]) -> String {
    assignments
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Creates the sweep directory or checks that it holds the same sweep.
///
/// Shards started together into a new directory race here, so
/// `sweep.toml` is published exclusively (a temporary file, then a link
/// that fails if another process published first; then the two are
/// compared) and before anything else is created in the directory.
fn open_dir(dir: &Path, stored: &Stored) -> Result<()> {
    let text = toml::to_string(stored).expect("a sweep serialises");
    let path = dir.join(SWEEP_FILE);
    let same = |existing: String| {
        if existing == text {
            Ok(())
        } else {
            Err(anyhow!(
                "{} holds another sweep (its {SWEEP_FILE} differs); choose another -o or remove it",
                dir.display()
            ))
        }
    };
    match files::read_text(&path, &files::CONFIG) {
        Ok(existing) => same(existing)?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            // Anything but another shard's sweep.toml in the making is
            // someone else's.
            let foreign = std::fs::read_dir(dir)
                .with_context(|| format!("cannot read {}", dir.display()))?
                .filter_map(|entry| entry.ok())
                .any(|entry| !entry.file_name().to_string_lossy().starts_with(PUBLISHING));
            if !path.exists() {
                if foreign {
                    bail!("{} is not empty and holds no {SWEEP_FILE}", dir.display());
                }
                let mut tmp = tempfile::Builder::new()
                    .prefix(PUBLISHING)
                    .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666))
                    .tempfile_in(dir)
                    .with_context(|| format!("cannot write in {}", dir.display()))?;
                std::io::Write::write_all(&mut tmp, text.as_bytes())
                    .and_then(|()| tmp.as_file().sync_all())
                    .with_context(|| format!("cannot write {}", path.display()))?;
                match tmp.persist_noclobber(&path) {
                    Ok(_) => {}
                    Err(e) if e.error.kind() == std::io::ErrorKind::AlreadyExists => {}
                    Err(e) => return Err(anyhow!("cannot write {}: {}", path.display(), e.error)),
                }
            }
            same(
                files::read_text(&path, &files::CONFIG)
                    .with_context(|| format!("cannot read {}", path.display()))?,
            )?;
        }
        Err(e) => return Err(anyhow!("cannot read {}: {e}", path.display())),
    }
    let cells = dir.join("cells");
    std::fs::create_dir_all(&cells).with_context(|| format!("cannot create {}", cells.display()))
}

/// The file that defines a sweep directory.
const SWEEP_FILE: &str = "sweep.toml";

/// The name prefix of a `sweep.toml` being published.
const PUBLISHING: &str = ".sweep.toml.";

fn cell_dir(dir: &Path, cell: &Cell) -> PathBuf {
    dir.join("cells").join(&cell.dir)
}

/// Whether a cell's results directory holds a finished report.
fn is_complete(dir: &Path) -> bool {
    dir.join("summary.json").is_file() && dir.join("REPORT.md").is_file()
}

/// Where a cell's auxiliary sets came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AuxiliarySource {
    /// Solved in this cell.
    Solved,
    /// Copied from another cell with the same auxiliary key.
    Reused,
    /// Already in the cell's directory (a resumed cell).
    OnDisk,
}

/// One cell as this invocation ran it.
#[derive(Debug, Clone, Serialize)]
pub struct Ran {
    /// The cell's directory name.
    pub cell: String,
    /// Wall time of the cell in this invocation.
    pub wall_seconds: f64,
    /// Where its auxiliary sets came from.
    pub auxiliary: AuxiliarySource,
}

/// Runs `mine` in order, each with the auxiliary sets of an earlier cell
/// with the same auxiliary key when there is one on disk.
fn run_cells(
    dir: &Path,
    source: &ConfigSource,
    cells: &[Cell],
    mine: &[&Cell],
    monitor: &dyn Monitor,
) -> Result<Vec<Ran>> {
    let mut ran = Vec::new();
    for (n, cell) in mine.iter().enumerate() {
        let out = cell_dir(dir, cell);
        if is_complete(&out) {
            continue;
        }
        monitor.status(&format!("cell {}/{}: {}", n + 1, mine.len(), cell.dir));
        let started = Instant::now();
        let exp = figure8::open_new(cell.config.clone(), source, &out, None)
            .with_context(|| format!("cell {}", cell.dir))?;
        let auxiliary = reuse_auxiliary(dir, cells, cell, &exp, monitor)?;
        if !figure8::run_to_end(&exp, None, monitor).with_context(|| format!("cell {}", cell.dir))? {
            // Cancelled: the cell stays resumable, and no later cell starts.
            break;
        }
        let record = Ran {
            cell: cell.dir.clone(),
            wall_seconds: started.elapsed().as_secs_f64(),
            auxiliary,
        };
        write_atomic(
            &dir.join("timings").join(format!("{}.json", cell.index)),
            json_text(&serde_json::to_value(&record).expect("serialisable"))?.as_bytes(),
        )?;
        ran.push(record);
    }
    Ok(ran)
}

/// Copies the auxiliary sets of another cell into `exp`'s directory, if
/// `exp` lacks them and another cell's directory holds them for the same
/// [`Config::auxiliary_key`] (computed from that directory's own stored
/// config and maps, which its manifest vouches for) with every set file
/// matching its manifest line. A donor that fails a check is passed over
/// with a note, and the sets are solved here.
fn reuse_auxiliary(
    dir: &Path,
    cells: &[Cell],
    cell: &Cell,
    exp: &Experiment,
    monitor: &dyn Monitor,
) -> Result<AuxiliarySource> {
    // T and R come from the auxiliary runs; the continuous experiment's O
    // from a long learned run that the auxiliary key also determines.
    let plan = exp.plan();
    let wanted: Vec<String> = plan
        .curves()
        .into_iter()
        .filter(|c| match c {
            CurveId::Regular(_) | CurveId::Rtp(_) => true,
            CurveId::Own => exp.config.domain_section().learns_own_set(),
            // Drawn, or copies of T's and R's, in the cell itself.
            CurveId::Full
            | CurveId::RandomSubset(_)
            | CurveId::RegularReadmitting(_)
            | CurveId::RtpReadmitting(_) => false,
        })
        .map(|c| c.name(&plan.aux_names))
        .collect();
    let have = |d: &Path| wanted.iter().all(|c| d.join(format!("sets/{c}.json")).is_file());
    if have(exp.store.dir()) {
        return Ok(AuxiliarySource::OnDisk);
    }
    let key = exp.config.auxiliary_key(&figure8::map_texts(exp)?);
    for donor in cells
        .iter()
        .filter(|c| c.index != cell.index)
        .map(|c| cell_dir(dir, c))
    {
        if !have(&donor) {
            continue;
        }
        match donor_sets(&donor, &key, &wanted) {
            Ok(Some(files)) => {
                for (relative, bytes) in &files {
                    exp.store.save_copy(relative, bytes)?;
                }
                return Ok(AuxiliarySource::Reused);
            }
            Ok(None) => {}
            Err(e) => monitor.note(&format!(
                "not reusing the auxiliary sets of {}: {}",
                donor.display(),
                crate::io::one_line(&e)
            )),
        }
    }
    Ok(AuxiliarySource::Solved)
}

/// A set file: its path in a results directory and its bytes.
type SetFile = (String, Vec<u8>);

/// The set files `wanted` of the cell directory `donor`, if its
/// stored configuration and maps give auxiliary key `key`; an error if a
/// file does not match its manifest line (edited, damaged or unlisted).
fn donor_sets(donor: &Path, key: &str, wanted: &[String]) -> Result<Option<Vec<SetFile>>> {
    let theirs = figure8::resume_experiment(donor)?;
    if theirs.config.auxiliary_key(&figure8::map_texts(&theirs)?) != key {
        return Ok(None);
    }
    let mut sets = Vec::new();
    for curve in wanted {
        let relative = format!("sets/{curve}.json");
        // The donor's sets as its manifest vouches for them.
        let bytes = theirs.store.read_listed(&relative, &files::ACTION_SET)?;
        sets.push((relative, bytes));
    }
    Ok(Some(sets))
}

/// Reads every cell's summary.json and writes SUMMARY.md, summary.json and
/// the heat maps; returns the JSON.
fn write_summary(dir: &Path, stored: &Stored, cells: &[Cell]) -> Result<serde_json::Value> {
    let mut rows = Vec::new();
    let mut claim_names: Vec<String> = Vec::new();
    for cell in cells {
        let path = cell_dir(dir, cell).join("summary.json");
        let text = read_input_text(&path, &files::RECORD)?;
        let doc: ExperimentSummary =
            serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let mut claims = Vec::new();
        for panel in &doc.panels {
            for claim in &panel.claims {
                claims.push((
                    format!("{}: {}", panel.map, claim.relation),
                    claim.verdict,
                    claim.holds_from,
                ));
            }
        }
        if claim_names.is_empty() {
            claim_names = claims.iter().map(|c| c.0.clone()).collect();
        }
        let timing = files::read_text(
            &dir.join("timings").join(format!("{}.json", cell.index)),
            &files::RECORD,
        )
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        rows.push((cell, claims, timing));
    }
    let total = claim_names.len();
    let reproduced = |claims: &[(String, Verdict, Option<usize>)]| {
        claims.iter().filter(|c| c.1 == Verdict::Reproduced).count()
    };

    // SUMMARY.md
    let mut md = String::from("# Figure 8 sweep\n\n");
    md.push_str(&format!(
        "Computed by `atx sweep` from the {} cells in `cells/` (each a complete `atx figure8` results \
         directory with its REPORT.md). Every cell: the base configuration",
        cells.len()
    ));
    if !stored.set.is_empty() {
        md.push_str(&format!(
            " with {}",
            stored
                .set
                .iter()
                .map(|(k, v)| format!("`{k} = {v}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    md.push_str(&format!(
        "{}; the grid varies {}. A claim counts as reproduced when it holds at every checkpoint from the \
         paper's episode to the end (figure8's verdict); the cells give the episode from which each holds \
         here: `E` where the claim is reproduced, `(E)` where it holds only from a later episode E, `never` \
         where it does not hold at the end, `—` where the run is too short to test it.\n\n",
        if stored.quick {
            ", with figure8's --quick settings (a smoke test: the verdicts say nothing about the paper)"
        } else {
            ""
        },
        stored
            .axis
            .iter()
            .map(|a| format!("`{}` over {}", a.key, a.values.join(", ")))
            .collect::<Vec<_>>()
            .join(" and ")
    ));
    md.push_str("![claims reproduced per cell](heatmap.png)\n\n");
    let mut header: Vec<String> = stored.axis.iter().map(|a| format!("`{}`", a.key)).collect();
    header.push("reproduced".into());
    header.extend(claim_names.iter().cloned());
    header.push("auxiliary".into());
    md.push_str(&format!("| {} |\n", header.join(" | ")));
    md.push_str(&format!("|{}\n", "---|".repeat(header.len())));
    let mut cells_json = Vec::new();
    for (cell, claims, timing) in &rows {
        let mut line: Vec<String> = cell.values.clone();
        line.push(format!("{}/{total}", reproduced(claims)));
        for (_, verdict, from) in claims {
            line.push(onset(*verdict, *from));
        }
        let aux = timing
            .as_ref()
            .and_then(|t| t["auxiliary"].as_str())
            .unwrap_or("?")
            .to_string();
        line.push(aux.clone());
        md.push_str(&format!("| {} |\n", line.join(" | ")));
        cells_json.push(serde_json::json!({
            "dir": format!("cells/{}", cell.dir),
            "values": stored.axis.iter().map(|a| a.key.clone())
                .zip(cell.values.iter().map(|v| serde_json::Value::from(v.as_str())))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "reproduced": reproduced(claims),
            "claims": claims.iter().map(|(name, verdict, from)| serde_json::json!({
                "claim": name, "verdict": verdict, "holds_from": from,
            })).collect::<Vec<_>>(),
            "timing": timing,
        }));
    }
    // What reusing auxiliary solutions saved: cells that solved theirs
    // against cells that reused another's, as measured.
    let times = |source: &str| -> Vec<f64> {
        rows.iter()
            .filter_map(|(_, _, t)| t.as_ref())
            .filter(|t| t["auxiliary"].as_str() == Some(source))
            .filter_map(|t| t["wall_seconds"].as_f64())
            .collect()
    };
    let (solved, reused) = (times("solved"), times("reused"));
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
    let learned = cells[0].config.auxiliary_solver.solver == action_transfer::transfer::Solver::QLearning;
    let aux_episodes = if learned {
        cells[0].config.auxiliary_solver.learner.episodes * cells[0].config.auxiliary.len()
    } else {
        0
    };
    md.push_str(&format!(
        "\n**Auxiliary reuse.** {} cell(s) solved their auxiliary tasks, {} reused another cell's with the \
         same auxiliary key (seed, maps, auxiliary solver, RTP{}).",
        solved.len(),
        reused.len(),
        cells[0].config.domain().key_inputs()
    ));
    if !solved.is_empty() && !reused.is_empty() {
        md.push_str(&format!(
            " Measured wall time per cell: {:.1} s when solving, {:.1} s when reusing; the reuse saved about \
             {:.0} s and {} auxiliary episodes in all.",
            mean(&solved),
            mean(&reused),
            (mean(&solved) - mean(&reused)) * reused.len() as f64,
            reused.len() * aux_episodes
        ));
    }
    md.push('\n');
    write_atomic(&dir.join("SUMMARY.md"), md.as_bytes())?;

    // Heat map: the last axis across, the others down.
    let (last, rest) = stored.axis.split_last().expect("a grid");
    let n_cols = last.values.len();
    let n_rows = cells.len() / n_cols;
    let row_label = |i: usize| -> String {
        let cell = &rows[i * n_cols].0;
        if rest.is_empty() {
            "all".to_string()
        } else {
            cell.values[..rest.len()].join(", ")
        }
    };
    let counts: Vec<Vec<usize>> = (0..n_rows)
        .map(|i| (0..n_cols).map(|j| reproduced(&rows[i * n_cols + j].1)).collect())
        .collect();
    let notes: Vec<Vec<String>> = (0..n_rows)
        .map(|i| {
            (0..n_cols)
                .map(|j| {
                    let claims = &rows[i * n_cols + j].1;
                    let latest = claims
                        .iter()
                        .filter(|c| c.1 == Verdict::Reproduced)
                        .filter_map(|c| c.2)
                        .max();
                    latest.map_or_else(String::new, |e| format!("latest onset {e}"))
                })
                .collect()
        })
        .collect();
    let row_names: Vec<String> = (0..n_rows).map(row_label).collect();
    let row_axis = if rest.is_empty() {
        String::new()
    } else {
        rest.iter().map(|a| a.key.as_str()).collect::<Vec<_>>().join(", ")
    };
    let title = format!("Figure 8 claims reproduced per cell (of {total})");
    let map = CountMap {
        title: &title,
        row_axis: &row_axis,
        col_axis: &last.key,
        rows: &row_names,
        cols: &last.values,
        counts: &counts,
        notes: &notes,
        total,
    };
    write_count_map(&map, &dir.join("heatmap.png"), ImageFormat::Png)?;
    write_count_map(&map, &dir.join("heatmap.svg"), ImageFormat::Svg)?;
    let doc = serde_json::json!({
        "axes": stored.axis,
        "set": stored.set,
        "quick": stored.quick,
        "claims": total,
        "claim_names": claim_names,
        "cells": cells_json,
    });
    write_atomic(&dir.join("summary.json"), json_text(&doc)?.as_bytes())?;
    Ok(doc)
}

/// A claim's cell in the table: the episode it holds from, or why not.
fn onset(verdict: Verdict, from: Option<usize>) -> String {
    match (verdict, from) {
        (Verdict::Reproduced, Some(e)) => format!("{e}"),
        (Verdict::NotTestable, _) => "—".into(),
        (_, Some(e)) => format!("({e})"),
        (_, None) => "never".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_split_outside_brackets_and_quotes() {
        assert_eq!(split_values("0.03,0.05"), ["0.03", "0.05"]);
        assert_eq!(
            split_values("[0.5,0.005], [0.5, 0.01]"),
            ["[0.5,0.005]", "[0.5, 0.01]"]
        );
        assert_eq!(
            split_values("\"exact\",\"q-learning\""),
            ["\"exact\"", "\"q-learning\""]
        );
        assert_eq!(split_values("\"a,b\",c"), ["\"a,b\"", "c"]);
        assert!(split_values("").is_empty());
        assert_eq!(split_values("1,"), ["1", ""]);
    }

    #[test]
    fn bad_grids_are_refused() {
        let axis = |k: &str, v: &[&str]| Axis {
            key: k.into(),
            values: v.iter().map(|s| s.to_string()).collect(),
        };
        assert!(check_axes(&[], &[]).is_err());
        assert!(check_axes(&[axis("rtp.phi", &[])], &[]).is_err());
        assert!(check_axes(&[axis("rtp.phi", &["0.1", "0.1"])], &[]).is_err());
        assert!(check_axes(&[axis("rtp.phi", &["0.1"]), axis("rtp.phi", &["0.2"])], &[]).is_err());
        assert!(check_axes(&[axis("primary", &["\"a\""])], &[]).is_err());
        assert!(check_axes(&[axis("runs", &["1"])], &[("runs".into(), "2".into())]).is_err());
        assert!(check_axes(&[axis("rtp.phi", &["0.1", "0.2"])], &[]).is_ok());
    }
}
