//! Scene segmentation (TrajAir's seg_and_save rules) and the processed-row parser.
use trajair_core::scene::{parse_row, FrameClock, Placement, RowError, SceneSegmenter};

#[test]
fn a_gap_of_more_than_one_frame_starts_a_scene_and_drops_its_first_row() {
    let mut s = SceneSegmenter::new(1);
    let frames = [0, 0, 1, 2, 2, 5, 5, 6, 9, 12, 13];
    let placed: Vec<Placement> = frames.iter().map(|&f| s.place(f)).collect();
    use Placement::*;
    assert_eq!(
        placed,
        vec![Scene(1), Scene(1), Scene(1), Scene(1), Scene(1), DroppedAtBreak, Scene(2), Scene(2), DroppedAtBreak, DroppedAtBreak, Scene(4)]
    );
    assert_eq!(s.breaks(), 3);
    assert_eq!(s.current_scene(), 4, "scene 3 stayed empty, as in TrajAir");
    s.next_file();
    assert_eq!(s.place(100), Scene(5));
    assert_eq!(s.place(101), Scene(5));
}

#[test]
fn frames_count_from_the_first_second_of_the_file() {
    let c = FrameClock { first_second: 1_600_000_000 };
    assert_eq!(c.frame(1_600_031_463), 31_463);
}

#[test]
fn rows_parse_in_both_original_and_float_forms() {
    let r = parse_row("31463 10561439 0.8047071209920755 0.23950608471487106 0.3048 -0.7988559315902777 -2.445003484775232\r").unwrap();
    assert_eq!((r.frame, r.id), (31463, 10561439));
    assert_eq!(r.z_km, 0.3048);
    let r = parse_row("31463.0 10561439.0 0.8 0.2 0.3 0 0").unwrap();
    assert_eq!((r.frame, r.id), (31463, 10561439));
    assert_eq!(parse_row("1 2 3"), Err(RowError::FieldCount));
    assert_eq!(parse_row("1 2 3 4 5 6 7 8"), Err(RowError::FieldCount));
    assert_eq!(parse_row("1 x 3 4 5 6 7"), Err(RowError::BadNumber { field: 1 }));
    assert_eq!(parse_row("1.5 2 3 4 5 6 7"), Err(RowError::BadNumber { field: 0 }));
    assert_eq!(parse_row("1 -2 3 4 5 6 7"), Err(RowError::BadNumber { field: 1 }));
    assert_eq!(parse_row("1 2 NaN 4 5 6 7"), Err(RowError::NotFinite { field: 2 }));
}

/// Every 7days1 scene file is one segment by the seg_and_save rule. (The untouched original
/// sample in ../shared/data/trajair/original does contain gaps of minutes inside one scene,
/// so the original release was not cut by exactly this rule; see the module comment.)
#[test]
#[ignore = "needs ../shared"]
fn every_7days1_scene_is_a_single_segment() {
    let base = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/trajair/");
    let mut files = Vec::new();
    for split in ["train", "test"] {
        for e in std::fs::read_dir(format!("{base}7days1/{split}")).unwrap() {
            files.push(e.unwrap().path());
        }
    }
    let mut rows_total = 0usize;
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let mut frames: Vec<i64> = text.lines().map(|l| parse_row(l).unwrap().frame).collect();
        frames.sort();
        let mut s = SceneSegmenter::new(1);
        for f in &frames {
            assert_eq!(s.place(*f), Placement::Scene(1), "{path:?} frame {f}");
        }
        rows_total += frames.len();
    }
    assert!(rows_total > 300_000, "{rows_total}");
}

#[test]
fn the_break_threshold_is_configurable() {
    let mut s = SceneSegmenter::with_max_gap(1, 600);
    assert_eq!(s.place(3232), Placement::Scene(1));
    assert_eq!(s.place(3611), Placement::Scene(1));
    assert_eq!(s.place(5191), Placement::DroppedAtBreak);
}

#[test]
fn rows_print_and_parse_back_exactly() {
    let line = "31463 10561439 0.8047071209920755 0.23950608471487106 0.3048 -0.7988559315902777 -2.445003484775232";
    let row = parse_row(line).unwrap();
    assert_eq!(row.to_string(), line);
    let calm = trajair_core::scene::SceneRow { wind_x: 0.0, wind_y: -0.0, ..row };
    assert_eq!(parse_row(&calm.to_string()).unwrap(), calm);
    assert!(calm.to_string().ends_with(" 0.0 -0.0"));
}

/// Bounded seeded mutation fuzz of the row parser: never panics, and what it accepts is
/// finite and prints back to something it accepts again.
#[test]
fn fuzz_row_parser() {
    let seed_line = b"31463 10561439 0.8047071209920755 0.23950608471487106 0.3048 -0.7988559315902777 -2.445003484775232\r";
    let alphabet = b"0123456789.-+eE \t\rNaInf,x";
    let mut s = 0x00C0_FFEE_u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut accepted = 0;
    for _ in 0..100_000 {
        let mut b = seed_line.to_vec();
        for _ in 0..1 + next() % 4 {
            let i = (next() as usize) % (b.len() + 1);
            let c = alphabet[(next() as usize) % alphabet.len()];
            match next() % 3 {
                0 if i < b.len() => b[i] = c,
                1 => b.insert(i, c),
                _ if i < b.len() => {
                    b.remove(i);
                }
                _ => {}
            }
        }
        let Ok(text) = std::str::from_utf8(&b) else { continue };
        if let Ok(row) = parse_row(text) {
            accepted += 1;
            assert!(row.x_km.is_finite() && row.wind_y.is_finite());
            assert_eq!(parse_row(&row.to_string()), Ok(row));
        }
    }
    assert!(accepted > 10_000, "{accepted}");
}
