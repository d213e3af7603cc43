//! The runner of a Figure 8 experiment: every set and every run this
//! process owns that is not stored yet, scheduled so that no worker waits.
//!
//! The science is a [`Protocol`] (how O, the transferred sets and a primary
//! run are computed); where results live is a [`Store`] (a results
//! directory, in the CLI); what the runner reports as it goes is a
//! [`Watch`]. Scheduling: the auxiliary tasks (the long jobs) are queued
//! first, then the F and O runs, which need no transfer and so never wait
//! for one; as each auxiliary task finishes, the runs of its curves join the
//! queue. Every job draws from its own stream (the protocol's business), so
//! results do not depend on the schedule or the thread count.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::plan::{CurveId, Plan, Shard};
use crate::action_set::ActionSet;
use crate::error::RunError;
use crate::learn::LearningCurve;

/// How an experiment's sets and runs are computed.
pub trait Protocol: Sync {
    /// The sets the curves learn with, as themselves: an [`ActionSet`] for
    /// the paper's protocol, a continuous set with the learner's pieces for
    /// the continuous-action one.
    type Set: Clone + Send + Sync;

    /// **F**: the full set.
    fn full_set(&self) -> Self::Set;

    /// **O**: the primary task's own set.
    fn own_set(&self) -> Result<Self::Set, RunError>;

    /// Regular and RTP transfer from auxiliary task `aux`; `progress` gets
    /// the episodes done so far (for learned solutions).
    fn transfer(
        &self,
        aux: usize,
        progress: &mut dyn FnMut(usize),
    ) -> Result<(Self::Set, Self::Set), RunError>;

    /// A random subset of the full set with as many actions as `like` (RTP's
    /// set), for auxiliary task `aux`.
    fn random_subset(&self, aux: usize, like: &Self::Set) -> Result<Self::Set, RunError>;

    /// Run `run` of curve `curve`, learning the primary task with `set`.
    fn primary_run(&self, curve: CurveId, set: &Self::Set, run: usize) -> Result<LearningCurve, RunError>;

    /// `set` as a [`Store`] keeps it: an action set (a results directory
    /// writes its JSON).
    fn to_stored(&self, set: &Self::Set) -> ActionSet;

    /// A stored set read back, checked against the protocol's tasks (the
    /// inverse of [`to_stored`](Self::to_stored)).
    fn read_stored(&self, stored: ActionSet) -> Result<Self::Set, RunError>;
}

/// Where an experiment's results live: sets by curve, runs by curve and
/// index. Reads return `None` for what is missing (or damaged, which the
/// store may note and recompute).
pub trait Store: Sync {
    /// The store's error (it wraps the protocol's).
    type Error: From<RunError> + Send;

    /// The stored set of `curve`.
    fn load_set(&self, curve: CurveId) -> Result<Option<ActionSet>, Self::Error>;

    /// Stores the set of `curve`.
    fn save_set(&self, curve: CurveId, set: &ActionSet) -> Result<(), Self::Error>;

    /// Whether run `run` of `curve` is stored (and sound).
    fn has_run(&self, curve: CurveId, run: usize) -> Result<bool, Self::Error>;

    /// Stores run `run` of `curve`.
    fn save_run(&self, curve: CurveId, run: usize, learned: &LearningCurve) -> Result<(), Self::Error>;
}

/// What the runner reports while it works (progress bars, log lines).
pub trait Watch: Sync {
    /// The work found pending: auxiliary tasks to solve and runs to learn.
    fn start(&self, auxiliary: usize, runs: usize) {
        let _ = (auxiliary, runs);
    }
    /// `episodes` more episodes of auxiliary task `aux` are done, in
    /// `seconds` of wall time of the thread solving it since its last
    /// report (so a watch can measure each task's throughput).
    fn auxiliary_episodes(&self, aux: usize, episodes: u64, seconds: f64) {
        let _ = (aux, episodes, seconds);
    }
    /// Auxiliary task `aux` is solved and its sets are stored.
    fn auxiliary_solved(&self, aux: usize) {
        let _ = aux;
    }
    /// One more primary run is stored; learning it took `seconds` of wall
    /// time on its thread.
    fn run_done(&self, seconds: f64) {
        let _ = seconds;
    }
    /// Whether to stop: no new job starts once this is true (what is stored
    /// stays stored, so the experiment can be continued).
    fn cancelled(&self) -> bool {
        false
    }
}

/// The silent watch.
impl Watch for () {}

/// Computes and stores everything `shard` (all of it, if `None`) owns that
/// `store` lacks: O, the transferred sets of every auxiliary task (every
/// shard computes them, deterministically, so each can run its share of the
/// transferred curves), and the pending runs. Returns whether every run of
/// every curve is now stored (false if `watch` cancelled the work).
pub fn execute<P, S>(
    plan: &Plan,
    protocol: &P,
    store: &S,
    shard: Option<Shard>,
    watch: &dyn Watch,
) -> Result<bool, S::Error>
where
    P: Protocol,
    S: Store,
{
    // Look at every run first, so that a store reports all damage at once.
    let mut pending = Vec::new();
    let mut missing_elsewhere = false;
    for curve in plan.curves() {
        for run in 0..plan.runs {
            if store.has_run(curve, run)? {
                continue;
            }
            if shard.is_none_or(|s| s.owns(plan.job(curve, run))) {
                pending.push((curve, run));
            } else {
                missing_elsewhere = true;
            }
        }
    }
    let full = protocol.full_set();
    store.save_set(CurveId::Full, &protocol.to_stored(&full))?;
    let own = match load_set(protocol, store, CurveId::Own)? {
        Some(set) => set,
        None => {
            store.save_set(CurveId::Own, &protocol.to_stored(&protocol.own_set()?))?;
            // Learn with the set as stored, as a resumed run would.
            load_set(protocol, store, CurveId::Own)?.ok_or_else(|| {
                S::Error::from(RunError::Param(crate::error::ParamError::new(
                    "store",
                    "the set O just stored is missing",
                )))
            })?
        }
    };
    let mut unsolved = Vec::new();
    for aux in 0..plan.aux_names.len() {
        if load_set(protocol, store, CurveId::Regular(aux))?.is_none()
            || load_set(protocol, store, CurveId::Rtp(aux))?.is_none()
        {
            unsolved.push(aux);
        }
    }
    watch.start(unsolved.len(), pending.len());

    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<S::Error>> = Mutex::new(None);
    let fail = |e: S::Error| {
        failed.store(true, Ordering::Relaxed);
        first_error.lock().expect("no poisoning").get_or_insert(e);
    };
    let stopped = || failed.load(Ordering::Relaxed) || watch.cancelled();
    let learn = |curve: CurveId, set: &P::Set, run: usize| {
        if stopped() {
            return;
        }
        let started = Instant::now();
        let stored = protocol
            .primary_run(curve, set, run)
            .map_err(S::Error::from)
            .and_then(|learned| store.save_run(curve, run, &learned));
        match stored {
            Ok(()) => watch.run_done(started.elapsed().as_secs_f64()),
            Err(e) => fail(e),
        }
    };
    let runs_of = |curves: &[CurveId]| -> Vec<(CurveId, usize)> {
        pending
            .iter()
            .copied()
            .filter(|(c, _)| curves.contains(c))
            .collect()
    };
    rayon::scope_fifo(|scope| {
        for &aux in &unsolved {
            let (learn, runs_of, fail, stopped) = (&learn, &runs_of, &fail, &stopped);
            scope.spawn_fifo(move |scope| {
                if stopped() {
                    return;
                }
                match solve(plan, protocol, store, aux, watch) {
                    Ok(sets) => {
                        for (curve, run) in runs_of(&aux_curves(plan, aux)) {
                            let set = sets.iter().find(|(c, _)| *c == curve).map(|(_, s)| s.clone());
                            scope.spawn_fifo(move |_| learn(curve, &set.expect("a set per curve"), run));
                        }
                    }
                    Err(e) => fail(e),
                }
            });
        }
        for (curve, run) in runs_of(&[CurveId::Full, CurveId::Own]) {
            let set = if curve == CurveId::Full { &full } else { &own };
            let learn = &learn;
            scope.spawn_fifo(move |_| learn(curve, set, run));
        }
        for aux in (0..plan.aux_names.len()).filter(|a| !unsolved.contains(a)) {
            let sets = match stored_sets(plan, protocol, store, aux) {
                Ok(sets) => sets,
                Err(e) => {
                    fail(e);
                    continue;
                }
            };
            for (curve, run) in runs_of(&aux_curves(plan, aux)) {
                let set = sets.iter().find(|(c, _)| *c == curve).map(|(_, s)| s.clone());
                let learn = &learn;
                scope.spawn_fifo(move |_| learn(curve, &set.expect("a set per curve"), run));
            }
        }
    });
    if let Some(e) = first_error.into_inner().expect("no poisoning") {
        return Err(e);
    }
    Ok(!missing_elsewhere && !watch.cancelled())
}

/// The curves whose sets come from auxiliary task `aux`.
fn aux_curves(plan: &Plan, aux: usize) -> Vec<CurveId> {
    plan.curves()
        .into_iter()
        .filter(|c| c.auxiliary() == Some(aux))
        .collect()
}

/// The stored set of `curve`, read back through the protocol.
fn load_set<P: Protocol, S: Store>(
    protocol: &P,
    store: &S,
    curve: CurveId,
) -> Result<Option<P::Set>, S::Error> {
    store
        .load_set(curve)?
        .map(|stored| protocol.read_stored(stored).map_err(S::Error::from))
        .transpose()
}

/// Solves auxiliary task `aux` and stores its sets.
fn solve<P: Protocol, S: Store>(
    plan: &Plan,
    protocol: &P,
    store: &S,
    aux: usize,
    watch: &dyn Watch,
) -> Result<Vec<(CurveId, P::Set)>, S::Error> {
    let (mut last, mut since) = (0, Instant::now());
    let (regular, rtp) = protocol.transfer(aux, &mut |e| {
        let now = Instant::now();
        watch.auxiliary_episodes(aux, (e - last) as u64, (now - since).as_secs_f64());
        (last, since) = (e, now);
    })?;
    store.save_set(CurveId::Regular(aux), &protocol.to_stored(&regular))?;
    store.save_set(CurveId::Rtp(aux), &protocol.to_stored(&rtp))?;
    watch.auxiliary_solved(aux);
    // Learn with the sets as stored, so that a fresh run and a resumed one
    // use the very same sets (what the store keeps is what counts).
    stored_sets(plan, protocol, store, aux)
}

/// The sets of auxiliary task `aux`'s curves, from the store (the random
/// subset drawn and stored if missing).
fn stored_sets<P: Protocol, S: Store>(
    plan: &Plan,
    protocol: &P,
    store: &S,
    aux: usize,
) -> Result<Vec<(CurveId, P::Set)>, S::Error> {
    let missing = |curve: CurveId| {
        S::Error::from(RunError::Param(crate::error::ParamError::new(
            "store",
            format!("missing set {}", curve.name(&plan.aux_names)),
        )))
    };
    let load = |curve: CurveId| load_set(protocol, store, curve)?.ok_or_else(|| missing(curve));
    let (regular, rtp) = (load(CurveId::Regular(aux))?, load(CurveId::Rtp(aux))?);
    let mut sets = Vec::new();
    if plan.random_subset {
        let subset = protocol.random_subset(aux, &rtp)?;
        store.save_set(CurveId::RandomSubset(aux), &protocol.to_stored(&subset))?;
        sets.push((CurveId::RandomSubset(aux), subset));
    }
    if plan.readmit {
        // The re-admitting curves learn with T's and R's sets, stored under
        // their own names too, so that every curve has its set on disk.
        for (curve, set) in [
            (CurveId::RegularReadmitting(aux), &regular),
            (CurveId::RtpReadmitting(aux), &rtp),
        ] {
            store.save_set(curve, &protocol.to_stored(set))?;
            sets.push((curve, set.clone()));
        }
    }
    sets.push((CurveId::Regular(aux), regular));
    sets.push((CurveId::Rtp(aux), rtp));
    Ok(sets)
}

/// A [`Store`] in memory: for running an experiment from the library alone
/// (nothing survives the process; the CLI's results directory is the
/// resumable one).
#[derive(Debug, Default)]
pub struct MemoryStore {
    sets: Mutex<std::collections::BTreeMap<CurveId, ActionSet>>,
    runs: Mutex<std::collections::BTreeMap<(CurveId, usize), LearningCurve>>,
}

impl MemoryStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    /// The stored set of `curve`.
    pub fn set(&self, curve: CurveId) -> Option<ActionSet> {
        self.sets.lock().expect("no poisoning").get(&curve).cloned()
    }

    /// The stored runs of `curve`, in run order.
    pub fn runs(&self, curve: CurveId) -> Vec<LearningCurve> {
        let runs = self.runs.lock().expect("no poisoning");
        runs.range((curve, 0)..=(curve, usize::MAX))
            .map(|(_, c)| c.clone())
            .collect()
    }
}

impl Store for MemoryStore {
    type Error = RunError;

    fn load_set(&self, curve: CurveId) -> Result<Option<ActionSet>, RunError> {
        Ok(self.set(curve))
    }

    fn save_set(&self, curve: CurveId, set: &ActionSet) -> Result<(), RunError> {
        self.sets.lock().expect("no poisoning").insert(curve, set.clone());
        Ok(())
    }

    fn has_run(&self, curve: CurveId, run: usize) -> Result<bool, RunError> {
        Ok(self
            .runs
            .lock()
            .expect("no poisoning")
            .contains_key(&(curve, run)))
    }

    fn save_run(&self, curve: CurveId, run: usize, learned: &LearningCurve) -> Result<(), RunError> {
        self.runs
            .lock()
            .expect("no poisoning")
            .insert((curve, run), learned.clone());
        Ok(())
    }
}
