//! Copies of a table that learn from the same transitions with their own
//! targets: RTP's `k` perturbed tables.
//!
//! * [`Separate`]: one table per copy, each updated in turn (any
//!   representation);
//! * [`QStack`]: the copies of a [`QTable`] side by side, the `k` values of
//!   `Q(s, a)` contiguous, so that one transition's updates of all copies
//!   are one vector operation per touched entry. Each copy's row maximum is
//!   kept exactly, as the tables do, with per-block maxima over sixteen
//!   actions and tie counts, so that an entry that held the maximum and fell
//!   costs a rescan only when it held it alone, and then a block and the
//!   block maxima, not the row.
//!
//! Both compute, per copy, the same `f32` operations in the same order as a
//! [`QTable`]'s own update, so the learned values are bit-identical.

use multiversion::multiversion;

use super::{ActionValues, QTable};
use crate::learn::coding::Kernel;

/// `k` copies of a table learning side by side; see the module's text.
pub trait Copies<Q: ActionValues>: Clone {
    /// `k` copies of `table` as it is now.
    fn new(table: &Q, k: usize) -> Self;

    /// Number of copies.
    fn len(&self) -> usize;

    /// Whether there are no copies.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `max_a Q_j(at, a)` of copy `j`, from where `at` sits (as
    /// [`ActionValues::max_value`]; `scratch` holds one row).
    fn max_value(&self, j: usize, at: &Q::Cursor, scratch: &mut [f32]) -> f32;

    /// For every copy `j` whose target `targets[j]` is a number: the
    /// update of [`ActionValues::learn_value`] towards it (NaN: the copy
    /// does not learn from this transition). `targets` may be longer than
    /// the copies (one per lane of copies side by side, NaN beyond them).
    fn learn(&mut self, from: &Q::Cursor, local: usize, targets: &[f32], alpha: f32);

    /// The copies as tables.
    fn into_tables(self) -> Vec<Q>;

    /// For copies kept side by side: how many targets
    /// [`learn`](Self::learn) reads (the copies rounded up to its chunks;
    /// NaN after the copies). `None` for separate tables.
    fn lanes(&self) -> Option<usize> {
        None
    }

    /// For copies kept side by side: `max_a Q_j(at, a)` of every copy.
    fn maxima(&self, at: &Q::Cursor) -> Option<&[f32]> {
        let _ = at;
        None
    }

    /// For copies kept side by side: one transition from `from` to `next`
    /// learned by every copy with the targets of `rule` (one vector pass
    /// for the targets and the updates). `false` (nothing done) where the
    /// copies do not support it.
    fn learn_held(
        &mut self,
        from: &Q::Cursor,
        next: &Q::Cursor,
        local: usize,
        rule: &HeldTargets<'_>,
        alpha: f32,
    ) -> bool {
        let _ = (from, next, local, rule, alpha);
        false
    }
}

/// The targets of copies that bootstrap from held values (RTP's perturbed
/// tables), lane by lane: `reward` if the episode terminated, else
/// `reward + gamma v` with `v` the held value `held_next[j]` if it is a
/// number, else the copy's maximum at the next state; clipped to `clip` if
/// given; and no update at all where `held_from[j]` is a number (the state
/// left is held). The same arithmetic as a table's own update.
#[derive(Debug, Clone, Copy)]
pub struct HeldTargets<'a> {
    /// The transition's reward.
    pub reward: f32,
    /// The discount.
    pub gamma: f32,
    /// Whether the episode terminated (no bootstrap).
    pub terminated: bool,
    /// Clip targets to `[lo, hi]`.
    pub clip: Option<(f32, f32)>,
    /// Per lane, the value held at the state left (NaN: not held).
    pub held_from: &'a [f32],
    /// Per lane, the value held at the next state (NaN: not held).
    pub held_next: &'a [f32],
}

impl HeldTargets<'_> {
    /// The targets of lanes `start..start + W` given the copies' maxima at
    /// the next state; NaN where a copy does not learn. Branch-free, so it
    /// vectorises.
    #[inline(always)]
    fn chunk<const W: usize>(&self, start: usize, best_next: &[f32]) -> [f32; W] {
        let (from, next, best) = (
            &self.held_from[start..start + W],
            &self.held_next[start..start + W],
            &best_next[start..start + W],
        );
        // Without clipping, the bounds are infinite and change nothing.
        let (lo, hi) = self.clip.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        let mut out = [0.0f32; W];
        for j in 0..W {
            let next_value = if next[j].is_nan() { best[j] } else { next[j] };
            let bootstrapped = self.reward + self.gamma * next_value;
            let target = if self.terminated {
                self.reward
            } else {
                bootstrapped
            };
            // `f32::clamp`'s arithmetic, without its check of the bounds
            // (which keeps the loop from vectorising).
            let target = if target < lo { lo } else { target };
            let target = if target > hi { hi } else { target };
            out[j] = if from[j].is_nan() { target } else { f32::NAN };
        }
        out
    }
}

/// Where [`QStack`]'s update takes its targets from.
#[derive(Clone, Copy)]
enum Source<'a> {
    /// One per lane, as given.
    Given(&'a [f32]),
    /// Computed by the rule from the copies' maxima at the next state.
    Held(&'a HeldTargets<'a>, &'a [f32]),
}

impl Source<'_> {
    #[inline(always)]
    fn chunk<const W: usize>(self, start: usize) -> [f32; W] {
        match self {
            Source::Given(targets) => load::<W>(targets, start),
            Source::Held(rule, best_next) => rule.chunk::<W>(start, best_next),
        }
    }
}

/// One table per copy.
#[derive(Debug, Clone)]
pub struct Separate<Q> {
    tables: Vec<Q>,
}

impl<Q: ActionValues> Copies<Q> for Separate<Q> {
    fn new(table: &Q, k: usize) -> Self {
        Self {
            tables: vec![table.clone(); k],
        }
    }

    fn len(&self) -> usize {
        self.tables.len()
    }

    #[inline]
    fn max_value(&self, j: usize, at: &Q::Cursor, scratch: &mut [f32]) -> f32 {
        self.tables[j].max_value(at, scratch)
    }

    #[inline]
    fn learn(&mut self, from: &Q::Cursor, local: usize, targets: &[f32], alpha: f32) {
        for (table, &target) in self.tables.iter_mut().zip(targets) {
            if !target.is_nan() {
                table.learn_value(from, local, target, alpha);
            }
        }
    }

    fn into_tables(self) -> Vec<Q> {
        self.tables
    }
}

/// Actions per block of the block maxima.
const BLOCK: usize = 16;
/// Lanes per entry are the copies rounded up to a multiple of this.
const NARROW: usize = 8;
/// Chunks of sixteen lanes when the lanes allow.
const WIDE: usize = 16;

/// An `f32` buffer whose first element sits on a 64-byte boundary, so
/// that an entry of eight or sixteen lanes never straddles a cache line.
#[derive(Debug)]
struct Aligned {
    data: Vec<f32>,
    start: usize,
    len: usize,
}

impl Aligned {
    fn filled(len: usize, x: f32) -> Self {
        let data = vec![x; len + WIDE];
        let misaligned = (data.as_ptr() as usize % 64) / std::mem::size_of::<f32>();
        let start = (WIDE - misaligned) % WIDE;
        Self { data, start, len }
    }

    #[inline(always)]
    fn as_slice(&self) -> &[f32] {
        &self.data[self.start..self.start + self.len]
    }

    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data[self.start..self.start + self.len]
    }
}

impl Clone for Aligned {
    fn clone(&self) -> Self {
        let mut copy = Self::filled(self.len, 0.0);
        copy.as_mut_slice().copy_from_slice(self.as_slice());
        copy
    }
}

/// The copies of a [`QTable`] side by side: `Q_j(s, a)` at
/// `q[(s * n_actions + a) * lanes + j]` (the copies' values of an entry
/// contiguous and on one cache line for up to sixteen copies; `lanes` is
/// `k` rounded up to a multiple of eight); per copy, state and block of
/// sixteen actions the block's maximum and how many of its entries equal it
/// (`block_max`, `block_ties`, at `(s * n_blocks + b) * lanes + j`); per
/// copy and state the row maximum and how many blocks reach it (`best`,
/// `best_ties`, at `s * lanes + j`). An entry that held a maximum and fell
/// costs a rescan only when it held it alone. Padding lanes never learn.
#[derive(Debug, Clone)]
pub struct QStack {
    /// What every copy shares with the table it was made from.
    template: QTable,
    copies: usize,
    lanes: usize,
    n_actions: usize,
    n_blocks: usize,
    kernel: Kernel,
    q: Aligned,
    block_max: Aligned,
    block_ties: Aligned,
    best: Aligned,
    best_ties: Aligned,
    /// Which compiled form of the update this CPU runs.
    path: Path,
    /// Scratch: the copies' maxima at a transition's next state.
    best_next: Vec<f32>,
}

impl QStack {
    /// `k` copies of `table`.
    pub fn new(table: &QTable, k: usize) -> Self {
        let lanes = k.div_ceil(NARROW).max(1) * NARROW;
        let (n_states, n_actions) = (table.n_states(), table.n_actions());
        let n_blocks = n_actions.div_ceil(BLOCK);
        let mut q = Aligned::filled(n_states * n_actions * lanes, 0.0);
        let mut block_max = Aligned::filled(n_states * n_blocks * lanes, 0.0);
        let mut block_ties = Aligned::filled(n_states * n_blocks * lanes, 0.0);
        let mut best = Aligned::filled(n_states * lanes, 0.0);
        let mut best_ties = Aligned::filled(n_states * lanes, 0.0);
        for s in 0..n_states {
            let row = table.row(s);
            for (a, &x) in row.iter().enumerate() {
                q.as_mut_slice()[(s * n_actions + a) * lanes..][..lanes].fill(x);
            }
            let maxima: Vec<(f32, f32)> = row.chunks(BLOCK).map(ties_max).collect();
            for (b, &(m, ties)) in maxima.iter().enumerate() {
                block_max.as_mut_slice()[(s * n_blocks + b) * lanes..][..lanes].fill(m);
                block_ties.as_mut_slice()[(s * n_blocks + b) * lanes..][..lanes].fill(ties);
            }
            // The table's cached maximum (its row maximum).
            let top = table.best(s);
            let ties = maxima.iter().filter(|&&(m, _)| m == top).count() as f32;
            best.as_mut_slice()[s * lanes..][..lanes].fill(top);
            best_ties.as_mut_slice()[s * lanes..][..lanes].fill(ties);
        }
        Self {
            template: table.clone(),
            copies: k,
            lanes,
            n_actions,
            n_blocks,
            kernel: table.kernel().clone(),
            q,
            block_max,
            block_ties,
            best,
            best_ties,
            path: Path::detect(),
            best_next: vec![0.0; lanes],
        }
    }

    /// Lanes per entry: the copies rounded up to a multiple of eight (the
    /// number of targets [`update`](Self::update) reads).
    pub fn lanes(&self) -> usize {
        self.lanes
    }

    /// `max_a Q_j(s, a)` of copy `j`.
    #[inline]
    pub fn best(&self, j: usize, s: usize) -> f32 {
        self.best.as_slice()[s * self.lanes + j]
    }

    /// `max_a Q_j(s, a)` of every copy (and the padding lanes).
    #[inline]
    pub(crate) fn bests(&self, s: usize) -> &[f32] {
        &self.best.as_slice()[s * self.lanes..(s + 1) * self.lanes]
    }

    /// `Q_j(s, ·)` of copy `j`.
    pub fn row(&self, j: usize, s: usize) -> Vec<f32> {
        let q = self.q.as_slice();
        (0..self.n_actions)
            .map(|a| q[(s * self.n_actions + a) * self.lanes + j])
            .collect()
    }

    /// For every copy `j` whose target `targets[j]` is a number:
    /// `Q_j(s, local) <- Q_j(s, local) + alpha (targets[j] - Q_j(s, local))`
    /// through the tile kernel, keeping the maxima exact. `targets` has one
    /// entry per lane, NaN for the copies that skip this transition and for
    /// the padding lanes.
    #[inline(always)]
    pub fn update(&mut self, s: usize, local: usize, targets: &[f32], alpha: f32) {
        assert!(targets.len() >= self.lanes, "one target per lane");
        self.update_from(s, local, Source::Given(targets), alpha);
    }

    /// The same with the targets of `rule` for a transition from `s` to
    /// `next` (`rule`'s slices have one entry per lane), computed in the same
    /// vector pass.
    #[inline(always)]
    pub(crate) fn update_held(
        &mut self,
        s: usize,
        next: usize,
        local: usize,
        rule: &HeldTargets<'_>,
        alpha: f32,
    ) {
        let lanes = self.lanes;
        assert!(
            rule.held_from.len() >= lanes && rule.held_next.len() >= lanes,
            "a held value per lane"
        );
        // (A copy: `s` and `next` may be the same state.)
        self.best_next
            .copy_from_slice(&self.best.as_slice()[next * lanes..(next + 1) * lanes]);
        let best_next = std::mem::take(&mut self.best_next);
        self.update_from(s, local, Source::Held(rule, &best_next), alpha);
        self.best_next = best_next;
    }

    #[inline(always)]
    fn update_from(&mut self, s: usize, local: usize, source: Source<'_>, alpha: f32) {
        let (lanes, n_actions, n_blocks) = (self.lanes, self.n_actions, self.n_blocks);
        let (neighbours, weights) = self.kernel.row(local);
        let mut state = StateLanes {
            q: &mut self.q.as_mut_slice()[s * n_actions * lanes..(s + 1) * n_actions * lanes],
            block_max: &mut self.block_max.as_mut_slice()[s * n_blocks * lanes..(s + 1) * n_blocks * lanes],
            block_ties: &mut self.block_ties.as_mut_slice()[s * n_blocks * lanes..(s + 1) * n_blocks * lanes],
            best: &mut self.best.as_mut_slice()[s * lanes..(s + 1) * lanes],
            best_ties: &mut self.best_ties.as_mut_slice()[s * lanes..(s + 1) * lanes],
            lanes,
            n_actions,
            n_blocks,
            offset: 0,
        };
        match self.path {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX-512F and AVX-512VL (`Path::detect`).
            Path::Avx512 => unsafe { update_avx512(&mut state, local, neighbours, weights, source, alpha) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX2 (`Path::detect`).
            Path::Avx2 if lanes.is_multiple_of(WIDE) => unsafe {
                avx2::update(&mut state, local, neighbours, weights, source, alpha)
            },
            _ => update_portable(&mut state, local, neighbours, weights, source, alpha),
        }
    }
}

/// The compiled forms of [`QStack::update`]; each computes the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    /// Sixteen lanes in one AVX-512 register.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// Sixteen lanes in two AVX2 registers, written out (where the lanes
    /// come in sixteens; the portable form otherwise).
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Lane arrays the compiler vectorises.
    Portable,
}

impl Path {
    /// The fastest form this CPU runs.
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                return Path::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Path::Avx2;
            }
        }
        Path::Portable
    }
}

/// [`QStack::update`] with AVX-512, where sixteen `f32` lanes are one
/// register. (`multiversion` skips AVX-512 on CPUs that slow down under it,
/// like this project's Xeon; measured here, it pays.)
///
/// # Safety
/// The CPU must support AVX-512F and AVX-512VL.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl")]
unsafe fn update_avx512(
    state: &mut StateLanes<'_>,
    local: usize,
    neighbours: &[u32],
    weights: &[f32],
    source: Source<'_>,
    alpha: f32,
) {
    if state.lanes.is_multiple_of(WIDE) {
        update_chunks::<WIDE>(state, local, neighbours, weights, source, alpha);
    } else {
        update_chunks::<NARROW>(state, local, neighbours, weights, source, alpha);
    }
}

/// [`QStack::update`] elsewhere: without AVX-512, and with AVX2 only where
/// the lanes do not come in sixteens (compiled for AVX2 where the CPU has it).
#[multiversion(targets("x86_64+avx2", "x86_64+avx"))]
fn update_portable(
    state: &mut StateLanes<'_>,
    local: usize,
    neighbours: &[u32],
    weights: &[f32],
    source: Source<'_>,
    alpha: f32,
) {
    if state.lanes.is_multiple_of(WIDE) {
        update_chunks::<WIDE>(state, local, neighbours, weights, source, alpha);
    } else {
        update_chunks::<NARROW>(state, local, neighbours, weights, source, alpha);
    }
}

/// [`QStack::update`] chunk by chunk of `W` lanes.
#[inline(always)]
fn update_chunks<const W: usize>(
    state: &mut StateLanes<'_>,
    local: usize,
    neighbours: &[u32],
    weights: &[f32],
    source: Source<'_>,
    alpha: f32,
) {
    for chunk in 0..state.lanes / W {
        let target = source.chunk::<W>(chunk * W);
        if target.iter().any(|t| !t.is_nan()) {
            state.offset = chunk * W;
            update_lanes::<W>(state, local, neighbours, weights, &target, alpha);
        }
    }
}

/// The maximum of `xs` and how many entries equal it.
fn ties_max(xs: &[f32]) -> (f32, f32) {
    let m = xs
        .iter()
        .fold(f32::NEG_INFINITY, |m, &x| if x > m { x } else { m });
    (m, xs.iter().filter(|&&x| x == m).count() as f32)
}

/// One state's entries of a [`QStack`], at one chunk of lanes.
struct StateLanes<'a> {
    q: &'a mut [f32],
    block_max: &'a mut [f32],
    block_ties: &'a mut [f32],
    best: &'a mut [f32],
    best_ties: &'a mut [f32],
    /// Lanes per entry: the stride of every array.
    lanes: usize,
    n_actions: usize,
    n_blocks: usize,
    offset: usize,
}

impl StateLanes<'_> {
    #[inline(always)]
    fn at(&self, i: usize) -> usize {
        i * self.lanes + self.offset
    }
}

#[inline(always)]
fn load<const W: usize>(xs: &[f32], at: usize) -> [f32; W] {
    let mut out = [0.0f32; W];
    out.copy_from_slice(&xs[at..at + W]);
    out
}

#[inline(always)]
fn store<const W: usize>(xs: &mut [f32], at: usize, value: &[f32; W]) {
    xs[at..at + W].copy_from_slice(value);
}

/// Folds `x` into a maximum with its tie count, lane by lane: `x` above
/// the maximum replaces it (one tie), `x` equal to it adds a tie.
#[inline(always)]
fn add_tie<const W: usize>(max: &mut [f32; W], ties: &mut [f32; W], x: &[f32; W]) {
    for j in 0..W {
        let tie = if x[j] == max[j] { ties[j] + 1.0 } else { ties[j] };
        ties[j] = if x[j] > max[j] { 1.0 } else { tie };
        max[j] = if x[j] > max[j] { x[j] } else { max[j] };
    }
}

/// Takes `x` out of the ties of `max` if it is one of them.
#[inline(always)]
fn remove_tie<const W: usize>(max: &[f32; W], ties: &mut [f32; W], x: &[f32; W]) {
    for j in 0..W {
        ties[j] -= if x[j] == max[j] { 1.0 } else { 0.0 };
    }
}

#[inline(always)]
fn lane_max<const W: usize>(a: [f32; W], b: &[f32; W]) -> [f32; W] {
    let mut out = a;
    for j in 0..W {
        out[j] = if b[j] > a[j] { b[j] } else { a[j] };
    }
    out
}

/// The maximum and tie count of the lane vectors at `xs[at(i)]`, `i < n`:
/// the maximum over four independent accumulators, then the count.
#[inline(always)]
fn rescan<const W: usize>(n: usize, at: impl Fn(usize) -> usize, xs: &[f32]) -> ([f32; W], [f32; W]) {
    let neg = [f32::NEG_INFINITY; W];
    let (mut m0, mut m1, mut m2, mut m3) = (neg, neg, neg, neg);
    let mut i = 0;
    while i + 4 <= n {
        m0 = lane_max(m0, &load(xs, at(i)));
        m1 = lane_max(m1, &load(xs, at(i + 1)));
        m2 = lane_max(m2, &load(xs, at(i + 2)));
        m3 = lane_max(m3, &load(xs, at(i + 3)));
        i += 4;
    }
    while i < n {
        m0 = lane_max(m0, &load(xs, at(i)));
        i += 1;
    }
    let max = lane_max(lane_max(m0, &m1), &lane_max(m2, &m3));
    let count = |c: &mut [f32; W], x: [f32; W]| {
        for j in 0..W {
            c[j] += if x[j] == max[j] { 1.0 } else { 0.0 };
        }
    };
    let (mut c0, mut c1) = ([0.0f32; W], [0.0f32; W]);
    let mut i = 0;
    while i + 2 <= n {
        count(&mut c0, load(xs, at(i)));
        count(&mut c1, load(xs, at(i + 1)));
        i += 2;
    }
    if i < n {
        count(&mut c0, load(xs, at(i)));
    }
    for j in 0..W {
        c0[j] += c1[j];
    }
    (max, c0)
}

/// Whether a lane has no ties left.
#[inline(always)]
fn any_zero<const W: usize>(ties: &[f32; W]) -> bool {
    ties.iter().fold(false, |z, &t| z | (t == 0.0))
}

/// The update of one chunk of lanes (see [`QStack::update`]): per lane the
/// operations of [`QTable::update_value`], `step = alpha * (target -
/// Q(local))` and `Q(b) += step * w` for each neighbour `b`; each touched
/// entry leaves its block's ties if it held the maximum and joins (or
/// replaces) them with its new value; a block left without ties is
/// rescanned, and its change passed on to the row maximum the same way.
#[inline(always)]
fn update_lanes<const W: usize>(
    at: &mut StateLanes<'_>,
    local: usize,
    neighbours: &[u32],
    weights: &[f32],
    target: &[f32; W],
    alpha: f32,
) {
    let here = load::<W>(at.q, at.at(local));
    let mut step = [0.0f32; W];
    for j in 0..W {
        step[j] = alpha * (target[j] - here[j]);
    }
    let mut best = load::<W>(at.best, at.offset);
    let mut best_ties = load::<W>(at.best_ties, at.offset);
    let mut i = 0;
    while i < neighbours.len() {
        // The touched entries of one block (the kernel lists them ascending).
        let block = neighbours[i] as usize / BLOCK;
        let block_at = at.at(block);
        let old_max = load::<W>(at.block_max, block_at);
        let (mut max, mut ties) = (old_max, load::<W>(at.block_ties, block_at));
        while i < neighbours.len() && neighbours[i] as usize / BLOCK == block {
            let (b, w) = (neighbours[i] as usize, weights[i]);
            let entry = at.at(b);
            let old = load::<W>(at.q, entry);
            // A lane that skips this transition (NaN target) keeps its value.
            let mut new = old;
            for j in 0..W {
                new[j] = if target[j].is_nan() {
                    old[j]
                } else {
                    old[j] + step[j] * w
                };
            }
            store(at.q, entry, &new);
            remove_tie(&max, &mut ties, &old);
            add_tie(&mut max, &mut ties, &new);
            i += 1;
        }
        if any_zero(&ties) {
            // A block whose maximum lost its last holder: rescan it.
            let start = block * BLOCK;
            let end = (start + BLOCK).min(at.n_actions);
            (max, ties) = rescan(end - start, |a| at.at(start + a), at.q);
        }
        store(at.block_max, block_at, &max);
        store(at.block_ties, block_at, &ties);
        // The same for the row maximum, over the blocks.
        remove_tie(&best, &mut best_ties, &old_max);
        add_tie(&mut best, &mut best_ties, &max);
    }
    if any_zero(&best_ties) {
        let n_blocks = at.n_blocks;
        (best, best_ties) = rescan(n_blocks, |b| at.at(b), at.block_max);
    }
    store(at.best, at.offset, &best);
    store(at.best_ties, at.offset, &best_ties);
}

/// [`QStack::update`] written out for AVX2, for lanes in sixteens: each lane
/// vector is two 8-lane registers, and every operation is the portable
/// form's, in the same order (a maximum as `if b > a { b } else { a }`, the
/// counts as adds of 0 and 1), so the bits are the same.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::{
        __m256, _CMP_EQ_OQ, _CMP_GT_OQ, _CMP_LT_OQ, _CMP_ORD_Q, _CMP_UNORD_Q, _mm256_add_ps, _mm256_and_ps,
        _mm256_blendv_ps, _mm256_cmp_ps, _mm256_loadu_ps, _mm256_max_ps, _mm256_movemask_ps, _mm256_mul_ps,
        _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps,
    };

    use super::{BLOCK, Source, StateLanes, WIDE};

    /// Sixteen lanes as two registers.
    pub(super) type V = [__m256; 2];

    /// The sixteen lanes at `xs[i..]`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load(xs: &[f32], i: usize) -> V {
        let x: &[f32; WIDE] = xs[i..i + WIDE].try_into().expect("sixteen lanes");
        // SAFETY: each load reads 8 floats inside the 16 of `x`.
        unsafe { [_mm256_loadu_ps(x.as_ptr()), _mm256_loadu_ps(x.as_ptr().add(8))] }
    }

    /// Writes `v` to `xs[i..i + 16]`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn store(xs: &mut [f32], i: usize, v: V) {
        let x: &mut [f32; WIDE] = (&mut xs[i..i + WIDE]).try_into().expect("sixteen lanes");
        // SAFETY: each store writes 8 floats inside the 16 of `x`.
        unsafe {
            _mm256_storeu_ps(x.as_mut_ptr(), v[0]);
            _mm256_storeu_ps(x.as_mut_ptr().add(8), v[1]);
        }
    }

    /// `if b > a { b } else { a }` lane by lane: MAXPS returns its second
    /// operand unless the first is greater.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn lane_max(a: V, b: V) -> V {
        [0, 1].map(|h| _mm256_max_ps(b[h], a[h]))
    }

    /// 1 where `x == m`, else 0.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn equal_ones(x: V, m: V) -> V {
        [0, 1].map(|h| _mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(x[h], m[h]), _mm256_set1_ps(1.0)))
    }

    /// `x` taken out of the ties of `max` if it is one of them.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn remove_tie(max: V, ties: V, x: V) -> V {
        let ones = equal_ones(x, max);
        [0, 1].map(|h| _mm256_sub_ps(ties[h], ones[h]))
    }

    /// `x` folded into `max` and its ties: above it replaces it (one tie),
    /// equal to it adds a tie.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn add_tie(max: V, ties: V, x: V) -> (V, V) {
        let ones = equal_ones(x, max);
        let above = [0, 1].map(|h| _mm256_cmp_ps::<_CMP_GT_OQ>(x[h], max[h]));
        (
            [0, 1].map(|h| _mm256_blendv_ps(max[h], x[h], above[h])),
            [0, 1].map(|h| _mm256_blendv_ps(_mm256_add_ps(ties[h], ones[h]), _mm256_set1_ps(1.0), above[h])),
        )
    }

    /// Whether a lane has no ties left.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn any_zero(ties: V) -> bool {
        let zero = _mm256_setzero_ps();
        (_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(ties[0], zero))
            | _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(ties[1], zero)))
            != 0
    }

    /// The maximum and tie count of the lane vectors of entries `first..first
    /// + n` (stride `lanes`, from lane `offset`): the maximum over four
    /// accumulators, then the count in two, as the portable `rescan`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn rescan(n: usize, first: usize, lanes: usize, offset: usize, xs: &[f32]) -> (V, V) {
        let at = |i: usize| (first + i) * lanes + offset;
        let neg = [_mm256_set1_ps(f32::NEG_INFINITY); 2];
        let mut m = [neg; 4];
        let mut i = 0;
        while i + 4 <= n {
            for (r, acc) in m.iter_mut().enumerate() {
                *acc = lane_max(*acc, load(xs, at(i + r)));
            }
            i += 4;
        }
        while i < n {
            m[0] = lane_max(m[0], load(xs, at(i)));
            i += 1;
        }
        let max = lane_max(lane_max(m[0], m[1]), lane_max(m[2], m[3]));
        let (mut c0, mut c1) = ([_mm256_setzero_ps(); 2], [_mm256_setzero_ps(); 2]);
        let mut i = 0;
        while i + 2 <= n {
            let (x0, x1) = (
                equal_ones(load(xs, at(i)), max),
                equal_ones(load(xs, at(i + 1)), max),
            );
            c0 = [0, 1].map(|h| _mm256_add_ps(c0[h], x0[h]));
            c1 = [0, 1].map(|h| _mm256_add_ps(c1[h], x1[h]));
            i += 2;
        }
        if i < n {
            let x0 = equal_ones(load(xs, at(i)), max);
            c0 = [0, 1].map(|h| _mm256_add_ps(c0[h], x0[h]));
        }
        (max, [0, 1].map(|h| _mm256_add_ps(c0[h], c1[h])))
    }

    /// [`QStack::update`](super::QStack::update) chunk by chunk of sixteen
    /// lanes (the portable `update_chunks` and `update_lanes`).
    #[target_feature(enable = "avx2")]
    pub(super) fn update(
        at: &mut StateLanes<'_>,
        local: usize,
        neighbours: &[u32],
        weights: &[f32],
        source: Source<'_>,
        alpha: f32,
    ) {
        for chunk in 0..at.lanes / WIDE {
            let target = targets(source, chunk * WIDE);
            let learns =
                [0, 1].map(|h| _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_ORD_Q>(target[h], target[h])));
            if learns != [0, 0] {
                at.offset = chunk * WIDE;
                update_lanes(at, local, neighbours, weights, target, alpha);
            }
        }
    }

    /// The targets of lanes `start..start + 16`, as the portable
    /// `Source::chunk` computes them (`HeldTargets::chunk`'s selects, in
    /// its order).
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn targets(source: Source<'_>, start: usize) -> V {
        let (rule, best_next) = match source {
            Source::Given(targets) => return load(targets, start),
            Source::Held(rule, best_next) => (rule, best_next),
        };
        let (from, next, best) = (
            load(rule.held_from, start),
            load(rule.held_next, start),
            load(best_next, start),
        );
        let (lo, hi) = rule.clip.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
        let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
        let (reward, gamma) = (_mm256_set1_ps(rule.reward), _mm256_set1_ps(rule.gamma));
        [0, 1].map(|h| {
            let unheld = |x: __m256| _mm256_cmp_ps::<_CMP_UNORD_Q>(x, x);
            let next_value = _mm256_blendv_ps(next[h], best[h], unheld(next[h]));
            let target = if rule.terminated {
                reward
            } else {
                _mm256_add_ps(reward, _mm256_mul_ps(gamma, next_value))
            };
            let target = _mm256_blendv_ps(target, lo, _mm256_cmp_ps::<_CMP_LT_OQ>(target, lo));
            let target = _mm256_blendv_ps(target, hi, _mm256_cmp_ps::<_CMP_GT_OQ>(target, hi));
            _mm256_blendv_ps(_mm256_set1_ps(f32::NAN), target, unheld(from[h]))
        })
    }

    /// The portable `update_lanes` for one chunk of sixteen lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn update_lanes(
        at: &mut StateLanes<'_>,
        local: usize,
        neighbours: &[u32],
        weights: &[f32],
        target: V,
        alpha: f32,
    ) {
        let skip = [0, 1].map(|h| _mm256_cmp_ps::<_CMP_UNORD_Q>(target[h], target[h]));
        let here = load(at.q, at.at(local));
        let alpha = _mm256_set1_ps(alpha);
        let step = [0, 1].map(|h| _mm256_mul_ps(alpha, _mm256_sub_ps(target[h], here[h])));
        let mut best = load(at.best, at.offset);
        let mut best_ties = load(at.best_ties, at.offset);
        let mut i = 0;
        while i < neighbours.len() {
            // The touched entries of one block (the kernel lists them ascending).
            let block = neighbours[i] as usize / BLOCK;
            let block_at = at.at(block);
            let old_max = load(at.block_max, block_at);
            let (mut max, mut ties) = (old_max, load(at.block_ties, block_at));
            while i < neighbours.len() && neighbours[i] as usize / BLOCK == block {
                let (b, w) = (neighbours[i] as usize, _mm256_set1_ps(weights[i]));
                let entry = at.at(b);
                let old = load(at.q, entry);
                // A lane that skips this transition (NaN target) keeps its value.
                let moved = [0, 1].map(|h| _mm256_add_ps(old[h], _mm256_mul_ps(step[h], w)));
                let new = [0, 1].map(|h| _mm256_blendv_ps(moved[h], old[h], skip[h]));
                store(at.q, entry, new);
                ties = remove_tie(max, ties, old);
                (max, ties) = add_tie(max, ties, new);
                i += 1;
            }
            if any_zero(ties) {
                // A block whose maximum lost its last holder: rescan it.
                let start = block * BLOCK;
                let end = (start + BLOCK).min(at.n_actions);
                (max, ties) = rescan(end - start, start, at.lanes, at.offset, at.q);
            }
            store(at.block_max, block_at, max);
            store(at.block_ties, block_at, ties);
            // The same for the row maximum, over the blocks.
            best_ties = remove_tie(best, best_ties, old_max);
            (best, best_ties) = add_tie(best, best_ties, max);
        }
        if any_zero(best_ties) {
            (best, best_ties) = rescan(at.n_blocks, 0, at.lanes, at.offset, at.block_max);
        }
        store(at.best, at.offset, best);
        store(at.best_ties, at.offset, best_ties);
    }
}

impl Copies<QTable> for QStack {
    fn new(table: &QTable, k: usize) -> Self {
        QStack::new(table, k)
    }

    fn len(&self) -> usize {
        self.copies
    }

    #[inline]
    fn max_value(&self, j: usize, at: &usize, _scratch: &mut [f32]) -> f32 {
        self.best(j, *at)
    }

    #[inline]
    fn learn(&mut self, from: &usize, local: usize, targets: &[f32], alpha: f32) {
        self.update(*from, local, targets, alpha);
    }

    fn lanes(&self) -> Option<usize> {
        Some(self.lanes)
    }

    #[inline]
    fn maxima(&self, at: &usize) -> Option<&[f32]> {
        Some(self.bests(*at))
    }

    #[inline]
    fn learn_held(
        &mut self,
        from: &usize,
        next: &usize,
        local: usize,
        rule: &HeldTargets<'_>,
        alpha: f32,
    ) -> bool {
        self.update_held(*from, *next, local, rule, alpha);
        true
    }

    fn into_tables(self) -> Vec<QTable> {
        (0..self.copies)
            .map(|j| {
                let mut table = self.template.clone();
                let n_states = table.n_states();
                let q: Vec<f32> = (0..n_states * self.n_actions)
                    .map(|i| self.q.as_slice()[i * self.lanes + j])
                    .collect();
                let best: Vec<f32> = (0..n_states).map(|s| self.best(j, s)).collect();
                table.set_values(q, best);
                table
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::gridworld::GridWorld;
    use crate::learn::ActionCoding;

    /// The AVX2 targets of held values are the portable ones, bit for bit:
    /// held and unheld states at both ends, clipped or not, terminated or
    /// not.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_targets_are_the_portable_ones() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(8);
        let held = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| -> Vec<f32> {
            (0..2 * WIDE)
                .map(|_| {
                    if rng.random::<f64>() < 0.5 {
                        f32::NAN
                    } else {
                        rng.random_range(-12.0f32..11.0)
                    }
                })
                .collect()
        };
        for trial in 0..200 {
            let (from, next) = (held(&mut rng), held(&mut rng));
            let best: Vec<f32> = (0..2 * WIDE).map(|_| rng.random_range(-12.0f32..11.0)).collect();
            let rule = HeldTargets {
                reward: rng.random_range(-1.0f32..0.0),
                gamma: 0.95,
                terminated: trial % 3 == 0,
                clip: (trial % 2 == 0).then_some((-5.0, 3.0)),
                held_from: &from,
                held_next: &next,
            };
            for start in [0, WIDE] {
                // SAFETY: the CPU has AVX2 (checked above).
                let v = unsafe { avx2::targets(Source::Held(&rule, &best), start) };
                let mut got = [0.0f32; WIDE];
                // SAFETY: each store writes 8 floats inside the 16 of `got`.
                unsafe {
                    std::arch::x86_64::_mm256_storeu_ps(got.as_mut_ptr(), v[0]);
                    std::arch::x86_64::_mm256_storeu_ps(got.as_mut_ptr().add(8), v[1]);
                }
                let want = rule.chunk::<WIDE>(start, &best);
                let bits = |x: &[f32]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "trial {trial}, lanes from {start}");
            }
        }
    }

    /// The compiled forms of the update this CPU can run.
    fn paths() -> Vec<Path> {
        let mut paths = vec![Path::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                paths.push(Path::Avx2);
            }
            if Path::detect() == Path::Avx512 {
                paths.push(Path::Avx512);
            }
        }
        paths
    }

    /// A stack and separate tables driven by the same random updates hold
    /// the same bits at every step, whatever the kernel, the number of
    /// copies, the pattern of skipped copies and the compiled form of the
    /// update (every one this CPU runs).
    #[test]
    fn a_stack_learns_exactly_what_separate_tables_learn() {
        for path in paths() {
            a_stack_learns_exactly_what_separate_tables_learn_by(path);
        }
    }

    fn a_stack_learns_exactly_what_separate_tables_learn_by(path: Path) {
        let space = GridWorld::default().action_space();
        let codings = [
            ActionCoding::Tabular,
            ActionCoding::TileCoded {
                tilings: 8,
                tile_width: 0.08,
            },
            ActionCoding::TileCoded {
                tilings: 3,
                tile_width: 0.2,
            },
            // Weights of both signs: touched entries rise and fall together.
            ActionCoding::Polynomial { degree: 2 },
        ];
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        for coding in codings {
            for (k, subset) in [(10, false), (1, false), (17, true), (8, true)] {
                let actions: Vec<usize> = if subset {
                    (0..space.len()).filter(|a| a % 3 != 1).collect()
                } else {
                    (0..space.len()).collect()
                };
                let n_states = 7;
                let table = QTable::new(&space, n_states, &actions, &coding, 10.0);
                let mut stack = QStack::new(&table, k);
                stack.path = path;
                let mut separate = Separate::new(&table, k);
                let mut scratch = vec![0.0; actions.len()];
                for step in 0..20_000 {
                    let s = rng.random_range(0..n_states);
                    // Mostly the current best action of copy 0 (so maxima fall).
                    let local = if rng.random::<f64>() < 0.5 {
                        let row = separate.tables[0].row(s);
                        row.iter().position(|&x| x == separate.tables[0].best(s)).unwrap()
                    } else {
                        rng.random_range(0..actions.len())
                    };
                    let mut targets: Vec<f32> = (0..stack.lanes())
                        .map(|j| {
                            let skip = j >= k || rng.random::<f64>() < 0.1;
                            if skip {
                                f32::NAN
                            } else {
                                rng.random_range(-12.0f32..11.0)
                            }
                        })
                        .collect();
                    let alpha = rng.random_range(0.01f32..1.0);
                    stack.learn(&s, local, &targets, alpha);
                    targets.truncate(k);
                    separate.learn(&s, local, &targets, alpha);
                    for j in 0..k {
                        let t = &separate.tables[j];
                        assert_eq!(
                            stack.max_value(j, &s, &mut scratch).to_bits(),
                            t.best(s).to_bits(),
                            "{path:?}, {coding:?}, k {k}, step {step}, copy {j}"
                        );
                    }
                }
                let tables = stack.into_tables();
                for (j, (a, b)) in tables.iter().zip(separate.into_tables()).enumerate() {
                    for s in 0..n_states {
                        let bits = |row: &[f32]| row.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(
                            bits(a.row(s)),
                            bits(b.row(s)),
                            "{path:?}, {coding:?}, k {k}, copy {j}, state {s}"
                        );
                        assert_eq!(a.best(s).to_bits(), b.best(s).to_bits());
                        assert_eq!(a.greedy_local(s), b.greedy_local(s));
                    }
                }
            }
        }
    }
}
