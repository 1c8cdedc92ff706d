//! The receiver firmware (issue 16): the appliance's microcontroller half on the STM32F405
//! (QEMU `netduinoplus2`). It reads a Mode-S Beast stream (with the ADSBee UAT extension) on
//! USART1, frames and decodes it with trajair-core, keeps the aircraft table, resamples the
//! fixes to 1 Hz in the KBTP runway frame with TrajAir's filters and gap filling (as the
//! daemon's predict loop does), and every second runs the int8 TrajAirNet
//! (`models/edge-w5e-q2.tjq8`, read in place from flash) for the aircraft with 11 s of history;
//! it sends every raw frame, fix, aircraft state, prediction, its statistics and a heartbeat
//! to the host on USART2 over the link of `docs/link.md` (`trajair_core::link`), and takes
//! the host's wind, hello and flow-control messages back.
//!
//! Time: the event clock is the Beast 12 MHz counter of the frames read (the firmware has no
//! wall clock); fixes, 1 Hz bins and prediction windows follow it, exactly as the daemon's
//! loop follows its event time: the tick of second T runs before the first frame stamped at
//! or after T, closes the seconds before T and predicts the window ending at T - 1, seeded
//! `seed + (T - 1) + (chunk << 40)`. A step back of more than 10 s is a receiver reset: the
//! tracks restart (counted). Uptime (heartbeats, raw-frame receive times) is SysTick on the
//! core clock (168 MHz nominal).
//!
//! Fixed capacity everywhere: 32 aircraft in the table (the oldest evicted when full,
//! counted), 16 in the 1 Hz resampler and the windows, at most 2 scenes of 8 a second (more
//! windows are counted skipped), a 4 KiB send queue that drops the oldest frame when full
//! (counted), which is what happens while the host has paused the link. I/O is polled
//! (`usart.rs`).
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use heapless::Vec;
use panic_semihosting as _;
use trajair_core::frame::{LatLon, RunwayFrame, RunwayPoint};
use trajair_core::framing::{BeastFramer, Frame, FrameKind, TICKS_PER_SECOND};
use trajair_core::link::{
    self, AircraftState, Boot, FirmwareMessage, Fix, Heartbeat, HostMessage, LinkDecoder, Prediction, RawFrame, Stats, TxQueue,
    WindFreshness, MAX_FRAME, MAX_RAW_FRAME, MAX_SAMPLES,
};
use trajair_core::model::{crc32, AgentInput, AgentPrediction, LatentKind, Model, Scratch, ZGenerator, MAX_AGENTS, MAX_LATENT};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::protocol::{OBSERVED_POINTS, PREDICTED_POINTS};
use trajair_core::resample::{AgentHistories, FilterConfig, GapFill, Resampler, Sample, TrackPoint};
use trajair_core::tracks::{AircraftTable, TrackerConfig};
use trajair_core::uat;

// Only the painting runs here: the HIL reads the high-water mark from a RAM dump
// (tests/ci.d/60-firmware-receiver.sh), since the receiver has no console.
#[allow(dead_code)]
#[path = "../stack_paint.rs"]
mod stack_paint;
#[path = "../usart.rs"]
mod usart;

use usart::Usart;

/// 4-aligned copy of the model file in flash (the reader views it in place).
#[repr(C, align(4))]
struct Aligned<T: ?Sized>(T);
static MODEL: &Aligned<[u8]> = &Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/model.tjq8")));
const MODEL_NAME: &str = env!("TRAJAIR_FIRMWARE_MODEL_NAME");

/// Aircraft in the tracker's table (a power of two).
const AIRCRAFT: usize = 32;
/// Aircraft in the 1 Hz resampler and the windows.
const TRACKED: usize = 16;
/// Scenes (of up to 8 aircraft) predicted per second.
const MAX_SCENES_PER_TICK: usize = 2;
/// Best-of-N (the daemon's default).
const SAMPLES: usize = 5;
/// The daemon's default base seed.
const SEED: u64 = 0;
/// Send queue: bytes, frames.
const TX_BYTES: usize = 4096;
const TX_FRAMES: usize = 64;
/// An event clock step back beyond this is a receiver reset (s).
const RESET_AFTER_S: f64 = 10.0;
/// The daemon's catch-up bound: a jump further ahead skips the ticks in between.
const MAX_CATCH_UP_TICKS: i64 = 300;
/// Input silence after which changed statistics are sent at once (ms).
const INPUT_SILENT_MS: u64 = 10;
/// SysTick ticks per millisecond (168 MHz core clock).
const SYSTICK_PER_MS: u64 = 168_000;

#[path = "../systick.rs"]
mod systick;

fn uptime_ms() -> u64 {
    systick::ticks() / SYSTICK_PER_MS
}

/// Everything the receiver keeps, in one static (initialised field by field at boot).
struct App {
    model: Model<'static>,
    model_crc: u32,
    table: AircraftTable<AIRCRAFT>,
    resampler: Resampler<TRACKED>,
    histories: AgentHistories<TRACKED, OBSERVED_POINTS>,
    tx: TxQueue<TX_BYTES, TX_FRAMES>,
    host: LinkDecoder,
    link: Usart,
    stats: Stats,
    /// Event clock (s), its last tick due, the last window end predicted.
    event_s: Option<f64>,
    next_tick: Option<i64>,
    last_scene_second: i64,
    wind: ([f64; 2], WindFreshness),
    heartbeat_seq: u32,
    next_heartbeat_ms: u64,
    /// When the receiver input last gave a byte, and whether statistics changed since the
    /// last Stats message (sent once a second and when the input falls silent).
    last_input_ms: u64,
    stats_dirty: bool,
    boot_requested: bool,
    /// The host paused the link (`HostMessage::Flow`): nothing is sent, the queue fills and
    /// drops its oldest frames.
    paused: bool,
}

static mut APP: MaybeUninit<App> = MaybeUninit::uninit();
static mut FRAMER: BeastFramer = BeastFramer::new();
static mut SCRATCH: Scratch<MAX_AGENTS> = Scratch::new();
/// One scene's predictions, `[agent][sample]`.
static mut SCENE_OUT: [[[[f64; 3]; PREDICTED_POINTS]; MAX_SAMPLES]; MAX_AGENTS] = [[[[0.0; 3]; PREDICTED_POINTS]; MAX_SAMPLES]; MAX_AGENTS];
/// One scene's inputs and one sample's outputs (statics: the prediction path's stack stays small).
static mut SCENE_IN: [AgentInput; MAX_AGENTS] = [AgentInput { obs: [[0.0; 3]; 12], wind: [[0.0; 2]; 12] }; MAX_AGENTS];
static mut SAMPLE_OUT: [AgentPrediction; MAX_AGENTS] = [AgentPrediction { points: [[0.0; 3]; 16] }; MAX_AGENTS];
/// The windows of one tick.
static mut WINDOWS: Vec<(u32, [RunwayPoint; OBSERVED_POINTS]), TRACKED> = Vec::new();
/// The frame being encoded.
static mut FRAME_BUF: [u8; MAX_FRAME] = [0; MAX_FRAME];

fn resampler() -> Resampler<TRACKED> {
    Resampler::new(RunwayFrame::kbtp(), FilterConfig::default(), GapFill::PandasLimit(60))
}

#[entry]
fn main() -> ! {
    stack_paint::paint_stack();
    let mut cp = cortex_m::Peripherals::take().unwrap();
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();
    usart::enable_pins_and_clocks();
    let mut beast = Usart::new(usart::USART1);
    beast.init(usart::BRR_3M_APB2);
    let mut link_uart = Usart::new(usart::USART2);
    link_uart.init(usart::BRR_921600_APB1);

    // SAFETY: single-threaded; these statics are referenced only here, once, and the
    // SysTick handler touches none of them.
    let (app, framer, scratch) = unsafe {
        let p = (*addr_of_mut!(APP)).as_mut_ptr();
        init_app(p, link_uart);
        (&mut *p, &mut *addr_of_mut!(FRAMER), &mut *addr_of_mut!(SCRATCH))
    };
    app.send_boot();
    let mut chunk = [0u8; 64];
    loop {
        // receiver input: what the UART has now, through the framer
        let mut n = 0;
        while n < chunk.len() {
            match beast.read() {
                Some(b) => {
                    chunk[n] = b;
                    n += 1;
                }
                None => break,
            }
        }
        if n > 0 {
            app.stats.input_bytes = app.stats.input_bytes.wrapping_add(n as u64);
            let now = uptime_ms();
            framer.push(&chunk[..n], |frame| app.on_frame(&frame, now, scratch));
            app.last_input_ms = now;
            app.stats_dirty = true;
        }
        app.stats.input_overruns = beast.overruns;
        // host input
        while let Some(b) = app.link.read() {
            app.on_host_byte(b);
        }
        if app.boot_requested {
            app.boot_requested = false;
            app.send_boot();
        }
        let now = uptime_ms();
        if now >= app.next_heartbeat_ms {
            app.next_heartbeat_ms = now + 1000;
            app.send_stats(framer, now);
            app.send_heartbeat(now);
        } else if app.stats_dirty && now >= app.last_input_ms + INPUT_SILENT_MS {
            app.send_stats(framer, now);
        }
        app.pump();
    }
}

/// Writes every field of the app in place (the table alone is 13 KB: no big temporaries;
/// not inlined, so its frame is gone before the main loop runs).
///
/// # Safety
/// `p` points to the `APP` static, not yet initialised and not otherwise referenced.
#[inline(never)]
unsafe fn init_app(p: *mut App, link_uart: Usart) {
    let model = match Model::parse(&MODEL.0) {
        Ok(m) => m,
        // the bundled model is checked by the host build; a corrupt flash image cannot predict
        Err(_) => panic!("bundled model does not parse"),
    };
    // SAFETY: each write initialises one field of the uninitialised App behind `p`.
    unsafe {
        addr_of_mut!((*p).model).write(model);
        addr_of_mut!((*p).model_crc).write(crc32(&MODEL.0));
        addr_of_mut!((*p).table).write(AircraftTable::new(TrackerConfig::default()));
        addr_of_mut!((*p).resampler).write(resampler());
        addr_of_mut!((*p).histories).write(AgentHistories::new());
        addr_of_mut!((*p).tx).write(TxQueue::new());
        addr_of_mut!((*p).host).write(LinkDecoder::new());
        addr_of_mut!((*p).link).write(link_uart);
        addr_of_mut!((*p).stats).write(Stats::default());
        addr_of_mut!((*p).event_s).write(None);
        addr_of_mut!((*p).next_tick).write(None);
        addr_of_mut!((*p).last_scene_second).write(i64::MIN);
        addr_of_mut!((*p).wind).write(([0.0, 0.0], WindFreshness::Missing));
        addr_of_mut!((*p).heartbeat_seq).write(0);
        addr_of_mut!((*p).next_heartbeat_ms).write(0);
        addr_of_mut!((*p).last_input_ms).write(0);
        addr_of_mut!((*p).stats_dirty).write(false);
        addr_of_mut!((*p).paused).write(false);
        addr_of_mut!((*p).boot_requested).write(false);
    }
}

impl App {
    /// Encodes and queues one message (a full queue drops its oldest frames, counted).
    #[inline(never)]
    fn send(&mut self, msg: &FirmwareMessage) {
        // SAFETY: FRAME_BUF is used only here, and `send` does not re-enter.
        let buf = unsafe { &mut *addr_of_mut!(FRAME_BUF) };
        match link::encode(msg, buf) {
            Ok(n) => {
                self.tx.push(&buf[..n]);
            }
            // every message fits MAX_PAYLOAD by construction (the link_codec tests); were one
            // not to, it is lost like a frame dropped from the queue
            Err(_) => {
                self.tx.push(&[]);
            }
        }
        self.pump();
    }

    /// Hands queued bytes to the link UART while it takes them.
    fn pump(&mut self) {
        while !self.paused {
            let bytes = self.tx.peek();
            let Some(&b) = bytes.first() else { break };
            if !self.link.try_write(b) {
                break;
            }
            self.tx.consume(1);
        }
    }

    fn send_boot(&mut self) {
        let mut name = heapless::String::new();
        let _ = name.push_str(MODEL_NAME);
        let v = |s: &str| s.parse::<u8>().unwrap_or(0);
        let boot = Boot {
            firmware_version: [v(env!("CARGO_PKG_VERSION_MAJOR")), v(env!("CARGO_PKG_VERSION_MINOR")), v(env!("CARGO_PKG_VERSION_PATCH"))],
            model_name: name,
            model_crc: self.model_crc,
            samples: SAMPLES as u8,
            seed: SEED,
        };
        self.send(&FirmwareMessage::Boot(boot));
    }

    fn on_host_byte(&mut self, b: u8) {
        let mut wind = None;
        let mut hello = false;
        let mut flow = None;
        self.host.push::<HostMessage, _>(&[b], |r| match r {
            Ok(HostMessage::Hello) => hello = true,
            Ok(HostMessage::Wind { x_mps, y_mps, freshness }) => wind = Some(([x_mps, y_mps], freshness)),
            Ok(HostMessage::Flow { paused }) => flow = Some(paused),
            Err(_) => {}
        });
        if let Some(paused) = flow {
            self.paused = paused;
        }
        if let Some(w) = wind {
            self.wind = w;
        }
        self.boot_requested |= hello;
        let s = self.host.stats();
        self.stats.host_frames_ok = s.frames_ok;
        self.stats.host_frames_bad = s.rejected();
    }

    fn send_stats(&mut self, framer: &BeastFramer, now_ms: u64) {
        self.stats_dirty = false;
        let fs = framer.stats();
        let ts = self.table.stats();
        self.stats.uptime_ms = now_ms;
        for k in FrameKind::ALL {
            self.stats.frames[k.index()] = fs.count(k) as u32;
        }
        self.stats.framer_resyncs = fs.resyncs as u32;
        self.stats.garbage_bytes = fs.garbage_bytes as u32;
        self.stats.aircraft = self.table.len() as u16;
        self.stats.aircraft_table_full = ts.evicted_full as u32;
        let tx = *self.tx.stats();
        self.stats.link_sent = tx.queued;
        self.stats.link_dropped = tx.dropped;
        let stats = self.stats;
        self.send(&FirmwareMessage::Stats(stats));
    }

    fn send_heartbeat(&mut self, now_ms: u64) {
        let hb = Heartbeat { uptime_ms: now_ms, sequence: self.heartbeat_seq, event_ticks: self.event_s.map(|s| (s * TICKS_PER_SECOND as f64) as u64) };
        self.heartbeat_seq = self.heartbeat_seq.wrapping_add(1);
        self.send(&FirmwareMessage::Heartbeat(hb));
    }

    /// One frame from the framer: sent raw, then the clock, then decoded and tracked.
    #[inline(never)]
    fn on_frame<const N: usize>(&mut self, frame: &Frame<'_>, now_ms: u64, scratch: &mut Scratch<N>) {
        self.send_raw(frame, now_ms);
        let t = match frame.timestamp {
            Some(ticks) => ticks as f64 / TICKS_PER_SECOND as f64,
            None => match self.event_s {
                Some(s) => s,
                None => return,
            },
        };
        match self.event_s {
            Some(s) if t < s - RESET_AFTER_S => self.restart(t),
            Some(s) if t <= s => {}
            _ => self.event_s = Some(t),
        }
        if let Some(s) = self.event_s {
            self.advance_to(s, scratch);
        }
        let fix = match frame.kind {
            FrameKind::ModeSShort | FrameKind::ModeSLong => match modes::decode(frame.data, &DecodeOptions::default()) {
                Ok(msg) => {
                    self.stats.modes_decoded = self.stats.modes_decoded.wrapping_add(1);
                    self.table.update_modes(&msg, t)
                }
                Err(_) => {
                    self.stats.modes_rejected = self.stats.modes_rejected.wrapping_add(1);
                    None
                }
            },
            FrameKind::UatDownlink => match uat::decode_downlink(frame.data) {
                Ok(d) => self.table.update_uat(&d, t),
                Err(_) => None,
            },
            _ => None,
        };
        if let Some(fix) = fix {
            self.stats.fixes = self.stats.fixes.wrapping_add(1);
            let ticks = frame.timestamp.unwrap_or((t * TICKS_PER_SECOND as f64) as u64);
            self.send_fix(&fix, ticks, frame.kind);
            // the daemon's `sample_of`: no altitude, no sample
            if let Some(alt) = fix.alt_baro_ft.or(fix.alt_geom_ft) {
                let sample = Sample { address: fix.address, time_s: fix.time_s, position: LatLon::new(fix.lat, fix.lon), altitude_ft: f64::from(alt), airborne: !fix.on_ground };
                let histories = &mut self.histories;
                let _ = self.resampler.push(&sample, |p: TrackPoint| {
                    histories.push(&p);
                });
            }
        }
    }

    /// Each message is built in a function of its own, off the prediction path's stack.
    #[inline(never)]
    fn send_raw(&mut self, frame: &Frame<'_>, now_ms: u64) {
        let mut data: Vec<u8, MAX_RAW_FRAME> = Vec::new();
        let _ = data.extend_from_slice(&frame.data[..frame.data.len().min(MAX_RAW_FRAME)]);
        self.send(&FirmwareMessage::RawFrame(RawFrame { rx_uptime_ms: now_ms, kind: frame.kind.into(), mlat_ticks: frame.timestamp, signal: frame.signal, data }));
    }

    #[inline(never)]
    fn send_fix(&mut self, fix: &trajair_core::tracks::Fix, ticks: u64, kind: FrameKind) {
        self.send(&FirmwareMessage::Fix(Fix::from_track(fix, ticks, kind)));
    }

    #[inline(never)]
    fn send_state(&mut self, address: u32) {
        let Some(a) = self.table.get(address) else { return };
        self.send(&FirmwareMessage::Aircraft(AircraftState::from_track(a)));
    }

    /// Agent `a` of the scene just run (SCENE_OUT) as one Prediction message.
    #[inline(never)]
    fn send_prediction(&mut self, end: i64, address: u32, agents: usize, a: usize, seed: u64, samples: usize) {
        // SAFETY: SCENE_OUT was filled by run_scene and is not referenced elsewhere now.
        let out = unsafe { &*core::ptr::addr_of!(SCENE_OUT) };
        let mut s: Vec<[[f64; 3]; PREDICTED_POINTS], MAX_SAMPLES> = Vec::new();
        for track in out[a].iter().take(samples) {
            let _ = s.push(*track);
        }
        let p = Prediction {
            t0_s: end,
            address,
            scene_agents: agents as u8,
            agent_index: a as u8,
            model_crc: self.model_crc,
            seed,
            wind: self.wind.0,
            wind_freshness: self.wind.1,
            samples: s,
        };
        self.stats.predictions = self.stats.predictions.wrapping_add(1);
        self.send(&FirmwareMessage::Prediction(p));
    }

    /// The event clock stepped back: a new receiver epoch, tracks from empty.
    fn restart(&mut self, t: f64) {
        self.stats.clock_resets = self.stats.clock_resets.wrapping_add(1);
        self.table = AircraftTable::new(TrackerConfig::default());
        self.resampler = resampler();
        self.histories = AgentHistories::new();
        self.event_s = Some(t);
        self.next_tick = None;
        self.last_scene_second = i64::MIN;
    }

    /// Every tick due by event time `t` (the daemon's `advance_to`).
    fn advance_to<const N: usize>(&mut self, t: f64, scratch: &mut Scratch<N>) {
        let latest_due = libm::floor(t) as i64;
        let next = match self.next_tick {
            Some(n) if latest_due - n > MAX_CATCH_UP_TICKS => latest_due - MAX_CATCH_UP_TICKS,
            Some(n) => n,
            None => latest_due + 1,
        };
        let mut second = next;
        while second <= latest_due {
            self.tick(second, scratch);
            second += 1;
        }
        self.next_tick = Some(second);
    }

    /// The 1 Hz tick of second `second`: closes the bins before it, predicts the window
    /// ending at `second - 1`, reports the aircraft heard in the second before.
    #[inline(never)]
    fn tick<const N: usize>(&mut self, second: i64, scratch: &mut Scratch<N>) {
        let now = second as f64;
        let histories = &mut self.histories;
        self.resampler.advance(now, |p| {
            histories.push(&p);
        });
        let end = second - 1;
        if end > self.last_scene_second {
            self.last_scene_second = end;
            self.predict(end, scratch);
        }
        // addresses first (the table stays borrowed only while one state is copied out)
        let mut heard: Vec<u32, AIRCRAFT> = Vec::new();
        for a in self.table.iter().filter(|a| a.last_seen_s >= now - 1.0 && a.last_seen_s < now) {
            let _ = heard.push(a.address);
        }
        for address in heard {
            self.send_state(address);
        }
        self.table.evict_silent(now);
    }

    /// Every complete window ending at `end`, in address order, in scenes of up to 8.
    #[inline(never)]
    fn predict<const N: usize>(&mut self, end: i64, scratch: &mut Scratch<N>) {
        // SAFETY: WINDOWS is referenced only here (predict does not re-enter).
        let windows = unsafe { &mut *addr_of_mut!(WINDOWS) };
        self.histories.complete_windows(end, windows);
        if windows.is_empty() {
            return;
        }
        windows.sort_unstable_by_key(|(a, _)| *a);
        let scenes = windows.len().div_ceil(MAX_AGENTS);
        if scenes > MAX_SCENES_PER_TICK {
            let skipped = windows.len() - MAX_SCENES_PER_TICK * MAX_AGENTS;
            self.stats.windows_skipped = self.stats.windows_skipped.wrapping_add(skipped as u32);
        }
        for (chunk_index, chunk) in windows.chunks(MAX_AGENTS).enumerate().take(MAX_SCENES_PER_TICK) {
            let seed = SEED.wrapping_add(end as u64).wrapping_add((chunk_index as u64) << 40);
            match self.run_scene(chunk, seed, scratch) {
                Ok(samples) => {
                    self.stats.scenes = self.stats.scenes.wrapping_add(1);
                    for (a, (address, _)) in chunk.iter().enumerate() {
                        self.send_prediction(end, *address, chunk.len(), a, seed, samples);
                    }
                }
                Err(_) => self.stats.prediction_failures = self.stats.prediction_failures.wrapping_add(1),
            }
        }
    }

    /// Encodes the scene once and decodes each sample (the daemon's `Int8Predictor`),
    /// leaving `[agent][sample]` in SCENE_OUT; returns the samples drawn.
    #[inline(never)]
    fn run_scene<const N: usize>(&mut self, chunk: &[(u32, [RunwayPoint; OBSERVED_POINTS])], seed: u64, scratch: &mut Scratch<N>) -> Result<usize, trajair_core::model::ModelError> {
        // SAFETY: SCENE_IN and SAMPLE_OUT are referenced only here (run_scene does not re-enter).
        let (inputs, pred) = unsafe { (&mut *addr_of_mut!(SCENE_IN), &mut *addr_of_mut!(SAMPLE_OUT)) };
        for (input, (_, w)) in inputs.iter_mut().zip(chunk) {
            for (t, p) in w.iter().enumerate() {
                input.obs[t] = [p.x_km, p.y_km, p.z_km];
                input.wind[t] = self.wind.0;
            }
        }
        let n = chunk.len();
        self.model.encode(&inputs[..n], scratch)?;
        let samples = match self.model.config().latent {
            LatentKind::Cvae => SAMPLES,
            LatentKind::Modes => SAMPLES.min(self.model.config().modes),
        }
        .min(MAX_SAMPLES);
        let mut gen = ZGenerator::new(seed);
        let mut z = [0i8; MAX_LATENT];
        // SAFETY: SCENE_OUT is referenced only by run_scene and, after it, send_prediction.
        let out = unsafe { &mut *addr_of_mut!(SCENE_OUT) };
        for k in 0..samples {
            let latent = gen.latent(&self.model, k, &mut z)?;
            self.model.decode(latent, scratch, &mut pred[..n])?;
            for (agent_out, p) in out.iter_mut().zip(&pred[..n]) {
                agent_out[k].copy_from_slice(&p.points[..PREDICTED_POINTS]);
            }
            // keep the link moving between samples
            self.pump();
        }
        Ok(samples)
    }
}
