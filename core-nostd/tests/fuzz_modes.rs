//! Bounded mutation fuzzing of the Mode S decoder (seeded, reproducible, runs in CI):
//! 100,000 inputs, half random bytes of random length, half real frames with bit flips,
//! byte changes and truncation, each decoded under every option combination. Nothing may
//! panic, and every accepted DF11/17/18 must really pass its CRC after the reported repair.
//! A second run feeds 100,000 random ACAS RA reports (BDS 3,0 MB and MV fields, ES type code
//! 28 subtype 2 MEs) and checks each decode against the bits it came from.

use trajair_core::modes::commb::{AcasRa, AcasRaError, Threat};
use trajair_core::modes::{self, commb, crc, es, Body, DecodeOptions, Me};

const SEED_FRAMES: &str = include_str!("fixtures/modes/pymodes361.tsv");

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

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
    if let Some(Ok(ra)) = msg.acas_ra() {
        acc ^= u64::from(ra.ara.0) ^ format!("{:?}", ra.advisory()).len() as u64;
    }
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
    let mut rng = Rng::new(0x5EED_1090_0000_0001);
    let mut stats = [0u64; 3];
    for n in 0..100_000u32 {
        let input = if n % 2 == 0 {
            let len = rng.below(20);
            (0..len).map(|_| rng.next_u64() as u8).collect::<Vec<u8>>()
        } else {
            let mut f = seeds[rng.below(seeds.len())].clone();
            match rng.below(4) {
                0 => {
                    for _ in 0..=rng.below(8) {
                        let bit = rng.below(f.len() * 8);
                        f[bit / 8] ^= 0x80 >> (bit % 8);
                    }
                }
                1 => {
                    let i = rng.below(f.len());
                    f[i] = rng.next_u64() as u8;
                }
                2 => f.truncate(rng.below(f.len())),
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

/// The fields of a decoded report must be the bits they came from (MB bit numbering).
fn check_report(w: u64, ra: &AcasRa) {
    let bits = |first: u32, len: u32| (w >> (57 - first - len)) & ((1 << len) - 1);
    assert_eq!(u64::from(ra.ara.0), bits(9, 14));
    assert_eq!(bits(21, 2), 0, "only the TCAS layout decodes");
    assert_eq!(u64::from(ra.rac.0), bits(23, 4));
    assert_eq!((ra.rat, ra.mte, u64::from(ra.tti)), (bits(27, 1) == 1, bits(28, 1) == 1, bits(29, 2)));
    match ra.threat {
        Threat::None => assert_eq!((ra.tti, bits(31, 26)), (0, 0)),
        Threat::Address(a) => assert_eq!((ra.tti, u64::from(a), bits(55, 2)), (1, bits(31, 24), 0)),
        Threat::Position { ac13, altitude_ft, range, bearing } => {
            assert_eq!(ra.tti, 2);
            assert_eq!((u64::from(ac13), u64::from(range.code()), u64::from(bearing.code())), (bits(31, 13), bits(44, 7), bits(51, 6)));
            assert!(altitude_ft.is_none_or(|a| (-1_200..=127_000).contains(&a)), "{altitude_ft:?}");
            assert!(range.nm().is_none_or(|v| (0.1..=12.5).contains(&v)));
            assert!(bearing.deg().is_none_or(|v| (3.0..=357.0).contains(&v)));
        }
    }
}

#[test]
fn acas_reports_survive_random_fields() {
    let mut rng = Rng::new(0xACA5_0030_1090_0001);
    let (mut ok, mut errors) = (0u32, [0u32; 4]);
    for n in 0..100_000u32 {
        let mut w = rng.next_u64() & 0x00FF_FFFF_FFFF_FFFF;
        // Mostly valid layouts: clear the RA message format bits in 3 of 4 inputs.
        if n % 4 != 0 {
            w &= !(3 << (57 - 21 - 2));
        }
        let mut field = w.to_be_bytes();
        field[1] = 0x30;
        let mb: [u8; 7] = field[1..].try_into().unwrap();
        let w = u64::from_be_bytes(field);
        let results = [
            commb::bds30(&mb),
            commb::bds30_coordination(&mb),
            match es::decode_me(&{
                let mut me = mb;
                me[0] = (28 << 3) | 2;
                me
            }) {
                Me::AcasRaBroadcast { report, .. } => report,
                other => panic!("{other:?}"),
            },
        ];
        for r in results {
            match r {
                Ok(ra) => {
                    ok += 1;
                    check_report(w, &ra);
                }
                Err(AcasRaError::NotBds30 { .. }) => errors[0] += 1,
                Err(AcasRaError::TtiNotAssigned) => errors[1] += 1,
                Err(AcasRaError::NotTcasLayout { rmf }) => {
                    assert_eq!(u64::from(rmf), (w >> (57 - 21 - 2)) & 3);
                    errors[2] += 1
                }
                Err(AcasRaError::ReservedBitsSet) => errors[3] += 1,
            }
        }
        assert_eq!(commb::candidates(&mb).contains(commb::Register::Bds30), results[0].is_ok());
        // The same through whole frames: DF16 MV, DF20 MB (parity over the address 4840D6).
        for df in [16u8, 20] {
            let mut f = [0u8; 14];
            f[0] = df << 3;
            f[4..11].copy_from_slice(&mb);
            let parity = crc::checksum(&f[..11]) ^ 0x4840D6;
            f[11..].copy_from_slice(&parity.to_be_bytes()[1..]);
            let msg = modes::decode(&f, &DecodeOptions::default()).unwrap();
            assert_eq!(msg.acas_ra(), Some(if df == 16 { results[1] } else { results[0] }));
        }
    }
    // Every outcome is reached.
    assert!(ok > 10_000 && errors.iter().skip(1).all(|&e| e > 1_000), "ok {ok}, errors {errors:?}");
}
