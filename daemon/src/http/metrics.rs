//! `/metrics`: Prometheus text exposition format, version 0.0.4, written by hand.
//!
//! Why by hand: the metric set is small and fixed, the values already live in lock-free
//! atomics ([`crate::live::Telemetry`]), and the format is a few lines of `# HELP`/`# TYPE`
//! plus samples; the `prometheus` crate would add a second registry (and protobuf) for
//! nothing. Names use the `trajaird_` prefix and readsb's suffixes where the meaning matches
//! (daemon.md section 1.6); counters end in `_total`, latencies are histograms in seconds.
use crate::live::{FrameType, Health, HistogramReading, Snapshot, Telemetry, WindStatus};
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};

pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

struct Out(String);

impl Out {
    fn head(&mut self, name: &str, kind: &str, help: &str) {
        let _ = writeln!(self.0, "# HELP {name} {help}");
        let _ = writeln!(self.0, "# TYPE {name} {kind}");
    }
    fn sample(&mut self, name: &str, labels: &str, value: f64) {
        if labels.is_empty() {
            let _ = writeln!(self.0, "{name} {}", fmt_value(value));
        } else {
            let _ = writeln!(self.0, "{name}{{{labels}}} {}", fmt_value(value));
        }
    }
    fn counter(&mut self, name: &str, help: &str, a: &AtomicU64) {
        self.head(name, "counter", help);
        self.sample(name, "", a.load(Ordering::Relaxed) as f64);
    }
    fn gauge(&mut self, name: &str, help: &str, v: f64) {
        self.head(name, "gauge", help);
        self.sample(name, "", v);
    }
    fn histogram(&mut self, name: &str, help: &str, r: &HistogramReading) {
        self.head(name, "histogram", help);
        for (le, n) in &r.cumulative {
            self.sample(&format!("{name}_bucket"), &format!("le=\"{le}\""), *n as f64);
        }
        self.sample(&format!("{name}_bucket"), "le=\"+Inf\"", r.count as f64);
        self.sample(&format!("{name}_sum"), "", r.sum_s);
        self.sample(&format!("{name}_count"), "", r.count as f64);
    }
}

fn fmt_value(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "+Inf".into() } else { "-Inf".into() }
    } else if v == v.trunc() && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

/// Label values are escaped as the format requires (backslash, quote, newline).
fn escape_label(v: &str) -> String {
    v.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

pub fn render(t: &Telemetry, snap: &Snapshot, health: &Health, now: f64) -> String {
    let mut o = Out(String::with_capacity(8192));
    o.gauge("trajaird_degraded", "1 while /healthz reports degraded (store full or input lost).", health.degraded as u8 as f64);
    o.gauge("trajaird_store_disk_full", "1 while the store refuses rows because the disk or store.max_bytes is full.", health.disk_full as u8 as f64);
    o.gauge("trajaird_input_lost", "1 while the input has sent nothing for longer than input.lost_after_s.", health.input_lost as u8 as f64);
    o.gauge("trajaird_input_silent_seconds", "Seconds since the input last delivered a byte (NaN before the first).", health.input_silent_s.unwrap_or(f64::NAN));
    o.head("trajaird_frames_total", "counter", "Frames received from the input, by type.");
    for kind in FrameType::ALL {
        o.sample("trajaird_frames_total", &format!("type=\"{}\"", kind.label()), t.frames_of(kind) as f64);
    }
    o.counter("trajaird_messages_valid_total", "Mode S messages accepted (CRC good or repaired).", &t.messages_accepted);
    o.counter("trajaird_crc_repaired_total", "Mode S messages accepted after CRC error correction.", &t.crc_repaired);
    o.counter("trajaird_crc_rejected_total", "Mode S frames rejected (CRC failed and not repairable, unknown DF, bad length).", &t.crc_rejected);
    o.counter("trajaird_resyncs_total", "Framer resynchronisations on the input stream.", &t.resyncs);
    o.counter("trajaird_garbage_bytes_total", "Input bytes discarded outside any frame.", &t.garbage_bytes);
    o.counter("trajaird_cpr_global_ok_total", "Global CPR position decodes accepted.", &t.cpr_global_ok);
    o.counter("trajaird_cpr_local_ok_total", "Local CPR position decodes accepted.", &t.cpr_local_ok);
    o.counter("trajaird_fixes_late_total", "Fixes that reached the predict loop after their second closed (not in live windows).", &t.fixes_late);
    o.counter("trajaird_predictions_total", "Per-aircraft predictions made.", &t.predictions);
    o.counter("trajaird_prediction_failures_total", "Scenes the model failed on.", &t.prediction_failures);
    o.counter("trajaird_predictions_scored_total", "Predictions scored against the track that followed.", &t.predictions_scored);
    o.counter("trajaird_beast_frames_sent_total", "Frames written to Beast output clients.", &t.beast_frames_sent);
    o.counter("trajaird_beast_clients_dropped_total", "Beast output clients dropped for being too slow.", &t.beast_clients_dropped);
    o.gauge("trajaird_beast_clients", "Beast output clients connected.", t.beast_clients.load(Ordering::Relaxed) as f64);
    o.counter("trajaird_live_batches_skipped_total", "Frame batches the predict loop missed (still recorded).", &t.live_batches_skipped);
    o.counter("trajaird_http_requests_total", "HTTP requests served.", &t.http_requests);
    o.gauge("trajaird_http_connections", "HTTP connections open.", t.http_connections.load(Ordering::Relaxed) as f64);
    o.head("trajaird_accept_resource_errors_total", "counter", "Accepts that failed for want of file descriptors or memory (the loop backs off).");
    for (server, a) in [("http", &t.http_accept), ("beast", &t.beast_accept)] {
        o.sample("trajaird_accept_resource_errors_total", &format!("server=\"{server}\""), a.resource_errors.load(Ordering::Relaxed) as f64);
    }
    o.head("trajaird_connections_refused_total", "counter", "Connections closed at accept because the server was at its cap.");
    for (server, a) in [("http", &t.http_accept), ("beast", &t.beast_accept)] {
        o.sample("trajaird_connections_refused_total", &format!("server=\"{server}\""), a.refused_at_cap.load(Ordering::Relaxed) as f64);
    }
    o.counter("trajaird_http_connections_evicted_total", "Idle HTTP connections (no request yet) closed to make room at the cap.", &t.http_accept.evicted);

    o.head("trajaird_queue_depth", "gauge", "Items waiting in each internal queue.");
    for (name, depth) in t.queue_depths() {
        o.sample("trajaird_queue_depth", &format!("queue=\"{}\"", escape_label(&name)), depth as f64);
    }

    o.histogram("trajaird_inference_seconds", "Model inference time per scene (all samples).", &t.inference_latency.read());
    o.histogram("trajaird_db_commit_seconds", "Store transaction commit time.", &t.db_commit_latency.read());
    o.histogram(
        "trajaird_frame_to_prediction_seconds",
        "From a frame's arrival to the prediction including it being served.",
        &t.frame_to_prediction_latency.read(),
    );

    // METAR age: NaN when no report was ever used, so an alert on "absent or old" is easy.
    let metar_age = snap.wind.observed_unix.map(|t| (now - t).max(0.0)).unwrap_or(f64::NAN);
    o.gauge("trajaird_metar_age_seconds", "Age of the METAR whose wind the model uses.", metar_age);
    o.head("trajaird_wind_status", "gauge", "1 for the current wind status (fresh, stale, missing).");
    for (label, status) in [("fresh", WindStatus::Fresh), ("stale", WindStatus::Stale), ("missing", WindStatus::Missing)] {
        o.sample("trajaird_wind_status", &format!("status=\"{label}\""), (snap.wind.status == status) as u8 as f64);
    }

    let with_pos = snap.aircraft.iter().filter(|a| a.lat.is_some()).count();
    o.gauge("trajaird_aircraft_total", "Aircraft in the live table.", snap.aircraft.len() as f64);
    o.gauge("trajaird_aircraft_with_position", "Aircraft in the live table with a position.", with_pos as f64);
    o.gauge("trajaird_aircraft_predicted", "Aircraft with a current prediction.", snap.predictions.len() as f64);
    o.gauge("trajaird_snapshot_age_seconds", "Age of the live snapshot being served.", (now - snap.now).max(0.0));

    o.head("trajaird_accuracy_ade_km", "gauge", "Live best-of-N ADE (km, 3-D) of the current period.");
    let current = |b: &[crate::live::AccuracyBucket]| b.last().cloned();
    for (window, bucket) in [("hour", current(&snap.accuracy.hourly)), ("day", current(&snap.accuracy.daily))] {
        if let Some(b) = &bucket {
            o.sample("trajaird_accuracy_ade_km", &format!("window=\"{window}\""), b.ade_km);
        }
    }
    o.head("trajaird_accuracy_fde_km", "gauge", "Live best-of-N FDE (km, 3-D) of the current period.");
    for (window, bucket) in [("hour", current(&snap.accuracy.hourly)), ("day", current(&snap.accuracy.daily))] {
        if let Some(b) = &bucket {
            o.sample("trajaird_accuracy_fde_km", &format!("window=\"{window}\""), b.fde_km);
        }
    }
    o.head("trajaird_accuracy_windows", "gauge", "Windows scored in the current period.");
    for (window, bucket) in [("hour", current(&snap.accuracy.hourly)), ("day", current(&snap.accuracy.daily))] {
        if let Some(b) = &bucket {
            o.sample("trajaird_accuracy_windows", &format!("window=\"{window}\""), b.windows as f64);
        }
    }
    o.gauge("trajaird_accuracy_pending", "Predictions waiting for their 120 s to pass.", snap.accuracy.pending as f64);
    o.0
}
