//! GDL 90 framing and decoding against `../shared/vectors/gdl90/vectors.md` (byte strings
//! from the GDL 90 ICD Rev A and the MIT-licensed etdey/gdl90 test suite) and the ICD §3.5.2
//! worked traffic example. The vectors are copied here so the tests run without ../shared.

use trajair_core::framing::{gdl90_fcs, FrameKind, Gdl90Framer};
use trajair_core::gdl90::{decode, AddressType, Gdl90Counts, Gdl90Error, Message, TrackType};

fn hex(s: &str) -> std::vec::Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// (name, unstuffed message, FCS) from vectors.md, plus the ICD §3.5.2 example.
const VECTORS: &[(&str, &str, u16)] = &[
    ("heartbeat (ICD example)", "00 81 41 DB D0 08 02", 0x8BB3),
    (
        "heartbeat with a 0x7E data byte",
        "00 81 01 90 7E 00 02",
        0x1B0C,
    ),
    (
        "ownship report",
        "0A 01 BE EF 01 17 BE 76 B5 AA E5 03 5B 88 0E 10 00 5B 01 4E 31 32 33 4D 45 20 20 00",
        0xE0B3,
    ),
    (
        "traffic report",
        "14 02 A1 E6 36 15 AD 3F BA 3A A9 07 B9 88 06 7F FF A8 01 4E 32 32 31 52 47 20 20 00",
        0x0A25,
    ),
    ("ownship geometric altitude", "0B 03 3F 00 32", 0x622C),
    (
        "ICD 3.5.2 traffic example",
        "14 00 AB 45 49 1F EF 15 A8 89 78 0F 09 A9 07 B0 01 20 01 4E 38 32 35 56 20 20 20 00",
        0xD657,
    ),
];

/// Frames a message the ICD way: FCS LSB first, then stuffing of 0x7D / 0x7E, then flags.
fn frame(message: &[u8]) -> std::vec::Vec<u8> {
    let fcs = gdl90_fcs(message).to_le_bytes();
    let mut out = std::vec![0x7E];
    for &b in message.iter().chain(fcs.iter()) {
        if b == 0x7D || b == 0x7E {
            out.extend_from_slice(&[0x7D, b ^ 0x20]);
        } else {
            out.push(b);
        }
    }
    out.push(0x7E);
    out
}

/// The textbook XMODEM update, to show it is NOT what GDL 90 uses.
fn xmodem(message: &[u8]) -> u16 {
    message.iter().fold(0u16, |mut crc, &b| {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
        crc
    })
}

#[test]
fn fcs_matches_every_vector_and_is_not_xmodem() {
    for &(name, msg, fcs) in VECTORS {
        assert_eq!(gdl90_fcs(&hex(msg)), fcs, "{name}");
    }
    let hb = hex("00 81 41 DB D0 08 02");
    assert_eq!(
        xmodem(&hb),
        0x50DA,
        "adsb.md §3.3: the XMODEM form gives 0x50DA"
    );
    assert_ne!(xmodem(&hb), gdl90_fcs(&hb));
}

#[test]
fn icd_heartbeat_frame_and_stuffed_vector_frame_as_sent() {
    // The ICD's full frame, byte for byte.
    let wire = hex("7E 00 81 41 DB D0 08 02 B3 8B 7E");
    assert_eq!(frame(&hex("00 81 41 DB D0 08 02")), wire);
    // vectors.md: the 7E data byte travels as 7D 5E.
    let stuffed = hex("7E 00 81 01 90 7D 5E 00 02 0C 1B 7E");
    assert_eq!(frame(&hex("00 81 01 90 7E 00 02")), stuffed);

    let mut framer = Gdl90Framer::new();
    let mut got = std::vec::Vec::new();
    let mut both = wire.clone();
    both.extend_from_slice(&stuffed);
    framer.push(&both, |f| {
        assert_eq!(f.kind, FrameKind::Gdl90);
        got.push(f.data.to_vec());
    });
    assert_eq!(
        got,
        [hex("00 81 41 DB D0 08 02"), hex("00 81 01 90 7E 00 02")]
    );
    let s = framer.stats();
    assert_eq!(s.count(FrameKind::Gdl90), 2);
    assert_eq!(s.unstuffed, 1);
    assert_eq!(s.bad_fcs, 0);
    assert_eq!(s.frame_bytes, both.len() as u64);
    assert_eq!(s.garbage_bytes, 0);
}

#[test]
fn heartbeats_decode_per_the_icd() {
    let Ok(Message::Heartbeat(hb)) = decode(&hex("00 81 41 DB D0 08 02")) else {
        panic!()
    };
    assert!(hb.gps_position_valid && hb.uat_initialized);
    assert!(!hb.maintenance_required && !hb.ident && !hb.gps_battery_low);
    assert!(hb.csa_requested && hb.utc_ok && !hb.csa_not_available);
    // Time stamp 0xD0DB, LSB first, bit 16 (status 2 bit 7) clear.
    assert_eq!(hb.time_of_day_s, 53_467);
    // 0x08 0x02: 1 uplink (bits 7-3), 2 basic/long reports (bits 1-0 + byte 7).
    assert_eq!(hb.uplinks_received, 1);
    assert_eq!(hb.basic_long_received, 2);

    let Ok(Message::Heartbeat(hb)) = decode(&hex("00 81 01 90 7E 00 02")) else {
        panic!()
    };
    assert_eq!(hb.time_of_day_s, 0x7E90);
    assert_eq!((hb.uplinks_received, hb.basic_long_received), (0, 2));
    // ICD §3.1.4 example: 4 uplinks and 567 reports are sent as 0x22 0x37; and time-stamp
    // bit 16 set in status byte 2.
    let Ok(Message::Heartbeat(hb)) = decode(&hex("00 01 80 10 00 22 37")) else {
        panic!()
    };
    assert_eq!((hb.uplinks_received, hb.basic_long_received), (4, 567));
    assert_eq!(hb.time_of_day_s, 0x1_0010);
}

#[test]
fn ownship_report_decodes() {
    let Ok(Message::OwnshipReport(r)) = decode(&hex(VECTORS[2].1)) else {
        panic!()
    };
    assert_eq!(r.address_type, AddressType::AdsbSelfAssigned);
    assert_eq!(r.address, 0xBEEF01);
    assert_eq!(r.callsign.as_str(), "N123ME");
    let (lat, lon) = r.position.unwrap();
    assert!(
        (lat - 33.39).abs() < 0.01 && (lon - -104.53).abs() < 0.01,
        "{lat} {lon}"
    );
}

#[test]
fn traffic_report_decodes_every_field() {
    let Ok(Message::TrafficReport(r)) = decode(&hex(VECTORS[3].1)) else {
        panic!()
    };
    assert_eq!(r.address_type, AddressType::TisbIcao);
    assert_eq!(r.address, 0xA1E636);
    let (lat, lon) = r.position.unwrap();
    assert!((lat - 30.48292).abs() < 1e-5, "{lat}");
    assert!((lon - -98.11527).abs() < 1e-5, "{lon}");
    assert_eq!(r.pressure_altitude_ft, Some(2075));
    assert_eq!(r.horizontal_velocity_kt, Some(103));
    assert_eq!(r.vertical_velocity_fpm, Some(-64));
    assert_eq!(r.track_deg, Some(236.25));
    assert_eq!(r.callsign.as_str(), "N221RG");
    assert_eq!((r.nic, r.nac_p), (8, 8));
    assert!(r.airborne && !r.extrapolated && !r.alert);
    assert_eq!(r.track_type, TrackType::TrueTrack);
    assert_eq!(r.emitter_category, 1);
}

#[test]
fn icd_worked_traffic_example_decodes() {
    // ICD §3.5.2: 0xAB4549, 44.90707 N, 122.99486 W, 5000 ft, airborne true track,
    // NIC 10 NACp 9, 123 kt, +64 fpm, 45 deg, light, N825V, traffic alert.
    let Ok(Message::TrafficReport(r)) = decode(&hex(VECTORS[5].1)) else {
        panic!()
    };
    assert_eq!(r.address, 0xAB4549);
    assert_eq!(r.address_type, AddressType::AdsbIcao);
    let (lat, lon) = r.position.unwrap();
    assert!((lat - 44.90707).abs() < 1e-5 && (lon - -122.99486).abs() < 1e-5);
    assert_eq!(r.pressure_altitude_ft, Some(5000));
    assert!(r.airborne);
    assert_eq!((r.nic, r.nac_p), (10, 9));
    assert_eq!(r.horizontal_velocity_kt, Some(123));
    assert_eq!(r.vertical_velocity_fpm, Some(64));
    assert_eq!(r.track_deg, Some(45.0));
    assert_eq!(r.callsign.as_str(), "N825V");
    assert_eq!(r.emergency, 0);
}

#[test]
fn geometric_altitude_decodes() {
    let Ok(Message::OwnshipGeometricAltitude(g)) = decode(&hex(VECTORS[4].1)) else {
        panic!()
    };
    assert_eq!(g.altitude_ft, 4155);
    assert_eq!(g.vfom_m, Some(50));
    assert!(!g.vertical_warning);
    // ICD §3.8: 0xFF38 = -1000 ft; VFOM 0x7FFF = not available, warning bit 15.
    let Ok(Message::OwnshipGeometricAltitude(g)) = decode(&hex("0B FF 38 FF FF")) else {
        panic!()
    };
    assert_eq!(
        (g.altitude_ft, g.vfom_m, g.vertical_warning),
        (-1000, None, true)
    );
}

#[test]
fn every_vector_survives_framing_in_any_chunking() {
    let mut wire = std::vec![0x55, 0x7E, 0x7E]; // noise, then doubled flags
    for &(_, msg, _) in VECTORS {
        wire.extend(frame(&hex(msg)));
    }
    for chunk in [1, 2, 3, 7, 64, wire.len()] {
        let mut framer = Gdl90Framer::new();
        let mut counts = Gdl90Counts::default();
        let mut n = 0;
        for piece in wire.chunks(chunk) {
            framer.push(piece, |f| {
                let r = decode(f.data);
                assert!(r.is_ok(), "{r:?}");
                counts.record(f.data, &r);
                n += 1;
            });
        }
        assert_eq!(n, VECTORS.len(), "chunk {chunk}");
        assert_eq!(counts.decoded[20], 2);
        let s = framer.stats();
        assert_eq!(s.garbage_bytes, 1, "the leading noise byte");
        assert_eq!(s.frame_bytes + s.garbage_bytes, wire.len() as u64);
    }
}

#[test]
fn bad_fcs_truncation_and_unknown_ids_are_counted() {
    let mut wire = frame(&hex(VECTORS[0].1));
    let n = wire.len();
    wire[n - 3] ^= 0x01; // corrupt the FCS
    wire.extend(hex("7E 00 7E")); // too short for ID + FCS
    wire.extend(hex("7E 00 81 7D 7E")); // aborted by 7D 7E
    wire.extend(frame(&[0xCC, 0x03])); // Stratux heartbeat: valid frame, unknown ID
    wire.extend(frame(&[0x80, 0x01])); // MSB set: reserved by the ICD, passed on, unknown
    wire.extend(frame(&hex(VECTORS[4].1)));
    let mut framer = Gdl90Framer::new();
    let mut counts = Gdl90Counts::default();
    let mut ids = std::vec::Vec::new();
    framer.push(&wire, |f| {
        counts.record(f.data, &decode(f.data));
        ids.push(f.data[0]);
    });
    assert_eq!(ids, [0xCC, 0x80, 0x0B]);
    let s = framer.stats();
    assert_eq!(s.bad_fcs, 1);
    assert_eq!(s.truncated, 2);
    assert_eq!(s.malformed, 0);
    assert_eq!(counts.unknown[0xCC], 1);
    assert_eq!(counts.unknown[0x80], 1);
    assert_eq!(counts.total_unknown(), 2);
    assert_eq!(counts.decoded[11], 1);
    assert_eq!(s.bytes, wire.len() as u64);
    assert_eq!(
        s.frame_bytes + s.garbage_bytes + framer.pending_bytes() as u64,
        s.bytes
    );
    assert_eq!(decode(&[0xCC, 3]), Err(Gdl90Error::UnknownId(0xCC)));
    assert_eq!(
        decode(&[20, 0, 0]),
        Err(Gdl90Error::WrongLength {
            id: 20,
            len: 3,
            expected: 28
        })
    );
    assert_eq!(decode(&[]), Err(Gdl90Error::Empty));
}

#[test]
fn overlong_frames_are_dropped_and_counted() {
    let mut wire = std::vec![0x7E];
    wire.extend(std::iter::repeat_n(0x11, 2000));
    wire.extend(frame(&hex(VECTORS[4].1)));
    let mut framer = Gdl90Framer::new();
    let mut n = 0;
    framer.push(&wire, |_| n += 1);
    assert_eq!(n, 1);
    assert_eq!(framer.stats().too_long, 1);
    assert_eq!(framer.stats().garbage_bytes, 2000);
}

#[test]
fn uat_pass_through_reports_feed_the_uat_decoder() {
    // ID 30 = Basic UAT Report: ID, 3-byte TOR (LSB first, 80 ns units), 18-byte payload.
    let payload = hex("00 A0 42 FF 27 EE AD 8B F5 20 59 C9 07 9A 0C 40 EF 00");
    let mut msg = std::vec![30, 0x10, 0x27, 0x00];
    msg.extend(&payload);
    let mut framer = Gdl90Framer::new();
    let mut seen = 0;
    framer.push(&frame(&msg), |f| {
        let Ok(Message::UatReport {
            time_of_reception,
            payload: p,
        }) = decode(f.data)
        else {
            panic!("{:?}", decode(f.data))
        };
        assert_eq!(time_of_reception, Some(0x2710));
        let d = trajair_core::uat::decode_downlink(p).unwrap();
        assert_eq!(d.header.address, 0xA042FF);
        assert_eq!(d.altitude_baro_ft(), Some(34_875));
        seen += 1;
    });
    assert_eq!(seen, 1);
    // TOR 0xFFFFFF = invalid.
    msg[1..4].copy_from_slice(&[0xFF, 0xFF, 0xFF]);
    assert!(matches!(
        decode(&msg),
        Ok(Message::UatReport {
            time_of_reception: None,
            ..
        })
    ));
    // A 436-byte Uplink Data message hands over its 432-byte payload.
    let mut up = std::vec![7, 0, 0, 0];
    up.extend(std::iter::repeat_n(0u8, 432));
    let Ok(Message::UplinkData { payload, .. }) = decode(&up) else {
        panic!()
    };
    assert_eq!(payload.len(), 432);
    assert!(trajair_core::uat::recognise_uplink(payload).is_ok());
}

/// Every message of the dump978 sample, re-sent the way a Stratux-like box forwards UAT over
/// GDL 90 (ID 30 / 31 pass-through reports, ID 7 uplinks, heartbeats between), fed byte by
/// in 61-byte chunks: all come back bit-exact, with real-size stuffing.
#[test]
#[ignore = "needs ../shared"]
fn dump978_sample_round_trips_through_gdl90_pass_through() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/captures/uat/dump978-sample.txt"
    );
    let bytes = std::fs::read(path).unwrap();
    let mut originals = std::vec::Vec::new();
    let mut text = trajair_core::framing::Dump978Framer::new();
    text.push(&bytes, |f| originals.push((f.kind, f.data.to_vec())));
    assert_eq!(originals.len(), 1_143);

    let mut wire = std::vec::Vec::new();
    for (i, (kind, data)) in originals.iter().enumerate() {
        if i % 50 == 0 {
            wire.extend(frame(&hex(VECTORS[0].1)));
        }
        let id = match (kind, data.len()) {
            (FrameKind::UatUplink, _) => 7,
            (_, 18) => 30,
            _ => 31,
        };
        let tor = (i as u32 * 997).to_le_bytes();
        let mut msg = std::vec![id, tor[0], tor[1], tor[2]];
        msg.extend(data);
        wire.extend(frame(&msg));
    }
    let mut framer = Gdl90Framer::new();
    let mut counts = Gdl90Counts::default();
    let mut back = std::vec::Vec::new();
    for piece in wire.chunks(61) {
        framer.push(piece, |f| {
            let r = decode(f.data);
            counts.record(f.data, &r);
            match r.unwrap() {
                Message::UatReport { payload, .. } => {
                    back.push((FrameKind::UatDownlink, payload.to_vec()))
                }
                Message::UplinkData { payload, .. } => {
                    back.push((FrameKind::UatUplink, payload.to_vec()))
                }
                Message::Heartbeat(_) => {}
                other => panic!("unexpected {other:?}"),
            }
        });
    }
    assert_eq!(back, originals);
    assert_eq!(counts.decoded[7], 704);
    assert_eq!(counts.decoded[30] + counts.decoded[31], 439);
    assert_eq!(counts.decoded[0], 23);
    let s = framer.stats();
    assert!(
        s.unstuffed > 100,
        "uplinks carry 0x7D / 0x7E bytes: {}",
        s.unstuffed
    );
    assert_eq!(
        (s.bad_fcs, s.garbage_bytes, s.frame_bytes),
        (0, 0, wire.len() as u64)
    );
}
