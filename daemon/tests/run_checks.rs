//! `trajaird run` refuses what it cannot run before it touches anything: a model file that
//! is too large (a sparse 1 GB file is not read), not a model (magic), or the wrong layout
//! leaves no database behind, and `--check-config` says so too; small flags as `--help`
//! says them (`--status-file ""`, `eval --stride 0`).
use std::path::PathBuf;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_trajaird");

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("run-checks-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(BIN).args(args).env_remove("RUST_BACKTRACE").env_remove("RUST_LIB_BACKTRACE").output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn refused_before_the_database(model: &std::path::Path, dir: &std::path::Path, expect: &str) {
    let db = dir.join("trajaird.sqlite");
    let (db_s, model_s) = (db.display().to_string(), model.display().to_string());
    let (ok, _, err) = run(&["run", "--device", "/nonexistent/dongle", "--db", &db_s, "--model", &model_s, "--no-metar", "--no-window", "--no-clock-sync-wait", "--status-file", ""]);
    assert!(!ok, "started with {model_s}");
    assert!(err.contains(expect), "{err}");
    assert!(!db.exists(), "the database was created before the model was checked");
    let (ok, _, err) = run(&["run", "--device", "/nonexistent/dongle", "--db", &db_s, "--model", &model_s, "--check-config"]);
    assert!(!ok && err.contains(expect), "--check-config passed a bad model: {err}");
}

#[test]
fn a_huge_sparse_file_is_refused_unread() {
    let dir = scratch("huge");
    let model = dir.join("huge.tjq8");
    let f = std::fs::File::create(&model).unwrap();
    f.set_len(1 << 30).unwrap();
    refused_before_the_database(&model, &dir, "more than any model file");
}

#[test]
fn a_file_that_is_not_a_model_is_refused() {
    let dir = scratch("magic");
    let model = dir.join("not-a-model.tjq8");
    std::fs::write(&model, vec![0x5au8; 4096]).unwrap();
    refused_before_the_database(&model, &dir, "model");
    // A real model with one byte changed fails its CRC.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut bytes = std::fs::read(root.join("models/test/tiny.tjq8")).unwrap();
    bytes[200] ^= 0x40;
    let damaged = dir.join("damaged.tjq8");
    std::fs::write(&damaged, bytes).unwrap();
    refused_before_the_database(&damaged, &dir, "model");
    let (ok, _, err) = run(&["run", "--device", "/nonexistent/dongle", "--model", "/nonexistent/model.tjq8", "--check-config"]);
    assert!(!ok && err.contains("/nonexistent/model.tjq8"), "{err}");
}

#[test]
fn check_config_loads_the_model_and_takes_an_empty_status_file() {
    let (ok, out, err) = run(&["run", "--device", "/dev/ttyUSB0", "--status-file", "", "--check-config"]);
    assert!(ok, "{err}");
    assert!(out.contains("file: None"), "--status-file \"\" means none: {out}");
    assert!(out.contains(&format!("model: {} (5 samples per prediction)", trajaird::predict::model::DEFAULT_MODEL_ID)), "{out}");
}

#[test]
fn eval_refuses_a_zero_stride() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let model = root.join(trajaird::predict::model::DEFAULT_MODEL_ID).display().to_string();
    let data = root.join("tests/captures").display().to_string();
    let (ok, _, err) = run(&["eval", "--model", &model, "--data", &data, "--stride", "0"]);
    assert!(!ok);
    assert!(err.contains("at least 1"), "{err}");
}
