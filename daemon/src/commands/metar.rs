//! `trajaird metar`: parse one METAR report and print its fields and its wind in the TrajAir
//! runway frame as JSON (one object on stdout). Parsing is `trajair_core::metar`.
use serde_json::{json, Value};
use trajair_core::frame::RunwayFrame;
use trajair_core::metar::{self, IssueKind, ReportType, SpeedUnit, Wind};

#[derive(clap::Args)]
pub struct Args {
    /// The report, e.g. 'KBTP 131753Z AUTO 26012KT 10SM CLR 04/M03 A3012 RMK AO2'.
    pub report: String,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(&report_json(&args.report, &RunwayFrame::kbtp()))?);
    Ok(())
}

fn unit_name(u: SpeedUnit) -> &'static str {
    match u {
        SpeedUnit::Knots => "KT",
        SpeedUnit::MetresPerSecond => "MPS",
        SpeedUnit::KilometresPerHour => "KMH",
    }
}

fn issue_name(k: IssueKind) -> &'static str {
    match k {
        IssueKind::Empty => "empty",
        IssueKind::NotAscii => "not_ascii",
        IssueKind::BadStation => "bad_station",
        IssueKind::MissingTime => "missing_time",
        IssueKind::BadTime => "bad_time",
        IssueKind::MissingWind => "missing_wind",
        IssueKind::BadWind => "bad_wind",
        IssueKind::BadVariableSector => "bad_variable_sector",
    }
}

/// The JSON object for one report (public to the crate for the tests).
pub fn report_json(raw: &str, frame: &RunwayFrame) -> Value {
    let r = metar::parse(raw.as_bytes());
    let wind = match r.wind {
        Wind::NotReported => json!({"state": "not_reported"}),
        Wind::Missing { unit } => json!({"state": "missing", "unit": unit_name(unit)}),
        Wind::Calm { unit } => json!({"state": "calm", "unit": unit_name(unit), "speed": 0}),
        Wind::Reported { direction_deg, speed, gust, unit, variable_from_to } => json!({
            "state": "reported",
            "direction_deg": direction_deg.map_or(json!("VRB"), |d| json!(d)),
            "speed": speed,
            "gust": gust,
            "unit": unit_name(unit),
            "variable_from_deg": variable_from_to.map(|v| v.0),
            "variable_to_deg": variable_from_to.map(|v| v.1),
        }),
    };
    let runway = r.trajair_wind_input().map(|(d, v)| {
        let (wx, wy) = metar::wind_runway_frame(d, v, frame.x_bearing_deg());
        json!({"wind_x": wx, "wind_y": wy, "speed_mps": v, "from_deg": d})
    });
    json!({
        "raw": raw,
        "type": match r.report_type { ReportType::Metar => "METAR", ReportType::Speci => "SPECI" },
        "station": if r.station.is_some() { json!(r.station_str()) } else { Value::Null },
        "day": r.time.map(|t| t.day),
        "hour": r.time.map(|t| t.hour),
        "minute": r.time.map(|t| t.minute),
        "auto": r.auto,
        "correction": r.correction,
        "nil": r.nil,
        "maintenance": r.maintenance,
        "wind": wind,
        // null when TrajAir would reuse the previous wind (variable or missing).
        "runway_wind": runway,
        "x_bearing_deg": frame.x_bearing_deg(),
        "unparsed": r.issues.iter().map(|i| json!({"issue": issue_name(i.kind), "at": i.at})).collect::<Vec<_>>(),
        "unparsed_dropped": r.issues_dropped,
    })
}
