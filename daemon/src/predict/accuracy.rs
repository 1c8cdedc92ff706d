//! Live accuracy: every prediction scored once its 120 s have passed, with the paper's
//! metric (trajairnet.md 1.6): ADE = mean 3-D error over the 12 points (km), FDE = error at
//! +120 s; per scene the sample with the lowest agent-mean ADE is kept with its FDE (a
//! joint best-of-N, all agents sharing one z per sample); periods average over scenes, each
//! scene weighing the same.
//!
//! An agent is scored only if its track is present over every second of the 120 s that
//! followed (TrajAir keeps an agent only when present over all 131 frames of a window);
//! a scene with no such agent is counted as unscorable.
use super::model::Track12;
use crate::live::{AccuracyBucket, AccuracyReport};
use std::collections::BTreeMap;

pub const HOUR_S: i64 = 3600;
pub const DAY_S: i64 = 86_400;
const KEEP_HOURS: usize = 48;
const KEEP_DAYS: usize = 14;

/// ADE and FDE (km) of a predicted track against the truth at the same points: the mean
/// 3-D error and the last point's (also `trajaird eval`'s, over its model's points).
pub fn ade_fde(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> (f64, f64) {
    let err = |(p, t): (&[f64; 3], &[f64; 3])| {
        let d = [p[0] - t[0], p[1] - t[1], p[2] - t[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    let n = pred.len().min(truth.len());
    if n == 0 {
        return (0.0, 0.0);
    }
    let ade = pred.iter().zip(truth).map(err).sum::<f64>() / n as f64;
    (ade, err((&pred[n - 1], &truth[n - 1])))
}

/// Scene-level best-of-N: `samples[s][a]` against `truth[a]` (None = agent not scorable).
/// Returns (ADE, FDE, agents scored), or None if no agent is scorable.
pub fn best_of_n(samples: &[Vec<Track12>], truth: &[Option<Track12>]) -> Option<(f64, f64, usize)> {
    let scored = truth.iter().filter(|t| t.is_some()).count();
    if scored == 0 {
        return None;
    }
    let mut best: Option<(f64, f64)> = None;
    for sample in samples {
        let (mut sa, mut sf) = (0.0, 0.0);
        for (pred, t) in sample.iter().zip(truth) {
            if let Some(t) = t {
                let (a, f) = ade_fde(pred, t);
                sa += a;
                sf += f;
            }
        }
        let (ma, mf) = (sa / scored as f64, sf / scored as f64);
        // Strictly lower wins, so the first of equal samples is kept (as eval does).
        if best.is_none_or(|(b, _)| ma < b) {
            best = Some((ma, mf));
        }
    }
    best.map(|(a, f)| (a, f, scored))
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    windows: u64,
    ade: f64,
    fde: f64,
}

/// Running per-hour and per-day means of scored scenes.
#[derive(Debug, Default)]
pub struct Accuracy {
    hourly: BTreeMap<i64, Sums>,
    daily: BTreeMap<i64, Sums>,
    pub total_windows: u64,
    pub unscorable: u64,
}

impl Accuracy {
    /// Adds one scored scene issued at `t0` (Unix s); hours and days are UTC.
    pub fn add(&mut self, t0: i64, ade: f64, fde: f64) {
        for (map, period, keep) in [(&mut self.hourly, HOUR_S, KEEP_HOURS), (&mut self.daily, DAY_S, KEEP_DAYS)] {
            let s = map.entry(t0.div_euclid(period) * period).or_default();
            s.windows += 1;
            s.ade += ade;
            s.fde += fde;
            while map.len() > keep {
                map.pop_first();
            }
        }
        self.total_windows += 1;
    }

    pub fn report(&self, pending: u64) -> AccuracyReport {
        let buckets = |m: &BTreeMap<i64, Sums>| {
            m.iter()
                .map(|(&start, s)| AccuracyBucket {
                    start,
                    windows: s.windows,
                    ade_km: s.ade / s.windows as f64,
                    fde_km: s.fde / s.windows as f64,
                })
                .collect()
        };
        AccuracyReport { hourly: buckets(&self.hourly), daily: buckets(&self.daily), total_windows: self.total_windows, pending }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predict::model::PRED_POINTS;

    fn line(dx: f64) -> Track12 {
        let mut t = [[0.0; 3]; PRED_POINTS];
        for (k, p) in t.iter_mut().enumerate() {
            p[0] = (k + 1) as f64 * dx;
        }
        t
    }

    #[test]
    fn ade_and_fde_are_the_mean_and_last_3d_errors() {
        let truth = line(1.0);
        let mut pred = truth;
        pred[11][2] += 0.3; // only the last point off, vertically
        pred[0][1] += 0.4;
        let (ade, fde) = ade_fde(&pred, &truth);
        assert!((ade - 0.7 / 12.0).abs() < 1e-12);
        assert!((fde - 0.3).abs() < 1e-12);
    }

    #[test]
    fn best_of_n_is_joint_over_the_scene_and_keeps_that_samples_fde() {
        let truth = [Some(line(1.0)), Some(line(2.0)), None];
        // Sample 0: agent 0 perfect, agent 1 bad. Sample 1: both a little off.
        let s0 = vec![line(1.0), line(3.0), line(9.0)];
        let s1 = vec![line(1.1), line(2.1), line(0.0)];
        let (ade, fde, n) = best_of_n(&[s0.clone(), s1.clone()], &truth).unwrap();
        assert_eq!(n, 2);
        let want_ade = (ade_fde(&s1[0], &line(1.0)).0 + ade_fde(&s1[1], &line(2.0)).0) / 2.0;
        let want_fde = (ade_fde(&s1[0], &line(1.0)).1 + ade_fde(&s1[1], &line(2.0)).1) / 2.0;
        assert!((ade - want_ade).abs() < 1e-12, "{ade} {want_ade}");
        assert!((fde - want_fde).abs() < 1e-12);
        // A per-agent minimum would have taken s0 for agent 0: lower than the joint one.
        assert!(best_of_n(&[s0], &[None, None, None]).is_none());
    }

    #[test]
    fn periods_average_scenes_per_utc_hour_and_day() {
        let mut a = Accuracy::default();
        a.add(1_765_756_800 + 10, 1.0, 2.0); // 2025-12-15 00:00:10 UTC
        a.add(1_765_756_800 + 3599, 3.0, 4.0);
        a.add(1_765_756_800 + 3600, 5.0, 6.0); // next hour
        let r = a.report(7);
        assert_eq!(r.hourly.len(), 2);
        assert_eq!(r.hourly[0], AccuracyBucket { start: 1_765_756_800, windows: 2, ade_km: 2.0, fde_km: 3.0 });
        assert_eq!(r.hourly[1].windows, 1);
        assert_eq!(r.daily, vec![AccuracyBucket { start: 1_765_756_800, windows: 3, ade_km: 3.0, fde_km: 4.0 }]);
        assert_eq!((r.total_windows, r.pending), (3, 7));
    }
}
