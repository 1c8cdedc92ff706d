//! `trajaird metar` end to end: the binary prints the parsed fields and runway wind as JSON.
use std::process::Command;

fn run(report: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(["metar", report]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn prints_fields_and_runway_wind() {
    let v = run("SPECI KBTP 131812Z AUTO 27015G24KT 7SM -SHRA BKN030 OVC045 03/M01 A3010 RMK AO2=");
    assert_eq!(v["type"], "SPECI");
    assert_eq!(v["station"], "KBTP");
    assert_eq!((v["day"].as_u64(), v["hour"].as_u64(), v["minute"].as_u64()), (Some(13), Some(18), Some(12)));
    assert_eq!(v["auto"], true);
    assert_eq!(v["wind"]["direction_deg"], 270);
    assert_eq!(v["wind"]["gust"], 24);
    let v_mps = 15.0 * 0.51444;
    let a = (270.0f64 - 71.906).to_radians();
    let wx = v["runway_wind"]["wind_x"].as_f64().unwrap();
    let wy = v["runway_wind"]["wind_y"].as_f64().unwrap();
    assert!((wx + v_mps * a.cos()).abs() < 1e-3 && (wy - v_mps * a.sin()).abs() < 1e-3, "{wx} {wy}");
    assert!(v["unparsed"].as_array().unwrap().is_empty());
}

#[test]
fn variable_nil_and_garbage_are_explicit() {
    let v = run("KBTP 140153Z AUTO VRB03KT 10SM CLR");
    assert_eq!(v["wind"]["direction_deg"], "VRB");
    assert!(v["runway_wind"].is_null());
    let v = run("KBTP 161553Z NIL");
    assert_eq!(v["nil"], true);
    assert_eq!(v["wind"]["state"], "not_reported");
    let v = run("KBTP 131753Z 9010KT");
    assert_eq!(v["unparsed"][0]["issue"], "bad_wind");
    assert_eq!(v["unparsed"][0]["at"], 13);
}
