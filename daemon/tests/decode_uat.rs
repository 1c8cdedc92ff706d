//! `trajaird decode --format uat`: the dump978 sample (`../shared/captures/uat`) and the two
//! reference decodes of `captures/README.md` (legacy uat2text), field by field.
mod decode_support;

use std::process::Command;

use decode_support::decode_stdin;
use serde_json::Value;

const SAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/captures/uat/dump978-sample.txt");

#[test]
#[ignore = "needs ../shared"]
fn sample_downlinks_decoded_uplinks_counted() {
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(["decode", "--format", "uat", SAMPLE]).output().unwrap();
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let summary = &lines.last().unwrap()["summary"];
    assert_eq!(summary["uat_downlinks"], 439);
    assert_eq!(summary["uat_uplinks"], 704);
    assert_eq!(summary["uat_errors"], 0);
    assert_eq!(summary["frames"]["uat_downlink"], 439);
    assert_eq!(summary["frames"]["uat_uplink"], 704);
    assert_eq!(summary["aircraft"], 23, "23 distinct addresses in the sample");
    let messages: Vec<&Value> = lines.iter().filter(|v| v.get("hex").is_some()).collect();
    assert_eq!(messages.len(), 439);
    let positioned = messages.iter().filter(|v| v.get("lat").is_some()).count();
    assert!(positioned > 400, "{positioned}");
}

#[test]
#[ignore = "needs ../shared"]
fn receiver_range_rejects_the_sample_outliers() {
    // With the receiver (SF Bay Area) known, every position the tracker accepts lies within
    // its range; the sample's few bogus positions (e.g. ed7233 at 3.9 N 56.7 E, rs=7) are
    // printed as decoded but flagged `fix_rejected`.
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["decode", "--format", "uat", "--ref", "37.45,-122.09", SAMPLE])
        .output()
        .unwrap();
    assert!(out.status.success());
    let lines: Vec<Value> = String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let mut outliers = 0;
    for v in lines.iter().filter(|v| v.get("lat").is_some()) {
        let (lat, lon) = (v["lat"].as_f64().unwrap(), v["lon"].as_f64().unwrap());
        if !((34.0..41.0).contains(&lat) && (-126.0..-118.0).contains(&lon)) {
            assert_eq!(v["fix_rejected"], true, "{v}");
            outliers += 1;
        }
    }
    assert!(outliers >= 1, "the sample has at least one bogus position");
    let summary = &lines.last().unwrap()["summary"];
    assert!(summary["tracker"]["out_of_range"].as_u64().unwrap() >= outliers);
}

#[test]
fn reference_decodes_field_by_field() {
    let lines = decode_stdin(
        "uat",
        b"-00A042FF27EEAD8BF52059C9079A0C40EF00;\n-08A042FF27EF018BF51C59C9079A0C40EB1019073F5D440B8EA5E280005F30000000;\n",
    );
    assert_eq!(lines.len(), 3);
    let basic = &lines[0];
    assert_eq!(basic["hex"], "a042ff");
    assert_eq!(basic["type"], "adsb_icao");
    assert_eq!(basic["nic"], 9);
    assert!((basic["lat"].as_f64().unwrap() - 28.0774).abs() < 5e-5, "{basic}");
    assert!((basic["lon"].as_f64().unwrap() - -81.5924).abs() < 5e-5, "{basic}");
    assert_eq!(basic["alt_baro"], 34875);
    assert_eq!(basic["ns_vel"], 485);
    assert_eq!(basic["ew_vel"], -23);
    assert_eq!(basic["baro_rate"], 832);
    let long = &lines[1];
    assert_eq!(long["flight"], "N116FE");
    assert_eq!(long["category"], "A2", "uat2text: Medium Wake 7000-34000 kg");
    assert_eq!(long["uat_version"], 2);
    assert_eq!(long["sil"], 3);
    assert_eq!(long["nac_p"], 10);
    assert_eq!(long["nac_v"], 2);
    assert_eq!(long["nic_baro"], 1);
    assert_eq!(long["alt_geom"], 37050, "secondary altitude, geometric");
    let summary = &lines[2]["summary"];
    assert_eq!(summary["uat_downlinks"], 2);
    // Legacy uat2text lines carry no time: each is stamped when read, so whether the second
    // position of the same aircraft passes readsb's speed check depends on the gap between
    // the two reads. The first always counts; the second may.
    let positions = summary["positions"].as_u64();
    assert!(matches!(positions, Some(1 | 2)), "{summary}");
}
