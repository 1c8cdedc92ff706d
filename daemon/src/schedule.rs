//! The collection window (01:00-23:00 in the site's time zone by default) and the clocks.
//!
//! Follows reference `daemon.md` section 6: the window is a civil-time predicate evaluated
//! on the UTC instant with the IANA zone (jiff reads the system tzdb), never a fixed offset,
//! so it is 21 h long on the spring-forward day and 23 h on the fall-back day, and the
//! repeated 01:xx hour of the fall-back day is inside it. The daemon re-evaluates it at
//! every change point and at least once a minute (a clock step moves it too).
//!
//! Clocks are injectable ([`Clock`]): the tests and `run --debug-clock` use a
//! [`ScaledClock`] that starts at a chosen instant and runs faster than real time.
//! [`clock_synchronised`] asks the kernel (adjtimex, read-only) whether NTP has
//! synchronised the clock, so a Raspberry Pi without RTC does not record on a wrong date.
use std::time::Instant;

use jiff::civil::Time;
use jiff::tz::{Disambiguation, TimeZone};
use jiff::{SignedDuration, Timestamp};

/// Errors in the window configuration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WindowError {
    #[error("unknown time zone {name:?} (is tzdata installed?): {reason}")]
    UnknownTimeZone { name: String, reason: String },
    #[error("window time {value:?} is not HH:MM")]
    BadTime { value: String },
    #[error("window start {start} must be before its end {end} (a window within one local day)")]
    EmptyWindow { start: String, end: String },
}

/// Parses `HH:MM` (00:00-23:59) or `24:00` is refused (use 23:59).
pub fn parse_hh_mm(value: &str) -> Result<Time, WindowError> {
    let bad = || WindowError::BadTime {
        value: value.to_string(),
    };
    let (h, m) = value.split_once(':').ok_or_else(bad)?;
    if h.len() != 2 || m.len() != 2 {
        return Err(bad());
    }
    let h: i8 = h.parse().map_err(|_| bad())?;
    let m: i8 = m.parse().map_err(|_| bad())?;
    Time::new(h, m, 0, 0).map_err(|_| bad())
}

/// A daily window `[start, end)` of local civil time in one time zone.
#[derive(Clone, Debug)]
pub struct Window {
    tz: TimeZone,
    zone_name: String,
    start: Time,
    end: Time,
}

impl Window {
    pub fn new(zone_name: &str, start: &str, end: &str) -> Result<Self, WindowError> {
        let tz = TimeZone::get(zone_name).map_err(|e| WindowError::UnknownTimeZone {
            name: zone_name.to_string(),
            reason: e.to_string(),
        })?;
        let (start_t, end_t) = (parse_hh_mm(start)?, parse_hh_mm(end)?);
        if start_t >= end_t {
            return Err(WindowError::EmptyWindow {
                start: start.to_string(),
                end: end.to_string(),
            });
        }
        Ok(Self {
            tz,
            zone_name: zone_name.to_string(),
            start: start_t,
            end: end_t,
        })
    }

    pub fn zone_name(&self) -> &str {
        &self.zone_name
    }

    /// Whether `instant` is inside the window: its local time is in `[start, end)`.
    pub fn contains(&self, instant: Timestamp) -> bool {
        let local = instant.to_zoned_datetime(self.tz.clone()).time();
        local >= self.start && local < self.end
    }

    /// The next instant after `instant` at which [`Window::contains`] changes value.
    pub fn next_change(&self, instant: Timestamp) -> Timestamp {
        let inside = self.contains(instant);
        let today = instant.to_zoned_datetime(self.tz.clone()).date();
        let mut candidates = Vec::with_capacity(16);
        let mut day = today.yesterday().unwrap_or(today);
        for _ in 0..4 {
            for boundary in [self.start, self.end] {
                let civil = day.to_datetime(boundary);
                // A boundary in a fold happens twice, one in a gap happens at the gap's end:
                // Earlier and Later together cover both.
                for how in [Disambiguation::Earlier, Disambiguation::Later] {
                    if let Ok(z) = self.tz.to_ambiguous_zoned_datetime(civil).disambiguate(how) {
                        candidates.push(z.timestamp());
                    }
                }
            }
            day = match day.tomorrow() {
                Ok(d) => d,
                Err(_) => break,
            };
        }
        candidates.sort();
        candidates
            .into_iter()
            .filter(|c| *c > instant)
            .find(|c| self.contains(*c) != inside)
            // Unreachable for a valid window; fall back to re-checking in a minute.
            .unwrap_or_else(|| instant + SignedDuration::from_secs(60))
    }

    /// The window's start and end instants on a local date.
    #[cfg(test)]
    pub fn bounds_on(&self, date: jiff::civil::Date) -> Option<(Timestamp, Timestamp)> {
        let start = date.to_datetime(self.start).to_zoned_datetime(self.tz.clone()).ok()?;
        let end = date.to_datetime(self.end).to_zoned_datetime(self.tz.clone()).ok()?;
        Some((start.timestamp(), end.timestamp()))
    }
}

/// Where the daemon gets "now" (UTC) from.
pub trait Clock: Send + Sync {
    fn now(&self) -> Timestamp;

    /// UTC Unix seconds, as stored in the database.
    fn now_unix(&self) -> f64 {
        self.now().as_microsecond() as f64 / 1e6
    }

    /// Converts a span of this clock's time to real time (to sleep until a change point).
    fn real_duration(&self, span: SignedDuration) -> std::time::Duration {
        span.unsigned_abs()
    }
}

/// The system's wall clock.
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Timestamp {
        Timestamp::now()
    }
}

/// A clock that starts at `origin` and runs `rate` times faster than real time.
pub struct ScaledClock {
    started: Instant,
    origin: Timestamp,
    rate: f64,
}

impl ScaledClock {
    pub fn new(origin: Timestamp, rate: f64) -> Self {
        Self {
            started: Instant::now(),
            origin,
            rate: if rate.is_finite() && rate > 0.0 { rate } else { 1.0 },
        }
    }
}

impl Clock for ScaledClock {
    fn now(&self) -> Timestamp {
        let elapsed = self.started.elapsed().as_secs_f64() * self.rate;
        let span = SignedDuration::try_from_secs_f64(elapsed).unwrap_or(SignedDuration::ZERO);
        self.origin.checked_add(span).unwrap_or(self.origin)
    }

    fn real_duration(&self, span: SignedDuration) -> std::time::Duration {
        span.unsigned_abs().div_f64(self.rate)
    }
}

/// Whether the kernel reports the wall clock as synchronised (NTP / systemd-timesyncd).
/// `adjtimex` with `modes = 0` only reads, so it needs no privilege.
pub fn clock_synchronised() -> std::io::Result<bool> {
    // SAFETY: timex is plain data; adjtimex with modes 0 only fills it in.
    let mut tx: libc::timex = unsafe { std::mem::zeroed() };
    let state = unsafe { libc::adjtimex(&mut tx) };
    if state < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(state != libc::TIME_ERROR && tx.status & libc::STA_UNSYNC == 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ts(s: &str) -> Timestamp {
        s.parse().unwrap()
    }

    fn kbtp() -> Window {
        Window::new("America/New_York", "01:00", "23:00").unwrap()
    }

    #[test]
    fn window_lengths_across_both_dst_changes() {
        let w = kbtp();
        let hours = |d: &str| {
            let (a, b) = w.bounds_on(d.parse().unwrap()).unwrap();
            b.duration_since(a).as_secs_f64() / 3600.0
        };
        assert_eq!(hours("2026-03-07"), 22.0);
        assert_eq!(hours("2026-03-08"), 21.0, "spring forward");
        assert_eq!(hours("2026-11-01"), 23.0, "fall back");
        assert_eq!(hours("2026-11-02"), 22.0);
    }

    #[test]
    fn contains_at_the_edges_and_in_the_repeated_hour() {
        let w = kbtp();
        // Winter (EST, UTC-5): 23:00 local = 04:00Z, 01:00 local = 06:00Z.
        assert!(w.contains(ts("2026-01-15T03:59:59Z")));
        assert!(!w.contains(ts("2026-01-15T04:00:00Z")));
        assert!(!w.contains(ts("2026-01-15T05:59:59Z")));
        assert!(w.contains(ts("2026-01-15T06:00:00Z")));
        // Summer (EDT, UTC-4).
        assert!(!w.contains(ts("2026-06-01T03:00:00Z")));
        assert!(w.contains(ts("2026-06-01T05:00:00Z")));
        // Fall back 2026-11-01: 01:30 EDT and 01:30 EST are both inside.
        assert!(!w.contains(ts("2026-11-01T04:59:00Z")));
        assert!(w.contains(ts("2026-11-01T05:30:00Z")));
        assert!(w.contains(ts("2026-11-01T06:30:00Z")));
        // Spring forward 2026-03-08: 01:59 EST then 03:00 EDT, both inside.
        assert!(w.contains(ts("2026-03-08T06:59:00Z")));
        assert!(w.contains(ts("2026-03-08T07:00:00Z")));
    }

    /// Walks an injected clock minute by minute across a whole DST-change day and checks
    /// that every open/close instant the daemon would sleep until is a real change, and
    /// that it crosses 01:00 and 23:00 exactly once each.
    #[test]
    fn injected_clock_crosses_23_00_and_01_00_on_both_dst_days() {
        let w = kbtp();
        for (from, open_at, close_at) in [
            // spring forward: opens 01:00 EST (06:00Z), closes 23:00 EDT (03:00Z next day)
            ("2026-03-07T22:00:00Z", "2026-03-08T06:00:00Z", "2026-03-09T03:00:00Z"),
            // fall back: opens 01:00 EDT (05:00Z), closes 23:00 EST (04:00Z next day)
            ("2026-10-31T22:00:00Z", "2026-11-01T05:00:00Z", "2026-11-02T04:00:00Z"),
        ] {
            let start = ts(from);
            // 22:00Z is evening local, inside the window of the previous day.
            assert!(w.contains(start));
            let first_close = w.next_change(start);
            assert!(!w.contains(first_close));
            let open = w.next_change(first_close);
            assert_eq!(open, ts(open_at));
            assert!(w.contains(open));
            let close = w.next_change(open);
            assert_eq!(close, ts(close_at));
            // Minute scan agrees: exactly these changes in between.
            let mut t = first_close;
            let mut changes = vec![];
            let mut state = w.contains(t);
            while t <= close {
                t += SignedDuration::from_secs(60);
                if w.contains(t) != state {
                    state = !state;
                    changes.push(t);
                }
            }
            assert_eq!(changes, vec![open, close]);
        }
    }

    #[test]
    fn scaled_clock_runs_fast() {
        let c = ScaledClock::new(ts("2026-11-01T04:59:00Z"), 3600.0);
        std::thread::sleep(std::time::Duration::from_millis(50));
        // 50 ms at 3600x is 3 minutes.
        assert!(c.now() >= ts("2026-11-01T05:02:00Z"));
        assert_eq!(
            c.real_duration(SignedDuration::from_secs(3600)),
            std::time::Duration::from_secs(1)
        );
    }

    #[test]
    fn bad_windows_are_refused_with_clear_errors() {
        assert!(matches!(
            Window::new("America/Nowhere", "01:00", "23:00"),
            Err(WindowError::UnknownTimeZone { .. })
        ));
        assert!(matches!(
            Window::new("UTC", "1:00", "23:00"),
            Err(WindowError::BadTime { .. })
        ));
        assert!(matches!(
            Window::new("UTC", "01:00", "24:00"),
            Err(WindowError::BadTime { .. })
        ));
        assert!(matches!(
            Window::new("UTC", "23:00", "01:00"),
            Err(WindowError::EmptyWindow { .. })
        ));
    }

    #[test]
    fn clock_sync_status_is_readable() {
        // Either answer is fine on a dev box; what matters is that the call works.
        assert!(clock_synchronised().is_ok());
    }
}
