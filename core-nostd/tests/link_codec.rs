//! The firmware <-> host link (`trajair_core::link`, `docs/link.md`): every message type
//! round trips through frame encoding and the streaming decoder; the wire bytes of two
//! messages are pinned by golden vectors computed outside this crate (Python's zlib CRC-32
//! and a COBS written from the paper); noise between frames costs nothing, noise inside a
//! frame costs only that frame, and each kind of bad candidate lands in its own counter.
use heapless::{String, Vec};
use trajair_core::framing::{FrameKind, TICKS_PER_SECOND};
use trajair_core::link::{
    self, cobs_encode, AircraftState, Boot, FirmwareMessage, Fix, Heartbeat, HostMessage, LinkDecoder, LinkError,
    PositionSource, Prediction, RawFrame, RawKind, Stats, WindFreshness, LINK_VERSION, MAX_FRAME, MAX_PAYLOAD,
    MAX_RAW_FRAME, MAX_SAMPLES,
};
use trajair_core::model::crc32;
use trajair_core::tracks::FixSource;

fn frame_of<M: serde::Serialize>(msg: &M) -> std::vec::Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = link::encode(msg, &mut out).expect("encode");
    out[..n].to_vec()
}

fn decode_all<M: serde::de::DeserializeOwned>(dec: &mut LinkDecoder, bytes: &[u8]) -> (std::vec::Vec<M>, std::vec::Vec<LinkError>) {
    let (mut ok, mut bad) = (std::vec::Vec::new(), std::vec::Vec::new());
    dec.push::<M, _>(bytes, |r| match r {
        Ok(m) => ok.push(m),
        Err(e) => bad.push(e),
    });
    (ok, bad)
}

/// A payload (version, body, CRC) framed by hand, for frames the encoder would never make.
fn frame_raw(version: u8, body: &[u8], crc_xor: u32) -> std::vec::Vec<u8> {
    let mut payload = vec![version];
    payload.extend_from_slice(body);
    let crc = crc32(&payload) ^ crc_xor;
    payload.extend_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; payload.len() * 2 + 4];
    let n = cobs_encode(&payload, &mut out[1..]).unwrap();
    out[0] = 0;
    out[n + 1] = 0;
    out.truncate(n + 2);
    out
}

fn full_prediction() -> Prediction {
    let mut samples = Vec::new();
    for s in 0..MAX_SAMPLES {
        let mut t = [[0.0f64; 3]; 12];
        for (k, p) in t.iter_mut().enumerate() {
            // values with every mantissa bit in use, and a negative zero and a subnormal
            *p = [core::f64::consts::PI * (s as f64 + 1.0) / (k as f64 + 3.0), -1.0 / (k as f64 + 7.0), if k == 0 { -0.0 } else { f64::MIN_POSITIVE / 3.0 }];
        }
        samples.push(t).unwrap();
    }
    Prediction {
        t0_s: i64::MAX,
        address: u32::MAX,
        scene_agents: 8,
        agent_index: 7,
        model_crc: u32::MAX,
        seed: u64::MAX,
        wind: [f64::MAX, -f64::MAX],
        wind_freshness: WindFreshness::Stale,
        samples,
    }
}

fn every_message() -> std::vec::Vec<FirmwareMessage> {
    let mut name = String::new();
    name.push_str("models/m4-all.tjq8").unwrap();
    let mut long = Vec::new();
    long.extend((0..MAX_RAW_FRAME).map(|i| (i * 7 + 1) as u8));
    vec![
        FirmwareMessage::Boot(Boot { firmware_version: [0, 1, 0], model_name: name, model_crc: 0x1234_5678, samples: 5, seed: 2026 }),
        FirmwareMessage::RawFrame(RawFrame {
            rx_uptime_ms: 17,
            kind: RawKind::ModeSLong,
            mlat_ticks: Some(0xFFFF_FFFF_FFFF),
            signal: Some(0xC4),
            data: Vec::from_slice(&[0x8d, 0x48, 0x40, 0xd6, 0x20, 0x2c, 0xc3, 0x71, 0xc3, 0x2c, 0xe0, 0x57, 0x60, 0x98]).unwrap(),
        }),
        FirmwareMessage::RawFrame(RawFrame { rx_uptime_ms: u64::MAX, kind: RawKind::UatUplink, mlat_ticks: None, signal: None, data: long }),
        FirmwareMessage::Fix(Fix {
            time_ticks: 123 * TICKS_PER_SECOND,
            address: 0xA1B2C3,
            lat: 40.777_7,
            lon: -79.949_9,
            alt_baro_ft: Some(2500),
            alt_geom_ft: None,
            on_ground: false,
            gs_kt: Some(98.5),
            track_deg: Some(271.25),
            source: PositionSource::GlobalCpr,
            kind: RawKind::ModeSLong,
        }),
        FirmwareMessage::Aircraft(AircraftState {
            address: 0x01A1_B2C3,
            first_seen_ticks: 1,
            last_seen_ticks: u64::MAX,
            messages: 99,
            callsign: Some(*b"N123AB  "),
            category: Some(0xA1),
            squawk: Some(0x7700),
            alt_baro_ft: Some(-1000),
            alt_geom_ft: Some(i32::MIN),
            gs_kt: None,
            track_deg: Some(f32::MAX),
            baro_rate_fpm: Some(-64),
            geom_rate_fpm: None,
            on_ground: true,
            position: Some((-89.999, 179.999, 7)),
        }),
        FirmwareMessage::Prediction(full_prediction()),
        FirmwareMessage::Stats(Stats {
            uptime_ms: 1,
            input_bytes: u64::MAX,
            input_overruns: 2,
            frames: [1, 2, 3, 4, 5, u32::MAX],
            framer_resyncs: 6,
            garbage_bytes: 7,
            modes_decoded: 8,
            modes_rejected: 9,
            fixes: 10,
            aircraft: u16::MAX,
            aircraft_table_full: 11,
            scenes: 12,
            predictions: 13,
            prediction_failures: 14,
            windows_skipped: 15,
            clock_resets: 16,
            link_sent: 17,
            link_dropped: 18,
            host_frames_ok: 19,
            host_frames_bad: 20,
        }),
        FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: 0, sequence: 0, event_ticks: None }),
    ]
}

#[test]
fn every_message_round_trips() {
    let msgs = every_message();
    let mut stream = std::vec::Vec::new();
    for m in &msgs {
        let f = frame_of(m);
        assert!(f.len() <= MAX_FRAME, "{} bytes", f.len());
        assert_eq!((f[0], *f.last().unwrap()), (0, 0));
        assert!(!f[1..f.len() - 1].contains(&0), "COBS left a zero inside the frame");
        stream.extend_from_slice(&f);
    }
    // whole, byte by byte, and in uneven chunks: the same messages, no error
    for chunk in [stream.len(), 1, 7, 255, 1000] {
        let mut dec = LinkDecoder::new();
        let mut got = std::vec::Vec::new();
        for c in stream.chunks(chunk) {
            let (ok, bad) = decode_all::<FirmwareMessage>(&mut dec, c);
            assert!(bad.is_empty(), "chunk {chunk}: {bad:?}");
            got.extend(ok);
        }
        assert_eq!(got, msgs, "chunk {chunk}");
        assert_eq!(dec.stats().frames_ok as usize, msgs.len());
        assert_eq!(dec.stats().rejected(), 0);
        assert_eq!(dec.stats().bytes as usize, stream.len());
        assert_eq!(dec.pending_bytes(), 0);
    }
    // the host's messages too
    let host = [
        HostMessage::Hello,
        HostMessage::Wind { x_mps: -3.5, y_mps: 1e-300, freshness: WindFreshness::Missing },
        HostMessage::Wind { x_mps: 0.0, y_mps: 0.0, freshness: WindFreshness::Fresh },
        HostMessage::Flow { paused: true },
        HostMessage::Flow { paused: false },
    ];
    let bytes: std::vec::Vec<u8> = host.iter().flat_map(frame_of).collect();
    let (ok, bad) = decode_all::<HostMessage>(&mut LinkDecoder::new(), &bytes);
    assert!(bad.is_empty());
    assert_eq!(ok, host);
}

#[test]
fn the_largest_messages_fit_the_payload_limit() {
    // the longest Prediction and raw frame: every field at its widest varint
    let p = FirmwareMessage::Prediction(full_prediction());
    let mut buf = [0u8; MAX_PAYLOAD];
    let n = postcard::to_slice(&p, &mut buf).unwrap().len();
    // 1 variant + 10 t0 + 5 address + 2 + 5 crc + 10 seed + 16 wind + 1 + 1 length + 1,440
    assert_eq!(1 + n + 4, 1496, "the longest prediction's payload");
    assert!(1 + n + 4 <= MAX_PAYLOAD);
    assert!(n > 1440, "five samples of 36 f64 are 1,440 bytes alone, got {n}");
    let f = frame_of(&p);
    assert!(f.len() <= MAX_FRAME);
}

#[test]
fn the_crc_is_crc32_iso_hdlc() {
    // the catalogue's check value (CRC-32/ISO-HDLC, as zlib and docs/link.md)
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}

#[test]
fn kinds_and_sources_convert_both_ways() {
    for k in FrameKind::ALL {
        assert_eq!(FrameKind::from(RawKind::from(k)), k);
    }
    for s in [FixSource::GlobalCpr, FixSource::LocalAircraft, FixSource::LocalReceiver, FixSource::Direct] {
        assert_eq!(FixSource::from(PositionSource::from(s)), s);
    }
}

/// `Heartbeat { uptime_ms: 1234, sequence: 7, event_ticks: Some(12_000_000) }`: version 2,
/// variant 6, varints d2 09 / 07, Some = 01, 12,000,000 = 80 b6 dc 05; CRC-32 0x14cda67e
/// (zlib).
const GOLDEN_HEARTBEAT: [u8; 17] = [0x00, 0x0f, 0x02, 0x06, 0xd2, 0x09, 0x07, 0x01, 0x80, 0xb6, 0xdc, 0x05, 0x7e, 0xa6, 0xcd, 0x14, 0x00];
/// `HostMessage::Wind { x_mps: 2.5, y_mps: -1.25, freshness: Stale }`: variant 1, two f64
/// little endian (zeros stuffed by COBS), Stale = 01; CRC-32 0xc91a54b0.
const GOLDEN_WIND: [u8; 26] = [
    0x00, 0x03, 0x02, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x03, 0x04, 0x40, 0x01, 0x01, 0x01, 0x01, 0x01, 0x08, 0xf4,
    0xbf, 0x01, 0xb0, 0x54, 0x1a, 0xc9, 0x00,
];
/// `HostMessage::Flow { paused: true }`: variant 2, true = 01; CRC-32 0xb9f45f68.
const GOLDEN_FLOW: [u8; 10] = [0x00, 0x08, 0x02, 0x02, 0x01, 0x68, 0x5f, 0xf4, 0xb9, 0x00];

#[test]
fn golden_wire_bytes() {
    assert_eq!(LINK_VERSION, 2, "a version bump needs new golden vectors");
    let hb = FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: 1234, sequence: 7, event_ticks: Some(12_000_000) });
    assert_eq!(frame_of(&hb), GOLDEN_HEARTBEAT);
    let (ok, _) = decode_all::<FirmwareMessage>(&mut LinkDecoder::new(), &GOLDEN_HEARTBEAT);
    assert_eq!(ok, [hb]);
    let wind = HostMessage::Wind { x_mps: 2.5, y_mps: -1.25, freshness: WindFreshness::Stale };
    assert_eq!(frame_of(&wind), GOLDEN_WIND);
    let (ok, _) = decode_all::<HostMessage>(&mut LinkDecoder::new(), &GOLDEN_WIND);
    assert_eq!(ok, [wind]);
    assert_eq!(frame_of(&HostMessage::Flow { paused: true }), GOLDEN_FLOW);
    // a version 1 frame (the same heartbeat before the bump) is refused as another version
    let v1 = frame_raw(1, &GOLDEN_HEARTBEAT[3..12], 0);
    let (ok, bad) = decode_all::<FirmwareMessage>(&mut LinkDecoder::new(), &v1);
    assert!(ok.is_empty());
    assert_eq!(bad, [LinkError::Version { found: 1 }]);
}

fn heartbeats(n: u32) -> std::vec::Vec<FirmwareMessage> {
    (0..n).map(|i| FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: 1000 * i as u64, sequence: i, event_ticks: Some(i as u64 * TICKS_PER_SECOND) })).collect()
}

#[test]
fn noise_between_frames_loses_nothing() {
    let msgs = heartbeats(20);
    let mut stream = std::vec::Vec::new();
    let noises: [&[u8]; 4] = [b"garbage without a zero", &[0x00, 0x13, 0x00, 0x00, 0x55], &[0xFF; 40], &[0x02, 0x01, 0x00, 0x07]];
    for (i, m) in msgs.iter().enumerate() {
        stream.extend_from_slice(noises[i % 4]);
        stream.extend_from_slice(&frame_of(m));
    }
    let mut dec = LinkDecoder::new();
    let (ok, bad) = decode_all::<FirmwareMessage>(&mut dec, &stream);
    assert_eq!(ok, msgs, "every frame survives the noise around it");
    assert!(!bad.is_empty());
    let s = dec.stats();
    assert_eq!(s.frames_ok, 20);
    assert_eq!(s.rejected() as usize, bad.len());
    assert_eq!(s.candidates() as usize, 20 + bad.len());
}

/// The index of a data byte (not a COBS code byte) in a frame `0x00, COBS, 0x00`.
fn data_byte(f: &[u8]) -> usize {
    let mut codes = std::vec::Vec::new();
    let mut p = 1;
    while p < f.len() - 1 {
        codes.push(p);
        p += f[p] as usize;
    }
    (2..f.len() - 1).find(|i| !codes.contains(i)).expect("a data byte")
}

#[test]
fn noise_inside_a_frame_costs_that_frame_only() {
    let msgs = heartbeats(12);
    let frames: std::vec::Vec<_> = msgs.iter().map(frame_of).collect();
    // 0: a byte flipped (CRC reject); 3: bytes inserted (CRC or COBS); 6: a zero inserted
    // (splits it: two bad candidates); 9: cut short by a zero (runt or COBS)
    let mut stream = std::vec::Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let mut f = f.clone();
        match i {
            0 => {
                let i = data_byte(&f);
                f[i] ^= 0x40;
            }
            3 => f.splice(4..4, [0x33, 0x44]).for_each(drop),
            6 => f[6] = 0,
            9 => f.truncate(4),
            _ => {}
        }
        stream.extend_from_slice(&f);
    }
    let mut dec = LinkDecoder::new();
    let (ok, bad) = decode_all::<FirmwareMessage>(&mut dec, &stream);
    let expect: std::vec::Vec<_> = msgs.iter().enumerate().filter(|(i, _)| ![0, 3, 6, 9].contains(i)).map(|(_, m)| m.clone()).collect();
    assert_eq!(ok, expect);
    assert!(bad.len() >= 4, "{bad:?}");
    assert!(matches!(bad[0], LinkError::Crc { .. }), "{:?}", bad[0]);
    assert!(dec.stats().crc_rejects >= 1);
}

#[test]
fn each_bad_candidate_has_its_counter() {
    let hb = FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: 5, sequence: 1, event_ticks: None });
    let good = frame_of(&hb);
    let mut buf = [0u8; 64];
    let body: &[u8] = postcard::to_slice(&hb, &mut buf).unwrap();
    let mut stream = std::vec::Vec::new();
    stream.extend(frame_raw(LINK_VERSION + 1, body, 0)); // another version, CRC good
    stream.extend(frame_raw(LINK_VERSION, body, 1)); // CRC off by one bit
    stream.extend(frame_raw(LINK_VERSION, &[0x07], 0)); // no variant 7
    stream.extend(frame_raw(LINK_VERSION, &[body, &[0x01]].concat(), 0)); // a byte left over
    stream.extend([0x00, 0x05, 0x01, 0x00]); // COBS code runs past the end
    stream.extend([0x00, 0x03, 0x01, 0x02, 0x00]); // 2 bytes: runt
    stream.push(0);
    stream.extend(std::iter::repeat_n(0x11, MAX_FRAME + 10)); // oversize
    stream.push(0);
    stream.extend(&good);
    let mut dec = LinkDecoder::new();
    let (ok, bad) = decode_all::<FirmwareMessage>(&mut dec, &stream);
    assert_eq!(ok.len(), 1, "the good frame after all that");
    assert_eq!(
        bad,
        [
            LinkError::Version { found: LINK_VERSION + 1 },
            LinkError::Crc { stored: crc32(&[&[LINK_VERSION][..], body].concat()) ^ 1, computed: crc32(&[&[LINK_VERSION][..], body].concat()) },
            LinkError::Decode,
            LinkError::Decode,
            LinkError::Cobs(link::CobsError::Truncated),
            LinkError::Runt { len: 2 },
            LinkError::Oversize,
        ]
    );
    let s = *dec.stats();
    assert_eq!((s.version_mismatches, s.crc_rejects, s.decode_errors, s.cobs_errors, s.runts, s.oversize, s.frames_ok), (1, 1, 2, 1, 1, 1, 1));
}

#[test]
fn encoding_refuses_a_short_output_buffer() {
    let m = FirmwareMessage::Prediction(full_prediction());
    let mut small = [0u8; 200];
    assert_eq!(link::encode(&m, &mut small), Err(LinkError::TooLong));
}
