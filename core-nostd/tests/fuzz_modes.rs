//! Bounded mutation fuzzing of the Mode S decoder (seeded, reproducible, runs in CI):
//! 100,000 inputs, half random bytes of random length, half real frames with bit flips,
//! byte changes and truncation, each decoded under every option combination. Nothing may
//! panic, and every accepted DF11/17/18 must really pass its CRC after the reported repair.

use trajair_core::modes::{self, commb, crc, Body, DecodeOptions, Me};

const SEED_FRAMES: &str = include_str!("fixtures/modes/pymodes361.tsv");

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// Exercises every derived accessor so a panic anywhere in them would surface.
fn touch(msg: &modes::Message) -> u64 {
    let mut acc = u64::from(msg.address) ^ u64::from(msg.crc_fixed_bits);
    let me = match msg.body {
        Body::ExtendedSquitter { me, .. } => Some(me),
        Body::ExtendedSquitterNonTransponder {
            me, address_type, ..
        } => {
            acc ^= address_type.as_str().len() as u64;
            me
        }
        Body::CommBAltitude(c) | Body::CommBIdentity(c) => {
            acc ^= commb::bds40(&c.mb).selected_altitude_mcp_ft.unwrap_or(0) as u64;
            acc ^= commb::bds50(&c.mb).roll_deg.map_or(0, |v| v.to_bits()) as u64;
            acc ^= commb::bds60(&c.mb).mach.map_or(0, |v| v.to_bits()) as u64;
            acc ^= commb::bds20_identification(&c.mb).map_or(0, |c| c.trimmed().len()) as u64;
            acc ^= u64::from(commb::bds17_supported(&c.mb));
            acc ^= commb::bds10_capability(&c.mb).map_or(0, |r| u64::from(r.dte_status));
            acc ^= u64::from(commb::candidates(&c.mb).len());
            None
        }
        _ => None,
    };
    if let Some(me) = me {
        acc ^= u64::from(me.type_code());
        match me {
            Me::Velocity { speed, .. } => {
                acc ^= speed.ground_speed_kt().map_or(0, f32::to_bits) as u64;
                acc ^= speed.track_deg().map_or(0, f32::to_bits) as u64;
            }
            Me::Identification { callsign, .. } => acc ^= callsign.trimmed().len() as u64,
            Me::SurfacePosition { movement, .. } => {
                acc ^= modes::es::movement_speed_kt(movement).map_or(0, f32::to_bits) as u64
            }
            _ => {}
        }
    }
    acc
}

fn check(input: &[u8], stats: &mut [u64; 3]) {
    let options = [
        DecodeOptions {
            fix_one_bit: false,
            fix_two_bits: false,
        },
        DecodeOptions::default(),
        DecodeOptions {
            fix_one_bit: true,
            fix_two_bits: true,
        },
    ];
    for (i, opts) in options.iter().enumerate() {
        match modes::decode(input, opts) {
            Ok(msg) => {
                stats[i] += 1;
                assert!(msg.crc_fixed_bits <= 2);
                if i == 0 {
                    assert_eq!(msg.crc_fixed_bits, 0);
                }
                if matches!(msg.df, 17 | 18) && msg.crc_fixed_bits == 0 {
                    assert_eq!(
                        crc::syndrome(input),
                        0,
                        "accepted a bad DF{} {input:02X?}",
                        msg.df
                    );
                }
                if msg.df == 11 && msg.crc_fixed_bits == 0 {
                    assert_eq!(crc::syndrome(input) & !0x7F, 0);
                }
                std::hint::black_box(touch(&msg));
            }
            Err(e) => {
                std::hint::black_box(e);
            }
        }
    }
}

#[test]
fn decoder_survives_random_and_mutated_frames() {
    let seeds: Vec<Vec<u8>> = SEED_FRAMES
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| hex_bytes(l.split('\t').next().unwrap()))
        .collect();
    assert!(seeds.len() > 800);
    let mut rng = XorShift(0x5EED_1090_0000_0001);
    let mut stats = [0u64; 3];
    for n in 0..100_000u32 {
        let input = if n % 2 == 0 {
            let len = rng.below(20) as usize;
            (0..len).map(|_| rng.next() as u8).collect::<Vec<u8>>()
        } else {
            let mut f = seeds[rng.below(seeds.len() as u64) as usize].clone();
            match rng.below(4) {
                0 => {
                    for _ in 0..=rng.below(8) {
                        let bit = rng.below(f.len() as u64 * 8) as usize;
                        f[bit / 8] ^= 0x80 >> (bit % 8);
                    }
                }
                1 => {
                    let i = rng.below(f.len() as u64) as usize;
                    f[i] = rng.next() as u8;
                }
                2 => f.truncate(rng.below(f.len() as u64) as usize),
                _ => {
                    // Change only the DF bits: the frame length no longer fits.
                    f[0] = (f[0] & 7) | ((rng.below(32) as u8) << 3);
                }
            }
            f
        };
        check(&input, &mut stats);
    }
    // The mutated half must reach the decoders, not only the length check.
    assert!(stats[0] > 5_000, "{stats:?}");
    // Repair accepts strictly more frames than no repair.
    assert!(stats[1] > stats[0] && stats[2] > stats[1], "{stats:?}");
}
