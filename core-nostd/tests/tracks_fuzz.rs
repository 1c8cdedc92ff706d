//! Seeded random frames through the whole Mode S path into the aircraft table: 100,000
//! CRC-valid DF17/DF18 frames with random ME fields for a handful of addresses (so CPR pairs,
//! local decodes, surface frames and implausible jumps all happen), plus random short and
//! long frames with random parity. Nothing may panic, the table stays within its capacity,
//! and every emitted fix is a valid coordinate.
use trajair_core::modes::{self, crc, DecodeOptions};
use trajair_core::tracks::{AircraftTable, TrackerConfig};
use trajair_core::cpr::LatLon;

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

#[test]
fn random_frames_into_the_table() {
    let mut rng = Rng::new(0x1234_5678_9abc_def1);
    let options = DecodeOptions::default();
    let mut table: AircraftTable<16> =
        AircraftTable::new(TrackerConfig { receiver: Some(LatLon { lat: 59.7, lon: 32.5 }), ..TrackerConfig::default() });
    let (mut decoded, mut fixes) = (0u32, 0u32);
    let mut t = 0.0f64;
    for i in 0..100_000u32 {
        t += (rng.next_u64() % 2_000) as f64 / 1_000.0;
        let mut frame = [0u8; 14];
        for b in frame.iter_mut() {
            *b = rng.next_u64() as u8;
        }
        let len = if i % 4 == 3 {
            // Random short or long frame with random parity (mostly rejected or unknown address).
            if rng.next_u64() & 1 == 0 { 7 } else { 14 }
        } else {
            // DF17 or DF18, one of 24 addresses, ME type code biased to positions, valid CRC.
            frame[0] = if rng.next_u64() & 3 == 0 { 0x90 | (rng.next_u64() as u8 & 7) } else { 0x88 | (rng.next_u64() as u8 & 7) };
            let address = 0x400000 + (rng.next_u64() % 24) as u32;
            frame[1..4].copy_from_slice(&address.to_be_bytes()[1..]);
            let tc = [5u8, 7, 9, 11, 12, 18, 19, 20, 4, 28, 29, 31][(rng.next_u64() % 12) as usize];
            frame[4] = (tc << 3) | (frame[4] & 7);
            let parity = crc::checksum(&frame[..11]);
            frame[11..].copy_from_slice(&parity.to_be_bytes()[1..]);
            14
        };
        if let Ok(msg) = modes::decode(&frame[..len], &options) {
            decoded += 1;
            if let Some(fix) = table.update_modes(&msg, t) {
                fixes += 1;
                assert!((-90.0..=90.0).contains(&fix.lat) && (-180.0..=180.0).contains(&fix.lon), "{fix:?}");
            }
        }
        assert!(table.len() <= 16);
    }
    assert!(decoded > 70_000, "{decoded}");
    assert!(fixes > 100, "{fixes}");
    let s = table.stats();
    assert!(s.implausible + s.out_of_range + s.cpr_errors > 0, "{s:?}");
}
