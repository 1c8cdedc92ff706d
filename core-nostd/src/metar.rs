//! METAR/SPECI parsing for the groups the predictor needs (station, time, wind), the wind in
//! the TrajAir runway frame, and the nearest report in time.
//!
//! Report layout: WMO No. 306 Manual on Codes, FM 15 METAR / FM 16 SPECI, and the US
//! variant in FAA Order JO 7900.5 / FMH-1 chapter 12: `[METAR|SPECI] [COR] CCCC DDHHMMZ
//! [AUTO|COR] dddff[f][Gfm[fm]](KT|MPS|KMH) [dndndnVdxdxdx] ...`, `NIL` for a missing report,
//! `$` for "maintenance needed", `=` as end of report. Everything after the wind is skipped.
//!
//! The parser never panics and never allocates: what it cannot read is listed in
//! [`MetarReport::issues`] (kind + byte offset), and the fields it could read are still set.
//!
//! The runway-frame wind follows TrajAir (`getWindVelocity.py::wind_params_runway_frame`,
//! docs/reference/trajairnet.md 2.3/2.4): the velocity of the air mass,
//! `wind_x = -V cos(d - psi)`, `wind_y = V sin(d - psi)`, `d` the direction the wind blows
//! from, `psi` the true bearing of +x, `V = knots * 0.51444` m/s. As in `process.py::get_wind`,
//! a report whose wind cannot be used (variable, missing) reuses the previous wind, which
//! starts at zero; calm is zero.
use heapless::Vec;

/// TrajAir's knots to m/s factor (`sknt * 0.51444` in process.py), kept for bit-exactness.
pub const MPS_PER_KNOT_TRAJAIR: f64 = 0.51444;
/// How many problems a report keeps; more are counted in [`MetarReport::issues_dropped`].
pub const MAX_ISSUES: usize = 8;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReportType {
    Metar,
    Speci,
}

/// Day of month and UTC time of the observation (`DDHHMMZ`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObservationTime {
    pub day: u8,
    pub hour: u8,
    pub minute: u8,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpeedUnit {
    Knots,
    MetresPerSecond,
    KilometresPerHour,
}

impl SpeedUnit {
    fn to_mps(self, speed: f64) -> f64 {
        match self {
            SpeedUnit::Knots => speed * MPS_PER_KNOT_TRAJAIR,
            SpeedUnit::MetresPerSecond => speed,
            SpeedUnit::KilometresPerHour => speed / 3.6,
        }
    }
}

/// The wind group as reported.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wind {
    /// No wind group in the report (NIL report, or a group that could not be read).
    NotReported,
    /// The group is there but slashed out (`/////KT`, `000//KT`, speed missing).
    Missing { unit: SpeedUnit },
    /// `00000KT` (or `VRB00KT`).
    Calm { unit: SpeedUnit },
    /// A direction (None = `VRB`) and a speed, with optional gust and variable sector.
    Reported {
        direction_deg: Option<u16>,
        speed: u16,
        gust: Option<u16>,
        unit: SpeedUnit,
        /// `dndndnVdxdxdx`: the extremes of a variable direction.
        variable_from_to: Option<(u16, u16)>,
    },
}

/// What the parser could not read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IssueKind {
    /// Empty input or only a prefix.
    Empty,
    /// Bytes that are not printable ASCII (the token is skipped).
    NotAscii,
    /// The station identifier is not 4 letters/digits starting with a letter.
    BadStation,
    /// No `DDHHMMZ` group where expected.
    MissingTime,
    /// A `DDHHMMZ` group with an impossible day/hour/minute.
    BadTime,
    /// No wind group where expected.
    MissingWind,
    /// A token ending in KT/MPS/KMH that is not a valid wind group.
    BadWind,
    /// A `dddVddd` group with a direction above 360.
    BadVariableSector,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Issue {
    pub kind: IssueKind,
    /// Byte offset of the offending token in the input.
    pub at: usize,
}

/// The parsed report.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MetarReport {
    pub report_type: ReportType,
    /// ICAO identifier (ASCII), when readable.
    pub station: Option<[u8; 4]>,
    pub time: Option<ObservationTime>,
    pub auto: bool,
    pub correction: bool,
    /// `NIL`: the report is missing.
    pub nil: bool,
    /// `$`: the station flags itself as needing maintenance.
    pub maintenance: bool,
    pub wind: Wind,
    pub issues: Vec<Issue, MAX_ISSUES>,
    pub issues_dropped: u8,
}

impl MetarReport {
    /// The station as text ("" when unreadable).
    pub fn station_str(&self) -> &str {
        match &self.station {
            Some(s) => core::str::from_utf8(s).unwrap_or(""),
            None => "",
        }
    }

    fn issue(&mut self, kind: IssueKind, at: usize) {
        if self.issues.push(Issue { kind, at }).is_err() {
            self.issues_dropped = self.issues_dropped.saturating_add(1);
        }
    }

    /// Direction (from, degrees true) and speed (m/s) usable for the TrajAir wind: `Some`
    /// for a reported direction or calm, `None` for variable or missing wind, which TrajAir
    /// replaces by the previous wind.
    pub fn trajair_wind_input(&self) -> Option<(f64, f64)> {
        match self.wind {
            Wind::Calm { .. } => Some((0.0, 0.0)),
            Wind::Reported { direction_deg: Some(d), speed, unit, .. } => {
                Some((f64::from(d), unit.to_mps(f64::from(speed))))
            }
            Wind::Reported { direction_deg: None, speed: 0, .. } => Some((0.0, 0.0)),
            _ => None,
        }
    }
}

/// Parses one report. Leading `METAR`/`SPECI`, `COR`/`AUTO` anywhere before the wind,
/// a trailing `=` and surrounding whitespace are accepted.
pub fn parse(input: &[u8]) -> MetarReport {
    let mut report = MetarReport {
        report_type: ReportType::Metar,
        station: None,
        time: None,
        auto: false,
        correction: false,
        nil: false,
        maintenance: false,
        wind: Wind::NotReported,
        issues: Vec::new(),
        issues_dropped: 0,
    };
    let mut expect = Expect::Station;
    let mut any_token = false;
    for (at, raw) in Tokens::new(input) {
        let token = strip_end_marker(raw);
        if token.is_empty() {
            continue;
        }
        if !token.iter().all(|b| b.is_ascii_graphic()) {
            report.issue(IssueKind::NotAscii, at);
            continue;
        }
        any_token = true;
        if token == b"$" {
            report.maintenance = true;
            continue;
        }
        if expect == Expect::Rest {
            continue;
        }
        match token {
            b"METAR" if expect == Expect::Station => continue,
            b"SPECI" if expect == Expect::Station => {
                report.report_type = ReportType::Speci;
                continue;
            }
            b"COR" if expect != Expect::VariableSector => {
                report.correction = true;
                continue;
            }
            b"AUTO" if expect != Expect::Station && expect != Expect::VariableSector => {
                report.auto = true;
                continue;
            }
            b"NIL" if expect != Expect::Station => {
                report.nil = true;
                expect = Expect::Rest;
                continue;
            }
            _ => {}
        }
        match expect {
            Expect::Station => {
                if let Some(station) = parse_station(token) {
                    report.station = Some(station);
                } else {
                    report.issue(IssueKind::BadStation, at);
                }
                expect = Expect::Time;
            }
            Expect::Time => {
                match parse_time(token) {
                    TimeToken::Valid(t) => report.time = Some(t),
                    TimeToken::Invalid => report.issue(IssueKind::BadTime, at),
                    TimeToken::NotTime => {
                        report.issue(IssueKind::MissingTime, at);
                        // The token may well be the wind: try it as such.
                        expect = take_wind(&mut report, token, at);
                        continue;
                    }
                }
                expect = Expect::Wind;
            }
            Expect::Wind => expect = take_wind(&mut report, token, at),
            Expect::VariableSector => {
                match parse_variable_sector(token) {
                    SectorToken::Valid(from, to) => {
                        if let Wind::Reported { variable_from_to, .. } = &mut report.wind {
                            *variable_from_to = Some((from, to));
                        }
                    }
                    SectorToken::Invalid => report.issue(IssueKind::BadVariableSector, at),
                    SectorToken::NotSector => {}
                }
                expect = Expect::Rest;
            }
            Expect::Rest => {}
        }
    }
    if !any_token {
        report.issue(IssueKind::Empty, 0);
    } else if !report.nil {
        if report.station.is_none() && !report.issues.iter().any(|i| i.kind == IssueKind::BadStation) {
            report.issue(IssueKind::BadStation, input.len());
        }
        if report.time.is_none()
            && !report
                .issues
                .iter()
                .any(|i| matches!(i.kind, IssueKind::BadTime | IssueKind::MissingTime))
        {
            report.issue(IssueKind::MissingTime, input.len());
        }
        if report.wind == Wind::NotReported
            && !report
                .issues
                .iter()
                .any(|i| matches!(i.kind, IssueKind::BadWind | IssueKind::MissingWind))
        {
            report.issue(IssueKind::MissingWind, input.len());
        }
    }
    report
}

/// Where the parser is in the report.
#[derive(PartialEq)]
enum Expect {
    Station,
    Time,
    Wind,
    VariableSector,
    Rest,
}

fn take_wind(report: &mut MetarReport, token: &[u8], at: usize) -> Expect {
    match parse_wind(token) {
        WindToken::Valid(w) => {
            report.wind = w;
            Expect::VariableSector
        }
        WindToken::Invalid => {
            report.issue(IssueKind::BadWind, at);
            Expect::Rest
        }
        WindToken::NotWind => {
            report.issue(IssueKind::MissingWind, at);
            Expect::Rest
        }
    }
}

/// Splits on ASCII whitespace, yielding (byte offset, token).
struct Tokens<'a> {
    input: &'a [u8],
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn new(input: &'a [u8]) -> Self {
        Self { input, pos: 0 }
    }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = (usize, &'a [u8]);
    fn next(&mut self) -> Option<Self::Item> {
        let rest = self.input.get(self.pos..)?;
        let start = self.pos + rest.iter().position(|b| !b.is_ascii_whitespace())?;
        let tail = self.input.get(start..)?;
        let len = tail.iter().position(|b| b.is_ascii_whitespace()).unwrap_or(tail.len());
        self.pos = start + len;
        Some((start, tail.get(..len)?))
    }
}

fn strip_end_marker(token: &[u8]) -> &[u8] {
    let mut t = token;
    while let Some((b'=', head)) = t.split_last() {
        t = head;
    }
    t
}

fn parse_station(token: &[u8]) -> Option<[u8; 4]> {
    match token {
        [a, b, c, d] if a.is_ascii_uppercase() && [b, c, d].iter().all(|x| x.is_ascii_uppercase() || x.is_ascii_digit()) => {
            Some([*a, *b, *c, *d])
        }
        _ => None,
    }
}

enum TimeToken {
    Valid(ObservationTime),
    Invalid,
    NotTime,
}

fn parse_time(token: &[u8]) -> TimeToken {
    let [d1, d2, h1, h2, m1, m2, b'Z'] = token else { return TimeToken::NotTime };
    let digits = [*d1, *d2, *h1, *h2, *m1, *m2];
    if !digits.iter().all(u8::is_ascii_digit) {
        return TimeToken::NotTime;
    }
    let two = |a: u8, b: u8| (a - b'0') * 10 + (b - b'0');
    let t = ObservationTime { day: two(*d1, *d2), hour: two(*h1, *h2), minute: two(*m1, *m2) };
    if (1..=31).contains(&t.day) && t.hour <= 23 && t.minute <= 59 {
        TimeToken::Valid(t)
    } else {
        TimeToken::Invalid
    }
}

enum WindToken {
    Valid(Wind),
    Invalid,
    NotWind,
}

/// `dddff[f][Gff[f]]UNIT`, ddd in digits, `VRB` or `///`, ff digits or `//`.
fn parse_wind(token: &[u8]) -> WindToken {
    let (body, unit) = if let Some(b) = token.strip_suffix(b"KT") {
        (b, SpeedUnit::Knots)
    } else if let Some(b) = token.strip_suffix(b"MPS") {
        (b, SpeedUnit::MetresPerSecond)
    } else if let Some(b) = token.strip_suffix(b"KMH") {
        (b, SpeedUnit::KilometresPerHour)
    } else {
        return WindToken::NotWind;
    };
    let Some((dir, rest)) = body.split_at_checked(3) else { return WindToken::Invalid };
    let (speed, gust) = match rest.iter().position(|&b| b == b'G') {
        Some(g) => (rest.get(..g).unwrap_or(&[]), Some(rest.get(g + 1..).unwrap_or(&[]))),
        None => (rest, None),
    };
    if !(2..=3).contains(&speed.len()) {
        return WindToken::Invalid;
    }
    let slashed = |s: &[u8]| !s.is_empty() && s.iter().all(|&b| b == b'/');
    let direction: Option<Option<u16>> = if dir == b"VRB" {
        Some(None)
    } else if slashed(dir) {
        None
    } else {
        match digits_value(dir) {
            Some(d) if d <= 360 => Some(Some(d)),
            _ => return WindToken::Invalid,
        }
    };
    let gust_value = match gust {
        None => None,
        Some(g) if slashed(g) => None,
        Some(g) if (2..=3).contains(&g.len()) => match digits_value(g) {
            Some(v) => Some(v),
            None => return WindToken::Invalid,
        },
        Some(_) => return WindToken::Invalid,
    };
    if slashed(speed) {
        return WindToken::Valid(Wind::Missing { unit });
    }
    let Some(speed_value) = digits_value(speed) else { return WindToken::Invalid };
    match direction {
        // `///00KT`: no direction, but the speed says calm.
        None if speed_value == 0 => WindToken::Valid(Wind::Calm { unit }),
        None => WindToken::Valid(Wind::Missing { unit }),
        Some(d) if speed_value == 0 && d.unwrap_or(0) == 0 && gust_value.is_none() => {
            WindToken::Valid(Wind::Calm { unit })
        }
        Some(direction_deg) => WindToken::Valid(Wind::Reported {
            direction_deg,
            speed: speed_value,
            gust: gust_value,
            unit,
            variable_from_to: None,
        }),
    }
}

enum SectorToken {
    Valid(u16, u16),
    Invalid,
    NotSector,
}

fn parse_variable_sector(token: &[u8]) -> SectorToken {
    let [a, b, c, b'V', d, e, f] = token else { return SectorToken::NotSector };
    match (digits_value(&[*a, *b, *c]), digits_value(&[*d, *e, *f])) {
        (Some(from), Some(to)) if from <= 360 && to <= 360 => SectorToken::Valid(from, to),
        (Some(_), Some(_)) => SectorToken::Invalid,
        _ => SectorToken::NotSector,
    }
}

/// The value of 1..=4 ASCII digits.
fn digits_value(s: &[u8]) -> Option<u16> {
    if s.is_empty() || s.len() > 4 || !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    Some(s.iter().fold(0u16, |acc, &b| acc * 10 + u16::from(b - b'0')))
}

/// Wind (from `direction_from_deg`, `speed_mps`) as the air-mass velocity in a runway frame
/// whose +x points to true bearing `x_bearing_deg`: `(-V cos(d - psi), V sin(d - psi))`.
pub fn wind_runway_frame(direction_from_deg: f64, speed_mps: f64, x_bearing_deg: f64) -> (f64, f64) {
    let a = (direction_from_deg - x_bearing_deg).to_radians();
    (-speed_mps * libm::cos(a), speed_mps * libm::sin(a))
}

/// One report's contribution to the wind history: its time and its usable wind (None when
/// TrajAir would reuse the previous wind).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindObservation {
    pub time_s: f64,
    /// Runway-frame (wind_x, wind_y) m/s, or None for variable/missing wind.
    pub wind: Option<(f64, f64)>,
}

impl WindObservation {
    pub fn from_report(time_s: f64, report: &MetarReport, x_bearing_deg: f64) -> Self {
        let wind = report
            .trajair_wind_input()
            .map(|(d, v)| wind_runway_frame(d, v, x_bearing_deg));
        Self { time_s, wind }
    }
}

/// The last `N` reports and TrajAir's wind lookup: the nearest report in time (the first of
/// two equally near, like pandas `idxmin`), falling back to the previous wind given out.
#[derive(Clone, Debug)]
pub struct WindHistory<const N: usize> {
    reports: heapless::Deque<WindObservation, N>,
    previous: (f64, f64),
}

impl<const N: usize> Default for WindHistory<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> WindHistory<N> {
    pub fn new() -> Self {
        Self { reports: heapless::Deque::new(), previous: (0.0, 0.0) }
    }

    /// Adds a report, evicting the oldest when full. Reports are kept in time order; one
    /// older than the newest kept is inserted in place.
    pub fn push(&mut self, obs: WindObservation) {
        if !obs.time_s.is_finite() {
            return;
        }
        if self.reports.is_full() {
            self.reports.pop_front();
        }
        // Insert in order: pop the newer ones off the back, then put them back.
        let mut newer: Vec<WindObservation, N> = Vec::new();
        while let Some(last) = self.reports.back() {
            if last.time_s > obs.time_s {
                if let Some(x) = self.reports.pop_back() {
                    let _ = newer.push(x);
                }
            } else {
                break;
            }
        }
        let _ = self.reports.push_back(obs);
        while let Some(x) = newer.pop() {
            let _ = self.reports.push_back(x);
        }
    }

    pub fn len(&self) -> usize {
        self.reports.len()
    }

    pub fn is_empty(&self) -> bool {
        self.reports.is_empty()
    }

    /// The report nearest to `time_s` (first of equals), if any.
    pub fn nearest(&self, time_s: f64) -> Option<&WindObservation> {
        let mut best: Option<&WindObservation> = None;
        for r in self.reports.iter() {
            let better = match best {
                None => true,
                Some(b) => libm::fabs(r.time_s - time_s) < libm::fabs(b.time_s - time_s),
            };
            if better {
                best = Some(r);
            }
        }
        best
    }

    /// TrajAir's wind for a 1 Hz row at `time_s`: the nearest report's wind, or the wind
    /// last returned when that report has none (zero before any).
    pub fn wind_at(&mut self, time_s: f64) -> (f64, f64) {
        if let Some(w) = self.nearest(time_s).and_then(|r| r.wind) {
            self.previous = w;
        }
        self.previous
    }
}

impl ObservationTime {
    /// Unix time of this observation, taking year and month from `reference_unix_s` (the
    /// receive time): the latest matching day-of-month not more than one day after it.
    pub fn resolve_unix(&self, reference_unix_s: i64) -> Option<i64> {
        let ref_days = reference_unix_s.div_euclid(86_400);
        let (y, m, _) = civil_from_days(ref_days);
        let next = if m == 12 { (y + 1, 1) } else { (y, m + 1) };
        let candidates = [next, (y, m), previous_month(y, m)];
        let tod = i64::from(self.hour) * 3600 + i64::from(self.minute) * 60;
        for (cy, cm) in candidates {
            if u32::from(self.day) > days_in_month(cy, cm) {
                continue;
            }
            let t = days_from_civil(cy, cm, u32::from(self.day)) * 86_400 + tod;
            if t <= reference_unix_s + 86_400 {
                return Some(t);
            }
        }
        None
    }
}

fn previous_month(y: i64, m: u32) -> (i64, u32) {
    if m == 1 {
        (y - 1, 12)
    } else {
        (y, m - 1)
    }
}

fn days_in_month(y: i64, m: u32) -> u32 {
    match m {
        4 | 6 | 9 | 11 => 30,
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        _ => 31,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
pub fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(m);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The inverse of [`days_from_civil`].
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}
