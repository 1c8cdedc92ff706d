//! Framers against the real recordings in `../shared/captures` (see its README for the
//! expected counts and their sources).

use trajair_core::framing::{BeastFramer, Dump978Framer, Frame, FrameKind, FramerStats};

fn shared(rel: &str) -> std::vec::Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/");
    std::fs::read(std::format!("{path}{rel}")).expect("read ../shared capture")
}

/// Tiny seeded PRNG (xorshift64*) so chunkings are reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

#[derive(Default, Debug, PartialEq, Eq)]
struct Digest {
    counts: [u64; 6],
    /// FNV-1a over kinds, timestamps, signals and payloads, so any reordering or corruption
    /// of frames between chunkings shows.
    hash: u64,
}

impl Digest {
    fn add(&mut self, f: &Frame<'_>) {
        self.counts[f.kind.index()] += 1;
        let mut h = if self.hash == 0 {
            0xcbf2_9ce4_8422_2325
        } else {
            self.hash
        };
        let mut mix = |b: u8| {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x100_0000_01b3);
        };
        mix(f.kind.index() as u8);
        for b in f.timestamp.unwrap_or(u64::MAX).to_be_bytes() {
            mix(b);
        }
        mix(f.signal.unwrap_or(0));
        mix(f.errors.unwrap_or(0));
        for &b in f.data {
            mix(b);
        }
        self.hash = h;
    }
}

fn beast_in_chunks(bytes: &[u8], mut chunk: impl FnMut() -> usize) -> (Digest, FramerStats) {
    let mut framer = BeastFramer::new();
    let mut digest = Digest::default();
    let mut rest = bytes;
    while !rest.is_empty() {
        let n = chunk().clamp(1, rest.len());
        let (head, tail) = rest.split_at(n);
        framer.push(head, |f| digest.add(&f));
        rest = tail;
    }
    framer.finish(|f| digest.add(&f));
    (digest, framer.stats().clone())
}

#[test]
#[ignore = "needs ../shared"]
fn beast_ulss7_counts_frames_and_escapes_whatever_the_chunking() {
    let bytes = shared("captures/beast/ulss7-2018-04-03.beast");
    let (whole, stats) = beast_in_chunks(&bytes, || usize::MAX);
    assert_eq!(stats.count(FrameKind::ModeAc), 5_026);
    assert_eq!(stats.count(FrameKind::ModeSShort), 4_942);
    assert_eq!(stats.count(FrameKind::ModeSLong), 3_986);
    assert_eq!(stats.total_frames(), 13_954);
    assert_eq!(stats.escapes, 1_208);
    assert_eq!(stats.garbage_bytes, 0, "{stats:?}");
    assert_eq!(stats.truncated, 0);
    assert_eq!(stats.frame_bytes, bytes.len() as u64);
    assert_eq!(whole.counts, [5_026, 4_942, 3_986, 0, 0, 0]);

    let (bytewise, bytewise_stats) = beast_in_chunks(&bytes, || 1);
    assert_eq!(bytewise, whole);
    assert_eq!(bytewise_stats, stats);

    for seed in 1..=8u64 {
        let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let max = [2u64, 7, 33, 300, 5_000, 3, 64, 1_000][seed as usize - 1];
        let (random, random_stats) = beast_in_chunks(&bytes, || (rng.next() % max) as usize + 1);
        assert_eq!(random, whole, "seed {seed}");
        assert_eq!(random_stats, stats, "seed {seed}");
    }
}

#[test]
#[ignore = "needs ../shared"]
fn dump978_sample_has_all_downlinks_and_uplinks() {
    let bytes = shared("captures/uat/dump978-sample.txt");
    let mut framer = Dump978Framer::new();
    let mut lengths = [0usize; 3];
    let mut with_rs = 0;
    for chunk in bytes.chunks(97) {
        framer.push(chunk, |f| {
            match f.data.len() {
                18 => lengths[0] += 1,
                34 => lengths[1] += 1,
                432 => lengths[2] += 1,
                n => panic!("unexpected payload length {n}"),
            }
            if f.errors.is_some() {
                with_rs += 1;
            }
        });
    }
    framer.finish(|_| panic!("no trailing partial line expected"));
    let stats = framer.stats();
    assert_eq!(stats.count(FrameKind::UatDownlink), 439);
    assert_eq!(stats.count(FrameKind::UatUplink), 704);
    assert_eq!(lengths[0] + lengths[1], 439);
    assert_eq!(lengths[2], 704);
    assert!(with_rs > 0, "the sample carries rs= suffixes");
    assert_eq!(stats.garbage_bytes, 0);
    assert_eq!(stats.malformed, 0);
    assert_eq!(stats.frame_bytes, bytes.len() as u64);
}

#[test]
#[ignore = "needs ../shared"]
fn stratux_log_lines_are_framed() {
    let bytes = shared("captures/uat/stratux-uat-2015-09-07.log");
    let mut framer = Dump978Framer::new();
    framer.push(&bytes, |_| {});
    framer.finish(|_| {});
    let stats = framer.stats();
    assert_eq!(stats.count(FrameKind::UatDownlink), 303);
    assert_eq!(stats.count(FrameKind::UatUplink), 383);
    assert_eq!(stats.status, 1, "the START line");
    assert_eq!(stats.garbage_bytes, 0);
}

/// The framer's Mode S frames, timestamps and signal bytes against dump1090's own dump of
/// the same stream (`ulss7-2018-04-03.dump1090.txt`: `*hex;`, `RSSI: x dBFS`, `Time: t us`
/// with t = 12 MHz ticks / 12, RSSI = 20 log10(signal / 255)). dump1090 leaves out a few
/// frames it cannot use, so the sidecar must be an in-order subsequence of ours.
#[test]
#[ignore = "needs ../shared"]
fn beast_ulss7_matches_dump1090_frames_times_and_signal() {
    let bytes = shared("captures/beast/ulss7-2018-04-03.beast");
    let sidecar =
        std::string::String::from_utf8(shared("captures/beast/ulss7-2018-04-03.dump1090.txt"))
            .unwrap();
    let mut expected = std::vec::Vec::new();
    let mut lines = sidecar.lines();
    while let Some(line) = lines.next() {
        let Some(hex) = line.strip_prefix('*').and_then(|l| l.strip_suffix(';')) else {
            continue;
        };
        let mut rssi = None;
        let mut time_us = None;
        for l in lines.by_ref() {
            if let Some(v) = l.strip_prefix("RSSI: ") {
                rssi = v.trim_end_matches(" dBFS").parse::<f64>().ok();
            } else if let Some(v) = l.strip_prefix("Time: ") {
                time_us = v.split("us").next().and_then(|t| t.parse::<f64>().ok());
                break;
            }
        }
        expected.push((hex.to_ascii_lowercase(), rssi.unwrap(), time_us.unwrap()));
    }
    assert_eq!(expected.len(), 8_922);

    let mut ours = std::vec::Vec::new();
    let mut framer = BeastFramer::new();
    framer.push(&bytes, |f| {
        if matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
            let hex: std::string::String = f.data.iter().map(|b| std::format!("{b:02x}")).collect();
            ours.push((hex, f.signal.unwrap(), f.timestamp.unwrap()));
        }
    });
    assert_eq!(ours.len(), 4_942 + 3_986);

    let mut k = 0;
    let mut skipped = 0;
    for (hex, rssi, time_us) in &expected {
        while k < ours.len() && ours[k].0 != *hex {
            k += 1;
            skipped += 1;
        }
        assert!(k < ours.len(), "sidecar frame {hex} not found in order");
        let (_, signal, ticks) = &ours[k];
        assert!(
            (*ticks as f64 / 12.0 - time_us).abs() < 0.006,
            "{hex}: {ticks} vs {time_us} us"
        );
        let ours_rssi = 20.0 * (f64::from(*signal) / 255.0).log10();
        assert!(
            (ours_rssi - rssi).abs() < 0.051,
            "{hex}: {ours_rssi} vs {rssi} dBFS"
        );
        k += 1;
    }
    assert!(
        skipped + (ours.len() - k) <= 6,
        "{skipped} frames of ours are not in the sidecar"
    );
}
