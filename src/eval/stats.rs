//! Statistics of the relative depth errors: nearest-rank percentiles and each method's summary.

use serde::Serialize;

/// One method's statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodStats {
    /// Name (see [`METHODS`](super::METHODS)).
    pub method: String,
    /// Median |error| / depth, per cent.
    pub median_percent: f64,
    /// 95th percentile, per cent.
    pub p95_percent: f64,
    /// Predictions made.
    pub samples: usize,
    /// Pixels it could not solve (above its horizon, bad calibration draw).
    pub failed: usize,
}

/// The `q` quantile of sorted values (nearest rank; NaN when empty).
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted.get(at).copied().unwrap_or(f64::NAN)
}

/// A method's summary from its |relative errors| (in any order) and its failures.
pub(super) fn stats(method: &str, mut errors: Vec<f64>, failed: usize) -> MethodStats {
    errors.sort_by(f64::total_cmp);
    MethodStats {
        method: method.to_owned(),
        median_percent: 100.0 * percentile(&errors, 0.5),
        p95_percent: 100.0 * percentile(&errors, 0.95),
        samples: errors.len(),
        failed,
    }
}
