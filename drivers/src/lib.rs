//! VesselNav drivers: the hardware side of the data flow (`drivers` → `core` → outputs).
//!
//! # Module map
//! - [`calib`] (`std`): the calibration file contract (JSON).
//! - [`heap`] (`std`): allocate core workspaces on the heap without building them on the stack.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
pub mod calib;
#[cfg(feature = "std")]
pub mod heap;
