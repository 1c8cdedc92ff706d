//! The integer model on the exporter's golden vectors (`docs/model-format.md` section 8):
//! every `models/**/*.golden.json` next to its `.tjq8`. For each scene and latent sample the
//! int8 predictions are compared with the float PyTorch model's (`float_pred`) and with the
//! exporter's own integer simulation (`int8_pred`), on every matrix path this build and CPU
//! can run (the others are reported as not run).
//!
//! Bounds (3-D distance per predicted point, km): vs float, mean <= `FLOAT_MEAN_KM` and
//! max <= `FLOAT_MAX_KM`; vs the exporter's integer simulation of the same document (numpy)
//! at most one position unit (1 mm) anywhere: the two implementations agree bit for bit.
mod common;
use std::path::{Path, PathBuf};

use serde_json::Value;
use trajair_core::kernels::gemm::force_path;
use trajair_core::model::{AgentInput, AgentPrediction, Latent, Model, Scratch};

// Measured (2026-12-15): tiny 0.013 / 0.076, tiny_cvae 0.016 / 0.074, m4-all 0.064 / 0.321
// km (mean / max per point); the bit-exact agreement with the exporter's simulation shows
// these are the int8 model's own quantisation error, which the ADE comparison in
// `trajaird eval` judges (within 2 % of float).
const FLOAT_MEAN_KM: f64 = 0.1;
const FLOAT_MAX_KM: f64 = 0.5;
// The `paper` configuration feeds absolute runway-frame km to an int8 input (about 47 m per
// code over +-6 km) and quantises z: measured 0.131 / 1.155 km for paper-7days1.
const PAPER_MEAN_KM: f64 = 0.2;
const PAPER_MAX_KM: f64 = 1.5;
// The `edge` configuration (m4 with a 256-wide decoder): the wider decoder sums more int8
// products per output, measured 0.090 / 0.597 km for edge-a (min/max calibration; its ADE
// over the test splits within 1.8 % of float) and 0.030 / 0.236 km for the default
// edge-a-q2 (the same weights, `export --tanh-range 3.5`; within 0.4 %; README, issue 17).
const EDGE_MEAN_KM: f64 = 0.12;
const EDGE_MAX_KM: f64 = 0.8;
const SIM_MAX_KM: f64 = 1e-6;

fn golden_files() -> Vec<PathBuf> {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../models"));
    let mut out = vec![];
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(".golden.json") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn points(v: &Value) -> Vec<Vec<[f64; 3]>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|agent| agent.as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap()]).collect())
        .collect()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[derive(Default)]
struct Stats {
    sum: f64,
    max: f64,
    n: usize,
}

impl Stats {
    fn add(&mut self, d: f64) {
        self.sum += d;
        self.max = self.max.max(d);
        self.n += 1;
    }
    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
}

#[test]
fn int8_predictions_match_golden_vectors() {
    let files = golden_files();
    assert!(!files.is_empty(), "no golden vectors under models/");
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    for kernels in common::paths_to_run("int8_predictions_match_golden_vectors") {
        force_path(Some(kernels)).unwrap();
        for path in &files {
            check_golden(path, kernels, &mut s);
        }
    }
    force_path(None).unwrap();
}

fn check_golden(path: &Path, kernels: trajair_core::kernels::gemm::Path, s: &mut Scratch<8>) {
    let g: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(g["format"], "trajair-golden");
    let model_path = path.parent().unwrap().join(g["model"].as_str().unwrap());
    let bytes = std::fs::read(&model_path).unwrap();
    let model = Model::parse(&bytes).unwrap_or_else(|e| panic!("{}: {e}", model_path.display()));
    let (mut vs_float, mut vs_sim) = (Stats::default(), Stats::default());
    for scene in g["scenes"].as_array().unwrap() {
        let obs = points(&scene["obs"]);
        let wind = scene["wind"].as_array().unwrap();
        let agents: Vec<AgentInput> = obs
            .iter()
            .enumerate()
            .map(|(a, o)| {
                let mut i = AgentInput::default();
                for (t, p) in o.iter().enumerate() {
                    i.obs[t] = *p;
                    let w = &wind[a][t];
                    i.wind[t] = [w[0].as_f64().unwrap(), w[1].as_f64().unwrap()];
                }
                i
            })
            .collect();
        model.encode(&agents, s).unwrap();
        for sample in scene["samples"].as_array().unwrap() {
            let mut codes = [0i8; 256];
            let latent = if let Some(k) = sample["mode"].as_u64() {
                Latent::Mode(k as usize)
            } else {
                let z: Vec<f32> = sample["z"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
                model.quantize_latent(&z, &mut codes).unwrap();
                Latent::Codes(&codes[..z.len()])
            };
            let mut out = [AgentPrediction::default(); 8];
            model.decode(latent, s, &mut out).unwrap();
            let want = points(&sample["float_pred"]);
            for (a, w) in want.iter().enumerate() {
                for (k, p) in w.iter().enumerate() {
                    vs_float.add(dist(out[a].points[k], *p));
                }
            }
            if !sample["int8_pred"].is_null() {
                for (a, w) in points(&sample["int8_pred"]).iter().enumerate() {
                    for (k, p) in w.iter().enumerate() {
                        vs_sim.add(dist(out[a].points[k], *p));
                    }
                }
            }
        }
    }
    eprintln!(
        "{kernels:?} {}: vs float mean {:.5} max {:.5} km; vs exporter int8 mean {:e} max {:e} km ({} points)",
        path.file_name().unwrap().to_string_lossy(),
        vs_float.mean(),
        vs_float.max,
        vs_sim.mean(),
        vs_sim.max,
        vs_float.n
    );
    let name = path.file_name().unwrap().to_string_lossy();
    let (mean_bound, max_bound) = if name.starts_with("paper") {
        (PAPER_MEAN_KM, PAPER_MAX_KM)
    } else if name.starts_with("edge") {
        (EDGE_MEAN_KM, EDGE_MAX_KM)
    } else {
        (FLOAT_MEAN_KM, FLOAT_MAX_KM)
    };
    assert!(vs_float.mean() <= mean_bound && vs_float.max <= max_bound, "{kernels:?} {}", path.display());
    if vs_sim.n > 0 {
        assert!(vs_sim.max <= SIM_MAX_KM, "{kernels:?} {}", path.display());
    }
}
