//! VesselNav simulated HAL and phantom simulators.
//!
//! # Module map
//! - [`clock`]: a simulated clock whose delays advance it (and the host clock for real-time runs).
//! - [`controller`]: a simulated X-ray controller on the far end of a pseudo-terminal pair, checking
//!   what VesselNav sends over the controller link.
//! - [`pins`]: simulated embedded-hal pins that record their edges with timestamps.
//! - [`grabber`]: replay grabbers serving a recording's frames when their exposure line fires.
//! - [`faults`]: a seeded fault-injection wrapper for grabbers (dropped, late, duplicated,
//!   corrupted, desynchronised frames).
//! - [`rig`]: the whole simulated biplane rig under the real acquisition.
//! - [`recording`]: the biplane recording format (manifest + per-frame PNGs), its writer and its
//!   validating reader, which replay grabbers build on.
//! - [`phantom`]: the biplane angiography simulator with exact ground truth: vessel trees
//!   ([`phantom::tree`], or centerline files through [`phantom::vtk`]), the anatomy around them
//!   ([`phantom::anatomy`]), C-arm geometry ([`phantom::carm`]), image formation
//!   ([`phantom::xray`]), case folders ([`phantom::case`]), sequences written as recordings
//!   ([`phantom::sequence`]) and the statistics that compare it with real angiograms
//!   ([`phantom::realism`]).
//! - [`endo`]: the endoscopic scene simulator (partial nephrectomy: kidney, tumour, fat, hidden
//!   pulsating vessels, breathing, highlights, smoke, a tool, camera noise) with exact labels,
//!   visibility, seed patches and pre-operative models ([`endo::scene`]).
#![deny(missing_docs)]
// `!(x > 0.0)` is how the simulators reject NaN together with non-positive values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod clock;
pub mod controller;
pub mod endo;
pub mod faults;
pub mod grabber;
pub mod phantom;
pub mod pins;
pub mod recording;
pub mod rig;
