//! VesselNav drivers: the hardware side of the data flow (`drivers` → `core` → outputs).
//!
//! # Module map
//! - [`calib`] (`std`): the calibration file contract (JSON).
//! - [`heap`]: which core workspaces are valid all-zero ([`heap::ZeroInit`]), and (`std`) allocating
//!   them on the heap without building them on the stack.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
pub mod calib;
pub mod heap;
