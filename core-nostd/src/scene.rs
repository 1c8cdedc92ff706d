//! Scene segmentation and Frame numbering as TrajAir does it, and the processed-row type.
//!
//! Follows `adsb_preprocess/process.py` (docs/reference/trajairnet.md 2.2/2.3):
//! - `interp_data`: `Frame = second - first_second`, the first 1 Hz second of the raw file
//!   (over all aircraft), so frames count seconds from the start of the recording file.
//! - `seg_and_save`: the 1 Hz rows of one raw file, in time order, are cut into scenes
//!   wherever two consecutive rows are more than 1 Frame apart (no aircraft in view). The
//!   row that starts the gap's far side is **dropped** (TrajAir's quirk, kept for fidelity),
//!   the scene counter is global over raw files, and each raw file starts a new scene.
//!   A row right after a dropped one that is again more than 1 s later opens yet another
//!   scene, which therefore stays empty, as in TrajAir.
//!
//! Caveat: the one untouched scene of the original release
//! (`../shared/data/trajair/original/7days1-scene-sample.txt`) has gaps of up to ~66 min
//! inside a single scene, so the released files were not cut by exactly this code; the
//! re-assembled 7days1 scenes all satisfy it. [`SceneSegmenter::with_max_gap`] makes the
//! threshold configurable for that reason.
//!
//! Rows are written `Frame ID x y z wind_x wind_y`, space separated; `ID` is the ICAO
//! address in decimal.

/// One processed row (`Frame ID x y z wind_x wind_y`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneRow {
    pub frame: i64,
    pub id: u32,
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
    pub wind_x: f64,
    pub wind_y: f64,
}

/// Where a row goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// Into scene number `n`.
    Scene(u32),
    /// Dropped: it is the first row after a break (TrajAir writes it nowhere).
    DroppedAtBreak,
}

/// Assigns rows (sorted by Frame) to scenes.
#[derive(Clone, Debug)]
pub struct SceneSegmenter {
    max_gap: i64,
    current: u32,
    last_frame: Option<i64>,
    breaks: u64,
}

impl SceneSegmenter {
    /// `first_scene`: the number of the first scene (TrajAir starts at 1).
    pub fn new(first_scene: u32) -> Self {
        Self::with_max_gap(first_scene, 1)
    }

    /// Breaks only where consecutive rows are more than `max_gap` frames apart.
    pub fn with_max_gap(first_scene: u32, max_gap: i64) -> Self {
        Self { max_gap, current: first_scene, last_frame: None, breaks: 0 }
    }

    /// The scene a row with `frame` belongs to. Rows must come in non-decreasing frame
    /// order; an earlier frame is treated like TrajAir treats it (a difference <= 1 keeps
    /// the scene).
    pub fn place(&mut self, frame: i64) -> Placement {
        let placement = match self.last_frame {
            Some(last) if frame.saturating_sub(last) > self.max_gap => {
                self.current = self.current.saturating_add(1);
                self.breaks += 1;
                Placement::DroppedAtBreak
            }
            _ => Placement::Scene(self.current),
        };
        self.last_frame = Some(frame);
        placement
    }

    /// The next raw file starts a new scene (TrajAir's `self.out += 1` after each file).
    pub fn next_file(&mut self) {
        self.current = self.current.saturating_add(1);
        self.last_frame = None;
    }

    /// The scene number the next row would join (without a break).
    pub fn current_scene(&self) -> u32 {
        self.current
    }

    /// How many breaks (and so dropped rows) so far.
    pub fn breaks(&self) -> u64 {
        self.breaks
    }
}

/// Frame numbers relative to the first 1 Hz second of a raw file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameClock {
    pub first_second: i64,
}

impl FrameClock {
    pub fn frame(&self, second: i64) -> i64 {
        second - self.first_second
    }
}

/// Why a processed row could not be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowError {
    /// Not exactly 7 whitespace-separated fields.
    FieldCount,
    /// A field is not a number (Frame/ID must be integers, possibly written `123.0`).
    BadNumber { field: u8 },
    /// A non-finite coordinate or wind.
    NotFinite { field: u8 },
}

/// Parses one `Frame ID x y z wind_x wind_y` line (CRLF tolerated). Frame and ID written as
/// floats (`31463.0`, as some copies do) are accepted when integral.
pub fn parse_row(line: &str) -> Result<SceneRow, RowError> {
    let mut fields = line.split_ascii_whitespace();
    let mut take = || fields.next().ok_or(RowError::FieldCount);
    let raw: [&str; 7] = [take()?, take()?, take()?, take()?, take()?, take()?, take()?];
    if fields.next().is_some() {
        return Err(RowError::FieldCount);
    }
    let float = |i: usize| -> Result<f64, RowError> {
        let v: f64 = raw
            .get(i)
            .and_then(|s| s.parse().ok())
            .ok_or(RowError::BadNumber { field: i as u8 })?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(RowError::NotFinite { field: i as u8 })
        }
    };
    let integer = |i: usize| -> Result<i64, RowError> {
        let s = raw.get(i).copied().unwrap_or("");
        if let Ok(v) = s.parse::<i64>() {
            return Ok(v);
        }
        let v = float(i)?;
        if libm::trunc(v) == v && libm::fabs(v) < 9.0e15 {
            Ok(v as i64)
        } else {
            Err(RowError::BadNumber { field: i as u8 })
        }
    };
    let id = integer(1)?;
    let id = u32::try_from(id).map_err(|_| RowError::BadNumber { field: 1 })?;
    Ok(SceneRow {
        frame: integer(0)?,
        id,
        x_km: float(2)?,
        y_km: float(3)?,
        z_km: float(4)?,
        wind_x: float(5)?,
        wind_y: float(6)?,
    })
}

impl core::fmt::Display for SceneRow {
    /// `Frame ID x y z wind_x wind_y` (no line end: TrajAir files use CRLF, the writer adds
    /// it). Floats print in shortest round-trip form, like Python's `repr`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} {} {:?} {:?} {:?} {:?} {:?}",
            self.frame, self.id, self.x_km, self.y_km, self.z_km, self.wind_x, self.wind_y
        )
    }
}
