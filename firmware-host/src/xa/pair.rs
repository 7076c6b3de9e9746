//! A biplane pair from two XA DICOM files: both frames in the pinhole orientation and the
//! calibration derived from their headers, ready for the reconstructor.

use super::geometry::ColumnOrder;
use super::{calibration, read_frame, XaFrame};
use crate::error::{cli_err, CliResult};
use crate::imageio::GrayImage;
use std::path::Path;
use vesselnav_drivers::calib::CalibrationFile;

/// Both views of a pair and their calibration.
pub struct XaPair {
    /// The calibration (contract) of the two pinhole images.
    pub calibration: CalibrationFile,
    /// Views A and B, pinhole orientation.
    pub images: [GrayImage; 2],
    /// What was read from each file.
    pub frames: [XaFrame; 2],
}

/// Reads frame `frame` (0-based) of both files.
pub fn load_pair(a: &Path, b: &Path, frame: usize, order: ColumnOrder) -> CliResult<XaPair> {
    let fa = read_frame(a, frame, order)?;
    let fb = read_frame(b, frame, order)?;
    let calibration = calibration(&fa, &fb).map_err(cli_err)?;
    calibration.to_geometry().map_err(cli_err)?;
    Ok(XaPair {
        calibration,
        images: [fa.image.clone(), fb.image.clone()],
        frames: [fa, fb],
    })
}
