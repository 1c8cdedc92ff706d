//! AVR and dump978 text framers: line forms, suffixes, CR/LF tolerance, bad lines counted.

use trajair_core::framing::{AvrFramer, Dump978Framer, FrameKind, Framer, TICKS_PER_SECOND};

#[derive(Debug, PartialEq)]
struct Got {
    kind: FrameKind,
    ts: Option<u64>,
    signal: Option<u8>,
    rssi: Option<f32>,
    errors: Option<u8>,
    data: std::vec::Vec<u8>,
}

fn run(framer: &mut dyn Framer, text: &[u8], chunk: usize) -> std::vec::Vec<Got> {
    let mut got = std::vec::Vec::new();
    let mut sink = |f: trajair_core::framing::Frame<'_>| {
        got.push(Got {
            kind: f.kind,
            ts: f.timestamp,
            signal: f.signal,
            rssi: f.rssi,
            errors: f.errors,
            data: f.data.to_vec(),
        })
    };
    for piece in text.chunks(chunk.max(1)) {
        framer.push_bytes(piece, &mut sink);
    }
    framer.finish_input(&mut sink);
    got
}

fn accounted(framer: &dyn Framer) {
    let s = framer.stats();
    assert_eq!(
        s.frame_bytes + s.garbage_bytes + framer.pending_bytes() as u64,
        s.bytes,
        "{s:?}"
    );
}

const AVR: &[u8] = b"*8D4840D6202CC371C32CE0576098;\r\n\
@016CE3671C745DFFE7AB7BFCAB;\n\
<016CE3671C74A25DFFE7AB7BFCAB;\r\
*7700;\n\
*02E99619FACDAE;rs=1;ss=9C;foo=bar;\n\
\n\
*8D4840D6202CC371C32CE05760;\n\
*8D4840D6202CC371C32CE0576098\n\
#8D4840D6202CC371C32CE0576098;\n\
*ZZ4840D6202CC371C32CE0576098;\n\
*8D4840D6202CC371C32CE0576098;";

#[test]
fn avr_lines_of_every_form() {
    for chunk in [1, 3, 17, AVR.len()] {
        let mut framer = AvrFramer::new();
        let got = run(&mut framer, AVR, chunk);
        assert_eq!(got.len(), 6, "chunk {chunk}: {got:?}");
        assert_eq!(got[0].kind, FrameKind::ModeSLong);
        assert_eq!(got[0].data[..3], [0x8D, 0x48, 0x40]);
        assert_eq!((got[0].ts, got[0].signal), (None, None));
        // Jetvision wiki MLAT example: 12 hex digits of 12 MHz counter, then the frame.
        assert_eq!(got[1].kind, FrameKind::ModeSShort);
        assert_eq!(got[1].ts, Some(0x016C_E367_1C74));
        assert_eq!(got[1].data, [0x5D, 0xFF, 0xE7, 0xAB, 0x7B, 0xFC, 0xAB]);
        assert_eq!(
            (got[2].ts, got[2].signal),
            (Some(0x016C_E367_1C74), Some(0xA2))
        );
        assert_eq!(got[2].data, got[1].data);
        assert_eq!(got[3].kind, FrameKind::ModeAc);
        assert_eq!(got[3].data, [0x77, 0x00]);
        assert_eq!((got[4].errors, got[4].signal), (Some(1), Some(0x9C)));
        assert_eq!(
            got[5].data, got[0].data,
            "last line without terminator, parsed at finish"
        );
        let s = framer.stats();
        assert_eq!(s.malformed, 4, "odd length, no ';', unknown lead, bad hex");
        assert_eq!(s.count(FrameKind::ModeSLong), 2);
        accounted(&framer);
    }
}

#[test]
fn avr_overlong_line_is_dropped_not_fatal() {
    let mut text = std::vec![b'*'];
    text.extend_from_slice(&[b'7'; 4999]);
    text.extend_from_slice(b"\n*7700;\n");
    for chunk in [1, 64, 10_000] {
        let mut framer = AvrFramer::new();
        let got = run(&mut framer, &text, chunk);
        assert_eq!(got.len(), 1);
        assert_eq!(framer.stats().too_long, 1);
        assert_eq!(framer.stats().garbage_bytes, 5001);
        accounted(&framer);
    }
}

/// Junk with no line end (a glitch, a line cut by a reconnect) ends at the next frame's
/// lead byte: the good line after it is kept, the junk counted, whatever the chunking.
#[test]
fn avr_junk_without_a_line_end_does_not_swallow_the_next_line() {
    let mut text = b"\x00\x1a\xffjunk 8D4840;*8D4840D6202CC371C32CE0576098;\n".to_vec();
    // An overlong junk line (past the 128-byte buffer) then a good one, no newline between.
    text.extend_from_slice(&[b'z'; 300]);
    text.extend_from_slice(b"@016CE3671C745DFFE7AB7BFCAB;\n");
    // A frame cut short by the next one.
    text.extend_from_slice(b"*8D4840D6202C<016CE3671C74A25DFFE7AB7BFCAB;\n*7700;\n");
    for chunk in [1, 2, 7, 64, text.len()] {
        let mut framer = AvrFramer::new();
        let got = run(&mut framer, &text, chunk);
        let kinds: std::vec::Vec<FrameKind> = got.iter().map(|g| g.kind).collect();
        assert_eq!(kinds, [FrameKind::ModeSLong, FrameKind::ModeSShort, FrameKind::ModeSShort, FrameKind::ModeAc], "chunk {chunk}");
        assert_eq!(got[1].ts, Some(0x016C_E367_1C74));
        assert_eq!(got[2].signal, Some(0xA2));
        let s = framer.stats();
        assert_eq!(s.too_long, 1, "chunk {chunk}");
        assert_eq!(s.malformed, 2, "chunk {chunk}: the junk and the cut frame");
        assert_eq!(s.garbage_bytes, 15 + 300 + 13, "chunk {chunk}");
        accounted(&framer);
    }
}

#[test]
fn dump978_fa_suffixes_pingefb_and_stratux_forms() {
    let down = "00a042ff27eead8bf52059c9079a0c40ef00";
    let long = "08A042FF27EF018BF51C59C9079A0C40EB1019073F5D440B8EA5E280005F30000000";
    let up = "3".repeat(864);
    let text = std::format!(
        "!program=dump978-fa;version=9.0;fecfix=1;\n\
         -{down};rs=2;rssi=-12.3;t=1700000000.250;rt=123456;\n\
         -{long};rs=1;ss=A2;\r\n\
         +{up};rs=7;\n\
         12345678,-{down};\n\
         START,Mon Sep 7 14:17:41 +0000 UTC 2015\n\
         -{down}00;\n\
         +{down};\n\
         -{down}\n"
    );
    for chunk in [1, 5, 200, text.len()] {
        let mut framer = Dump978Framer::new();
        let got = run(&mut framer, text.as_bytes(), chunk);
        assert_eq!(got.len(), 4, "chunk {chunk}");
        assert_eq!(got[0].kind, FrameKind::UatDownlink);
        assert_eq!(got[0].data.len(), 18);
        assert_eq!(got[0].errors, Some(2));
        assert_eq!(got[0].rssi, Some(-12.3));
        // t= is Unix seconds with milliseconds: exact 12 MHz ticks since the epoch.
        assert_eq!(
            got[0].ts,
            Some(1_700_000_000 * TICKS_PER_SECOND + TICKS_PER_SECOND / 4)
        );
        assert_eq!(got[1].data.len(), 34);
        assert_eq!(
            (got[1].errors, got[1].signal, got[1].ts),
            (Some(1), Some(0xA2), None)
        );
        assert_eq!(got[2].kind, FrameKind::UatUplink);
        assert_eq!(got[2].data, [0x33; 432]);
        assert_eq!(got[2].errors, Some(7));
        assert_eq!(got[3].data, got[0].data, "Stratux <ns>, prefix stripped");
        assert_eq!(
            got[3].ts, None,
            "the Stratux monotonic clock is not a wall-clock time"
        );
        let s = framer.stats();
        assert_eq!(s.status, 2, "the ! header and the START line");
        assert_eq!(
            s.malformed, 3,
            "wrong length, uplink with a downlink length, no ';'"
        );
        accounted(&framer);
    }
}
