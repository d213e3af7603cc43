//! `Q(s, ·)` for a `Discrete` observation space: one contiguous `f32` row
//! per state over the set in use, tile-coded over the action parameter by a
//! [`Kernel`], with each state's maximum and greedy action cached.

use super::{ActionValues, QStack, argmax, max_f32};
use crate::learn::coding::{ActionCoding, Kernel};
use crate::mdp::ActionSpace;

/// A table of `Q(s, a)` over `n` states and an action set.
///
/// An update touches only the actions that share a tile with the one taken
/// and rescans one row; nothing is allocated in a step.
#[derive(Debug, Clone)]
pub struct QTable {
    actions: Vec<u32>,
    kernel: Kernel,
    n_states: usize,
    q: Vec<f32>,
    best: Vec<f32>,
    greedy: Vec<u32>,
}

impl QTable {
    /// `Q = initial_q` everywhere over `n_states` states and `actions`
    /// (global indices into `space`).
    pub fn new(
        space: &ActionSpace,
        n_states: usize,
        actions: &[usize],
        coding: &ActionCoding,
        initial_q: f64,
    ) -> Self {
        let k = actions.len();
        Self {
            actions: actions.iter().map(|&a| a as u32).collect(),
            kernel: Kernel::new(coding, space, actions),
            n_states,
            q: vec![initial_q as f32; n_states * k],
            best: vec![initial_q as f32; n_states],
            greedy: vec![0; n_states],
        }
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// `Q(s, ·)` over the set in use.
    pub fn row(&self, s: usize) -> &[f32] {
        let k = self.actions.len();
        &self.q[s * k..(s + 1) * k]
    }

    /// `max_a Q(s, a)` (cached).
    #[inline]
    pub fn best(&self, s: usize) -> f32 {
        self.best[s]
    }

    /// The greedy local action at `s` (the first maximiser, cached).
    #[inline]
    pub fn greedy_local(&self, s: usize) -> usize {
        self.greedy[s] as usize
    }

    /// The tile kernel over the set in use.
    pub(super) fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    /// Replaces every value and cached maximum (the greedy cache is kept):
    /// a copy learned elsewhere, put back into table form.
    pub(super) fn set_values(&mut self, q: Vec<f32>, best: Vec<f32>) {
        assert_eq!((q.len(), best.len()), (self.q.len(), self.best.len()));
        self.q = q;
        self.best = best;
    }

    /// Greedy policy in global action indices, from the rows themselves;
    /// ties go to the lowest action index.
    pub fn greedy_policy(&self) -> Vec<usize> {
        (0..self.n_states)
            .map(|s| self.global(argmax(self.row(s)).1))
            .collect()
    }

    /// `Q(s, a) <- Q(s, a) + alpha (target - Q(s, a))` through the tile
    /// kernel, then refresh the cached max and greedy action of `s`.
    ///
    /// The row is rescanned only when the greedy action itself decreased;
    /// otherwise the new max and first maximiser follow from the touched
    /// entries alone (they all moved the same way, and the kernel lists them
    /// in ascending order), which gives exactly what a rescan would.
    #[inline]
    pub fn update(&mut self, s: usize, local: usize, target: f32, alpha: f32) {
        let k = self.actions.len();
        let row = &mut self.q[s * k..(s + 1) * k];
        let step = alpha * (target - row[local]);
        let (best, greedy) = (self.best[s], self.greedy[s] as usize);
        let (neighbours, weights) = self.kernel.row(local);
        if !self.kernel.is_nonnegative() {
            // Touched entries move both ways: the max is the old one (if its
            // entry was not touched) or a touched entry, and a rescan is due
            // when the greedy entry was touched.
            let (mut top, mut first, mut hit) = (f32::NEG_INFINITY, usize::MAX, false);
            for (&b, &w) in neighbours.iter().zip(weights) {
                let x = &mut row[b as usize];
                *x += step * w;
                hit |= b as usize == greedy;
                if *x > top {
                    (top, first) = (*x, b as usize);
                }
            }
            if hit {
                let (m, i) = argmax(row);
                self.best[s] = m;
                self.greedy[s] = i as u32;
            } else if top > best || (top == best && first < greedy) {
                self.best[s] = top;
                self.greedy[s] = first as u32;
            }
        } else if step >= 0.0 {
            // Every touched entry rose (or stayed): the max is the old one or
            // a touched entry, and the first maximiser the earlier of the two.
            let (mut top, mut first) = (f32::NEG_INFINITY, usize::MAX);
            for (&b, &w) in neighbours.iter().zip(weights) {
                let x = &mut row[b as usize];
                *x += step * w;
                if *x > top {
                    (top, first) = (*x, b as usize);
                }
            }
            if top > best {
                self.best[s] = top;
                self.greedy[s] = first as u32;
            } else if top == best && first < greedy {
                self.greedy[s] = first as u32;
            }
        } else {
            // Every touched entry fell: only if the greedy one was among them
            // can the max or the first maximiser change.
            let mut hit = false;
            for (&b, &w) in neighbours.iter().zip(weights) {
                row[b as usize] += step * w;
                hit |= b as usize == greedy;
            }
            if hit {
                let (m, i) = argmax(row);
                self.best[s] = m;
                self.greedy[s] = i as u32;
            }
        }
    }

    /// The same update refreshing only the cached max (for tables that are
    /// never acted on, like RTP's perturbed ones). The row is rescanned only
    /// when an entry that held the max decreased and nothing overtook it.
    #[inline]
    pub(crate) fn update_value(&mut self, s: usize, local: usize, target: f32, alpha: f32) {
        let k = self.actions.len();
        let row = &mut self.q[s * k..(s + 1) * k];
        let step = alpha * (target - row[local]);
        let old_best = self.best[s];
        let (neighbours, weights) = self.kernel.row(local);
        let mut held_best = false;
        let mut new_max = f32::NEG_INFINITY;
        for (&b, &w) in neighbours.iter().zip(weights) {
            let x = &mut row[b as usize];
            held_best |= *x == old_best;
            *x += step * w;
            new_max = new_max.max(*x);
        }
        if new_max >= old_best {
            self.best[s] = new_max;
        } else if held_best {
            self.best[s] = max_f32(row);
        }
    }
}

impl ActionValues for QTable {
    type Observation = usize;
    type Cursor = usize;
    type Copies = QStack;

    fn cursor(&self) -> usize {
        0
    }

    fn n_actions(&self) -> usize {
        self.actions.len()
    }

    #[inline]
    fn global(&self, local: usize) -> usize {
        self.actions[local] as usize
    }

    #[inline]
    fn locate(&self, observation: &usize, at: &mut usize) {
        *at = *observation;
    }

    #[inline]
    fn best(&self, at: &usize) -> f32 {
        self.best[*at]
    }

    #[inline]
    fn greedy(&self, at: &usize) -> usize {
        self.greedy[*at] as usize
    }

    /// Every state's cache lives in the table, so `next` needs no refresh.
    #[inline]
    fn learn(&mut self, from: &usize, local: usize, target: f32, alpha: f32, _next: Option<&mut usize>) {
        self.update(*from, local, target, alpha);
    }

    #[inline]
    fn max_value(&self, at: &usize, _scratch: &mut [f32]) -> f32 {
        self.best[*at]
    }

    #[inline]
    fn learn_value(&mut self, from: &usize, local: usize, target: f32, alpha: f32) {
        self.update_value(*from, local, target, alpha);
    }

    fn visit_slots(&self) -> Option<usize> {
        Some(self.n_states * self.actions.len())
    }

    #[inline]
    fn visit_slot(&self, at: &usize, local: usize) -> usize {
        *at * self.actions.len() + local
    }

    fn is_averager(&self) -> bool {
        self.kernel.is_identity()
    }

    fn cells(&self) -> usize {
        self.n_states
    }

    #[inline]
    fn cell(at: &usize) -> usize {
        *at
    }

    fn q_values(&self, observation: &usize, _at: &mut usize) -> Vec<f32> {
        self.row(*observation).to_vec()
    }

    fn greedy_action(&self, observation: &usize, _at: &mut usize) -> usize {
        self.global(argmax(self.row(*observation)).1)
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::learn::ActionCoding;

    /// Under a kernel with weights of both signs an update moves entries
    /// both ways; the cached maximum and greedy action stay exact.
    #[test]
    fn the_cached_maximum_stays_exact_under_weights_of_both_signs() {
        let n = 6;
        let space = ActionSpace::plain((0..n).map(|i| i.to_string()).collect());
        let actions: Vec<usize> = (0..n).collect();
        let mut table = QTable::new(&space, 1, &actions, &ActionCoding::Tabular, 0.0);
        let rows: Vec<Vec<f32>> = (0..n)
            .map(|a| {
                (0..n)
                    .map(|b| {
                        if a == b {
                            1.0
                        } else if (a + b) % 2 == 0 {
                            0.4
                        } else {
                            -0.3
                        }
                    })
                    .collect()
            })
            .collect();
        table.kernel = Kernel::from_dense(&rows);
        assert!(!table.kernel.is_nonnegative());
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
        for step in 0..5000 {
            let local = if rng.random::<f64>() < 0.5 {
                table.greedy[0] as usize
            } else {
                rng.random_range(0..n)
            };
            table.update(0, local, rng.random_range(-5.0f32..5.0), 0.5);
            let (m, i) = argmax(table.row(0));
            assert_eq!((table.best[0], table.greedy[0] as usize), (m, i), "step {step}");
        }
    }
}
