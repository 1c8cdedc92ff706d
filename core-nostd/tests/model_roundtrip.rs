//! The integer model against a float model of the same family with random weights, written
//! to the documented file format by the independent exporter in `common/` (so this also
//! tests the parser), plus best-of-N, masking, determinism and malformed-file behaviour.
//!
//! Bounds (km, over every predicted point of every agent and sample; random weights make
//! wild trajectories, so these are looser than a trained model needs): the int8 predictions
//! stay within `MEAN_BOUND_KM` on average and `MAX_BOUND_KM` at worst of the float model's.
#![allow(clippy::needless_range_loop)]
mod common;

use common::*;
use trajair_core::model::{AgentPrediction, Latent, Model, ModelError, Scratch, ZGenerator};

const MEAN_BOUND_KM: f64 = 0.08;
const MAX_BOUND_KM: f64 = 0.5;

struct Case {
    fam: Family,
    seed: u64,
}

fn build(case: &Case, scenes: &[Vec<trajair_core::model::AgentInput>], zs: &[Vec<f64>]) -> (FloatModel, Vec<u8>) {
    let fm = FloatModel::random(case.fam.clone(), case.seed);
    for sc in scenes {
        let (gi, go) = fm.encode(sc);
        for z in zs {
            fm.decode(sc, &gi, &go, z);
        }
        for m in &fm.modes {
            fm.decode(sc, &gi, &go, m);
        }
    }
    let bytes = Exporter::export(&fm, scenes);
    (fm, bytes)
}

fn compare(case: Case) -> (f64, f64) {
    let mut rng = Rng::new(case.seed ^ 0xabc);
    let scenes: Vec<_> = [1usize, 3, 5, 8].iter().map(|&n| random_scene(&mut rng, n)).collect();
    let zs: Vec<Vec<f64>> = (0..3).map(|_| (0..case.fam.latent).map(|_| rng.normal()).collect()).collect();
    let (fm, bytes) = build(&case, &scenes, &zs);
    let model = Model::parse(&bytes).expect("exported model parses");
    let mut scratch: Box<Scratch<8>> = Box::new(Scratch::new());
    let (mut sum, mut n, mut max) = (0.0, 0usize, 0.0f64);
    for sc in &scenes {
        let (gi, go) = fm.encode(sc);
        model.encode(sc, &mut scratch).unwrap();
        let samples: Vec<(Latent, Vec<f64>)> = if case.fam.modes > 0 {
            (0..case.fam.modes).map(|k| (Latent::Mode(k), fm.modes[k].clone())).collect()
        } else {
            zs.iter().map(|z| (Latent::Codes(&[]), z.clone())).collect()
        };
        for (lat, z) in samples {
            let want = fm.decode(sc, &gi, &go, &z);
            let mut codes = [0i8; 256];
            let lat = match lat {
                Latent::Codes(_) => {
                    let zf: Vec<f32> = z.iter().map(|v| *v as f32).collect();
                    model.quantize_latent(&zf, &mut codes).unwrap();
                    Latent::Codes(&codes[..case.fam.latent])
                }
                m => m,
            };
            let mut out = [AgentPrediction::default(); 8];
            model.decode(lat, &mut scratch, &mut out).unwrap();
            for (a, w) in want.iter().enumerate() {
                for (k, p) in w.iter().enumerate() {
                    let q = out[a].points[k];
                    let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt();
                    sum += d;
                    n += 1;
                    max = max.max(d);
                }
            }
        }
    }
    let mean = sum / n as f64;
    eprintln!("{:?}: mean {mean:.5} km, max {max:.5} km over {n} points", (case.fam.row_softmax, case.fam.modes, case.fam.agent_frame));
    assert!(mean < MEAN_BOUND_KM, "mean int8-float error {mean} km");
    assert!(max < MAX_BOUND_KM, "max int8-float error {max} km");
    (mean, max)
}

#[test]
fn small_paper_flags_match_float_model() {
    compare(Case { fam: Family::small(), seed: 1 });
}

#[test]
fn small_row_modes_agent_frame_match_float_model() {
    let mut fam = Family::small();
    fam.row_softmax = true;
    fam.modes = 5;
    fam.agent_frame = true;
    compare(Case { fam, seed: 2 });
}

#[test]
fn small_identity_residual_blocks_match_float_model() {
    let mut fam = Family::small();
    fam.channels = vec![16, 16, 16, 12];
    fam.kernel = 3;
    compare(Case { fam, seed: 3 });
}

fn small_model_bytes(seed: u64) -> Vec<u8> {
    let mut rng = Rng::new(seed);
    let scenes: Vec<_> = [1usize, 3].iter().map(|&n| random_scene(&mut rng, n)).collect();
    let zs: Vec<Vec<f64>> = (0..2).map(|_| (0..8).map(|_| rng.normal()).collect()).collect();
    build(&Case { fam: Family::small(), seed }, &scenes, &zs).1
}

#[test]
fn encode_once_decode_per_sample_equals_fresh_runs() {
    let bytes = small_model_bytes(5);
    let model = Model::parse(&bytes).unwrap();
    let mut rng = Rng::new(9);
    let scene = random_scene(&mut rng, 3);
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    model.encode(&scene, &mut s).unwrap();
    let mut gen = ZGenerator::new(42);
    let mut once = vec![];
    for _ in 0..5 {
        let mut z = [0i8; 8];
        gen.fill(&model, &mut z).unwrap();
        let mut out = [AgentPrediction::default(); 3];
        model.decode(Latent::Codes(&z), &mut s, &mut out).unwrap();
        once.push(out);
    }
    // fresh scratch and encode for each sample, same seed
    let mut gen = ZGenerator::new(42);
    for want in &once {
        let mut s2: Box<Scratch<8>> = Box::new(Scratch::new());
        model.encode(&scene, &mut s2).unwrap();
        let mut z = [0i8; 8];
        gen.fill(&model, &mut z).unwrap();
        let mut out = [AgentPrediction::default(); 3];
        model.decode(Latent::Codes(&z), &mut s2, &mut out).unwrap();
        assert_eq!(&out, want);
    }
    // different samples differ
    assert_ne!(once[0], once[1]);
    // `ZGenerator::latent` draws the same z sequence for a cvae model
    let mut gen = ZGenerator::new(42);
    for want in &once {
        let mut buf = [0i8; 8];
        let latent = gen.latent(&model, 0, &mut buf).unwrap();
        let mut out = [AgentPrediction::default(); 3];
        model.decode(latent, &mut s, &mut out).unwrap();
        assert_eq!(&out, want);
    }
}

#[test]
fn latent_of_a_modes_model_is_mode_k_and_draws_nothing() {
    let mut fam = Family::small();
    fam.modes = 3;
    let mut rng = Rng::new(4);
    let scenes: Vec<_> = [1usize, 3].iter().map(|&n| random_scene(&mut rng, n)).collect();
    let zs: Vec<Vec<f64>> = (0..2).map(|_| (0..8).map(|_| rng.normal()).collect()).collect();
    let bytes = build(&Case { fam, seed: 4 }, &scenes, &zs).1;
    let model = Model::parse(&bytes).unwrap();
    let mut gen = ZGenerator::new(1);
    let mut buf = [7i8; 8];
    for k in 0..3 {
        assert!(matches!(gen.latent(&model, k, &mut buf).unwrap(), Latent::Mode(m) if m == k));
    }
    assert_eq!(buf, [7; 8], "no z drawn");
    assert_eq!(gen.next_u32(), ZGenerator::new(1).next_u32(), "generator not advanced");
}

#[test]
fn padded_agents_do_not_change_real_ones() {
    let bytes = small_model_bytes(6);
    let model = Model::parse(&bytes).unwrap();
    let mut rng = Rng::new(11);
    let big = random_scene(&mut rng, 8);
    let small = random_scene(&mut rng, 3);
    let z = [3i8, -20, 5, 0, 17, -9, 1, 2];
    let run = |s: &mut Scratch<8>, scene: &[trajair_core::model::AgentInput]| {
        model.encode(scene, s).unwrap();
        let mut out = [AgentPrediction::default(); 8];
        model.decode(Latent::Codes(&z), s, &mut out).unwrap();
        out
    };
    let mut dirty: Box<Scratch<8>> = Box::new(Scratch::new());
    run(&mut dirty, &big); // leaves 8 agents' state in the scratch
    let after_dirty = run(&mut dirty, &small);
    let mut clean: Box<Scratch<8>> = Box::new(Scratch::new());
    let after_clean = run(&mut clean, &small);
    assert_eq!(after_dirty[..3], after_clean[..3]);
    // and a smaller scratch type gives the same bits
    let mut three: Box<Scratch<3>> = Box::new(Scratch::new());
    model.encode(&small, &mut three).unwrap();
    let mut out = [AgentPrediction::default(); 3];
    model.decode(Latent::Codes(&z), &mut three, &mut out).unwrap();
    assert_eq!(out[..], after_clean[..3]);
}

#[test]
fn argument_errors_are_typed() {
    let bytes = small_model_bytes(7);
    let model = Model::parse(&bytes).unwrap();
    let mut s: Box<Scratch<3>> = Box::new(Scratch::new());
    let mut rng = Rng::new(1);
    assert_eq!(model.encode(&random_scene(&mut rng, 4), &mut s), Err(ModelError::AgentCount(4)));
    assert_eq!(model.encode(&[], &mut s), Err(ModelError::AgentCount(0)));
    model.encode(&random_scene(&mut rng, 2), &mut s).unwrap();
    let mut out = [AgentPrediction::default(); 3];
    assert_eq!(model.decode(Latent::Codes(&[0; 7]), &mut s, &mut out), Err(ModelError::BadLatent));
    assert_eq!(model.decode(Latent::Mode(0), &mut s, &mut out), Err(ModelError::BadLatent));
    let mut short = [AgentPrediction::default(); 1];
    assert!(model.decode(Latent::Codes(&[0; 8]), &mut s, &mut short).is_err());
}

fn recrc(b: &mut [u8]) {
    let n = b.len() - 4;
    let c = trajair_core::model::crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
}

#[test]
fn malformed_files_are_typed_errors() {
    let good = small_model_bytes(8);
    assert!(Model::parse(&good).is_ok());
    assert_eq!(Model::parse(&good[..100]).err(), Some(ModelError::TooShort));
    let mut b = good.clone();
    b[0] = b'X';
    assert_eq!(Model::parse(&b).err(), Some(ModelError::BadMagic));
    let mut b = good.clone();
    // versions 1 and 2 are read (tests/model_versions.rs), 3 is not
    b[8] = 3;
    assert_eq!(Model::parse(&b).err(), Some(ModelError::UnsupportedVersion(3)));
    let mut b = good.clone();
    let last = b.len() - 10;
    b[last] ^= 1;
    assert!(matches!(Model::parse(&b), Err(ModelError::BadChecksum { .. })));
    assert!(matches!(Model::parse(&good[..good.len() - 4]), Err(ModelError::SizeMismatch { .. })));
    // G inconsistent with the TCN / wind dims
    let mut b = good.clone();
    b[70] = 140;
    recrc(&mut b);
    assert!(matches!(Model::parse(&b), Err(ModelError::BadConfig(_))));
    // a tensor renamed away
    let mut b = good.clone();
    let name_at = (0..).map(|i| 128 + 100 * i).find(|&o| b[o..o + 19] == *b"context_linear.bias").unwrap();
    b[name_at] = b'k';
    recrc(&mut b);
    assert!(matches!(Model::parse(&b), Err(ModelError::MissingTensor(n)) if n.as_str() == "context_linear.bias"));
    // a multiplier out of range
    let mut b = good.clone();
    let e = (0..).map(|i| 128 + 100 * i).find(|&o| b[o..o + 22] == *b"context_linear.requant").unwrap();
    let off = u32::from_le_bytes(b[e + 84..e + 88].try_into().unwrap()) as usize;
    b[off..off + 4].copy_from_slice(&5i32.to_le_bytes());
    recrc(&mut b);
    assert!(matches!(Model::parse(&b), Err(ModelError::BadMultiplier(_))));
}

/// Bounded mutation fuzz: random byte flips / truncations with the CRC repaired, so the
/// checks behind the checksum are exercised. Must never panic; a file that still parses
/// must still run without panicking.
#[test]
fn mutated_files_never_panic() {
    let good = small_model_bytes(10);
    let mut rng = Rng::new(77);
    let scene = random_scene(&mut rng, 2);
    let mut s: Box<Scratch<2>> = Box::new(Scratch::new());
    let mut parsed = 0;
    for i in 0..3000 {
        let mut b = good.clone();
        let flips = 1 + rng.below(4);
        for _ in 0..flips {
            // bias to the header and table where the structure lives
            let pos = if rng.below(2) == 0 { rng.below(128 + 100 * 10) } else { rng.below(b.len()) };
            b[pos] = rng.next_u64() as u8;
        }
        if i % 10 == 0 {
            let cut = rng.below(b.len());
            b.truncate(cut & !3);
            if b.len() >= 8 {
                let n = b.len() as u32;
                if b.len() > 16 {
                    b[12..16].copy_from_slice(&n.to_le_bytes());
                }
            }
        }
        if b.len() >= 4 {
            recrc(&mut b);
        }
        if let Ok(m) = Model::parse(&b) {
            parsed += 1;
            if m.encode(&scene, &mut s).is_ok() {
                let mut out = [AgentPrediction::default(); 2];
                let _ = m.decode(Latent::Codes(&[0; 8]), &mut s, &mut out);
                let _ = m.decode(Latent::Mode(0), &mut s, &mut out);
            }
        };
    }
    // payload mutations keep the structure valid: some must still parse and run
    assert!(parsed > 100, "only {parsed} mutants parsed");
}

#[test]
fn paper_configuration_parses_and_runs() {
    let fam = Family::paper();
    let mut rng = Rng::new(3);
    let scenes = vec![random_scene(&mut rng, 3)];
    let zs: Vec<Vec<f64>> = vec![(0..128).map(|_| rng.normal()).collect()];
    let (fm, bytes) = build(&Case { fam, seed: 4 }, &scenes, &zs);
    let model = Model::parse(&bytes).unwrap();
    assert_eq!(model.config().gat_width, 139);
    assert_eq!(model.config().decoder_in(), 406);
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    model.encode(&scenes[0], &mut s).unwrap();
    let mut codes = [0i8; 128];
    let zf: Vec<f32> = zs[0].iter().map(|v| *v as f32).collect();
    model.quantize_latent(&zf, &mut codes).unwrap();
    let mut out = [AgentPrediction::default(); 3];
    model.decode(Latent::Codes(&codes), &mut s, &mut out).unwrap();
    let (gi, go) = fm.encode(&scenes[0]);
    let want = fm.decode(&scenes[0], &gi, &go, &zs[0]);
    let mut max = 0.0f64;
    for a in 0..3 {
        for k in 0..12 {
            for d in 0..3 {
                max = max.max((out[a].points[k][d] - want[a][k][d]).abs());
            }
        }
    }
    eprintln!("paper config, random weights: max |int8 - float| {max:.4} km");
    assert!(max < MAX_BOUND_KM, "{max}");
}

/// Stage check: the int8 GAT input and output, dequantised, against the float model's, in
/// output LSBs (the TCN output and GAT output are tanh at scale 1/128).
#[test]
fn encoder_stages_stay_within_a_few_lsb() {
    let mut rng = Rng::new(21);
    let scenes: Vec<_> = [1usize, 3, 5].iter().map(|&n| random_scene(&mut rng, n)).collect();
    let zs: Vec<Vec<f64>> = vec![(0..8).map(|_| rng.normal()).collect()];
    let case = Case { fam: Family::small(), seed: 12 };
    let (fm, bytes) = build(&case, &scenes, &zs);
    let model = Model::parse(&bytes).unwrap();
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    let flat = 12 * 11;
    let (mut tcn_max, mut out_max, mut out_sum, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for sc in &scenes {
        let (gi, go) = fm.encode(sc);
        model.encode(sc, &mut s).unwrap();
        for a in 0..sc.len() {
            let qi = s.gat_in(a).unwrap();
            for i in 0..flat {
                tcn_max = tcn_max.max((qi[i] as f64 / 128.0 - gi[a][i]).abs() * 128.0);
            }
            let qo = s.gat_out(a).unwrap();
            for i in 0..139 {
                let e = (qo[i] as f64 / 128.0 - go[a][i]).abs() * 128.0;
                out_max = out_max.max(e);
                out_sum += e;
                n += 1;
            }
        }
    }
    eprintln!("TCN output max {tcn_max:.2} LSB; GAT output max {out_max:.2} LSB, mean {:.3} LSB", out_sum / n as f64);
    assert!(tcn_max <= 8.0, "{tcn_max}");
    assert!(out_max <= 10.0 && out_sum / (n as f64) < 1.5, "{out_max}");
}
