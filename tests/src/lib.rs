//! VesselNav integration tests: helpers shared by the test files in `tests/tests/`.
//!
//! - [`alloc_count`]: a counting global allocator, so a test binary can prove that a call makes no
//!   heap allocation (`tests/tests/zero_alloc.rs`).
//! - [`cases`]: simulated cases as the pipeline takes them (frames, true masks, geometry, truth).
//! - [`scenes`]: deterministic inputs with known answers for the per-frame core entry points,
//!   shared with the emulated-MCU checks of `firmware-mcu/` (which include the file by path, so it
//!   stays `no_std`).
#![deny(missing_docs)]

pub mod alloc_count;
pub mod cases;
pub mod scenes;
