//! Bounded random / mutation "fuzz" tests for every framer and decoder (nightly cargo-fuzz is
//! not available here). Seeded, so a failure reproduces; ~1e5 inputs per target, a few
//! seconds in release. Checks: no panic, exact byte accounting after every push, bounded
//! pending state, emitted frames of legal sizes, and the same frames whatever the chunking.

use trajair_core::framing::{
    gdl90_fcs, AvrFramer, BeastFramer, Dump978Framer, Frame, FrameKind, Framer, Gdl90Framer,
    GDL90_MAX_LEN,
};
use trajair_core::{gdl90, uat};

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

const CASES: usize = 100_000;

fn legal_len(f: &Frame<'_>) -> bool {
    match f.kind {
        FrameKind::ModeAc => f.data.len() == 2,
        FrameKind::ModeSShort => f.data.len() == 7,
        FrameKind::ModeSLong => f.data.len() == 14,
        FrameKind::UatDownlink => f.data.len() == 18 || f.data.len() == 34,
        FrameKind::UatUplink => f.data.len() == 432,
        FrameKind::Gdl90 => !f.data.is_empty() && f.data.len() <= GDL90_MAX_LEN - 2,
    }
}

/// Feeds `input` in random chunks; checks the invariants; returns a digest of the frames.
fn feed(framer: &mut dyn Framer, input: &[u8], rng: &mut Rng, max_pending: usize) -> (u64, usize) {
    let mut digest = 0xcbf2_9ce4_8422_2325u64;
    let mut frames = 0;
    let mut sink = |f: Frame<'_>| {
        frames += 1;
        assert!(legal_len(&f), "{:?} of {} bytes", f.kind, f.data.len());
        for &b in f.data.iter().chain([f.kind.index() as u8].iter()) {
            digest = (digest ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
        // Beast decode uses the frames: the decoders must also survive them.
        match f.kind {
            FrameKind::UatDownlink => {
                let _ = uat::decode_downlink(f.data);
            }
            FrameKind::Gdl90 => {
                let _ = gdl90::decode(f.data);
            }
            _ => {}
        }
    };
    let mut rest = input;
    while !rest.is_empty() {
        let n = (rng.below(rest.len().min(64)) + 1).min(rest.len());
        let (head, tail) = rest.split_at(n);
        framer.push_bytes(head, &mut sink);
        rest = tail;
        let s = framer.stats();
        assert_eq!(
            s.frame_bytes + s.garbage_bytes + framer.pending_bytes() as u64,
            s.bytes,
            "{s:?}"
        );
        assert!(framer.pending_bytes() <= max_pending);
    }
    framer.finish_input(&mut sink);
    let s = framer.stats();
    assert_eq!(framer.pending_bytes(), 0);
    assert_eq!(s.frame_bytes + s.garbage_bytes, s.bytes);
    assert_eq!(s.bytes, input.len() as u64);
    (digest, frames)
}

/// Random edits biased towards the bytes each format treats specially.
fn mutate(rng: &mut Rng, data: &mut std::vec::Vec<u8>, special: &[u8]) {
    for _ in 0..rng.below(6) {
        let pos = rng.below(data.len() + 1);
        let b = if rng.below(2) == 0 {
            special[rng.below(special.len())]
        } else {
            rng.byte()
        };
        match rng.below(4) {
            0 => data.insert(pos, b),
            1 if pos < data.len() => {
                data.remove(pos);
            }
            2 if pos < data.len() => data[pos] = b,
            _ => data.truncate(pos),
        }
    }
}

/// Returns the number of frames emitted.
fn check_chunking_independent(
    make: &dyn Fn() -> std::boxed::Box<dyn Framer>,
    input: &[u8],
    rng: &mut Rng,
    max: usize,
) -> usize {
    let a = feed(&mut *make(), input, rng, max);
    let b = feed(&mut *make(), input, rng, max);
    assert_eq!(a, b, "frames depend on the chunking");
    a.1
}

fn beast_frame(rng: &mut Rng, out: &mut std::vec::Vec<u8>) {
    let (kind, len): (&[u8], usize) = match rng.below(6) {
        0 => (b"1", 2),
        1 => (b"2", 7),
        2 => (b"3", 14),
        3 => (b"4", 2),
        4 => (&[0xEC, b's'], 30),
        _ => (&[0xEC, b'l'], 48),
    };
    out.push(0x1a);
    out.extend_from_slice(kind);
    for _ in 0..7 + len {
        let b = if rng.below(8) == 0 { 0x1a } else { rng.byte() };
        out.push(b);
        if b == 0x1a {
            out.push(0x1a);
        }
    }
}

#[test]
fn beast_framer_survives_random_and_mutated_streams() {
    let mut rng = Rng::new(0x5eed_0001);
    let make = || std::boxed::Box::new(BeastFramer::new()) as std::boxed::Box<dyn Framer>;
    let mut frames = 0;
    for case in 0..CASES {
        let mut input = std::vec::Vec::new();
        if case % 4 == 0 {
            for _ in 0..rng.below(64) {
                input.push(if rng.below(4) == 0 { 0x1a } else { rng.byte() });
            }
        } else {
            for _ in 0..rng.below(4) + 1 {
                beast_frame(&mut rng, &mut input);
            }
            mutate(
                &mut rng,
                &mut input,
                &[0x1a, b'1', b'2', b'3', b'4', 0xEC, b's', b'l', b'u'],
            );
        }
        frames += check_chunking_independent(&make, &input, &mut rng, 1200);
    }
    assert!(
        frames > CASES / 4,
        "the generator must produce valid frames: {frames}"
    );
}

#[test]
fn avr_framer_survives_random_and_mutated_lines() {
    let mut rng = Rng::new(0x5eed_0002);
    let make = || std::boxed::Box::new(AvrFramer::new()) as std::boxed::Box<dyn Framer>;
    let hex = b"0123456789abcdefABCDEF";
    let mut frames = 0;
    for case in 0..CASES {
        let mut input = std::vec::Vec::new();
        if case % 4 == 0 {
            for _ in 0..rng.below(80) {
                input.push(rng.byte());
            }
        } else {
            for _ in 0..rng.below(3) + 1 {
                let (lead, n) =
                    [(b'*', 28), (b'*', 14), (b'@', 40), (b'<', 42), (b'*', 4)][rng.below(5)];
                input.push(lead);
                for _ in 0..n {
                    input.push(hex[rng.below(hex.len())]);
                }
                input.extend_from_slice([&b";\n"[..], b";rs=1;ss=A0;\r\n", b";\r"][rng.below(3)]);
            }
            mutate(&mut rng, &mut input, b"*@<;=\r\n0aF");
        }
        frames += check_chunking_independent(&make, &input, &mut rng, 128);
    }
    assert!(
        frames > CASES / 4,
        "the generator must produce valid frames: {frames}"
    );
}

#[test]
fn dump978_framer_survives_random_and_mutated_lines() {
    let mut rng = Rng::new(0x5eed_0003);
    let make = || std::boxed::Box::new(Dump978Framer::new()) as std::boxed::Box<dyn Framer>;
    let hex = b"0123456789abcdef";
    let mut frames = 0;
    for case in 0..CASES / 4 {
        let mut input = std::vec::Vec::new();
        if case % 4 == 0 {
            for _ in 0..rng.below(200) {
                input.push(rng.byte());
            }
        } else {
            for _ in 0..rng.below(3) + 1 {
                let (lead, n) = [(b'-', 36), (b'-', 68), (b'+', 864)][rng.below(3)];
                if rng.below(4) == 0 {
                    input.extend_from_slice(b"1234,");
                }
                input.push(lead);
                for _ in 0..n {
                    input.push(hex[rng.below(hex.len())]);
                }
                input.extend_from_slice(
                    [&b";\n"[..], b";rs=3;rssi=-20.5;t=1700000000.123;\n"][rng.below(2)],
                );
            }
            mutate(&mut rng, &mut input, b"-+!;=,\r\n.t");
        }
        frames += check_chunking_independent(&make, &input, &mut rng, 1024);
    }
    assert!(
        frames > CASES / 16,
        "the generator must produce valid frames: {frames}"
    );
}

#[test]
fn gdl90_framer_survives_random_and_mutated_frames() {
    let mut rng = Rng::new(0x5eed_0004);
    let make = || std::boxed::Box::new(Gdl90Framer::new()) as std::boxed::Box<dyn Framer>;
    let mut frames = 0;
    for case in 0..CASES {
        let mut input = std::vec::Vec::new();
        if case % 4 == 0 {
            for _ in 0..rng.below(80) {
                input.push(if rng.below(4) == 0 { 0x7E } else { rng.byte() });
            }
        } else {
            for _ in 0..rng.below(3) + 1 {
                let id = [0u8, 10, 11, 20, 7, 30, 31, 0xCC][rng.below(8)];
                let len = [7usize, 28, 5, 28, 436, 22, 38, 2][rng.below(8)];
                let mut msg = std::vec![id];
                for _ in 1..len {
                    msg.push(if rng.below(8) == 0 { 0x7D } else { rng.byte() });
                }
                let fcs = gdl90_fcs(&msg).to_le_bytes();
                input.push(0x7E);
                for &b in msg.iter().chain(fcs.iter()) {
                    if b == 0x7D || b == 0x7E {
                        input.extend_from_slice(&[0x7D, b ^ 0x20]);
                    } else {
                        input.push(b);
                    }
                }
                input.push(0x7E);
            }
            mutate(&mut rng, &mut input, &[0x7E, 0x7D, 0x5E, 0x5D]);
        }
        frames += check_chunking_independent(&make, &input, &mut rng, 2 * GDL90_MAX_LEN + 8);
    }
    assert!(
        frames > CASES / 4,
        "the generator must produce valid frames: {frames}"
    );
}

#[test]
fn uat_and_gdl90_decoders_survive_arbitrary_payloads() {
    let mut rng = Rng::new(0x5eed_0005);
    let mut decoded = 0;
    for _ in 0..CASES {
        let len = [18, 34, 432, rng.below(40)][rng.below(4)];
        let data: std::vec::Vec<u8> = (0..len).map(|_| rng.byte()).collect();
        if uat::decode_downlink(&data).is_ok() {
            decoded += 1;
        }
        let _ = uat::recognise_uplink(&data);
        let mut msg = data.clone();
        if let Some(first) = msg.first_mut() {
            *first = [0u8, 7, 10, 11, 20, 30, 31, rng.byte()][rng.below(8)];
        }
        let _ = gdl90::decode(&msg);
        for len in [7usize, 28, 5, 436, 22, 38] {
            let mut sized = msg.clone();
            sized.resize(len, rng.byte());
            let _ = gdl90::decode(&sized);
        }
    }
    assert!(
        decoded > CASES / 10,
        "random 18/34-byte payloads mostly decode: {decoded}"
    );
}

#[test]
fn framer_state_is_bounded() {
    // Everything a framer holds is inline and fixed: these are its whole memory.
    std::println!(
        "sizes: beast {} avr {} dump978 {} gdl90 {}",
        core::mem::size_of::<BeastFramer>(),
        core::mem::size_of::<AvrFramer>(),
        core::mem::size_of::<Dump978Framer>(),
        core::mem::size_of::<Gdl90Framer>()
    );
    assert!(core::mem::size_of::<BeastFramer>() <= 1_200);
    assert!(core::mem::size_of::<AvrFramer>() <= 300);
    assert!(core::mem::size_of::<Dump978Framer>() <= 1_700);
    assert!(core::mem::size_of::<Gdl90Framer>() <= 700);
}
