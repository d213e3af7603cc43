//! Re-admission of the actions a transferred set excludes: `Q` over the
//! whole action space as two tables of one representation, acted on and
//! bootstrapped from as one (docs/method.md, "Re-admitting excluded
//! actions").
//!
//! The transferred set's table starts at the learner's optimistic value;
//! the excluded actions' table starts at a pessimistic one. The tables stay
//! apart so that each keeps its own coding over the action parameter:
//! generalisation over `p` never carries the kept actions' optimism onto an
//! excluded neighbour, nor the excluded actions' pessimism onto a kept one.
//! An excluded action is taken greedily exactly where its learned value
//! beats every other action's: it is re-admitted there on evidence, by the
//! ordinary greedy rule.
//!
//! Where the representation counts visits (discrete states), the `n`-th
//! update of an excluded state-action pair moves it towards its target
//! less a margin, `target - penalty / sqrt(n)`, with the step size
//! `max(alpha, 1/n)`. The step size makes the evidence the action's own
//! (the first sample replaces the pessimistic start, the next ones are
//! averaged until the learner's step size takes over); the margin makes an
//! excluded action beat a kept one only by more than its few samples'
//! noise (a lower confidence bound that vanishes as the samples grow, so
//! in the long run the values are plain Q-learning's). Without visit
//! counts an excluded action learns with the learner's step size from its
//! pessimistic start, and no margin.

use super::{ActionValues, Separate};

/// `Q` over every action as the transferred set's table and the excluded
/// actions' table (see the module docs). Its local actions are the global
/// ones, `0..n` in index order.
#[derive(Debug, Clone)]
pub struct Readmit<Q> {
    kept: Q,
    excluded: Q,
    /// Per action: which table (0 kept, 1 excluded) and its local index there.
    route: Vec<(u8, u32)>,
    /// Per table: the global action of each of its local actions.
    back: [Vec<u32>; 2],
    /// Updates per state-action pair of the excluded table (empty if it
    /// does not count visits).
    visits: Vec<u32>,
    /// The margin of an excluded pair's first update (see the module docs).
    penalty: f32,
}

impl<Q: ActionValues<Cursor: Clone>> Readmit<Q> {
    /// The two tables as one over their union: `kept` over the transferred
    /// set, `excluded` over the other actions, whose `n`-th update (where
    /// visits are counted) aims `penalty / sqrt(n)` below its target.
    ///
    /// # Panics
    /// If the tables' actions overlap or do not make up `0..n` together.
    pub fn new(kept: Q, excluded: Q, penalty: f64) -> Self {
        let n = kept.n_actions() + excluded.n_actions();
        let mut route = vec![(u8::MAX, 0u32); n];
        let mut back = [Vec::new(), Vec::new()];
        for (t, table) in [&kept, &excluded].into_iter().enumerate() {
            for i in 0..table.n_actions() {
                let a = table.global(i);
                assert!(a < n && route[a].0 == u8::MAX, "the two tables must split 0..{n}");
                route[a] = (t as u8, i as u32);
                back[t].push(a as u32);
            }
        }
        let visits = vec![0; excluded.visit_slots().unwrap_or(0)];
        Self {
            kept,
            excluded,
            route,
            back,
            visits,
            penalty: penalty as f32,
        }
    }

    /// The two tables as one, the second learned exactly as the first: no
    /// margin and the learner's own step size. For actions let in whole
    /// from the start (started, as `kept`, at the learner's optimistic
    /// value) when no action is left to re-admit on evidence.
    ///
    /// # Panics
    /// As [`new`](Self::new).
    pub fn open(kept: Q, excluded: Q) -> Self {
        Self {
            visits: Vec::new(),
            ..Self::new(kept, excluded, 0.0)
        }
    }

    /// The transferred set's table.
    pub fn kept(&self) -> &Q {
        &self.kept
    }

    /// The excluded actions' table.
    pub fn excluded(&self) -> &Q {
        &self.excluded
    }

    /// Whether global action `a` is one the transferred set excludes.
    pub fn is_excluded(&self, a: usize) -> bool {
        self.route[a].0 == 1
    }

    /// The excluded actions the greedy policy takes somewhere among
    /// `observations` (global indices, ascending, without repeats): the
    /// re-admitted ones.
    pub fn readmitted(&self, observations: &[Q::Observation]) -> Vec<usize> {
        let mut at = self.cursor();
        let mut used: Vec<usize> = observations
            .iter()
            .map(|o| self.greedy_action(o, &mut at))
            .filter(|&a| self.is_excluded(a))
            .collect();
        used.sort_unstable();
        used.dedup();
        used
    }

    /// The greedy policy over states `0..n_states` (a discrete observation
    /// space), in global action indices.
    pub fn greedy_policy(&self, n_states: usize) -> Vec<usize>
    where
        Q: ActionValues<Observation = usize>,
    {
        let mut at = self.cursor();
        (0..n_states).map(|s| self.greedy_action(&s, &mut at)).collect()
    }

    /// The target and step size of the `n`-th update (counted here) of
    /// excluded local action `i` at `at`: `target - penalty / sqrt(n)` and
    /// `max(alpha, 1/n)`; `target` and `alpha` where visits are not counted.
    #[inline]
    fn excluded_update(&mut self, at: &Q::Cursor, i: usize, target: f32, alpha: f32) -> (f32, f32) {
        if self.visits.is_empty() {
            return (target, alpha);
        }
        let n = &mut self.visits[self.excluded.visit_slot(at, i)];
        *n = n.saturating_add(1);
        let n = *n as f32;
        (target - self.penalty / n.sqrt(), alpha.max(1.0 / n))
    }

    /// The greedy action given both tables' cached maxima: the larger
    /// value, ties to the lower action index.
    #[inline]
    fn pick(&self, at: &[Q::Cursor; 2]) -> usize {
        let kept = self.back[0][self.kept.greedy(&at[0])] as usize;
        if self.excluded.n_actions() == 0 {
            return kept;
        }
        let excluded = self.back[1][self.excluded.greedy(&at[1])] as usize;
        let (k, e) = (self.kept.best(&at[0]), self.excluded.best(&at[1]));
        if e > k || (e == k && excluded < kept) {
            excluded
        } else {
            kept
        }
    }
}

impl<Q: ActionValues<Cursor: Clone>> ActionValues for Readmit<Q> {
    type Observation = Q::Observation;
    type Cursor = [Q::Cursor; 2];
    type Copies = Separate<Self>;

    fn cursor(&self) -> Self::Cursor {
        [self.kept.cursor(), self.excluded.cursor()]
    }

    fn n_actions(&self) -> usize {
        self.route.len()
    }

    #[inline]
    fn global(&self, local: usize) -> usize {
        local
    }

    #[inline]
    fn locate(&self, observation: &Self::Observation, at: &mut Self::Cursor) {
        self.kept.locate(observation, &mut at[0]);
        self.excluded.locate(observation, &mut at[1]);
    }

    #[inline]
    fn best(&self, at: &Self::Cursor) -> f32 {
        let k = self.kept.best(&at[0]);
        if self.excluded.n_actions() == 0 {
            return k;
        }
        k.max(self.excluded.best(&at[1]))
    }

    #[inline]
    fn greedy(&self, at: &Self::Cursor) -> usize {
        self.pick(at)
    }

    #[inline]
    fn learn(
        &mut self,
        from: &Self::Cursor,
        local: usize,
        target: f32,
        alpha: f32,
        next: Option<&mut Self::Cursor>,
    ) {
        let (t, i) = self.route[local];
        let i = i as usize;
        if t == 0 {
            self.kept
                .learn(&from[0], i, target, alpha, next.map(|n| &mut n[0]));
        } else {
            let (target, alpha) = self.excluded_update(&from[1], i, target, alpha);
            self.excluded
                .learn(&from[1], i, target, alpha, next.map(|n| &mut n[1]));
        }
    }

    fn max_value(&self, at: &Self::Cursor, scratch: &mut [f32]) -> f32 {
        let k = self.kept.max_value(&at[0], &mut scratch[..self.kept.n_actions()]);
        if self.excluded.n_actions() == 0 {
            return k;
        }
        k.max(
            self.excluded
                .max_value(&at[1], &mut scratch[..self.excluded.n_actions()]),
        )
    }

    fn learn_value(&mut self, from: &Self::Cursor, local: usize, target: f32, alpha: f32) {
        let (t, i) = self.route[local];
        let i = i as usize;
        if t == 0 {
            self.kept.learn_value(&from[0], i, target, alpha);
        } else {
            let (target, alpha) = self.excluded_update(&from[1], i, target, alpha);
            self.excluded.learn_value(&from[1], i, target, alpha);
        }
    }

    fn q_values(&self, observation: &Self::Observation, at: &mut Self::Cursor) -> Vec<f32> {
        let rows = [
            self.kept.q_values(observation, &mut at[0]),
            self.excluded.q_values(observation, &mut at[1]),
        ];
        self.route
            .iter()
            .map(|&(t, i)| rows[t as usize][i as usize])
            .collect()
    }

    fn visit_slots(&self) -> Option<usize> {
        Some(self.kept.visit_slots()? + self.excluded.visit_slots()?)
    }

    #[inline]
    fn visit_slot(&self, at: &Self::Cursor, local: usize) -> usize {
        let (t, i) = self.route[local];
        if t == 0 {
            self.kept.visit_slot(&at[0], i as usize)
        } else {
            self.kept.visit_slots().unwrap_or(0) + self.excluded.visit_slot(&at[1], i as usize)
        }
    }

    fn is_averager(&self) -> bool {
        self.kept.is_averager() && self.excluded.is_averager()
    }

    fn cells(&self) -> usize {
        self.kept.cells()
    }

    fn cell(at: &Self::Cursor) -> usize {
        Q::cell(&at[0])
    }

    fn greedy_action(&self, observation: &Self::Observation, at: &mut Self::Cursor) -> usize {
        self.locate(observation, at);
        self.pick(at)
    }
}
