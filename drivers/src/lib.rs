//! VesselNav drivers: the hardware side of the data flow (`drivers` → `core` → outputs).
//!
//! # Module map
//! - [`grabber`]: the frame-grabber trait of one detector plane ([`grabber::FrameGrabber`]), frame
//!   metadata and the frame link's integrity check.
//! - [`trigger`]: the exposure and frame-valid lines of both planes on embedded-hal 1.0.
//! - [`acquisition`]: [`acquisition::BiplaneAcquisition`], one trigger and two checked frames per
//!   cycle, with typed faults (dropped, corrupt, duplicated, desynchronised, late).
//! - [`protocol`]: the framed, versioned binary protocol to the X-ray controller (COBS + CRC-16)
//!   over embedded-io, with its byte framing in [`framing`]; [`link`]: an endpoint over any
//!   embedded-io stream and (`std`) on a serial port; [`link_async`] (`std`): the same link on
//!   an async stream and its `tokio-serial` adapter.
//! - [`endoscope`]: the endoscope feed, a source of RGB frames with timestamps and dropped-frame
//!   detection; (`std`) a folder of PNG frames as a source.
//! - [`calib`] (`std`): the calibration file contract (JSON).
//! - [`forest_train`] (`std`): training the endoscope appearance cue's random forest, exported
//!   to the flat arrays the core reads.
//! - [`net_segment`] (`std`): the network segmenter, a trained ONNX model run through ONNX
//!   Runtime (loaded at run time) behind core's `Segmenter` trait.
//! - [`heap`]: which core workspaces are valid all-zero ([`heap::ZeroInit`]), and (`std`) allocating
//!   them on the heap without building them on the stack.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]

pub mod acquisition;
#[cfg(feature = "std")]
pub mod calib;
pub mod endoscope;
#[cfg(feature = "std")]
pub mod forest_train;
pub mod framing;
pub mod grabber;
pub mod heap;
pub mod link;
#[cfg(feature = "std")]
pub mod link_async;
#[cfg(feature = "std")]
pub mod net_segment;
pub mod protocol;
pub mod trigger;
