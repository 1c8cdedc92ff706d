//! Puts `memory.x` where cortex-m-rt's `link.x` looks for it, and the int8 model the
//! predict and receiver binaries carry in flash at `$OUT_DIR/model.tjq8`:
//! `TRAJAIR_FIRMWARE_MODEL` (a path; relative to firmware/) or models/edge-w5e-q2.tjq8, so CI
//! measures another model on the M4 (tests/ci.d/32-firmware-m4-all.sh) with the same code.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    let (model, name) = match env::var("TRAJAIR_FIRMWARE_MODEL") {
        Ok(path) => (path.clone(), path),
        Err(_) => ("../models/edge-w5e-q2.tjq8".to_string(), "models/edge-w5e-q2.tjq8".to_string()),
    };
    fs::copy(&model, out.join("model.tjq8")).unwrap_or_else(|e| panic!("TRAJAIR_FIRMWARE_MODEL {model}: {e}"));
    // the name the receiver's Boot message gives (the daemon stores predictions under it)
    println!("cargo:rustc-env=TRAJAIR_FIRMWARE_MODEL_NAME={name}");
    println!("cargo:rerun-if-env-changed=TRAJAIR_FIRMWARE_MODEL");
    println!("cargo:rerun-if-changed={model}");
    println!("cargo:rerun-if-changed=build.rs");
}
