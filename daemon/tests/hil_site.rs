//! Hardware-in-the-loop for issue 14 (any airfield), through `trajaird replay` -> pty ->
//! `trajaird run` on TrajAir scene 7days1-test-139 (3 aircraft):
//! - KBTP written out as a `[site]` configuration predicts bit for bit as the compiled-in
//!   default: the live predictions of the configured run equal, bit for bit, `eval --db`'s
//!   recomputation of its fixes with the built-in site (the database's `sites` rows removed,
//!   which is how a database from before the table is evaluated);
//! - the scene transplanted to another field (another latitude, longitude, runway heading and
//!   field elevation): synthesised with that field's geometry (`synth --config`, altitude
//!   above the field kept), replayed into a daemon configured for it; its fixes, its 1 Hz
//!   points and its predictions in that field's runway frame equal the KBTP run's within
//!   the CPR and altitude quanta and what they explain; the same with right-hand traffic on
//!   both ends and the scene mirrored (the model sees it mirrored back).
//!
//! The two runs read their bytes at different instants (scheduling), so the 1 Hz bins and
//! scenes are compared on one time base: the KBTP run's read times, given to the other
//! run's fixes frame by frame (both captures have the same frames at the same scene times;
//! only the positions inside differ). Each run's own live predictions are checked against
//! `eval --db` on its own database.
mod hil_support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use hil_support::*;
use trajair_core::frame::{LatLon, RunwayFrame};
use trajaird::config::Config;
use trajaird::predict::model::{Int8Predictor, SceneAgent};
use trajaird::records::FixRow;
use trajaird::site::{Site, SiteDescription};
use trajaird::store::read::Reader;

const BIN: &str = env!("CARGO_BIN_EXE_trajaird");
const SEED: u64 = 7;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A `[site]` table (with its `[[site.runway]]` ends) for a description.
fn site_toml(d: &SiteDescription) -> String {
    let mut s = format!(
        "[site]\nairport = \"{}\"\nfield_elevation_ft = {:?}\nframe_runway = \"{}\"\n",
        d.airport, d.field_elevation_ft, d.frame_runway
    );
    if let (Some(lat), Some(lon)) = (d.receiver_lat, d.receiver_lon) {
        s += &format!("receiver_lat = {lat:?}\nreceiver_lon = {lon:?}\n");
    }
    for r in &d.runway {
        let side = match r.pattern {
            trajaird::site::PatternSide::Left => "left",
            trajaird::site::PatternSide::Right => "right",
        };
        s += &format!(
            "\n[[site.runway]]\nident = \"{}\"\nlat = {:?}\nlon = {:?}\nelevation_ft = {:?}\npattern = \"{side}\"\n",
            r.ident, r.lat, r.lon, r.elevation_ft
        );
    }
    s
}

fn trajaird(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run trajaird")
}

/// Records `capture` through the real daemon (configured by `config`, if any): the database.
fn record(name: &str, capture: &Path, config: Option<&Path>) -> PathBuf {
    let dir = scratch(&format!("site-{name}"));
    let _load = Load::from_env(&dir);
    let cable = Cable::new(&dir);
    let speed = test_speed(10);
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    let mut flags = vec!["--no-window", "--debug-clock", &clock, "--seed", "7"];
    let config_arg;
    if let Some(c) = config {
        config_arg = c.display().to_string();
        flags.extend(["--config", &config_arg]);
    }
    let daemon = Daemon::start(&dir, &cable.dongle, &flags);
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    replay(capture, &cable.replay_tty, &["--speed", &speed.to_string()]);
    let frames = expected_frames(&std::fs::read(capture).unwrap(), &mut trajair_core::framing::BeastFramer::new()).len() as u64;
    daemon.wait_for("every frame stored", Duration::from_secs(60), |s| n(s, "store.frames_committed") >= frames);
    // Let the live loop close the last seconds before the daemon stops.
    std::thread::sleep(Duration::from_millis(500));
    assert!(daemon.stop().success());
    let db = dir.join("trajaird.sqlite");
    let report = eval_db(&db);
    let rows = prediction_rows(&db);
    assert!(rows > 100, "{name}: {rows} prediction rows");
    assert_eq!(report["scenes_incomplete_offline"], 0, "{name}: {report}");
    assert_eq!(report["live"]["predictions_equal"], rows, "{name}: live = eval --db: {report}");
    db
}

fn prediction_rows(db: &Path) -> i64 {
    let conn = rusqlite::Connection::open(db).unwrap();
    conn.query_row("SELECT count(*) FROM predictions", [], |r| r.get(0)).unwrap()
}

fn synth(scene: &Path, out: &Path, config: Option<&Path>, mirror: bool) {
    let mut c = Command::new(BIN);
    c.args(["synth", "--format", "beast", "--seed", "3", "--scene"]).arg(scene).arg("--out").arg(out);
    if let Some(config) = config {
        c.arg("--config").arg(config);
    }
    if mirror {
        c.arg("--mirror");
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "synth: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn kbtp_written_out_as_a_configuration_predicts_as_the_default() {
    let dir = scratch("site-kbtp-written-out");
    let config = dir.join("kbtp.toml");
    std::fs::write(&config, site_toml(&SiteDescription::kbtp())).unwrap();
    // `trajaird site` says the same of both, to the last digit.
    let default = trajaird(&["site"]);
    let written = trajaird(&["site", "--config", config.to_str().unwrap()]);
    assert!(default.status.success() && written.status.success());
    assert_eq!(String::from_utf8_lossy(&default.stdout), String::from_utf8_lossy(&written.stdout));

    let db = record("kbtp-config", &root().join("tests/captures/7days1-test-139.beast"), Some(&config));
    let stored = Reader::open(&db, 3, "test").unwrap().sites().unwrap();
    assert_eq!(stored.len(), 1);
    assert_eq!(stored[0].1, SiteDescription::kbtp(), "the configured site is stored as written");
    // The same fixes recomputed with the compiled-in site: bit for bit the live predictions.
    let copy = dir.join("without-site.sqlite");
    std::fs::copy(&db, &copy).unwrap();
    rusqlite::Connection::open(&copy).unwrap().execute("DELETE FROM sites", []).unwrap();
    let report = eval_db(&copy);
    let rows = prediction_rows(&db);
    assert_eq!(report["live"]["predictions_equal"], rows, "{report}");
    assert_eq!(report["live"]["predictions_differ"], 0, "{report}");
    eprintln!("KBTP written out: {rows} live prediction rows bit-identical to the built-in site's");
}

/// A field unlike KBTP: 34.85 N 111.79 W, runway 03/21 (true bearing 033 degrees, 1.56 km),
/// field elevation 4,830 ft (the geometry of Sedona, KSEZ, approximately). The receiver sits
/// where KBTP's does in the runway frame (mirrored with the scene), so TrajAir's 5 km range
/// filter keeps the same points.
fn other_field(right_hand: bool) -> SiteDescription {
    let centre = LatLon::new(34.8486, -111.7885);
    let bearing = 33.0;
    let half = 780.0;
    let t03 = trajair_core::frame::geodesic_direct(centre, bearing + 180.0, half).unwrap();
    let t21 = trajair_core::frame::geodesic_direct(centre, bearing, half).unwrap();
    let pattern = if right_hand { trajaird::site::PatternSide::Right } else { trajaird::site::PatternSide::Left };
    let end = |ident: &str, p: LatLon| trajaird::site::RunwayEnd { ident: ident.into(), lat: p.lat_deg, lon: p.lon_deg, elevation_ft: 4830.0, pattern };
    let mut d = SiteDescription {
        airport: "KSEZ".into(),
        field_elevation_ft: 4830.0,
        receiver_lat: None,
        receiver_lon: None,
        frame_runway: "03".into(),
        runway: vec![end("03", t03), end("21", t21)],
    };
    // KBTP's receiver in its runway frame, placed at the same point of this field's frame
    // (twice: the frame is centred on the receiver, so the second pass settles it).
    let kbtp = RunwayFrame::kbtp();
    let r = kbtp.to_runway(kbtp.site().receiver, 0.0).unwrap();
    let y = if right_hand { -r.y_km } else { r.y_km };
    for _ in 0..2 {
        let frame = Site::build(&d).unwrap().frame;
        let p = frame.to_lat_lon(r.x_km, y).unwrap();
        d.receiver_lat = Some(p.lat_deg);
        d.receiver_lon = Some(p.lon_deg);
    }
    d
}

/// `(address, [x, y, z] km)` of every fix, in the site's runway frame, in stored order.
fn fixes_in_frame(fixes: &[FixRow], site: &Site) -> Vec<(u32, [f64; 3])> {
    fixes
        .iter()
        .map(|f| {
            let p = site.frame.to_runway(LatLon::new(f.lat, f.lon), f64::from(f.alt_baro_ft.unwrap())).unwrap();
            (f.address, [p.x_km, p.y_km, p.z_km])
        })
        .collect()
}

/// The 1 Hz points (address -> second -> point) of the fixes through the live resampler.
fn one_hz(fixes: &[FixRow], site: &Site) -> BTreeMap<u32, BTreeMap<i64, [f64; 3]>> {
    let mut r = trajaird::predict::resampler(site);
    let mut out: BTreeMap<u32, BTreeMap<i64, [f64; 3]>> = BTreeMap::new();
    let mut keep = |p: trajair_core::resample::TrackPoint| {
        out.entry(p.address).or_default().insert(p.second, [p.point.x_km, p.point.y_km, p.point.z_km]);
    };
    for f in fixes {
        if let Some(s) = trajaird::predict::sample_of(f) {
            let _ = r.push(&s, &mut keep);
        }
    }
    r.flush(&mut keep);
    out
}

/// Every scene (second T, the aircraft with the 11 points T-10..=T) predicted as the live
/// loop does without a METAR: 5 samples, seed of the second, the site's model view.
fn predictions(tracks: &BTreeMap<u32, BTreeMap<i64, [f64; 3]>>, site: &Site) -> BTreeMap<(i64, u32), Vec<[[f64; 3]; 12]>> {
    let mut model = Int8Predictor::default_model().unwrap();
    let seconds: std::collections::BTreeSet<i64> = tracks.values().flat_map(|t| t.keys().copied()).collect();
    let mut out = BTreeMap::new();
    for &t in &seconds {
        let agents: Vec<SceneAgent> = tracks
            .iter()
            .filter_map(|(&address, track)| {
                let mut obs = [[0.0; 3]; 11];
                for (k, slot) in obs.iter_mut().enumerate() {
                    *slot = *track.get(&(t - 10 + k as i64))?;
                }
                Some(SceneAgent { address, obs, wind: [0.0, 0.0] })
            })
            .collect();
        if agents.is_empty() {
            continue;
        }
        let seed = trajaird::predict::scene_seed(SEED, t, 0);
        let samples = trajaird::predict::predict_in_site(&mut model, &site.model_view, &agents, 5, seed).unwrap();
        for (a, agent) in agents.iter().enumerate() {
            out.insert((t, agent.address), samples.iter().map(|s| s[a]).collect());
        }
    }
    out
}

fn distance(a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(), (a[2] - b[2]).abs())
}

#[test]
fn kbtp_scene_transplanted_to_another_field_predicts_as_at_kbtp() {
    let dir = scratch("site-transplant");
    let scene = root().join("tests/captures/7days1-test-139.txt");
    let kbtp_capture = dir.join("kbtp.beast");
    synth(&scene, &kbtp_capture, None, false);
    let kbtp_db = record("transplant-kbtp", &kbtp_capture, None);
    let kbtp = Site::kbtp();
    let kbtp_fixes = Reader::open(&kbtp_db, 3, "test").unwrap().fixes().unwrap();
    let kbtp_points = fixes_in_frame(&kbtp_fixes, &kbtp);
    let kbtp_1hz = one_hz(&kbtp_fixes, &kbtp);
    let kbtp_predictions = predictions(&kbtp_1hz, &kbtp);
    assert!(kbtp_predictions.len() > 300, "{} predicted aircraft-seconds", kbtp_predictions.len());

    let (dir, scene, kbtp, kbtp_fixes, kbtp_points, kbtp_1hz, kbtp_predictions) = (&dir, &scene, &kbtp, &kbtp_fixes, &kbtp_points, &kbtp_1hz, &kbtp_predictions);
    // The two fields run side by side, each with its own daemon, pty and database.
    std::thread::scope(|threads| {
        let runs: Vec<_> = [false, true]
            .into_iter()
            .map(|right_hand| threads.spawn(move || {
        let name = if right_hand { "ksez-right-mirrored" } else { "ksez-left" };
        let description = other_field(right_hand);
        let config = dir.join(format!("{name}.toml"));
        std::fs::write(&config, site_toml(&description)).unwrap();
        let site = Site::build(&Config::from_file(&config).unwrap().site.description()).unwrap();
        assert_eq!(site.model_view.mirror, right_hand);
        assert!((site.frame.x_bearing_deg() - 33.0).abs() < 0.1, "{}", site.frame.x_bearing_deg());
        let shown = trajaird(&["site", "--config", config.to_str().unwrap()]);
        assert!(shown.status.success(), "{}", String::from_utf8_lossy(&shown.stderr));
        let capture = dir.join(format!("{name}.beast"));
        synth(scene, &capture, Some(&config), right_hand);
        let db = record(name, &capture, Some(&config));
        let mut fixes = Reader::open(&db, 3, "test").unwrap().fixes().unwrap();
        assert_eq!(fixes.len(), kbtp_fixes.len(), "{name}: one fix per KBTP fix");
        let mirror = |p: [f64; 3]| if right_hand { [p[0], -p[1], p[2]] } else { p };
        // The field's altitude shift: z above this field equals z above KBTP.
        let shift = site.model_view.z_shift_km;

        // Fixes: the same aircraft, frame by frame, within the CPR and altitude quanta.
        let (mut fix_h, mut fix_z) = (0.0f64, 0.0f64);
        for ((a, p), (b, q)) in fixes_in_frame(&fixes, &site).iter().zip(kbtp_points.iter()) {
            assert_eq!(a, b);
            let (h, z) = distance(mirror(*p), [q[0], q[1], q[2] + shift]);
            (fix_h, fix_z) = (fix_h.max(h), fix_z.max(z));
        }
        // Airborne CPR: 17 bits of a 6 (even) or 6.1 (odd) degree zone, about 5.1 m in
        // latitude and, at these latitudes, about 5 m in longitude per quantum; each capture
        // rounds to its own grid, so two fixes differ by at most one quantum per axis. Gillham
        // or Q-bit altitudes are 25 ft steps; the two fields' elevations differ by 3,582 ft,
        // not a multiple of 25, so two altitudes differ by at most one step (7.62 m).
        assert!(fix_h < 0.0075, "{name}: fixes differ by {:.1} m horizontally", fix_h * 1e3);
        assert!(fix_z < 0.00763, "{name}: fixes differ by {:.1} m in altitude", fix_z * 1e3);

        // 1 Hz points, on the KBTP run's time base.
        for (f, k) in fixes.iter_mut().zip(kbtp_fixes.iter()) {
            f.time = k.time;
        }
        let points = one_hz(&fixes, &site);
        assert_eq!(points.keys().collect::<Vec<_>>(), kbtp_1hz.keys().collect::<Vec<_>>(), "{name}: the same aircraft");
        let (mut hz_h, mut hz_z, mut compared) = (0.0f64, 0.0f64, 0usize);
        for (address, track) in &points {
            let other = &kbtp_1hz[address];
            assert_eq!(track.keys().collect::<Vec<_>>(), other.keys().collect::<Vec<_>>(), "{name} {address:06x}: the same seconds");
            for (s, p) in track {
                let q = other[s];
                let (h, z) = distance(mirror(*p), [q[0], q[1], q[2] + shift]);
                (hz_h, hz_z, compared) = (hz_h.max(h), hz_z.max(z), compared + 1);
            }
        }
        // A 1 Hz point is the mean of its second's fixes: within the fixes' bound.
        assert!(hz_h <= fix_h + 1e-9 && hz_z <= fix_z + 1e-9, "{name}: 1 Hz points {hz_h} / {hz_z} km");

        // Predictions in this field's frame against the KBTP run's; and, for scale, what the
        // same scenes give without the model view (the field's own altitudes and sides shown
        // to the model as they are).
        let predicted = predictions(&points, &site);
        assert_eq!(predicted.keys().collect::<Vec<_>>(), kbtp_predictions.keys().collect::<Vec<_>>(), "{name}: the same scenes");
        let unmapped = predictions(&points, &Site { model_view: trajaird::site::ModelView::IDENTITY, ..site.clone() });
        let differences = |predicted: &BTreeMap<(i64, u32), Vec<[[f64; 3]; 12]>>| {
            let mut d: Vec<f64> = Vec::new();
            for (key, samples) in predicted {
                for (s, k) in samples.iter().zip(&kbtp_predictions[key]) {
                    for (p, q) in s.iter().zip(k) {
                        let (h, z) = distance(mirror(*p), [q[0], q[1], q[2] + shift]);
                        d.push((h * h + z * z).sqrt());
                    }
                }
            }
            d.sort_by(f64::total_cmp);
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            (mean, d[d.len() / 2], d[d.len() * 99 / 100], d[d.len() - 1])
        };
        let (mean, median, p99, max) = differences(&predicted);
        let (raw_mean, raw_median, _, _) = differences(&unmapped);
        // The control: the KBTP run's own 1 Hz points moved by deterministic noise as large
        // as the differences measured above (uniform within +-hz_h/sqrt 2 per horizontal axis,
        // +-hz_z in altitude), predicted again. How far the model's futures move for inputs
        // moved that much at KBTP is what the transplant's input differences explain.
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut noise = |scale: f64| {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng as f64 / u64::MAX as f64 * 2.0 - 1.0) * scale
        };
        let noisy: BTreeMap<u32, BTreeMap<i64, [f64; 3]>> = kbtp_1hz
            .iter()
            .map(|(a, t)| (*a, t.iter().map(|(s, p)| (*s, [p[0] + noise(hz_h / 2f64.sqrt()), p[1] + noise(hz_h / 2f64.sqrt()), p[2] + noise(hz_z)])).collect()))
            .collect();
        let control = predictions(&noisy, kbtp);
        let control_differences = {
            let mut d: Vec<f64> = Vec::new();
            for (key, samples) in &control {
                for (s, k) in samples.iter().zip(&kbtp_predictions[key]) {
                    for (p, q) in s.iter().zip(k) {
                        let (h, z) = distance(*p, *q);
                        d.push((h * h + z * z).sqrt());
                    }
                }
            }
            d.sort_by(f64::total_cmp);
            (d.iter().sum::<f64>() / d.len() as f64, d[d.len() / 2])
        };
        let (control_mean, control_median) = control_differences;
        // A constant-velocity forecast of the same inputs: how much 120 s of extrapolation
        // amplifies metre-sized input differences, with no learned part.
        let cv = |tracks: &BTreeMap<u32, BTreeMap<i64, [f64; 3]>>, view: &trajaird::site::ModelView| -> BTreeMap<(i64, u32), [[f64; 3]; 12]> {
            kbtp_predictions
                .keys()
                .map(|&(t, a)| {
                    let track = &tracks[&a];
                    let obs: [[f64; 3]; 11] = std::array::from_fn(|k| view.to_model(track[&(t - 10 + k as i64)]));
                    ((t, a), trajair_core::protocol::constant_velocity(&obs))
                })
                .collect()
        };
        let (cv_site, cv_kbtp) = (cv(&points, &site.model_view), cv(kbtp_1hz, &kbtp.model_view));
        let cv_max = cv_site
            .iter()
            .flat_map(|(key, t)| t.iter().zip(&cv_kbtp[key]).map(|(p, q)| {
                let (h, z) = distance(*p, *q);
                (h * h + z * z).sqrt()
            }))
            .fold(0.0f64, f64::max);
        eprintln!(
            "{name}: {compared} 1 Hz points; fixes within {:.1} m horizontally / {:.1} m in altitude, 1 Hz points within {:.1} / {:.1} m; \
             {} predicted aircraft-seconds x 5 samples x 12 points against the KBTP run's: mean {:.1} m, median {:.1} m, p99 {:.0} m, largest {:.0} m \
             (the KBTP run's inputs moved as much: mean {:.1} m, median {:.1} m; constant velocity on the same inputs: largest {:.0} m; without the model view: mean {:.0} m, median {:.0} m)",
            fix_h * 1e3, fix_z * 1e3, hz_h * 1e3, hz_z * 1e3, predicted.len(), mean * 1e3, median * 1e3, p99 * 1e3, max * 1e3,
            control_mean * 1e3, control_median * 1e3, cv_max * 1e3, raw_mean * 1e3, raw_median * 1e3
        );
        // Explained: the futures move no more than the KBTP run's own when its inputs move by
        // the same amount (a margin for the noise being another draw). Without the model view
        // (the field's altitudes shown as they are, a right-hand pattern unmirrored) they are
        // those of another world.
        assert!(mean < 1.5 * control_mean + 0.005, "{name}: mean prediction difference {:.1} m, control {:.1} m", mean * 1e3, control_mean * 1e3);
        assert!(median < 1.5 * control_median + 0.005, "{name}: median prediction difference {:.1} m, control {:.1} m", median * 1e3, control_median * 1e3);
        assert!(raw_median > 3.0 * median, "{name}: the model view makes no difference ({raw_median} vs {median} km)");
            }))
            .collect();
        for run in runs {
            run.join().expect("a transplant run failed (its panic is above)");
        }
    });
}

/// Each bad `[site]` is refused by `trajaird site` (and the daemon, which builds the same
/// value) with a message that names the fault.
#[test]
fn bad_sites_are_refused_with_their_message() {
    let dir = scratch("site-bad");
    let kbtp = site_toml(&SiteDescription::kbtp());
    let cases: [(&str, String, &str); 5] = [
        ("far threshold", kbtp.replacen("\nlat = 40.", "\nlat = 40.2", 1), "km from the receiver, more than 10 km"),
        ("one point", {
            let d = SiteDescription::kbtp();
            let mut d2 = d.clone();
            d2.runway[1].lat = d.runway[0].lat;
            d2.runway[1].lon = d.runway[0].lon;
            site_toml(&d2)
        }, "both thresholds are at one point"),
        ("pattern side", kbtp.replacen("pattern = \"left\"", "pattern = \"upwind\"", 1), "unknown variant `upwind`"),
        ("latitude", kbtp.replacen("\nlat = 40.", "\nlat = 140.", 1), "out of range"),
        ("frame runway", kbtp.replacen("frame_runway = \"08\"", "frame_runway = \"13\"", 1), "site.frame_runway \"13\" is not one of the site.runway idents (08, 26)"),
    ];
    for (what, text, message) in &cases {
        let path = dir.join(format!("{}.toml", what.replace(' ', "-")));
        std::fs::write(&path, text).unwrap();
        let out = trajaird(&["site", "--config", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{what}: accepted");
        assert!(err.contains(message), "{what}: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
        // `run --check-config` refuses it the same way.
        let check = trajaird(&["run", "--config", path.to_str().unwrap(), "--device", "/dev/null", "--check-config"]);
        assert!(!check.status.success(), "{what}: run --check-config accepted");
        assert!(String::from_utf8_lossy(&check.stderr).contains(message), "{what}: {}", String::from_utf8_lossy(&check.stderr));
    }
}
