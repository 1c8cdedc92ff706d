//! Tests of the predict loop on 1 Hz tracks given directly (the frame path is covered by
//! the HIL tests).
use super::model::{constant_velocity, ConstantVelocity, Int8Predictor, DEFAULT_MODEL};
use super::*;
use trajair_core::model::{AgentInput, AgentPrediction, Latent, LatentKind, Model, Scratch, ZGenerator};

const T_START: i64 = 1_765_800_000;

/// Ground truth of a few aircraft: (address, first second, last second, position at s).
type PathFn = fn(f64) -> [f64; 3];
struct Traffic(Vec<(u32, i64, i64, PathFn)>);

fn straight(t: f64) -> [f64; 3] {
    [-2.0 + 0.05 * t, 1.0 - 0.01 * t, 0.7]
}
fn turning(t: f64) -> [f64; 3] {
    let a = t / 60.0;
    [0.7 + 1.4 * a.cos(), 0.7 + 1.4 * a.sin(), 0.68 + 0.0005 * t]
}
fn climbing(t: f64) -> [f64; 3] {
    [0.2 + 0.06 * t, -0.3, 0.40 + 0.002 * t]
}

impl Traffic {
    fn standard() -> Self {
        Traffic(vec![
            (0xA00001, T_START, T_START + 400, straight as PathFn),
            (0xA00002, T_START + 5, T_START + 300, turning),
            // Appears late: has 11 s of history only from T_START + 110 on.
            (0xA00003, T_START + 100, T_START + 400, climbing),
        ])
    }
    fn at(&self, second: i64) -> Vec<(u32, RunwayPoint)> {
        self.0
            .iter()
            .filter(|(_, a, b, _)| (*a..=*b).contains(&second))
            .map(|(addr, a, _, f)| {
                let p = f((second - a) as f64);
                (*addr, RunwayPoint { x_km: p[0], y_km: p[1], z_km: p[2] })
            })
            .collect()
    }
}

/// Drives the pipeline second by second: the points of second s arrive during s, the tick
/// runs at s + 1.05 (closing s).
fn run(p: &mut LivePipeline, traffic: &Traffic, until: i64, mut each: impl FnMut(i64, &TickOutput, &mut LivePipeline)) {
    for s in T_START..until {
        for (a, pt) in traffic.at(s) {
            p.on_track_point(a, s, pt);
        }
        let out = p.tick(s as f64 + 1.05);
        each(s, &out, p);
    }
}

fn pipeline(predictor: Box<dyn Predictor>) -> LivePipeline {
    LivePipeline::new(PredictConfig { seed: 1234, ..PredictConfig::default() }, predictor, PredictCounters::register(&crate::telemetry::Registry::new()), crate::site::Site::kbtp())
}

#[test]
fn predictions_appear_for_every_aircraft_with_11_s_of_history_and_only_then() {
    let traffic = Traffic::standard();
    let mut p = pipeline(Box::new(ConstantVelocity));
    let mut first = HashMap::new();
    run(&mut p, &traffic, T_START + 140, |s, out, _| {
        for r in &out.predictions {
            first.entry(r.address).or_insert(s);
            assert_eq!(r.t0 as i64, s, "window ends at the second just closed");
        }
    });
    assert_eq!(first[&0xA00001], T_START + 10);
    assert_eq!(first[&0xA00002], T_START + 15);
    assert_eq!(first[&0xA00003], T_START + 110);
    let snap = p.snapshot(T_START as f64 + 140.05, Instant::now());
    assert_eq!(snap.predictions.len(), 3);
    for pr in &snap.predictions {
        assert_eq!(pr.samples.len(), 1);
        assert_eq!(pr.samples[0].len(), 12);
        // lat/lon is the inverse runway frame of x/y: back again within a millimetre.
        for pt in &pr.samples[0] {
            let back = RunwayFrame::kbtp().to_runway(LatLon::new(pt.lat, pt.lon), pt.alt_ft).unwrap();
            assert!((back.x_km - pt.x_km).abs() < 1e-6 && (back.y_km - pt.y_km).abs() < 1e-6, "{pt:?} {back:?}");
            assert!((back.z_km - pt.z_km).abs() < 1e-9);
        }
    }
    // Constant velocity on a straight line is exact.
    let a1 = snap.predictions.iter().find(|p| p.hex == "a00001").unwrap();
    let t0 = a1.t0 as i64 - T_START;
    let want = straight((t0 + 120) as f64);
    let last = a1.samples[0][11];
    assert!((last.x_km - want[0]).abs() < 1e-9 && (last.y_km - want[1]).abs() < 1e-9);
    assert_eq!(snap.tracks.iter().find(|t| t.hex == "a00003").unwrap().points.len(), 40);
}

/// The same windows and seeds, recomputed offline from the ground truth with a fresh
/// predictor and the paper's best-of-N: equal to what the live loop scored.
fn live_scores_match_offline(make: fn() -> Box<dyn Predictor>) {
    let traffic = Traffic::standard();
    let mut p = pipeline(make());
    let mut scores = Vec::new();
    let mut issued = HashMap::new();
    run(&mut p, &traffic, T_START + 420, |_, out, _| {
        scores.extend(out.scores.iter().cloned());
        for r in &out.predictions {
            issued.entry(r.t0 as i64).or_insert_with(Vec::new).push(r.address);
        }
    });
    assert!(scores.len() > 200, "{} scored", scores.len());
    let mut offline = make();
    for s in &scores {
        let t0 = s.t0 as i64;
        let mut addresses = issued[&t0].clone();
        addresses.sort_unstable();
        assert_eq!(addresses.len(), s.agents);
        let agents: Vec<SceneAgent> = addresses
            .iter()
            .map(|a| SceneAgent {
                address: *a,
                obs: std::array::from_fn(|k| {
                    let pts = traffic.at(t0 - 10 + k as i64);
                    let pt = pts.iter().find(|(x, _)| x == a).unwrap().1;
                    [pt.x_km, pt.y_km, pt.z_km]
                }),
                wind: [0.0, 0.0],
            })
            .collect();
        let samples = offline.predict(&agents, 5, s.seed).unwrap();
        let truth: Vec<Option<Track12>> = addresses
            .iter()
            .map(|a| {
                let (_, _, last, f) = traffic.0.iter().find(|(x, ..)| x == a).unwrap();
                let first = traffic.0.iter().find(|(x, ..)| x == a).unwrap().1;
                (t0 + 120 <= *last).then(|| std::array::from_fn(|k| f((t0 + 10 * (k as i64 + 1) - first) as f64)))
            })
            .collect();
        let (ade, fde, n) = accuracy::best_of_n(&samples, &truth).unwrap();
        assert_eq!((s.ade_km, s.fde_km, s.agents_scored), (ade, fde, n), "t0 {t0}");
    }
    // The scene where aircraft 2 leaves within 120 s is scored on the others only.
    assert!(scores.iter().any(|s| s.agents_scored < s.agents));
    let snap = p.snapshot(T_START as f64 + 420.05, Instant::now());
    let total: u64 = snap.accuracy.daily.iter().map(|b| b.windows).sum();
    assert_eq!(total, scores.len() as u64);
    let mean_ade = scores.iter().map(|s| s.ade_km).sum::<f64>() / scores.len() as f64;
    let reported = snap.accuracy.daily.iter().map(|b| b.ade_km * b.windows as f64).sum::<f64>() / total as f64;
    assert!((mean_ade - reported).abs() < 1e-12);
}

#[test]
fn live_accuracy_equals_offline_best_of_n_for_constant_velocity() {
    live_scores_match_offline(|| Box::new(ConstantVelocity));
}

#[test]
fn live_accuracy_equals_offline_best_of_n_for_the_default_int8_model() {
    live_scores_match_offline(|| Box::new(Int8Predictor::default_model().unwrap()));
}

#[test]
fn int8_predictions_equal_the_core_model_run_directly_with_the_stored_seed() {
    let traffic = Traffic::standard();
    let mut p = pipeline(Box::new(Int8Predictor::default_model().unwrap()));
    let mut rows = Vec::new();
    run(&mut p, &traffic, T_START + 130, |_, out, _| rows.extend(out.predictions.iter().cloned()));
    let model = Model::parse(DEFAULT_MODEL).unwrap();
    let row_scene: Vec<&PredictionRow> = rows.iter().filter(|r| r.t0 as i64 == T_START + 125).collect();
    assert_eq!(row_scene.len(), 3);
    let inputs: Vec<AgentInput> = row_scene
        .iter()
        .map(|r| {
            let mut i = AgentInput::default();
            for k in 0..11 {
                let pt = traffic.at(T_START + 115 + k as i64).into_iter().find(|(a, _)| *a == r.address).unwrap().1;
                i.obs[k] = [pt.x_km, pt.y_km, pt.z_km];
            }
            i
        })
        .collect();
    let mut scratch: Box<Scratch<8>> = Box::new(Scratch::new());
    model.encode(&inputs, &mut scratch).unwrap();
    let mut gen = ZGenerator::new(row_scene[0].seed);
    assert_eq!(row_scene[0].seed, 1234u64.wrapping_add((T_START + 125) as u64));
    let zl = model.config().latent_size;
    for k in 0..5 {
        let mut z = [0i8; 256];
        // A CVAE model draws z from the stored seed; a modes model runs mode k.
        let latent = match model.config().latent {
            LatentKind::Modes => Latent::Mode(k),
            LatentKind::Cvae => {
                gen.fill(&model, &mut z).unwrap();
                Latent::Codes(&z[..zl])
            }
        };
        let mut out = [AgentPrediction::default(); 8];
        model.decode(latent, &mut scratch, &mut out).unwrap();
        for (a, r) in row_scene.iter().enumerate() {
            assert_eq!(r.points[k][..], out[a].points[..12], "sample {k} agent {a}");
        }
    }
    // Different samples differ (the latent matters), so the comparison above means something.
    assert_ne!(row_scene[0].points[0], row_scene[0].points[1]);
}

#[test]
fn predictions_say_whether_the_wind_is_fresh_stale_or_missing() {
    let traffic = Traffic::standard();
    let mut p = pipeline(Box::new(ConstantVelocity));
    let mut statuses = Vec::new();
    run(&mut p, &traffic, T_START + 60, |s, out, p| {
        if s == T_START + 20 {
            p.on_wind(WindReport { observed_unix: Some(T_START as f64 - 600.0), from_deg: Some(250.0), speed_kt: Some(10.0), variable: false, raw: "KBTP 25010KT".into() });
        }
        if s == T_START + 40 {
            p.on_wind(WindReport { observed_unix: Some(T_START as f64 - 3.0 * 3600.0), from_deg: Some(250.0), speed_kt: Some(10.0), variable: false, raw: "KBTP old".into() });
        }
        if let Some(r) = out.predictions.first() {
            statuses.push((s, r.wind_status, r.wind));
        }
    });
    let at = |s: i64| statuses.iter().find(|x| x.0 == T_START + s).unwrap();
    assert_eq!(at(15).1, WindStatus::Missing);
    assert_eq!(at(15).2, [0.0, 0.0]);
    assert_eq!(at(30).1, WindStatus::Fresh);
    // From 250 deg, psi = 71.9: (-V cos(178.1), V sin(178.1)), V = 5.1444 m/s.
    let v = 10.0 * 0.51444;
    let a = (250.0f64 - RunwayFrame::kbtp().x_bearing_deg()).to_radians();
    assert!((at(30).2[0] + v * a.cos()).abs() < 1e-9 && (at(30).2[1] - v * a.sin()).abs() < 1e-9);
    assert!(at(30).2[0] > 5.0, "a westerly blows towards +x");
    assert_eq!(at(50).1, WindStatus::Stale);
}

#[test]
fn a_full_scene_splits_into_scenes_of_at_most_8_agents() {
    let mut p = pipeline(Box::new(Int8Predictor::default_model().unwrap()));
    let mut rows = Vec::new();
    for s in T_START..T_START + 12 {
        for a in 0..11u32 {
            p.on_track_point(0xB00000 + a, s, RunwayPoint { x_km: a as f64 * 0.3 + 0.01 * (s - T_START) as f64, y_km: 0.5, z_km: 0.7 });
        }
        rows.extend(p.tick(s as f64 + 1.05).predictions);
    }
    assert_eq!(rows.len(), 22, "11 aircraft, two ticks with full windows");
    let last: Vec<_> = rows.iter().filter(|r| r.t0 as i64 == T_START + 11).collect();
    assert_eq!(last.iter().filter(|r| r.scene_agents == 8).count(), 8);
    assert_eq!(last.iter().filter(|r| r.scene_agents == 3).count(), 3);
    assert_ne!(last[0].seed, last[10].seed);
}

#[test]
fn constant_velocity_is_zero_acceleration_verlet() {
    let obs: [[f64; 3]; 11] = std::array::from_fn(|t| [t as f64 * 0.1, 0.0, 0.5 + t as f64 * 0.01]);
    let cv = constant_velocity(&obs);
    assert!((cv[0][0] - 2.0).abs() < 1e-12, "x10 + (x10 - x0)");
    assert!((cv[11][0] - 13.0).abs() < 1e-12);
    assert!((cv[11][2] - (0.6 + 12.0 * 0.1)).abs() < 1e-12);
}


/// `input.mcu_host_predict`: `auto` predicts on the host until the firmware's predictions
/// come, stops while they keep coming (serving the firmware's), and starts again 10 s after
/// the last; `never` never, `always` always.
#[test]
fn host_prediction_falls_back_when_the_firmware_sends_none() {
    use crate::config::HostPredict;
    let make = |mode: HostPredict| {
        LivePipeline::new(
            PredictConfig { seed: 1234, host_predict: mode, ..PredictConfig::default() },
            Box::new(ConstantVelocity),
            PredictCounters::register(&crate::telemetry::Registry::new()),
            crate::site::Site::kbtp(),
        )
    };
    let traffic = Traffic::standard();
    let firmware_row = |t0: f64| PredictionRow {
        t0,
        address: 0xB00001,
        scene_agents: 1,
        model_id: "mcu:models/m4-all.tjq8".into(),
        seed: 7,
        samples: 1,
        wind: [0.0, 0.0],
        wind_status: crate::records::WindStatus::Missing,
        wind_age_s: None,
        points: vec![[[0.5, 0.5, 0.5]; 12]],
    };
    // auto: the firmware predicts from T_START + 50 to T_START + 80
    let mut p = make(HostPredict::Auto);
    let mut host = Vec::new();
    run(&mut p, &traffic, T_START + 120, |s, out, p| {
        if (T_START + 50..T_START + 80).contains(&s) {
            p.on_firmware_predictions(&[firmware_row(s as f64)], s as f64 + 1.05);
        }
        host.push((s, !out.predictions.is_empty()));
    });
    let predicted = |from: i64, to: i64| host.iter().filter(|(s, _)| (from..to).contains(s)).all(|(_, p)| *p);
    let silent = |from: i64, to: i64| host.iter().filter(|(s, _)| (from..to).contains(s)).all(|(_, p)| !*p);
    assert!(predicted(T_START + 15, T_START + 50), "before the firmware's predictions: the host's");
    assert!(silent(T_START + 51, T_START + 80), "while they come: none from the host");
    assert!(silent(T_START + 80, T_START + 90), "within 10 s of the last: still none");
    assert!(predicted(T_START + 91, T_START + 120), "10 s after the last: the host again");
    // the firmware's prediction is served, with its model id and seed
    let mut p = make(HostPredict::Never);
    let mut any = false;
    run(&mut p, &traffic, T_START + 60, |s, out, p| {
        any |= !out.predictions.is_empty();
        if s == T_START + 59 {
            p.on_firmware_predictions(&[firmware_row(s as f64)], s as f64 + 1.05);
        }
    });
    assert!(!any, "never: the host predicts nothing");
    let snap = p.snapshot((T_START + 60) as f64, std::time::Instant::now());
    let served = snap.predictions.iter().find(|a| a.hex == "b00001").expect("the firmware's prediction is served");
    assert_eq!((served.model_id.as_str(), served.seed), ("mcu:models/m4-all.tjq8", 7));
    let mut p = make(HostPredict::Always);
    let mut n = 0;
    run(&mut p, &traffic, T_START + 60, |s, out, p| {
        p.on_firmware_predictions(&[firmware_row(s as f64)], s as f64 + 1.05);
        n += usize::from(!out.predictions.is_empty());
    });
    assert!(n > 40, "always: the host predicts every second with history ({n})");
}

/// Nine aircraft make two scenes. By address order 0xA00001 and 0xA00009 would be split
/// (8 + 1); by proximity the two converging pairs share a scene and the five parked
/// aircraft make the other, so both pairs are assessed from their joint samples.
#[test]
fn alerts_cover_pairs_within_scenes_grouped_by_proximity() {
    let registry = crate::telemetry::Registry::new();
    let mut p = LivePipeline::new(PredictConfig { seed: 1234, ..PredictConfig::default() }, Box::new(ConstantVelocity), PredictCounters::register(&registry), crate::site::Site::kbtp())
        .with_alerts(crate::alerts::LevelSet::default(), &registry)
        .unwrap();
    let mut rows = Vec::new();
    let mut predictions = Vec::new();
    for s in T_START..T_START + 14 {
        let t = (s - T_START) as f64;
        // 0xA00001 and 0xA00009 head-on along y = 0, closing at 100 m/s
        p.on_track_point(0xA00001, s, RunwayPoint { x_km: -1.5 + 0.05 * t, y_km: 0.0, z_km: 0.6 });
        p.on_track_point(0xA00009, s, RunwayPoint { x_km: 1.5 - 0.05 * t, y_km: 0.0, z_km: 0.6 });
        // 0xA00002 and 0xA00003 head-on along y = 2 km
        p.on_track_point(0xA00002, s, RunwayPoint { x_km: -1.5 + 0.05 * t, y_km: 2.0, z_km: 0.6 });
        p.on_track_point(0xA00003, s, RunwayPoint { x_km: 1.5 - 0.05 * t, y_km: 2.0, z_km: 0.6 });
        // the rest parked 1 km apart to the south, 300 m higher
        for k in 4..=8u32 {
            p.on_track_point(0xA00000 + k, s, RunwayPoint { x_km: -3.0 + f64::from(k), y_km: -3.0, z_km: 0.9 });
        }
        let out = p.tick(s as f64 + 1.05);
        rows.extend(out.alerts);
        predictions.extend(out.predictions);
    }
    let last: Vec<_> = predictions.iter().filter(|r| r.t0 as i64 == T_START + 13).collect();
    let seed_of = |a: u32| last.iter().find(|r| r.address == a).map(|r| (r.seed, r.scene_agents)).unwrap();
    assert_eq!(last.len(), 9);
    assert_eq!(seed_of(0xA00001), seed_of(0xA00009), "the converging pair is one scene");
    assert_eq!(seed_of(0xA00001), seed_of(0xA00002));
    assert_eq!(seed_of(0xA00001).1, 4);
    assert_eq!(seed_of(0xA00004).1, 5);
    assert_ne!(seed_of(0xA00001).0, seed_of(0xA00004).0);
    let snap = p.snapshot(T_START as f64 + 14.05, Instant::now());
    let pairs: Vec<(&str, &str)> = snap.alerts.iter().map(|a| (a.hex_a.as_str(), a.hex_b.as_str())).collect();
    assert_eq!(pairs, vec![("a00001", "a00009"), ("a00002", "a00003")], "{:?}", snap.alerts);
    assert!(rows.iter().all(|r| r.model_id == "constant-velocity"));
    assert!(registry.value("trajaird_alerts_opened_total", &[("level", "advisory")]).is_some_and(|v| v >= 2.0));
}

/// Two formations of eight (addresses interleaved) pass each other head-on 100 m apart
/// vertically: each formation is one full scene, so every cross pair is split across the
/// scenes and still raises an alert, assessed at constant velocity.
#[test]
fn pairs_split_across_full_scenes_still_alert() {
    let registry = crate::telemetry::Registry::new();
    let mut p = LivePipeline::new(PredictConfig { seed: 1234, ..PredictConfig::default() }, Box::new(ConstantVelocity), PredictCounters::register(&registry), crate::site::Site::kbtp())
        .with_alerts(crate::alerts::LevelSet::default(), &registry)
        .unwrap();
    let mut predictions = Vec::new();
    for s in T_START..T_START + 14 {
        let t = (s - T_START) as f64;
        for k in 0..8u32 {
            let y = 0.01 * f64::from(k);
            p.on_track_point(0xA00000 + 2 * k, s, RunwayPoint { x_km: -2.0 + 0.05 * t, y_km: y, z_km: 0.6 });
            p.on_track_point(0xA00001 + 2 * k, s, RunwayPoint { x_km: 2.0 - 0.05 * t, y_km: y, z_km: 0.7 });
        }
        predictions.extend(p.tick(s as f64 + 1.05).predictions);
    }
    let last: Vec<_> = predictions.iter().filter(|r| r.t0 as i64 == T_START + 13).collect();
    assert_eq!(last.len(), 16);
    assert!(last.iter().all(|r| r.scene_agents == 8));
    let seed_of = |a: u32| last.iter().find(|r| r.address == a).unwrap().seed;
    assert!((0..8).all(|k| seed_of(0xA00000 + 2 * k) == seed_of(0xA00000)), "the even formation is one scene");
    assert!((0..8).all(|k| seed_of(0xA00001 + 2 * k) == seed_of(0xA00001)), "the odd formation is the other");
    assert_ne!(seed_of(0xA00000), seed_of(0xA00001));
    let snap = p.snapshot(T_START as f64 + 14.05, Instant::now());
    let cross = |a: &crate::live::ActiveAlert| {
        let (x, y) = (u32::from_str_radix(&a.hex_a, 16).unwrap(), u32::from_str_radix(&a.hex_b, 16).unwrap());
        x % 2 != y % 2
    };
    assert_eq!(snap.alerts.iter().filter(|a| cross(a)).count(), 64, "every cross pair: {:?}", snap.alerts.len());
}
