//! The experiment's domains as plug-ins: the paper's grid world,
//! continuous states, continuous actions, mountain car and Python
//! (Gymnasium) environments. Everything that differs between them beyond
//! the configuration's own rules (which are the library's, in
//! [`action_transfer::experiment::config`]) is here, behind two traits —
//! [`Domain`] (what the configuration's domain section means: its tasks,
//! how the report and the sweep describe it) and [`DomainTasks`] (the
//! loaded tasks with their protocol) — and the rest of the experiment never
//! asks which domain it runs. A configuration's plug-in is
//! [`DomainOf::domain`], the one place that maps a section to its plug-in.

use std::fmt::Write as _;

use action_transfer::action_set::ActionSet;
use action_transfer::continuous_actions::{
    Allowed, ContinuousActionProtocol, ContinuousActionTask, ContinuousActionWorld, ContinuousOptimum,
    Pieces, distance_to_grid,
};
use action_transfer::continuous_states::{ContinuousGridWorld, ContinuousTask, Discretization, RegionRtp};
use action_transfer::error::ConfigError;
use action_transfer::experiment::memory::{self, Footprint};
use action_transfer::experiment::{self, DirStore, PaperProtocol, Plan, Protocol, Shard, StoreError, Watch};
use action_transfer::gridworld::Map;
use action_transfer::learn::Task as _;
use action_transfer::learn::{ActionCoding, Evaluation, MonteCarlo, QLearning};
use action_transfer::mdp::{ActionSpace, FiniteMdp};
use action_transfer::mountain_car::{MountainCar, MountainCarOptions, MountainCarTask};
use action_transfer::solve::{OptimalSolution, Restriction, SolveOptions};
use action_transfer::transfer::AuxiliaryRtp;
use anyhow::{Result, anyhow, bail};

use action_transfer::experiment::config::{
    Config, ContinuousActionsConfig, ContinuousStatesConfig, DomainSection, GymnasiumConfig,
    MountainCarConfig, stem,
};

use super::Experiment;
use super::shipped::{
    CONTINUOUS_ACTIONS_CONFIG, CONTINUOUS_CONFIG, DEFAULT_CONFIG, GYMNASIUM_CONFIG, MOUNTAIN_CAR_CONFIG,
    QUICK_CONTINUOUS, QUICK_GYMNASIUM, QUICK_MOUNTAIN_CAR,
};
use crate::io::{TaskOptions, parse_problem};

/// What a configuration's domain section means.
pub trait Domain: Sync {
    /// The front doors' flag that asks for this domain (`--continuous`),
    /// or `None` for the default.
    fn flag(&self) -> Option<&'static str>;

    /// The section of the configuration that selects it (`continuous`), or
    /// `None` for the default.
    fn section(&self) -> Option<&'static str>;

    /// The shipped configuration (path in the repository) and its built-in
    /// copy.
    fn shipped_config(&self) -> (&'static str, &'static str);

    /// What `--quick` sets beyond the common quick overrides.
    fn quick_overrides(&self) -> &'static [(&'static str, &'static str)] {
        &[]
    }

    /// The default results directory.
    fn default_output(&self) -> &'static str;

    /// REPORT.md's title.
    fn title(&self) -> &'static str;

    /// What REPORT.md calls the actions' parameter (`p`).
    fn parameter(&self) -> &'static str {
        "p"
    }

    /// What REPORT.md calls a whole state tile and the unit of a tile's
    /// width: `("whole cells", "cells")`.
    fn state_units(&self) -> (&'static str, &'static str) {
        ("whole cells", "cells")
    }

    /// What REPORT.md calls a task (`map`).
    fn task_noun(&self) -> &'static str {
        "map"
    }

    /// The front door REPORT.md says computed it.
    fn front_door(&self) -> &'static str {
        "`atx figure8`"
    }

    /// What a quick run's REPORT.md says at its top.
    fn quick_report_note(&self) -> &'static str {
        super::QUICK_REPORT_NOTE
    }

    /// Whether the paper's claims about its maps are judged (the grid-world
    /// domains, on auxiliary maps named as the paper's).
    fn judges_paper_claims(&self) -> bool {
        true
    }

    /// How greedy policies are evaluated, in REPORT.md's words.
    fn evaluated(&self) -> &'static str {
        "exactly"
    }

    /// The plot's label of the optimum line.
    fn optimum_label(&self) -> &'static str;

    /// The plot's label of the curves' values.
    fn value_label(&self) -> &'static str {
        "average state value"
    }

    /// What the sweep's summary lists as the auxiliary key's inputs beyond
    /// the common ones (`", continuous settings"`).
    fn key_inputs(&self) -> &'static str {
        ""
    }

    /// The tasks' texts (primary first) when the configuration itself
    /// defines them, with no map files to read (mountain car's cars): they
    /// are stored as `maps/NAME.txt` and [`load`](Self::load) reads them
    /// back.
    fn task_texts(&self, config: &Config) -> Option<Vec<String>> {
        let _ = config;
        None
    }

    /// Whether the front door builds the tasks itself (Python
    /// environments, through [`super::open_given`]): there are no maps to
    /// read, and [`load`](Self::load) only says how to run it.
    fn given_tasks(&self) -> bool {
        false
    }

    /// Loads the tasks from the maps' `texts` (primary first; `labels`
    /// name them in errors).
    fn load(&self, config: &Config, labels: &[String], texts: &[String]) -> Result<Loaded>;
}

/// What [`Domain::load`] gives.
pub struct Loaded {
    /// The tasks with their protocol.
    pub tasks: Box<dyn DomainTasks>,
    /// The shared action space.
    pub space: ActionSpace,
    /// The line at the top of the plot, if an optimum is known.
    pub optimum: Option<f64>,
}

/// A domain's loaded tasks with their protocol.
pub trait DomainTasks: Send + Sync {
    /// Runs what `shard` owns that `store` lacks ([`experiment::execute`]).
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError>;

    /// Start points of a Monte Carlo evaluation (0 if evaluated exactly).
    fn evaluation_points(&self) -> usize {
        0
    }

    /// REPORT.md's paragraphs on the domain and how curves are valued.
    fn description(&self, exp: &Experiment) -> String;

    /// REPORT.md's closing checks on the domain's maps (may be empty).
    fn checks(&self, exp: &Experiment) -> String {
        let _ = exp;
        String::new()
    }

    /// The sets an auxiliary key must determine, as stored: T and R of
    /// auxiliary task `aux`, and O where it is learned.
    fn auxiliary_sets(&self, aux: usize) -> Result<Vec<ActionSet>>;

    /// The memory of the experiment's largest job under `config` (the
    /// configuration the tasks were loaded with), checked against its
    /// `memory_limit` before anything runs ([`memory::paper_protocol`]).
    fn footprint(&self, config: &Config) -> Result<Footprint, ConfigError>;
}

/// The plug-in of a configuration's domain.
pub trait DomainOf {
    /// The plug-in of the domain its section selects
    /// ([`Config::domain_section`]).
    fn domain(&self) -> &'static dyn Domain;
}

impl DomainOf for Config {
    fn domain(&self) -> &'static dyn Domain {
        match self.domain_section() {
            DomainSection::Grid => &Grid,
            DomainSection::ContinuousStates(_) => &ContinuousStates,
            DomainSection::ContinuousActions(_) => &ContinuousActions,
            DomainSection::Gymnasium(_) => &Gymnasium,
            DomainSection::MountainCar(_) => &MountainCars,
        }
    }
}

/// The domain the front doors' flags ask for.
pub fn by_flags(
    continuous_states: bool,
    continuous_actions: bool,
    mountain_car: bool,
) -> &'static dyn Domain {
    if mountain_car {
        &MountainCars
    } else if continuous_actions {
        &ContinuousActions
    } else if continuous_states {
        &ContinuousStates
    } else {
        &Grid
    }
}

/// The paper's grid world.
pub struct Grid;

/// The continuous-state grid world.
pub struct ContinuousStates;

/// The continuous-action grid world.
pub struct ContinuousActions;

/// Mountain car: cars that differ in their engine's power.
pub struct MountainCars;

/// Python (Gymnasium) environments: the tasks come from the Python front
/// door ([`super::open_given`]), so this domain cannot load them itself.
pub struct Gymnasium;

/// The grid-world MDPs of `texts`, checked to share one action space.
fn grid_mdps(labels: &[String], texts: &[String]) -> Result<(FiniteMdp, Vec<FiniteMdp>)> {
    let options = TaskOptions {
        allow_unreachable: false,
        gamma: 0.95,
    };
    let primary = parse_problem(&labels[0], &texts[0], &options)?.mdp;
    let mut auxiliary = Vec::new();
    for (label, text) in labels[1..].iter().zip(&texts[1..]) {
        let mdp = parse_problem(label, text, &options)?.mdp;
        if mdp.actions() != primary.actions() {
            bail!("{label} does not share the primary task's action set");
        }
        auxiliary.push(mdp);
    }
    Ok((primary, auxiliary))
}

/// The paper's protocol on `(primary, auxiliary)` with `learners` (primary,
/// auxiliary, for O) and `rtp`, named and seeded by `config`.
fn paper_protocol<T>(
    config: &Config,
    (primary, auxiliary): (T, Vec<T>),
    [learner, auxiliary_learner, own_learner]: [QLearning; 3],
    rtp: AuxiliaryRtp,
) -> PaperProtocol<T> {
    let aux_names = aux_names(config);
    PaperProtocol {
        primary,
        primary_name: stem(&config.primary),
        auxiliary,
        sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
        aux_names,
        learner,
        auxiliary_learner,
        own_learner,
        solver: config.auxiliary_solver.solver,
        rtp,
        seed: config.seed,
        checkpoint_every: config.checkpoint_every,
        readmit: config.readmit.unwrap_or_default(),
    }
}

/// The auxiliary maps' names (curve names and streams use them).
fn aux_names(config: &Config) -> Vec<String> {
    config.auxiliary.iter().map(|p| stem(p)).collect()
}

/// RTP inside the auxiliary runs, targets not clipped (the paper's).
fn paper_rtp(config: &Config) -> AuxiliaryRtp {
    AuxiliaryRtp {
        rtp: config.rtp(),
        clip_targets: false,
    }
}

/// Runs `protocol` with the library's runner.
fn execute_protocol<P: Protocol>(
    protocol: &P,
    plan: &Plan,
    store: &DirStore<'_>,
    shard: Option<Shard>,
    watch: &dyn Watch,
) -> Result<bool, StoreError> {
    experiment::execute(plan, protocol, store, shard, watch)
}

/// T and R of `aux` (and O, if `with_own`) as stored: what a domain's
/// [`DomainTasks::auxiliary_sets`] gives.
pub fn stored_auxiliary_sets<P: Protocol>(
    protocol: &P,
    aux: usize,
    with_own: bool,
) -> Result<Vec<ActionSet>> {
    let (t, r) = protocol.transfer(aux, &mut |_| {})?;
    let mut sets = vec![t, r];
    if with_own {
        sets.push(protocol.own_set()?);
    }
    Ok(sets.iter().map(|s| protocol.to_stored(s)).collect())
}

/// The optimal policy's average state value and how curves are valued, for
/// the domains evaluated exactly.
fn exact_values_paragraph(exp: &Experiment) -> String {
    let c = &exp.config;
    format!(
        "The optimal policy's average state value (the top of the plot) is **{:.4}**. Curve values are the \
         best average state value of any greedy policy {}, mean ± standard error over runs. \
         Orderings use Welch's two-sided t-test at level {} at every checkpoint.\n\n",
        exp.optimum.expect("an exactly evaluated domain has an optimum"),
        super::report::counted_policies(c),
        c.significance
    )
}

impl Domain for Grid {
    fn flag(&self) -> Option<&'static str> {
        None
    }

    fn section(&self) -> Option<&'static str> {
        None
    }

    fn shipped_config(&self) -> (&'static str, &'static str) {
        ("experiments/figure8.toml", DEFAULT_CONFIG)
    }

    fn default_output(&self) -> &'static str {
        "results/figure8"
    }

    fn title(&self) -> &'static str {
        "# Figure 8 reproduction\n"
    }

    fn optimum_label(&self) -> &'static str {
        "optimal"
    }

    fn load(&self, config: &Config, labels: &[String], texts: &[String]) -> Result<Loaded> {
        let (primary, auxiliary) = grid_mdps(labels, texts)?;
        let optimum = OptimalSolution::solve(&primary, Restriction::default(), SolveOptions::default())
            .solution
            .average_value();
        let space = primary.actions().clone();
        let learners = [
            config.primary_learner(),
            config.auxiliary_learner(),
            config.auxiliary_learner(),
        ];
        let protocol = paper_protocol(config, (primary, auxiliary), learners, paper_rtp(config));
        Ok(Loaded {
            tasks: Box::new(GridTasks(protocol)),
            space,
            optimum: Some(optimum),
        })
    }
}

/// The grid world's tasks.
struct GridTasks(PaperProtocol<FiniteMdp>);

impl DomainTasks for GridTasks {
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError> {
        execute_protocol(&self.0, plan, store, shard, watch)
    }

    fn description(&self, exp: &Experiment) -> String {
        exact_values_paragraph(exp)
    }

    /// The paper's claim that the fastest 62% of actions (p > 0.65) are
    /// never optimal, checked on every map of the experiment.
    fn checks(&self, exp: &Experiment) -> String {
        let mut out = String::from(
            "\n## The paper's claim about fast actions\n\nThe paper says optimal policies use only p <= 0.65. \
             Exact solutions of this experiment's maps:\n\n| map | largest optimal p | decision states using p > 0.65 |\n|---|---|---|\n",
        );
        let maps: Vec<(&str, &FiniteMdp)> = std::iter::once((exp.primary_name.as_str(), &self.0.primary))
            .chain(exp.aux_names.iter().map(String::as_str).zip(&self.0.auxiliary))
            .collect();
        for (name, mdp) in maps {
            let optimal = OptimalSolution::solve(mdp, Restriction::default(), SolveOptions::default());
            let ps: Vec<f64> = mdp
                .decision_states()
                .into_iter()
                .filter_map(|s| mdp.actions().get(optimal.policy[s]).param)
                .collect();
            let largest = ps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let fast = ps.iter().filter(|&&p| p > 0.65 + 1e-9).count();
            let _ = writeln!(out, "| {name} | {largest:.2} | {fast} of {} |", ps.len());
        }
        out
    }

    fn auxiliary_sets(&self, aux: usize) -> Result<Vec<ActionSet>> {
        stored_auxiliary_sets(&self.0, aux, false)
    }

    fn footprint(&self, config: &Config) -> Result<Footprint, ConfigError> {
        memory::paper_protocol(&self.0, config.readmit.is_some())
    }
}

impl Domain for ContinuousStates {
    fn flag(&self) -> Option<&'static str> {
        Some("--continuous")
    }

    fn section(&self) -> Option<&'static str> {
        Some("continuous")
    }

    fn shipped_config(&self) -> (&'static str, &'static str) {
        ("experiments/figure8-continuous.toml", CONTINUOUS_CONFIG)
    }

    fn quick_overrides(&self) -> &'static [(&'static str, &'static str)] {
        QUICK_CONTINUOUS
    }

    fn default_output(&self) -> &'static str {
        "results/figure8-continuous"
    }

    fn title(&self) -> &'static str {
        "# Figure 8 on continuous states\n"
    }

    fn evaluated(&self) -> &'static str {
        "by Monte Carlo"
    }

    fn optimum_label(&self) -> &'static str {
        "discrete optimum"
    }

    fn key_inputs(&self) -> &'static str {
        ", continuous settings"
    }

    fn load(&self, config: &Config, labels: &[String], texts: &[String]) -> Result<Loaded> {
        let c = continuous_states(config);
        let (primary_mdp, _) = grid_mdps(labels, texts)?;
        let optimal = OptimalSolution::solve(&primary_mdp, Restriction::default(), SolveOptions::default());
        let world = |label: &String, text: &String| -> Result<ContinuousGridWorld> {
            let map = Map::parse(text, false).map_err(|e| anyhow!("{label}:{e}"))?;
            ContinuousGridWorld::new(&map, config.continuous_world(c)).map_err(|e| anyhow!("{label}: {e}"))
        };
        let primary_world = world(&labels[0], &texts[0])?;
        let discretization = Discretization {
            per_cell: c.points_per_cell,
        };
        let regions = RegionRtp {
            rtp: config.rtp(),
            regions_per_cell: c.regions_per_cell,
            ..RegionRtp::paper()
        };
        regions.check()?;
        let auxiliary = labels[1..]
            .iter()
            .zip(&texts[1..])
            .map(|(l, t)| {
                Ok(ContinuousTask {
                    world: world(l, t)?,
                    discretization,
                    evaluation: Evaluation {
                        starts: Vec::new(),
                        monte_carlo: MonteCarlo::default(),
                    },
                    regions,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let evaluation = Evaluation::lattice(
            &primary_world,
            &discretization,
            MonteCarlo {
                rollouts: c.rollouts,
                horizon: c.horizon,
                seed: config.seed,
            },
        )?;
        // The continuous task's episodes end on capture, so its values
        // are over the empty cells: compare with the discrete optimum
        // over the same cells.
        let empty = primary_mdp.decision_states();
        let optimum = empty.iter().map(|&s| optimal.values()[s]).sum::<f64>() / empty.len() as f64;
        let primary = ContinuousTask {
            world: primary_world,
            discretization,
            evaluation,
            regions,
        };
        let learners = [
            config.primary_learner(),
            config.auxiliary_learner(),
            config.own_learner(c.own_episodes),
        ];
        let rtp = primary.regions.auxiliary();
        let protocol = paper_protocol(config, (primary, auxiliary), learners, rtp);
        Ok(Loaded {
            tasks: Box::new(ContinuousStateTasks(protocol)),
            space: primary_mdp.actions().clone(),
            optimum: Some(optimum),
        })
    }
}

/// The `[continuous]` section of a continuous-state configuration.
fn continuous_states(config: &Config) -> &ContinuousStatesConfig {
    config
        .continuous_states
        .as_ref()
        .expect("the continuous-state domain has its section")
}

/// The continuous-state grid world's tasks.
struct ContinuousStateTasks(PaperProtocol<ContinuousTask>);

impl DomainTasks for ContinuousStateTasks {
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError> {
        execute_protocol(&self.0, plan, store, shard, watch)
    }

    fn evaluation_points(&self) -> usize {
        self.0.primary.evaluation.starts.len()
    }

    fn description(&self, exp: &Experiment) -> String {
        let c = &exp.config;
        let k = continuous_states(c);
        format!(
            "**Continuous states.** The agent is a point (x, y); a move is one cell length with uniform noise \
             ±{} cells; the primary learner tile-codes (x, y) with {} tilings of width {} cells, crossed with \
             the tile coding over p; the auxiliary solver and the long run that estimates O ({} episodes) use \
             {}. RTP's F is a set of fixed-value regions ({} per cell \
             side) covering a fraction phi of the free area. Greedy policies are evaluated by Monte Carlo: {} \
             rollouts of {} steps from each of the {} lattice points ({} per cell side), with common random \
             numbers across action sets. The dashed line is the discrete task's optimal average value over \
             the empty cells, **{:.4}** (a reference: with noise the continuous optimum differs). Curve values \
             are the best Monte Carlo estimate of any greedy policy {}, mean ± standard error over \
             runs. Orderings use Welch's two-sided t-test at level {} at every checkpoint.\n\n",
            k.noise,
            c.learner.state_tiling.tilings,
            c.learner.state_tiling.tile_width,
            k.own_episodes,
            super::report::auxiliary_tiling(&c.auxiliary_solver.learner, exp.domain()),
            k.regions_per_cell,
            k.rollouts,
            k.horizon,
            self.evaluation_points(),
            k.points_per_cell,
            exp.optimum
                .expect("the continuous-state domain has a reference optimum"),
            super::report::counted_policies(c),
            c.significance
        )
    }

    fn auxiliary_sets(&self, aux: usize) -> Result<Vec<ActionSet>> {
        stored_auxiliary_sets(&self.0, aux, true)
    }

    fn footprint(&self, config: &Config) -> Result<Footprint, ConfigError> {
        memory::paper_protocol(&self.0, config.readmit.is_some())
    }
}

impl Domain for ContinuousActions {
    fn flag(&self) -> Option<&'static str> {
        Some("--continuous-actions")
    }

    fn section(&self) -> Option<&'static str> {
        Some("continuous_actions")
    }

    fn shipped_config(&self) -> (&'static str, &'static str) {
        (
            "experiments/figure8-continuous-actions.toml",
            CONTINUOUS_ACTIONS_CONFIG,
        )
    }

    fn default_output(&self) -> &'static str {
        "results/figure8-continuous-actions"
    }

    fn title(&self) -> &'static str {
        "# Figure 8 with continuous actions\n"
    }

    fn optimum_label(&self) -> &'static str {
        "optimal (continuous p)"
    }

    fn key_inputs(&self) -> &'static str {
        ", continuous-action settings, the primary learner's coding over p"
    }

    fn load(&self, config: &Config, labels: &[String], texts: &[String]) -> Result<Loaded> {
        // The maps must make grid-world MDPs sharing one action set, as in
        // the discrete experiment.
        grid_mdps(labels, texts)?;
        let world = ContinuousActionWorld::default();
        let compile = |label: &String, text: &String| -> Result<ContinuousActionTask> {
            let map = Map::parse(text, false).map_err(|e| anyhow!("{label}:{e}"))?;
            world.compile(&map).map_err(|e| anyhow!("{label}: {e}"))
        };
        let primary = compile(&labels[0], &texts[0])?;
        let auxiliary = labels[1..]
            .iter()
            .zip(&texts[1..])
            .map(|(l, t)| compile(l, t))
            .collect::<Result<Vec<_>>>()?;
        let pieces = Pieces::new((world.p_min, world.p_max), &config.learner.coding)
            .map_err(|e| anyhow!("learner: {e}"))?;
        let optimum = ContinuousOptimum::solve(&primary, None, SolveOptions::default())
            .solution
            .average_value();
        let aux_names = aux_names(config);
        let protocol = ContinuousActionProtocol {
            primary,
            auxiliary,
            sources: aux_names.iter().map(|n| format!("{n}.txt")).collect(),
            aux_names,
            learner: config.primary_learner(),
            solver: config.auxiliary_solver.solver,
            auxiliary_learner: config.auxiliary_learner(),
            rtp: paper_rtp(config),
            width: continuous_actions(config).width,
            seed: config.seed,
            checkpoint_every: config.checkpoint_every,
            readmit: config.readmit.unwrap_or_default(),
        };
        Ok(Loaded {
            tasks: Box::new(ContinuousActionTasks(Box::new(protocol))),
            space: pieces.space().clone(),
            optimum: Some(optimum),
        })
    }
}

/// The `[continuous_actions]` section of a continuous-action configuration.
fn continuous_actions(config: &Config) -> &ContinuousActionsConfig {
    config
        .continuous_actions
        .as_ref()
        .expect("the continuous-action domain has its section")
}

/// The continuous-action grid world's tasks.
struct ContinuousActionTasks(Box<ContinuousActionProtocol>);

impl DomainTasks for ContinuousActionTasks {
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError> {
        execute_protocol(self.0.as_ref(), plan, store, shard, watch)
    }

    fn description(&self, exp: &Experiment) -> String {
        let c = &exp.config;
        let a = continuous_actions(c);
        let piece = match c.learner.coding {
            ActionCoding::TileCoded { tilings, tile_width } => tile_width / tilings as f64,
            ActionCoding::Tabular | ActionCoding::Polynomial { .. } => 0.0,
        };
        let mut out = format!(
            "**Continuous actions.** p is any real number in [0.5, 0.9]. Each action set is, per direction, a \
             union of p-intervals with a relevance density: F is all of [0.5, 0.9]; O, T and R are built from \
             the p values the (perturbed) tasks' greedy policies use, each widened to [p - {}, p + {}] \
             (docs/method.md, section 8). Exact solutions maximise over p in closed form. The learner's tile \
             coding over p makes Q constant on pieces {} wide; set sizes below count the pieces a set meets \
             (F: all {}), and each set's intervals are in sets/*.json under \"continuous\". A step executes a \
             p drawn from the set's density within the chosen piece; the evaluated greedy policy takes the \
             density's mean in each piece.\n\n",
            a.width,
            a.width,
            piece,
            exp.space.len()
        );
        out.push_str(&exact_values_paragraph(exp));
        out
    }

    /// Each map's optimum with p real beside the optimum over the discrete
    /// grid's 41 values of p (the closed-form solver restricted to them,
    /// which is the discrete solver), and where the optimal p leaves the
    /// grid.
    fn checks(&self, exp: &Experiment) -> String {
        let protocol = &self.0;
        let mut out = String::from(
            "\n## Continuous versus discrete optimum\n\nExact solutions of this experiment's maps (average state \
             value over all states), with p real and with p on the grid 0.50, 0.51, ..., 0.90:\n\n\
             | map | discrete | continuous | gain | decision states whose optimal p is off the grid | largest distance to the grid |\n\
             |---|---|---|---|---|---|\n",
        );
        let options = SolveOptions::default();
        let maps = std::iter::once((exp.primary_name.as_str(), &protocol.primary))
            .chain(exp.aux_names.iter().map(String::as_str).zip(&protocol.auxiliary));
        for (name, task) in maps {
            let continuous = ContinuousOptimum::solve(task, None, options);
            let grid = ContinuousOptimum::solve(task, Some(&Allowed::discrete_grid()), options);
            let (c, d) = (continuous.solution.average_value(), grid.solution.average_value());
            let ps = continuous.optimal_p(task);
            let off = ps.iter().filter(|&&(_, p)| distance_to_grid(p) > 1e-6).count();
            let far = ps.iter().map(|&(_, p)| distance_to_grid(p)).fold(0.0, f64::max);
            let _ = writeln!(
                out,
                "| {name} | {d:.6} | {c:.6} | {:.1e} | {off} of {} | {far:.4} |",
                c - d,
                ps.len()
            );
        }
        out
    }

    fn auxiliary_sets(&self, aux: usize) -> Result<Vec<ActionSet>> {
        stored_auxiliary_sets(self.0.as_ref(), aux, false)
    }

    fn footprint(&self, config: &Config) -> Result<Footprint, ConfigError> {
        memory::continuous_action_protocol(&self.0, config.readmit.is_some())
    }
}

impl Domain for Gymnasium {
    fn flag(&self) -> Option<&'static str> {
        None
    }

    fn section(&self) -> Option<&'static str> {
        Some("gymnasium")
    }

    fn shipped_config(&self) -> (&'static str, &'static str) {
        ("experiments/figure8-gymnasium.toml", GYMNASIUM_CONFIG)
    }

    fn quick_overrides(&self) -> &'static [(&'static str, &'static str)] {
        QUICK_GYMNASIUM
    }

    fn default_output(&self) -> &'static str {
        "results/figure8-gymnasium"
    }

    fn given_tasks(&self) -> bool {
        true
    }

    fn title(&self) -> &'static str {
        "# Figure 8 on Gymnasium environments\n"
    }

    fn task_noun(&self) -> &'static str {
        "environment"
    }

    fn parameter(&self) -> &'static str {
        "the action parameter"
    }

    fn value_label(&self) -> &'static str {
        "mean return of scoring episodes"
    }

    fn state_units(&self) -> (&'static str, &'static str) {
        ("tiles_per_dim tiles", "tiles")
    }

    fn front_door(&self) -> &'static str {
        "`action_transfer.figure8`"
    }

    fn judges_paper_claims(&self) -> bool {
        false
    }

    fn quick_report_note(&self) -> &'static str {
        "This is a `quick=True` run: a smoke test of the pipeline, not a measurement. With so few runs and \
         episodes the sets and curves are far from converged; `action_transfer.figure8` without quick runs the \
         experiment"
    }

    fn evaluated(&self) -> &'static str {
        "by its mean return over scoring episodes"
    }

    fn optimum_label(&self) -> &'static str {
        "optimal"
    }

    fn key_inputs(&self) -> &'static str {
        ", Gymnasium settings"
    }

    fn load(&self, _: &Config, _: &[String], _: &[String]) -> Result<Loaded> {
        bail!(
            "this experiment's tasks are Python environments: run or continue it from Python with \
             action_transfer.figure8(OUTPUT, primary=ENV, auxiliary={{NAME: ENV, ...}})"
        )
    }
}

/// The `[gymnasium]` section of a configuration on Python environments.
pub fn gymnasium(config: &Config) -> &GymnasiumConfig {
    config
        .gymnasium
        .as_ref()
        .expect("the Gymnasium domain has its section")
}

/// The paper's protocol on Python environments `primary` and `auxiliary`
/// (named by `config`, as stored): the primary and auxiliary learners of the
/// configuration, O from a run of the auxiliary learner on the primary
/// for `gymnasium.own_episodes`, RTP's targets not clipped.
pub fn gymnasium_protocol<T>(config: &Config, primary: T, auxiliary: Vec<T>) -> PaperProtocol<T> {
    let learners = [
        config.primary_learner(),
        config.auxiliary_learner(),
        config.own_learner(gymnasium(config).own_episodes),
    ];
    paper_protocol(config, (primary, auxiliary), learners, paper_rtp(config))
}

/// REPORT.md's paragraph on Python environments and how curves are valued.
pub fn gymnasium_description(exp: &Experiment) -> String {
    let c = &exp.config;
    let g = gymnasium(c);
    format!(
        "**Gymnasium environments.** The tasks are Python environments, stepped through `reset` and `step` \
         (their descriptions are at the end of this report); every task's discount is {}. O is regular \
         transfer from a run of the auxiliary learner on the primary itself ({} episodes). A greedy policy's \
         score is its mean undiscounted return over {} episodes of at most {} steps on a copy of the primary, \
         episode k reset with seed {} + k for every curve (common random numbers). No optimum is known, so \
         the plot has no optimum line. Curve values are the best score of any greedy policy {}, mean ± \
         standard error over runs. Orderings use Welch's two-sided t-test at level {} at every checkpoint.\n\n",
        g.gamma,
        g.own_episodes,
        g.eval_episodes,
        g.eval_horizon,
        g.eval_seed,
        super::report::counted_policies(c),
        c.significance
    )
}

/// REPORT.md's closing section on Python environments: each task's stored
/// description.
pub fn gymnasium_checks(exp: &Experiment) -> String {
    let mut out =
        String::from("\n## The environments\n\nAs described when the experiment started (`maps/`):\n");
    let names = std::iter::once(&exp.primary_name).chain(&exp.aux_names);
    match super::map_texts(exp) {
        Ok(texts) => {
            for (name, text) in names.zip(texts) {
                let _ = write!(out, "\n**{name}**\n\n```text\n{}\n```\n", text.trim_end());
            }
        }
        Err(e) => {
            let _ = writeln!(out, "\n(cannot read them: {e})");
        }
    }
    out
}

impl Domain for MountainCars {
    fn flag(&self) -> Option<&'static str> {
        Some("--mountain-car")
    }

    fn section(&self) -> Option<&'static str> {
        Some("mountain_car")
    }

    fn shipped_config(&self) -> (&'static str, &'static str) {
        ("experiments/figure8-mountain-car.toml", MOUNTAIN_CAR_CONFIG)
    }

    fn quick_overrides(&self) -> &'static [(&'static str, &'static str)] {
        QUICK_MOUNTAIN_CAR
    }

    fn default_output(&self) -> &'static str {
        "results/figure8-mountain-car"
    }

    fn title(&self) -> &'static str {
        "# Figure 8 on mountain car\n"
    }

    fn evaluated(&self) -> &'static str {
        "by Monte Carlo"
    }

    fn optimum_label(&self) -> &'static str {
        "optimal"
    }

    fn task_noun(&self) -> &'static str {
        "car"
    }

    fn parameter(&self) -> &'static str {
        "the throttle"
    }

    fn state_units(&self) -> (&'static str, &'static str) {
        ("8 x 8 tiles", "eighths of each range")
    }

    fn judges_paper_claims(&self) -> bool {
        false
    }

    fn key_inputs(&self) -> &'static str {
        ", mountain-car settings"
    }

    /// Each car's options as TOML.
    fn task_texts(&self, config: &Config) -> Option<Vec<String>> {
        let m = mountain_car(config);
        let names = std::iter::once(&config.primary).chain(&config.auxiliary);
        Some(
            names
                .map(|name| {
                    let power = m.power.get(&stem(name)).copied().unwrap_or(f64::NAN);
                    toml::to_string(&m.car(power)).expect("options serialise")
                })
                .collect(),
        )
    }

    fn load(&self, config: &Config, labels: &[String], texts: &[String]) -> Result<Loaded> {
        let m = mountain_car(config);
        let car = |label: &String, text: &String| -> Result<MountainCarTask> {
            let options: MountainCarOptions = toml::from_str(text).map_err(|e| anyhow!("{label}: {e}"))?;
            let car = MountainCar::new(options).map_err(|e| anyhow!("{label}: {}", e.keyed()))?;
            let mut task = MountainCarTask::new(car);
            task.evaluation.starts = (0..m.starts)
                .map(|i| [-0.6 + 0.2 * i as f64 / (m.starts.max(2) - 1) as f64, 0.0])
                .collect();
            task.evaluation.monte_carlo = MonteCarlo {
                rollouts: m.rollouts,
                horizon: m.horizon,
                seed: config.seed,
            };
            task.relevance_lattice = m.relevance_lattice;
            task.region_cells = m.region_cells;
            Ok(task)
        };
        let primary = car(&labels[0], &texts[0])?;
        let auxiliary = labels[1..]
            .iter()
            .zip(&texts[1..])
            .map(|(l, t)| car(l, t))
            .collect::<Result<Vec<_>>>()?;
        let space = primary.action_space().clone();
        let learners = [
            config.primary_learner(),
            config.auxiliary_learner(),
            config.own_learner(m.own_episodes),
        ];
        let protocol = paper_protocol(config, (primary, auxiliary), learners, paper_rtp(config));
        Ok(Loaded {
            tasks: Box::new(MountainCarTasks(protocol)),
            space,
            optimum: None,
        })
    }
}

/// The `[mountain_car]` section of a mountain-car configuration.
fn mountain_car(config: &Config) -> &MountainCarConfig {
    config
        .mountain_car
        .as_ref()
        .expect("the mountain-car domain has its section")
}

/// The mountain-car tasks.
struct MountainCarTasks(PaperProtocol<MountainCarTask>);

impl DomainTasks for MountainCarTasks {
    fn execute(
        &self,
        plan: &Plan,
        store: &DirStore<'_>,
        shard: Option<Shard>,
        watch: &dyn Watch,
    ) -> Result<bool, StoreError> {
        execute_protocol(&self.0, plan, store, shard, watch)
    }

    fn evaluation_points(&self) -> usize {
        self.0.primary.evaluation.starts.len()
    }

    fn description(&self, exp: &Experiment) -> String {
        let c = &exp.config;
        let m = mountain_car(c);
        let powers: Vec<String> = std::iter::once(&exp.primary_name)
            .chain(&exp.aux_names)
            .map(|n| format!("{n} {}", m.power[n]))
            .collect();
        format!(
            "**Mountain car.** Sutton and Barto's car (example 10.1) with the throttle in {} levels over [-1, 1], \
             reward -1 per step{}, discount {}; the cars differ in their engine's power ({}). The primary \
             learner tile-codes (x, v) with {} tilings of 8 x 8 tiles, crossed with the tile coding over the \
             throttle; the auxiliary solver and the long run that estimates O ({} episodes) use {}. RTP's F is \
             a set of cells of a {} x {} grid over (x, v) held at fixed values. Greedy policies are evaluated \
             by Monte Carlo: {} rollouts of at most {} steps from each of {} starts at rest, x from -0.6 to \
             -0.4, with common random numbers across action sets. No optimum is known, so the plot has no \
             optimum line. Curve values are the best Monte Carlo estimate of any greedy policy {}, mean ± \
             standard error over runs. Orderings use Welch's two-sided t-test at level {} at every \
             checkpoint.\n\n",
            m.levels,
            if m.throttle_cost > 0.0 {
                format!(" less {} a^2", m.throttle_cost)
            } else {
                String::new()
            },
            m.gamma,
            powers.join(", "),
            c.learner.state_tiling.tilings,
            m.own_episodes,
            super::report::auxiliary_tiling(&c.auxiliary_solver.learner, exp.domain()),
            m.region_cells,
            m.region_cells,
            m.rollouts,
            m.horizon,
            self.evaluation_points(),
            super::report::counted_policies(c),
            c.significance
        )
    }

    fn auxiliary_sets(&self, aux: usize) -> Result<Vec<ActionSet>> {
        stored_auxiliary_sets(&self.0, aux, true)
    }

    fn footprint(&self, config: &Config) -> Result<Footprint, ConfigError> {
        memory::paper_protocol(&self.0, config.readmit.is_some())
    }
}
