//! Deterministic raw frames with a valid Mode S CRC (parity over the first 11 or 4 bytes,
//! ICAO Annex 10 vol. IV 3.1.2.3.3), shared by the store tests that need many distinct
//! frames without a decoder's view of them.

/// Frame `i` of `address`: a DF17 with `i` in its ME field (long), or a DF11 (short).
pub fn mode_s(long: bool, address: u32, i: u64) -> Vec<u8> {
    let mut b = if long {
        vec![0x8d, (address >> 16) as u8, (address >> 8) as u8, address as u8, 0x58, (i >> 8) as u8, i as u8, 0x5e, 0x1c, (i % 7) as u8, 0x61]
    } else {
        vec![0x5d, (address >> 16) as u8, (address >> 8) as u8, address as u8]
    };
    let c = trajair_core::modes::crc::checksum(&b);
    b.extend_from_slice(&[(c >> 16) as u8, (c >> 8) as u8, c as u8]);
    b
}
