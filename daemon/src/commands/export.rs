//! `trajaird export`: recorded fixes and METARs -> the TrajAir dataset layout.
//!
//! Reads the recorder's SQLite database (schema: `daemon/src/store/schema.rs` on branch
//! `recorder`, migration 1: tables `fixes`, `identities`, `metar`; times are UTC Unix
//! seconds) read-only, and writes under `--out`:
//! - `raw_data/<MM-DD-YY>_adsb/<n>.csv`, a folder per UTC day of the rows' own Date (not
//!   of `--from`): one row per airborne fix, with the columns of
//!   TrajAir's recorder (`ID, Time, Date, Altitude, Speed, Heading, Lat, Lon, Age, Range,
//!   Bearing, Tail, AltisGNSS`; docs/reference/trajairnet.md 2.3). Date/Time are written as
//!   `%m/%d/%Y` / `%H:%M:%S.%f`, the format `adsb_preprocess/process.py` parses. ID is the
//!   address in decimal, Range/Bearing the WGS84 geodesic from the receiver (km, degrees),
//!   Age 0 (each row is a fresh fix, not a re-sent stale one).
//! - `processed_data/<scene>.txt`: the processed rows (`Frame ID x y z wind_x wind_y`, space
//!   separated, CRLF), built exactly as TrajAir builds them from that raw file: the filters
//!   and 1 Hz resampling of `trajair_core::resample`, Frame from the first second, wind from
//!   the nearest METAR by minute with the previous wind reused for variable/missing wind, and
//!   `trajair_core::scene` segmentation. The train/test split is left to the user (TrajAir's
//!   code has none either).
use anyhow::{bail, Context};
use crate::store::read::Reader;
use std::collections::BTreeMap;
use std::path::PathBuf;
use trajair_core::frame::{LatLon, RunwayFrame};
use trajair_core::metar::{self, civil_from_days, days_from_civil, WindHistory, WindObservation};
use trajair_core::resample::{GapFill, Resampler, Sample, TrackPoint};
use trajair_core::scene::{FrameClock, Placement, SceneRow, SceneSegmenter};

/// `--db FILE --from T --to T`: a recorder database and a time range, as `export` and
/// `query` both take them.
#[derive(clap::Args)]
pub struct DbRange {
    /// The recorder's SQLite database (read-only; a running daemon may keep writing it).
    #[arg(long)]
    pub db: PathBuf,
    /// Start (inclusive): Unix seconds or UTC `YYYY-MM-DDTHH:MM:SS[Z]`.
    #[arg(long)]
    pub from: String,
    /// End (exclusive), same forms.
    #[arg(long)]
    pub to: String,
}

impl DbRange {
    /// `[from, to)` in UTC Unix seconds; `--to` must come after `--from`.
    pub fn seconds(&self) -> anyhow::Result<(f64, f64)> {
        let (from, to) = (parse_time(&self.from)?, parse_time(&self.to)?);
        if to <= from {
            bail!("--to ({}) must be after --from ({})", self.to, self.from);
        }
        Ok((from, to))
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub range: DbRange,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of the first processed scene file.
    #[arg(long, default_value_t = 1)]
    pub first_scene: u32,
    /// Number of the raw CSV file inside its `MM-DD-YY_adsb` folder.
    #[arg(long, default_value_t = 1)]
    pub raw_file_number: u32,
}

/// Unix seconds from `1600000000`, `1600000000.5` or `2020-09-13T12:26:40Z`.
pub fn parse_time(s: &str) -> anyhow::Result<f64> {
    if let Ok(v) = s.parse::<f64>() {
        if v.is_finite() {
            return Ok(v);
        }
    }
    let t = s.trim_end_matches('Z');
    let (date, time) = t.split_once(['T', ' ']).unwrap_or((t, "00:00:00"));
    let d: Vec<&str> = date.split('-').collect();
    let h: Vec<&str> = time.split(':').collect();
    if d.len() != 3 || h.is_empty() || h.len() > 3 {
        bail!("time {s:?}: expected Unix seconds or YYYY-MM-DDTHH:MM:SSZ");
    }
    let num = |x: &str| x.parse::<u32>().with_context(|| format!("time {s:?}: {x:?} is not a number"));
    let (y, m, day) = (d[0].parse::<i64>().with_context(|| format!("time {s:?}"))?, num(d[1])?, num(d[2])?);
    if !(1..=12).contains(&m) || !(1..=31).contains(&day) {
        bail!("time {s:?}: month or day out of range");
    }
    let hh = num(h[0])?;
    let mm = h.get(1).map(|x| num(x)).transpose()?.unwrap_or(0);
    let ss: f64 = h.get(2).map(|x| x.parse::<f64>()).transpose().with_context(|| format!("time {s:?}"))?.unwrap_or(0.0);
    if hh > 23 || mm > 59 || !(0.0..61.0).contains(&ss) {
        bail!("time {s:?}: clock out of range");
    }
    Ok((days_from_civil(y, m, day) * 86_400) as f64 + f64::from(hh * 3600 + mm * 60) + ss)
}

/// (`MM/DD/YYYY`, `HH:MM:SS.ffffff`) of a Unix time, UTC.
fn date_time_strings(t: f64) -> (String, String) {
    let micros = (t * 1e6).round() as i64;
    let (secs, frac) = (micros.div_euclid(1_000_000), micros.rem_euclid(1_000_000));
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let tod = secs.rem_euclid(86_400);
    (format!("{m:02}/{d:02}/{y:04}"), format!("{:02}:{:02}:{:02}.{frac:06}", tod / 3600, tod / 60 % 60, tod % 60))
}

/// Wind observations from every stored METAR (re-parsed from `raw` with trajair_core).
fn read_winds(reader: &Reader, frame: &RunwayFrame) -> anyhow::Result<Vec<WindObservation>> {
    let mut out = Vec::new();
    for (fetch, obs, raw) in reader.metar_reports()? {
        let report = metar::parse(raw.as_bytes());
        if report.nil {
            continue;
        }
        let time = obs
            .or_else(|| report.time.and_then(|t| t.resolve_unix(fetch as i64)).map(|t| t as f64))
            .unwrap_or(fetch);
        out.push(WindObservation::from_report(time, &report, frame.x_bearing_deg()));
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    Ok(out)
}

/// TrajAir's nearest-METAR wind over all reports, with `get_wind`'s minute flooring and
/// reuse of the previous wind.
struct WindLookup {
    reports: Vec<WindObservation>,
    previous: (f64, f64),
}

impl WindLookup {
    fn at(&mut self, t: f64) -> (f64, f64) {
        let minute = (t / 60.0).floor() * 60.0;
        // First of equally near, like pandas idxmin; a small history handles the lookup.
        let idx = self.reports.partition_point(|r| r.time_s < minute);
        let mut history: WindHistory<2> = WindHistory::new();
        for r in [idx.checked_sub(1).and_then(|i| self.reports.get(i)), self.reports.get(idx)].into_iter().flatten() {
            history.push(*r);
        }
        if let Some(w) = history.nearest(minute).and_then(|r| r.wind) {
            self.previous = w;
        }
        self.previous
    }
}

/// The raw CSVs, written as the rows come: one file open at a time, the day's, since the rows
/// come in time order (a day met again later, which that order rules out, is appended to).
struct RawDays {
    root: PathBuf,
    file_number: u32,
    /// The day being written: its sort key (`YYYYMMDD`), path and file.
    open: Option<(String, PathBuf, std::io::BufWriter<std::fs::File>)>,
    /// Every day's file, by sort key.
    paths: BTreeMap<String, PathBuf>,
}

impl RawDays {
    const HEADER: &'static str = "ID,Time,Date,Altitude,Speed,Heading,Lat,Lon,Age,Range,Bearing,Tail,AltisGNSS\n";

    fn new(root: PathBuf, file_number: u32) -> Self {
        RawDays { root, file_number, open: None, paths: BTreeMap::new() }
    }

    /// Appends `line` to the file of the day `date` (`MM/DD/YYYY`).
    fn write(&mut self, date: &str, line: &str) -> anyhow::Result<()> {
        use std::io::Write;
        // Sorted by (year, month, day) so the folders come out in the data's order.
        let key = format!("{}{}{}", &date[6..10], &date[0..2], &date[3..5]);
        if self.open.as_ref().is_none_or(|(k, _, _)| *k != key) {
            self.close()?;
            let folder = format!("{}-{}-{}_adsb", &key[4..6], &key[6..8], &key[2..4]);
            let dir = self.root.join(folder);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let path = dir.join(format!("{}.csv", self.file_number));
            let again = self.paths.contains_key(&key);
            let file = std::fs::OpenOptions::new().create(true).append(again).write(true).truncate(!again).open(&path).with_context(|| format!("writing {}", path.display()))?;
            let mut out = std::io::BufWriter::new(file);
            if !again {
                out.write_all(Self::HEADER.as_bytes())?;
            }
            self.paths.insert(key.clone(), path.clone());
            self.open = Some((key, path, out));
        }
        let (_, path, out) = self.open.as_mut().expect("opened above");
        out.write_all(line.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }

    fn close(&mut self) -> anyhow::Result<()> {
        use std::io::Write;
        if let Some((_, path, mut out)) = self.open.take() {
            out.flush().with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }

    /// Closes the last file: every day's path, in the data's order.
    fn finish(mut self) -> anyhow::Result<Vec<String>> {
        self.close()?;
        Ok(self.paths.values().map(|p| p.display().to_string()).collect())
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (from, to) = args.range.seconds()?;
    let reader = Reader::open(&args.range.db, 1, "recorded data")?;
    // The site the data was recorded at (the last one the database names; KBTP before sites
    // were stored): its frame and TrajAir's filters relative to it.
    let site = match reader.sites()?.pop() {
        Some((_, d)) => crate::site::Site::build(&d)?,
        None => crate::site::Site::kbtp(),
    };
    let frame = site.frame;
    let identities = reader.callsigns_before(to)?;
    let mut winds = WindLookup { reports: read_winds(&reader, &frame)?, previous: (0.0, 0.0) };
    tracing::info!(metars = winds.reports.len(), "exporting {} .. {}", args.range.from, args.range.to);

    // The fixes are read a UTC day at a time (each day in one read snapshot; a day's
    // fixes are in memory, not the range's: a season of them would not fit a receiver's),
    // over the days the data spans, in time order as one read of the whole range gives them.
    // Raw CSV: one `MM-DD-YY_adsb` folder per day of the data itself (the UTC day of each
    // row's Date column, as TrajAir's recorder started a folder a day), so `--from 0` or a
    // multi-day range lands each row under its own day. Processed scenes: the same fixes
    // through the filters and the resampler, as TrajAir would have read them from that CSV.
    let mut raw = RawDays::new(args.out.join("raw_data"), args.raw_file_number);
    let mut skipped = 0u64;
    let mut resampler: Resampler<256> = Resampler::new(frame, site.filters, GapFill::default());
    let mut points: Vec<TrackPoint> = Vec::new();
    let mut n_fixes = 0u64;
    if let Some((lo, hi)) = reader.fix_time_extent(from, to)? {
        let mut day = (lo / 86_400.0).floor() * 86_400.0;
        while day <= hi {
            let fixes = reader.fixes_between(from.max(day), to.min(day + 86_400.0))?;
            day += 86_400.0;
            n_fixes += fixes.len() as u64;
            for f in &fixes {
                let altitude = f.alt_baro_ft.or(f.alt_geom_ft).map_or(f64::NAN, f64::from);
                let sample = Sample { address: f.address, time_s: f.time, position: LatLon::new(f.lat, f.lon), altitude_ft: altitude, airborne: !f.on_ground };
                let _ = resampler.push(&sample, |p| points.push(p));
                if f.on_ground {
                    continue; // TrajAir's recorder wrote airborne traffic only
                }
                let (altitude, gnss) = match (f.alt_baro_ft, f.alt_geom_ft) {
                    (Some(a), _) => (a, false),
                    (None, Some(g)) => (g, true),
                    (None, None) => {
                        skipped += 1;
                        continue;
                    }
                };
                let Ok((range, bearing)) = frame.range_bearing(LatLon::new(f.lat, f.lon)) else {
                    skipped += 1;
                    continue;
                };
                let tail = identities
                    .get(&f.address)
                    .and_then(|v| v.iter().rev().find(|(t, _)| *t <= f.time))
                    .map_or("", |(_, cs)| cs.as_str());
                let (d, t) = date_time_strings(f.time);
                let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
                let line = format!(
                    "{},{t},{d},{altitude},{},{},{},{},0.0,{range},{bearing},{tail},{}\n",
                    f.address,
                    opt(f.gs_kt),
                    opt(f.track_deg),
                    f.lat,
                    f.lon,
                    if gnss { "True" } else { "False" }
                );
                raw.write(&d, &line)?;
            }
        }
    }
    let raw_paths = raw.finish()?;
    tracing::info!(fixes = n_fixes, "fixes read");
    resampler.flush(|p| points.push(p));
    points.sort_by_key(|p| (p.second, p.address));
    let processed = args.out.join("processed_data");
    std::fs::create_dir_all(&processed)?;
    let clock = FrameClock { first_second: points.first().map_or(0, |p| p.second) };
    let mut segmenter = SceneSegmenter::new(args.first_scene);
    let mut scenes: BTreeMap<u32, String> = BTreeMap::new();
    let mut dropped_at_breaks = 0u64;
    for p in &points {
        let (wind_x, wind_y) = winds.at(p.second as f64);
        let row = SceneRow { frame: clock.frame(p.second), id: p.address, x_km: p.point.x_km, y_km: p.point.y_km, z_km: p.point.z_km, wind_x, wind_y };
        match segmenter.place(row.frame) {
            Placement::Scene(n) => {
                let text = scenes.entry(n).or_default();
                text.push_str(&row.to_string());
                text.push_str("\r\n");
            }
            Placement::DroppedAtBreak => dropped_at_breaks += 1,
        }
    }
    for (n, text) in &scenes {
        std::fs::write(processed.join(format!("{n}.txt")), text)?;
    }
    let s = resampler.stats();
    tracing::info!(
        raw_days = raw_paths.len(),
        scenes = scenes.len(),
        rows = points.len() as u64 - dropped_at_breaks,
        dropped_at_breaks,
        skipped_without_altitude = skipped,
        too_high = s.too_high,
        too_far = s.too_far,
        on_ground = s.on_ground,
        repeated = s.repeated,
        "export done"
    );
    println!(
        "{}",
        serde_json::json!({
            "raw_csvs": raw_paths,
            "scenes": scenes.keys().collect::<Vec<_>>(),
            "rows": points.len() as u64 - dropped_at_breaks,
            "dropped_at_breaks": dropped_at_breaks,
            "discarded": { "too_high": s.too_high, "too_far": s.too_far, "on_ground": s.on_ground, "repeated": s.repeated, "invalid": s.invalid, "out_of_order": s.out_of_order },
        })
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_parse_and_print() {
        assert_eq!(parse_time("1600000000").unwrap(), 1_600_000_000.0);
        assert_eq!(parse_time("2020-09-13T12:26:40Z").unwrap(), 1_600_000_000.0);
        assert_eq!(parse_time("2020-09-13 12:26:40.5").unwrap(), 1_600_000_000.5);
        assert!(parse_time("2020-13-01T00:00:00Z").is_err());
        assert!(parse_time("yesterday").is_err());
        assert_eq!(date_time_strings(1_600_000_000.51), ("09/13/2020".to_string(), "12:26:40.510000".to_string()));
    }

    #[test]
    fn wind_lookup_is_nearest_by_minute_with_reuse() {
        let mk = |t: f64, w: Option<(f64, f64)>| WindObservation { time_s: t, wind: w };
        let mut l = WindLookup { reports: vec![mk(0.0, Some((1.0, 0.0))), mk(3600.0, None), mk(7200.0, Some((2.0, 0.0)))], previous: (0.0, 0.0) };
        assert_eq!(l.at(1799.0), (1.0, 0.0));
        // 1859 s floors to minute 1800: equally near 0 and 3600, the first (0) wins.
        assert_eq!(l.at(1859.0), (1.0, 0.0));
        assert_eq!(l.at(3000.0), (1.0, 0.0), "variable: previous wind reused");
        assert_eq!(l.at(6000.0), (2.0, 0.0));
    }
}
