//! `trajaird alerts-eval` end to end on hand-built scenes (`fixtures/alerts/`, made by
//! `fixtures/alerts_scenes.py`), where what each method must report follows from the
//! construction; and (with ../shared) a sanity run over 7days1 test.
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/alerts")
}

fn alerts_eval(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trajaird")).arg("alerts-eval").args(args).output().unwrap()
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = alerts_eval(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// 1.txt: A and B pass 50 m apart at frame 140, head-on at 100 m/s closing; well-clear
/// (457.2 m) is lost from frame 136 (400 m along-track, 403 m apart; at 135 it is 502 m),
/// NMAC (152.4 m) from 139. 2.txt: D and E head for the same pass but E turns away at
/// frame 90. Windows at stride 1 have presents 10..=159.
///
/// Constant velocity is exact on straight lines, so `cv_cpa` sees the loss 136 - t s ahead
/// at present t: advisory (within 120 s) up at 16, 120 s of warning; caution (60 s) at 76,
/// 60 s; warning (NMAC within 30 s, 139 - t) at 109, 30 s. On D-E it raises advisory at 16
/// and caution at 76 as well (E's turn is in the future), both false; the warning would
/// come at 109, after the turn, and does not. `present` raises only once the pair is
/// inside, at 136 (139 for NMAC): late, never a detection, not false.
#[test]
fn constructed_conflicts_score_as_their_geometry_says() {
    let dir = fixtures();
    let v = json(&["--model", "default", "--data", dir.to_str().unwrap(), "--threads", "1"]);
    for key in ["events", "flight_hours", "levels"] {
        assert!(v.get(key).is_some(), "{key} missing: {v}");
    }
    assert_eq!(v["events"], 1, "{v}");
    assert_eq!(v["files"], 2);
    assert_eq!(v["windows"], 2 * (280 - 130));
    // 4 aircraft x 280 s
    assert!((f(&v["flight_hours"]) - 4.0 * 280.0 / 3600.0).abs() < 1e-12);
    let per_hour = |n: f64| n / (4.0 * 280.0 / 3600.0);
    let levels = &v["levels"];
    for (level, warning, false_cv) in [("advisory", 120.0, 1.0), ("caution", 60.0, 1.0), ("warning", 30.0, 0.0)] {
        let l = &levels[level];
        assert_eq!(l["events"], 1, "{level}: {l}");
        for m in ["model", "cv_cpa", "present"] {
            for key in ["recall", "median_warning_s", "false_alerts_per_hour"] {
                assert!(l[m].get(key).is_some(), "{level}.{m}.{key} missing");
            }
        }
        let cv = &l["cv_cpa"];
        assert_eq!(f(&cv["recall"]), 1.0, "{level}: {cv}");
        assert_eq!(f(&cv["median_warning_s"]), warning, "{level}: {cv}");
        assert!((f(&cv["false_alerts_per_hour"]) - per_hour(false_cv)).abs() < 1e-9, "{level}: {cv}");
        assert_eq!(cv["alerts"], 1 + false_cv as u64);
        let now = &l["present"];
        assert_eq!(f(&now["recall"]), 0.0, "{level}: {now}");
        assert!(now["median_warning_s"].is_null());
        assert_eq!(now["late"], 1);
        assert_eq!(now["alerts"], 1);
        assert_eq!(f(&now["false_alerts_per_hour"]), 0.0);
        // the model sees the same straight head-on approach: it must see this conflict
        // coming too, with some warning
        let m = &l["model"];
        assert_eq!(f(&m["recall"]), 1.0, "{level}: {m}");
        assert!(f(&m["median_warning_s"]) > 0.0 && f(&m["median_warning_s"]) <= 120.0, "{level}: {m}");
    }
    // Per pair, at most two alerts per level: the real conflict (1.txt) is detected at
    // every level; the turn-away pair (2.txt) is a false alarm whichever is raised. More
    // would be an alert flapping. (m4-all raised one per pair and level. The default edge-a
    // raises two advisories on A-B: its share of conflicting futures falls to 0 for longer
    // than the 10 s hold once during the approach; with a 20 s hold it is one alert. The
    // README's alerts section gives the figures.)
    for (file, most) in [("1.txt", 2), ("2.txt", 2)] {
        let v = json(&["--model", "default", "--data", dir.join(file).to_str().unwrap(), "--threads", "1"]);
        for level in ["advisory", "caution", "warning"] {
            let m = &v["levels"][level]["model"];
            let alerts = m["alerts"].as_u64().unwrap();
            assert!(alerts <= most, "{file} {level}: {m}");
            if file == "1.txt" {
                assert_eq!((m["detected"].as_u64().unwrap(), m["false_alerts"].as_u64().unwrap()), (1, 0), "{file} {level}: {m}");
            }
        }
    }
}

#[test]
fn coarser_stride_keeps_the_event_and_bad_arguments_are_refused() {
    let dir = fixtures();
    let d = dir.to_str().unwrap();
    // stride 10: presents 10, 20, ..., 150; cv's advisory now rises at 20 (116 s warning)
    let v = json(&["--model", "default", "--data", d, "--stride", "10", "--threads", "1"]);
    assert_eq!(v["events"], 1);
    assert_eq!(f(&v["levels"]["advisory"]["cv_cpa"]["median_warning_s"]), 116.0);
    for (args, says) in [
        (vec!["--model", "default", "--data", d, "--stride", "0"], "at least 1"),
        (vec!["--model", "default", "--data", "/nonexistent-dir"], "/nonexistent-dir"),
        (vec!["--model", "/nonexistent-model", "--data", d], "nonexistent-model"),
    ] {
        let out = alerts_eval(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // levels from a file: a bad one is refused by name
    let tmp = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("alerts-levels.json");
    std::fs::write(&tmp, r#"{"levels": [{"name": "x", "min_probability": 1.5, "max_time_to_loss_s": 60, "volume": {"horizontal_m": 100, "vertical_m": 30}}]}"#).unwrap();
    let out = alerts_eval(&["--model", "default", "--data", d, "--levels", tmp.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"x\""), "{}", String::from_utf8_lossy(&out.stderr));
    // and a good one is used: one level, NMAC within 30 s at any probability
    std::fs::write(&tmp, r#"{"levels": [{"name": "close", "min_probability": 0.01, "max_time_to_loss_s": 30, "volume": {"horizontal_m": 152.4, "vertical_m": 30.48}}]}"#).unwrap();
    let v = json(&["--model", "default", "--data", d, "--levels", tmp.to_str().unwrap()]);
    let _ = std::fs::remove_file(&tmp);
    let levels = v["levels"].as_object().unwrap();
    assert_eq!(levels.keys().collect::<Vec<_>>(), ["close"]);
    assert_eq!(f(&levels["close"]["cv_cpa"]["median_warning_s"]), 30.0);
}

#[test]
fn calibration_table_counts_every_tick_outside_well_clear() {
    let d = fixtures();
    let v = json(&["--model", "default", "--data", d.to_str().unwrap(), "--calibrate"]);
    let rows = v["reliability"].as_array().unwrap();
    assert_eq!(rows.len(), 10);
    let ticks: u64 = rows.iter().map(|r| r["ticks"].as_u64().unwrap()).sum();
    // 2 pairs x 150 presents, less A-B's 9 presents inside (136..=144)
    assert_eq!(ticks, 300 - 9);
    let cv = v["cv_cpa"].as_array().unwrap();
    assert_eq!(cv[0]["ticks"].as_u64().unwrap() + cv[1]["ticks"].as_u64().unwrap(), ticks);
    // cv says "loss" at A-B presents 16..=135 (all true: the loss comes within 120 s)
    // and at D-E presents 16..=90 (all false)
    assert_eq!(cv[1]["ticks"], 120 + 75);
    assert!((f(&cv[1]["observed"]) - 120.0 / 195.0).abs() < 1e-12);
}

#[test]
#[ignore = "needs ../shared"]
fn shared_7days1_test_is_sane() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/trajair/7days1/test");
    let v = json(&["--model", "default", "--data", dir.to_str().unwrap(), "--stride", "30"]);
    assert!(v["events"].as_u64().unwrap() > 0, "{v}");
    assert!(f(&v["flight_hours"]) > 10.0, "{v}");
    for (name, l) in v["levels"].as_object().unwrap() {
        for m in ["model", "cv_cpa", "present"] {
            let r = &l[m];
            if !r["recall"].is_null() {
                let recall = f(&r["recall"]);
                assert!((0.0..=1.0).contains(&recall), "{name}.{m}: {r}");
            }
            assert!(f(&r["false_alerts_per_hour"]) >= 0.0);
            assert!(r["false_alerts"].as_u64().unwrap() <= r["alerts"].as_u64().unwrap());
        }
    }
    assert!(!v["levels"]["advisory"]["cv_cpa"]["recall"].is_null());
}

/// The per-level tables of --calibrate: by share of futures, over the ticks outside the
/// level's volume, each followed (or not) by a loss within the level's time; the isotonic
/// fit, gated by --min-losses; and the fitted levels read back by --levels apply to the
/// same ticks as the fit (their Brier score is the fit's).
#[test]
fn calibration_per_level_fits_gates_and_reads_back() {
    let d = fixtures();
    let files = [d.join("1.txt"), d.join("2.txt")];
    let by_file = ["--data", files[0].to_str().unwrap(), "--data", files[1].to_str().unwrap()];
    let v = json(&[&["--model", "default", "--calibrate", "--min-losses", "1"][..], &by_file[..]].concat());
    assert_eq!(v["files"], 2, "scene files are accepted as --data");
    assert_eq!(v["model_id"], trajaird::predict::model::DEFAULT_MODEL_ID);
    let levels = v["levels"].as_array().unwrap();
    let names: Vec<&str> = levels.iter().map(|l| l["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["advisory", "caution", "warning"]);
    let sum = |l: &serde_json::Value, key: &str| l["reliability"].as_array().unwrap().iter().map(|r| r[key].as_u64().unwrap()).sum::<u64>();
    // advisory (well-clear within 120 s): A-B's 150 presents less the 9 inside
    // (136..=144), of which 16..=135 lose it within 120 s; D-E 150 presents, never.
    assert_eq!((sum(&levels[0], "ticks"), sum(&levels[0], "losses")), (141 + 150, 120));
    // caution (well-clear within 60 s): presents 76..=135.
    assert_eq!((sum(&levels[1], "ticks"), sum(&levels[1], "losses")), (141 + 150, 60));
    for l in levels {
        assert_eq!(l["reliability"].as_array().unwrap().len(), 6, "shares 0/5 ..= 5/5");
        let points = l["fitted"]["points"].as_array().unwrap();
        let p: Vec<f64> = points.iter().map(|x| f(&x[1])).collect();
        assert!(p.windows(2).all(|w| w[0] <= w[1]), "{}: isotonic {p:?}", l["name"]);
        assert!(l["brier_fitted"].is_null() || f(&l["brier_fitted"]) <= f(&l["brier_share"]) + 1e-12, "{l}");
    }
    let fitted_levels = v["calibrated_levels"].clone();
    let advisory = &fitted_levels["levels"][0]["calibration"];
    assert_eq!(advisory["model_id"], trajaird::predict::model::DEFAULT_MODEL_ID, "{fitted_levels}");
    // Gated: no level of this fixture has 121 losses above share 0.
    let gated = json(&[&["--model", "default", "--calibrate", "--min-losses", "121"][..], &by_file[..]].concat());
    assert!(gated["calibrated_levels"]["levels"].as_array().unwrap().iter().all(|l| l.get("calibration").is_none()), "{gated}");
    // Read back as --levels: each calibrated level's own calibration scores as its fit did.
    let path = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajaird-calibrated-levels.json");
    std::fs::write(&path, fitted_levels.to_string()).unwrap();
    let back = json(&[&["--model", "default", "--calibrate", "--levels", path.to_str().unwrap()][..], &by_file[..]].concat());
    std::fs::remove_file(&path).unwrap();
    for (l, b) in levels.iter().zip(back["levels"].as_array().unwrap()) {
        if fitted_levels["levels"].as_array().unwrap().iter().any(|x| x["name"] == l["name"] && x.get("calibration").is_some()) {
            assert!((f(&b["brier_calibrated"]) - f(&l["brier_fitted"])).abs() < 1e-12, "{b}");
            let calibrated: Vec<f64> = b["reliability"].as_array().unwrap().iter().map(|r| f(&r["calibrated"])).collect();
            assert!(calibrated.windows(2).all(|w| w[0] <= w[1]));
        } else {
            assert!(b["brier_calibrated"].is_null());
        }
    }
    // A calibration for another model does not apply.
    let mut other = fitted_levels.clone();
    for l in other["levels"].as_array_mut().unwrap() {
        if let Some(c) = l.get_mut("calibration") {
            c["model_id"] = "some/other.tjq8".into();
        }
    }
    let path = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajaird-other-levels.json");
    std::fs::write(&path, other.to_string()).unwrap();
    let back = json(&[&["--model", "default", "--calibrate", "--levels", path.to_str().unwrap()][..], &by_file[..]].concat());
    std::fs::remove_file(&path).unwrap();
    assert!(back["levels"].as_array().unwrap().iter().all(|l| l["brier_calibrated"].is_null()));
}

/// --min-speed-mps: the fixtures' aircraft fly at 50 m/s, so a floor of 10 m/s leaves the
/// figures as they are and one of 60 m/s leaves out every tick and the loss.
#[test]
fn slow_pairs_are_left_out_above_the_speed_floor() {
    let d = fixtures();
    let run = |floor: &str| json(&["--model", "default", "--data", d.to_str().unwrap(), "--min-speed-mps", floor]);
    let (all, ten, sixty) = (json(&["--model", "default", "--data", d.to_str().unwrap()]), run("10"), run("60"));
    assert_eq!((all["events"].as_u64(), all["pair_ticks"].as_u64(), all["slow_pair_ticks"].as_u64()), (Some(1), Some(300), Some(0)));
    assert_eq!(ten["levels"], all["levels"], "nothing is slower than 10 m/s");
    assert_eq!((sixty["events"].as_u64(), sixty["pair_ticks"].as_u64(), sixty["slow_pair_ticks"].as_u64()), (Some(0), Some(0), Some(300)));
    assert_eq!(sixty["levels"]["warning"]["model"]["alerts"], 0);
}
