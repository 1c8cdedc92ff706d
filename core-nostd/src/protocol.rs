//! The TrajAir prediction protocol, defined once for the core, the daemon and the firmware
//! (castacks/trajairnet `train.py`/`test.py` defaults; docs/reference/trajairnet.md 1.1-1.2):
//! 11 observed points at 1 Hz (t-10 s ... t), 12 predicted points 10 s apart (+10 s ...
//! +120 s), and the tracker's silence timeout after which an aircraft is gone.

/// Observed points per agent (t-10 s ... t at 1 Hz).
pub const OBSERVED_POINTS: usize = 11;
/// Future seconds a window covers (and after which a prediction can be scored).
pub const HORIZON_S: usize = 120;
/// Seconds between predicted points.
pub const PREDICTION_STEP_S: usize = 10;
/// Predicted points per agent (+10 s ... +120 s).
pub const PREDICTED_POINTS: usize = HORIZON_S / PREDICTION_STEP_S;
/// Seconds of silence after which the tracker forgets an aircraft (dump1090-fa / readsb's
/// 300 s), and the daemon stops showing it.
pub const AIRCRAFT_GONE_AFTER_S: f64 = 300.0;

/// Twelve predicted (x, y, z) km points in the runway frame.
pub type Track12 = [[f64; 3]; PREDICTED_POINTS];

/// The paper's constant-velocity baseline (trajairnet.md 1.7): zero-acceleration Verlet
/// from the first and last observed points, `p_k = x10 + k (x10 - x0)`, k = 1..=12.
pub fn constant_velocity(obs: &[[f64; 3]; OBSERVED_POINTS]) -> Track12 {
    let (first, last) = (obs[0], obs[OBSERVED_POINTS - 1]);
    let mut t = [[0.0; 3]; PREDICTED_POINTS];
    for (k, p) in t.iter_mut().enumerate() {
        for i in 0..3 {
            p[i] = last[i] + (k + 1) as f64 * (last[i] - first[i]);
        }
    }
    t
}
