//! `trajaird eval` end to end: a small random model written in the documented format (by
//! the core's test exporter) on hand-made scene files, and (with ../shared) the paper's
//! window counts and constant-velocity figures (docs/reference/trajairnet.md 1.7).
#[allow(dead_code, clippy::all)]
#[path = "../../core-nostd/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("trajaird-eval-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_model(dir: &Path, modes: usize) -> PathBuf {
    let mut fam = common::Family::small();
    fam.modes = modes;
    let fm = common::FloatModel::random(fam, 31);
    let mut rng = common::Rng::new(5);
    let scenes: Vec<_> = [1usize, 3].iter().map(|&n| common::random_scene(&mut rng, n)).collect();
    for sc in &scenes {
        let (gi, go) = fm.encode(sc);
        fm.decode(sc, &gi, &go, &[0.5; 8]);
    }
    let p = dir.join("small.tjq8");
    std::fs::write(&p, common::Exporter::export(&fm, &scenes)).unwrap();
    p
}

fn eval(model: &Path, data: &Path, extra: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["eval", "--model"])
        .arg(model)
        .arg("--data")
        .arg(data)
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Two aircraft in straight lines: A over frames 0..150 (20 windows at stride 1), B over
/// frames 5..140 (5 windows: 5..=9), with a gap-free 1 Hz frame sequence, CRLF lines.
fn write_scene(dir: &Path) {
    let mut s = String::new();
    for f in 0..150 {
        let t = f as f64;
        s.push_str(&format!("{f} 100 {:.4} {:.4} 0.9 1.0 -2.0\r\n", 0.05 * t, 0.01 * t));
        if (5..140).contains(&f) {
            // B accelerates: CV error grows
            s.push_str(&format!("{f} 200 {:.5} 1.0 {:.5} 1.0 -2.0\r\n", 0.0001 * t * t, 0.6 + 0.001 * t));
        }
    }
    s.push_str("garbage line\r\n");
    std::fs::write(dir.join("1.txt"), s).unwrap();
}

#[test]
fn windows_metrics_and_determinism_on_a_hand_made_scene() {
    let dir = tmpdir("hand");
    let model = write_model(&dir, 0);
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    write_scene(&data);
    let r = eval(&model, &data, &["--threads", "1"]);
    assert_eq!(r["windows"], 20);
    assert_eq!(r["agent_windows"], 25);
    assert_eq!(r["samples"], 5);
    assert_eq!(r["bad_lines"], 1);
    // A is exactly constant velocity: windows 0..=4 and 10..=19 have CV error 0 for A;
    // windows 5..=9 average A (0) and B. So CV ADE = (sum over B's 5 windows of B's ADE / 2) / 20 > 0.
    let cv = r["cv_ade_km"].as_f64().unwrap();
    assert!(cv > 0.0 && cv < 1.0, "{cv}");
    // expected CV from the definition
    let mut want = 0.0;
    for w in 5..=9 {
        let pos = |f: usize| {
            let t = f as f64;
            [0.0001 * t * t, 1.0, 0.6 + 0.001 * t]
        };
        let (p0, p10) = (pos(w), pos(w + 10));
        let mut ade = 0.0;
        for k in 1..=12 {
            let target = pos(w + 10 + 10 * k);
            let cvp: Vec<f64> = (0..3).map(|d| p10[d] + k as f64 * (p10[d] - p0[d])).collect();
            ade += ((cvp[0] - target[0]).powi(2) + (cvp[1] - target[1]).powi(2) + (cvp[2] - target[2]).powi(2)).sqrt() / 12.0;
        }
        want += ade / 2.0;
    }
    want /= 20.0;
    assert!((cv - want).abs() < 1e-4, "{cv} vs {want}");
    // ASCENT's per-agent minimum cannot exceed the joint best-of-N
    assert!(r["agent_min_ade_km"].as_f64().unwrap() <= r["ade_km"].as_f64().unwrap() * 1.25 + 1e-9);
    // stride and thread count
    let r2 = eval(&model, &data, &["--threads", "2"]);
    assert_eq!(r["ade_km"], r2["ade_km"]);
    assert_eq!(r["fde_km"], r2["fde_km"]);
    let r3 = eval(&model, &data, &["--stride", "4"]);
    assert_eq!(r3["windows"], 5); // idx 0,4,8,12,16
    // more samples can only lower the best-of-N ADE (same seeds, a superset of z)
    let r10 = eval(&model, &data, &["--samples", "10"]);
    assert!(r10["ade_km"].as_f64().unwrap() <= r["ade_km"].as_f64().unwrap() + 1e-12);
    // modes model: samples = min(N, K)
    let modes = write_model(&dir, 3);
    let rm = eval(&modes, &data, &[]);
    assert_eq!(rm["samples"], 3);
}

#[test]
fn bad_model_file_is_a_clear_error() {
    let dir = tmpdir("bad");
    let p = dir.join("bad.tjq8");
    std::fs::write(&p, b"not a model at all, just some bytes to be read......................................................................................................").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(["eval", "--model"]).arg(&p).arg("--data").arg(&dir).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad magic"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// `eval --db` on files that are not a recorder database with predictions: clear errors.
#[test]
fn eval_db_on_a_database_without_predictions_is_a_clear_error() {
    let dir = tmpdir("db");
    let model = write_model(&dir, 0);
    let run = |db: &Path| {
        let out = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(["eval", "--model"]).arg(&model).arg("--db").arg(db).output().unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let missing = run(&dir.join("absent.sqlite"));
    assert!(missing.contains("absent.sqlite"), "{missing}");
    let old = dir.join("v1.sqlite");
    rusqlite::Connection::open(&old).unwrap().pragma_update(None, "user_version", 1).unwrap();
    let e = run(&old);
    assert!(e.contains("has no predictions"), "{e}");
    let text = dir.join("text.sqlite");
    std::fs::write(&text, b"just text, not SQLite").unwrap();
    let e = run(&text);
    assert!(e.contains("text.sqlite") || e.contains("not a database"), "{e}");
    // --data and --db together are refused by the argument parser.
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(["eval", "--model"]).arg(&model).arg("--db").arg(&old).arg("--data").arg(&dir).output().unwrap();
    assert!(!out.status.success());
}

#[test]
#[ignore = "needs ../shared"]
fn paper_window_counts_and_cv_baseline_on_shared_data() {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/trajair"));
    let dir = tmpdir("shared");
    let model = write_model(&dir, 0);
    // (split, windows, cv ade, cv fde) from docs/reference/trajairnet.md 1.7
    for (split, windows, agents, cv_ade, cv_fde) in [("7days1", 46_895, 71_095, 1.7867, 4.0753), ("7days2", 21_885, 29_163, 1.9002, 4.3173), ("7days3", 14_760, 19_162, 1.9155, 4.3122)] {
        let r = eval(&model, &shared.join(split).join("test"), &["--samples", "1"]);
        assert_eq!(r["windows"], windows, "{split}");
        assert_eq!(r["agent_windows"], agents, "{split}");
        assert!((r["cv_ade_km"].as_f64().unwrap() - cv_ade).abs() < 6e-5, "{split} {}", r["cv_ade_km"]);
        assert!((r["cv_fde_km"].as_f64().unwrap() - cv_fde).abs() < 6e-5, "{split} {}", r["cv_fde_km"]);
    }
}

/// `--model default` is the model compiled into trajaird: the same report as its file, and a
/// file named `default` in the working directory would win (a path is a path).
#[test]
fn model_default_is_the_compiled_in_model() {
    let dir = tmpdir("default");
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    write_scene(&data);
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(trajaird::predict::model::DEFAULT_MODEL_ID);
    let by_file = eval(&shipped, &data, &[]);
    let by_name = eval(Path::new("default"), &data, &[]);
    assert_eq!(by_file["windows"], 20);
    for key in ["ade_km", "fde_km", "agent_min_ade_km", "agent_min_fde_km", "samples"] {
        assert_eq!(by_file[key], by_name[key], "{key}");
    }
    // Another model gives other figures, so the equality above says something.
    let other = eval(&write_model(&dir, 0), &data, &[]);
    assert_ne!(other["ade_km"], by_file["ade_km"]);
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .current_dir(&dir)
        .args(["eval", "--model", "default", "--data"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(out.status.success());
    std::fs::write(dir.join("default"), b"not a model").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .current_dir(&dir)
        .args(["eval", "--model", "default", "--data"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(!out.status.success(), "the file named default is read");
}
