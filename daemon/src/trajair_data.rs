//! TrajAir processed scene files (`Frame ID x y z wind_x wind_y`, space separated, CRLF or
//! LF, no header; `docs/reference/trajairnet.md` 2.2) and the paper's window protocol
//! (castacks/trajairnet `TrajectoryDataset`, trajairnet.md 1.2): windows of 11 observed +
//! 120 future frames slide over the file's distinct frames **by index** with a stride; an
//! agent counts only if present in all 131 frames; observations are frames 0..=10 and the
//! targets frames 20, 30, ..., 130 of the window.
use std::collections::HashMap;
use std::path::Path;

/// Observed frames per window (the core's protocol).
pub const OBS_LEN: usize = trajair_core::protocol::OBSERVED_POINTS;
/// Future frames per window.
pub const PRED_LEN: usize = trajair_core::protocol::HORIZON_S;
/// Keep every `PRED_STEP`-th future frame.
pub const PRED_STEP: usize = trajair_core::protocol::PREDICTION_STEP_S;
/// Target points per agent.
pub const PRED_POINTS: usize = trajair_core::protocol::PREDICTED_POINTS;
const SEQ_LEN: usize = OBS_LEN + PRED_LEN;

/// A scene file or directory could not be read.
#[derive(Debug)]
pub enum DataError {
    Io(std::path::PathBuf, std::io::Error),
}

impl std::error::Error for DataError {}

impl std::fmt::Display for DataError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DataError::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct Row {
    id: u32,
    xyz: [f64; 3],
    wind: [f64; 2],
}

/// One agent of one window.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowAgent {
    pub id: u32,
    pub obs: [[f64; 3]; OBS_LEN],
    pub wind: [[f64; 2]; OBS_LEN],
    pub target: [[f64; 3]; PRED_POINTS],
}

/// One scene file: rows grouped by distinct frame (ascending).
pub struct SceneFile {
    frames: Vec<Vec<Row>>,
    /// The frame number (seconds at 1 Hz) of each entry of `frames`.
    frame_ids: Vec<i64>,
    /// Lines that did not parse (counted, not fatal).
    pub bad_lines: usize,
}

impl SceneFile {
    pub fn load(path: &Path) -> Result<Self, DataError> {
        let text = std::fs::read_to_string(path).map_err(|e| DataError::Io(path.to_path_buf(), e))?;
        Ok(Self::parse(&text))
    }

    pub fn parse(text: &str) -> Self {
        let mut rows: Vec<(i64, usize, Row)> = Vec::new();
        let mut bad_lines = 0;
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let mut v = [0f64; 7];
            let mut count = 0;
            for (i, field) in line.split_whitespace().enumerate() {
                if i < 7 {
                    v[i] = field.parse().unwrap_or(f64::NAN);
                }
                count += 1;
            }
            if count != 7 || v.iter().any(|x| !x.is_finite()) || v[1] < 0.0 || v[1] > u32::MAX as f64 {
                bad_lines += 1;
                continue;
            }
            rows.push((v[0].round() as i64, n, Row { id: v[1] as u32, xyz: [v[2], v[3], v[4]], wind: [v[5], v[6]] }));
        }
        rows.sort_by_key(|r| (r.0, r.1));
        let mut frames: Vec<Vec<Row>> = Vec::new();
        let mut frame_ids = Vec::new();
        let mut last = None;
        for (f, _, r) in rows {
            if last != Some(f) {
                frames.push(Vec::new());
                frame_ids.push(f);
                last = Some(f);
            }
            if let Some(fr) = frames.last_mut() {
                fr.push(r);
            }
        }
        SceneFile { frames, frame_ids, bad_lines }
    }

    /// The windows at `stride` (the reference's `skip`), each with its fully present
    /// agents sorted by ID; windows without any such agent are not returned.
    pub fn windows(&self, stride: usize) -> Vec<Vec<WindowAgent>> {
        self.timed_windows(stride).into_iter().map(|(_, agents)| agents).collect()
    }

    /// [`Self::windows`] with each window's present: the frame number of its last observed
    /// frame (index 10).
    pub fn timed_windows(&self, stride: usize) -> Vec<(i64, Vec<WindowAgent>)> {
        let stride = stride.max(1);
        let n = self.frames.len();
        // run[f][id]: consecutive frames from f in which id appears exactly once
        let mut run: Vec<HashMap<u32, usize>> = vec![HashMap::new(); n];
        for f in (0..n).rev() {
            let mut count: HashMap<u32, usize> = HashMap::new();
            for r in &self.frames[f] {
                *count.entry(r.id).or_default() += 1;
            }
            let mut here = HashMap::new();
            for (id, c) in count {
                if c == 1 {
                    let next = if f + 1 < n { run[f + 1].get(&id).copied().unwrap_or(0) } else { 0 };
                    here.insert(id, 1 + next);
                }
            }
            run[f] = here;
        }
        let mut out = Vec::new();
        let mut idx = 0;
        while idx + SEQ_LEN <= n {
            let mut ids: Vec<u32> = run[idx].iter().filter(|(_, &len)| len >= SEQ_LEN).map(|(&id, _)| id).collect();
            ids.sort_unstable();
            if !ids.is_empty() {
                let agents = ids
                    .iter()
                    .map(|&id| {
                        let row = |f: usize| *self.frames[idx + f].iter().find(|r| r.id == id).expect("present by run length");
                        let mut a = WindowAgent { id, obs: [[0.0; 3]; OBS_LEN], wind: [[0.0; 2]; OBS_LEN], target: [[0.0; 3]; PRED_POINTS] };
                        for t in 0..OBS_LEN {
                            let r = row(t);
                            a.obs[t] = r.xyz;
                            a.wind[t] = r.wind;
                        }
                        for k in 0..PRED_POINTS {
                            a.target[k] = row(OBS_LEN + PRED_STEP - 1 + k * PRED_STEP).xyz;
                        }
                        a
                    })
                    .collect();
                out.push((self.frame_ids[idx + OBS_LEN - 1], agents));
            }
            idx += stride;
        }
        out
    }
}

impl SceneFile {
    /// Every agent's positions by frame number, ascending, over the whole file (the
    /// frames in which it appears exactly once; a duplicated frame is left out, as the
    /// windows leave it out).
    pub fn tracks(&self) -> std::collections::BTreeMap<u32, Vec<(i64, [f64; 3])>> {
        let mut out: std::collections::BTreeMap<u32, Vec<(i64, [f64; 3])>> = std::collections::BTreeMap::new();
        for (frame, rows) in self.frame_ids.iter().zip(&self.frames) {
            for r in rows {
                if rows.iter().filter(|o| o.id == r.id).count() == 1 {
                    out.entry(r.id).or_default().push((*frame, r.xyz));
                }
            }
        }
        out
    }
}

/// The `.txt` scene files of a directory, sorted by name.
pub fn scene_files(dir: &Path) -> Result<Vec<std::path::PathBuf>, DataError> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| DataError::Io(dir.to_path_buf(), e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    v.sort();
    Ok(v)
}

/// The paper's constant-velocity baseline (the live loop's `ConstantVelocity`): zero-
/// acceleration Verlet from obs 0 and 10, `p_k = x10 + k (x10 - x0)`.
pub fn constant_velocity(a: &WindowAgent) -> [[f64; 3]; PRED_POINTS] {
    trajair_core::protocol::constant_velocity(&a.obs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_original_and_float_layouts_and_counts_bad_lines() {
        let text = "3166 10561439 1.5 2.5 0.9 1.0 -2.0\r\n3166.0 10561439.0 1.5 2.5 0.9 1.0 -2.0\nbad\n1 2 3\n4 5 6 7 8 9 nan\n";
        let f = SceneFile::parse(text);
        assert_eq!(f.bad_lines, 3);
        assert_eq!(f.frames.len(), 1);
        assert_eq!(f.frames[0].len(), 2);
        assert_eq!(f.frames[0][0].id, 10561439);
    }

    #[test]
    fn agents_with_gaps_or_duplicates_do_not_count() {
        let mut s = String::new();
        for f in 0..131 {
            s.push_str(&format!("{f} 1 0 0 0 0 0\n"));
            if f != 60 {
                s.push_str(&format!("{f} 2 0 0 0 0 0\n")); // agent 2 misses a frame
            }
            s.push_str(&format!("{f} 3 0 0 0 0 0\n"));
            if f == 70 {
                s.push_str(&format!("{f} 3 1 1 1 0 0\n")); // agent 3 twice in one frame
            }
        }
        let w = SceneFile::parse(&s).windows(1);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].iter().map(|a| a.id).collect::<Vec<_>>(), vec![1]);
    }

    #[test]
    fn timed_windows_carry_the_present_frame_and_tracks_skip_duplicates() {
        let mut s = String::new();
        for f in 0..140 {
            let frame = if f < 50 { 1000 + f } else { 1005 + f }; // a 5 s gap after frame 1049
            s.push_str(&format!("{frame} 1 {f} 0 0 0 0\n"));
            if f == 3 {
                s.push_str(&format!("{frame} 1 9 9 9 0 0\n"));
            }
        }
        let file = SceneFile::parse(&s);
        let w = file.timed_windows(1);
        // the duplicate at index 3: windows start at indices 4..=9, the first present is index 14
        assert_eq!(w.len(), 6);
        assert_eq!(w[0].0, 1014);
        assert_eq!(w[5].0, 1019);
        assert_eq!(w[0].1[0].obs[10][0], 14.0);
        let tracks = file.tracks();
        let t = &tracks[&1];
        assert_eq!(t.len(), 139);
        assert!(t.iter().all(|(f, _)| *f != 1003));
        assert_eq!(t.last().unwrap().0, 1005 + 139);
    }

    /// Bounded fuzz: 100,000 random lines of digits, signs, dots, spaces and junk.
    #[test]
    fn random_input_never_panics() {
        let mut x = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let alphabet = b"0123456789 .-eE\r\nnax+";
        let mut text = String::new();
        for _ in 0..100_000 {
            let len = (next() % 40) as usize;
            for _ in 0..len {
                text.push(alphabet[(next() % alphabet.len() as u64) as usize] as char);
            }
            text.push('\n');
            if text.len() > 200_000 {
                let f = SceneFile::parse(&text);
                let _ = f.windows(1 + (next() % 3) as usize);
                text.clear();
            }
        }
        let f = SceneFile::parse(&text);
        let _ = f.windows(1);
    }
}
