//! The network segmenter on the host: the bundled model (`models/lightweight.onnx`, built into
//! the program) or a model file, loaded through ONNX Runtime, with one-line errors that name the
//! fix.

use crate::error::{cli_err, CliResult};
use std::path::Path;
use vesselnav_core::config::{PIPELINE_HEIGHT as PH, PIPELINE_WIDTH as PW};
use vesselnav_drivers::net_segment::{ModelSource, NetParams, OrtSegmenter};

/// The trained lightweight MultiResUNet (see `models/MODEL.md`), built into the program.
pub const BUNDLED_MODEL: &[u8] = include_bytes!("../../models/lightweight.onnx");

/// The network segmenter at the pipeline size.
pub type NetSegmenter = OrtSegmenter<PW, PH>;

/// Builds the network segmenter from `model` (the bundled model when `None`).
pub fn load(model: Option<&Path>, params: NetParams) -> CliResult<Box<NetSegmenter>> {
    let source = match model {
        Some(p) => ModelSource::File(p),
        None => ModelSource::Bytes(BUNDLED_MODEL),
    };
    OrtSegmenter::new(source, params)
        .map(Box::new)
        .map_err(|e| cli_err(e.to_string()))
}
