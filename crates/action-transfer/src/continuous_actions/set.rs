//! Continuous action sets: per direction, a union of `p`-intervals with a
//! relevance density (docs/method.md, section 8).
//!
//! A set is a list of disjoint [`Segment`]s, each a direction, an interval
//! `[lo, hi]` of `p` and a relevance mass spread uniformly over it (a
//! segment with `lo = hi` is a point carrying its mass, an atom). Masses sum
//! to one: the density is the continuous counterpart of the discrete sets'
//! relevance, and exploration draws `(d, p)` from it.
//!
//! **From a policy** ([`ContinuousActionSet::of_policy`]): each decision
//! state `s` with action `(d_s, p_s)` contributes mass `1 / |S|` spread
//! uniformly over `[p_s - width, p_s + width]` (cut to the world's range) in
//! direction `d_s`; the set is the sum. `width = 0` keeps the points
//! themselves (a finite set, as in Theorem 1). The union of several sets
//! (RTP's trials, several auxiliary tasks) averages their densities, as the
//! discrete [`ActionSet::average`](crate::action_set::ActionSet::average)
//! averages relevances.

use serde::{Deserialize, Serialize};

use super::ContinuousActionError;
use super::solve::Allowed;
use super::world::{ContinuousActionTask, ContinuousActionWorld, PAction, check_p_range};
use crate::gridworld::DIRECTIONS;

/// One piece of a continuous action set: direction `d`, `p` in `[lo, hi]`,
/// with relevance `mass` spread uniformly over it (all of it at `lo` when
/// `lo = hi`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Direction index (0..4 = N, S, E, W).
    pub direction: usize,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
    /// The relevance it carries.
    pub mass: f64,
}

impl Segment {
    fn is_atom(&self) -> bool {
        self.lo == self.hi
    }

    /// The mass of this segment inside `[a, b)` (`[a, b]` when `closed`).
    pub(crate) fn mass_in(&self, a: f64, b: f64, closed: bool) -> (f64, f64, f64) {
        if self.is_atom() {
            let inside = self.lo >= a && (self.lo < b || (closed && self.lo <= b));
            return (self.lo, self.lo, if inside { self.mass } else { 0.0 });
        }
        let (lo, hi) = (self.lo.max(a), self.hi.min(b));
        if hi <= lo {
            return (lo, lo, 0.0);
        }
        (lo, hi, self.mass * (hi - lo) / (self.hi - self.lo))
    }
}

/// A continuous action set (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousActionSet {
    p_range: (f64, f64),
    segments: Vec<Segment>,
    /// Free-form provenance written with the set (method, sources, width).
    pub provenance: serde_json::Map<String, serde_json::Value>,
}

/// Checks that `width` is a non-negative number.
pub(crate) fn check_width(width: f64) -> Result<(), ContinuousActionError> {
    if width.is_nan() || width < 0.0 || width.is_infinite() {
        return Err(ContinuousActionError::Width(width));
    }
    Ok(())
}

impl ContinuousActionSet {
    /// A set of `segments` over the world's range `p_range`: each segment's
    /// interval must lie in `(0, 1]` and in the range, with `lo <= hi`; the
    /// masses must be non-negative with a positive sum (they are normalised
    /// to one). Overlapping segments are summed into disjoint ones.
    pub fn new(p_range: (f64, f64), segments: Vec<Segment>) -> Result<Self, ContinuousActionError> {
        check_p_range(p_range.0, p_range.1)?;
        if segments.is_empty() {
            return Err(ContinuousActionError::Interval("the set has no intervals".into()));
        }
        for s in &segments {
            if s.direction >= 4 {
                return Err(ContinuousActionError::Format(format!(
                    "direction index {} (there are 4)",
                    s.direction
                )));
            }
            check_p_range(s.lo, s.hi)?;
            if s.lo < p_range.0 - 1e-12 || s.hi > p_range.1 + 1e-12 {
                return Err(ContinuousActionError::PRange(format!(
                    "[{}, {}] leaves the world's range [{}, {}]",
                    s.lo, s.hi, p_range.0, p_range.1
                )));
            }
            if !(s.mass.is_finite() && s.mass >= 0.0) {
                return Err(ContinuousActionError::Format(format!(
                    "relevance must be a non-negative number, found {}",
                    s.mass
                )));
            }
        }
        let total: f64 = segments.iter().map(|s| s.mass).sum();
        if total <= 0.0 {
            return Err(ContinuousActionError::Format("every relevance is zero".into()));
        }
        Ok(Self {
            p_range,
            segments: disjoint(&segments, total),
            provenance: serde_json::Map::new(),
        })
    }

    /// **F**: all of the world's range in every direction, uniform density.
    pub fn full(world: &ContinuousActionWorld) -> Self {
        let segments = (0..4)
            .map(|direction| Segment {
                direction,
                lo: world.p_min,
                hi: world.p_max,
                mass: 0.25,
            })
            .collect();
        Self::new((world.p_min, world.p_max), segments)
            .expect("a checked world's range")
            .with_method("full")
    }

    /// The set of a policy's actions over the task's decision states, each
    /// widened to `[p - width, p + width]` (see the module docs).
    pub fn of_policy(
        task: &ContinuousActionTask,
        policy: &[PAction],
        width: f64,
    ) -> Result<Self, ContinuousActionError> {
        Self::of_policy_at(task, policy, &task.decision_states(), width)
    }

    /// The set of a policy's actions at `states` (each with mass
    /// `1 / |states|`), each widened to `[p - width, p + width]` cut to the
    /// world's range.
    pub(crate) fn of_policy_at(
        task: &ContinuousActionTask,
        policy: &[PAction],
        states: &[usize],
        width: f64,
    ) -> Result<Self, ContinuousActionError> {
        check_width(width)?;
        let w = task.world();
        if states.is_empty() {
            return Err(ContinuousActionError::Interval(
                "no states to take actions from".into(),
            ));
        }
        let mass = 1.0 / states.len() as f64;
        let segments = states
            .iter()
            .map(|&s| {
                let a = policy[s];
                Segment {
                    direction: a.direction,
                    lo: (a.p - width).max(w.p_min),
                    hi: (a.p + width).min(w.p_max),
                    mass,
                }
            })
            .collect();
        let mut set = Self::new((w.p_min, w.p_max), segments)?;
        set.provenance.insert("width".into(), width.into());
        Ok(set)
    }

    /// The union of several sets with their densities averaged (RTP's
    /// trials; several auxiliary tasks).
    pub fn average(sets: &[ContinuousActionSet]) -> Result<Self, ContinuousActionError> {
        let first = sets
            .first()
            .ok_or_else(|| ContinuousActionError::Interval("no sets to unite".into()))?;
        if let Some(other) = sets.iter().find(|s| s.p_range != first.p_range) {
            return Err(ContinuousActionError::PRange(format!(
                "sets over different ranges: {:?} and {:?}",
                first.p_range, other.p_range
            )));
        }
        let k = sets.len() as f64;
        let segments = sets
            .iter()
            .flat_map(|s| {
                s.segments.iter().map(move |g| Segment {
                    mass: g.mass / k,
                    ..*g
                })
            })
            .collect();
        Self::new(first.p_range, segments)
    }

    /// Records the method in the provenance.
    pub fn with_method(mut self, method: &str) -> Self {
        self.provenance.insert("method".into(), method.into());
        self
    }

    /// The disjoint segments, by direction then `p`.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The world's range of `p` the set lives in.
    pub fn p_range(&self) -> (f64, f64) {
        self.p_range
    }

    /// Total length of the intervals (the set's measure), per direction.
    pub fn measure(&self) -> [f64; 4] {
        let mut m = [0.0; 4];
        for s in &self.segments {
            m[s.direction] += s.hi - s.lo;
        }
        m
    }

    /// The allowed values of `p` per direction (merged intervals), for the
    /// exact solver.
    pub fn allowed(&self) -> Allowed {
        let mut per_direction: [Vec<(f64, f64)>; 4] = Default::default();
        for s in &self.segments {
            let list = &mut per_direction[s.direction];
            match list.last_mut() {
                Some(last) if s.lo <= last.1 => last.1 = last.1.max(s.hi),
                _ => list.push((s.lo, s.hi)),
            }
        }
        Allowed { per_direction }
    }

    /// Whether `(d, p)` lies in the set.
    pub fn contains(&self, action: PAction) -> bool {
        self.segments
            .iter()
            .any(|s| s.direction == action.direction && s.lo <= action.p && action.p <= s.hi)
    }

    /// The JSON document: `{"kind": "continuous", "p_range": [lo, hi],
    /// "size": n, "intervals": [{"direction", "lo", "hi", "relevance"}],
    /// ...provenance}`.
    pub fn to_json(&self) -> serde_json::Value {
        let entries: Vec<Entry> = self
            .segments
            .iter()
            .map(|s| Entry {
                direction: DIRECTIONS[s.direction].to_string(),
                lo: s.lo,
                hi: s.hi,
                relevance: s.mass,
            })
            .collect();
        let mut doc = self.provenance.clone();
        doc.insert("kind".into(), "continuous".into());
        doc.insert(
            "p_range".into(),
            serde_json::json!([self.p_range.0, self.p_range.1]),
        );
        doc.insert("size".into(), self.segments.len().into());
        doc.insert(
            "intervals".into(),
            serde_json::to_value(entries).expect("serialisable"),
        );
        serde_json::Value::Object(doc)
    }

    /// Reads a JSON document written by [`to_json`](Self::to_json) for a
    /// world; a discrete action set (one with `"actions"`) is an error that
    /// says so.
    pub fn from_json(
        doc: &serde_json::Value,
        world: &ContinuousActionWorld,
    ) -> Result<Self, ContinuousActionError> {
        let object = doc
            .as_object()
            .ok_or_else(|| ContinuousActionError::Format("expected a JSON object".into()))?;
        if object.contains_key("actions") && !object.contains_key("intervals") {
            return Err(ContinuousActionError::Mismatch(
                "this is a discrete action set (a list of actions); the task's actions are continuous \
                 (p-intervals per direction)"
                    .into(),
            ));
        }
        let entries = object
            .get("intervals")
            .ok_or_else(|| ContinuousActionError::Format("no \"intervals\" key".into()))?;
        let entries: Vec<Entry> = serde_json::from_value(entries.clone())
            .map_err(|e| ContinuousActionError::Format(e.to_string()))?;
        let mut segments = Vec::with_capacity(entries.len());
        for e in &entries {
            let direction = DIRECTIONS.iter().position(|&d| d == e.direction).ok_or_else(|| {
                ContinuousActionError::Format(format!("unknown direction {:?}", e.direction))
            })?;
            segments.push(Segment {
                direction,
                lo: e.lo,
                hi: e.hi,
                mass: e.relevance,
            });
        }
        if let Some(range) = object.get("p_range") {
            let stored: (f64, f64) = serde_json::from_value(range.clone())
                .map_err(|e| ContinuousActionError::Format(e.to_string()))?;
            check_p_range(stored.0, stored.1)?;
            if stored != (world.p_min, world.p_max) {
                return Err(ContinuousActionError::PRange(format!(
                    "the set is over [{}, {}], the world's range is [{}, {}]",
                    stored.0, stored.1, world.p_min, world.p_max
                )));
            }
        }
        let mut set = Self::new((world.p_min, world.p_max), segments)?;
        set.provenance = object
            .iter()
            .filter(|(k, _)| !["intervals", "size", "kind", "p_range"].contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(set)
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    direction: String,
    lo: f64,
    hi: f64,
    relevance: f64,
}

/// Sums possibly overlapping segments (total mass `total`) into disjoint
/// ones of total mass one: per direction, the elementary intervals between
/// consecutive end points, each with the mass the inputs spread over it;
/// neighbours of equal density are merged; atoms stay atoms.
fn disjoint(segments: &[Segment], total: f64) -> Vec<Segment> {
    let mut out = Vec::new();
    for d in 0..4 {
        let here: Vec<&Segment> = segments
            .iter()
            .filter(|s| s.direction == d && s.mass > 0.0)
            .collect();
        let mut atoms: Vec<(f64, f64)> = here
            .iter()
            .filter(|s| s.is_atom())
            .map(|s| (s.lo, s.mass))
            .collect();
        atoms.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut cuts: Vec<f64> = here
            .iter()
            .filter(|s| !s.is_atom())
            .flat_map(|s| [s.lo, s.hi])
            .collect();
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        let mut pieces: Vec<Segment> = Vec::new();
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let mass: f64 = here
                .iter()
                .filter(|s| !s.is_atom())
                .map(|s| s.mass_in(a, b, false).2)
                .sum();
            if mass <= 0.0 {
                continue;
            }
            let density = mass / (b - a);
            match pieces.last_mut() {
                Some(last)
                    if last.hi == a
                        && ((last.mass / (last.hi - last.lo)) - density).abs() <= 1e-12 * density =>
                {
                    last.hi = b;
                    last.mass += mass;
                }
                _ => pieces.push(Segment {
                    direction: d,
                    lo: a,
                    hi: b,
                    mass,
                }),
            }
        }
        // Atoms (merged when equal), between the intervals in p order.
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (p, m) in atoms {
            match merged.last_mut() {
                Some(last) if last.0 == p => last.1 += m,
                _ => merged.push((p, m)),
            }
        }
        pieces.extend(merged.into_iter().map(|(p, mass)| Segment {
            direction: d,
            lo: p,
            hi: p,
            mass,
        }));
        pieces.sort_by(|a, b| a.lo.total_cmp(&b.lo).then(a.hi.total_cmp(&b.hi)));
        out.extend(pieces.into_iter().map(|s| Segment {
            mass: s.mass / total,
            ..s
        }));
    }
    out
}
