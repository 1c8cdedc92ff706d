//! Beast binary framer: escapes, every frame type, the ADSBee 0x1a 0xEC UAT extension,
//! resync on a lone 0x1a, timestamps and signal bytes, byte accounting.

use trajair_core::framing::{BeastFramer, FrameKind, Framer};

/// Builds one Beast frame: 0x1a, type (plus UAT subtype), then the escaped body.
fn beast(kind: &[u8], ts: u64, signal: u8, payload: &[u8]) -> std::vec::Vec<u8> {
    let mut out = std::vec![0x1a];
    out.extend_from_slice(kind);
    let ts = ts.to_be_bytes();
    for &b in ts[2..].iter().chain([signal].iter()).chain(payload) {
        out.push(b);
        if b == 0x1a {
            out.push(0x1a);
        }
    }
    out
}

#[derive(Debug, PartialEq)]
struct Got {
    kind: FrameKind,
    ts: Option<u64>,
    signal: Option<u8>,
    data: std::vec::Vec<u8>,
}

fn run(wire: &[u8], chunk: usize) -> (std::vec::Vec<Got>, BeastFramer) {
    let mut framer = BeastFramer::new();
    let mut got = std::vec::Vec::new();
    for piece in wire.chunks(chunk.max(1)) {
        framer.push(piece, |f| {
            got.push(Got {
                kind: f.kind,
                ts: f.timestamp,
                signal: f.signal,
                data: f.data.to_vec(),
            })
        });
    }
    (got, framer)
}

const LONG: [u8; 14] = [
    0x8D, 0x48, 0x40, 0xD6, 0x20, 0x2C, 0xC3, 0x71, 0xC3, 0x2C, 0xE0, 0x57, 0x60, 0x98,
];

#[test]
fn every_type_with_timestamp_signal_and_escapes() {
    let mut wire = std::vec::Vec::new();
    wire.extend(beast(b"1", 0x0000_0000_0001, 0x40, &[0x1a, 0x09]));
    wire.extend(beast(
        b"2",
        0x1a1a_1a1a_1a1a,
        0x1a,
        &[0x5D, 0x48, 0x4F, 0xDE, 0xA2, 0x48, 0xF5],
    ));
    wire.extend(beast(b"4", 0xFFFF_FFFF_FFFF, 0, &[0x00, 0x7F])); // status: counted, not emitted
    wire.extend(beast(b"3", 0x0123_4567_89AB, 0xFF, &LONG));
    for chunk in [1, 2, 5, 1000] {
        let (got, framer) = run(&wire, chunk);
        assert_eq!(got.len(), 3, "chunk {chunk}");
        assert_eq!(
            got[0],
            Got {
                kind: FrameKind::ModeAc,
                ts: Some(1),
                signal: Some(0x40),
                data: std::vec![0x1a, 0x09]
            }
        );
        assert_eq!(got[1].kind, FrameKind::ModeSShort);
        assert_eq!(got[1].ts, Some(0x1a1a_1a1a_1a1a));
        assert_eq!(got[1].signal, Some(0x1a));
        assert_eq!(got[1].data, [0x5D, 0x48, 0x4F, 0xDE, 0xA2, 0x48, 0xF5]);
        assert_eq!(
            got[2],
            Got {
                kind: FrameKind::ModeSLong,
                ts: Some(0x0123_4567_89AB),
                signal: Some(0xFF),
                data: LONG.to_vec()
            }
        );
        let s = framer.stats();
        assert_eq!(
            s.escapes,
            1 + 7,
            "one in the A/C payload, six in the ts, one signal"
        );
        assert_eq!(s.status, 1);
        assert_eq!(s.garbage_bytes, 0);
        assert_eq!(s.frame_bytes, wire.len() as u64);
        assert_eq!(s.resyncs, 0);
    }
}

#[test]
fn lone_escape_resyncs_and_counts_the_truncated_frame() {
    let good = beast(b"3", 7, 9, &LONG);
    let mut wire = good[..10].to_vec(); // a long frame cut after 8 body bytes
    wire.extend(&good); // a new frame starts: the first 0x1a is "lone" inside the cut one
    wire.extend([0x00, 0x33, 0x44]); // noise
    wire.extend(&good);
    let (got, framer) = run(&wire, 3);
    assert_eq!(got.len(), 2);
    assert!(got.iter().all(|g| g.data == LONG && g.ts == Some(7)));
    let s = framer.stats();
    assert_eq!(s.truncated, 1);
    assert_eq!(s.resyncs, 2, "one for the cut frame, one for the noise run");
    assert_eq!(s.garbage_bytes, 10 + 3);
    assert_eq!(s.frame_bytes + s.garbage_bytes, wire.len() as u64);
}

#[test]
fn unknown_types_and_escaped_bytes_outside_frames_are_garbage() {
    let good = beast(b"2", 1, 2, &[1, 2, 3, 4, 5, 6, 7]);
    let mut wire = std::vec![0x1a, 0x1a, 0x1a, b'5', 0x01, 0x02];
    wire.extend(&good);
    wire.extend([0x1a, 0xe3, 1, 2, 3, 4, 5, 6, 7, 8]); // readsb receiver-ID prefix: skipped
    wire.extend(&good);
    let (got, framer) = run(&wire, 1);
    assert_eq!(got.len(), 2);
    let s = framer.stats();
    assert_eq!(s.count(FrameKind::ModeSShort), 2);
    assert_eq!(s.garbage_bytes, 6 + 10);
    assert_eq!(s.frame_bytes + s.garbage_bytes, wire.len() as u64);
}

#[test]
fn adsbee_uat_extension_frames_downlinks_and_uplinks() {
    // 0x1a 0xEC 's'|'l'|'u' <ts> <signal> <30 | 48 | 552 bytes as on air>; we keep the data part.
    let mut short = [0u8; 30];
    for (i, b) in short.iter_mut().enumerate() {
        *b = i as u8 + 0x10; // includes 0x1a at i = 10: escaped
    }
    let mut long = [0u8; 48];
    long[0] = 0x08;
    long[33] = 0xAB;
    long[34] = 0xEE; // first parity byte: not emitted
                     // Uplink: data byte j of block b at j * 6 + b; fill block b byte j with (b, j) pattern.
    let mut uplink = [0xEEu8; 552];
    for b in 0..6 {
        for j in 0..72 {
            uplink[j * 6 + b] = (b * 40 + j) as u8;
        }
    }
    let mut wire = beast(&[0xEC, b's'], 100, 3, &short);
    wire.extend(beast(&[0xEC, b'l'], 200, 4, &long));
    wire.extend(beast(&[0xEC, b'u'], 300, 5, &uplink));
    wire.extend(beast(&[0xEC, b'x'], 1, 1, &[0; 4])); // unknown subtype: garbage
    wire.extend(beast(b"3", 9, 9, &LONG));
    for chunk in [1, 7, 100_000] {
        let (got, framer) = run(&wire, chunk);
        assert_eq!(got.len(), 4, "chunk {chunk}");
        assert_eq!(got[0].kind, FrameKind::UatDownlink);
        assert_eq!(got[0].data, short[..18]);
        assert_eq!((got[0].ts, got[0].signal), (Some(100), Some(3)));
        assert_eq!(got[1].data, long[..34]);
        assert_eq!(got[2].kind, FrameKind::UatUplink);
        assert_eq!(got[2].data.len(), 432);
        for b in 0..6 {
            for j in 0..72 {
                assert_eq!(got[2].data[b * 72 + j], (b * 40 + j) as u8);
            }
        }
        assert_eq!(got[3].data, LONG);
        let s = framer.stats();
        assert_eq!(s.count(FrameKind::UatDownlink), 2);
        assert_eq!(s.count(FrameKind::UatUplink), 1);
        assert_eq!(s.frame_bytes + s.garbage_bytes, wire.len() as u64);
        assert!(s.garbage_bytes > 0);
    }
}

#[test]
fn partial_frame_is_pending_until_finished() {
    let good = beast(b"3", 1, 1, &LONG);
    let mut framer = BeastFramer::new();
    let mut n = 0;
    framer.push(&good[..12], |_| n += 1);
    assert_eq!(framer.pending_bytes(), 12);
    let s = framer.stats().clone();
    assert_eq!(s.frame_bytes + s.garbage_bytes + 12, s.bytes);
    framer.finish_input(&mut |_| n += 1);
    assert_eq!(n, 0);
    assert_eq!(framer.stats().truncated, 1);
    assert_eq!(framer.stats().garbage_bytes, 12);
    assert_eq!(framer.pending_bytes(), 0);
}
