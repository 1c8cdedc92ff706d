//! Inference benchmark (criterion): one scene of 1, 3 and 5 agents, best of 5 (TCN + wind +
//! GAT once, decoder 5 times), for the `paper` configuration and the small one, on every
//! matrix path the CPU has: portable, AVX2, AVX-VNNI, AVX-512 VNNI, NEON, NEON + `sdot`
//! (results are bit-identical; checked here before timing; the paths not run are listed
//! on stderr). Weights are random (the speed does not depend on them).
//!
//! `cargo bench -p trajair-core --features std --bench inference`
#[allow(dead_code, clippy::all)]
#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use trajair_core::kernels::gemm::{force_path, Path};
use trajair_core::model::{AgentInput, AgentPrediction, Latent, Model, Scratch, ZGenerator};

fn model_bytes(fam: common::Family) -> Vec<u8> {
    let fm = common::FloatModel::random(fam.clone(), 17);
    let mut rng = common::Rng::new(3);
    let scenes: Vec<_> = [1usize, 3].iter().map(|&n| common::random_scene(&mut rng, n)).collect();
    for sc in &scenes {
        let (gi, go) = fm.encode(sc);
        fm.decode(sc, &gi, &go, &vec![0.5; fam.latent]);
    }
    common::Exporter::export(&fm, &scenes)
}

fn best_of_5(model: &Model<'_>, scene: &[AgentInput], s: &mut Scratch<8>, out: &mut [AgentPrediction; 8]) {
    model.encode(scene, s).unwrap();
    let mut gen = ZGenerator::new(1);
    let mut z = [0i8; 256];
    let zl = model.config().latent_size;
    for _ in 0..5 {
        gen.fill(model, &mut z).unwrap();
        model.decode(Latent::Codes(&z[..zl]), s, out).unwrap();
    }
}

fn bench(c: &mut Criterion) {
    let mut small = common::Family::small();
    small.channels = vec![64, 64, 12];
    small.heads = 4;
    small.hidden = 64;
    small.latent = 16;
    small.decoder = vec![64, 48];
    small.mlp = 16;
    let configs = [("paper", model_bytes(common::Family::paper())), ("small", model_bytes(small))];
    // every matrix path this CPU has (each tier is detected at run time)
    let paths: Vec<Path> = common::paths_to_run("inference bench");
    let mut rng = common::Rng::new(8);
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    let mut out = [AgentPrediction::default(); 8];
    let mut group = c.benchmark_group("scene_best_of_5");
    group.sample_size(30);
    group.warm_up_time(std::time::Duration::from_millis(500));
    group.measurement_time(std::time::Duration::from_secs(2));
    for (name, bytes) in &configs {
        let model = Model::parse(bytes).unwrap();
        for agents in [1usize, 3, 5] {
            let scene = common::random_scene(&mut rng, agents);
            // bit-identical across paths
            let mut first: Option<[AgentPrediction; 8]> = None;
            for &p in &paths {
                force_path(Some(p)).unwrap();
                best_of_5(&model, &scene, &mut s, &mut out);
                match &first {
                    None => first = Some(out),
                    Some(f) => assert_eq!(f, &out, "{p:?} differs"),
                }
            }
            for &p in &paths {
                force_path(Some(p)).unwrap();
                group.bench_with_input(BenchmarkId::new(format!("{name}/{p:?}"), agents), &agents, |b, _| {
                    b.iter(|| best_of_5(&model, &scene, &mut s, &mut out))
                });
            }
        }
    }
    force_path(None).unwrap();
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
