//! From position samples to TrajAir's 1 Hz runway-frame tracks, and the per-aircraft ring
//! buffers of the last seconds that the model reads.
//!
//! Follows `adsb_preprocess/process.py` (docs/reference/trajairnet.md 2.3), step by step:
//! - filters: TrajAir's recorder keeps only airborne targets; `process_data` keeps
//!   `int(Altitude) < 6000` ft and `Range < 5` km from the receiver and drops repeated
//!   (Range, Bearing, ID) reports, i.e. stale repeats of the same position. All configurable.
//! - `convert_to_local_df`: the runway frame of [`crate::frame`], z = altitude ft x 0.3048/1000.
//! - `interp_data`: `groupby('ID').resample('S').mean()` averages each aircraft's samples in
//!   every whole UTC second `[s, s+1)`, then `interpolate(limit=60)` fills the empty seconds
//!   between two filled ones on the straight line joining them. pandas fills the FIRST 60
//!   empty seconds of a longer gap too (limit, forward) and `dropna` removes the rest; that
//!   is the default here ([`GapFill::PandasLimit`]), [`GapFill::WholeGapsOnly`] is the
//!   stricter "gaps of at most 60 s" reading.
//!
//! Streaming: a second is final once a sample from a later second arrives for that aircraft,
//! or [`Resampler::advance`] says the clock has passed it, so output lags input by about 1 s.
//! Gap fills are emitted when the aircraft reappears, before the bin that ends the gap, so
//! each aircraft's output is in increasing second order.
use crate::frame::{FrameError, LatLon, RunwayFrame, RunwayPoint};
use heapless::{Deque, Vec};

/// One position report, as the decoder's aircraft table gives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// ICAO 24-bit address (or a UAT/TIS-B address; any 24-bit identifier).
    pub address: u32,
    /// Receive time, seconds (Unix seconds for live data; scene seconds for synthesised).
    pub time_s: f64,
    pub position: LatLon,
    /// Pressure altitude, ft (TrajAir's `Altitude`, uncorrected).
    pub altitude_ft: f64,
    pub airborne: bool,
}

/// Which samples reach the resampler.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterConfig {
    /// Keep `trunc(altitude_ft) < max_altitude_ft` (TrajAir: 6000).
    pub max_altitude_ft: i64,
    /// Keep `range_km < max_range_km` from the receiver (TrajAir: 5).
    pub max_range_km: f64,
    /// Drop on-ground samples (TrajAir's recorder wrote only `OnGround == False`).
    pub require_airborne: bool,
    /// Drop a sample whose position equals the aircraft's previous accepted one (TrajAir's
    /// Range+Bearing+ID de-duplication of stale repeats).
    pub drop_repeated_positions: bool,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self { max_altitude_ft: 6000, max_range_km: 5.0, require_airborne: true, drop_repeated_positions: true }
    }
}

/// How empty seconds between two filled ones are filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GapFill {
    /// pandas `interpolate(limit=n)`: the first `n` empty seconds of any gap (TrajAir: 60).
    PandasLimit(u32),
    /// Only gaps of at most `n` empty seconds, wholly; longer ones stay empty.
    WholeGapsOnly(u32),
}

impl Default for GapFill {
    fn default() -> Self {
        GapFill::PandasLimit(60)
    }
}

/// Why a sample was not used. Every discard is counted in [`ResampleStats`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Discard {
    OnGround,
    TooHigh,
    TooFar,
    /// Non-finite time/altitude or an invalid latitude/longitude.
    InvalidSample,
    /// Same position as the aircraft's previous sample.
    Repeated,
    /// Older than a second already closed for this aircraft.
    OutOfOrder,
    /// A new aircraft while all `N` slots hold recently active ones.
    TableFull,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ResampleStats {
    pub accepted: u64,
    pub on_ground: u64,
    pub too_high: u64,
    pub too_far: u64,
    pub invalid: u64,
    pub repeated: u64,
    pub out_of_order: u64,
    pub table_full: u64,
    /// 1 Hz points emitted from samples / by interpolation.
    pub measured_points: u64,
    pub interpolated_points: u64,
    pub evicted_tracks: u64,
}

impl ResampleStats {
    fn count(&mut self, d: Discard) {
        let c = match d {
            Discard::OnGround => &mut self.on_ground,
            Discard::TooHigh => &mut self.too_high,
            Discard::TooFar => &mut self.too_far,
            Discard::InvalidSample => &mut self.invalid,
            Discard::Repeated => &mut self.repeated,
            Discard::OutOfOrder => &mut self.out_of_order,
            Discard::TableFull => &mut self.table_full,
        };
        *c += 1;
    }
}

/// One 1 Hz point of one aircraft.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackPoint {
    pub address: u32,
    /// The whole second (floor of the sample times) this point stands for.
    pub second: i64,
    pub point: RunwayPoint,
    /// Filled by interpolation rather than averaged from samples.
    pub interpolated: bool,
}

#[derive(Clone, Copy, Debug)]
struct OpenBin {
    second: i64,
    sum: [f64; 3],
    count: u32,
}

#[derive(Clone, Copy, Debug)]
struct Track {
    address: u32,
    open: Option<OpenBin>,
    last_closed: Option<(i64, [f64; 3])>,
    last_position: Option<LatLon>,
    last_second: i64,
}

/// Per-aircraft 1 Hz resampling for up to `N` aircraft at once.
#[derive(Clone, Debug)]
pub struct Resampler<const N: usize> {
    frame: RunwayFrame,
    filter: FilterConfig,
    gap_fill: GapFill,
    tracks: Vec<Track, N>,
    stats: ResampleStats,
}

impl<const N: usize> Resampler<N> {
    pub fn new(frame: RunwayFrame, filter: FilterConfig, gap_fill: GapFill) -> Self {
        Self { frame, filter, gap_fill, tracks: Vec::new(), stats: ResampleStats::default() }
    }

    pub fn stats(&self) -> &ResampleStats {
        &self.stats
    }

    pub fn frame(&self) -> &RunwayFrame {
        &self.frame
    }

    /// Feeds one sample; finished 1 Hz points go to `sink`.
    pub fn push<F: FnMut(TrackPoint)>(&mut self, sample: &Sample, mut sink: F) -> Result<(), Discard> {
        let result = self.push_inner(sample, &mut sink);
        match result {
            Ok(()) => self.stats.accepted += 1,
            Err(d) => self.stats.count(d),
        }
        result
    }

    fn push_inner<F: FnMut(TrackPoint)>(&mut self, s: &Sample, sink: &mut F) -> Result<(), Discard> {
        if !s.time_s.is_finite() || !s.altitude_ft.is_finite() || libm::fabs(s.time_s) > 1e15 {
            return Err(Discard::InvalidSample);
        }
        if self.filter.require_airborne && !s.airborne {
            return Err(Discard::OnGround);
        }
        // TrajAir: int(Altitude) < 6000 (truncation toward zero).
        if libm::trunc(s.altitude_ft) >= self.filter.max_altitude_ft as f64 {
            return Err(Discard::TooHigh);
        }
        let (range_km, bearing) = self.frame.range_bearing(s.position).map_err(|e| match e {
            FrameError::InvalidCoordinate | FrameError::DegenerateRunway | FrameError::NoConvergence => {
                Discard::InvalidSample
            }
        })?;
        // TrajAir: float(Range) < 5.
        if range_km.is_nan() || range_km >= self.filter.max_range_km {
            return Err(Discard::TooFar);
        }
        let second = libm::floor(s.time_s) as i64;
        let index = self.track_index(s.address, second, sink)?;
        let Some(track) = self.tracks.get_mut(index) else { return Err(Discard::TableFull) };
        if self.filter.drop_repeated_positions && track.last_position == Some(s.position) {
            return Err(Discard::Repeated);
        }
        let closed_second = track.last_closed.map(|c| c.0);
        match track.open {
            Some(bin) if second < bin.second => return Err(Discard::OutOfOrder),
            None if closed_second.is_some_and(|c| second <= c) => return Err(Discard::OutOfOrder),
            _ => {}
        }
        let (x, y) = self.frame.from_range_bearing(range_km, bearing);
        let z = s.altitude_ft * crate::frame::KM_PER_FT;
        if let Some(bin) = track.open {
            if bin.second != second {
                Self::close(track, self.gap_fill, &mut self.stats, sink);
            }
        }
        let bin = track.open.get_or_insert(OpenBin { second, sum: [0.0; 3], count: 0 });
        bin.sum[0] += x;
        bin.sum[1] += y;
        bin.sum[2] += z;
        bin.count += 1;
        track.last_position = Some(s.position);
        track.last_second = second;
        Ok(())
    }

    /// The slot of `address`, allocating one (evicting the longest-quiet track when full and
    /// it has been quiet for longer than any gap could be filled).
    fn track_index<F: FnMut(TrackPoint)>(&mut self, address: u32, second: i64, sink: &mut F) -> Result<usize, Discard> {
        if let Some(i) = self.tracks.iter().position(|t| t.address == address) {
            return Ok(i);
        }
        let fresh = Track { address, open: None, last_closed: None, last_position: None, last_second: second };
        if self.tracks.push(fresh).is_ok() {
            return Ok(self.tracks.len() - 1);
        }
        let horizon = i64::from(self.max_fill()) + 1;
        let oldest = self
            .tracks
            .iter()
            .enumerate()
            .min_by_key(|(_, t)| t.last_second)
            .map(|(i, t)| (i, t.last_second));
        match oldest {
            Some((i, last)) if second - last > horizon => {
                if let Some(t) = self.tracks.get_mut(i) {
                    Self::close(t, self.gap_fill, &mut self.stats, sink);
                    *t = fresh;
                }
                self.stats.evicted_tracks += 1;
                Ok(i)
            }
            _ => Err(Discard::TableFull),
        }
    }

    fn max_fill(&self) -> u32 {
        match self.gap_fill {
            GapFill::PandasLimit(n) | GapFill::WholeGapsOnly(n) => n,
        }
    }

    /// Closes the open bin of a track: gap fill first, then the bin's mean.
    fn close<F: FnMut(TrackPoint)>(track: &mut Track, gap_fill: GapFill, stats: &mut ResampleStats, sink: &mut F) {
        let Some(bin) = track.open.take() else { return };
        let n = f64::from(bin.count.max(1));
        let mean = [bin.sum[0] / n, bin.sum[1] / n, bin.sum[2] / n];
        if let Some((prev_second, prev)) = track.last_closed {
            let empty = bin.second - prev_second - 1;
            let fill = match gap_fill {
                GapFill::PandasLimit(limit) => empty.min(i64::from(limit)),
                GapFill::WholeGapsOnly(limit) if empty <= i64::from(limit) => empty,
                GapFill::WholeGapsOnly(_) => 0,
            };
            let span = (empty + 1) as f64;
            for k in 1..=fill.max(0) {
                let f = k as f64 / span;
                let lerp = |i: usize| prev[i] + (mean[i] - prev[i]) * f;
                stats.interpolated_points += 1;
                sink(TrackPoint {
                    address: track.address,
                    second: prev_second + k,
                    point: RunwayPoint { x_km: lerp(0), y_km: lerp(1), z_km: lerp(2) },
                    interpolated: true,
                });
            }
        }
        stats.measured_points += 1;
        sink(TrackPoint {
            address: track.address,
            second: bin.second,
            point: RunwayPoint { x_km: mean[0], y_km: mean[1], z_km: mean[2] },
            interpolated: false,
        });
        track.last_closed = Some((bin.second, mean));
    }

    /// The clock reached `now_s`: every second before `floor(now_s)` is final.
    pub fn advance<F: FnMut(TrackPoint)>(&mut self, now_s: f64, mut sink: F) {
        if !now_s.is_finite() {
            return;
        }
        let now = libm::floor(now_s) as i64;
        for t in self.tracks.iter_mut() {
            if t.open.is_some_and(|b| b.second < now) {
                Self::close(t, self.gap_fill, &mut self.stats, &mut sink);
            }
        }
    }

    /// End of input: closes every open second.
    pub fn flush<F: FnMut(TrackPoint)>(&mut self, mut sink: F) {
        for t in self.tracks.iter_mut() {
            Self::close(t, self.gap_fill, &mut self.stats, &mut sink);
        }
    }
}

/// The last `LEN` seconds of one aircraft's 1 Hz track.
#[derive(Clone, Debug)]
struct History<const LEN: usize> {
    address: u32,
    points: Deque<(i64, RunwayPoint), LEN>,
}

/// Ring buffers of the last `LEN` seconds (TrajAir: 11 observed points) for up to `N`
/// aircraft, fed with [`TrackPoint`]s in per-aircraft second order.
#[derive(Clone, Debug)]
pub struct AgentHistories<const N: usize, const LEN: usize> {
    histories: Vec<History<LEN>, N>,
    /// Points refused because every slot held an aircraft updated more recently.
    pub refused: u64,
}

impl<const N: usize, const LEN: usize> Default for AgentHistories<N, LEN> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const LEN: usize> AgentHistories<N, LEN> {
    pub fn new() -> Self {
        Self { histories: Vec::new(), refused: 0 }
    }

    /// Appends a point; a point not after the aircraft's newest is ignored (returns false).
    pub fn push(&mut self, p: &TrackPoint) -> bool {
        let index = match self.histories.iter().position(|h| h.address == p.address) {
            Some(i) => i,
            None => {
                let fresh = History { address: p.address, points: Deque::new() };
                if self.histories.push(fresh.clone()).is_ok() {
                    self.histories.len() - 1
                } else {
                    // Replace the aircraft heard from least recently, if older than this point.
                    let oldest = self
                        .histories
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, h)| h.points.back().map_or(i64::MIN, |b| b.0));
                    match oldest {
                        Some((i, h)) if h.points.back().is_none_or(|b| b.0 < p.second) => {
                            if let Some(slot) = self.histories.get_mut(i) {
                                *slot = fresh;
                            }
                            i
                        }
                        _ => {
                            self.refused += 1;
                            return false;
                        }
                    }
                }
            }
        };
        let Some(h) = self.histories.get_mut(index) else { return false };
        if h.points.back().is_some_and(|b| b.0 >= p.second) {
            return false;
        }
        if h.points.is_full() {
            h.points.pop_front();
        }
        h.points.push_back((p.second, p.point)).is_ok()
    }

    /// The `LEN` points of `address` ending at `end_second`, oldest first, if all present.
    pub fn window(&self, address: u32, end_second: i64) -> Option<[RunwayPoint; LEN]> {
        let h = self.histories.iter().find(|h| h.address == address)?;
        if h.points.len() != LEN {
            return None;
        }
        let start = end_second - (LEN as i64 - 1);
        let mut out = [RunwayPoint { x_km: 0.0, y_km: 0.0, z_km: 0.0 }; LEN];
        for (k, (slot, (second, point))) in out.iter_mut().zip(h.points.iter()).enumerate() {
            if *second != start + k as i64 {
                return None;
            }
            *slot = *point;
        }
        Some(out)
    }

    /// Every aircraft with a complete window ending at `end_second` (address, points).
    pub fn complete_windows(&self, end_second: i64, out: &mut Vec<(u32, [RunwayPoint; LEN]), N>) {
        out.clear();
        for h in &self.histories {
            if let Some(w) = self.window(h.address, end_second) {
                let _ = out.push((h.address, w));
            }
        }
    }
}
