//! Calibration of an alert level's probability: the share of a model's joint futures that
//! lose the level's volume is not a frequency (the modes of a winner-takes-all model carry
//! no probabilities), so each level may carry a mapping, measured on validation scenes the
//! model never trained on, from that share to the observed frequency of a loss.
//!
//! The mapping is the isotonic (pool-adjacent-violators) regression of the observed
//! outcomes on the share, weighted by ticks, one point per share value seen; between points
//! it is linear, outside them it is the end point's value. It is tied to one model id: a
//! mapping measured for one model says nothing about another, so it applies only when the
//! predictions come from the model it names. The level's *condition* still compares the
//! share (`min_probability`): the calibrated value is reported beside it, not used to raise
//! alerts, so a calibration never changes when an alert rises.
use super::AlertError;

/// A level's calibration: `(share, probability)` points, shares strictly increasing,
/// probabilities in [0, 1] and non-decreasing, for the model `model_id`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The predictor id it was measured for (`models/m4-all.tjq8` for the compiled-in
    /// model, else the model file's path as configured).
    pub model_id: String,
    pub points: Vec<[f64; 2]>,
}

impl Calibration {
    pub fn validate(&self, level: &str) -> Result<(), AlertError> {
        let bad = |why| Err(AlertError::BadLevel { name: level.to_string(), why });
        if self.points.is_empty() {
            return bad("calibration: no points");
        }
        for (i, [share, p]) in self.points.iter().enumerate() {
            if !(share.is_finite() && (0.0..=1.0).contains(share) && p.is_finite() && (0.0..=1.0).contains(p)) {
                return bad("calibration: shares and probabilities must be in [0, 1]");
            }
            if i > 0 {
                let [s0, p0] = self.points[i - 1];
                if *share <= s0 {
                    return bad("calibration: shares must be strictly increasing");
                }
                if *p < p0 {
                    return bad("calibration: probabilities must not decrease");
                }
            }
        }
        Ok(())
    }

    /// The calibrated probability of `share`, or `None` when the predictions come from
    /// another model than the one this was measured for.
    pub fn apply(&self, model_id: &str, share: f64) -> Option<f64> {
        (model_id == self.model_id).then(|| interpolate(&self.points, share))
    }
}

fn interpolate(points: &[[f64; 2]], x: f64) -> f64 {
    let (first, last) = (points[0], points[points.len() - 1]);
    if x <= first[0] {
        return first[1];
    }
    if x >= last[0] {
        return last[1];
    }
    let i = points.partition_point(|p| p[0] <= x);
    let ([x0, y0], [x1, y1]) = (points[i - 1], points[i]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Ticks seen at one share value and how many of them were followed by a loss.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bin {
    pub share: f64,
    pub ticks: usize,
    pub losses: usize,
}

/// The isotonic fit of `bins` (sorted by share; empty bins ignored): the weighted
/// pool-adjacent-violators algorithm, one point per bin.
pub fn isotonic_fit(bins: &[Bin]) -> Vec<[f64; 2]> {
    // blocks of pooled bins: (first bin, last bin, weight, weighted sum)
    let mut blocks: Vec<(usize, usize, f64, f64)> = Vec::new();
    let used: Vec<&Bin> = bins.iter().filter(|b| b.ticks > 0).collect();
    for (i, b) in used.iter().enumerate() {
        blocks.push((i, i, b.ticks as f64, b.losses as f64));
        while blocks.len() >= 2 {
            let (a, c) = (blocks[blocks.len() - 2], blocks[blocks.len() - 1]);
            if a.3 / a.2 <= c.3 / c.2 {
                break;
            }
            blocks.pop();
            let last = blocks.len() - 1;
            blocks[last] = (a.0, c.1, a.2 + c.2, a.3 + c.3);
        }
    }
    let mut out = vec![[0.0; 2]; used.len()];
    for (first, last, w, sum) in blocks {
        for (j, slot) in out.iter_mut().enumerate().take(last + 1).skip(first) {
            *slot = [used[j].share, sum / w];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bin(share: f64, ticks: usize, losses: usize) -> Bin {
        Bin { share, ticks, losses }
    }

    #[test]
    fn monotone_bins_are_their_own_frequencies() {
        let fit = isotonic_fit(&[bin(0.0, 100, 1), bin(0.2, 50, 5), bin(0.4, 0, 0), bin(1.0, 10, 7)]);
        assert_eq!(fit, vec![[0.0, 0.01], [0.2, 0.1], [1.0, 0.7]], "the empty bin is skipped");
    }

    #[test]
    fn a_violating_pair_is_pooled_by_weight() {
        // 0.2 observes 0.3 and 0.4 observes 0.1: pooled (15 + 5) / (50 + 50) = 0.2 at both.
        let fit = isotonic_fit(&[bin(0.0, 10, 0), bin(0.2, 50, 15), bin(0.4, 50, 5), bin(0.6, 10, 9)]);
        assert_eq!(fit, vec![[0.0, 0.0], [0.2, 0.2], [0.4, 0.2], [0.6, 0.9]]);
        // A violation that only shows after pooling reaches back further: 0.5, 0.4, then 0.1.
        let fit = isotonic_fit(&[bin(0.2, 10, 5), bin(0.4, 10, 4), bin(0.6, 20, 2)]);
        let pooled = 11.0 / 40.0;
        assert!(fit.iter().all(|p| (p[1] - pooled).abs() < 1e-12), "{fit:?}");
    }

    #[test]
    fn apply_interpolates_clamps_and_names_its_model() {
        let c = Calibration { model_id: "m".into(), points: vec![[0.2, 0.1], [0.6, 0.3]] };
        assert_eq!(c.apply("m", 0.0), Some(0.1));
        assert_eq!(c.apply("m", 0.4), Some(0.2));
        assert_eq!(c.apply("m", 1.0), Some(0.3));
        assert_eq!(c.apply("other", 0.4), None, "measured for another model");
    }

    #[test]
    fn bad_points_are_refused() {
        let c = |points: Vec<[f64; 2]>| Calibration { model_id: "m".into(), points }.validate("advisory");
        assert!(c(vec![[0.0, 0.1], [0.5, 0.2]]).is_ok());
        assert!(c(vec![]).is_err());
        assert!(c(vec![[0.5, 0.1], [0.5, 0.2]]).is_err(), "shares must increase");
        assert!(c(vec![[0.0, 0.3], [0.5, 0.2]]).is_err(), "probabilities must not fall");
        assert!(c(vec![[0.0, 1.5]]).is_err());
        assert!(c(vec![[f64::NAN, 0.1]]).is_err());
    }
}
