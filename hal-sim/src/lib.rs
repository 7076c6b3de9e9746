//! VesselNav simulated HAL and phantom simulators.
//!
//! # Module map
//! - [`recording`]: the biplane recording format (manifest + per-frame PNGs), its writer and its
//!   validating reader, which replay grabbers build on.
//! - [`phantom`]: the biplane angiography simulator with exact ground truth: vessel trees
//!   ([`phantom::tree`]), C-arm geometry ([`phantom::carm`]), image formation ([`phantom::xray`]) and
//!   case folders and sequences ([`phantom::case`]).
#![deny(missing_docs)]
// `!(x > 0.0)` is how the simulators reject NaN together with non-positive values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod phantom;
pub mod recording;
