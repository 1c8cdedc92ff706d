//! `/metrics`: Prometheus text exposition format, version 0.0.4, written by hand.
//!
//! Why by hand: the values already live in the daemon's one registry of lock-free atomics
//! (`crate::telemetry`), and the format is a few lines of `# HELP`/`# TYPE` plus samples;
//! the `prometheus` crate would add a second registry (and protobuf) for nothing. Names use the `trajaird_` prefix and readsb's suffixes where the meaning matches
//! (daemon.md section 1.6); counters end in `_total`, latencies are histograms in seconds.
use crate::live::{AccuracyBucket, Health, Snapshot, WindStatus};
use crate::telemetry::{sample, Registry};
use std::fmt::Write;

pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

fn head(o: &mut String, name: &str, kind: &str, help: &str) {
    let _ = writeln!(o, "# HELP {name} {help}");
    let _ = writeln!(o, "# TYPE {name} {kind}");
}

fn gauge(o: &mut String, name: &str, help: &str, v: f64) {
    head(o, name, "gauge", help);
    sample(o, name, "", v);
}

/// The registry's metrics, then the gauges derived from the live picture (aircraft,
/// wind, accuracy) and from the box's health at this scrape.
pub fn render(registry: &Registry, snap: &Snapshot, health: &Health, now: f64) -> String {
    let mut o = String::with_capacity(16 * 1024);
    registry.write_prometheus(&mut o);
    gauge(&mut o, "trajaird_degraded", "1 while /healthz reports degraded (store full or input lost).", health.degraded as u8 as f64);
    gauge(&mut o, "trajaird_input_lost", "1 while the input has sent nothing for longer than input.lost_after_s.", health.input_lost as u8 as f64);
    gauge(&mut o, "trajaird_input_silent_seconds", "Seconds since the input last delivered a byte (NaN before the first).", health.input_silent_s.unwrap_or(f64::NAN));

    // METAR age: NaN when no report was ever used, so an alert on "absent or old" is easy.
    let metar_age = snap.wind.observed_unix.map(|t| (now - t).max(0.0)).unwrap_or(f64::NAN);
    gauge(&mut o, "trajaird_metar_age_seconds", "Age of the METAR whose wind the model uses.", metar_age);
    head(&mut o, "trajaird_wind_status", "gauge", "1 for the current wind status (fresh, stale, missing).");
    for (label, status) in [("fresh", WindStatus::Fresh), ("stale", WindStatus::Stale), ("missing", WindStatus::Missing)] {
        sample(&mut o, "trajaird_wind_status", &format!("status=\"{label}\""), (snap.wind.status == status) as u8 as f64);
    }
    let with_pos = snap.aircraft.iter().filter(|a| a.lat.is_some()).count();
    gauge(&mut o, "trajaird_aircraft_with_position", "Aircraft in the live table with a position.", with_pos as f64);
    gauge(&mut o, "trajaird_aircraft_predicted", "Aircraft with a current prediction.", snap.predictions.len() as f64);
    gauge(&mut o, "trajaird_snapshot_age_seconds", "Age of the live snapshot being served.", (now - snap.now).max(0.0));

    let current = |b: &[AccuracyBucket]| b.last().cloned();
    let periods = [("hour", current(&snap.accuracy.hourly)), ("day", current(&snap.accuracy.daily))];
    for (name, help, value) in [
        ("trajaird_accuracy_ade_km", "Live best-of-N ADE (km, 3-D) of the current period.", (|b: &AccuracyBucket| b.ade_km) as fn(&AccuracyBucket) -> f64),
        ("trajaird_accuracy_fde_km", "Live best-of-N FDE (km, 3-D) of the current period.", |b| b.fde_km),
        ("trajaird_accuracy_windows", "Windows scored in the current period.", |b| b.windows as f64),
    ] {
        head(&mut o, name, "gauge", help);
        for (window, bucket) in &periods {
            if let Some(b) = bucket {
                sample(&mut o, name, &format!("window=\"{window}\""), value(b));
            }
        }
    }
    gauge(&mut o, "trajaird_accuracy_pending", "Predictions waiting for their 120 s to pass.", snap.accuracy.pending as f64);
    o
}
