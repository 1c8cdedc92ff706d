//! Alerts scored against what happened, for one pair along its sequence of ticks.
//!
//! * **Loss episode**: a maximal run of seconds in which the true separation is inside the
//!   volume; two runs less than [`MERGE_GAP_S`] apart are one episode (a separation
//!   wobbling across the boundary by position noise is one event, not several). It starts
//!   at its first second inside.
//! * **Event**: an episode that some tick of the pair could have warned of: a tick at a
//!   present `t` with `start - 120 <= t < start`, after the pair's previous episode ended
//!   (an alert up during one loss is not a warning of the next). Episodes already under
//!   way when the pair is first seen together are not events.
//! * **Detected**: the alert was up at the last such tick before `start`; the warning
//!   time is `start` minus the first tick of that unbroken run of raised ticks (within the
//!   window: an alert up longer still counts 120 s). An alert that was up earlier and
//!   went down again before the loss gave no warning when it mattered.
//! * **Late**: not detected, but the alert was up at a tick during the episode (the
//!   `present` method can only be late).
//! * **False alert**: an alert raised at `r` with no second inside the volume in
//!   `r ..= r + 120`.
use super::geometry::HORIZON_S;

/// Inside-seconds closer than this belong to the same episode.
pub const MERGE_GAP_S: i64 = 10;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Episode {
    /// First and last second inside.
    pub start_s: i64,
    pub end_s: i64,
}

/// The seconds (ascending) at which the true separation is inside the volume, and their
/// episodes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    inside_s: Vec<i64>,
    pub episodes: Vec<Episode>,
}

impl Truth {
    /// From the seconds inside, in any order.
    pub fn new(mut inside_s: Vec<i64>) -> Self {
        inside_s.sort_unstable();
        inside_s.dedup();
        let mut episodes: Vec<Episode> = Vec::new();
        for &t in &inside_s {
            match episodes.last_mut() {
                Some(e) if t - e.end_s < MERGE_GAP_S => e.end_s = t,
                _ => episodes.push(Episode { start_s: t, end_s: t }),
            }
        }
        Truth { inside_s, episodes }
    }

    /// Some second of `from_s ..= to_s` is inside.
    pub fn loss_between(&self, from_s: i64, to_s: i64) -> bool {
        let i = self.inside_s.partition_point(|&t| t < from_s);
        self.inside_s.get(i).is_some_and(|&t| t <= to_s)
    }
}

/// One tick of one pair for one level and method: its present and whether the alert was up
/// after it and raised at it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tick {
    pub t_s: i64,
    pub active: bool,
    pub raised: bool,
}

/// Counts for one pair (summed over pairs by the caller).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Score {
    pub events: usize,
    pub detected: usize,
    /// Warning time of each detected event, seconds.
    pub warnings_s: Vec<i64>,
    /// Events not detected but alerted while under way.
    pub late: usize,
    pub alerts: usize,
    pub false_alerts: usize,
}

impl Score {
    pub fn add(&mut self, o: &Score) {
        self.events += o.events;
        self.detected += o.detected;
        self.warnings_s.extend_from_slice(&o.warnings_s);
        self.late += o.late;
        self.alerts += o.alerts;
        self.false_alerts += o.false_alerts;
    }
}

/// What became of one event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventOutcome {
    pub episode: Episode,
    /// Seconds of warning, if detected.
    pub warning_s: Option<i64>,
    pub late: bool,
}

/// The pair's events (episodes some tick could have warned of) and what the alert did.
pub fn events(ticks: &[Tick], truth: &Truth) -> Vec<EventOutcome> {
    let horizon = HORIZON_S as i64;
    let mut out = Vec::new();
    let mut previous_end = i64::MIN;
    for e in &truth.episodes {
        let warn_from = (e.start_s - horizon).max(previous_end.saturating_add(1));
        previous_end = e.end_s;
        let from = ticks.partition_point(|k| k.t_s < warn_from);
        let before: Vec<&Tick> = ticks[from..].iter().take_while(|k| k.t_s < e.start_s).collect();
        if before.is_empty() {
            continue;
        }
        let warning_s = before.iter().rev().take_while(|k| k.active).last().map(|first| e.start_s - first.t_s);
        let late = warning_s.is_none() && ticks[from..].iter().skip_while(|k| k.t_s < e.start_s).take_while(|k| k.t_s <= e.end_s).any(|k| k.active);
        out.push(EventOutcome { episode: *e, warning_s, late });
    }
    out
}

/// Scores one pair's ticks (ascending in time) against its truth.
pub fn score(ticks: &[Tick], truth: &Truth) -> Score {
    let horizon = HORIZON_S as i64;
    let mut s = Score::default();
    for e in events(ticks, truth) {
        s.events += 1;
        if let Some(w) = e.warning_s {
            s.detected += 1;
            s.warnings_s.push(w);
        }
        s.late += e.late as usize;
    }
    for k in ticks.iter().filter(|k| k.raised) {
        s.alerts += 1;
        if !truth.loss_between(k.t_s, k.t_s + horizon) {
            s.false_alerts += 1;
        }
    }
    s
}

/// The median of a list of seconds (the mean of the middle two for an even count).
pub fn median_s(v: &[i64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut v = v.to_vec();
    v.sort_unstable();
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] as f64 } else { (v[n / 2 - 1] + v[n / 2]) as f64 / 2.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticks(range: std::ops::Range<i64>, active: impl Fn(i64) -> bool) -> Vec<Tick> {
        let mut prev = false;
        range
            .map(|t| {
                let a = active(t);
                let k = Tick { t_s: t, active: a, raised: a && !prev };
                prev = a;
                k
            })
            .collect()
    }

    #[test]
    fn runs_closer_than_the_merge_gap_are_one_episode() {
        let mut inside: Vec<i64> = (100..110).collect();
        inside.extend(115..120); // 6 s out: merged
        inside.extend(300..305); // far: a second episode
        inside.push(104); // duplicates are harmless
        let t = Truth::new(inside);
        assert_eq!(t.episodes, vec![Episode { start_s: 100, end_s: 119 }, Episode { start_s: 300, end_s: 304 }]);
        assert!(t.loss_between(0, 100));
        assert!(!t.loss_between(0, 99));
        assert!(!t.loss_between(120, 299));
        assert!(t.loss_between(304, 1000));
    }

    #[test]
    fn detection_warning_time_and_false_alerts() {
        // a loss at 200..=210; an alert up from 150 to 215 (warning 50 s), and another
        // from 400 to 405 with no loss after it (false)
        let truth = Truth::new((200..=210).collect());
        let k = ticks(0..600, |t| (150..=215).contains(&t) || (400..=405).contains(&t));
        let s = score(&k, &truth);
        assert_eq!(s.events, 1);
        assert_eq!(s.detected, 1);
        assert_eq!(s.warnings_s, vec![50]);
        assert_eq!(s.alerts, 2);
        assert_eq!(s.false_alerts, 1);
    }

    #[test]
    fn an_alert_raised_at_the_loss_is_late_not_false_and_an_early_one_counts_120_s() {
        let truth = Truth::new((200..=210).collect());
        // raised at the first second inside: not a detection (no warning), not false
        let s = score(&ticks(0..600, |t| (200..=230).contains(&t)), &truth);
        assert_eq!((s.events, s.detected, s.late, s.alerts, s.false_alerts), (1, 0, 1, 1, 0));
        // raised after the episode ended: neither detected nor late, and false
        let s = score(&ticks(0..600, |t| (211..=230).contains(&t)), &truth);
        assert_eq!((s.events, s.detected, s.late, s.alerts, s.false_alerts), (1, 0, 0, 1, 1));
        // raised 130 s before and held: detected with the full 120 s, but the raise
        // itself is false: nothing is lost within 120 s of it
        let s = score(&ticks(0..600, |t| (70..=210).contains(&t)), &truth);
        assert_eq!(s.warnings_s, vec![120]);
        assert_eq!(s.false_alerts, 1, "no loss within 120 s of the raise at 70");
        let s = score(&ticks(0..600, |t| (80..=210).contains(&t)), &truth);
        assert_eq!((s.detected, s.false_alerts), (1, 0));
    }

    #[test]
    fn episodes_no_tick_could_warn_of_are_not_events() {
        let truth = Truth::new(vec![10, 11, 12, 500]);
        // ticks only from 10 on: the first episode is under way at the first tick; the
        // one at 500 has no tick within 120 s before it (ticks end at 300)
        let s = score(&ticks(10..300, |_| false), &truth);
        assert_eq!(s.events, 0);
        let s = score(&ticks(0..300, |_| false), &truth);
        assert_eq!((s.events, s.detected), (1, 0));
    }

    /// Two episodes 60 s apart: an alert up through the first and just after it is not a
    /// warning of the second unless it is up in the gap between them.
    #[test]
    fn an_alert_during_one_loss_does_not_warn_of_the_next() {
        let truth = Truth::new((200..=210).chain(270..=280).collect());
        assert_eq!(truth.episodes.len(), 2);
        let s = score(&ticks(0..600, |t| (200..=210).contains(&t)), &truth);
        assert_eq!((s.events, s.detected, s.late), (2, 0, 1));
        let s = score(&ticks(0..600, |t| (200..=215).contains(&t)), &truth);
        assert_eq!((s.events, s.detected), (2, 0), "down again 55 s before the second");
        let s = score(&ticks(0..600, |t| (200..=280).contains(&t)), &truth);
        assert_eq!((s.events, s.detected, s.warnings_s.clone()), (2, 1, vec![59]), "up from the first through the second: 59 s (from 211)");
    }

    #[test]
    fn an_alert_that_went_down_before_the_loss_is_no_warning() {
        let truth = Truth::new((200..=210).collect());
        let s = score(&ticks(0..600, |t| (150..=160).contains(&t)), &truth);
        assert_eq!((s.events, s.detected, s.alerts, s.false_alerts), (1, 0, 1, 0));
        // up, down, up again: the warning counts from the last raise
        let s = score(&ticks(0..600, |t| (150..=160).contains(&t) || (185..=205).contains(&t)), &truth);
        assert_eq!(s.warnings_s, vec![15]);
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median_s(&[]), None);
        assert_eq!(median_s(&[30, 10, 20]), Some(20.0));
        assert_eq!(median_s(&[40, 10, 20, 30]), Some(25.0));
    }
}
