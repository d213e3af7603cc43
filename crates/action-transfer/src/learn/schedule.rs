//! Step-size and exploration schedules over episodes.

use serde::{Deserialize, Serialize};

use crate::error::{ParamError, check_range};

/// A value that may change from episode to episode.
///
/// Configs spell it as a number (constant) or `[start, end]` (annealed):
///
/// ```
/// use action_transfer::learn::Schedule;
/// let s: Schedule = serde_json::from_str("[0.5, 0.005]").unwrap();
/// assert_eq!(s, Schedule::Annealed { start: 0.5, end: 0.005 });
/// assert_eq!(serde_json::to_string(&Schedule::Constant(0.1)).unwrap(), "0.1");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "Spelling", into = "Spelling")]
pub enum Schedule {
    /// The same value throughout.
    Constant(f64),
    /// Geometric interpolation from `start` (first episode) to `end` (last
    /// episode): `start * (end / start)^(e / (E - 1))`. The annealing
    /// regime used to solve auxiliary tasks.
    Annealed {
        /// Value in the first episode.
        start: f64,
        /// Value in the last episode.
        end: f64,
    },
}

/// How configs spell a [`Schedule`].
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(untagged, expecting = "a number or [start, end]")]
enum Spelling {
    Constant(f64),
    Annealed([f64; 2]),
}

impl From<Spelling> for Schedule {
    fn from(s: Spelling) -> Self {
        match s {
            Spelling::Constant(x) => Schedule::Constant(x),
            Spelling::Annealed([start, end]) => Schedule::Annealed { start, end },
        }
    }
}

impl From<Schedule> for Spelling {
    fn from(s: Schedule) -> Self {
        match s {
            Schedule::Constant(x) => Spelling::Constant(x),
            Schedule::Annealed { start, end } => Spelling::Annealed([start, end]),
        }
    }
}

impl Schedule {
    /// The value in episode `e` of `episodes`.
    pub fn at(&self, e: usize, episodes: usize) -> f64 {
        if episodes <= 1 {
            return self.at_fraction(0.0);
        }
        self.at_fraction(e as f64 / (episodes - 1) as f64)
    }

    /// The value at `fraction` (in `[0, 1]`) of the way from the start to
    /// the end.
    pub(crate) fn at_fraction(&self, fraction: f64) -> f64 {
        match *self {
            Schedule::Constant(x) => x,
            Schedule::Annealed { start, end } => start * (end / start).powf(fraction),
        }
    }

    /// Checks that every value lies in `[lo, hi]` (and, when annealed, is
    /// positive so the geometric interpolation is defined).
    pub fn check(&self, name: &'static str, lo: f64, hi: f64) -> Result<(), ParamError> {
        match *self {
            Schedule::Constant(x) => check_range(name, x, lo, hi),
            Schedule::Annealed { start, end } => {
                check_range(name, start, lo, hi)?;
                check_range(name, end, lo, hi)?;
                if start <= 0.0 || end <= 0.0 {
                    return Err(ParamError::new(
                        name,
                        "an annealed schedule needs positive start and end",
                    ));
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annealing_hits_both_ends_and_is_monotone() {
        let s = Schedule::Annealed {
            start: 0.5,
            end: 0.005,
        };
        assert!((s.at(0, 101) - 0.5).abs() < 1e-15);
        assert!((s.at(100, 101) - 0.005).abs() < 1e-15);
        assert!((s.at(50, 101) - 0.05).abs() < 1e-12);
        assert!((1..101).all(|e| s.at(e, 101) < s.at(e - 1, 101)));
        assert!(
            Schedule::Annealed { start: 0.0, end: 0.1 }
                .check("alpha", 0.0, 1.0)
                .is_err()
        );
        assert!(Schedule::Constant(1.5).check("epsilon", 0.0, 1.0).is_err());
    }
}
