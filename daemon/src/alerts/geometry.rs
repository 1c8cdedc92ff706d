//! One joint future of a pair: both aircraft's positions at 1 s from now (t = 0) to the
//! horizon, their separations, the first second inside a volume and the closest approach.
use super::Volume;

/// Seconds of future looked at (the prediction horizon).
pub const HORIZON_S: usize = trajair_core::protocol::HORIZON_S;
/// Seconds between predicted points.
pub const STEP_S: usize = trajair_core::protocol::PREDICTION_STEP_S;
/// Predicted points per aircraft (at 10, 20, ..., 120 s).
pub const PREDICTED_POINTS: usize = trajair_core::protocol::PREDICTED_POINTS;

/// Positions (x, y, z) km in the runway frame at t = 0, 1, ..., 120 s; index = seconds.
pub type Track1s = [[f64; 3]; HORIZON_S + 1];

/// A predicted future at 1 s: `last_observed` is t = 0, `predicted[k]` is t = 10 (k + 1) s,
/// and the seconds between are on the straight line between neighbouring points (the
/// model says nothing finer; a turn between two points is cut short by at most the
/// chord's sagitta, tens of metres at pattern speeds).
pub fn interpolate(last_observed: [f64; 3], predicted: &[[f64; 3]; PREDICTED_POINTS]) -> Track1s {
    let mut out = [[0.0; 3]; HORIZON_S + 1];
    for (t, p) in out.iter_mut().enumerate() {
        let k = t / STEP_S; // segment from point k (0 = the last observed) to k + 1
        let frac = (t % STEP_S) as f64 / STEP_S as f64;
        let from = if k == 0 { last_observed } else { predicted[k - 1] };
        if frac == 0.0 {
            *p = from;
            continue;
        }
        let to = predicted[k];
        for i in 0..3 {
            p[i] = from[i] + frac * (to[i] - from[i]);
        }
    }
    out
}

/// The last observed velocity held for the horizon: `previous` is 1 s before `last`
/// (the state-based projection DAIDALUS alerts on).
pub fn constant_velocity(previous: [f64; 3], last: [f64; 3]) -> Track1s {
    let v = [last[0] - previous[0], last[1] - previous[1], last[2] - previous[2]];
    let mut out = [[0.0; 3]; HORIZON_S + 1];
    for (t, p) in out.iter_mut().enumerate() {
        for i in 0..3 {
            p[i] = last[i] + t as f64 * v[i];
        }
    }
    out
}

/// Horizontal and vertical separation in metres of two runway-frame points in km.
pub fn separation(a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let h = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() * 1000.0;
    let v = (a[2] - b[2]).abs() * 1000.0;
    (h, v)
}

/// The closest approach of a joint future: the second at which the normalised distance
/// `max(h / H, v / V)` is smallest (the earliest such second), with both separations at
/// that second.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Closest {
    pub t_s: u32,
    pub horizontal_m: f64,
    pub vertical_m: f64,
    pub normalised: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeometry {
    /// The first second (0..=120) inside the volume, if any.
    pub first_loss_s: Option<u32>,
    pub closest: Closest,
}

/// The geometry of one joint future of a pair against `volume`.
pub fn pair_geometry(a: &Track1s, b: &Track1s, volume: &Volume) -> PairGeometry {
    let mut first_loss_s = None;
    let mut closest = Closest { t_s: 0, horizontal_m: f64::INFINITY, vertical_m: f64::INFINITY, normalised: f64::INFINITY };
    for (t, (pa, pb)) in a.iter().zip(b.iter()).enumerate() {
        let (h, v) = separation(*pa, *pb);
        let n = volume.normalised(h, v);
        if n < 1.0 && first_loss_s.is_none() {
            first_loss_s = Some(t as u32);
        }
        // `<` keeps the earliest of equal minima; a NaN position never becomes the minimum
        if n < closest.normalised {
            closest = Closest { t_s: t as u32, horizontal_m: h, vertical_m: v, normalised: n };
        }
    }
    PairGeometry { first_loss_s, closest }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(f: impl Fn(usize) -> [f64; 3]) -> [[f64; 3]; PREDICTED_POINTS] {
        std::array::from_fn(|k| f((k + 1) * STEP_S))
    }

    #[test]
    fn interpolation_hits_the_points_and_the_midpoints() {
        let pred = points(|t| [t as f64, 2.0 * t as f64, 0.5]);
        let tr = interpolate([0.0, 0.0, 0.3], &pred);
        assert_eq!(tr[0], [0.0, 0.0, 0.3]);
        assert_eq!(tr[10], [10.0, 20.0, 0.5]);
        assert_eq!(tr[120], [120.0, 240.0, 0.5]);
        assert!((tr[5][2] - 0.4).abs() < 1e-12, "halfway between the observed and the first point");
        assert!((tr[37][0] - 37.0).abs() < 1e-12 && (tr[37][1] - 74.0).abs() < 1e-12);
        // a bend at 60 s: the line goes to the corner and turns there
        let bent = points(|t| if t <= 60 { [t as f64, 0.0, 0.0] } else { [60.0, (t - 60) as f64, 0.0] });
        let tr = interpolate([0.0; 3], &bent);
        assert_eq!(tr[60], [60.0, 0.0, 0.0]);
        assert!((tr[65][1] - 5.0).abs() < 1e-12 && (tr[65][0] - 60.0).abs() < 1e-12);
    }

    #[test]
    fn constant_velocity_holds_the_last_second_s_velocity() {
        let tr = constant_velocity([1.0, 1.0, 0.5], [1.05, 0.98, 0.501]);
        assert_eq!(tr[0], [1.05, 0.98, 0.501]);
        assert!((tr[100][0] - 6.05).abs() < 1e-9);
        assert!((tr[100][1] + 1.02).abs() < 1e-9);
        assert!((tr[100][2] - 0.601).abs() < 1e-9);
    }

    /// Head-on at the same altitude: A east from x = -3 km, B west from x = +3 km, each at
    /// 50 m/s, 100 m apart laterally. The horizontal separation is
    /// sqrt((6000 - 100 t)^2 + 100^2) m; it drops below 457.2 m when
    /// 6000 - 100 t < sqrt(457.2^2 - 100^2) = 446.13 m, i.e. t > 55.54 s: first second 56.
    #[test]
    fn head_on_pair_loses_well_clear_at_the_computed_second_and_meets_at_60_s() {
        let a = constant_velocity([-3.05, 0.0, 0.6], [-3.0, 0.0, 0.6]);
        let b = constant_velocity([3.05, 0.1, 0.6], [3.0, 0.1, 0.6]);
        let g = pair_geometry(&a, &b, &Volume::WELL_CLEAR);
        assert_eq!(g.first_loss_s, Some(56));
        assert_eq!(g.closest.t_s, 60);
        assert!((g.closest.horizontal_m - 100.0).abs() < 1e-6);
        assert!(g.closest.vertical_m.abs() < 1e-9);
        // NMAC: 152.4 m horizontally: 6000 - 100 t < sqrt(152.4^2 - 100^2) = 115.0 -> t = 59
        let n = pair_geometry(&a, &b, &Volume::NMAC);
        assert_eq!(n.first_loss_s, Some(59));
    }

    /// The same crossing 200 m apart vertically is well clear (200 > 137.16 m) although
    /// the aircraft pass 100 m apart horizontally. The normalised distance is then v/V =
    /// 1.458 at every second where h/H is smaller; the closest approach is the earliest of
    /// those seconds.
    #[test]
    fn vertical_separation_keeps_a_crossing_clear() {
        let a = constant_velocity([-3.05, 0.0, 0.6], [-3.0, 0.0, 0.6]);
        let b = constant_velocity([3.05, 0.1, 0.8], [3.0, 0.1, 0.8]);
        let g = pair_geometry(&a, &b, &Volume::WELL_CLEAR);
        assert_eq!(g.first_loss_s, None);
        let vv = 200.0 / 137.16;
        assert!((g.closest.normalised - vv).abs() < 1e-6, "the vertical share bounds it");
        // h / H <= v / V from 6000 - 100 t <= sqrt((vv 457.2)^2 - 100^2) = 659.2 m: t >= 53.41
        assert_eq!(g.closest.t_s, 54);
    }

    #[test]
    fn diverging_pair_is_closest_now() {
        let a = constant_velocity([0.05, 0.0, 0.5], [0.0, 0.0, 0.5]);
        let b = constant_velocity([0.95, 0.0, 0.5], [1.0, 0.0, 0.5]);
        let g = pair_geometry(&a, &b, &Volume::WELL_CLEAR);
        assert_eq!(g.first_loss_s, None);
        assert_eq!(g.closest.t_s, 0);
        assert!((g.closest.horizontal_m - 1000.0).abs() < 1e-9);
    }
}
