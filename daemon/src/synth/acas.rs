//! Synthesised ACAS resolution advisories (`trajaird synth --acas-ra ID@SECOND`, Beast and
//! AVR): from scene second SECOND, aircraft ID is in a corrective RA against the nearest
//! other aircraft of that second, for [`ACTIVE_S`] seconds, then reports it terminated (RAT)
//! for [`TERMINATED_S`] more ("The 1090 MHz Riddle", ch. "ACAS": the transponder still
//! reports an RA for 18 s after ACAS terminates it). Every second of the event the aircraft sends the report
//! three ways (encoders in `modes`): the ES RA broadcast (DF17 TC 28/2), a DF16 coordination
//! reply (VDS 3,0, no threat identity) and a DF20 Comm-B reply (BDS 3,0).
//!
//! The RA: ARA bit 9 (active), 10 (corrective), 15 (positive), and 11 (downward sense) when
//! the threat is above, i.e. "descend" or "climb"; no RACs received; the threat by its
//! address (TTI 1), none when the aircraft is alone in that second.
use std::str::FromStr;

use trajair_core::modes::commb::{AcasRa, Ara, Rac, Threat};
use trajair_core::scene::SceneRow;

/// Seconds the RA is active.
pub const ACTIVE_S: i64 = 5;
/// Seconds it is then reported as terminated.
pub const TERMINATED_S: i64 = 18;

/// Aircraft `id` gets an RA at scene second `frame`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RaEvent {
    pub id: u32,
    pub frame: i64,
}

impl FromStr for RaEvent {
    type Err = String;

    /// `ID@SECOND`, e.g. `7@1200`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (id, frame) = s.split_once('@').ok_or_else(|| format!("{s:?}: expected ID@SECOND"))?;
        Ok(Self {
            id: id.trim().parse().map_err(|e| format!("{s:?}: aircraft ID: {e}"))?,
            frame: frame.trim().parse().map_err(|e| format!("{s:?}: scene second: {e}"))?,
        })
    }
}

/// The report `own` sends in its scene second, if an event of `events` covers it; `others`
/// are the other aircraft's rows of that second.
pub fn report(events: &[RaEvent], own: &SceneRow, others: &[&SceneRow]) -> Option<AcasRa> {
    let event = events.iter().find(|e| e.id == own.id && (e.frame..e.frame + ACTIVE_S + TERMINATED_S).contains(&own.frame))?;
    let dist2 = |r: &SceneRow| (r.x_km - own.x_km).powi(2) + (r.y_km - own.y_km).powi(2) + (r.z_km - own.z_km).powi(2);
    let threat = others.iter().filter(|r| r.id != own.id).min_by(|a, b| dist2(a).total_cmp(&dist2(b)));
    let descend = threat.is_some_and(|t| t.z_km > own.z_km);
    // ARA bit n (9..=22) is value bit 22 - n.
    let ara = (1 << 13) | (1 << 12) | (1 << 7) | if descend { 1 << 11 } else { 0 };
    Some(AcasRa {
        ara: Ara(ara),
        rac: Rac(0),
        rat: own.frame >= event.frame + ACTIVE_S,
        mte: false,
        tti: u8::from(threat.is_some()),
        threat: threat.map_or(Threat::None, |t| Threat::Address(t.id & 0xFF_FFFF)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::modes::commb::{Advisory, SingleRa};

    fn row(frame: i64, id: u32, z_km: f64) -> SceneRow {
        SceneRow { frame, id, x_km: 0.5, y_km: 0.0, z_km, wind_x: 0.0, wind_y: 0.0 }
    }

    #[test]
    fn events_parse_and_cover_their_seconds() {
        let e: RaEvent = "7@100".parse().unwrap();
        assert_eq!(e, RaEvent { id: 7, frame: 100 });
        assert!("7".parse::<RaEvent>().is_err() && "x@1".parse::<RaEvent>().is_err() && "7@y".parse::<RaEvent>().is_err());
        let (own, above, far) = (row(100, 7, 0.3), row(100, 9, 0.4), SceneRow { x_km: 5.0, ..row(100, 11, 0.1) });
        let ra = report(&[e], &own, &[&own, &above, &far]).unwrap();
        let descend = SingleRa { corrective: true, downward_sense: true, increased_rate: false, sense_reversal: false, altitude_crossing: false, positive: true };
        assert_eq!((ra.advisory(), ra.rat, ra.tti, ra.threat), (Advisory::Single(descend), false, 1, Threat::Address(9)));
        // Alone: climb, no threat identity; terminated after 5 s; over after 23 s.
        let ra = report(&[e], &row(105, 7, 0.3), &[]).unwrap();
        assert_eq!((ra.rat, ra.tti, ra.threat), (true, 0, Threat::None));
        assert!(matches!(ra.advisory(), Advisory::Single(SingleRa { downward_sense: false, .. })));
        assert_eq!(report(&[e], &row(123, 7, 0.3), &[]), None);
        assert_eq!(report(&[e], &row(99, 7, 0.3), &[]), None);
        assert_eq!(report(&[e], &row(100, 9, 0.3), &[]), None);
    }
}
