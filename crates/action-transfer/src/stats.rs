//! Summary statistics and Welch's two-sample t-test.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean, standard error and a 95% confidence interval of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Sample mean.
    pub mean: f64,
    /// Sample variance (n - 1 denominator; 0 for n < 2).
    pub variance: f64,
    /// Standard error of the mean.
    pub std_error: f64,
    /// Lower end of the 95% t interval.
    pub lower: f64,
    /// Upper end of the 95% t interval.
    pub upper: f64,
}

impl Summary {
    /// Summarises `xs` (non-empty).
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len();
        assert!(n > 0, "a summary needs at least one value");
        let mean = xs.iter().sum::<f64>() / n as f64;
        let variance = if n > 1 {
            xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        let std_error = (variance / n as f64).sqrt();
        let half = if n > 1 {
            t_quantile(0.975, (n - 1) as f64) * std_error
        } else {
            0.0
        };
        Self {
            n,
            mean,
            variance,
            std_error,
            lower: mean - half,
            upper: mean + half,
        }
    }
}

fn t_quantile(p: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df).expect("df > 0").inverse_cdf(p)
}

/// Result of Welch's unequal-variance t-test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    /// `(mean_a - mean_b) / sqrt(var_a / n_a + var_b / n_b)`.
    pub t: f64,
    /// Welch-Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value.
    pub p_value: f64,
}

/// Welch's two-sided test of equal means. Two samples with zero variance
/// give `p = 0` if their means differ and `p = 1` if not.
///
/// ```
/// use action_transfer::stats::{Summary, welch};
/// let a = Summary::of(&[1.0, 2.0, 3.0, 4.0]);
/// let b = Summary::of(&[2.0, 3.0, 4.0, 5.0, 6.0]);
/// let w = welch(&a, &b);
/// assert!((w.t + 1.5666989036012806).abs() < 1e-12);
/// assert!(w.p_value > 0.1 && w.p_value < 0.2);
/// ```
pub fn welch(a: &Summary, b: &Summary) -> Welch {
    let (va, vb) = (a.variance / a.n as f64, b.variance / b.n as f64);
    let se2 = va + vb;
    let diff = a.mean - b.mean;
    if se2 == 0.0 {
        let p_value = if diff == 0.0 { 1.0 } else { 0.0 };
        return Welch {
            t: if diff == 0.0 {
                0.0
            } else {
                diff.signum() * f64::INFINITY
            },
            df: (a.n + b.n - 2) as f64,
            p_value,
        };
    }
    let t = diff / se2.sqrt();
    let df = se2 * se2
        / (if a.n > 1 { va * va / (a.n - 1) as f64 } else { 0.0 }
            + if b.n > 1 { vb * vb / (b.n - 1) as f64 } else { 0.0 });
    let p_value = 2.0 * StudentsT::new(0.0, 1.0, df).expect("df > 0").sf(t.abs());
    Welch { t, df, p_value }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welch_matches_a_worked_example() {
        // Computed by hand: means 2.5 and 4, variances 5/3 and 5/2,
        // se^2 = 5/12 + 1/2 = 11/12, t = -1.5 / sqrt(11/12),
        // df = (11/12)^2 / ((5/12)^2 / 3 + (1/2)^2 / 4) = 6.9717...
        let w = welch(
            &Summary::of(&[1.0, 2.0, 3.0, 4.0]),
            &Summary::of(&[2.0, 3.0, 4.0, 5.0, 6.0]),
        );
        assert!((w.t - (-1.5 / (11.0f64 / 12.0).sqrt())).abs() < 1e-12);
        let df = (11.0f64 / 12.0).powi(2) / ((5.0f64 / 12.0).powi(2) / 3.0 + 0.5f64.powi(2) / 4.0);
        assert!((w.df - df).abs() < 1e-12);
        // Two-sided p for |t| = 1.566 at ~7 df lies between 0.1 and 0.2.
        assert!(w.p_value > 0.1 && w.p_value < 0.2, "{}", w.p_value);
    }

    #[test]
    fn confidence_interval_uses_the_t_quantile() {
        let s = Summary::of(&[1.0, 3.0]);
        // n = 2: se = 1, t_{0.975, 1} = 12.7062...
        assert!((s.upper - 2.0 - 12.706204736174698).abs() < 1e-6);
        let one = Summary::of(&[5.0]);
        assert_eq!((one.lower, one.upper), (5.0, 5.0));
    }
}
