//! One registry of the daemon's counters, gauges and latency histograms.
//!
//! Each component registers its own once, at start-up, and keeps the handles
//! ([`Counter`], [`Gauge`], [`Histogram`]) it updates lock-free; `/metrics` (Prometheus text
//! exposition 0.0.4), `status.json` and `data/stats.json` are views of this one registry,
//! read at the time they are served: nothing is copied from one component's counters into
//! another's. A metric has a Prometheus name (`trajaird_` prefix, counters end in `_total`,
//! latencies are histograms in seconds, readsb's suffixes where the meaning matches,
//! daemon.md 1.6), a help text, optional labels, and optionally a place in `status.json`
//! (group and key).
//!
//! Layer: data.
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// A monotonic counter. Derefs to its `AtomicU64` for `fetch_add`; never set backwards.
#[derive(Clone, Debug, Default)]
pub struct Counter(Arc<AtomicU64>);

impl Counter {
    pub fn inc(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
    /// Raises the counter to `total` (for a component that keeps its own running totals,
    /// e.g. the core's framer and tracker statistics); never lowers it.
    pub fn raise_to(&self, total: u64) {
        self.0.fetch_max(total, Ordering::Relaxed);
    }
}

impl std::ops::Deref for Counter {
    type Target = AtomicU64;
    fn deref(&self) -> &AtomicU64 {
        &self.0
    }
}

/// A value that goes up and down (a depth, a flag, an age), as f64.
#[derive(Clone, Debug, Default)]
pub struct Gauge(Arc<AtomicU64>);

impl Gauge {
    pub fn set(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
    pub fn set_u64(&self, v: u64) {
        self.set(v as f64);
    }
    pub fn set_bool(&self, v: bool) {
        self.set(if v { 1.0 } else { 0.0 });
    }
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    /// Adds `delta` atomically (a count of open things, from several tasks).
    pub fn add(&self, delta: f64) {
        let _ = self.0.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |bits| Some((f64::from_bits(bits) + delta).to_bits()));
    }
    pub fn get_bool(&self) -> bool {
        self.get() != 0.0
    }
}

/// Upper bounds (seconds) of the latency histogram buckets: 0.1 ms ... 10 s.
pub const LATENCY_BUCKETS_S: [f64; 16] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

/// A Prometheus-style cumulative histogram of latencies, lock-free.
pub struct Histogram {
    /// Non-cumulative counts per bucket; the last slot is the +Inf overflow.
    buckets: [AtomicU64; LATENCY_BUCKETS_S.len() + 1],
    sum_ns: AtomicU64,
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self.read();
        write!(f, "Histogram {{ count: {}, sum_s: {} }}", r.count, r.sum_s)
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram { buckets: std::array::from_fn(|_| AtomicU64::new(0)), sum_ns: AtomicU64::new(0) }
    }
}

/// A point-in-time reading of a [`Histogram`]: cumulative counts per bucket bound.
#[derive(Debug, Clone, PartialEq)]
pub struct HistogramReading {
    pub cumulative: Vec<(f64, u64)>,
    pub sum_s: f64,
    pub count: u64,
}

impl Histogram {
    pub fn observe(&self, seconds: f64) {
        let seconds = if seconds.is_finite() && seconds > 0.0 { seconds } else { 0.0 };
        let slot = LATENCY_BUCKETS_S.iter().position(|&le| seconds <= le).unwrap_or(LATENCY_BUCKETS_S.len());
        self.buckets[slot].fetch_add(1, Ordering::Relaxed);
        self.sum_ns.fetch_add((seconds * 1e9) as u64, Ordering::Relaxed);
    }
    pub fn observe_duration(&self, d: std::time::Duration) {
        self.observe(d.as_secs_f64());
    }
    pub fn read(&self) -> HistogramReading {
        let mut running = 0u64;
        let mut cumulative = Vec::with_capacity(LATENCY_BUCKETS_S.len());
        for (i, &le) in LATENCY_BUCKETS_S.iter().enumerate() {
            running += self.buckets[i].load(Ordering::Relaxed);
            cumulative.push((le, running));
        }
        running += self.buckets[LATENCY_BUCKETS_S.len()].load(Ordering::Relaxed);
        HistogramReading {
            cumulative,
            sum_s: self.sum_ns.load(Ordering::Relaxed) as f64 / 1e9,
            // The +Inf bucket is the total of the buckets read, so the reading is coherent
            // even while other threads observe concurrently.
            count: running,
        }
    }
}

/// Where `status.json` shows a metric: `{group: {key: value}}`.
pub type StatusKey = Option<(&'static str, &'static str)>;

#[derive(Clone, Debug)]
enum Value {
    Counter(Counter),
    Gauge(Gauge),
    Histogram(Arc<Histogram>),
}

#[derive(Debug)]
struct Metric {
    name: &'static str,
    help: &'static str,
    labels: Vec<(&'static str, String)>,
    status: StatusKey,
    /// A 0/1 gauge shown as a boolean in `status.json`.
    flag: bool,
    value: Value,
}

impl Metric {
    fn kind(&self) -> &'static str {
        match self.value {
            Value::Counter(_) => "counter",
            Value::Gauge(_) => "gauge",
            Value::Histogram(_) => "histogram",
        }
    }
}

/// The registry. Cheap to share (`Arc<Registry>`); registration takes a lock, updates never.
#[derive(Debug, Default)]
pub struct Registry {
    metrics: Mutex<Vec<Metric>>,
}

impl Registry {
    pub fn new() -> Arc<Registry> {
        Arc::new(Registry::default())
    }

    fn register(&self, name: &'static str, help: &'static str, labels: &[(&'static str, &str)], status: StatusKey, make: impl FnOnce() -> Value) -> Value {
        self.register_as(name, help, labels, status, false, make)
    }

    fn register_as(&self, name: &'static str, help: &'static str, labels: &[(&'static str, &str)], status: StatusKey, flag: bool, make: impl FnOnce() -> Value) -> Value {
        debug_assert!(name.starts_with("trajaird_"), "{name}");
        let labels: Vec<(&'static str, String)> = labels.iter().map(|(k, v)| (*k, v.to_string())).collect();
        let mut metrics = self.metrics.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = metrics.iter().find(|m| m.name == name && m.labels == labels) {
            // Registering again (a second component, a restarted task) shares the metric.
            return m.value.clone();
        }
        let value = make();
        metrics.push(Metric { name, help, labels, status, flag, value: value.clone() });
        value
    }

    /// A counter; `name` must end in `_total`.
    pub fn counter(&self, name: &'static str, help: &'static str, status: StatusKey) -> Counter {
        self.counter_with(name, help, &[], status)
    }

    pub fn counter_with(&self, name: &'static str, help: &'static str, labels: &[(&'static str, &str)], status: StatusKey) -> Counter {
        debug_assert!(name.ends_with("_total"), "counter {name} must end in _total");
        match self.register(name, help, labels, status, || Value::Counter(Counter::default())) {
            Value::Counter(c) => c,
            other => panic!("{name} registered as {other:?}, not a counter"),
        }
    }

    /// A gauge; `name` must not end in `_total` (promtool's rule).
    pub fn gauge(&self, name: &'static str, help: &'static str, status: StatusKey) -> Gauge {
        self.gauge_with(name, help, &[], status)
    }

    pub fn gauge_with(&self, name: &'static str, help: &'static str, labels: &[(&'static str, &str)], status: StatusKey) -> Gauge {
        debug_assert!(!name.ends_with("_total"), "gauge {name} must not end in _total");
        match self.register(name, help, labels, status, || Value::Gauge(Gauge::default())) {
            Value::Gauge(g) => g,
            other => panic!("{name} registered as {other:?}, not a gauge"),
        }
    }

    /// A 0/1 gauge that `status.json` shows as `true`/`false`.
    pub fn gauge_flag(&self, name: &'static str, help: &'static str, status: StatusKey) -> Gauge {
        match self.register_as(name, help, &[], status, true, || Value::Gauge(Gauge::default())) {
            Value::Gauge(g) => g,
            other => panic!("{name} registered as {other:?}, not a gauge"),
        }
    }

    /// A latency histogram in seconds; `name` ends in `_seconds`.
    pub fn histogram(&self, name: &'static str, help: &'static str) -> Arc<Histogram> {
        match self.register(name, help, &[], None, || Value::Histogram(Arc::new(Histogram::default()))) {
            Value::Histogram(h) => h,
            other => panic!("{name} registered as {other:?}, not a histogram"),
        }
    }

    /// The value of a counter or gauge with exactly these labels (None: not registered).
    pub fn value(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        let metrics = self.metrics.lock().unwrap_or_else(|e| e.into_inner());
        metrics
            .iter()
            .find(|m| m.name == name && m.labels.len() == labels.len() && m.labels.iter().zip(labels).all(|((a, b), (c, d))| a == c && b == d))
            .and_then(|m| match &m.value {
                Value::Counter(c) => Some(c.get() as f64),
                Value::Gauge(g) => Some(g.get()),
                Value::Histogram(_) => None,
            })
    }

    /// The sum of a counter's values over all its label sets (0 if not registered).
    pub fn sum(&self, name: &str) -> u64 {
        let metrics = self.metrics.lock().unwrap_or_else(|e| e.into_inner());
        metrics
            .iter()
            .filter(|m| m.name == name)
            .map(|m| match &m.value {
                Value::Counter(c) => c.get(),
                Value::Gauge(g) => g.get() as u64,
                Value::Histogram(h) => h.read().count,
            })
            .sum()
    }

    /// Every metric in the Prometheus text format, families in registration order, one
    /// `# HELP`/`# TYPE` per family.
    pub fn write_prometheus(&self, out: &mut String) {
        use std::fmt::Write;
        let metrics = self.metrics.lock().unwrap_or_else(|e| e.into_inner());
        let mut done: Vec<&str> = Vec::new();
        for first in metrics.iter() {
            if done.contains(&first.name) {
                continue;
            }
            done.push(first.name);
            let _ = writeln!(out, "# HELP {} {}", first.name, first.help);
            let _ = writeln!(out, "# TYPE {} {}", first.name, first.kind());
            for m in metrics.iter().filter(|m| m.name == first.name) {
                let labels = labels_text(&m.labels);
                match &m.value {
                    Value::Counter(c) => sample(out, m.name, &labels, c.get() as f64),
                    Value::Gauge(g) => sample(out, m.name, &labels, g.get()),
                    Value::Histogram(h) => {
                        let r = h.read();
                        let bucket = format!("{}_bucket", m.name);
                        for (le, n) in &r.cumulative {
                            sample(out, &bucket, &format!("le=\"{le}\""), *n as f64);
                        }
                        sample(out, &bucket, "le=\"+Inf\"", r.count as f64);
                        sample(out, &format!("{}_sum", m.name), &labels, r.sum_s);
                        sample(out, &format!("{}_count", m.name), &labels, r.count as f64);
                    }
                }
            }
        }
    }

    /// The metrics that have a status key, as `{group: {key: value}}` (a group `a.b` nests:
    /// `{a: {b: {key: value}}}`); counters as integers, flags as booleans, NaN as null.
    pub fn status_groups(&self) -> serde_json::Map<String, serde_json::Value> {
        let metrics = self.metrics.lock().unwrap_or_else(|e| e.into_inner());
        let mut groups = serde_json::Map::new();
        for m in metrics.iter() {
            let Some((group, key)) = m.status else { continue };
            let value = match &m.value {
                Value::Counter(c) => serde_json::json!(c.get()),
                Value::Gauge(g) if m.flag => serde_json::json!(g.get_bool()),
                Value::Gauge(g) => {
                    let v = g.get();
                    if v.is_nan() {
                        serde_json::Value::Null
                    } else if v == v.trunc() && v.abs() < 9e15 {
                        serde_json::json!(v as i64)
                    } else {
                        serde_json::json!(v)
                    }
                }
                Value::Histogram(h) => serde_json::json!(h.read().count),
            };
            insert_at(&mut groups, group, key, value);
        }
        groups
    }
}

/// Puts `value` at `group.key`, `group` a dotted path of nested objects.
fn insert_at(map: &mut serde_json::Map<String, serde_json::Value>, group: &str, key: &str, value: serde_json::Value) {
    let (head, rest) = match group.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (group, None),
    };
    let entry = map.entry(head.to_string()).or_insert_with(|| serde_json::Value::Object(Default::default()));
    if !entry.is_object() {
        *entry = serde_json::Value::Object(Default::default());
    }
    if let serde_json::Value::Object(inner) = entry {
        match rest {
            Some(r) => insert_at(inner, r, key, value),
            None => {
                inner.insert(key.to_string(), value);
            }
        }
    }
}

fn labels_text(labels: &[(&'static str, String)]) -> String {
    labels.iter().map(|(k, v)| format!("{k}=\"{}\"", escape_label(v))).collect::<Vec<_>>().join(",")
}

/// Label values are escaped as the format requires (backslash, quote, newline).
pub fn escape_label(v: &str) -> String {
    v.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

/// One sample line.
pub fn sample(out: &mut String, name: &str, labels: &str, value: f64) {
    use std::fmt::Write;
    if labels.is_empty() {
        let _ = writeln!(out, "{name} {}", fmt_value(value));
    } else {
        let _ = writeln!(out, "{name}{{{labels}}} {}", fmt_value(value));
    }
}

pub fn fmt_value(v: f64) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_land_in_the_right_cumulative_buckets() {
        let h = Histogram::default();
        h.observe(0.0002); // <= 0.00025
        h.observe(0.003); // <= 0.005
        h.observe(42.0); // +Inf only
        h.observe(f64::NAN); // counted as 0: lowest bucket
        let r = h.read();
        assert_eq!(r.count, 4);
        let at = |le: f64| r.cumulative.iter().find(|(b, _)| *b == le).unwrap().1;
        assert_eq!(at(0.0001), 1);
        assert_eq!(at(0.00025), 2);
        assert_eq!(at(0.0025), 2);
        assert_eq!(at(0.005), 3);
        assert_eq!(at(10.0), 3);
        assert!((r.sum_s - 42.0032).abs() < 1e-6, "{}", r.sum_s);
    }

    #[test]
    fn one_registration_many_views() {
        let reg = Registry::new();
        let frames = reg.counter_with("trajaird_frames_total", "Frames.", &[("type", "mode_s_long")], Some(("framer", "long")));
        let short = reg.counter_with("trajaird_frames_total", "Frames.", &[("type", "mode_s_short")], None);
        let depth = reg.gauge_with("trajaird_queue_depth", "Queue.", &[("queue", "store")], Some(("store", "queue")));
        let flag = reg.gauge_flag("trajaird_recording", "Recording.", Some(("window.deep", "recording")));
        flag.set_bool(true);
        let lat = reg.histogram("trajaird_commit_seconds", "Commits.");
        frames.add(12);
        short.inc();
        depth.set_u64(7);
        lat.observe(0.002);
        // Registering again shares the metric.
        reg.counter_with("trajaird_frames_total", "Frames.", &[("type", "mode_s_long")], None).inc();
        assert_eq!(frames.get(), 13);
        assert_eq!(reg.value("trajaird_frames_total", &[("type", "mode_s_long")]), Some(13.0));
        assert_eq!(reg.sum("trajaird_frames_total"), 14);
        assert_eq!(reg.value("trajaird_nothing_total", &[]), None);
        let mut text = String::new();
        reg.write_prometheus(&mut text);
        assert_eq!(text.matches("# TYPE trajaird_frames_total counter").count(), 1, "{text}");
        assert!(text.contains("trajaird_frames_total{type=\"mode_s_long\"} 13\n"));
        assert!(text.contains("trajaird_frames_total{type=\"mode_s_short\"} 1\n"));
        assert!(text.contains("trajaird_queue_depth{queue=\"store\"} 7\n"));
        assert!(text.contains("trajaird_commit_seconds_bucket{le=\"+Inf\"} 1\n"));
        assert!(text.contains("trajaird_commit_seconds_count 1\n"));
        let status = reg.status_groups();
        assert_eq!(status["framer"]["long"], 13);
        assert_eq!(status["store"]["queue"], 7);
        assert_eq!(status["window"]["deep"]["recording"], true);
        // A counter only goes up.
        frames.raise_to(5);
        assert_eq!(frames.get(), 13);
        frames.raise_to(20);
        assert_eq!(frames.get(), 20);
    }
}
