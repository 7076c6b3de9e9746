//! `vesselnav endo-modes --models DIR`: solves the vibration modes of the pre-operative models
//! in `DIR/models.json` once, before surgery, and writes `DIR/modes.json` beside them (see
//! `crate::endo_modes`).

use crate::endo_models::read_models;
use crate::endo_modes::{all_modes, write_modes, ModeParams};
use crate::error::CliResult;
use std::path::{Path, PathBuf};

/// Arguments of `endo-modes`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Models folder (models.json and the meshes it names).
    #[arg(long)]
    pub models: PathBuf,
    /// Modes beyond the six rigid ones (paper B: 6).
    #[arg(long, default_value_t = 6)]
    pub modes: usize,
    /// Spring nodes per structure.
    #[arg(long, default_value_t = 120)]
    pub nodes: usize,
}

/// Computes and writes the modes of `dir` with `p`; returns a one-line summary per structure.
pub fn solve(dir: &Path, p: &ModeParams) -> CliResult<Vec<String>> {
    let s = read_models(dir)?;
    let m = all_modes(&s, p)?;
    write_modes(dir, &m)?;
    Ok(m.iter()
        .map(|m| {
            format!(
                "{} ({} vertices, {} HU): sigma {:?} mm",
                m.label,
                m.vertices,
                m.hu,
                m.sigma_mm
                    .iter()
                    .map(|s| (s * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            )
        })
        .collect())
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let p = ModeParams {
        modes: args.modes,
        nodes: args.nodes,
        ..ModeParams::default()
    };
    for line in solve(&args.models, &p)? {
        println!("{line}");
    }
    println!(
        "{}: modes.json ({:.2} s)",
        args.models.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
