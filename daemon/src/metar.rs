//! METAR polling over HTTP(S) and the recorder's tolerant METAR reading.
//!
//! Source: the aviationweather.gov data API (`/api/data/metar?ids=KBTP&format=raw`,
//! reference `daemon.md` 3.1), at most once a minute, with a custom User-Agent, a global
//! timeout per request, exponential backoff after a failure (10 s doubling up to the poll
//! interval) and a staleness limit reported in the status.
//!
//! Every distinct report that comes back is stored raw; its parse result sits beside it.
//! A report that does not parse is stored with `parse_ok = 0` and counted, never fatal.
//! The reading here is deliberately small and tolerant (station, DDHHMMZ time, wind group;
//! FMH-1 / WMO No. 306 FM 15 group shapes): it accepts `METAR`/`SPECI` prefixes, `COR`,
//! `AUTO`, three-digit speeds and MPS/KMH units, which the `metar` crate 0.9.3 refuses
//! (`daemon.md` 3.3). Everything else of the report stays in the raw text.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};

use crate::config::MetarConfig;
use crate::schedule::Clock;
use crate::store::{MetarRow, StoreCommand};

/// Why a report did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetarParseError {
    #[error("empty report")]
    Empty,
    #[error("no station identifier (4 letters/digits) at the start")]
    NoStation,
    #[error("no DDHHMMZ observation time after the station")]
    NoTime,
    #[error("observation time {0:?} is out of range")]
    BadTime(String),
    #[error("no wind group (dddffKT / VRBffKT)")]
    NoWind,
    #[error("wind group {0:?} is malformed")]
    BadWind(String),
}

/// The parts of a report the recorder keeps in columns.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedMetar {
    pub station: String,
    pub day: u8,
    pub hour: u8,
    pub minute: u8,
    /// True degrees; None when variable (VRB) or calm.
    pub wind_dir_deg: Option<i32>,
    /// None when the speed is missing (`/////KT`).
    pub wind_speed_kt: Option<i32>,
    pub wind_gust_kt: Option<i32>,
    pub wind_variable: bool,
}

fn all_digits(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
}

/// Reads station, time and wind from one report.
pub fn parse(report: &str) -> Result<ParsedMetar, MetarParseError> {
    let report = report.trim().trim_end_matches('=').trim_end();
    let mut tokens = report.split_ascii_whitespace().peekable();
    if tokens.peek().is_none() {
        return Err(MetarParseError::Empty);
    }
    while matches!(tokens.peek(), Some(&("METAR" | "SPECI"))) {
        tokens.next();
    }
    let station = tokens.next().ok_or(MetarParseError::NoStation)?;
    if station.len() != 4 || !station.bytes().all(|b| b.is_ascii_uppercase() || b.is_ascii_digit()) {
        return Err(MetarParseError::NoStation);
    }
    let time = tokens.next().ok_or(MetarParseError::NoTime)?;
    let digits = time.strip_suffix('Z').filter(|d| d.len() == 6 && all_digits(d));
    let digits = digits.ok_or(MetarParseError::NoTime)?;
    let field = |i: usize| digits[i..i + 2].parse::<u8>().unwrap_or(u8::MAX);
    let (day, hour, minute) = (field(0), field(2), field(4));
    if !(1..=31).contains(&day) || hour > 23 || minute > 59 {
        return Err(MetarParseError::BadTime(time.to_string()));
    }
    // Modifiers may sit between the time and the wind group.
    let mut wind = None;
    for token in tokens.by_ref() {
        if matches!(token, "AUTO" | "COR" | "RTD" | "CCA" | "CCB") {
            continue;
        }
        wind = Some(token);
        break;
    }
    let wind = wind.ok_or(MetarParseError::NoWind)?;
    let (body, to_kt): (&str, fn(i32) -> i32) = if let Some(b) = wind.strip_suffix("KT") {
        (b, |v| v)
    } else if let Some(b) = wind.strip_suffix("MPS") {
        // 1 m/s = 1.943844 kt (exact from 1 kt = 1852 m/h).
        (b, |v| ((f64::from(v) * 3600.0 / 1852.0).round()) as i32)
    } else if let Some(b) = wind.strip_suffix("KMH") {
        (b, |v| ((f64::from(v) * 1000.0 / 1852.0).round()) as i32)
    } else {
        return Err(MetarParseError::NoWind);
    };
    let bad = || MetarParseError::BadWind(wind.to_string());
    if !body.is_ascii() || body.len() < 5 {
        return Err(bad());
    }
    let (dir, rest) = body.split_at(3);
    let (speed, gust) = match rest.split_once('G') {
        Some((s, g)) => (s, Some(g)),
        None => (rest, None),
    };
    let (wind_dir_deg, wind_variable) = match dir {
        "VRB" => (None, true),
        "///" => (None, false),
        d if all_digits(d) => {
            let v: i32 = d.parse().map_err(|_| bad())?;
            if v > 360 || v % 10 != 0 {
                return Err(bad());
            }
            (Some(v), false)
        }
        _ => return Err(bad()),
    };
    let wind_speed_kt = match speed {
        s if s.bytes().all(|b| b == b'/') && (2..=3).contains(&s.len()) => None,
        s if all_digits(s) && (2..=3).contains(&s.len()) => {
            Some(to_kt(s.parse().map_err(|_| bad())?))
        }
        _ => return Err(bad()),
    };
    let wind_gust_kt = match gust {
        None => None,
        Some(g) if all_digits(g) && (2..=3).contains(&g.len()) => {
            Some(to_kt(g.parse().map_err(|_| bad())?))
        }
        Some(g) if g.bytes().all(|b| b == b'/') => None,
        Some(_) => return Err(bad()),
    };
    let calm = wind_speed_kt == Some(0);
    Ok(ParsedMetar {
        station: station.to_string(),
        day,
        hour,
        minute,
        wind_dir_deg: if calm { None } else { wind_dir_deg },
        wind_speed_kt,
        wind_gust_kt,
        wind_variable,
    })
}

/// The observation instant of a DDHHMMZ group: the latest such instant not after
/// `fetch_unix` + 1 h (reports carry no month; a report is never from the future).
pub fn observation_unix(parsed: &ParsedMetar, fetch_unix: f64) -> Option<f64> {
    let fetch = jiff::Timestamp::from_second(fetch_unix as i64).ok()?;
    let utc = fetch.to_zoned_datetime(jiff::tz::TimeZone::UTC);
    let mut month_start = utc.date().first_of_month();
    for _ in 0..3 {
        if let Ok(date) = jiff::civil::Date::new(
            month_start.year(),
            month_start.month(),
            parsed.day as i8,
        ) {
            let dt = date.at(parsed.hour as i8, parsed.minute as i8, 0, 0);
            if let Ok(z) = dt.to_zoned_datetime(jiff::tz::TimeZone::UTC) {
                let t = z.timestamp().as_second() as f64;
                if t <= fetch_unix + 3600.0 {
                    return Some(t);
                }
            }
        }
        month_start = month_start.checked_sub(jiff::Span::new().months(1)).ok()?;
    }
    None
}

/// Builds the stored row for one report.
pub fn to_row(raw: &str, station: &str, fetch_unix: f64) -> MetarRow {
    match parse(raw) {
        Ok(p) => MetarRow {
            fetch_time: fetch_unix,
            station: p.station.clone(),
            raw: raw.to_string(),
            parse_error: None,
            obs_time: observation_unix(&p, fetch_unix),
            wind_dir_deg: p.wind_dir_deg,
            wind_speed_kt: p.wind_speed_kt,
            wind_gust_kt: p.wind_gust_kt,
            wind_variable: p.wind_variable,
        },
        Err(e) => MetarRow {
            fetch_time: fetch_unix,
            station: station.to_string(),
            raw: raw.to_string(),
            parse_error: Some(e.to_string()),
            obs_time: None,
            wind_dir_deg: None,
            wind_speed_kt: None,
            wind_gust_kt: None,
            wind_variable: false,
        },
    }
}

/// Poller counters.
#[derive(Debug, Default)]
pub struct MetarStats {
    pub fetches: AtomicU64,
    pub reports_stored: AtomicU64,
    pub unchanged: AtomicU64,
    pub http_errors: AtomicU64,
    pub timeouts: AtomicU64,
    pub transport_errors: AtomicU64,
    pub parse_errors: AtomicU64,
    pub empty_bodies: AtomicU64,
    /// f64 bits of the newest observation (or fetch, if unparsed) time; 0 = none yet.
    pub latest_unix_bits: AtomicU64,
}

impl MetarStats {
    /// Age of the newest report, seconds; None before the first.
    pub fn age_s(&self, now_unix: f64) -> Option<f64> {
        let t = f64::from_bits(self.latest_unix_bits.load(Ordering::Relaxed));
        (t > 0.0).then(|| (now_unix - t).max(0.0))
    }
}

enum FetchOutcome {
    Body(String),
    Status(u16),
    Timeout,
    Transport(String),
}

fn fetch(agent: &ureq::Agent, url: &str) -> FetchOutcome {
    match agent.get(url).call() {
        Ok(mut response) => {
            let status = response.status().as_u16();
            if status != 200 {
                return FetchOutcome::Status(status);
            }
            match response.body_mut().with_config().limit(256 * 1024).read_to_string() {
                Ok(body) => FetchOutcome::Body(body),
                Err(ureq::Error::Timeout(_)) => FetchOutcome::Timeout,
                Err(e) => FetchOutcome::Transport(e.to_string()),
            }
        }
        Err(ureq::Error::Timeout(_)) => FetchOutcome::Timeout,
        Err(ureq::Error::Io(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
            FetchOutcome::Timeout
        }
        Err(e) => FetchOutcome::Transport(e.to_string()),
    }
}

/// The newest report of a `format=raw` body: its first non-empty line.
fn newest_report(body: &str) -> Option<&str> {
    body.lines().map(str::trim).find(|l| !l.is_empty())
}

/// Polls forever; stores each new report while `recording` is true; publishes the newest
/// parsed report on `latest` (the wind for issue 7's predictor).
pub async fn poll(
    config: MetarConfig,
    station: String,
    clock: Arc<dyn Clock>,
    recording: Arc<AtomicBool>,
    store: mpsc::Sender<StoreCommand>,
    stats: Arc<MetarStats>,
    latest: watch::Sender<Option<MetarRow>>,
) {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(config.timeout_s)))
        .user_agent(config.user_agent.as_str())
        .http_status_as_error(false)
        .build()
        .into();
    let interval = Duration::from_secs(config.interval_s);
    let mut failures = 0u32;
    let mut last_raw: Option<String> = None;
    loop {
        stats.fetches.fetch_add(1, Ordering::Relaxed);
        let (a, url) = (agent.clone(), config.url.clone());
        let outcome = tokio::task::spawn_blocking(move || fetch(&a, &url))
            .await
            .unwrap_or_else(|e| FetchOutcome::Transport(e.to_string()));
        let ok = match outcome {
            FetchOutcome::Body(body) => match newest_report(&body) {
                None => {
                    stats.empty_bodies.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(url = %config.url, "METAR server returned an empty body");
                    false
                }
                Some(raw) if last_raw.as_deref() == Some(raw) => {
                    stats.unchanged.fetch_add(1, Ordering::Relaxed);
                    true
                }
                Some(raw) => {
                    let fetched = clock.now_unix();
                    let row = to_row(raw, &station, fetched);
                    if let Some(e) = &row.parse_error {
                        stats.parse_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(raw, error = %e, "METAR did not parse; stored raw");
                    } else {
                        tracing::info!(raw, "new METAR");
                    }
                    let t = row.obs_time.unwrap_or(fetched);
                    stats.latest_unix_bits.store(t.to_bits(), Ordering::Relaxed);
                    last_raw = Some(raw.to_string());
                    if recording.load(Ordering::Relaxed) {
                        if store.send(StoreCommand::Metar(row.clone())).await.is_err() {
                            return; // the writer is gone: shutting down
                        }
                        stats.reports_stored.fetch_add(1, Ordering::Relaxed);
                    }
                    latest.send_replace(Some(row));
                    true
                }
            },
            FetchOutcome::Status(status) => {
                stats.http_errors.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(status, url = %config.url, "METAR server answered with an error");
                false
            }
            FetchOutcome::Timeout => {
                stats.timeouts.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(timeout_s = config.timeout_s, url = %config.url, "METAR fetch timed out");
                false
            }
            FetchOutcome::Transport(error) => {
                stats.transport_errors.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(%error, url = %config.url, "METAR fetch failed");
                false
            }
        };
        let delay = if ok {
            failures = 0;
            interval
        } else {
            failures = failures.saturating_add(1);
            // 10 s doubling, never longer than the interval (or shorter, in tests).
            let base = Duration::from_secs(10).min(interval);
            (base * 2u32.saturating_pow(failures.min(16) - 1)).min(interval)
        };
        tokio::time::sleep(delay).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_common_us_reports() {
        let p = parse("KBTP 151953Z AUTO 27012G20KT 10SM CLR 05/M03 A3002 RMK AO2").unwrap();
        assert_eq!(p.station, "KBTP");
        assert_eq!((p.day, p.hour, p.minute), (15, 19, 53));
        assert_eq!(p.wind_dir_deg, Some(270));
        assert_eq!(p.wind_speed_kt, Some(12));
        assert_eq!(p.wind_gust_kt, Some(20));
        let p = parse("SPECI KBTP 151953Z COR VRB03KT 10SM CLR 05/M03 A3002=").unwrap();
        assert!(p.wind_variable);
        assert_eq!(p.wind_dir_deg, None);
        assert_eq!(p.wind_speed_kt, Some(3));
        let p = parse("METAR KBTP 010000Z 00000KT 10SM CLR").unwrap();
        assert_eq!((p.wind_dir_deg, p.wind_speed_kt), (None, Some(0)));
        let p = parse("KXYZ 010000Z 270105G120KT 1/4SM").unwrap();
        assert_eq!((p.wind_speed_kt, p.wind_gust_kt), (Some(105), Some(120)));
        let p = parse("UUEE 010000Z 09005MPS 9999").unwrap();
        assert_eq!(p.wind_speed_kt, Some(10));
        let p = parse("KBTP 010000Z /////KT 10SM").unwrap();
        assert_eq!((p.wind_dir_deg, p.wind_speed_kt), (None, None));
    }

    #[test]
    fn malformed_reports_give_typed_errors() {
        assert_eq!(parse("   "), Err(MetarParseError::Empty));
        assert_eq!(parse("<html>oops</html>"), Err(MetarParseError::NoStation));
        assert_eq!(parse("KBTP nonsense"), Err(MetarParseError::NoTime));
        assert!(matches!(parse("KBTP 329999Z 27010KT"), Err(MetarParseError::BadTime(_))));
        assert_eq!(parse("KBTP 151953Z 10SM CLR"), Err(MetarParseError::NoWind));
        assert!(matches!(parse("KBTP 151953Z 27X10KT"), Err(MetarParseError::BadWind(_))));
        assert!(matches!(parse("KBTP 151953Z 90010KT"), Err(MetarParseError::BadWind(_))));
    }

    #[test]
    fn observation_time_takes_month_from_the_fetch() {
        let p = parse("KBTP 151953Z 27012KT").unwrap();
        // Fetched 2026-12-15T20:00Z -> 2026-12-15T19:53Z.
        let fetch = 1_797_364_800.0;
        assert_eq!(observation_unix(&p, fetch), Some(fetch - 7.0 * 60.0));
        // Day 31 fetched on Dec 1 -> Nov has no 31st -> Oct 31.
        let p = parse("KBTP 312355Z 27012KT").unwrap();
        let dec1: f64 = "2026-12-01T00:10:00Z".parse::<jiff::Timestamp>().unwrap().as_second() as f64;
        let oct31: f64 = "2026-10-31T23:55:00Z".parse::<jiff::Timestamp>().unwrap().as_second() as f64;
        assert_eq!(observation_unix(&p, dec1), Some(oct31));
    }

    /// Bounded mutation fuzz (seeded xorshift): no input makes the parser panic.
    #[test]
    fn fuzz_parser_never_panics() {
        let seeds = [
            "METAR KBTP 151953Z AUTO 27012G20KT 10SM CLR 05/M03 A3002 RMK AO2",
            "SPECI KBTP 010000Z VRB03KT 1/4SM FG",
            "KBTP 010000Z /////KT",
        ];
        let alphabet = b" 0123456789GKTMPSVRBZ/=\xc3\xa9";
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut parsed = 0u32;
        for i in 0..100_000u32 {
            let mut bytes = seeds[i as usize % seeds.len()].as_bytes().to_vec();
            for _ in 0..(next() % 6) {
                let pos = (next() as usize) % (bytes.len() + 1);
                let c = alphabet[(next() as usize) % alphabet.len()];
                match next() % 3 {
                    0 if pos < bytes.len() => bytes[pos] = c,
                    1 if pos < bytes.len() => {
                        bytes.remove(pos);
                    }
                    _ => bytes.insert(pos, c),
                }
            }
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(p) = parse(&text) {
                parsed += 1;
                let _ = observation_unix(&p, 1_797_364_800.0);
            }
        }
        assert!(parsed > 1000, "mutations near the seeds still parse ({parsed})");
    }
}
