//! `cgps config`: a run config as the coordinator will run it.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;

/// Print a run config with every default filled in (the robot's validated defaults, then the
/// library's), as the coordinator runs it and as a run directory's config.toml holds it, and
/// its fingerprint: two configs with the same fingerprint are the same run.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run config.
    pub config: PathBuf,
    /// Print only the fingerprint.
    #[arg(long)]
    pub fingerprint: bool,
}

/// Parses, validates and prints.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config =
        RunConfig::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    if args.fingerprint {
        println!("{}", config.fingerprint());
    } else {
        println!("# {}, resolved; fingerprint {}", args.config.display(), config.fingerprint());
        print!("{}", config.to_toml());
    }
    Ok(ExitCode::SUCCESS)
}
