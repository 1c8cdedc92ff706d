//! Host-side check of the receiver firmware's link output (`tests/ci.d/60-firmware-receiver.sh`):
//! decodes the bytes the firmware sent (`trajair_core::link`) and compares them with what the
//! host computes from the same capture, independently of the firmware's code:
//!
//! * every raw frame equals the host's Beast framing of the capture (kind, counter, signal,
//!   bytes), in order, and there are as many;
//! * every fix equals the host tracker's (`AircraftTable`, fed the same frames at the same
//!   counter times, evicting at the same 1 Hz ticks), bit for bit;
//! * every prediction equals the host's int8 model run on the window the daemon's rules give
//!   (1 Hz resampling of those fixes, the tick of second T before the first frame at or after
//!   T, scenes of 8 in address order, seed `seed + t0 + (chunk << 40)`), bit for bit;
//! * the link itself: no rejected candidate, heartbeats numbered one after another, the last
//!   statistics agreeing with the counts.
//!
//! `cargo run --release -p trajair-core --example link_check -- LINK.bin CAPTURE.beast MODEL.tjq8`
//! prints `key=value` lines and exits 1 on the first mismatch.
use std::collections::BTreeMap;
use std::process::exit;

use trajair_core::frame::{LatLon, RunwayFrame, RunwayPoint};
use trajair_core::framing::{BeastFramer, FrameKind, TICKS_PER_SECOND};
use trajair_core::link::{FirmwareMessage, LinkDecoder, Prediction, RawKind, WindFreshness};
use trajair_core::model::{crc32, AgentInput, AgentPrediction, LatentKind, Model, Scratch, ZGenerator, MAX_AGENTS, MAX_LATENT};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::resample::{AgentHistories, FilterConfig, GapFill, Resampler, Sample};
use trajair_core::tracks::{AircraftTable, TrackerConfig};
use trajair_core::uat;

fn fail(msg: String) -> ! {
    eprintln!("link_check: {msg}");
    exit(1);
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| fail(format!("{path}: {e}")))
}

struct HostFrame {
    kind: FrameKind,
    ticks: Option<u64>,
    signal: Option<u8>,
    data: Vec<u8>,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: link_check LINK.bin CAPTURE.beast MODEL.tjq8");
        exit(2);
    }
    let (link, capture, model_bytes) = (read(&args[1]), read(&args[2]), read(&args[3]));
    let model = Model::parse(&model_bytes).unwrap_or_else(|e| fail(format!("model: {e}")));

    // the firmware's messages
    let mut dec = LinkDecoder::new();
    let mut msgs = Vec::new();
    dec.push::<FirmwareMessage, _>(&link, |r| {
        if let Ok(m) = r {
            msgs.push(m)
        }
    });
    let ls = *dec.stats();
    println!("link_bytes={} link_frames_ok={} link_rejected={}", ls.bytes, ls.frames_ok, ls.rejected());
    if ls.rejected() != 0 {
        fail(format!("{} rejected candidates on a clean line: {ls:?}", ls.rejected()));
    }

    // the host's framing of the capture
    let mut framer = BeastFramer::new();
    let mut host_frames = Vec::new();
    framer.push(&capture, |f| host_frames.push(HostFrame { kind: f.kind, ticks: f.timestamp, signal: f.signal, data: f.data.to_vec() }));

    // what the firmware sent before the host connected is lost, and the host's Hello asks
    // for a Boot again: the record starts at the last Boot before the first frame
    // (heartbeats and statistics may come before it; a Boot after a frame is a restart)
    let first_data = msgs.iter().position(|m| !matches!(m, FirmwareMessage::Boot(_) | FirmwareMessage::Heartbeat(_) | FirmwareMessage::Stats(_))).unwrap_or(msgs.len());
    let Some(boot_at) = msgs[..first_data].iter().rposition(|m| matches!(m, FirmwareMessage::Boot(_))) else { fail("no Boot message before the first frame".into()) };
    let FirmwareMessage::Boot(boot) = &msgs[boot_at] else { fail("no Boot message".into()) };
    if boot.model_crc != crc32(&model_bytes) {
        fail(format!("boot model_crc {:08x}, the model file's is {:08x}", boot.model_crc, crc32(&model_bytes)));
    }
    let (samples_n, seed) = (boot.samples as usize, boot.seed);

    // replay: the host's own tracker and 1 Hz pipeline, driven by the firmware's raw frames
    // (checked equal to the capture's first)
    let mut table: Box<AircraftTable<32>> = Box::new(AircraftTable::new(TrackerConfig::default()));
    let mut resampler: Box<Resampler<16>> = Box::new(Resampler::new(RunwayFrame::kbtp(), FilterConfig::default(), GapFill::PandasLimit(60)));
    let mut histories: Box<AgentHistories<16, 11>> = Box::new(AgentHistories::new());
    let mut scratch: Box<Scratch<MAX_AGENTS>> = Box::new(Scratch::new());
    let mut expected_predictions: BTreeMap<(i64, u32), Prediction> = BTreeMap::new();
    let mut event_s: Option<f64> = None;
    let mut next_tick: Option<i64> = None;
    let mut last_scene = i64::MIN;
    let mut expected_fixes = Vec::new();

    let mut raw_i = 0usize;
    let (mut n_fix, mut n_pred, mut n_air, mut n_hb, mut n_stats) = (0usize, 0usize, 0usize, 0u32, 0usize);
    let mut fix_i = 0usize;
    let mut last_stats = None;
    let mut predictions = Vec::new();
    let mut hb_next: Option<u32> = None;
    for m in &msgs[boot_at + 1..] {
        match m {
            FirmwareMessage::RawFrame(r) => {
                let Some(h) = host_frames.get(raw_i) else { fail(format!("raw frame {raw_i}: more than the capture's {}", host_frames.len())) };
                if RawKind::from(h.kind) != r.kind || h.ticks != r.mlat_ticks || h.signal != r.signal || h.data[..] != r.data[..] {
                    fail(format!("raw frame {raw_i} differs from the capture's"));
                }
                raw_i += 1;
                // the host's pipeline, as the firmware's rules say
                let t = match h.ticks {
                    Some(k) => k as f64 / TICKS_PER_SECOND as f64,
                    None => continue,
                };
                if event_s.is_none_or(|s| t > s) {
                    event_s = Some(t);
                }
                let latest_due = event_s.unwrap_or(t).floor() as i64;
                // the daemon's catch-up bound: at most 300 ticks after a jump
                let mut second = match next_tick {
                    Some(n) if latest_due - n > 300 => latest_due - 300,
                    Some(n) => n,
                    None => latest_due + 1,
                };
                while second <= latest_due {
                    resampler.advance(second as f64, |p| {
                        histories.push(&p);
                    });
                    let end = second - 1;
                    if end > last_scene {
                        last_scene = end;
                        predict_host(&model, &mut scratch, &histories, end, seed, samples_n, &mut expected_predictions);
                    }
                    table.evict_silent(second as f64);
                    second += 1;
                }
                next_tick = Some(second);
                let fix = match h.kind {
                    FrameKind::ModeSShort | FrameKind::ModeSLong => modes::decode(&h.data, &DecodeOptions::default()).ok().and_then(|msg| table.update_modes(&msg, t)),
                    FrameKind::UatDownlink => uat::decode_downlink(&h.data).ok().and_then(|d| table.update_uat(&d, t)),
                    _ => None,
                };
                if let Some(f) = fix {
                    expected_fixes.push(f);
                    if let Some(alt) = f.alt_baro_ft.or(f.alt_geom_ft) {
                        let s = Sample { address: f.address, time_s: f.time_s, position: LatLon::new(f.lat, f.lon), altitude_ft: f64::from(alt), airborne: !f.on_ground };
                        let _ = resampler.push(&s, |p| {
                            histories.push(&p);
                        });
                    }
                }
            }
            FirmwareMessage::Fix(f) => {
                let Some(e) = expected_fixes.get(fix_i) else { fail(format!("fix {fix_i}: the host tracker has none")) };
                let same = e.address == f.address && e.lat.to_bits() == f.lat.to_bits() && e.lon.to_bits() == f.lon.to_bits() && e.alt_baro_ft == f.alt_baro_ft && e.alt_geom_ft == f.alt_geom_ft && e.on_ground == f.on_ground && e.gs_kt.map(f32::to_bits) == f.gs_kt.map(f32::to_bits) && e.track_deg.map(f32::to_bits) == f.track_deg.map(f32::to_bits);
                if !same {
                    fail(format!("fix {fix_i} differs: firmware {f:?}, host {e:?}"));
                }
                fix_i += 1;
                n_fix += 1;
            }
            FirmwareMessage::Prediction(p) => {
                n_pred += 1;
                predictions.push(p.clone());
            }
            FirmwareMessage::Aircraft(_) => n_air += 1,
            FirmwareMessage::Heartbeat(h) => {
                if hb_next.is_some_and(|n| h.sequence != n) {
                    fail(format!("heartbeat sequence {} after {}", h.sequence, hb_next.unwrap_or(0).wrapping_sub(1)));
                }
                hb_next = Some(h.sequence.wrapping_add(1));
                n_hb += 1;
            }
            FirmwareMessage::Stats(s) => {
                n_stats += 1;
                last_stats = Some(*s);
            }
            FirmwareMessage::Boot(_) => fail("a second Boot without a Hello: the firmware restarted".into()),
        }
    }
    println!("raw_frames={raw_i} capture_frames={} fixes={n_fix} host_fixes={} aircraft_states={n_air} predictions={n_pred} heartbeats={n_hb} stats={n_stats}", host_frames.len(), expected_fixes.len());
    if raw_i != host_frames.len() {
        fail(format!("{raw_i} raw frames, the capture has {}", host_frames.len()));
    }
    if n_fix != expected_fixes.len() {
        fail(format!("{n_fix} fixes, the host tracker made {}", expected_fixes.len()));
    }
    let s = last_stats.unwrap_or_default();
    println!(
        "fw_frames={} fw_fixes={} fw_scenes={} fw_predictions={} fw_failures={} fw_skipped={} fw_link_sent={} fw_link_dropped={} fw_clock_resets={} fw_overruns={}",
        s.frames.iter().sum::<u32>(),
        s.fixes,
        s.scenes,
        s.predictions,
        s.prediction_failures,
        s.windows_skipped,
        s.link_sent,
        s.link_dropped,
        s.clock_resets,
        s.input_overruns
    );
    // predictions: the firmware's, bit for bit the host's for the same windows
    let mut equal = 0usize;
    let t0s: std::collections::BTreeSet<i64> = predictions.iter().map(|p| p.t0_s).collect();
    for p in &predictions {
        let Some(e) = expected_predictions.get(&(p.t0_s, p.address)) else { fail(format!("prediction t0={} {:06x}: the host has no such window", p.t0_s, p.address)) };
        let bits = |q: &Prediction| q.samples.iter().flat_map(|s| s.iter().flatten().map(|v| v.to_bits())).collect::<Vec<u64>>();
        if e.seed != p.seed || e.scene_agents != p.scene_agents || e.agent_index != p.agent_index || bits(e) != bits(p) || p.model_crc != boot.model_crc || p.wind_freshness != WindFreshness::Missing {
            let first = bits(e).iter().zip(bits(p)).position(|(a, b)| *a != b);
            fail(format!(
                "prediction t0={} {:06x} differs from the host's: seed {} / {}, agents {} / {}, index {} / {}, samples {} / {}, first differing value {first:?}",
                p.t0_s, p.address, p.seed, e.seed, p.scene_agents, e.scene_agents, p.agent_index, e.agent_index, p.samples.len(), e.samples.len()
            ));
        }
        equal += 1;
    }
    // the host predicts only as far as the frames go; the firmware likewise
    let host_only = expected_predictions.len() - equal;
    println!("predictions_equal={equal} prediction_seconds={} host_predictions={} host_only={host_only}", t0s.len(), expected_predictions.len());
    if n_pred == 0 {
        fail("no prediction".into());
    }
    if host_only != 0 {
        fail(format!("{host_only} host predictions the firmware did not send"));
    }
    if last_stats.is_none() {
        fail("no statistics after the frames".into());
    }
    if s.frames.iter().sum::<u32>() as usize != raw_i || s.fixes as usize != n_fix || s.predictions as usize != n_pred || s.link_dropped != 0 || s.prediction_failures != 0 {
        fail(format!("the last statistics disagree with the messages: {s:?}"));
    }
    // what the link carries: mean frame length per message kind, and the rate of each a
    // 921,600 baud 8N1 line (92,160 bytes/s) sustains alone
    let mut sizes: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for m in &msgs {
        let kind = match m {
            FirmwareMessage::Boot(_) => "boot",
            FirmwareMessage::RawFrame(_) => "raw_frame",
            FirmwareMessage::Fix(_) => "fix",
            FirmwareMessage::Aircraft(_) => "aircraft",
            FirmwareMessage::Prediction(_) => "prediction",
            FirmwareMessage::Stats(_) => "stats",
            FirmwareMessage::Heartbeat(_) => "heartbeat",
        };
        let mut buf = [0u8; trajair_core::link::MAX_FRAME];
        let n = trajair_core::link::encode(m, &mut buf).unwrap_or(0);
        let e = sizes.entry(kind).or_default();
        e.0 += 1;
        e.1 += n;
    }
    for (kind, (count, bytes)) in &sizes {
        let mean = *bytes as f64 / *count as f64;
        println!("link_size kind={kind} count={count} mean_frame_bytes={mean:.1} per_second_at_921600={:.0}", 92_160.0 / mean);
    }
    println!("link_check: ok");
}

/// The daemon's scene rule on the host's windows ending at `end`.
fn predict_host(model: &Model<'_>, scratch: &mut Scratch<MAX_AGENTS>, histories: &AgentHistories<16, 11>, end: i64, seed: u64, samples_n: usize, out: &mut BTreeMap<(i64, u32), Prediction>) {
    let mut windows = heapless::Vec::<(u32, [RunwayPoint; 11]), 16>::new();
    histories.complete_windows(end, &mut windows);
    windows.sort_unstable_by_key(|(a, _)| *a);
    for (chunk_index, chunk) in windows.chunks(MAX_AGENTS).enumerate().take(2) {
        let scene_seed = seed.wrapping_add(end as u64).wrapping_add((chunk_index as u64) << 40);
        let inputs: Vec<AgentInput> = chunk
            .iter()
            .map(|(_, w)| {
                let mut i = AgentInput::default();
                for (t, p) in w.iter().enumerate() {
                    i.obs[t] = [p.x_km, p.y_km, p.z_km];
                }
                i
            })
            .collect();
        model.encode(&inputs, scratch).unwrap_or_else(|e| fail(format!("host encode: {e}")));
        let k_max = match model.config().latent {
            LatentKind::Modes => samples_n.min(model.config().modes),
            LatentKind::Cvae => samples_n,
        };
        let mut gen = ZGenerator::new(scene_seed);
        let mut z = [0i8; MAX_LATENT];
        let mut per_agent: Vec<Vec<[[f64; 3]; 12]>> = vec![Vec::new(); chunk.len()];
        for k in 0..k_max {
            let latent = gen.latent(model, k, &mut z).unwrap_or_else(|e| fail(format!("host latent: {e}")));
            let mut pred = [AgentPrediction::default(); MAX_AGENTS];
            model.decode(latent, scratch, &mut pred[..chunk.len()]).unwrap_or_else(|e| fail(format!("host decode: {e}")));
            for (a, p) in pred[..chunk.len()].iter().enumerate() {
                let mut t = [[0.0; 3]; 12];
                t.copy_from_slice(&p.points[..12]);
                per_agent[a].push(t);
            }
        }
        for (a, (address, _)) in chunk.iter().enumerate() {
            let samples = heapless::Vec::from_slice(&per_agent[a]).unwrap_or_else(|_| fail("more than 5 samples".into()));
            out.insert(
                (end, *address),
                Prediction { t0_s: end, address: *address, scene_agents: chunk.len() as u8, agent_index: a as u8, model_crc: 0, seed: scene_seed, wind: [0.0, 0.0], wind_freshness: WindFreshness::Missing, samples },
            );
        }
    }
}
