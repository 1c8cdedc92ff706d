//! A pair at one tick over N joint futures: the share of futures that lose the volume
//! within the horizon (or within any shorter time), the time to loss and the closest
//! approach; and the three methods that make the futures.
use super::geometry::{constant_velocity, pair_geometry, separation, Closest, Track1s, HORIZON_S};
use super::{AlertError, Volume};

/// How the futures of a pair are made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// The model's N joint samples (sample k of both aircraft together).
    Model,
    /// Constant-velocity closest point of approach: the last observed velocity (last two
    /// observed points, 1 s apart) held for 120 s, one future, probability 0 or 1
    /// (DAIDALUS-style, on straight-line state projection).
    CvCpa,
    /// Separation now: inside the volume at t = 0 is probability 1, else 0 (Stratux-style
    /// "traffic close now", no prediction).
    Present,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::Model, Method::CvCpa, Method::Present];

    /// The name in `alerts-eval`'s JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::Model => "model",
            Method::CvCpa => "cv_cpa",
            Method::Present => "present",
        }
    }
}

/// One pair, one tick, one volume.
#[derive(Clone, Debug, PartialEq)]
pub struct PairAssessment {
    pub volume: Volume,
    /// Per joint sample, the first second inside the volume (0..=120), if any.
    loss_times_s: Vec<Option<u32>>,
    /// The closest approach of the sample that comes closest (smallest normalised
    /// distance): the worst case among the futures.
    pub closest: Closest,
}

impl PairAssessment {
    /// From N joint futures: `a[k]` and `b[k]` are sample k of each aircraft.
    pub fn from_samples(a: &[Track1s], b: &[Track1s], volume: Volume) -> Result<Self, AlertError> {
        if a.is_empty() || a.len() != b.len() {
            return Err(AlertError::Samples { a: a.len(), b: b.len() });
        }
        volume.validate()?;
        let mut loss_times_s = Vec::with_capacity(a.len());
        let mut closest: Option<Closest> = None;
        for (ta, tb) in a.iter().zip(b) {
            let g = pair_geometry(ta, tb, &volume);
            loss_times_s.push(g.first_loss_s);
            if closest.is_none_or(|c| g.closest.normalised < c.normalised) {
                closest = Some(g.closest);
            }
        }
        let closest = closest.ok_or(AlertError::Samples { a: a.len(), b: b.len() })?;
        Ok(PairAssessment { volume, loss_times_s, closest })
    }

    /// The `cv_cpa` method: each aircraft's last two observed points (1 s apart).
    pub fn constant_velocity(a_prev: [f64; 3], a_now: [f64; 3], b_prev: [f64; 3], b_now: [f64; 3], volume: Volume) -> Result<Self, AlertError> {
        Self::from_samples(&[constant_velocity(a_prev, a_now)], &[constant_velocity(b_prev, b_now)], volume)
    }

    /// The `present` method: the separation now only.
    pub fn present(a_now: [f64; 3], b_now: [f64; 3], volume: Volume) -> Result<Self, AlertError> {
        volume.validate()?;
        let (h, v) = separation(a_now, b_now);
        let n = volume.normalised(h, v);
        Ok(PairAssessment {
            volume,
            loss_times_s: vec![(n < 1.0).then_some(0)],
            closest: Closest { t_s: 0, horizontal_m: h, vertical_m: v, normalised: n },
        })
    }

    pub fn samples(&self) -> usize {
        self.loss_times_s.len()
    }

    /// The share of samples inside the volume at some second of 0..=`within_s`.
    pub fn probability_within(&self, within_s: u32) -> f64 {
        let n = self.loss_times_s.iter().filter(|t| t.is_some_and(|t| t <= within_s)).count();
        n as f64 / self.loss_times_s.len() as f64
    }

    /// The share of samples that lose the volume within the horizon (120 s).
    pub fn probability(&self) -> f64 {
        self.probability_within(HORIZON_S as u32)
    }

    /// The median first-loss second over the samples that lose the volume (the lower
    /// median for an even count: a time at which at least half of those samples have
    /// lost it); `None` if no sample does.
    pub fn median_time_to_loss_s(&self) -> Option<u32> {
        let mut t: Vec<u32> = self.loss_times_s.iter().flatten().copied().collect();
        if t.is_empty() {
            return None;
        }
        t.sort_unstable();
        Some(t[(t.len() - 1) / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alerts::geometry::{interpolate, PREDICTED_POINTS, STEP_S};

    /// A straight track at `speed_kmps` along x from `x0`, at altitude `z`.
    fn straight(x0: f64, y: f64, z: f64, speed_kmps: f64) -> Track1s {
        constant_velocity([x0 - speed_kmps, y, z], [x0, y, z])
    }

    #[test]
    fn probability_is_the_share_of_joint_samples_that_lose_well_clear() {
        // B sits still at the origin; A's five samples approach at different speeds or
        // pass high: sample 0 reaches 457.2 m (first second inside) at ~t = 10 s, sample 1
        // at ~t = 50 s, sample 2 at ~t = 100 s, samples 3 and 4 never (one too slow, one
        // 300 m above).
        let b = straight(0.0, 0.0, 0.6, 0.0);
        let a = [
            straight(-1.0, 0.0, 0.6, 0.0543), // 1000 - 54.3 t < 457.2 -> t > 9.996 -> 10
            straight(-1.0, 0.0, 0.6, 0.011),  // t > 49.35 -> 50
            straight(-1.0, 0.0, 0.6, 0.0055), // t > 98.69 -> 99
            straight(-1.0, 0.0, 0.6, 0.004),  // 1000 - 480 > 457.2 at 120 s: never
            straight(-1.0, 0.0, 0.9, 0.05),   // 300 m above
        ];
        let bs = vec![b; 5];
        let p = PairAssessment::from_samples(&a, &bs, Volume::WELL_CLEAR).unwrap();
        assert_eq!(p.samples(), 5);
        assert!((p.probability() - 0.6).abs() < 1e-12);
        assert!((p.probability_within(60) - 0.4).abs() < 1e-12);
        assert!((p.probability_within(9) - 0.0).abs() < 1e-12);
        assert!((p.probability_within(10) - 0.2).abs() < 1e-12);
        assert_eq!(p.median_time_to_loss_s(), Some(50));
        // the worst case: sample 0 passes over B at t = 1000 / 54.3 = 18.4 s (22.6 m off
        // at second 18), sample 1 at t = 90.9 s, 1 m past B at second 91: sample 1's
        assert!((p.closest.horizontal_m - 1.0).abs() < 1e-6 && p.closest.vertical_m == 0.0, "{:?}", p.closest);
        assert_eq!(p.closest.t_s, 91);
    }

    #[test]
    fn median_of_an_even_count_is_the_lower_one_and_none_without_loss() {
        let b = straight(0.0, 0.0, 0.6, 0.0);
        let a = [straight(-1.0, 0.0, 0.6, 0.0543), straight(-1.0, 0.0, 0.6, 0.011), straight(-1.0, 0.0, 0.9, 0.0), straight(-1.0, 0.0, 0.9, 0.0)];
        let p = PairAssessment::from_samples(&a, &[b; 4], Volume::WELL_CLEAR).unwrap();
        assert_eq!(p.median_time_to_loss_s(), Some(10));
        assert!((p.probability() - 0.5).abs() < 1e-12);
        let clear = PairAssessment::from_samples(&a[2..], &[b; 2], Volume::WELL_CLEAR).unwrap();
        assert_eq!(clear.median_time_to_loss_s(), None);
        assert_eq!(clear.probability(), 0.0);
    }

    #[test]
    fn mismatched_or_missing_samples_are_refused() {
        let t = straight(0.0, 0.0, 0.5, 0.0);
        assert_eq!(PairAssessment::from_samples(&[t, t], &[t], Volume::WELL_CLEAR), Err(AlertError::Samples { a: 2, b: 1 }));
        assert_eq!(PairAssessment::from_samples(&[], &[], Volume::WELL_CLEAR), Err(AlertError::Samples { a: 0, b: 0 }));
        assert!(PairAssessment::from_samples(&[t], &[t], Volume { horizontal_m: 0.0, vertical_m: 1.0 }).is_err());
    }

    /// The three methods on one converging pair: A heads for B, which is 2 km east and
    /// turning away north in the model's future but flying straight at A in its last
    /// observed second.
    #[test]
    fn three_methods_differ_as_their_definitions_say() {
        let a_prev = [-0.05, 0.0, 0.6];
        let a_now = [0.0, 0.0, 0.6];
        let b_prev = [2.05, 0.0, 0.6];
        let b_now = [2.0, 0.0, 0.6];
        // cv: closing at 100 m/s from 2000 m: inside 457.2 m from t > 15.43 s -> 16
        let cv = PairAssessment::constant_velocity(a_prev, a_now, b_prev, b_now, Volume::WELL_CLEAR).unwrap();
        assert_eq!(cv.samples(), 1);
        assert_eq!(cv.probability(), 1.0);
        assert_eq!(cv.median_time_to_loss_s(), Some(16));
        assert_eq!(cv.closest.t_s, 20);
        // present: 2 km apart now -> 0
        let now = PairAssessment::present(a_now, b_now, Volume::WELL_CLEAR).unwrap();
        assert_eq!(now.probability(), 0.0);
        assert!((now.closest.horizontal_m - 2000.0).abs() < 1e-9);
        assert_eq!(PairAssessment::present(a_now, [0.3, 0.1, 0.65], Volume::WELL_CLEAR).unwrap().probability(), 1.0);
        // model: two samples; in one B turns north at once (100 m/s), in the other it
        // keeps coming at 50 m/s; A holds still in both
        let still: [[f64; 3]; PREDICTED_POINTS] = [a_now; PREDICTED_POINTS];
        let away: [[f64; 3]; PREDICTED_POINTS] = std::array::from_fn(|k| [2.0, 1.0 * (k + 1) as f64, 0.6]);
        let towards: [[f64; 3]; PREDICTED_POINTS] = std::array::from_fn(|k| [2.0 - 0.5 * ((k + 1) * STEP_S) as f64 / 10.0, 0.0, 0.6]);
        let a = [interpolate(a_now, &still), interpolate(a_now, &still)];
        let b = [interpolate(b_now, &away), interpolate(b_now, &towards)];
        let m = PairAssessment::from_samples(&a, &b, Volume::WELL_CLEAR).unwrap();
        assert_eq!(m.probability(), 0.5);
        // towards: 2000 - 50 t < 457.2 -> t > 30.86 -> 31
        assert_eq!(m.median_time_to_loss_s(), Some(31));
    }
}
