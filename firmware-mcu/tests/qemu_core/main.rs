//! `vesselnav-core` on an emulated Cortex-M4F: the per-frame core entry points, each checked
//! against a known answer, with its instruction count and peak stack. Run with
//! `cargo test --release` in `firmware-mcu/`.
//!
//! One module per core step; each lists its checks in a `CHECKS` table, and `main` lists the tables.
//! To add an entry point, write one `fn(&mut Meter, &Arena) -> CheckResult` in the module of its
//! step (a new module for a new step, added to the list below) and add it to that table (see
//! `firmware-mcu/README.md`). Inputs come from `scenes`, shared with the host's zero-allocation
//! tests.
#![no_std]
#![no_main]

mod chain2d;
mod components;
mod geometry;
mod image;
mod matching;
mod pipeline;
#[path = "../../../tests/src/scenes.rs"]
mod scenes;
mod skeleton;
mod threshold;

use cortex_m_rt::entry;
use panic_semihosting as _;

#[entry]
fn main() -> ! {
    vesselnav_firmware_mcu::run(&[
        image::CHECKS,
        threshold::CHECKS,
        components::CHECKS,
        matching::CHECKS,
        geometry::CHECKS,
        skeleton::CHECKS,
        chain2d::CHECKS,
        pipeline::CHECKS,
    ])
}
