//! `trajaird synth`: synthesise a dongle byte stream (capture) from a TrajAir scene.
//!
//! Writes the capture to `--out` and its accounting (`crate::synth::Manifest`) to
//! `<out>.json`; `--log` adds one CSV line per generated message with its fate.
use crate::synth::{self, Format, Impairments};
use anyhow::Context;
use std::path::PathBuf;
use crate::config::Config;
use crate::site::Site;

#[derive(clap::Args)]
pub struct Args {
    /// TrajAir scene file (`Frame ID x y z wind_x wind_y`).
    #[arg(long)]
    pub scene: PathBuf,
    #[arg(long, value_enum)]
    pub format: Format,
    /// Capture to write (Beast binary, AVR text, dump978-fa text, or TRJCAP1 for GDL 90).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of every random choice (errors, jitter, garbage, signal levels).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fraction of frames dropped (never written).
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Fraction with a repairable error (Mode S: 1 flipped bit; UAT: `rs=` corrections).
    #[arg(long, default_value_t = 0.0)]
    pub repairable: f64,
    /// Fraction with an unrepairable error (Mode S: 2 flipped bits; UAT: not printed;
    /// GDL 90: FCS mismatch).
    #[arg(long, default_value_t = 0.0)]
    pub unrepairable: f64,
    /// Timing jitter, +- milliseconds (clamped to 40).
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Probability of a garbage burst after each frame.
    #[arg(long, default_value_t = 0.0)]
    pub garbage: f64,
    /// Seconds added to scene time for the timestamps (e.g. a Unix time for the file start).
    #[arg(long, default_value_t = 0.0)]
    pub epoch: f64,
    /// Optional per-message CSV log (time_s,address,frame,kind,fate).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// An ACAS resolution advisory: from scene second SECOND aircraft ID reports an RA against
    /// the nearest other aircraft (ES broadcast, DF16 and DF20 replies), 5 s active and 18 s
    /// terminated; repeatable (Beast and AVR only).
    #[arg(long = "acas-ra", value_name = "ID@SECOND")]
    pub acas_ra: Vec<synth::acas::RaEvent>,
    /// Place the scene at this configuration's site: its runway-frame x/y are kept in that
    /// site's frame, its altitudes are kept above that site's field (the scene's are KBTP's).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Mirror the scene across the runway (y negated): left-hand traffic becomes right-hand.
    #[arg(long)]
    pub mirror: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    for (name, v) in [("drop", args.drop), ("repairable", args.repairable), ("unrepairable", args.unrepairable), ("garbage", args.garbage)] {
        anyhow::ensure!((0.0..=1.0).contains(&v), "--{name} must be a fraction in [0, 1], got {v}");
    }
    anyhow::ensure!(args.drop + args.repairable + args.unrepairable <= 1.0, "--drop + --repairable + --unrepairable exceed 1");
    anyhow::ensure!(args.epoch.is_finite() && args.epoch >= 0.0, "--epoch must be a non-negative number of seconds");
    let text = std::fs::read_to_string(&args.scene).with_context(|| format!("reading scene {}", args.scene.display()))?;
    let mut rows = synth::read_scene(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.scene.display()))?;
    anyhow::ensure!(!rows.is_empty(), "{}: no rows", args.scene.display());
    let site = match &args.config {
        Some(path) => Site::build(&Config::from_file(path)?.site.description())?,
        None => Site::kbtp(),
    };
    let shift_km = (site.field_elevation_ft - crate::site::KBTP_FIELD_ELEVATION_FT) * trajair_core::frame::KM_PER_FT;
    for r in &mut rows {
        r.z_km += shift_km;
        if args.mirror {
            r.y_km = -r.y_km;
        }
    }
    let imp = Impairments {
        seed: args.seed,
        drop: args.drop,
        repairable: args.repairable,
        unrepairable: args.unrepairable,
        jitter_ms: args.jitter_ms,
        garbage: args.garbage,
    };
    let s = synth::synthesise(&rows, args.format, &imp, args.epoch, &site.frame, &args.acas_ra).map_err(|e| anyhow::anyhow!(e))?;
    if args.format == Format::Gdl90 {
        // Cheap self-check of the container before it is written.
        synth::capture::parse(&s.bytes).map_err(|e| anyhow::anyhow!("internal: {e}"))?;
    }
    std::fs::write(&args.out, &s.bytes).with_context(|| format!("writing {}", args.out.display()))?;
    let manifest_path = PathBuf::from(format!("{}.json", args.out.display()));
    let manifest = serde_json::json!({
        "scene": args.scene.display().to_string(),
        "format": args.format,
        "epoch": args.epoch,
        "impairments": imp,
        "acas_ra": args.acas_ra,
        "counts": s.manifest,
    });
    std::fs::write(&manifest_path, serde_json::to_string_pretty(&manifest)? + "\n")?;
    if let Some(log_path) = &args.log {
        let mut out = String::from("time_s,address,frame,kind,fate\n");
        for e in &s.log {
            out.push_str(&format!("{:.6},{},{},{},{}\n", e.time_s, e.address, e.frame, serde_json::to_value(e.kind)?.as_str().unwrap_or(""), serde_json::to_value(e.fate)?.as_str().unwrap_or("")));
        }
        std::fs::write(log_path, out)?;
    }
    tracing::info!(
        rows = s.manifest.rows,
        aircraft = s.manifest.aircraft,
        messages = s.manifest.generated,
        dropped = s.manifest.dropped,
        bytes = s.manifest.bytes,
        "wrote {}",
        args.out.display()
    );
    Ok(())
}
