//! Conflict advisories (issue 15): for a pair of aircraft and one prediction tick, how
//! likely they are to lose well-clear within the next 120 s, how soon and how close they
//! come; alert levels over that with hysteresis; and the scoring of alerts against what
//! really happened (`trajaird alerts-eval`). Pure code: no I/O, no tasks.
//!
//! Specification followed: RTCA DO-365 (Phase II, terminal area) well-clear, a cylinder of
//! 1,500 ft radius and ±450 ft height around each aircraft ([`Volume::WELL_CLEAR`]); the
//! severest level uses the near mid-air collision volume, 500 ft and ±100 ft
//! ([`Volume::NMAC`]). DO-365's time-based terms (tau, modified tau) are not used: inside
//! the terminal volume the distances alone define a loss, and the predicted futures give
//! the time to it directly.
//!
//! * [`geometry`]: one joint future of a pair at 1 s (the predicted 10 s points
//!   interpolated linearly), first time inside the volume and closest approach.
//! * [`assessment`]: N joint samples of a pair -> probability, time to loss, closest
//!   approach; the three methods ([`Method`]): the model's samples, a constant-velocity
//!   projection (DAIDALUS-like), and the separation now (Stratux-like).
//! * [`calibration`]: a level's mapping from the share of futures to an observed frequency.
//! * [`levels`]: configurable alert levels and the per-pair hysteresis state machine.
//! * [`live`]: the live loop's alerts: opened, updated, closed and scored per pair.
//! * [`scoring`]: loss episodes from the true 1 Hz separations, detections, warning times
//!   and false alerts.
pub mod assessment;
pub mod calibration;
pub mod geometry;
pub mod levels;
pub mod live;
pub mod scoring;

pub use assessment::{Method, PairAssessment};
pub use calibration::Calibration;
pub use geometry::{Closest, PairGeometry, Track1s};
pub use levels::{AlertState, Hysteresis, Level, LevelSet};

/// Metres per foot (international foot).
pub const M_PER_FT: f64 = 0.3048;

/// A protected volume around each aircraft: a loss is horizontal separation below
/// `horizontal_m` and vertical separation below `vertical_m`, both at once.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Volume {
    pub horizontal_m: f64,
    pub vertical_m: f64,
}

impl Volume {
    /// DO-365 Phase II terminal-area well-clear: 1,500 ft, 450 ft.
    pub const WELL_CLEAR: Volume = Volume { horizontal_m: 1500.0 * M_PER_FT, vertical_m: 450.0 * M_PER_FT };
    /// Near mid-air collision: 500 ft, 100 ft.
    pub const NMAC: Volume = Volume { horizontal_m: 500.0 * M_PER_FT, vertical_m: 100.0 * M_PER_FT };

    /// A validated volume: both sizes finite and positive.
    pub fn new(horizontal_m: f64, vertical_m: f64) -> Result<Self, AlertError> {
        let v = Volume { horizontal_m, vertical_m };
        v.validate()?;
        Ok(v)
    }

    pub fn validate(&self) -> Result<(), AlertError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if ok(self.horizontal_m) && ok(self.vertical_m) {
            Ok(())
        } else {
            Err(AlertError::BadVolume { horizontal_m: self.horizontal_m, vertical_m: self.vertical_m })
        }
    }

    /// The separation as a share of the volume: `max(h / H, v / V)`; below 1 is inside.
    /// One number for "how close", so that a closest approach is well defined when the
    /// horizontal and vertical minima fall at different times.
    pub fn normalised(&self, horizontal_m: f64, vertical_m: f64) -> f64 {
        (horizontal_m / self.horizontal_m).max(vertical_m / self.vertical_m)
    }

    /// Inside: both separations strictly below the volume's sizes.
    pub fn contains(&self, horizontal_m: f64, vertical_m: f64) -> bool {
        self.normalised(horizontal_m, vertical_m) < 1.0
    }
}

/// What the alerts code refuses.
#[derive(Debug, Clone, PartialEq)]
pub enum AlertError {
    BadVolume { horizontal_m: f64, vertical_m: f64 },
    /// A level's settings are out of range (`why` says which).
    BadLevel { name: String, why: &'static str },
    /// Two levels share a name.
    DuplicateLevel(String),
    NoLevels,
    BadHysteresis(&'static str),
    /// No samples, or the two aircraft have different numbers of them.
    Samples { a: usize, b: usize },
    /// A probability was asked of an assessment made for another volume.
    VolumeMismatch,
}

impl std::error::Error for AlertError {}

impl std::fmt::Display for AlertError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AlertError::BadVolume { horizontal_m, vertical_m } => write!(f, "volume {horizontal_m} m x {vertical_m} m: both sizes must be finite and positive"),
            AlertError::BadLevel { name, why } => write!(f, "alert level {name:?}: {why}"),
            AlertError::DuplicateLevel(n) => write!(f, "alert level {n:?} is defined twice"),
            AlertError::NoLevels => write!(f, "no alert levels"),
            AlertError::BadHysteresis(why) => write!(f, "hysteresis: {why}"),
            AlertError::Samples { a, b } => write!(f, "joint samples: {a} for one aircraft, {b} for the other (need the same number, at least 1)"),
            AlertError::VolumeMismatch => write!(f, "the assessment was made for another volume than the level's"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_volumes_are_do365_and_nmac_in_metres() {
        assert!((Volume::WELL_CLEAR.horizontal_m - 457.2).abs() < 1e-9);
        assert!((Volume::WELL_CLEAR.vertical_m - 137.16).abs() < 1e-9);
        assert!((Volume::NMAC.horizontal_m - 152.4).abs() < 1e-9);
        assert!((Volume::NMAC.vertical_m - 30.48).abs() < 1e-9);
    }

    #[test]
    fn inside_needs_both_separations_below_and_bad_sizes_are_refused() {
        let v = Volume::WELL_CLEAR;
        assert!(v.contains(400.0, 100.0));
        assert!(!v.contains(400.0, 140.0), "vertically clear");
        assert!(!v.contains(460.0, 0.0), "horizontally clear");
        assert!(!v.contains(v.horizontal_m, 0.0), "on the boundary is not inside");
        assert!(!v.contains(0.0, v.vertical_m), "on the boundary is not inside");
        assert!((v.normalised(228.6, 137.16) - 1.0).abs() < 1e-12);
        assert!(Volume::new(0.0, 10.0).is_err());
        assert!(Volume::new(10.0, f64::NAN).is_err());
        assert!(Volume::new(-1.0, 10.0).is_err());
        assert_eq!(Volume::new(10.0, 5.0), Ok(Volume { horizontal_m: 10.0, vertical_m: 5.0 }));
    }
}
