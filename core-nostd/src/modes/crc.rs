//! Mode S CRC-24 (Annex 10 Vol. IV §3.1.2.3.3: generator polynomial 0x1FFF409, i.e. the
//! 24-bit remainder polynomial 0xFFF409), computed byte-wise from a 256-entry table, and
//! the syndrome tables that locate 1- and 2-bit errors.
//!
//! The code is linear, so the syndrome (remainder of the data xor the received parity) of
//! a frame with one flipped bit depends only on how far that bit is from the end of the
//! frame: one table of 112 syndromes serves both frame lengths (bit `k` of a 56-bit frame
//! sits where bit `k + 56` of a 112-bit frame does). The 112 syndromes are kept in a small
//! open-addressed hash table, so a 1-bit repair is one or two probes, not a scan.
//! Two-bit repair (off by default) tries each first bit and looks the rest up in that same
//! table: at most 112 probes, and only for frames whose CRC already failed.
//! Errors in the 5 DF bits are never "repaired": the DF chose the frame length.

/// The 24 low bits of the generator polynomial.
pub const POLY: u32 = 0xFF_F409;

const fn build_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u32) << 16;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x80_0000 != 0 {
                (c << 1) ^ POLY
            } else {
                c << 1
            };
            k += 1;
        }
        table[i] = c & 0xFF_FFFF;
        i += 1;
    }
    table
}

static TABLE: [u32; 256] = build_table();

/// Slicing-by-4 tables: `SLICES[k][v]` is the remainder of byte `v` followed by `k` zero
/// bytes, so four input bytes fold into the register with four independent lookups
/// (4 KiB of tables; the dependency chain per frame drops from 11 lookups to 5).
const fn build_slices() -> [[u32; 256]; 4] {
    let t0 = build_table();
    let mut out = [[0u32; 256]; 4];
    out[0] = t0;
    let mut k = 1;
    while k < 4 {
        let mut v = 0;
        while v < 256 {
            let prev = out[k - 1][v];
            // Append one zero byte to the remainder `prev`.
            out[k][v] = ((prev << 8) & 0xFF_FFFF) ^ t0[(prev >> 16) as usize];
            v += 1;
        }
        k += 1;
    }
    out
}

static SLICES: [[u32; 256]; 4] = build_slices();

const fn checksum_const(data: &[u8], table: &[u32; 256]) -> u32 {
    let mut crc = 0u32;
    let mut i = 0;
    while i < data.len() {
        crc = ((crc << 8) & 0xFF_FFFF) ^ table[(((crc >> 16) as u8) ^ data[i]) as usize];
        i += 1;
    }
    crc
}

/// CRC-24 remainder of `data` (the frame without its 24 parity bits).
#[inline]
pub fn checksum(data: &[u8]) -> u32 {
    let mut crc = 0u32;
    let mut chunks = data.chunks_exact(4);
    for c in &mut chunks {
        // The 24-bit register lines up with the first three of the four new bytes.
        let v = (crc << 8) ^ u32::from_be_bytes([c[0], c[1], c[2], c[3]]);
        crc = SLICES[3][(v >> 24) as usize]
            ^ SLICES[2][((v >> 16) & 0xFF) as usize]
            ^ SLICES[1][((v >> 8) & 0xFF) as usize]
            ^ SLICES[0][(v & 0xFF) as usize];
    }
    for &byte in chunks.remainder() {
        // `crc >> 16` is < 256 by construction, so the index is always in range.
        crc = ((crc << 8) & 0xFF_FFFF) ^ TABLE[usize::from(((crc >> 16) as u8) ^ byte)];
    }
    crc
}

/// Remainder of a whole frame: the checksum of everything but the last 3 bytes, xor those
/// 3 parity bytes. Zero for a good DF17/18; the address for address/parity DFs.
/// Frames shorter than 3 bytes give the xor of what there is (never a panic).
#[inline]
pub fn syndrome(frame: &[u8]) -> u32 {
    let split = frame.len().saturating_sub(3);
    let (data, parity) = frame.split_at(split);
    let parity = parity
        .iter()
        .fold(0u32, |acc, &b| (acc << 8) | u32::from(b));
    checksum(data) ^ parity
}

/// Syndrome of a single flipped bit at position `p` (0 = first bit) of a 112-bit frame.
const fn single_bit_syndromes() -> [u32; 112] {
    let table = build_table();
    let mut out = [0u32; 112];
    let mut p = 0;
    while p < 112 {
        if p < 88 {
            let mut frame = [0u8; 11];
            frame[p / 8] = 0x80 >> (p % 8);
            out[p] = checksum_const(&frame, &table);
        } else {
            out[p] = 1 << (111 - p);
        }
        p += 1;
    }
    out
}

/// Per-bit syndromes of a 112-bit frame (public so tests and encoders can check them).
pub static SINGLE_BIT_SYNDROMES: [u32; 112] = single_bit_syndromes();

const HASH_SLOTS: usize = 256;

#[inline]
const fn slot_of(syndrome: u32) -> usize {
    (syndrome.wrapping_mul(0x9E37_79B1) >> 24) as usize % HASH_SLOTS
}

/// Slot = `(syndrome << 8) | bit`; 0 = empty (no single-bit syndrome is 0).
const fn build_hash() -> [u32; HASH_SLOTS] {
    let syndromes = single_bit_syndromes();
    let mut slots = [0u32; HASH_SLOTS];
    let mut p = 0;
    while p < 112 {
        let mut s = slot_of(syndromes[p]);
        while slots[s] != 0 {
            s = (s + 1) % HASH_SLOTS;
        }
        slots[s] = (syndromes[p] << 8) | p as u32;
        p += 1;
    }
    slots
}

static HASH: [u32; HASH_SLOTS] = build_hash();

/// Position (in a 112-bit frame) of the single bit whose flip gives `syndrome`.
#[inline]
fn lookup_long_position(syndrome: u32) -> Option<usize> {
    if syndrome == 0 || syndrome > 0xFF_FFFF {
        return None;
    }
    let mut s = slot_of(syndrome);
    // The table is at most 112/256 full, so a probe sequence always meets an empty slot;
    // the bound only makes termination obvious.
    for _ in 0..HASH_SLOTS {
        let entry = HASH[s];
        if entry == 0 {
            return None;
        }
        if entry >> 8 == syndrome {
            return Some((entry & 0xFF) as usize);
        }
        s = (s + 1) % HASH_SLOTS;
    }
    None
}

/// Maps a 112-bit-frame position to a position in a frame of `bits` bits, refusing the
/// DF field and positions outside the frame.
#[inline]
fn to_frame_position(long_position: usize, bits: usize) -> Option<usize> {
    let offset = 112usize.checked_sub(bits)?;
    let p = long_position.checked_sub(offset)?;
    (p >= 5).then_some(p)
}

/// The bit (0 = first bit of the frame) whose flip explains `syndrome` in a frame of
/// `bits` bits (56 or 112), if exactly one bit outside the DF field does.
pub fn single_bit_error(syndrome: u32, bits: usize) -> Option<usize> {
    to_frame_position(lookup_long_position(syndrome)?, bits)
}

/// The two bits (a < b) whose flips explain `syndrome` in a frame of `bits` bits.
/// The Mode S code has a minimum distance above 4 for 112 bits, so the pair is unique
/// (tested in `two_bit_syndromes_are_unique`).
pub fn two_bit_error(syndrome: u32, bits: usize) -> Option<(usize, usize)> {
    let offset = 112usize.checked_sub(bits)?;
    for a in (offset + 5)..112 {
        let rest = syndrome ^ SINGLE_BIT_SYNDROMES.get(a).copied()?;
        if let Some(b) = lookup_long_position(rest) {
            if b > a {
                return Some((a - offset, b - offset));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::collections::HashMap;

    /// Bit-serial long division, written independently of the table.
    fn checksum_bitwise(data: &[u8]) -> u32 {
        let mut reg = 0u32;
        for &byte in data {
            for k in (0..8).rev() {
                let inbit = u32::from((byte >> k) & 1);
                let top = (reg >> 23) & 1;
                reg = (reg << 1) & 0xFF_FFFF;
                if top ^ inbit == 1 {
                    reg ^= POLY;
                }
            }
        }
        reg
    }

    #[test]
    fn table_matches_bitwise_division() {
        let mut x = 0x1234_5678u32;
        for len in 0..14 {
            let mut buf = [0u8; 14];
            for b in buf.iter_mut() {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *b = x as u8;
            }
            assert_eq!(
                checksum(&buf[..len]),
                checksum_bitwise(&buf[..len]),
                "len {len}"
            );
        }
    }

    #[test]
    fn known_remainders() {
        // the-1090mhz-riddle: remainder 0 and 0x10 (a corrupted frame).
        let good = [
            0x8D, 0x40, 0x6B, 0x90, 0x20, 0x15, 0xA6, 0x78, 0xD4, 0xD2, 0x20, 0xAA, 0x4B, 0xDA,
        ];
        assert_eq!(syndrome(&good), 0);
        let bad = [
            0x8D, 0x4C, 0xA2, 0x51, 0x20, 0x49, 0x94, 0xB1, 0xC3, 0x6E, 0x60, 0xA5, 0x34, 0x3D,
        ];
        assert_eq!(syndrome(&bad), 0x10);
        // DF11 5D484FDEA248F5: remainder = IID 22.
        assert_eq!(syndrome(&[0x5D, 0x48, 0x4F, 0xDE, 0xA2, 0x48, 0xF5]), 22);
    }

    #[test]
    fn every_single_bit_flip_is_located() {
        let good = [
            0x8D, 0x40, 0x6B, 0x90, 0x20, 0x15, 0xA6, 0x78, 0xD4, 0xD2, 0x20, 0xAA, 0x4B, 0xDA,
        ];
        for bit in 0..112 {
            let mut f = good;
            f[bit / 8] ^= 0x80 >> (bit % 8);
            let s = syndrome(&f);
            assert_eq!(s, SINGLE_BIT_SYNDROMES[bit]);
            let expect = if bit < 5 { None } else { Some(bit) };
            assert_eq!(single_bit_error(s, 112), expect, "bit {bit}");
        }
        let short = [0x5D, 0x48, 0x4F, 0xDE, 0xA2, 0x48, 0xF5 ^ 22];
        assert_eq!(syndrome(&short), 0);
        for bit in 0..56 {
            let mut f = short;
            f[bit / 8] ^= 0x80 >> (bit % 8);
            let expect = if bit < 5 { None } else { Some(bit) };
            assert_eq!(single_bit_error(syndrome(&f), 56), expect, "bit {bit}");
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn two_bit_syndromes_are_unique() {
        let mut seen: HashMap<u32, (usize, usize)> = HashMap::new();
        for (p, &s) in SINGLE_BIT_SYNDROMES.iter().enumerate() {
            assert!(seen.insert(s, (p, p)).is_none());
        }
        for a in 0..112 {
            for b in (a + 1)..112 {
                let s = SINGLE_BIT_SYNDROMES[a] ^ SINGLE_BIT_SYNDROMES[b];
                assert!(seen.insert(s, (a, b)).is_none(), "collision at {a},{b}");
                let expect = if a < 5 { None } else { Some((a, b)) };
                if a >= 5 {
                    assert_eq!(two_bit_error(s, 112), expect);
                }
            }
        }
    }
}
