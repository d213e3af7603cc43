//! RTP's `F` over a `Box` observation space, for any domain: the box cut
//! into a regular grid of cells, exactly `round(phi N)` of the `N` cells
//! chosen uniformly without replacement, each with its own value.
//!
//! The paper: "F should encompass regions of the state space, each with a
//! fixed value, whose aggregate area is a fraction phi of the state space."
//! Cells are the simplest regions with that property (area exactly
//! `round(phi N) / N` of the box).

use rand::seq::index;
use rand::{Rng, RngExt};

use super::rtp::FixedSet;
use crate::env::BoxSpace;
use crate::error::{ParamError, check_range};

/// Fixed-value cells of a grid over a box.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxRegions {
    low: Vec<f64>,
    scale: Vec<f64>,
    cells: Vec<usize>,
    /// Per cell (first dimension fastest), `u` if the cell is in `F`.
    u: Vec<Option<f64>>,
    values: Vec<f32>,
}

impl BoxRegions {
    /// Cuts `space` into `cells[i]` cells along dimension `i` and draws `F`
    /// with fraction `phi` and values uniform in `range`.
    ///
    /// ```
    /// use action_transfer::env::BoxSpace;
    /// use action_transfer::transfer::{BoxRegions, FixedSet};
    /// let space = BoxSpace { low: vec![0.0, -1.0], high: vec![1.0, 1.0] };
    /// let mut rng = action_transfer::rng::stream(1, "doc", 0);
    /// let f = BoxRegions::draw(&space, &[10, 10], 0.1, (-5.0, 0.0), &mut rng).unwrap();
    /// assert_eq!(f.len(), 10);
    /// let held = (0..100).filter(|i| f.contains(&[(i % 10) as f64 / 10.0 + 0.05, (i / 10) as f64 / 5.0 - 0.9])).count();
    /// assert_eq!(held, 10);
    /// ```
    pub fn draw(
        space: &BoxSpace,
        cells: &[usize],
        phi: f64,
        (v_min, v_max): (f64, f64),
        rng: &mut impl Rng,
    ) -> Result<Self, ParamError> {
        check_range("phi", phi, 0.0, 1.0)?;
        if cells.len() != space.dim() || cells.contains(&0) {
            return Err(ParamError::new(
                "cells",
                format!("needs one positive count per dimension ({})", space.dim()),
            ));
        }
        let n: usize = cells.iter().product();
        let mut chosen = index::sample(rng, n, (phi * n as f64).round() as usize).into_vec();
        chosen.sort_unstable();
        let mut u = vec![None; n];
        for i in chosen {
            u[i] = Some(rng.random::<f64>());
        }
        let mut f = Self {
            low: space.low.clone(),
            scale: (0..space.dim())
                .map(|i| cells[i] as f64 / (space.high[i] - space.low[i]))
                .collect(),
            cells: cells.to_vec(),
            u,
            values: Vec::new(),
        };
        FixedSet::<[f64; 2]>::rescale(&mut f, (v_min, v_max));
        Ok(f)
    }

    /// Number of cells in `F`.
    pub fn len(&self) -> usize {
        self.u.iter().filter(|u| u.is_some()).count()
    }

    /// Whether `F` is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Per cell, the value held if the cell is in `F`.
    pub fn fixed_values(&self) -> Vec<Option<f64>> {
        self.values
            .iter()
            .map(|v| (!v.is_nan()).then_some(f64::from(*v)))
            .collect()
    }

    /// Whether `x` lies in a cell of `F`.
    pub fn contains(&self, x: &[f64]) -> bool {
        self.cell(x).is_some_and(|c| !self.values[c].is_nan())
    }

    /// The cell of `x`, if `x` lies in the box.
    #[inline]
    fn cell(&self, x: &[f64]) -> Option<usize> {
        let mut index = 0;
        let mut stride = 1;
        for (((&x, &low), &scale), &cells) in x.iter().zip(&self.low).zip(&self.scale).zip(&self.cells) {
            let c = ((x - low) * scale).floor();
            if !(c >= 0.0 && c < cells as f64) {
                return None;
            }
            index += c as usize * stride;
            stride *= cells;
        }
        Some(index)
    }
}

impl<O: AsRef<[f64]>> FixedSet<O> for BoxRegions {
    #[inline]
    fn value(&self, observation: &O) -> f32 {
        self.cell(observation.as_ref())
            .map_or(f32::NAN, |c| self.values[c])
    }

    fn rescale(&mut self, (lo, hi): (f64, f64)) {
        self.values = self
            .u
            .iter()
            .map(|u| u.map_or(f32::NAN, |u| (lo + u * (hi - lo)) as f32))
            .collect();
    }

    fn fixed_values(&self) -> Vec<Option<f64>> {
        BoxRegions::fixed_values(self)
    }
}
