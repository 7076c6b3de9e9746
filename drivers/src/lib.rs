//! VesselNav drivers: the hardware side of the data flow (`drivers` → `core` → outputs).
//!
//! # Module map
//! - [`heap`] (`std`): allocate core workspaces on the heap without building them on the stack.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]

#[cfg(feature = "std")]
pub mod heap;
