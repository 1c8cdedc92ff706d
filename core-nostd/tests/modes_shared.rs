//! The Mode S decoder over the larger shared data (../shared, present in CI):
//! the pyModeS sample CSVs and every Mode S frame of the ulss7 Beast capture.

use std::path::PathBuf;
use trajair_core::modes::{self, Body, DecodeOptions};

fn shared(path: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared")).join(path)
}

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

#[test]
#[ignore = "needs ../shared"]
fn pymodes_adsb_sample_crc_and_type_codes() {
    // Columns ts,"msg","icao",tc: 2,000 DF17 frames of 406B90 (pyModeS tests/data).
    let text = std::fs::read_to_string(shared("vectors/pymodes/sample_data_adsb.csv")).unwrap();
    let (mut rows, mut valid) = (0, 0);
    for line in text.lines().filter(|l| !l.is_empty()) {
        let cols: Vec<&str> = line.split(',').map(|c| c.trim_matches('"')).collect();
        rows += 1;
        let msg = modes::decode(&hex_bytes(cols[1]), &DecodeOptions::default())
            .unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!(msg.crc_fixed_bits, 0, "{line}");
        valid += 1;
        assert_eq!(format!("{:06X}", msg.address), cols[2], "{line}");
        let Body::ExtendedSquitter { me, .. } = msg.body else {
            panic!("{line}")
        };
        assert_eq!(me.type_code().to_string(), cols[3], "{line}");
    }
    assert_eq!((rows, valid), (2000, 2000));
}

#[test]
#[ignore = "needs ../shared"]
fn pymodes_commb_samples_recover_the_address() {
    // Columns ts,icao,msg: 5,000 DF20 and 5,000 DF21 replies. The icao column is the
    // recorder's; three DF20 frames are corrupted, so their parity yields another address.
    // pyModeS 3.6.1 `decode()` recovers exactly the same three (run outside the repo).
    let corrupted = [
        ("A03F40002EC423613A3527BE77D1", "9CC565"),
        ("A000009CC6500030AA0000E16CC9", "4C8FE7"),
        ("A6FAA2A000161DB2C80030A40000", "F20493"),
    ];
    for (file, df) in [
        ("sample_data_commb_df20.csv", 20),
        ("sample_data_commb_df21.csv", 21),
    ] {
        let text = std::fs::read_to_string(shared(&format!("vectors/pymodes/{file}"))).unwrap();
        let (mut rows, mut differ) = (0, 0);
        for line in text.lines().filter(|l| !l.is_empty()) {
            let line = line.trim_start_matches('\u{feff}');
            let cols: Vec<&str> = line.split(',').collect();
            let msg = modes::decode(&hex_bytes(cols[2]), &DecodeOptions::default())
                .unwrap_or_else(|e| panic!("{line}: {e}"));
            assert_eq!(msg.df, df, "{line}");
            let address = format!("{:06X}", msg.address);
            match corrupted.iter().find(|(m, _)| *m == cols[2]) {
                Some((_, parity_address)) => {
                    assert_eq!(&address, parity_address, "{line}");
                    differ += 1;
                }
                None => assert_eq!(address, cols[1], "{line}"),
            }
            rows += 1;
        }
        assert_eq!(
            (rows, differ),
            (5000, if df == 20 { 3 } else { 0 }),
            "{file}"
        );
    }
}

/// Mode S payloads of a Beast stream (types '2' and '3'), unescaped. A test-side reader,
/// deliberately minimal: the real, push-based framer is `framing::BeastFramer`.
fn beast_mode_s_frames(data: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < data.len() {
        if data[i] != 0x1A {
            i += 1;
            continue;
        }
        let payload = match data[i + 1] {
            b'1' => 2,
            b'2' => 7,
            b'3' => 14,
            _ => {
                i += 1;
                continue;
            }
        };
        let want = 7 + payload;
        let mut buf = Vec::with_capacity(want);
        let mut j = i + 2;
        while buf.len() < want && j < data.len() {
            if data[j] == 0x1A {
                if data.get(j + 1) != Some(&0x1A) {
                    break;
                }
                j += 1;
            }
            buf.push(data[j]);
            j += 1;
        }
        if buf.len() == want {
            if payload > 2 {
                out.push(buf[7..].to_vec());
            }
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

#[test]
#[ignore = "needs ../shared"]
fn ulss7_capture_every_mode_s_frame_decodes() {
    let data = std::fs::read(shared("captures/beast/ulss7-2018-04-03.beast")).unwrap();
    let frames = beast_mode_s_frames(&data);
    assert_eq!(frames.len(), 4942 + 3986);
    let mut per_df = [0u32; 25];
    let mut repaired = 0;
    for f in &frames {
        let msg =
            modes::decode(f, &DecodeOptions::default()).unwrap_or_else(|e| panic!("{f:02X?}: {e}"));
        per_df[usize::from(msg.df)] += 1;
        repaired += u32::from(msg.crc_fixed_bits != 0);
    }
    // captures/README.md: DF0 440, DF4 328, DF5 196, DF11 3,978, DF16 62, DF17 3,436,
    // DF20 262, DF21 226. dump1090 had already checked them: nothing needs repair.
    let want = [
        (0, 440),
        (4, 328),
        (5, 196),
        (11, 3978),
        (16, 62),
        (17, 3436),
        (20, 262),
        (21, 226),
    ];
    for (df, n) in want {
        assert_eq!(per_df[df], n, "DF{df}");
    }
    assert_eq!(repaired, 0);
}
