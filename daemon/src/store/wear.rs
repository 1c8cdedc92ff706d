//! Card wear by activity (issue 13): the bytes the writer thread made the kernel write to
//! the device, split by what the writer was doing: batch commits, compaction steps,
//! eviction steps (the budget and the drop of compacted period tables), WAL checkpoints
//! (SQLite's passive ones and the idle-time TRUNCATE) and retention.
//!
//! The figure is Linux's per-thread I/O accounting, `/proc/thread-self/io` (proc(5)):
//! `write_bytes - cancelled_write_bytes`, counted when a clean page-cache folio is dirtied,
//! by the folio's size. With 4 KiB folios that is what the card receives (a 1 KiB SQLite
//! page dirtying a clean 4 KiB block counts 4 KiB, and writeback sends the block). Kernels
//! that cache file data in large folios count more than the card receives: this machine's
//! 6.18 keeps ext4 data read through readahead in folios of up to 128 KiB, and a 1 KiB
//! write into one counted 127 KiB where the device received 3.9 KiB
//! (`bench/write_bytes_vs_device.py`), so on such a kernel the counters rank the
//! activities but overstate them; the card's own figure is its block device's (node
//! exporter's `node_disk_written_bytes_total`; README, "Card wear"). Only the writer
//! thread writes the database, so its threads' sum is the process's. Where the kernel
//! keeps no such accounting (no `/proc`, or a container that reports 0) every activity
//! reads 0 and nothing else changes.
use crate::telemetry::{Counter, Registry};

/// What the writer was doing when it wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activity {
    Commit,
    Compaction,
    Eviction,
    Checkpoint,
    Retention,
}

impl Activity {
    pub const ALL: [Activity; 5] = [Activity::Commit, Activity::Compaction, Activity::Eviction, Activity::Checkpoint, Activity::Retention];

    /// The `activity` label of `trajaird_store_device_write_bytes_total`.
    pub fn label(self) -> &'static str {
        match self {
            Activity::Commit => "commit",
            Activity::Compaction => "compaction",
            Activity::Eviction => "eviction",
            Activity::Checkpoint => "checkpoint",
            Activity::Retention => "retention",
        }
    }
}

/// The calling thread's device writes so far (`write_bytes - cancelled_write_bytes`), or
/// `None` where the kernel does not say.
pub fn thread_device_writes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/io").ok()?;
    parse_io(&text)
}

/// `write_bytes - cancelled_write_bytes` of a `/proc/<pid>/io` text (saturating: bytes
/// cancelled by a truncate can exceed what this thread dirtied).
fn parse_io(text: &str) -> Option<u64> {
    let field = |name: &str| -> Option<u64> {
        text.lines().find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse().ok()))
    };
    Some(field("write_bytes:")?.saturating_sub(field("cancelled_write_bytes:").unwrap_or(0)))
}

/// One counter per [`Activity`], in the daemon's registry.
#[derive(Clone, Debug)]
pub struct DeviceWrites {
    counters: [Counter; 5],
}

impl DeviceWrites {
    pub fn register(r: &Registry) -> Self {
        let counter = |a: Activity| {
            r.counter_with(
                "trajaird_store_device_write_bytes_total",
                "Bytes the database writer dirtied in the page cache for the device (Linux write_bytes less cancelled_write_bytes: whole folios, so more than the device receives where the kernel caches files in large folios), by what it was doing.",
                &[("activity", a.label())],
                None,
            )
        };
        DeviceWrites { counters: Activity::ALL.map(counter) }
    }

    /// Runs `f` on this thread and adds the device writes it caused to `activity`.
    pub fn measure<R>(&self, activity: Activity, f: impl FnOnce() -> R) -> R {
        let before = thread_device_writes();
        let result = f();
        if let (Some(b), Some(a)) = (before, thread_device_writes()) {
            self.counters[activity as usize].add(a.saturating_sub(b));
        }
        result
    }

    pub fn get(&self, activity: Activity) -> u64 {
        self.counters[activity as usize].get()
    }

    pub fn total(&self) -> u64 {
        Activity::ALL.iter().map(|&a| self.get(a)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_write_bytes_less_cancelled() {
        let text = "rchar: 10\nwchar: 20\nsyscr: 1\nsyscw: 2\nread_bytes: 0\nwrite_bytes: 8192\ncancelled_write_bytes: 4096\n";
        assert_eq!(parse_io(text), Some(4096));
        assert_eq!(parse_io("write_bytes: 100\ncancelled_write_bytes: 4096\n"), Some(0));
        assert_eq!(parse_io("rchar: 1\n"), None);
    }

    #[test]
    fn a_synced_file_write_counts_under_its_activity_only() {
        let r = Registry::new();
        let w = DeviceWrites::register(&r);
        let Some(_) = thread_device_writes() else {
            eprintln!("this kernel keeps no per-thread write accounting: nothing to measure");
            return;
        };
        let dir = std::env::temp_dir().join(format!("trajaird-wear-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f");
        w.measure(Activity::Compaction, || {
            use std::io::Write;
            let mut f = std::fs::File::create(&path).unwrap();
            f.write_all(&vec![7u8; 1 << 20]).unwrap();
            f.sync_all().unwrap();
        });
        let written = w.get(Activity::Compaction);
        std::fs::remove_dir_all(&dir).unwrap();
        if written == 0 {
            // Containers on some filesystems (overlay over tmpfs) account nothing.
            eprintln!("the kernel counted no write_bytes for a synced 1 MiB file: accounting off here");
            return;
        }
        assert!(written >= 1 << 20, "{written} bytes counted for a synced 1 MiB file");
        assert_eq!(w.get(Activity::Commit), 0);
        assert_eq!(w.total(), written);
        let mut text = String::new();
        r.write_prometheus(&mut text);
        assert!(text.contains("trajaird_store_device_write_bytes_total{activity=\"compaction\"}"), "{text}");
    }
}
