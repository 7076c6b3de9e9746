//! `core::components` on the MCU: labelling and small-component removal on the scene mask.

use crate::scenes::{self, H, W};
use core::hint::black_box;
use vesselnav_core::components::{self, ComponentsWorkspace};
use vesselnav_core::image::{ImageF32, Mask};
use vesselnav_firmware_mcu::{ensure, Arena, Check, CheckResult, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("components::label", label),
    Check::new("components::remove_small", remove_small),
];

/// The scene thresholded between background and blobs: vessels and blobs.
fn scene_mask(a: &Arena) -> Result<&mut Mask<W, H>, vesselnav_firmware_mcu::Failure> {
    let img = a.zeroed::<ImageF32<W, H>>()?;
    scenes::vessel_image(img);
    let mask = a.zeroed::<Mask<W, H>>()?;
    mask.map_from(img, |p| p > scenes::LOW_THRESHOLD);
    Ok(mask)
}

fn label(m: &mut Meter, a: &Arena) -> CheckResult {
    let mask = scene_mask(a)?;
    let ws = a.zeroed::<ComponentsWorkspace<W, H>>()?;
    let n = m.measure("components::label (256x256)", || {
        components::label(black_box(&*mask), ws)
    });
    ensure!(n == scenes::VESSEL_COMPONENTS + scenes::BLOBS.len());
    Ok(())
}

fn remove_small(m: &mut Meter, a: &Arena) -> CheckResult {
    let mask = scene_mask(a)?;
    let ws = a.zeroed::<ComponentsWorkspace<W, H>>()?;
    // Larger than a blob (about π·4² pixels), far smaller than a vessel.
    let min_size = black_box(100);
    let stats = m.measure("components::remove_small (256x256)", || {
        components::remove_small(mask, min_size, ws)
    });
    ensure!(stats.kept == scenes::VESSEL_COMPONENTS);
    ensure!(stats.removed == scenes::BLOBS.len());
    Ok(())
}
