//! Verlet integration of predicted second differences into positions, TrajAirNet's
//! `acc_to_abs` (`docs/model-format.md` 4.8) in exact i32 arithmetic (1 mm units):
//!
//! `p_1 = 2 P10 - P0 + a_1`, `p_2 = 2 p_1 - P10 + a_2`, `p_k = 2 p_{k-1} - p_{k-2} + a_k`
//!
//! (note `P0`, the first observed point, and not the one before `P10`: the outputs are
//! 10 s apart and `P10 - P0` is the 10 s displacement). The recurrence adds no rounding of its
//! own; arithmetic saturates so absurd inputs cannot wrap.

/// Integrates `acc` (one axis) into `out` (same length), from the positions of the first
/// and last observed points.
pub fn integrate(first: i32, last: i32, acc: &[i32], out: &mut [i32]) {
    let mut prev2 = first;
    let mut prev1 = last;
    for (a, o) in acc.iter().zip(out.iter_mut()) {
        let p = prev1.saturating_mul(2).saturating_sub(prev2).saturating_add(*a);
        *o = p;
        prev2 = prev1;
        prev1 = p;
    }
}
