//! Alert levels and the per-pair hysteresis that keeps an alert from flickering on and off
//! at a threshold and from lingering once the danger is gone.
//!
//! A level's condition at a tick: the probability of losing its volume within its
//! `max_time_to_loss_s` is at least `min_probability`. The alert is raised at the first
//! tick the condition holds (no delay: the time to loss is what the alert is for). It is
//! lowered at the first tick at which the probability has been *clearly* below the
//! threshold (below `min_probability - margin`) for `hold_s` seconds; a probability
//! hovering just under the threshold keeps it. A pair not seen for more than
//! `forget_after_s` starts again lowered.
use super::assessment::PairAssessment;
use super::calibration::Calibration;
use super::{AlertError, Volume};
use super::geometry::HORIZON_S;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    pub name: String,
    pub min_probability: f64,
    pub max_time_to_loss_s: u32,
    pub volume: Volume,
    /// The mapping from this level's share of futures to an observed frequency, measured
    /// for one model on validation scenes (`alerts-eval --calibrate`); reported beside the
    /// share, never used to raise the alert.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

impl Level {
    /// The probability this level's condition compares, from an assessment made for the
    /// level's volume.
    pub fn probability(&self, a: &PairAssessment) -> Result<f64, AlertError> {
        if a.volume != self.volume {
            return Err(AlertError::VolumeMismatch);
        }
        Ok(a.probability_within(self.max_time_to_loss_s))
    }

    fn validate(&self) -> Result<(), AlertError> {
        let bad = |why| Err(AlertError::BadLevel { name: self.name.clone(), why });
        if self.name.is_empty() {
            return bad("empty name");
        }
        if !(self.min_probability > 0.0 && self.min_probability <= 1.0) {
            return bad("min_probability must be in (0, 1]");
        }
        if self.max_time_to_loss_s > HORIZON_S as u32 {
            return bad("max_time_to_loss_s beyond the 120 s horizon");
        }
        if let Some(c) = &self.calibration {
            c.validate(&self.name)?;
        }
        self.volume.validate()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Hysteresis {
    /// Seconds the probability must stay clearly below the threshold before lowering.
    pub hold_s: i64,
    /// How far below `min_probability` counts as clearly below.
    pub margin: f64,
    /// A pair unseen for longer than this starts again with no alert.
    pub forget_after_s: i64,
}

impl Default for Hysteresis {
    /// 10 s hold (one pattern turn's worth of jitter in the predictions without keeping a
    /// passed conflict alive for long); margin 0.1, half a sample of five; forget after the
    /// horizon.
    fn default() -> Self {
        Hysteresis { hold_s: 10, margin: 0.1, forget_after_s: HORIZON_S as i64 }
    }
}

/// The levels, lowest first, and one hysteresis for all of them.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LevelSet {
    pub levels: Vec<Level>,
    #[serde(default)]
    pub hysteresis: Hysteresis,
}

impl Default for LevelSet {
    /// * `advisory`: well-clear lost within 120 s in at least 20 % of the futures (one
    ///   mode of five): something to look at.
    /// * `caution`: well-clear lost within 60 s in at least 40 %.
    /// * `warning`: NMAC within 30 s in at least 40 %.
    fn default() -> Self {
        let level = |name: &str, p, t, volume| Level { name: name.into(), min_probability: p, max_time_to_loss_s: t, volume, calibration: default_calibration(name) };
        LevelSet {
            levels: vec![
                level("advisory", 0.2, 120, Volume::WELL_CLEAR),
                level("caution", 0.4, 60, Volume::WELL_CLEAR),
                level("warning", 0.4, 30, Volume::NMAC),
            ],
            hysteresis: Hysteresis::default(),
        }
    }
}

/// The predictor id of the compiled-in model (`predict::model::DEFAULT_MODEL_ID`, which a
/// test keeps equal), for which the default levels carry their calibration.
pub const DEFAULT_CALIBRATION_MODEL: &str = "models/edge-w5e-q2.tjq8";

/// The default levels' calibration for the compiled-in model: the isotonic fits measured by
/// `alerts-eval --calibrate` for `edge-w5e-q2` on the 76 scene files its training (like
/// edge-a's and m4-all's before it) held out for validation (docs/alerts/validation-scenes.txt;
/// README, "Calibration"). The warning level has none: 29 NMAC-loss ticks above share 0,
/// under the 30 the command asks for.
fn default_calibration(name: &str) -> Option<Calibration> {
    let points: &[[f64; 2]] = match name {
        "advisory" => &[[0.0, 0.0080], [0.2, 0.0931], [0.4, 0.1204], [0.6, 0.2347], [0.8, 0.3446], [1.0, 0.6442]],
        "caution" => &[[0.0, 0.0023], [0.2, 0.0266], [0.4, 0.1150], [0.6, 0.3523], [0.8, 0.4103], [1.0, 0.8871]],
        _ => return None,
    };
    Some(Calibration { model_id: DEFAULT_CALIBRATION_MODEL.to_string(), points: points.to_vec() })
}

impl LevelSet {
    pub fn validate(&self) -> Result<(), AlertError> {
        if self.levels.is_empty() {
            return Err(AlertError::NoLevels);
        }
        for (i, l) in self.levels.iter().enumerate() {
            l.validate()?;
            if self.levels[..i].iter().any(|o| o.name == l.name) {
                return Err(AlertError::DuplicateLevel(l.name.clone()));
            }
        }
        let h = &self.hysteresis;
        if h.hold_s < 0 {
            return Err(AlertError::BadHysteresis("hold_s must not be negative"));
        }
        if !(h.margin.is_finite() && (0.0..1.0).contains(&h.margin)) {
            return Err(AlertError::BadHysteresis("margin must be in [0, 1)"));
        }
        if h.forget_after_s < h.hold_s {
            return Err(AlertError::BadHysteresis("forget_after_s must be at least hold_s"));
        }
        Ok(())
    }

    /// The distinct volumes of the levels (one assessment per volume per tick).
    pub fn volumes(&self) -> Vec<Volume> {
        let mut v: Vec<Volume> = Vec::new();
        for l in &self.levels {
            if !v.contains(&l.volume) {
                v.push(l.volume);
            }
        }
        v
    }
}

/// What one tick did to an alert.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// The alert is up after this tick.
    pub active: bool,
    /// It went up at this tick.
    pub raised: bool,
    /// It went down at this tick (or before it, when the pair had been unseen too long).
    pub lowered: bool,
}

/// One pair's alert at one level.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AlertState {
    active: bool,
    /// The last tick at which the probability was not clearly below the threshold.
    last_busy_s: i64,
    last_tick_s: Option<i64>,
}

impl AlertState {
    pub fn active(&self) -> bool {
        self.active
    }

    /// Advances to the tick at `t_s` (seconds, increasing) with this tick's probability
    /// for the level's condition.
    pub fn update(&mut self, t_s: i64, probability: f64, min_probability: f64, h: &Hysteresis) -> Step {
        let mut lowered = false;
        if let Some(last) = self.last_tick_s {
            if self.active && t_s - last > h.forget_after_s {
                self.active = false;
                lowered = true;
            }
        }
        self.last_tick_s = Some(t_s);
        let holds = probability >= min_probability;
        let busy = probability >= min_probability - h.margin;
        if !self.active {
            if holds {
                self.active = true;
                self.last_busy_s = t_s;
                return Step { active: true, raised: true, lowered };
            }
            return Step { active: false, raised: false, lowered };
        }
        if busy {
            self.last_busy_s = t_s;
        } else if t_s - self.last_busy_s >= h.hold_s {
            self.active = false;
            return Step { active: false, raised: false, lowered: true };
        }
        Step { active: true, raised: false, lowered }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_calibration_names_the_compiled_in_model_and_is_valid() {
        assert_eq!(DEFAULT_CALIBRATION_MODEL, crate::predict::model::DEFAULT_MODEL_ID);
        let d = LevelSet::default();
        d.validate().unwrap();
        let calibrated: Vec<&str> = d.levels.iter().filter(|l| l.calibration.is_some()).map(|l| l.name.as_str()).collect();
        assert_eq!(calibrated, ["advisory", "caution"]);
        // A bad calibration in a configured level is refused like any other bad setting.
        let mut bad = d.clone();
        bad.levels[0].calibration.as_mut().unwrap().points.reverse();
        assert!(matches!(bad.validate(), Err(AlertError::BadLevel { .. })));
    }

    fn run(probabilities: &[f64], min_p: f64, h: &Hysteresis) -> (Vec<bool>, usize) {
        let mut s = AlertState::default();
        let mut raises = 0;
        let active = probabilities
            .iter()
            .enumerate()
            .map(|(t, &p)| {
                let step = s.update(t as i64, p, min_p, h);
                raises += step.raised as usize;
                step.active
            })
            .collect();
        (active, raises)
    }

    /// Probability alternating 0.4 / 0.2 around a 0.4 threshold, every second: without
    /// hysteresis (hold 0, margin 0) that is 10 raises in 20 s; with it, one alert.
    #[test]
    fn alternating_probability_does_not_flicker() {
        let p: Vec<f64> = (0..20).map(|t| if t % 2 == 0 { 0.4 } else { 0.2 }).collect();
        let bare = Hysteresis { hold_s: 0, margin: 0.0, forget_after_s: 120 };
        let (_, raises) = run(&p, 0.4, &bare);
        assert_eq!(raises, 10, "the sequence flickers without hysteresis");
        let (active, raises) = run(&p, 0.4, &Hysteresis::default());
        assert_eq!(raises, 1);
        assert!(active.iter().all(|a| *a));
    }

    /// Just under the threshold (within the margin) keeps the alert; only clearly below
    /// for the hold time lowers it, exactly `hold_s` after the last busy tick.
    #[test]
    fn hovering_keeps_and_clearly_below_lowers_after_the_hold() {
        let h = Hysteresis { hold_s: 10, margin: 0.1, forget_after_s: 120 };
        let mut p = vec![0.6; 3];
        p.extend([0.35; 30]); // within the margin of 0.4: stays up
        p.extend([0.0; 15]); // clearly below from t = 33: down at t = 32 + 10 = 42
        let (active, raises) = run(&p, 0.4, &h);
        assert_eq!(raises, 1);
        assert!(active[..42].iter().all(|a| *a));
        assert!(active[42..].iter().all(|a| !*a), "does not linger past the hold");
    }

    /// A short dip clearly below (shorter than the hold) between two conflicts is one
    /// alert; a dip longer than the hold makes two.
    #[test]
    fn dips_shorter_than_the_hold_are_bridged() {
        let h = Hysteresis::default();
        let mut p = vec![1.0; 5];
        p.extend([0.0; 9]);
        p.extend([1.0; 5]);
        assert_eq!(run(&p, 0.4, &h).1, 1);
        let mut p = vec![1.0; 5];
        p.extend([0.0; 12]);
        p.extend([1.0; 5]);
        assert_eq!(run(&p, 0.4, &h).1, 2);
    }

    #[test]
    fn a_pair_unseen_too_long_starts_lowered() {
        let h = Hysteresis::default();
        let mut s = AlertState::default();
        assert!(s.update(0, 1.0, 0.4, &h).raised);
        let step = s.update(500, 0.35, 0.4, &h);
        assert!(step.lowered && !step.active, "forgotten, and 0.35 does not raise");
        let step = s.update(501, 0.5, 0.4, &h);
        assert!(step.raised);
    }

    #[test]
    fn default_levels_validate_and_bad_ones_are_refused_by_name() {
        let d = LevelSet::default();
        d.validate().unwrap();
        assert_eq!(d.volumes(), vec![Volume::WELL_CLEAR, Volume::NMAC]);
        let mut bad = d.clone();
        bad.levels[1].min_probability = 0.0;
        assert_eq!(bad.validate(), Err(AlertError::BadLevel { name: "caution".into(), why: "min_probability must be in (0, 1]" }));
        let mut bad = d.clone();
        bad.levels[2].max_time_to_loss_s = 121;
        assert!(matches!(bad.validate(), Err(AlertError::BadLevel { .. })));
        let mut bad = d.clone();
        bad.levels[2].name = "advisory".into();
        assert_eq!(bad.validate(), Err(AlertError::DuplicateLevel("advisory".into())));
        let mut bad = d.clone();
        bad.hysteresis.margin = 1.5;
        assert!(matches!(bad.validate(), Err(AlertError::BadHysteresis(_))));
        assert_eq!(LevelSet { levels: vec![], hysteresis: Hysteresis::default() }.validate(), Err(AlertError::NoLevels));
    }

    #[test]
    fn a_level_refuses_an_assessment_of_another_volume() {
        let d = LevelSet::default();
        let a = PairAssessment::present([0.0; 3], [0.1, 0.0, 0.0], Volume::WELL_CLEAR).unwrap();
        assert_eq!(d.levels[0].probability(&a), Ok(1.0));
        assert_eq!(d.levels[2].probability(&a), Err(AlertError::VolumeMismatch));
    }
}
