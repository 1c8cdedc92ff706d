//! End to end, every matrix path this build and CPU can run (portable; x86 AVX2, AVX-VNNI,
//! AVX-512 VNNI; AArch64 NEON, NEON + `sdot`; with the SIMD row kernels of the
//! requantisation whenever a SIMD path is active, and the `sdot` / `vpdpbusd` code form of
//! the TCN convolutions on the paths that have it) gives the same predictions bit for bit
//! on the shipped models (`models/paper-7days1.tjq8`, the paper configuration, and
//! `models/m4-all.tjq8` and the default `models/edge-w5e-q2.tjq8`) for scenes of 1 to 8 agents, each with 5 latent
//! samples or modes. Paths this CPU lacks are reported as not run. The Cortex-M4 path is
//! compared with the host's output by `tests/ci.d/30-firmware-predict.sh`.
//!
//! One test in this binary: it switches the process-wide path with `force_path`.
mod common;
use trajair_core::kernels::gemm::{best_path, force_path, Path};
use trajair_core::model::{AgentPrediction, Model, Scratch};

#[test]
fn every_path_predicts_the_same_bits() {
    let paths: Vec<Path> = common::paths_to_run("every_path_predicts_the_same_bits");
    assert_eq!(paths[0], Path::Portable);
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/");
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    let mut rng = common::Rng::new(77);
    for name in ["paper-7days1.tjq8", "m4-all.tjq8", "edge-w5e-q2.tjq8"] {
        let bytes = std::fs::read(format!("{root}{name}")).unwrap();
        let model = Model::parse(&bytes).unwrap();
        for agents in 1..=8 {
            let scene = common::random_scene(&mut rng, agents);
            let mut first: Option<Vec<AgentPrediction>> = None;
            for &p in &paths {
                force_path(Some(p)).unwrap();
                assert_eq!(best_path(), p);
                let got = common::predict_samples(&model, &scene, &mut s, 5, 5);
                assert!(got.iter().all(|a| a.points.iter().all(|q| q.iter().all(|v| v.is_finite()))));
                match &first {
                    None => first = Some(got),
                    Some(want) => assert!(want == &got, "{name}, {agents} agents: {p:?} differs from {:?}", paths[0]),
                }
            }
        }
    }
    force_path(None).unwrap();
    eprintln!("paths compared with {:?}, bit for bit: {:?}", paths[0], &paths[1..]);
}
