//! Model format v1 (PyTorch's `[C_out, C_in, k]` TCN weights, every tap multiplied) and v2
//! (`[C_out, k, C_in]`, the zero-padded causal taps skipped; `docs/model-format.md` section
//! 9): the same model in both versions predicts the same bits, on every matrix path this
//! build and CPU can run (tolerance 0: the taps skipped contribute exact zeros to integer
//! sums). Each shipped file (`models/*.tjq8`, `models/test/*.tjq8`) is compared with itself
//! re-laid out in the other version (`common::convert_version`, a byte permutation), and the
//! test exporter's v1 and v2 files of random models with each other and with that
//! conversion. Also: the version field is checked, and a file whose weight shapes are those
//! of the other version is refused.
//!
//! One test in this binary switches the process-wide path with `force_path`; the others do
//! not depend on the path.
mod common;
use common::*;
use trajair_core::kernels::gemm::{best_path, force_path, Path};
use trajair_core::model::{AgentPrediction, Model, ModelError, Scratch, FORMAT_VERSION, MIN_FORMAT_VERSION};

fn shipped() -> Vec<(String, Vec<u8>)> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
    let mut out = vec![];
    for dir in [root.to_string(), format!("{root}/test")] {
        let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "tjq8")).collect();
        names.sort();
        for p in names {
            let name = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            out.push((name, std::fs::read(&p).unwrap()));
        }
    }
    out
}

fn random_pair(fam: Family, seed: u64) -> (Vec<u8>, Vec<u8>) {
    let fm = FloatModel::random(fam.clone(), seed);
    let mut rng = Rng::new(seed + 100);
    let scenes: Vec<_> = [1usize, 3].iter().map(|&n| random_scene(&mut rng, n)).collect();
    for sc in &scenes {
        let (gi, go) = fm.encode(sc);
        fm.decode(sc, &gi, &go, &vec![0.3; fam.latent]);
        for m in &fm.modes {
            fm.decode(sc, &gi, &go, m);
        }
    }
    (Exporter::export_version(&fm, &scenes, 1), Exporter::export_version(&fm, &scenes, 2))
}

#[test]
fn v1_and_v2_predict_the_same_bits_on_every_path() {
    let paths: Vec<Path> = common::paths_to_run("v1_and_v2_predict_the_same_bits_on_every_path");
    let mut pairs: Vec<(String, Vec<u8>, Vec<u8>)> = vec![];
    let (mut v1_files, mut v2_files) = (0, 0);
    for (name, bytes) in shipped() {
        let other = convert_version(&bytes);
        let version = u16::from_le_bytes([bytes[8], bytes[9]]);
        if version == 1 {
            v1_files += 1;
            pairs.push((name, bytes, other));
        } else {
            v2_files += 1;
            pairs.push((name, other, bytes));
        }
    }
    assert!(v1_files >= 1, "no v1 model file left as a fixture");
    let mut small_modes = Family::small();
    small_modes.modes = 4;
    small_modes.agent_frame = true;
    small_modes.row_softmax = true;
    // kernel 5 with dilation 4 in the last block: whole taps vanish in T = 11
    let mut wide = Family::small();
    wide.kernel = 5;
    wide.channels = vec![40, 24, 24, 12];
    for (i, fam) in [Family::small(), small_modes, wide].into_iter().enumerate() {
        let (v1, v2) = random_pair(fam, 40 + i as u64);
        assert_eq!(convert_version(&v1), v2, "random model {i}: the exporter's v2 is not the v1 file re-laid out");
        assert_eq!(convert_version(&v2), v1, "random model {i}: converting back");
        pairs.push((format!("random model {i}"), v1, v2));
    }
    let mut s: Box<Scratch<8>> = Box::new(Scratch::new());
    let mut rng = Rng::new(5);
    let mut compared = 0;
    for (name, v1, v2) in &pairs {
        let m1 = Model::parse(v1).unwrap_or_else(|e| panic!("{name} v1: {e}"));
        let m2 = Model::parse(v2).unwrap_or_else(|e| panic!("{name} v2: {e}"));
        assert_eq!((m1.format_version(), m2.format_version()), (1, 2));
        for agents in [1usize, 3, 5, 8] {
            let scene = random_scene(&mut rng, agents);
            let mut want: Option<Vec<AgentPrediction>> = None;
            for &p in &paths {
                force_path(Some(p)).unwrap();
                assert_eq!(best_path(), p);
                let a = common::predict_samples(&m1, &scene, &mut s, 11, 3);
                let b = common::predict_samples(&m2, &scene, &mut s, 11, 3);
                assert!(a == b, "{name}, {agents} agents, {p:?}: v2 differs from v1");
                match &want {
                    None => want = Some(a),
                    Some(w) => assert!(w == &a, "{name}, {agents} agents: {p:?} differs from {:?}", paths[0]),
                }
                compared += 1;
            }
        }
    }
    force_path(None).unwrap();
    eprintln!(
        "v1 vs v2, tolerance 0: {} models ({v1_files} shipped v1, {v2_files} shipped v2, 3 random), {compared} scene x path comparisons, bit for bit on paths {paths:?}",
        pairs.len()
    );
}

fn with_version(bytes: &[u8], v: u16) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[8..10].copy_from_slice(&v.to_le_bytes());
    let end = b.len() - 4;
    let crc = trajair_core::model::crc32(&b[..end]);
    b[end..].copy_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn version_field_is_checked() {
    assert_eq!((MIN_FORMAT_VERSION, FORMAT_VERSION), (1, 2));
    let (v1, v2) = random_pair(Family::small(), 3);
    for v in [0u16, 3, 0xffff] {
        assert!(matches!(Model::parse(&with_version(&v2, v)), Err(ModelError::UnsupportedVersion(x)) if x == v));
    }
    // v2 weights labelled v1 (and the reverse): the TCN conv shapes do not match the version
    for (bytes, v) in [(&v2, 1u16), (&v1, 2)] {
        match Model::parse(&with_version(bytes, v)) {
            Err(ModelError::TensorShape(name)) => assert!(name.starts_with("tcn_encoder_x.network.0.conv"), "{name}"),
            other => panic!("version {v} with the other layout: {:?}", other.err()),
        }
    }
}
