//! `eecpp gen-map`: writes the campus-like benchmark map of
//! [`eecpp::area::campus_map`].

use anyhow::{Result, bail};
use clap::Args;
use eecpp::area::campus_map;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct GenMapArgs {
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    #[arg(long, default_value_t = 62)]
    pub rows: u32,
    #[arg(long, default_value_t = 72)]
    pub cols: u32,
    /// Write here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &GenMapArgs) -> Result<()> {
    if !(8..=2000).contains(&args.rows) || !(8..=2000).contains(&args.cols) {
        bail!("--rows and --cols must be within 8..=2000 (got {}×{})", args.rows, args.cols);
    }
    let text = campus_map(args.seed, args.rows, args.cols);
    match &args.out {
        Some(p) => std::fs::write(p, text)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", p.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}
