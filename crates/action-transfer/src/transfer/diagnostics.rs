//! What an auxiliary run did, so that a user can see whether it learned
//! anything: episodes, steps, how many episodes reached a terminal state,
//! a learning curve in blocks of episodes, and warnings that name a failed
//! or doubtful solution.

use std::collections::BTreeSet;

use serde::Serialize;

use super::rtp::{FixedSet, Perturbed};
use crate::action_set::ActionSet;
use crate::error::ParamError;
use crate::learn::{ActionValues, Experience, Observer, QLearning, argmax};
use crate::mdp::ActionSpace;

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

impl Diagnostics {
    /// Warnings about the run and the set it gave (`set` over `space`): no
    /// episode terminated (in a task that can terminate); the set keeps
    /// nearly every action, or a single action in each of its groups. Each
    /// says what it means and what to try. (Few terminated episodes late in
    /// a run are no warning: in a task whose terminal states are failures,
    /// such as CartPole's fallen pole, that is success.)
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
        if n >= 10 && set.len() as f64 >= NEARLY_ALL * n as f64 {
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
        out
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
            diagnostics: Diagnostics {
                terminates,
                ..Diagnostics::default()
            },
        }
    }

    /// The diagnostics, with a last partial block closed and the coverage
    /// of `table`'s greedy policy at `points`.
    pub(crate) fn finish<Q: ActionValues>(mut self, table: &Q, points: &[Q::Observation]) -> Diagnostics {
        self.close_block();
        self.diagnostics.coverage = Coverage::of(table, points, &self.tried);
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
