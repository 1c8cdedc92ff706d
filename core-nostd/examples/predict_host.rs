//! Host twin of the firmware `predict` harness: the same model file, scene and output
//! lines (`firmware/src/predict_scene.rs`, and the checksums of the 1/3/5/8-aircraft cost
//! scenes), for the bit-for-bit comparison in
//! `tests/ci.d/30-firmware-predict.sh`.
//!
//! `cargo run --release -p trajair-core --example predict_host -- models/test/tiny.tjq8`
#[allow(dead_code)] // conv_macs and friends are for the firmware
#[path = "../../firmware/src/predict_scene.rs"]
mod predict_scene;

use trajair_core::model::{Model, Scratch};

struct Stdout;

impl core::fmt::Write for Stdout {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        print!("{s}");
        Ok(())
    }
}

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: predict_host MODEL.tjq8");
        std::process::exit(2);
    };
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(1);
        }
    };
    let model = match Model::parse(&bytes) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(1);
        }
    };
    let mut scratch: Box<Scratch<3>> = Box::new(Scratch::new());
    let _ = predict_scene::run(&model, &mut scratch, &mut Stdout);
    let mut col = vec![0i16; 11 * 384];
    let mut acc = vec![0i32; 11 * 96];
    let ok = predict_scene::conv_prepare(&mut col, &mut acc).is_ok() && predict_scene::conv_run(&col, &mut acc).is_ok();
    println!("conv_checksum={} ok={}", predict_scene::conv_checksum(&acc), ok);
    // the receiver-sized scenes the firmware times (1, 3, 5, 8 aircraft): same checksums
    let mut scratch8: Box<Scratch<8>> = Box::new(Scratch::new());
    for n in [1usize, 3, 5, 8] {
        let agents = predict_scene::cost_scene(n);
        match predict_scene::predict_cost(&model, &mut scratch8, &agents[..n]) {
            Ok(h) => println!("cost_checksum agents={n} checksum={h:016x}"),
            Err(e) => println!("error={e}"),
        }
    }
}
