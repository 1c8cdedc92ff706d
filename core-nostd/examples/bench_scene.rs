//! Times one scene prediction (TCN + wind + GAT once, then `samples` decoder passes) of an
//! int8 model on given inputs, for `bench/inference_vs_pytorch.py` (which times the PyTorch
//! model on the same inputs in the same run). Prints one JSON line per scene (with the
//! multiply-accumulates of one prediction, for `bench/qemu_insn_count.py`).
//!
//! `cargo run --release -p trajair-core --features std --example bench_scene -- MODEL SCENES.json REPS [portable|avx2|avx-vnni|avx512-vnni|neon|neon-dot]`
//! SCENES.json: `[{"obs": [[[x,y,z] x11] per agent], "wind": [[[wx,wy] x11] per agent]}, ...]`
use std::time::Instant;

use trajair_core::kernels::gemm::{best_path, force_path, Path};
use trajair_core::model::{AgentInput, AgentPrediction, LatentKind, Model, Scratch, ZGenerator};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: bench_scene MODEL SCENES.json REPS [portable|avx2|avx-vnni|avx512-vnni|neon|neon-dot]");
        std::process::exit(2);
    }
    let forced = match args.get(4).map(String::as_str) {
        Some("portable") => Some(Path::Portable),
        Some("avx2") => Some(Path::Avx2),
        Some("avx-vnni") => Some(Path::AvxVnni),
        Some("avx512-vnni") => Some(Path::Avx512Vnni),
        Some("neon") => Some(Path::Neon),
        Some("neon-dot") => Some(Path::NeonDot),
        Some(other) => {
            eprintln!("bench_scene: unknown path {other}");
            std::process::exit(2);
        }
        None => None,
    };
    if let Err(e) = force_path(forced) {
        // not run as another path under this one's name
        eprintln!("bench_scene: {e}");
        std::process::exit(3);
    }
    let bytes = std::fs::read(&args[1]).expect("model file");
    let model = Model::parse(&bytes).unwrap_or_else(|e| panic!("{}: {e}", args[1]));
    let scenes: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&args[2]).expect("scenes")).expect("json");
    let reps: usize = args[3].parse().expect("reps");
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    let samples = match model.config().latent {
        LatentKind::Modes => 5.min(model.config().modes),
        LatentKind::Cvae => 5,
    };
    for scene in scenes.as_array().expect("array") {
        let agents: Vec<AgentInput> = scene["obs"]
            .as_array()
            .unwrap()
            .iter()
            .zip(scene["wind"].as_array().unwrap())
            .map(|(o, w)| {
                let mut a = AgentInput::default();
                for t in 0..11 {
                    for d in 0..3 {
                        a.obs[t][d] = o[t][d].as_f64().unwrap();
                    }
                    for d in 0..2 {
                        a.wind[t][d] = w[t][d].as_f64().unwrap();
                    }
                }
                a
            })
            .collect();
        let mut out = [AgentPrediction::default(); 8];
        let mut times = Vec::with_capacity(reps);
        for _ in 0..reps {
            let t0 = Instant::now();
            model.encode(&agents, &mut s).unwrap();
            let mut gen = ZGenerator::new(7);
            let mut z = [0i8; 256];
            for k in 0..samples {
                let latent = gen.latent(&model, k, &mut z).unwrap();
                model.decode(latent, &mut s, &mut out).unwrap();
            }
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&out);
        }
        times.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let (enc, dec) = model.config().macs(agents.len());
        println!(
            "{{\"agents\": {}, \"samples\": {}, \"macs\": {}, \"path\": \"{:?}\", \"min_ms\": {:.4}, \"median_ms\": {:.4}, \"reps\": {}}}",
            agents.len(),
            samples,
            enc + samples as u64 * dec,
            best_path(),
            times[0],
            times[times.len() / 2],
            reps
        );
    }
}
