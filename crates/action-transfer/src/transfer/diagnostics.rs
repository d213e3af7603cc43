//! What an auxiliary run did, so that a user can see whether it learned
//! anything: episodes, steps, how many episodes reached a terminal state,
//! a learning curve in blocks of episodes, and warnings that name a failed
//! or doubtful solution.

use std::collections::BTreeSet;

use serde::Serialize;

use super::rtp::{FixedSet, Perturbed};
use crate::action_set::ActionSet;
use crate::env::{Environment, VectorEnvironment, VectorStep};
use crate::error::ParamError;
use crate::learn::{ActionValues, Experience, Observer, QLearning, Task, argmax};
use crate::mdp::ActionSpace;
use crate::rng::Stream;

/// A block of consecutive auxiliary episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Block {
    /// The last episode of the block (counted from 1).
    pub episode: usize,
    /// Mean undiscounted return of its episodes.
    pub mean_return: f64,
    /// Mean number of steps of its episodes.
    pub mean_steps: f64,
    /// Fraction of its episodes that ended in a terminal state (not cut
    /// off by the step limit).
    pub terminated: f64,
}

/// An auxiliary run, as it went.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Episodes run.
    pub episodes: usize,
    /// Environment steps taken.
    pub steps: u64,
    /// Episodes that ended in a terminal state.
    pub terminated: usize,
    /// Whether the task's episodes can terminate at all
    /// ([`crate::learn::Task::terminates`]).
    pub terminates: bool,
    /// The learning curve: about 100 blocks of episodes.
    pub curve: Vec<Block>,
    /// How well the learned table's greedy policy is backed by experience
    /// at the observations the set was taken over.
    pub coverage: Coverage,
    /// Mean undiscounted return of the episodes that ended in a terminal
    /// state (None when none did): what reaching one paid in this run.
    pub terminated_return: Option<f64>,
    /// Whether the run collapsed: present when its last blocks fell far
    /// below its best ([`Collapse`] has the rule).
    pub collapse: Option<Collapse>,
    /// The learned greedy policy rolled out after learning (none on a task
    /// that cannot terminate).
    pub rollouts: Rollouts,
    /// Observations the set was taken over at which every action's value
    /// is within the learner's resolution of the greedy one.
    pub ties: Ties,
}

/// A run whose return fell far below its best by its end. The curve's
/// blocks are averaged in windows of a tenth of them (at least 2; a curve
/// of fewer than three windows is not judged): the first window, the best
/// one, and the last. The run *collapsed* when the last window lies below
/// the best by at least half of what the best gained over the first (the
/// run's own return scale), and by more than five standard errors of the
/// difference of the two windows' means: the larger of that error from a
/// block's noise over the whole curve (taken from the differences of
/// successive blocks, so a trend does not count as noise) and from the
/// spread of the two windows' own blocks (so a few lucky blocks in a flat
/// run are no best to collapse from). The best window is the largest of
/// many, so a flat or noisy curve's best lies above its last by chance
/// alone; five errors keep that from being called a collapse.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Collapse {
    /// Blocks in each window.
    pub window: usize,
    /// Mean return of the first window.
    pub first_return: f64,
    /// Mean return of the best window.
    pub best_return: f64,
    /// The first and last episode of the best window (counted from 1).
    pub best_episodes: [usize; 2],
    /// Mean return of the last window.
    pub last_return: f64,
    /// The first and last episode of the last window.
    pub last_episodes: [usize; 2],
}

impl Collapse {
    /// The collapse of `curve`, if it collapsed (see the type's docs).
    pub fn of(curve: &[Block]) -> Option<Self> {
        let n = curve.len();
        let w = (n / 10).max(2);
        if n < 3 * w {
            return None;
        }
        let returns: Vec<f64> = curve.iter().map(|b| b.mean_return).collect();
        let mean = |i: usize| returns[i..i + w].iter().sum::<f64>() / w as f64;
        let first = mean(0);
        let (mut best_at, mut best) = (0, first);
        for i in 1..=n - w {
            let m = mean(i);
            if m > best {
                (best_at, best) = (i, m);
            }
        }
        let last_at = n - w;
        let last = mean(last_at);
        let (gain, fall) = (best - first, best - last);
        // The standard error of the difference of two windows' means, from
        // a block's noise over the whole curve (the differences of
        // successive blocks, blind to a trend: the mean absolute difference
        // of two independent normal draws of deviation s is 2 s / sqrt(pi)),
        // or from the spread of the two windows' own blocks (a few lucky
        // blocks make a best window, and a wide spread in it), whichever is
        // larger.
        let differences = returns.windows(2).map(|p| (p[1] - p[0]).abs()).sum::<f64>() / (n - 1) as f64;
        let block_noise = differences * std::f64::consts::PI.sqrt() / 2.0;
        let variance = |i: usize, m: f64| {
            returns[i..i + w].iter().map(|r| (r - m).powi(2)).sum::<f64>() / (w - 1) as f64
        };
        let error = (block_noise * (2.0 / w as f64).sqrt())
            .max(((variance(best_at, best) + variance(last_at, last)) / w as f64).sqrt());
        let noise = 5.0 * error;
        let episodes = |i: usize| {
            let from = if i == 0 { 1 } else { curve[i - 1].episode + 1 };
            [from, curve[i + w - 1].episode]
        };
        (gain > 1e-9 * (best.abs() + first.abs()) && fall >= 0.5 * gain && fall > noise).then(|| Collapse {
            window: w,
            first_return: first,
            best_return: best,
            best_episodes: episodes(best_at),
            last_return: last,
            last_episodes: episodes(last_at),
        })
    }
}

/// Evaluation rollouts of the learned greedy policy after learning, on a
/// task that can terminate: [`ROLLOUTS`] episodes (on a vector environment,
/// one episode of each copy), each cut at the run's steps per episode. They
/// draw from a stream of their own, seeded from a copy of the learner's
/// stream, which is left as it was, and they change no value: the sets and
/// the run's other outputs are those of a run without them.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Rollouts {
    /// Rollouts run (0 on a task that cannot terminate).
    pub episodes: usize,
    /// Of them, those that reached a terminal state.
    pub terminated: usize,
    /// The steps each was cut at.
    pub max_steps: usize,
    /// Their mean undiscounted return (0 with none).
    pub mean_return: f64,
    /// Their mean number of steps (0 with none).
    pub mean_steps: f64,
}

/// Rollouts of the greedy policy on one environment (on a vector
/// environment, one per copy).
pub const ROLLOUTS: usize = 5;

/// Where the learned values leave the greedy action undecided, counted over
/// the observations the set is taken over. The learner's *resolution* at an
/// observation is `f32::EPSILON * m / alpha`, `m` the largest magnitude of
/// its actions' values and `alpha` the smallest step size of the run: an
/// update moves an `f32` value only when `alpha` times its error is at
/// least half a unit in the last place (at most `f32::EPSILON * m`), so each
/// value may sit anywhere within `f32::EPSILON * m / (2 alpha)` of its
/// target, and differences below the resolution are not learned. An
/// observation is *tied* when the spread of its actions' values (the
/// largest minus the smallest) is at most its resolution: its greedy action
/// is then taken by action order (the lowest index), not by what was
/// learned, either because every action is as good there or because the
/// run never told them apart (no reward reached it, or the values
/// collapsed onto each other).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Ties {
    /// Observations counted.
    pub points: usize,
    /// Of them, those tied.
    pub tied: usize,
    /// The largest spread of the values at a tied observation (0 with none).
    pub spread: f64,
    /// The step size the resolution was taken at: the smallest of the run
    /// (0 when it took no step: only exact ties count then).
    pub step_size: f64,
    /// The actions greedy at some tied observation and at no untied one:
    /// those the ties alone put in the regular set, by action order. Ties
    /// that only repeat an action greedy elsewhere change no set.
    pub tie_only: Vec<usize>,
}

impl Ties {
    /// The ties of `table` at `points`, at step size `alpha`.
    fn of<Q: ActionValues>(table: &Q, points: &[Q::Observation], alpha: f64) -> Self {
        let mut ties = Ties {
            points: points.len(),
            step_size: alpha,
            ..Ties::default()
        };
        if table.n_actions() < 2 {
            return ties;
        }
        let mut at = table.cursor();
        let n = table.n_actions();
        let (mut at_tied, mut at_untied) = (vec![false; n], vec![false; n]);
        for point in points {
            let greedy = table.greedy_action(point, &mut at);
            let q = table.q_values(point, &mut at);
            let (lo, hi) = q.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
            let magnitude = f64::from(lo.abs().max(hi.abs()));
            let resolution = if alpha > 0.0 {
                f64::from(f32::EPSILON) * magnitude / alpha
            } else {
                0.0
            };
            let spread = f64::from(hi) - f64::from(lo);
            if spread <= resolution {
                ties.tied += 1;
                ties.spread = ties.spread.max(spread);
                at_tied[greedy] = true;
            } else {
                at_untied[greedy] = true;
            }
        }
        ties.tie_only = (0..n).filter(|&a| at_tied[a] && !at_untied[a]).collect();
        ties
    }
}

/// Rolls the greedy policy of `table` out on `task` ([`Rollouts`]): on
/// `vector` when the run learned on one, else on a fresh `task.env()`,
/// either told that it is evaluating ([`Environment::evaluating`]), so that
/// nothing counts these steps as the run's; none when the task cannot
/// terminate. `learner_rng` is only copied.
pub(crate) fn greedy_rollouts<T: Task>(
    task: &T,
    vector: Option<&mut dyn VectorEnvironment<Observation = T::Observation>>,
    table: &T::Q,
    max_steps: usize,
    learner_rng: &Stream,
) -> Rollouts {
    use rand::RngExt;
    if !task.terminates() {
        return Rollouts::default();
    }
    let mut rng = crate::rng::stream(learner_rng.clone().random(), "auxiliary/greedy-rollouts", 0);
    let mut at = table.cursor();
    let mut greedy = |x: &T::Observation| {
        table.locate(x, &mut at);
        table.global(table.greedy(&at))
    };
    // Sums of returns and steps, and terminated episodes.
    let (mut ret, mut steps, mut terminated) = (0.0, 0u64, 0);
    let episodes = match vector {
        None => {
            let mut env = task.env();
            env.evaluating(true);
            for _ in 0..ROLLOUTS {
                let (mut x, _) = env.reset(&mut rng);
                for _ in 0..max_steps {
                    let step = env.step(greedy(&x), &mut rng);
                    ret += step.reward;
                    steps += 1;
                    if step.terminated || step.truncated {
                        terminated += usize::from(step.terminated);
                        break;
                    }
                    x = step.observation;
                }
            }
            ROLLOUTS
        }
        Some(env) => {
            env.evaluating(true);
            let n = env.copies();
            let mut x = env.reset(&mut rng);
            let (mut done, mut waiting) = (vec![false; n], vec![false; n]);
            for _ in 0..max_steps {
                if !done.contains(&false) {
                    break;
                }
                let actions: Vec<usize> = x.iter().map(&mut greedy).collect();
                for (i, VectorStep { step, restart }) in env.step(&actions, &mut rng).into_iter().enumerate()
                {
                    let ended = step.terminated || step.truncated;
                    if !done[i] {
                        ret += step.reward;
                        steps += 1;
                        terminated += usize::from(step.terminated);
                        done[i] = ended;
                    }
                    match (ended, restart) {
                        (false, _) => x[i] = step.observation,
                        (true, Some(first)) => x[i] = first,
                        (true, None) => waiting[i] = true,
                    }
                }
                if waiting.contains(&true) && done.contains(&false) {
                    for (i, first) in env.restart(&waiting, &mut rng).into_iter().enumerate() {
                        if waiting[i] {
                            x[i] = first.expect("a restarted copy has a first observation");
                            waiting[i] = false;
                        }
                    }
                }
            }
            env.evaluating(false);
            n
        }
    };
    Rollouts {
        episodes,
        terminated,
        max_steps,
        mean_return: if episodes > 0 { ret / episodes as f64 } else { 0.0 },
        mean_steps: if episodes > 0 {
            steps as f64 / episodes as f64
        } else {
            0.0
        },
    }
}

/// Whether the experience of an auxiliary run backs its greedy policy,
/// counted over the observations the regular set is taken over (the task's
/// relevance points). An action is *tried* at an observation when the
/// learner took it in the same cell (a table's state, the tile of a tile
/// coding's first tiling).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Coverage {
    /// Observations the set was taken over.
    pub points: usize,
    /// Of them, those whose greedy action was never tried there: its value
    /// is still the initial one, which made it greedy.
    pub untried_greedy: usize,
    /// Of them, those whose cell was visited fewer times than there are
    /// actions, too rarely to have tried each action once.
    pub rarely_visited: usize,
    /// The actions (indices into the action space) of the regular set that
    /// are greedy only at observations where they were never tried.
    pub untried_only: Vec<usize>,
}

impl Coverage {
    /// The coverage of `table`'s greedy policy at `points`, given how often
    /// each local action was taken in each cell (`tried[cell * k + local]`).
    fn of<Q: ActionValues>(table: &Q, points: &[Q::Observation], tried: &[u32]) -> Self {
        let k = table.n_actions();
        let mut at = table.cursor();
        // Per local action: greedy somewhere it was tried, greedy somewhere untried.
        let mut backed = vec![(false, false); k];
        let mut coverage = Coverage {
            points: points.len(),
            ..Coverage::default()
        };
        for point in points {
            table.locate(point, &mut at);
            let greedy = argmax(&table.q_values(point, &mut at)).1;
            let cell = &tried[Q::cell(&at) * k..][..k];
            let visits: u64 = cell.iter().map(|&n| u64::from(n)).sum();
            if visits < k as u64 {
                coverage.rarely_visited += 1;
            }
            if cell[greedy] == 0 {
                coverage.untried_greedy += 1;
                backed[greedy].1 = true;
            } else {
                backed[greedy].0 = true;
            }
        }
        coverage.untried_only = (0..k)
            .filter(|&a| backed[a] == (false, true))
            .map(|a| table.global(a))
            .collect();
        coverage
    }
}

/// Blocks in a curve.
const BLOCKS: usize = 100;

/// The fraction of the action space above which a set transfers little.
const NEARLY_ALL: f64 = 0.9;

/// The fraction of the observations the set is taken over that may be
/// visited too rarely before it is worth a warning.
const RARELY_VISITED: f64 = 0.1;

/// The fraction of the observations the set is taken over that may be tied
/// ([`Ties`]) before it is worth a warning.
const TIED: f64 = 0.1;

impl Diagnostics {
    /// Warnings about the run and the set it gave (`set` over `space`): no
    /// episode terminated (in a task that can terminate); the set keeps
    /// nearly every action (at any number of actions, 7 of 7 as 164 of
    /// 164), or a single action in each of its groups; the run collapsed
    /// ([`Collapse`]); no greedy rollout reached a terminal state although
    /// reaching one paid more than the rollouts got ([`Rollouts`]); 10% or
    /// more of the observations are tied ([`Ties`]). Each says what it
    /// means and what to try. (Few terminated episodes late in a run are no
    /// warning, nor are greedy rollouts that never terminate when the run's
    /// terminated episodes paid less: in a task whose terminal states are
    /// failures, such as CartPole's fallen pole, that is success.)
    pub fn warnings(&self, set: &ActionSet, space: &ActionSpace) -> Vec<String> {
        let mut out = Vec::new();
        if !self.terminates {
            // Episodes run to their step limit by design: nothing to judge.
        } else if self.episodes > 0 && self.terminated == 0 {
            out.push(format!(
                "no auxiliary episode reached a terminal state ({} episodes, {} steps): if the task has a \
                 goal, it was never reached, and the learned values and the set taken from them say \
                 nothing about reaching it; give more or longer episodes",
                self.episodes, self.steps
            ));
        }
        let n = space.len();
        if n >= 2 && set.len() as f64 >= NEARLY_ALL * n as f64 {
            out.push(format!(
                "the set keeps {} of {n} actions ({:.0}%), so it transfers little: either nearly every action \
                 is optimal somewhere, or the auxiliary learner left actions it hardly tried greedy through \
                 their initial values (give more episodes, or a lower initial value)",
                set.len(),
                100.0 * set.len() as f64 / n as f64
            ));
        }
        let c = &self.coverage;
        let percent = |n: usize| 100.0 * n as f64 / c.points.max(1) as f64;
        if !c.untried_only.is_empty() {
            out.push(format!(
                "{} action(s) of the regular set ({}) are greedy only in states where they were never tried \
                 ({} of the {} states the set is taken over, {:.0}%): the initial values no experience \
                 corrected made them greedy, so the set keeps them for no reason; give more episodes or a \
                 lower initial value",
                c.untried_only.len(),
                listed(&c.untried_only, space),
                c.untried_greedy,
                c.points,
                percent(c.untried_greedy)
            ));
        }
        if c.points > 0 && c.rarely_visited as f64 >= RARELY_VISITED * c.points as f64 {
            out.push(format!(
                "{} of the {} states the set is taken over ({:.0}%) were visited fewer times than there are \
                 actions ({n}), too rarely for their greedy action to mean anything; give more episodes, or \
                 coarser tiles over the observations",
                c.rarely_visited,
                c.points,
                percent(c.rarely_visited)
            ));
        }
        // (Distinct groups: an action space need not keep a group's
        // actions together.)
        let groups: BTreeSet<usize> = set.actions().iter().map(|&a| space.get(a).group).collect();
        let per_group = n / space.groups().len().max(1);
        if per_group >= 5 && set.len() == groups.len() && set.len() < n {
            out.push(format!(
                "the set keeps a single action in each of its {} group(s) of {per_group}: the auxiliary \
                 policy hardly varies, as when its values were never learned; check the warnings above, or \
                 give more episodes",
                groups.len()
            ));
        }
        if let Some(c) = &self.collapse {
            out.push(format!(
                "the auxiliary run collapsed: its return reached {} (mean of episodes {}-{}) but its last blocks \
                 average {} (episodes {}-{}), from {} at the start, so the values the set comes from are those \
                 of the collapsed policy; lower or anneal the step size (alpha), or give fewer episodes",
                number(c.best_return),
                c.best_episodes[0],
                c.best_episodes[1],
                number(c.last_return),
                c.last_episodes[0],
                c.last_episodes[1],
                number(c.first_return)
            ));
        }
        let r = &self.rollouts;
        if let Some(paid) = self.terminated_return
            && r.episodes > 0
            && r.terminated == 0
            && r.mean_return < paid
        {
            out.push(format!(
                "the learned greedy policy reached no terminal state in {} evaluation rollouts of up to {} steps \
                 (mean return {}, where the run's episodes that did terminate averaged {}): it does not complete \
                 the task, so the set taken from it says nothing about completing it; give more episodes, or a \
                 lower initial value (optimistic values can keep a greedy policy looping)",
                r.episodes,
                r.max_steps,
                number(r.mean_return),
                number(paid)
            ));
        }
        let t = &self.ties;
        if t.points > 0 && t.tied > 0 && t.tied as f64 >= TIED * t.points as f64 && !t.tie_only.is_empty() {
            out.push(format!(
                "at {} of the {} states the set is taken over ({:.0}%) every action's value is within the \
                 learner's resolution of the greedy one (spread at most {}; resolution f32 epsilon times the \
                 values' magnitude over the step size {}): there the set takes the greedy one of nearly equal \
                 actions, and that alone puts {} in the set, so either every action is as good there or the run \
                 never told them apart (no reward reached those states, or the values collapsed); give more \
                 episodes, or check the rewards there",
                t.tied,
                t.points,
                100.0 * t.tied as f64 / t.points as f64,
                number(t.spread),
                number(t.step_size),
                listed(&t.tie_only, space)
            ));
        }
        out
    }
}

/// A number for a message: three decimals, or three significant digits
/// when it is small.
fn number(x: f64) -> String {
    if x == 0.0 || x.abs() >= 0.01 {
        format!("{x:.3}")
    } else {
        format!("{x:.2e}")
    }
}

/// Refuses an auxiliary run whose sets would be taken from values that are
/// not finite: the learned `table` at the `points` the regular set is taken
/// over, and each of RTP's `perturbed` tables at the points outside its
/// `F` (those its trial's set is taken over). Values diverge to infinity
/// and then NaN when the learner's steps are too large for its
/// representation (most often a feature hook that gives an index several
/// times, each time a step of its own); a greedy action over them means
/// nothing, so the error names the cause and what to change.
pub(crate) fn check_finite<Q: ActionValues, F: FixedSet<Q::Observation>>(
    table: &Q,
    perturbed: &[Perturbed<Q, F>],
    points: &[Q::Observation],
) -> Result<(), ParamError> {
    let diverged = |table: &Q, counted: &mut dyn Iterator<Item = &Q::Observation>| {
        let mut at = table.cursor();
        let (mut bad, mut all) = (0, 0);
        for point in counted {
            all += 1;
            if !table.q_values(point, &mut at).iter().all(|v| v.is_finite()) {
                bad += 1;
            }
        }
        (bad, all)
    };
    let mut found = None;
    let (bad, all) = diverged(table, &mut points.iter());
    if bad > 0 {
        found = Some((bad, all, "the learned values".to_string()));
    }
    for (j, p) in perturbed.iter().enumerate() {
        if found.is_some() {
            break;
        }
        let (bad, all) = diverged(&p.table, &mut points.iter().filter(|x| !p.fixed.contains(x)));
        if bad > 0 {
            found = Some((
                bad,
                all,
                format!(
                    "the values of RTP's perturbed task {} of {}",
                    j + 1,
                    perturbed.len()
                ),
            ));
        }
    }
    match found {
        None => Ok(()),
        Some((bad, all, which)) => Err(ParamError::new(
            "learner",
            format!(
                "the auxiliary run diverged: {which} are not finite (NaN or infinite) at {bad} of the {all} \
                 observations its set is taken over, so a set taken from them would mean nothing; lower \
                 the step size (alpha) or the initial value, or give the features distinct indices (an \
                 index given k times at an observation takes k steps at once)"
            ),
        )),
    }
}

/// Up to five actions by label, then how many more.
fn listed(actions: &[usize], space: &ActionSpace) -> String {
    let mut names: Vec<String> = actions
        .iter()
        .take(5)
        .map(|&a| space.get(a).label.clone())
        .collect();
    if actions.len() > 5 {
        names.push(format!("and {} more", actions.len() - 5));
    }
    names.join(", ")
}

/// Records [`Diagnostics`] as a learner runs (an [`Observer`]).
#[derive(Debug)]
pub(crate) struct Recorder {
    block: usize,
    /// The current episode of each copy of the environment: return, steps,
    /// whether it terminated.
    episode: Vec<(f64, u64, bool)>,
    /// The current block: sums of returns and steps, terminated count, episodes.
    sums: (f64, f64, usize, usize),
    /// With a step budget: steps per block (blocks end at the first episode
    /// boundary at or after each multiple).
    step_block: Option<u64>,
    /// Times each local action was taken in each cell (`[cell][action]`).
    tried: Vec<u32>,
    /// Actions in use.
    k: usize,
    /// Sum of the returns of the episodes that terminated, and their count.
    ended: (f64, usize),
    /// The smallest step size of the run's updates.
    alpha: f32,
    pub(crate) diagnostics: Diagnostics,
}

impl Recorder {
    /// A recorder for a run of a learner of `table` with `params`: blocks
    /// of a hundredth of its episodes, or of its step budget.
    pub(crate) fn new<Q: ActionValues>(params: &QLearning, terminates: bool, table: &Q) -> Self {
        Self {
            block: params.episodes.div_ceil(BLOCKS).max(1),
            step_block: params.total_steps.map(|t| t.div_ceil(BLOCKS as u64).max(1)),
            episode: vec![(0.0, 0, false)],
            sums: (0.0, 0.0, 0, 0),
            tried: vec![0; table.cells() * table.n_actions()],
            k: table.n_actions(),
            ended: (0.0, 0),
            alpha: f32::INFINITY,
            diagnostics: Diagnostics {
                terminates,
                ..Diagnostics::default()
            },
        }
    }

    /// The diagnostics, with a last partial block closed, the coverage of
    /// `table`'s greedy policy at `points` and its ties there, and whether
    /// the run collapsed.
    pub(crate) fn finish<Q: ActionValues>(mut self, table: &Q, points: &[Q::Observation]) -> Diagnostics {
        self.close_block();
        self.diagnostics.coverage = Coverage::of(table, points, &self.tried);
        let alpha = if self.alpha.is_finite() {
            f64::from(self.alpha)
        } else {
            0.0
        };
        let d = &mut self.diagnostics;
        d.ties = Ties::of(table, points, alpha);
        d.collapse = Collapse::of(&d.curve);
        d.terminated_return = (self.ended.1 > 0).then(|| self.ended.0 / self.ended.1 as f64);
        self.diagnostics
    }

    fn close_block(&mut self) {
        let (ret, steps, terminated, n) = self.sums;
        if n > 0 {
            self.diagnostics.curve.push(Block {
                episode: self.diagnostics.episodes,
                mean_return: ret / n as f64,
                mean_steps: steps / n as f64,
                terminated: terminated as f64 / n as f64,
            });
        }
        self.sums = (0.0, 0.0, 0, 0);
    }
}

impl<Q: ActionValues> Observer<Q> for Recorder {
    #[inline]
    fn transition(&mut self, experience: &Experience<'_, Q>) {
        let n = &mut self.tried[Q::cell(experience.from_at) * self.k + experience.local];
        *n = n.saturating_add(1);
        self.alpha = self.alpha.min(experience.alpha);
        if experience.copy >= self.episode.len() {
            self.episode.resize(experience.copy + 1, (0.0, 0, false));
        }
        let episode = &mut self.episode[experience.copy];
        episode.0 += f64::from(experience.reward);
        episode.1 += 1;
        episode.2 |= experience.terminated;
    }

    fn episode_done(&mut self, episodes: usize, table: &Q) {
        self.copy_done(0, episodes, table);
    }

    fn copy_done(&mut self, copy: usize, _episodes: usize, _table: &Q) {
        if copy >= self.episode.len() {
            self.episode.resize(copy + 1, (0.0, 0, false));
        }
        let (ret, steps, terminated) = std::mem::replace(&mut self.episode[copy], (0.0, 0, false));
        let d = &mut self.diagnostics;
        d.episodes += 1;
        d.steps += steps;
        d.terminated += usize::from(terminated);
        if terminated {
            self.ended.0 += ret;
            self.ended.1 += 1;
        }
        self.sums.0 += ret;
        self.sums.1 += steps as f64;
        self.sums.2 += usize::from(terminated);
        self.sums.3 += 1;
        let full = match self.step_block {
            None => self.sums.3 == self.block,
            Some(b) => d.steps >= b * (d.curve.len() as u64 + 1),
        };
        if full {
            self.close_block();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::GridWorld;

    fn log(episodes: usize, terminated: usize, last: f64) -> Diagnostics {
        Diagnostics {
            episodes,
            steps: 1000,
            terminated,
            terminates: true,
            curve: vec![Block {
                episode: episodes,
                mean_return: 0.0,
                mean_steps: 10.0,
                terminated: last,
            }],
            coverage: Coverage::default(),
            ..Diagnostics::default()
        }
    }

    /// `per_group` actions in each group.
    fn one_each_of(space: &ActionSpace, per_group: usize) -> ActionSet {
        let actions = (0..space.len())
            .filter(|a| a % 41 < per_group)
            .map(|a| (a, 1.0))
            .collect();
        ActionSet::new(actions, space.len()).unwrap()
    }

    #[test]
    fn a_sound_run_and_set_give_no_warning() {
        let space = GridWorld::default().action_space();
        let set = ActionSet::new((0..20).map(|a| (a * 8, 1.0)).collect(), space.len()).unwrap();
        assert!(log(100, 100, 1.0).warnings(&set, &space).is_empty());
    }

    #[test]
    fn coverage_counts_greedy_actions_never_tried() {
        use crate::learn::{ActionCoding, QTable};
        let space = ActionSpace::plain(vec!["a".into(), "b".into(), "c".into()]);
        let mut table = QTable::new(&space, 2, &[0, 1, 2], &ActionCoding::Tabular, 0.0);
        // State 0: action 1 tried (5 times) and now greedy. State 1: never
        // visited, so its greedy action 0 (the first of three zeros) was
        // never tried there.
        table.update(0, 1, 1.0, 0.5);
        let tried = [0, 5, 0, 0, 0, 0];
        let c = Coverage::of(&table, &[0, 1], &tried);
        assert_eq!(
            c,
            Coverage {
                points: 2,
                untried_greedy: 1,
                rarely_visited: 1,
                untried_only: vec![0],
            }
        );
        // Action 0 tried once in state 1: backed, but rarely visited.
        let once = Coverage::of(&table, &[0, 1], &[0, 5, 0, 1, 0, 0]);
        assert_eq!((once.untried_greedy, once.rarely_visited), (0, 1));
        assert!(once.untried_only.is_empty());
        let tried_there = Coverage::of(&table, &[0, 1], &[0, 5, 0, 4, 0, 0]);
        assert_eq!((tried_there.untried_greedy, tried_there.rarely_visited), (0, 0));
        assert!(tried_there.untried_only.is_empty());
        let d = Diagnostics {
            coverage: c,
            ..log(100, 100, 1.0)
        };
        let set = ActionSet::new(vec![(0, 1.0), (1, 1.0)], 3).unwrap();
        let w = d.warnings(&set, &space);
        assert!(
            w[0].starts_with("1 action(s) of the regular set (a) are greedy only"),
            "{w:?}"
        );
        assert!(
            w[1].starts_with("1 of the 2 states the set is taken over (50%)"),
            "{w:?}"
        );
    }

    #[test]
    fn values_that_are_not_finite_where_a_set_is_taken_are_an_error() {
        use crate::learn::{ActionCoding, QTable};
        use crate::rng::Stream;
        use crate::transfer::FixedStates;
        use rand::SeedableRng;
        let space = ActionSpace::plain(vec!["a".into(), "b".into(), "c".into()]);
        let sound = QTable::new(&space, 2, &[0, 1, 2], &ActionCoding::Tabular, 0.0);
        let mut diverged = sound.clone();
        diverged.update(1, 2, f32::INFINITY, 0.5);
        // No F: every point counts for the perturbed task's set.
        let none = FixedStates::draw(2, 0.0, (0.0, 1.0), &mut Stream::seed_from_u64(1));
        let perturbed = |table: &QTable| {
            vec![Perturbed {
                fixed: none.clone(),
                table: table.clone(),
            }]
        };
        assert_eq!(check_finite(&sound, &perturbed(&sound), &[0, 1]), Ok(()));
        // The diverged state is not a point the set is taken over.
        assert_eq!(check_finite(&diverged, &perturbed(&diverged), &[0]), Ok(()));
        let e = check_finite(&diverged, &perturbed(&sound), &[0, 1]).unwrap_err();
        assert_eq!(e.name, "learner");
        assert!(
            e.message.starts_with(
                "the auxiliary run diverged: the learned values are not finite (NaN or infinite) at 1 of the 2 \
                 observations"
            ),
            "{e}"
        );
        assert!(e.message.contains("lower the step size (alpha)"), "{e}");
        let e = check_finite(&sound, &perturbed(&diverged), &[0, 1]).unwrap_err();
        assert!(
            e.message
                .contains("the values of RTP's perturbed task 1 of 1 are not finite"),
            "{e}"
        );
    }

    #[test]
    fn ties_are_spreads_within_the_learners_resolution() {
        use crate::learn::{ActionCoding, QTable};
        let space = ActionSpace::plain(vec!["a".into(), "b".into(), "c".into()]);
        let mut table = QTable::new(&space, 3, &[0, 1, 2], &ActionCoding::Tabular, 1.0);
        // State 0: every value 1 (an exact tie). State 1: one value 2e-5
        // above, within f32::EPSILON * 1 / 0.005 = 2.38e-5; state 2: 3e-5
        // above, beyond it.
        table.update(1, 2, 1.00002, 1.0);
        table.update(2, 2, 1.00003, 1.0);
        let t = Ties::of(&table, &[0, 1, 2], 0.005);
        assert_eq!((t.points, t.tied, t.step_size), (3, 2, 0.005));
        // Greedy: 'a' at the exact tie, 'c' at the near tie and at the
        // untied state; only 'a' is in the set by the ties alone.
        assert_eq!(t.tie_only, vec![0]);
        assert!((t.spread - 2e-5).abs() < 1e-6, "{t:?}");
        // A larger step size resolves finer: only the exact tie is left, as
        // with no step at all.
        assert_eq!(Ties::of(&table, &[0, 1, 2], 0.5).tied, 1);
        assert_eq!(Ties::of(&table, &[0, 1, 2], 0.0).tied, 1);
        // The resolution scales with the values' magnitude.
        let mut large = QTable::new(&space, 1, &[0, 1, 2], &ActionCoding::Tabular, 1000.0);
        large.update(0, 1, 1000.02, 1.0);
        assert_eq!(Ties::of(&large, &[0], 0.005).tied, 1);
        assert_eq!(Ties::of(&large, &[0], 0.05).tied, 0);
        // A single action ties with nothing.
        let one = ActionSpace::plain(vec!["a".into()]);
        let single = QTable::new(&one, 2, &[0], &ActionCoding::Tabular, 0.0);
        assert_eq!(Ties::of(&single, &[0, 1], 0.005).tied, 0);
        // Tied at 2 of the 3 states: named, with the spread and step size.
        let d = Diagnostics {
            ties: Ties::of(&table, &[0, 1, 2], 0.005),
            ..log(100, 100, 1.0)
        };
        let w = d.warnings(&ActionSet::new(vec![(0, 1.0)], 3).unwrap(), &space);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("at 2 of the 3 states the set is taken over (67%) every action's value")
                && w[0].contains("spread at most 2.00e-5")
                && w[0].contains("step size 5.00e-3")
                && w[0].contains("that alone puts a in the set"),
            "{w:?}"
        );
        // Ties that only repeat an action greedy elsewhere change no set:
        // no warning.
        let repeated = Diagnostics {
            ties: Ties {
                tie_only: Vec::new(),
                ..Ties::of(&table, &[0, 1, 2], 0.005)
            },
            ..log(100, 100, 1.0)
        };
        assert!(
            repeated
                .warnings(&ActionSet::new(vec![(0, 1.0)], 3).unwrap(), &space)
                .is_empty()
        );
        let mut untied = QTable::new(&space, 3, &[0, 1, 2], &ActionCoding::Tabular, 1.0);
        untied.update(2, 0, 1.5, 1.0);
        let t = Ties::of(&untied, &[0, 1, 2], 0.005);
        assert_eq!((t.tied, t.tie_only.clone()), (2, Vec::<usize>::new()), "{t:?}");
    }

    #[test]
    fn each_failure_is_named() {
        let space = GridWorld::default().action_space();
        let n = space.len();
        let all = ActionSet::full(n);
        let never = log(100, 0, 0.0).warnings(&all, &space);
        assert!(
            never[0].starts_with("no auxiliary episode reached a terminal state"),
            "{never:?}"
        );
        assert!(
            never[1].contains(&format!("keeps {n} of {n} actions")),
            "{never:?}"
        );
        // A task that cannot terminate: no warning about termination.
        let continuing = Diagnostics {
            terminates: false,
            ..log(100, 0, 0.0)
        };
        assert!(continuing.warnings(&one_each_of(&space, 8), &space).is_empty());
        // One action in each of the four directions (41 actions each).
        let one_each = ActionSet::new(vec![(0, 1.0), (41, 1.0), (82, 1.0), (123, 1.0)], n).unwrap();
        let single = log(100, 100, 1.0).warnings(&one_each, &space);
        assert_eq!(single.len(), 1);
        assert!(
            single[0].contains("single action in each of its 4 group(s) of 41"),
            "{single:?}"
        );
        // Groups interleaved in the space: two actions in each of two groups
        // is not one per group.
        let actions = (0..10)
            .map(|a| crate::mdp::Action {
                label: format!("a{a}"),
                group: a % 2,
                param: None,
            })
            .collect();
        let interleaved = ActionSpace::new(vec!["x".into(), "y".into()], actions);
        let two_each = ActionSet::new(vec![(0, 1.0), (1, 1.0), (2, 1.0), (3, 1.0)], 10).unwrap();
        assert!(log(100, 100, 1.0).warnings(&two_each, &interleaved).is_empty());
    }
}
