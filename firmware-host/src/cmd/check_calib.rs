//! `vesselnav check-calib --calib CALIB.json`: validates a calibration file.

use crate::error::{cli_err, CliResult};
use std::path::PathBuf;
use vesselnav_core::geometry::Camera;
use vesselnav_drivers::calib::CalibrationFile;

/// Arguments of `check-calib`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Calibration file (JSON contract).
    #[arg(long)]
    pub calib: PathBuf,
}

/// Runs `check-calib`.
pub fn run(args: &Args) -> CliResult {
    let text = std::fs::read_to_string(&args.calib)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", args.calib.display())))?;
    let file = CalibrationFile::from_json(&text)
        .map_err(|e| cli_err(format!("{}: {e}", args.calib.display())))?;
    for v in &file.views {
        let cam =
            Camera::new(v.k, v.r, v.t).map_err(|e| cli_err(format!("view {}: {e}", v.name)))?;
        let s = cam.source();
        println!(
            "view {}: source at ({:.3}, {:.3}, {:.3}) mm",
            v.name, s.x, s.y, s.z
        );
    }
    Ok(())
}
