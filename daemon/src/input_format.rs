//! The input formats a receiver speaks, one enum for the whole daemon: what the store
//! records in `raw_frames.format` (table `input_formats`), what `--format` and
//! `input.format` name, and the factory of the core's push framers, plus the auto-detection
//! that picks one from the first bytes.
//!
//! Layer: data (the framers are the core's).
use trajair_core::framing::{AvrFramer, BeastFramer, Dump978Framer, Framer, Gdl90Framer};

/// Input formats, with the codes of table `input_formats`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum InputFormat {
    /// Mode-S Beast binary (0x1a framing).
    Beast = 0,
    /// AVR text (`*hex;`, `@ts hex;`, `<ts sig hex;`).
    Avr = 1,
    /// dump978 / pingEFB UAT text (`-hex;`, `+hex;`).
    Uat = 2,
    /// GDL 90 binary (0x7e flags).
    Gdl90 = 3,
}

impl InputFormat {
    pub const ALL: [InputFormat; 4] = [InputFormat::Beast, InputFormat::Avr, InputFormat::Uat, InputFormat::Gdl90];

    /// The name used on the command line, in the configuration and in table `input_formats`.
    pub fn name(self) -> &'static str {
        match self {
            InputFormat::Beast => "beast",
            InputFormat::Avr => "avr",
            InputFormat::Uat => "uat",
            InputFormat::Gdl90 => "gdl90",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// `--format`/`input.format`: a format, or `auto` (None) to detect it from the bytes.
    pub fn parse_setting(s: &str) -> Result<Option<Self>, String> {
        if s == "auto" {
            return Ok(None);
        }
        Self::from_name(s).map(Some).ok_or_else(|| format!("unknown format {s:?} (auto, beast, avr, uat, gdl90)"))
    }

    /// `--format` of a command that needs a fixed format.
    pub fn parse(s: &str) -> Result<Self, String> {
        Self::from_name(s).ok_or_else(|| format!("unknown format {s:?} (beast, avr, uat, gdl90)"))
    }

    /// A fresh framer for this format.
    pub fn framer(self) -> Box<dyn Framer + Send + Sync> {
        match self {
            InputFormat::Beast => Box::new(BeastFramer::new()),
            InputFormat::Avr => Box::new(AvrFramer::new()),
            InputFormat::Uat => Box::new(Dump978Framer::new()),
            InputFormat::Gdl90 => Box::new(Gdl90Framer::new()),
        }
    }
}

/// serde for `input.format`: a format name or `"auto"` (None).
pub mod setting {
    use super::InputFormat;

    pub fn serialize<S: serde::Serializer>(v: &Option<InputFormat>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.map_or("auto", |f| f.name()))
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<InputFormat>, D::Error> {
        let s: String = serde::Deserialize::deserialize(d)?;
        InputFormat::parse_setting(&s).map_err(serde::de::Error::custom)
    }
}

/// Frames in a row, with no byte of garbage between them, that identify a format.
pub const DETECT_RUN: u32 = 4;

/// Auto-detection of the input format. Every framer reads the bytes as they come; the first
/// to frame [`DETECT_RUN`] frames back to back (no garbage between them) wins: random bytes
/// hardly ever hold even one well-formed frame, never four adjacent ones, and a real stream
/// is nothing else. The caller keeps the bytes it fed, and gives them to the chosen format's
/// framer, so a frame that came after garbage is kept as well.
pub struct FormatDetector {
    candidates: Vec<(InputFormat, Box<dyn Framer + Send + Sync>, u32, u64)>,
}

impl Default for FormatDetector {
    fn default() -> Self {
        Self::new()
    }
}

impl FormatDetector {
    pub fn new() -> Self {
        let candidates = InputFormat::ALL.into_iter().map(|f| (f, f.framer(), 0u32, 0u64)).collect();
        FormatDetector { candidates }
    }

    /// Feeds bytes; the format once one has its run.
    pub fn push(&mut self, bytes: &[u8]) -> Option<InputFormat> {
        let mut winner: Option<(usize, InputFormat)> = None;
        for (format, framer, run, garbage) in &mut self.candidates {
            for (at, b) in bytes.iter().enumerate() {
                let mut framed = 0u32;
                framer.push_bytes(std::slice::from_ref(b), &mut |_| framed += 1);
                let stats = framer.stats();
                if stats.garbage_bytes != *garbage {
                    *run = 0;
                    *garbage = stats.garbage_bytes;
                }
                *run += framed;
                if *run >= DETECT_RUN {
                    if winner.is_none_or(|(w, _)| at < w) {
                        winner = Some((at, *format));
                    }
                    break;
                }
            }
        }
        winner.map(|(_, f)| f)
    }
}

/// The format of `sample` (see [`FormatDetector`]), or None if no framer has its run.
pub fn detect(sample: &[u8]) -> Option<InputFormat> {
    FormatDetector::new().push(sample)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_auto_is_none() {
        for f in InputFormat::ALL {
            assert_eq!(InputFormat::from_name(f.name()), Some(f));
            assert_eq!(InputFormat::parse_setting(f.name()), Ok(Some(f)));
        }
        assert_eq!(InputFormat::parse_setting("auto"), Ok(None));
        assert!(InputFormat::parse_setting("sbs").unwrap_err().contains("sbs"));
        assert!(InputFormat::parse("auto").is_err());
        // The stored codes are table input_formats'.
        assert_eq!([InputFormat::Beast as u8, InputFormat::Avr as u8, InputFormat::Uat as u8, InputFormat::Gdl90 as u8], [0, 1, 2, 3]);
    }

    #[test]
    fn detects_each_format_from_its_first_bytes() {
        let beast: Vec<u8> = (0..4)
            .flat_map(|_| {
                let mut f = vec![0x1a, b'2', 0, 0, 0, 0, 0, 1, 0x40];
                f.extend_from_slice(&[0x5d, 0x4c, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]);
                f
            })
            .collect();
        assert_eq!(detect(&beast), Some(InputFormat::Beast));
        let avr = b"*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n".repeat(2);
        assert_eq!(detect(&avr), Some(InputFormat::Avr));
        let uat = b"-00a66ef135445d525a0c0519119021204800;\n".repeat(4);
        assert_eq!(detect(&uat), Some(InputFormat::Uat));
        assert_eq!(detect(b"hello world, this is not a receiver"), None);
    }

    /// An AVR stream with a junk line without its end is detected; frames separated by
    /// garbage never make a run.
    #[test]
    fn detection_needs_adjacent_frames() {
        assert_eq!(detect(b"*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n"), None, "3 frames are not a run");
        let avr = b"junk without end*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n*7700;\n".to_vec();
        assert_eq!(detect(&avr), Some(InputFormat::Avr));
        let spaced: Vec<u8> = (0..50).flat_map(|_| b"x*8D4840D6202CC371C32CE0576098;\n".to_vec()).collect();
        assert_eq!(detect(&spaced), None);
    }
}
