//! `trajaird site [--config FILE]`: the site as the daemon sees it, as JSON (frame origin,
//! x bearing, the affine map, elevations, pattern sides, the filters, the model view), or a
//! clear error for a `[site]` the daemon would refuse.
use std::path::PathBuf;

use crate::config::Config;
use crate::site::Site;

#[derive(clap::Args)]
pub struct Args {
    /// TOML configuration file (KBTP defaults for everything it leaves out).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => Config::from_file(path)?,
        None => Config::default(),
    };
    let site = Site::build(&config.site.description())?;
    println!("{}", serde_json::to_string_pretty(&site.json())?);
    Ok(())
}
