//! Bounded random / mutation tests of the link decoder (`trajair_core::link`), seeded so a
//! failure reproduces: random bytes in random chunks never panic, every candidate frame is
//! counted exactly once (checked against the test's own split at 0x00) and none passes;
//! random messages with every field random (any f64 bit pattern) round trip byte for byte;
//! a stream of valid frames with random damage (flips, insertions, deletions, zeros) yields
//! every undamaged frame, in order, and nothing that was not sent.
use heapless::Vec;
use trajair_core::link::{self, AircraftState, FirmwareMessage, Fix, Heartbeat, HostMessage, LinkDecoder, PositionSource, Prediction, RawFrame, RawKind, Stats, WindFreshness, MAX_FRAME, MAX_RAW_FRAME, MAX_SAMPLES};

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

const KINDS: [RawKind; 6] = [RawKind::ModeAc, RawKind::ModeSShort, RawKind::ModeSLong, RawKind::UatDownlink, RawKind::UatUplink, RawKind::Gdl90];
const SOURCES: [PositionSource; 4] = [PositionSource::GlobalCpr, PositionSource::LocalAircraft, PositionSource::LocalReceiver, PositionSource::Direct];
const FRESH: [WindFreshness; 3] = [WindFreshness::Fresh, WindFreshness::Stale, WindFreshness::Missing];

/// A random message; `seq` lands in a field so messages of one stream are distinct.
fn random_message(r: &mut Rng, seq: u32) -> FirmwareMessage {
    match r.below(6) {
        0 => {
            let len = if r.below(8) == 0 { r.below(MAX_RAW_FRAME + 1) } else { r.below(15) };
            let mut data = Vec::new();
            for _ in 0..len {
                data.push(r.next_u64() as u8).unwrap();
            }
            FirmwareMessage::RawFrame(RawFrame { rx_uptime_ms: seq as u64, kind: KINDS[r.below(6)], mlat_ticks: r.opt(|r| r.next_u64() >> r.below(64)), signal: r.opt(|r| r.next_u64() as u8), data })
        }
        1 => FirmwareMessage::Fix(Fix {
            time_ticks: seq as u64,
            address: r.next_u64() as u32,
            lat: r.f64_bits(),
            lon: r.f64_bits(),
            alt_baro_ft: r.opt(|r| r.next_u64() as i32),
            alt_geom_ft: r.opt(|r| r.next_u64() as i32 >> r.below(32)),
            on_ground: r.next_u64() & 1 == 0,
            gs_kt: r.opt(|r| r.f32_bits()),
            track_deg: r.opt(|r| r.f32_bits()),
            source: SOURCES[r.below(4)],
            kind: KINDS[r.below(6)],
        }),
        2 => FirmwareMessage::Aircraft(AircraftState {
            address: seq,
            first_seen_ticks: r.next_u64(),
            last_seen_ticks: r.next_u64() >> r.below(64),
            messages: r.next_u64() as u32,
            callsign: r.opt(|r| r.next_u64().to_le_bytes()),
            category: r.opt(|r| r.next_u64() as u8),
            squawk: r.opt(|r| r.next_u64() as u16),
            alt_baro_ft: r.opt(|r| r.next_u64() as i32),
            alt_geom_ft: r.opt(|r| r.next_u64() as i32),
            gs_kt: r.opt(|r| r.f32_bits()),
            track_deg: r.opt(|r| r.f32_bits()),
            baro_rate_fpm: r.opt(|r| r.next_u64() as i32),
            geom_rate_fpm: r.opt(|r| r.next_u64() as i32),
            on_ground: r.next_u64() & 1 == 1,
            position: r.opt(|r| (r.f64_bits(), r.f64_bits(), r.next_u64())),
        }),
        3 => {
            let mut samples = Vec::new();
            for _ in 0..r.below(MAX_SAMPLES + 1) {
                let mut t = [[0.0; 3]; 12];
                for p in t.iter_mut().flatten() {
                    *p = r.f64_bits();
                }
                samples.push(t).unwrap();
            }
            FirmwareMessage::Prediction(Prediction {
                t0_s: r.next_u64() as i64 >> r.below(64),
                address: seq,
                scene_agents: r.next_u64() as u8,
                agent_index: r.next_u64() as u8,
                model_crc: r.next_u64() as u32,
                seed: r.next_u64(),
                wind: [r.f64_bits(), r.f64_bits()],
                wind_freshness: FRESH[r.below(3)],
                samples,
            })
        }
        4 => {
            let mut s = Stats { uptime_ms: seq as u64, input_bytes: r.next_u64(), ..Stats::default() };
            s.frames = core::array::from_fn(|_| r.next_u64() as u32);
            s.link_dropped = r.next_u64() as u32;
            s.aircraft = r.next_u64() as u16;
            FirmwareMessage::Stats(s)
        }
        _ => FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: r.next_u64(), sequence: seq, event_ticks: r.opt(|r| r.next_u64() >> r.below(64)) }),
    }
}

fn frame_of<M: serde::Serialize>(msg: &M) -> std::vec::Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = link::encode(msg, &mut out).expect("encode");
    out[..n].to_vec()
}

#[test]
fn random_bytes_never_panic_and_every_candidate_is_counted() {
    let mut r = Rng::new(0x1234_5678_9abc_def1);
    let mut dec = LinkDecoder::new();
    let mut expected_candidates = 0u32;
    let mut run = 0usize; // bytes since the last delimiter
    let mut total = 0u64;
    for case in 0..20_000 {
        // mostly short chunks, sometimes long runs without a zero (oversize), some zero-heavy
        let len = if case % 500 == 0 { MAX_FRAME + r.below(3000) } else { r.below(200) };
        let zero_rate = [0usize, 4, 64, 256][r.below(4)];
        let bytes: std::vec::Vec<u8> = (0..len)
            .map(|_| if zero_rate > 0 && r.below(zero_rate) == 0 { 0 } else { (r.next_u64() as u8).max(if case % 500 == 0 { 1 } else { 0 }) })
            .collect();
        for &b in &bytes {
            if b == 0 {
                if run > 0 {
                    expected_candidates += 1;
                }
                run = 0;
            } else {
                run += 1;
            }
        }
        total += len as u64;
        let mut outcomes = 0u32;
        dec.push::<FirmwareMessage, _>(&bytes, |_| outcomes += 1);
        let s = *dec.stats();
        assert_eq!(s.candidates(), expected_candidates, "case {case}");
        assert_eq!(s.bytes, total);
        // the decoder holds at most one COBS-encoded payload (MAX_FRAME less both delimiters)
        assert_eq!(dec.pending_bytes(), run.min(MAX_FRAME - 2), "case {case}");
    }
    let s = dec.stats();
    assert_eq!(s.frames_ok, 0, "random bytes passed CRC-32, version and schema: {s:?}");
    assert!(s.cobs_errors > 0 && s.crc_rejects > 0 && s.runts > 0 && s.oversize > 0, "{s:?}");
    assert!(expected_candidates > 100_000, "{expected_candidates} candidates only");
}

#[test]
fn random_messages_round_trip_byte_for_byte() {
    let mut r = Rng::new(0x0bad_cafe_f00d_0001);
    let mut dec = LinkDecoder::new();
    for seq in 0..20_000u32 {
        let m = random_message(&mut r, seq);
        let f = frame_of(&m);
        assert!(f.len() <= MAX_FRAME);
        let mut got = None;
        dec.push::<FirmwareMessage, _>(&f, |res| got = Some(res.expect("a frame just encoded")));
        // NaN payloads are not PartialEq-equal to themselves: compare the re-encoding
        assert_eq!(frame_of(&got.expect("one message")), f, "seq {seq}");
    }
    assert_eq!(dec.stats().frames_ok, 20_000);
    let mut hd = LinkDecoder::new();
    for _ in 0..2000 {
        let m = match r.below(4) {
            0 => HostMessage::Hello,
            1 => HostMessage::Flow { paused: r.below(2) == 0 },
            _ => HostMessage::Wind { x_mps: r.f64_bits(), y_mps: r.f64_bits(), freshness: FRESH[r.below(3)] },
        };
        let f = frame_of(&m);
        let mut got = None;
        hd.push::<HostMessage, _>(&f, |res| got = Some(res.unwrap()));
        assert_eq!(frame_of(&got.unwrap()), f);
    }
}

#[test]
fn damaged_streams_keep_every_undamaged_frame() {
    let mut r = Rng::new(0x5eed_0000_0000_0016);
    let mut total_lost = 0usize;
    for round in 0..300 {
        let n = 30 + r.below(30);
        let msgs: std::vec::Vec<FirmwareMessage> = (0..n as u32).map(|i| random_message(&mut r, i)).collect();
        let frames: std::vec::Vec<std::vec::Vec<u8>> = msgs.iter().map(frame_of).collect();
        let mut damaged = vec![false; n];
        let mut stream = std::vec::Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let mut f = f.clone();
            if r.below(4) == 0 {
                damaged[i] = true;
                for _ in 0..1 + r.below(3) {
                    let p = r.below(f.len());
                    match r.below(4) {
                        0 => f[p] ^= 1 << r.below(8),
                        1 => f.insert(p, r.next_u64() as u8),
                        2 if f.len() > 1 => {
                            f.remove(p);
                        }
                        _ => f[p] = 0,
                    }
                }
            }
            stream.extend_from_slice(&f);
        }
        let mut dec = LinkDecoder::new();
        let mut got = std::vec::Vec::new();
        let mut at = 0;
        while at < stream.len() {
            let k = 1 + r.below(300);
            let end = (at + k).min(stream.len());
            dec.push::<FirmwareMessage, _>(&stream[at..end], |res| {
                if let Ok(m) = res {
                    got.push(m)
                }
            });
            at = end;
        }
        // in order, each one sent, every undamaged one present
        let mut i = 0;
        for g in &got {
            let g_bytes = frame_of(g);
            while i < n && frames[i] != g_bytes {
                assert!(damaged[i], "round {round}: undamaged frame {i} missing");
                i += 1;
            }
            assert!(i < n, "round {round}: a message that was never sent came out");
            i += 1;
        }
        for (j, d) in damaged.iter().enumerate().skip(i) {
            assert!(*d, "round {round}: undamaged frame {j} missing at the end");
        }
        total_lost += n - got.len();
        assert_eq!(dec.stats().frames_ok as usize, got.len());
    }
    assert!(total_lost > 0, "the damage never cost a frame: the test damages nothing");
}
