//! `trajaird run` configuration: one TOML file (`/etc/trajaird/trajaird.toml` by
//! convention, see `deploy/trajaird.toml`) plus command-line overrides, KBTP defaults for
//! everything, validated into typed errors before anything is opened.
//!
//! Unknown keys are errors (a typo must not silently fall back to a default).
//!
//! Layer: data (every configuration type of the daemon, and its validation).
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::input_format::{self, InputFormat};
use crate::schedule::{Window, WindowError};
use crate::site::{RunwayEnd, Site, SiteDescription, SiteError};

/// Serial flow control.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowChoice {
    None,
    /// RTS/CTS, as readsb opens a Mode-S Beast (`CRTSCTS`, option `H`).
    Hardware,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SiteConfig {
    /// ICAO code of the airport (also the METAR station unless `metar.url` says otherwise).
    pub airport: String,
    /// IANA time zone of the site.
    pub time_zone: String,
    /// Field elevation (ft): the model's altitudes are shifted by its difference from KBTP's
    /// 1,248 ft, and TrajAir's altitude filter is taken above it.
    pub field_elevation_ft: f64,
    /// The antenna's position (degrees, WGS84): the centre of the runway frame (TrajAir's
    /// `cam_ref`), the 5 km range filter and `receiver.json`. Unset: the frame origin
    /// stands in for it, except on the built-in KBTP runways, where it is TrajAir's
    /// receiver (so the default frame is the dataset's).
    pub receiver_lat: Option<f64>,
    pub receiver_lon: Option<f64>,
    /// Decode single CPR messages relative to the receiver (readsb's `--lat/--lon`): a
    /// position from the first message, not only after an even/odd pair. Off by default: a
    /// wrong receiver position would place aircraft wrong.
    pub receiver_relative_cpr: bool,
    /// The runway end whose threshold is the frame origin (+x towards its opposite end).
    pub frame_runway: String,
    /// One table per runway end: `ident`, `lat`, `lon` (threshold), `elevation_ft`,
    /// `pattern` (`left`/`right`).
    pub runway: Vec<RunwayEnd>,
    /// The tracker's position plausibility check: `readsb` (the default) or `dump1090-fa`
    /// (its older, looser check: 0.5 km + 4/3 of the speed).
    pub plausibility: PlausibilityChoice,
}

/// `site.plausibility`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PlausibilityChoice {
    #[default]
    Readsb,
    #[serde(rename = "dump1090-fa")]
    #[value(name = "dump1090-fa")]
    Dump1090Fa,
}

impl Default for SiteConfig {
    fn default() -> Self {
        let k = SiteDescription::kbtp();
        Self {
            airport: k.airport,
            time_zone: "America/New_York".into(),
            field_elevation_ft: k.field_elevation_ft,
            receiver_lat: None,
            receiver_lon: None,
            receiver_relative_cpr: false,
            frame_runway: k.frame_runway,
            runway: k.runway,
            plausibility: PlausibilityChoice::Readsb,
        }
    }
}

impl SiteConfig {
    /// The receiver as the tracker's CPR reference, when `receiver_relative_cpr` is on.
    pub fn cpr_reference(&self) -> Option<trajair_core::cpr::LatLon> {
        if !self.receiver_relative_cpr {
            return None;
        }
        Some(trajair_core::cpr::LatLon { lat: self.receiver_lat?, lon: self.receiver_lon? })
    }

    /// The geometry part of `[site]`.
    pub fn description(&self) -> SiteDescription {
        let kbtp = SiteDescription::kbtp();
        let (receiver_lat, receiver_lon) = match (self.receiver_lat, self.receiver_lon) {
            (None, None) if self.runway == kbtp.runway => (kbtp.receiver_lat, kbtp.receiver_lon),
            r => r,
        };
        SiteDescription {
            airport: self.airport.clone(),
            field_elevation_ft: self.field_elevation_ft,
            receiver_lat,
            receiver_lon,
            frame_runway: self.frame_runway.clone(),
            runway: self.runway.clone(),
        }
    }

    /// The tracker's plausibility rule.
    pub fn plausibility(&self) -> trajair_core::tracks::Plausibility {
        match self.plausibility {
            PlausibilityChoice::Readsb => trajair_core::tracks::TrackerConfig::default().plausibility,
            PlausibilityChoice::Dump1090Fa => trajair_core::tracks::Plausibility::Dump1090Fa,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// Record only inside the window (false: record around the clock).
    pub enabled: bool,
    /// Local start, `HH:MM`.
    pub start: String,
    /// Local end, `HH:MM` (exclusive).
    pub end: String,
    /// Do not open the first window until the kernel says the clock is NTP-synchronised.
    pub wait_for_clock_sync: bool,
}

impl Default for WindowConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            start: "01:00".into(),
            end: "23:00".into(),
            wait_for_clock_sync: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// Serial device (a stable name: the udev symlink `/dev/adsb` or `/dev/serial/by-id/...`).
    pub device: Option<PathBuf>,
    /// A Beast TCP source instead of a serial device, `host:port` (readsb/dump1090 30005).
    pub tcp: Option<String>,
    pub baud: u32,
    /// A format, or "auto": decided from the first bytes (four frames back to back).
    #[serde(with = "input_format::setting")]
    pub format: Option<InputFormat>,
    pub flow_control: FlowChoice,
    /// Beast option letters sent as `0x1a '1' <c>` on open (adsb.md 4; upper case = on).
    /// Empty: send nothing. Only sent to a serial Beast.
    pub beast_options: String,
    /// First reopen delay after an unplug, milliseconds; doubles up to `reopen_max_ms`.
    pub reopen_min_ms: u64,
    pub reopen_max_ms: u64,
    /// No byte for this long (unplugged, or a dongle gone quiet) makes the box "degraded":
    /// `/healthz` answers 503 with the reason, `/metrics` and the page say so.
    pub lost_after_s: u64,
    /// With `format = "mcu"`: whether the host predicts too. `auto`: only while the firmware
    /// sends no predictions (none for [`FIRMWARE_PREDICTIONS_LOST_S`]); `always`; `never`.
    pub mcu_host_predict: HostPredict,
}

/// A firmware that sent no prediction for this long (event time) is taken to send none
/// (`mcu_host_predict = "auto"` then predicts on the host).
pub const FIRMWARE_PREDICTIONS_LOST_S: f64 = 10.0;

/// `input.mcu_host_predict`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HostPredict {
    #[default]
    Auto,
    Always,
    Never,
}

impl Default for InputConfig {
    fn default() -> Self {
        Self {
            device: None,
            tcp: None,
            baud: 3_000_000,
            format: None,
            flow_control: FlowChoice::None,
            // Binary format, DF filter off, MLAT timestamps on, CRC check on, no DF0/4/5
            // filter, RTS handshake off, FEC on, Mode A/C on: everything, timestamped.
            beast_options: "CdEfghiJ".into(),
            reopen_min_ms: 250,
            reopen_max_ms: 30_000,
            lost_after_s: 60,
            mcu_host_predict: HostPredict::Auto,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetarConfig {
    pub enabled: bool,
    /// Returns the raw report(s), newest first. Default: the aviationweather.gov data API
    /// for `site.airport` (`.../api/data/metar?ids=<airport>&format=raw`).
    pub url: Option<String>,
    pub interval_s: u64,
    pub timeout_s: u64,
    /// A report older than this is stale (the status says so; issue 7 marks its wind stale).
    pub stale_after_s: u64,
    pub user_agent: String,
}

impl Default for MetarConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            url: None,
            // aviationweather.gov asks for at most one request a minute per endpoint.
            interval_s: 300,
            timeout_s: 20,
            stale_after_s: 5400,
            user_agent: concat!("trajaird/", env!("CARGO_PKG_VERSION"), " (trajair-edge)").into(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StoreConfig {
    /// SQLite database (systemd `StateDirectory=trajaird` -> /var/lib/trajaird).
    pub path: PathBuf,
    pub batch_ms: u64,
    /// 0 keeps everything.
    pub retention_days: u32,
    /// 0: no cap. Otherwise the database stops growing here (SQLite `max_page_count`).
    pub max_bytes: u64,
    /// Raw frames older than this (before the newest frame) are compacted into chunks.
    pub recent_hours: u32,
    /// The oldest frame chunks are deleted while the database is larger than this. Absent:
    /// [`DEFAULT_BUDGET_SHARE`] of the filesystem holding `path`. 0: no budget.
    pub budget_bytes: Option<u64>,
    /// Compacted predictions (older than `recent_hours`) keep their full samples when their
    /// t0 second is a multiple of this; the other seconds' samples are dropped (the
    /// metadata and scores are always kept). 0: keep all.
    pub prediction_samples_every_s: u32,
}

/// The default `store.budget_bytes`: this share of the database's filesystem (the rest is
/// for the WAL, the OS and the rows the budget does not evict).
pub const DEFAULT_BUDGET_SHARE: f64 = 0.8;

impl Default for StoreConfig {
    fn default() -> Self {
        Self {
            path: "/var/lib/trajaird/trajaird.sqlite".into(),
            batch_ms: 1000,
            retention_days: 0,
            max_bytes: 0,
            recent_hours: 24,
            budget_bytes: None,
            prediction_samples_every_s: 10,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusConfig {
    /// Counters as JSON, replaced atomically every second (`RuntimeDirectory=trajaird`).
    pub file: Option<PathBuf>,
}

impl Default for StatusConfig {
    fn default() -> Self {
        Self {
            file: Some("/run/trajaird/status.json".into()),
        }
    }
}

/// The whole file.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub site: SiteConfig,
    pub window: WindowConfig,
    pub input: InputConfig,
    pub metar: MetarConfig,
    pub store: StoreConfig,
    pub status: StatusConfig,
    /// Predict loop, HTTP server and Beast output (issue 7).
    pub serve: ServeConfig,
    /// Live conflict advisories (issue 15).
    pub alerts: AlertsConfig,
}

/// `[alerts]`: the live conflict advisories computed by the predict loop. The levels and
/// hysteresis default to `alerts::LevelSet::default()` (advisory, caution, warning), the
/// same as `trajaird alerts-eval`; a `[[alerts.levels]]` list replaces them all.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlertsConfig {
    pub enabled: bool,
    pub levels: Vec<crate::alerts::Level>,
    pub hysteresis: crate::alerts::Hysteresis,
}

impl Default for AlertsConfig {
    fn default() -> Self {
        let d = crate::alerts::LevelSet::default();
        AlertsConfig { enabled: true, levels: d.levels, hysteresis: d.hysteresis }
    }
}

impl AlertsConfig {
    pub fn level_set(&self) -> crate::alerts::LevelSet {
        crate::alerts::LevelSet { levels: self.levels.clone(), hysteresis: self.hysteresis }
    }
}

/// Loopback by default: the page and the API are for the site, not the internet.
pub const DEFAULT_HTTP_BIND: &str = "127.0.0.1:8080";
/// readsb/dump1090's Beast output port, on loopback by default.
pub const DEFAULT_BEAST_BIND: &str = "127.0.0.1:30005";
/// Encoded frames a Beast client may be behind before it is dropped.
pub const DEFAULT_BEAST_CLIENT_QUEUE: usize = 4096;

/// `[serve]` of the configuration file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeConfig {
    /// Run the predict loop and the servers at all.
    pub enabled: bool,
    /// HTTP bind address ("" for none). Loopback by default.
    pub http: String,
    /// Beast output bind address ("" for none). Loopback by default; 0.0.0.0:30005 to feed
    /// other machines.
    pub beast_out: String,
    /// Model file; none = the model compiled into the binary; "constant-velocity" = the
    /// paper's baseline instead of a network.
    pub model: Option<PathBuf>,
    /// Best-of-N samples per scene.
    pub samples: usize,
    /// Base seed of the latent generator.
    pub seed: u64,
    /// Encoded frames a Beast client may lag before it is dropped.
    pub beast_client_queue: usize,
    /// HTTP connections open at once; at the cap the oldest that has not sent a request
    /// is closed for a new one. With the Beast clients, the serial port, the database and
    /// METAR this stays well inside systemd's `LimitNOFILE` and a default 1024.
    pub http_max_connections: usize,
    /// Seconds a client has to send a request's head, and an idle keep-alive connection
    /// stays open (slowloris, silent sockets).
    pub http_header_timeout_s: u64,
    /// Seconds a response write may make no progress (a client that stopped reading).
    pub http_write_timeout_s: u64,
    /// Beast output clients at once; more are closed at accept.
    pub beast_max_clients: usize,
    /// Host names the HTTP server answers besides IP literals and localhost (the names
    /// the box is reached by on the LAN, e.g. "adsb-box.local"); others get 403.
    pub allowed_hosts: Vec<String>,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            enabled: true,
            http: DEFAULT_HTTP_BIND.into(),
            beast_out: DEFAULT_BEAST_BIND.into(),
            model: None,
            samples: 5,
            seed: 0,
            beast_client_queue: DEFAULT_BEAST_CLIENT_QUEUE,
            http_max_connections: 256,
            http_header_timeout_s: 10,
            http_write_timeout_s: 30,
            beast_max_clients: 64,
            allowed_hosts: Vec::new(),
        }
    }
}

/// `[serve]`'s bind addresses, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeAddresses {
    pub http: Option<SocketAddr>,
    pub beast_out: Option<SocketAddr>,
}

fn bind_address(key: &'static str, s: &str) -> Result<Option<SocketAddr>, ConfigError> {
    if s.is_empty() {
        return Ok(None);
    }
    s.parse().map(Some).map_err(|_| ConfigError::BindAddress { key, value: s.to_string() })
}

impl ServeConfig {
    /// Checks `[serve]`; returns the bind addresses.
    pub fn validate(&self) -> Result<ServeAddresses, ConfigError> {
        let range = |key: &'static str, v: u64, lo: u64, hi: u64| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::Range { key, value: v, lo, hi })
            }
        };
        range("serve.samples", self.samples as u64, 1, 16)?;
        range("serve.beast_client_queue", self.beast_client_queue as u64, 1, 1 << 20)?;
        range("serve.http_max_connections", self.http_max_connections as u64, 1, 4096)?;
        range("serve.http_header_timeout_s", self.http_header_timeout_s, 1, 3600)?;
        range("serve.http_write_timeout_s", self.http_write_timeout_s, 1, 3600)?;
        range("serve.beast_max_clients", self.beast_max_clients as u64, 1, 1024)?;
        if let Some(bad) = self.allowed_hosts.iter().find(|h| h.is_empty() || h.contains(['/', ' ', ':'])) {
            return Err(ConfigError::AllowedHost(bad.clone()));
        }
        Ok(ServeAddresses { http: bind_address("serve.http", &self.http)?, beast_out: bind_address("serve.beast_out", &self.beast_out)? })
    }
}

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read the configuration file {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("configuration file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("input: give exactly one of `device` (serial) or `tcp` (Beast over TCP); got {0}")]
    Input(&'static str),
    #[error("input.baud {0} is out of range (50..=3000000)")]
    Baud(u32),
    #[error("input.tcp {0:?} is not host:port")]
    TcpAddress(String),
    #[error("input.beast_options: {0:?} is not a Beast option letter (one of B C D E F G H I J, either case)")]
    BeastOption(char),
    #[error("input.reopen_min_ms must be >= 10 and <= reopen_max_ms")]
    Backoff,
    #[error("input.lost_after_s must be between 1 and 86400 (got {0})")]
    LostAfter(u64),
    #[error("input.format: a TCP source carries Beast; use format = \"beast\" or \"auto\"")]
    TcpFormat,
    #[error("metar.url {0:?} must start with http:// or https://")]
    MetarUrl(String),
    #[error("metar.interval_s must be at least 60 for aviationweather.gov (got {0})")]
    MetarInterval(u64),
    #[error("metar.timeout_s must be between 1 and interval_s")]
    MetarTimeout,
    #[error("store.batch_ms must be between 50 and 10000 (got {0})")]
    BatchMs(u64),
    #[error("window: {0}")]
    Window(#[from] WindowError),
    #[error("site.receiver_lat and site.receiver_lon go together, within -90..90 and -180..180")]
    Receiver,
    #[error("{0}")]
    Site(#[from] SiteError),
    #[error("site.receiver_relative_cpr needs site.receiver_lat and site.receiver_lon")]
    CprWithoutReceiver,
    #[error("{key} {value:?} is not an address:port (e.g. 127.0.0.1:8080), or \"\" for none")]
    BindAddress { key: &'static str, value: String },
    #[error("{key} {value} must be {lo}..={hi}")]
    Range { key: &'static str, value: u64, lo: u64, hi: u64 },
    #[error("serve.allowed_hosts: {0:?} is not a host name (no port, no scheme)")]
    AllowedHost(String),
    #[error("alerts: {0}")]
    Alerts(#[from] crate::alerts::AlertError),
}

impl Config {
    /// Reads and validates a file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses TOML text (`origin` names it in errors). Does not validate: call
    /// [`Config::validate`] after the command-line overrides are applied.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })
    }

    /// Checks everything that can be checked before opening devices; returns the window and
    /// the site, built once here for every part of the daemon.
    pub fn validate(&self) -> Result<Checked, ConfigError> {
        let input = &self.input;
        match (&input.device, &input.tcp) {
            (Some(_), Some(_)) => return Err(ConfigError::Input("both")),
            (None, None) => return Err(ConfigError::Input("neither")),
            (None, Some(addr)) => {
                let ok = addr
                    .rsplit_once(':')
                    .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
                if !ok {
                    return Err(ConfigError::TcpAddress(addr.clone()));
                }
                if !matches!(input.format, Some(InputFormat::Beast) | None) {
                    return Err(ConfigError::TcpFormat);
                }
            }
            (Some(_), None) => {}
        }
        if !(50..=3_000_000).contains(&input.baud) {
            return Err(ConfigError::Baud(input.baud));
        }
        if let Some(c) = input
            .beast_options
            .chars()
            .find(|c| !matches!(c.to_ascii_uppercase(), 'B'..='J'))
        {
            return Err(ConfigError::BeastOption(c));
        }
        if input.reopen_min_ms < 10 || input.reopen_min_ms > input.reopen_max_ms {
            return Err(ConfigError::Backoff);
        }
        if !(1..=86_400).contains(&input.lost_after_s) {
            return Err(ConfigError::LostAfter(input.lost_after_s));
        }
        let m = &self.metar;
        if m.enabled {
            let url = self.metar_url();
            if !(url.starts_with("http://") || url.starts_with("https://")) {
                return Err(ConfigError::MetarUrl(url));
            }
            if url.contains("aviationweather.gov") && m.interval_s < 60 {
                return Err(ConfigError::MetarInterval(m.interval_s));
            }
            if m.timeout_s == 0 || m.timeout_s > m.interval_s.max(1) {
                return Err(ConfigError::MetarTimeout);
            }
        }
        if !(50..=10_000).contains(&self.store.batch_ms) {
            return Err(ConfigError::BatchMs(self.store.batch_ms));
        }
        match (self.site.receiver_lat, self.site.receiver_lon) {
            (None, None) if self.site.receiver_relative_cpr => return Err(ConfigError::CprWithoutReceiver),
            (None, None) => {}
            (Some(lat), Some(lon)) if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) => {}
            _ => return Err(ConfigError::Receiver),
        }
        let site = Site::build(&self.site.description())?;
        if self.serve.enabled {
            self.serve.validate()?;
        }
        if self.alerts.enabled {
            self.alerts.level_set().validate()?;
        }
        let window = Window::new(&self.site.time_zone, &self.window.start, &self.window.end)?;
        Ok(Checked { window, site })
    }

    /// The METAR URL: `metar.url`, or aviationweather.gov's raw report for `site.airport`.
    pub fn metar_url(&self) -> String {
        self.metar.url.clone().unwrap_or_else(|| format!("https://aviationweather.gov/api/data/metar?ids={}&format=raw", self.site.airport))
    }
}

/// A validated configuration's derived values.
#[derive(Debug, Clone)]
pub struct Checked {
    pub window: Window,
    pub site: Site,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::from_toml(text, Path::new("test.toml"))
    }

    #[test]
    fn defaults_are_kbtp_and_need_only_a_device() {
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n").unwrap();
        assert_eq!(c.site.airport, "KBTP");
        assert_eq!(c.site.time_zone, "America/New_York");
        assert_eq!((c.window.start.as_str(), c.window.end.as_str()), ("01:00", "23:00"));
        assert_eq!(c.input.baud, 3_000_000);
        assert!(c.metar_url().contains("ids=KBTP"));
        assert!(c.validate().is_ok());
    }

    #[test]
    fn store_tier_keys_default_to_a_day_of_rows_and_the_filesystem_share() {
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n").unwrap();
        assert_eq!((c.store.recent_hours, c.store.budget_bytes), (24, None));
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n[store]\nrecent_hours = 6\nbudget_bytes = 60000000000\n").unwrap();
        assert_eq!((c.store.recent_hours, c.store.budget_bytes), (6, Some(60_000_000_000)));
        assert!(parse("[store]\nbudget_gb = 1\n").is_err(), "unknown keys are refused");
    }

    #[test]
    fn prediction_samples_every_s_defaults_to_10_and_0_keeps_all() {
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n").unwrap();
        assert_eq!(c.store.prediction_samples_every_s, 10);
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n[store]\nprediction_samples_every_s = 0\n").unwrap();
        assert_eq!(c.store.prediction_samples_every_s, 0);
        let c = parse("[input]\ndevice = \"/dev/adsb\"\n[store]\nprediction_samples_every_s = 30\n").unwrap();
        assert_eq!(c.store.prediction_samples_every_s, 30);
        assert!(parse("[input]\ndevice = \"/dev/adsb\"\n[store]\nprediction_samples_every_s = -1\n").is_err(), "a negative interval is a parse error");
        assert!(parse("[input]\ndevice = \"/dev/adsb\"\n[store]\nprediction_samples_every_s = \"10s\"\n").is_err());
    }

    #[test]
    fn the_shipped_example_config_is_valid() {
        let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/trajaird.toml"));
        let c = Config::from_file(path).unwrap();
        let checked = c.validate().unwrap();
        // It writes KBTP out in full: the same site, so the same frame, as the built-in one.
        assert_eq!(c.site.description(), SiteDescription::kbtp());
        assert_eq!(checked.site.frame.affine(), Site::kbtp().frame.affine());
        assert_eq!(c.metar_url(), Config::default().metar_url());
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_errors_naming_the_key() {
        let e = parse("[input]\ndevise = \"/dev/adsb\"\n").unwrap_err();
        assert!(e.to_string().contains("devise"), "{e}");
        let e = parse("[input]\nbaud = \"fast\"\n").unwrap_err();
        assert!(e.to_string().contains("baud"), "{e}");
        let e = parse("[input]\nformat = \"sbs\"\n").unwrap_err();
        assert!(e.to_string().contains("sbs"), "{e}");
    }

    #[test]
    fn validation_errors() {
        let base = "[input]\ndevice = \"/dev/adsb\"\n";
        let check = |extra: &str| parse(&format!("{base}{extra}")).unwrap().validate();
        assert!(matches!(check("baud = 4000000\n"), Err(ConfigError::Baud(4_000_000))));
        assert!(matches!(check("tcp = \"h:1\"\n"), Err(ConfigError::Input("both"))));
        assert!(matches!(
            check("beast_options = \"CZ\"\n"),
            Err(ConfigError::BeastOption('Z'))
        ));
        assert!(matches!(
            check("[metar]\ninterval_s = 10\n"),
            Err(ConfigError::MetarInterval(10))
        ));
        assert!(matches!(
            check("[metar]\nurl = \"ftp://x\"\n"),
            Err(ConfigError::MetarUrl(_))
        ));
        assert!(matches!(
            check("[site]\ntime_zone = \"Mars/Olympus\"\n"),
            Err(ConfigError::Window(WindowError::UnknownTimeZone { .. }))
        ));
        assert!(matches!(
            check("[window]\nstart = \"23:00\"\nend = \"01:00\"\n"),
            Err(ConfigError::Window(WindowError::EmptyWindow { .. }))
        ));
        assert!(matches!(check("[store]\nbatch_ms = 1\n"), Err(ConfigError::BatchMs(1))));
        assert!(matches!(check("[site]\nreceiver_lat = 40.78\n"), Err(ConfigError::Receiver)));
        assert!(matches!(check("[site]\nreceiver_lat = 95.0\nreceiver_lon = -79.95\n"), Err(ConfigError::Receiver)));
        let site = parse(&format!("{base}[site]\nreceiver_lat = 40.78\nreceiver_lon = -79.95\n")).unwrap();
        assert!(site.validate().is_ok());
        assert_eq!(site.site.cpr_reference(), None, "the receiver alone does not switch on receiver-relative CPR");
        let cpr = parse(&format!("{base}[site]\nreceiver_lat = 40.78\nreceiver_lon = -79.95\nreceiver_relative_cpr = true\n")).unwrap();
        assert_eq!(cpr.site.cpr_reference().map(|r| (r.lat, r.lon)), Some((40.78, -79.95)));
        assert!(matches!(site.site.plausibility(), trajair_core::tracks::Plausibility::Readsb(_)));
        let mcu = parse("[input]\nformat = \"mcu\"\nmcu_host_predict = \"never\"\n").unwrap();
        assert_eq!((mcu.input.format, mcu.input.mcu_host_predict), (Some(InputFormat::Mcu), HostPredict::Never));
        assert_eq!(parse("[input]\nformat = \"mcu\"\n").unwrap().input.mcu_host_predict, HostPredict::Auto, "auto by default");
        assert!(parse("[input]\nmcu_host_predict = \"sometimes\"\n").is_err());
        let loose = parse(&format!("{base}[site]\nplausibility = \"dump1090-fa\"\n")).unwrap();
        assert_eq!(loose.site.plausibility(), trajair_core::tracks::Plausibility::Dump1090Fa);
        assert!(parse(&format!("{base}[site]\nplausibility = \"lax\"\n")).is_err());
        let tcp = parse("[input]\ntcp = \"localhost:30005\"\nformat = \"avr\"\n").unwrap();
        assert!(matches!(tcp.validate(), Err(ConfigError::TcpFormat)));
        let tcp = parse("[input]\ntcp = \"localhost\"\n").unwrap();
        assert!(matches!(tcp.validate(), Err(ConfigError::TcpAddress(_))));
        assert!(matches!(parse("").unwrap().validate(), Err(ConfigError::Input("neither"))));
        assert!(matches!(check("[serve]\nsamples = 0\n"), Err(ConfigError::Range { key: "serve.samples", .. })));
        assert!(matches!(check("[serve]\nhttp = \"localhost\"\n"), Err(ConfigError::BindAddress { key: "serve.http", .. })));
        assert!(matches!(check("[serve]\nallowed_hosts = [\"box:8080\"]\n"), Err(ConfigError::AllowedHost(_))));
        assert!(check("[serve]\nenabled = false\nsamples = 0\n").is_ok(), "[serve] is checked only when serving");
        let auto = parse(&format!("{base}format = \"auto\"\n")).unwrap();
        assert_eq!(auto.input.format, None);
        assert_eq!(parse(base).unwrap().alerts.level_set(), crate::alerts::LevelSet::default(), "[alerts] defaults are the alerts module's");
        assert!(matches!(check("[alerts.hysteresis]\nmargin = 2.0\n"), Err(ConfigError::Alerts(_))));
        assert!(check("[alerts]\nenabled = false\nlevels = []\n").is_ok(), "[alerts] is checked only when enabled");
        let e = check("[alerts]\nlevels = []\n").unwrap_err();
        assert_eq!(e.to_string(), "alerts: no alert levels");
        let one = parse(&format!("{base}[[alerts.levels]]\nname = \"near\"\nmin_probability = 0.6\nmax_time_to_loss_s = 45\nvolume = {{ horizontal_m = 300.0, vertical_m = 90.0 }}\n[alerts.hysteresis]\nhold_s = 20\n")).unwrap();
        one.validate().unwrap();
        let set = one.alerts.level_set();
        assert_eq!((set.levels.len(), set.levels[0].name.as_str(), set.levels[0].volume.horizontal_m, set.hysteresis.hold_s, set.hysteresis.margin), (1, "near", 300.0, 20, 0.1));
        assert!(parse(&format!("{base}[[alerts.levels]]\nname = \"x\"\nmin_probabilty = 0.5\n")).is_err(), "a typo in a level is an error");
        // A level's calibration, as `alerts-eval --calibrate` prints it, for a named model.
        let level = "[[alerts.levels]]\nname = \"near\"\nmin_probability = 0.6\nmax_time_to_loss_s = 45\nvolume = { horizontal_m = 300.0, vertical_m = 90.0 }\n";
        let calibrated = parse(&format!("{base}{level}[alerts.levels.calibration]\nmodel_id = \"/var/lib/trajaird/site.tjq8\"\npoints = [[0.0, 0.01], [1.0, 0.5]]\n")).unwrap();
        calibrated.validate().unwrap();
        let c = calibrated.alerts.level_set().levels[0].calibration.clone().unwrap();
        assert_eq!(c.apply("/var/lib/trajaird/site.tjq8", 0.5), Some(0.255));
        let falling = format!("{base}{level}[alerts.levels.calibration]\nmodel_id = \"m\"\npoints = [[0.0, 0.5], [1.0, 0.1]]\n");
        assert!(matches!(parse(&falling).unwrap().validate(), Err(ConfigError::Alerts(_))), "a falling calibration is refused");
        let beast = parse(&format!("{base}format = \"beast\"\n")).unwrap();
        assert_eq!(beast.input.format, Some(InputFormat::Beast));
    }
}
