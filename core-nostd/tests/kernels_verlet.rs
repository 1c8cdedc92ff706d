//! Verlet integration against the float recurrence of `acc_to_abs`: exact (tolerance 0)
//! for integer inputs, which the f64 reference represents exactly at these magnitudes.
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::verlet::integrate;

#[test]
fn matches_float_recurrence_exactly() {
    let mut rng = Rng::new(9);
    for _ in 0..10_000 {
        let first = rng.below(20_000_000) as i32 - 10_000_000;
        let last = first + rng.below(2_000_000) as i32 - 1_000_000;
        let acc: Vec<i32> = (0..12).map(|_| rng.below(200_000) as i32 - 100_000).collect();
        let mut out = [0i32; 12];
        integrate(first, last, &acc, &mut out);
        let (mut p2, mut p1) = (first as f64, last as f64);
        for k in 0..12 {
            let p = 2.0 * p1 - p2 + acc[k] as f64;
            assert_eq!(out[k] as f64, p);
            p2 = p1;
            p1 = p;
        }
    }
}

#[test]
fn zero_acceleration_is_constant_velocity_from_the_first_point() {
    // P0 = 1000, P10 = 1500 mm: the 10 s displacement 500 continues every step
    let mut out = [0i32; 12];
    integrate(1000, 1500, &[0; 12], &mut out);
    let want: Vec<i32> = (1..=12).map(|k| 1500 + 500 * k).collect();
    assert_eq!(out.to_vec(), want);
}

#[test]
fn saturates_instead_of_wrapping() {
    let mut out = [0i32; 12];
    integrate(i32::MIN, i32::MAX, &[i32::MAX; 12], &mut out);
    assert!(out.iter().all(|&v| v == i32::MAX));
}
