//! The timed capture container (`TRJCAP1`) for byte streams that carry no time of their own
//! (GDL 90), documented in docs/capture-format.md.
//!
//! Layout: the 8-byte magic `TRJCAP1\n`, then records until end of file, each
//! `u64 LE time_us` (microseconds on the capture's clock: Unix time for live recordings,
//! scene seconds for synthesised ones), `u32 LE length`, then `length` bytes exactly as they
//! came off (or should go to) the serial line at that time. Times never decrease.
use std::io::{self, Write};

pub const MAGIC: &[u8; 8] = b"TRJCAP1\n";
/// Largest record accepted when reading (a GDL 90 burst is a few hundred bytes).
pub const MAX_RECORD: u32 = 1 << 20;

/// Writes the container.
pub struct CaptureWriter<W: Write> {
    out: W,
    last_time_us: u64,
}

impl<W: Write> CaptureWriter<W> {
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(MAGIC)?;
        Ok(Self { out, last_time_us: 0 })
    }

    /// Appends one record; a time earlier than the previous one is raised to it, so the
    /// file stays monotonic.
    pub fn record(&mut self, time_us: u64, bytes: &[u8]) -> io::Result<()> {
        let len = u32::try_from(bytes.len()).map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "record too long"))?;
        let t = time_us.max(self.last_time_us);
        self.last_time_us = t;
        self.out.write_all(&t.to_le_bytes())?;
        self.out.write_all(&len.to_le_bytes())?;
        self.out.write_all(bytes)
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Why a container could not be read.
#[derive(Debug, PartialEq, Eq)]
pub enum CaptureError {
    BadMagic,
    /// The file ends inside a record header or payload.
    Truncated { offset: u64 },
    RecordTooLong { offset: u64, length: u32 },
    TimeWentBack { offset: u64 },
}

impl std::fmt::Display for CaptureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CaptureError::BadMagic => write!(f, "not a TRJCAP1 capture (bad magic)"),
            CaptureError::Truncated { offset } => write!(f, "capture truncated at byte {offset}"),
            CaptureError::RecordTooLong { offset, length } => write!(f, "record at byte {offset} claims {length} bytes"),
            CaptureError::TimeWentBack { offset } => write!(f, "record at byte {offset} is older than the one before"),
        }
    }
}

impl std::error::Error for CaptureError {}

/// Parses a whole container into (time_us, bytes) records.
pub fn parse(data: &[u8]) -> Result<Vec<(u64, Vec<u8>)>, CaptureError> {
    if data.get(..8) != Some(MAGIC.as_slice()) {
        return Err(CaptureError::BadMagic);
    }
    let mut pos = 8usize;
    let mut out = Vec::new();
    let mut last = 0u64;
    while pos < data.len() {
        let offset = pos as u64;
        let header = data.get(pos..pos + 12).ok_or(CaptureError::Truncated { offset })?;
        let mut t = [0u8; 8];
        t.copy_from_slice(&header[..8]);
        let mut l = [0u8; 4];
        l.copy_from_slice(&header[8..12]);
        let (time_us, length) = (u64::from_le_bytes(t), u32::from_le_bytes(l));
        if length > MAX_RECORD {
            return Err(CaptureError::RecordTooLong { offset, length });
        }
        if time_us < last {
            return Err(CaptureError::TimeWentBack { offset });
        }
        last = time_us;
        let body = data.get(pos + 12..pos + 12 + length as usize).ok_or(CaptureError::Truncated { offset })?;
        out.push((time_us, body.to_vec()));
        pos += 12 + length as usize;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_damage() {
        let mut w = CaptureWriter::new(Vec::new()).unwrap();
        w.record(1_000_000, &[1, 2, 3]).unwrap();
        w.record(999, &[4]).unwrap(); // raised to 1_000_000
        w.record(2_000_000, &[]).unwrap();
        let bytes = w.finish().unwrap();
        let recs = parse(&bytes).unwrap();
        assert_eq!(recs, vec![(1_000_000, vec![1, 2, 3]), (1_000_000, vec![4]), (2_000_000, vec![])]);
        assert_eq!(parse(b"TRJCAP0\n"), Err(CaptureError::BadMagic));
        assert_eq!(parse(&bytes[..bytes.len() - 1]).map(|_| ()), Err(CaptureError::Truncated { offset: 36 }));
        let mut long = MAGIC.to_vec();
        long.extend_from_slice(&0u64.to_le_bytes());
        long.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(parse(&long), Err(CaptureError::RecordTooLong { .. })));
    }

    /// Bounded seeded fuzz: arbitrary mutations of a valid file never panic.
    #[test]
    fn fuzz_never_panics() {
        let mut w = CaptureWriter::new(Vec::new()).unwrap();
        for k in 0..20u64 {
            w.record(k * 1000, &[k as u8; 5]).unwrap();
        }
        let base = w.finish().unwrap();
        let mut s = 0x1234_5678_9abc_def0u64;
        for _ in 0..20_000 {
            let mut b = base.clone();
            for _ in 0..3 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let i = (s as usize) % b.len();
                b[i] = (s >> 32) as u8;
            }
            if s & 1 == 0 {
                b.truncate((s >> 40) as usize % b.len());
            }
            let _ = parse(&b);
        }
    }
}
