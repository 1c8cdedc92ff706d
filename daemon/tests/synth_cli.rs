//! `trajaird synth` argument and input errors are clear failures, never panics.
use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(args).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn bad_inputs_fail_with_a_reason() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajair-synth-cli");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "1 2 3 4 5 6 7\r\n1 x 3 4 5 6 7\r\n").unwrap();
    let out = dir.join("o.beast");
    let (ok, err) = run(&["synth", "--scene", bad.to_str().unwrap(), "--format", "beast", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("line 2") && !err.contains("panicked"), "{err}");
    let (ok, err) = run(&["synth", "--scene", "/nonexistent.txt", "--format", "avr", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("reading scene"), "{err}");
    let good = dir.join("good.txt");
    std::fs::write(&good, "10 10561439 0.5 0.1 0.3048 0.0 0.0\r\n11 10561439 0.52 0.1 0.3048 0.0 0.0\r\n").unwrap();
    let (ok, err) = run(&["synth", "--scene", good.to_str().unwrap(), "--format", "uat", "--out", out.to_str().unwrap(), "--drop", "1.5"]);
    assert!(!ok && err.contains("--drop"), "{err}");
    let (ok, err) = run(&["synth", "--scene", good.to_str().unwrap(), "--format", "uat", "--out", out.to_str().unwrap(), "--drop", "0.6", "--unrepairable", "0.6"]);
    assert!(!ok && err.contains("exceed"), "{err}");
    let empty = dir.join("empty.txt");
    std::fs::write(&empty, "").unwrap();
    let (ok, err) = run(&["synth", "--scene", empty.to_str().unwrap(), "--format", "gdl90", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("no rows"), "{err}");
    let (ok, err) = run(&["synth", "--scene", good.to_str().unwrap(), "--format", "gdl90", "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    // 2 rows: 2 heartbeats + 2 traffic reports.
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(format!("{}.json", out.display())).unwrap()).unwrap();
    assert_eq!(m["counts"]["generated"], 4);
}
