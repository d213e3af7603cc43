//! Value representations: how a learner stores `Q(s, ·)` over the action
//! set in use.
//!
//! * [`QTable`]: one row per state of a `Discrete` observation space, the
//!   row tabular or tile-coded over the action parameter ([`ActionCoding`]);
//! * [`TiledQ`]: tile coding over a `Box` observation (Sutton's `tiles3`),
//!   crossed with the same coding over the action parameter.
//!
//! * [`Readmit`]: two tables of one representation acting as one, the
//!   transferred set's and the excluded actions' (re-admission).
//!
//! All implement [`ActionValues`], the one interface the generic
//! [`QLearner`](super::QLearner) and RTP's perturbed tables use. A
//! [`ActionValues::Cursor`] is where an observation sits in the
//! representation (a state index; the active tiles and their summed row),
//! computed once per step and shared by every table of the same shape, so
//! the `k` perturbed tables of RTP never recompute the tiles.
//!
//! [`ActionCoding`]: super::ActionCoding

mod copies;
mod readmit;
mod table;
mod tiled;

use multiversion::multiversion;

pub use crate::env::ActiveFeatures;
pub use copies::{Copies, HeldTargets, QStack, Separate};
pub use readmit::Readmit;
pub use table::QTable;
pub use tiled::{Greedy, MAX_TILINGS, StateTiles, StateTiling, TileCursor, TiledQ, Tiler};

/// `Q(s, ·)` over an action set, as the learner and RTP's perturbed tables
/// read and update it.
pub trait ActionValues: Clone {
    /// The observations the representation reads.
    type Observation;
    /// Where an observation sits in the representation, with whatever the
    /// learner caches there (e.g. the summed row of a tile-coded table).
    type Cursor;
    /// How `k` copies of the table learn side by side (RTP's perturbed
    /// tables): [`QStack`] for a [`QTable`], [`Separate`] tables otherwise.
    type Copies: Copies<Self>;

    /// A cursor (scratch space) for this table.
    fn cursor(&self) -> Self::Cursor;

    /// Number of actions in use.
    fn n_actions(&self) -> usize;

    /// The global action index of local action `local`.
    fn global(&self, local: usize) -> usize;

    /// Places `at` on `observation` and caches its row's maximum and greedy
    /// action.
    fn locate(&self, observation: &Self::Observation, at: &mut Self::Cursor);

    /// `max_a Q(at, a)` as cached by [`locate`](Self::locate) or the last
    /// [`learn`](Self::learn).
    fn best(&self, at: &Self::Cursor) -> f32;

    /// The greedy local action at `at` (the first maximiser), as cached.
    fn greedy(&self, at: &Self::Cursor) -> usize;

    /// `Q(from, local) <- Q(from, local) + alpha (target - Q(from, local))`
    /// (through the representation's generalisation), refreshing the cache of
    /// `next` (the cursor the learner acts from next) if the update moved it.
    fn learn(
        &mut self,
        from: &Self::Cursor,
        local: usize,
        target: f32,
        alpha: f32,
        next: Option<&mut Self::Cursor>,
    );

    /// `max_a Q(at, a)` from the table itself, reading only where `at` sits
    /// (not its cache): for a table that learns from another's cursors, as
    /// RTP's perturbed tables do. `scratch` holds one row.
    fn max_value(&self, at: &Self::Cursor, scratch: &mut [f32]) -> f32;

    /// The same update as [`learn`](Self::learn) for a table that is never
    /// acted on (no greedy action kept), from where `from` sits.
    fn learn_value(&mut self, from: &Self::Cursor, local: usize, target: f32, alpha: f32);

    /// `Q(observation, ·)` over the set in use (for inspection and greedy
    /// policies; `at` is scratch).
    fn q_values(&self, observation: &Self::Observation, at: &mut Self::Cursor) -> Vec<f32>;

    /// How many state-action pairs the representation tells apart, for
    /// step sizes by visit count: `Some` for a table over discrete states,
    /// `None` (the default) where states are generalised over.
    fn visit_slots(&self) -> Option<usize> {
        None
    }

    /// The pair of `at` and local action `local`, in `0..visit_slots()`
    /// (only called when [`visit_slots`](Self::visit_slots) is `Some`).
    #[inline]
    fn visit_slot(&self, at: &Self::Cursor, local: usize) -> usize {
        let _ = (at, local);
        0
    }

    /// Whether every `Q(s, a)` is a convex combination of its targets and
    /// its initial value (a table, or one tiling, with no generalisation
    /// over actions): Q-learning then stays within the range of its
    /// targets, on- or off-policy. RTP clips the perturbed tables' targets
    /// into `[v_min, v_max]` for any other representation, where
    /// off-policy learning can diverge.
    fn is_averager(&self) -> bool;

    /// How many cells the representation divides the observations into,
    /// for counting which actions were tried where: a table's states, the
    /// tiles of a tile coding's first tiling.
    fn cells(&self) -> usize;

    /// The cell `at` sits in, in `0..cells()`.
    fn cell(at: &Self::Cursor) -> usize;

    /// The greedy global action at `observation`, from the table itself;
    /// ties go to the lowest action index.
    fn greedy_action(&self, observation: &Self::Observation, at: &mut Self::Cursor) -> usize {
        let row = self.q_values(observation, at);
        self.global(argmax(&row).1)
    }
}

/// The maximum and the first index holding it (`(-inf, 0)` for an empty
/// row). Max is exact, so every target computes the same result (up to the
/// sign of a zero maximum, which no comparison can see).
///
/// With AVX2 (and not AVX-512): one pass, sixteen lanes each keeping its
/// maximum and the first index holding it. Elsewhere: the vectorised maximum, then
/// the first entry equal to it.
#[inline]
pub fn argmax(row: &[f32]) -> (f32, usize) {
    #[cfg(target_arch = "x86_64")]
    if !std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { argmax_avx2(row) };
    }
    let m = max_f32(row);
    (m, first_equal(row, m))
}

/// [`argmax`] in one pass with AVX2: two 8-lane maxima with, per lane, the
/// index where it was first reached (an entry replaces a lane's maximum only
/// when strictly greater, so the earliest of equal entries stays); the
/// first index of the row's maximum is the least such index among the lanes
/// holding it, or the first equal entry of the tail.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn argmax_avx2(row: &[f32]) -> (f32, usize) {
    use std::arch::x86_64::{
        _CMP_EQ_OQ, _CMP_GT_OQ, _mm_cvtsi128_si32, _mm_cvtss_f32, _mm_max_ps, _mm_max_ss, _mm_min_epi32,
        _mm_movehl_ps, _mm_shuffle_epi32, _mm_shuffle_ps, _mm256_add_epi32, _mm256_blendv_epi8,
        _mm256_blendv_ps, _mm256_castps_si256, _mm256_castps256_ps128, _mm256_castsi256_si128, _mm256_cmp_ps,
        _mm256_extractf128_ps, _mm256_extracti128_si256, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_epi32,
        _mm256_set1_epi32, _mm256_set1_ps, _mm256_setr_epi32,
    };
    let (chunks, tail) = row.as_chunks::<16>();
    let mut best = [_mm256_set1_ps(f32::NEG_INFINITY); 2];
    let mut first = [_mm256_set1_epi32(0); 2];
    let mut at = [
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        _mm256_setr_epi32(8, 9, 10, 11, 12, 13, 14, 15),
    ];
    let step = _mm256_set1_epi32(16);
    for chunk in chunks {
        for h in 0..2 {
            // SAFETY: reads 8 floats inside the 16 of `chunk`.
            let x = unsafe { _mm256_loadu_ps(chunk.as_ptr().add(8 * h)) };
            let greater = _mm256_cmp_ps::<_CMP_GT_OQ>(x, best[h]);
            best[h] = _mm256_blendv_ps(best[h], x, greater);
            first[h] = _mm256_blendv_epi8(first[h], at[h], _mm256_castps_si256(greater));
            at[h] = _mm256_add_epi32(at[h], step);
        }
    }
    // The lanes' maximum, then the tail's entries folded in.
    let both = _mm256_max_ps(best[0], best[1]);
    let four = _mm_max_ps(_mm256_castps256_ps128(both), _mm256_extractf128_ps::<1>(both));
    let two = _mm_max_ps(four, _mm_movehl_ps(four, four));
    let mut m = _mm_cvtss_f32(_mm_max_ss(two, _mm_shuffle_ps::<1>(two, two)));
    for &x in tail {
        m = if x > m { x } else { m };
    }
    // The least first index among the lanes holding it.
    let (target, none) = (_mm256_set1_ps(m), _mm256_set1_epi32(i32::MAX));
    let holding = |h: usize| {
        let equal = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_EQ_OQ>(best[h], target));
        _mm256_blendv_epi8(none, first[h], equal)
    };
    let least = _mm256_min_epi32(holding(0), holding(1));
    let four = _mm_min_epi32(
        _mm256_castsi256_si128(least),
        _mm256_extracti128_si256::<1>(least),
    );
    let two = _mm_min_epi32(four, _mm_shuffle_epi32::<0b01_00_11_10>(four));
    let one = _mm_cvtsi128_si32(_mm_min_epi32(two, _mm_shuffle_epi32::<0b00_00_00_01>(two)));
    if one != i32::MAX {
        return (m, one as usize);
    }
    let i = tail
        .iter()
        .position(|&y| y == m)
        .map_or(0, |i| 16 * chunks.len() + i);
    (m, i)
}

/// Index of the first entry equal to `x` (0 if none).
///
/// Sixteen compares at a time folded into a bit mask. With AVX2 but not
/// AVX-512 (whose mask registers the compiler uses for the plain loop) the
/// mask is two 8-lane compares' sign masks (`movemask`), written out:
/// compilers build it for AVX2 one scalar compare per lane.
#[inline]
fn first_equal(row: &[f32], x: f32) -> usize {
    #[cfg(target_arch = "x86_64")]
    if !std::arch::is_x86_feature_detected!("avx512bw") && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { first_equal_avx2(row, x) };
    }
    first_equal_portable(row, x)
}

/// [`first_equal`] with AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn first_equal_avx2(row: &[f32], x: f32) -> usize {
    use std::arch::x86_64::{_CMP_EQ_OQ, _mm256_cmp_ps, _mm256_loadu_ps, _mm256_movemask_ps, _mm256_set1_ps};
    let target = _mm256_set1_ps(x);
    let (chunks, tail) = row.as_chunks::<16>();
    for (i, chunk) in chunks.iter().enumerate() {
        let p = chunk.as_ptr();
        // SAFETY: each load reads 8 floats inside the 16 of `chunk`.
        let (low, high) = unsafe { (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8))) };
        let low = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(low, target)) as u32;
        let high = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(high, target)) as u32;
        let mask = low | (high << 8);
        if mask != 0 {
            return 16 * i + mask.trailing_zeros() as usize;
        }
    }
    tail.iter()
        .position(|&y| y == x)
        .map_or(0, |i| 16 * chunks.len() + i)
}

/// [`first_equal`] without intrinsics.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512bw", "x86_64+avx"))]
fn first_equal_portable(row: &[f32], x: f32) -> usize {
    const LANES: usize = 16;
    let mut chunks = row.chunks_exact(LANES);
    let mut base = 0;
    for chunk in &mut chunks {
        let mut mask = 0u32;
        for (j, &y) in chunk.iter().enumerate() {
            mask |= u32::from(y == x) << j;
        }
        if mask != 0 {
            return base + mask.trailing_zeros() as usize;
        }
        base += LANES;
    }
    chunks
        .remainder()
        .iter()
        .position(|&y| y == x)
        .map_or(0, |i| base + i)
}

/// The largest entry (`-inf` for none).
///
/// With AVX-512: four independent 16-lane maxima (so the loop is not one
/// long dependency chain), a masked load for the tail and a tree reduction.
/// Elsewhere: sixteen running maxima that the compiler vectorises. Max is
/// exact, so every path gives the same value (up to the sign of a zero,
/// which no comparison or sum here can see).
#[inline]
pub(crate) fn max_f32(row: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        return unsafe { max_f32_avx512(row) };
    }
    max_f32_portable(row)
}

/// [`max_f32`] with AVX-512F.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn max_f32_avx512(row: &[f32]) -> f32 {
    use std::arch::x86_64::{
        __m512, _mm512_loadu_ps, _mm512_mask_loadu_ps, _mm512_max_ps, _mm512_reduce_max_ps, _mm512_set1_ps,
    };
    let neg: __m512 = _mm512_set1_ps(f32::NEG_INFINITY);
    let (mut m0, mut m1, mut m2, mut m3) = (neg, neg, neg, neg);
    let (blocks, rest) = row.as_chunks::<64>();
    for block in blocks {
        let p = block.as_ptr();
        // SAFETY: each load reads 16 floats inside the 64 of `block`.
        unsafe {
            m0 = _mm512_max_ps(m0, _mm512_loadu_ps(p));
            m1 = _mm512_max_ps(m1, _mm512_loadu_ps(p.add(16)));
            m2 = _mm512_max_ps(m2, _mm512_loadu_ps(p.add(32)));
            m3 = _mm512_max_ps(m3, _mm512_loadu_ps(p.add(48)));
        }
    }
    let (chunks, tail) = rest.as_chunks::<16>();
    for chunk in chunks {
        // SAFETY: reads the 16 floats of `chunk`.
        m0 = _mm512_max_ps(m0, unsafe { _mm512_loadu_ps(chunk.as_ptr()) });
    }
    if !tail.is_empty() {
        let mask = (1u16 << tail.len()) - 1;
        // SAFETY: the mask reads only the `tail.len() < 16` floats of `tail`.
        m1 = _mm512_max_ps(m1, unsafe { _mm512_mask_loadu_ps(neg, mask, tail.as_ptr()) });
    }
    _mm512_reduce_max_ps(_mm512_max_ps(_mm512_max_ps(m0, m1), _mm512_max_ps(m2, m3)))
}

/// [`max_f32`] without intrinsics: sixteen running maxima.
#[multiversion(targets("x86_64+avx2", "x86_64+avx"))]
fn max_f32_portable(row: &[f32]) -> f32 {
    const LANES: usize = 16;
    let mut best = [f32::NEG_INFINITY; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for chunk in &mut chunks {
        for j in 0..LANES {
            best[j] = if chunk[j] > best[j] { chunk[j] } else { best[j] };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for &x in best.iter().chain(chunks.remainder()) {
        m = if x > m { x } else { m };
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_first_maximum() {
        let mut row = vec![0.0f32; 37];
        row[5] = 2.0;
        row[30] = 2.0;
        assert_eq!(argmax(&row), (2.0, 5));
        row[36] = 3.0;
        assert_eq!(argmax(&row), (3.0, 36));
        assert_eq!(argmax(&[1.0, 1.0]), (1.0, 0));
    }

    /// Every path finds the first equal entry, or 0 when there is none, at
    /// every length and position (the tail and each of a chunk's halves).
    #[test]
    fn first_equal_finds_the_first_match_at_every_length_and_position() {
        for n in 0..70 {
            for at in 0..=n {
                let mut row = vec![0.0f32; n];
                let expected = if at < n {
                    row[at] = 1.0;
                    if at + 3 < n {
                        row[at + 3] = 1.0;
                    }
                    at
                } else {
                    0
                };
                assert_eq!(first_equal(&row, 1.0), expected, "length {n}, at {at}");
                assert_eq!(first_equal_portable(&row, 1.0), expected, "length {n}, at {at}");
            }
        }
        assert_eq!(first_equal(&[f32::NAN, 2.0], f32::NAN), 0);
    }

    /// `n` pseudo-random whole numbers in `-half..=half` (xorshift from `x`).
    fn whole_numbers(x: &mut u32, n: usize, half: u32) -> Vec<f32> {
        (0..n)
            .map(|_| {
                *x ^= *x << 13;
                *x ^= *x >> 17;
                *x ^= *x << 5;
                (*x % (2 * half + 1)) as f32 - half as f32
            })
            .collect()
    }

    /// The one-pass argmax agrees with the maximum and the first entry equal
    /// to it, on rows with many ties, at every length.
    #[test]
    fn argmax_agrees_with_the_maximum_and_its_first_entry() {
        let mut x = 0x9e37_79b9_u32;
        for n in 0..200 {
            for _ in 0..20 {
                let row = whole_numbers(&mut x, n, 3);
                let m = max_f32_portable(&row);
                assert_eq!(argmax(&row), (m, first_equal_portable(&row, m)), "{row:?}");
            }
        }
        assert_eq!(argmax(&[]), (f32::NEG_INFINITY, 0));
    }

    #[test]
    fn max_matches_a_plain_fold_at_every_length() {
        let mut x = 0x2545_f491_u32;
        for n in 0..300 {
            let row = whole_numbers(&mut x, n, 1000);
            let plain = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(max_f32(&row), plain, "length {n}");
            assert_eq!(max_f32_portable(&row), plain, "length {n}");
        }
    }
}
