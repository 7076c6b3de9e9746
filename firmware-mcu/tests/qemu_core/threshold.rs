//! `core::threshold` on the MCU: histogram, multi-level Otsu and hysteresis on the scene image.

use crate::scenes::{self, H, W};
use core::hint::black_box;
use vesselnav_core::image::{ImageF32, Mask};
use vesselnav_core::threshold::{self, Histogram, HysteresisWorkspace, HISTOGRAM_BINS};
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("threshold::histogram_and_multi_otsu", otsu),
    Check::new("threshold::hysteresis", hysteresis),
];

fn otsu(m: &mut Meter, a: &Arena) -> CheckResult {
    let img = a.zeroed::<ImageF32<W, H>>()?;
    scenes::vessel_image(img);
    let hist = a.zeroed::<Histogram>()?;
    let r = m.measure("Histogram::from_image (256x256)", || {
        hist.from_image(black_box(&*img), None)
    });
    require(r.ok(), "Histogram::from_image failed")?;
    ensure!(hist.total() == (W * H) as u64);
    let mut t = [0.0f32; 2];
    let r = m.measure("multi_otsu (3 classes, 256 bins)", || {
        threshold::multi_otsu(black_box(&*hist), &mut t)
    });
    require(r.ok(), "multi_otsu failed")?;
    // Thresholds are bin centres: the first may sit up to one bin below the background's top.
    let bin = (hist.hi - hist.lo) / HISTOGRAM_BINS as f32;
    ensure!(scenes::BACKGROUND_MAX - bin < t[0] && t[0] < scenes::BLOB_LEVEL);
    ensure!(scenes::BLOB_LEVEL <= t[1] && t[1] < scenes::VESSEL_MIN);
    Ok(())
}

fn hysteresis(m: &mut Meter, a: &Arena) -> CheckResult {
    let img = a.zeroed::<ImageF32<W, H>>()?;
    let vessels = scenes::vessel_image(img);
    let ws = a.zeroed::<HysteresisWorkspace<W, H>>()?;
    let out = a.zeroed::<Mask<W, H>>()?;
    let (low, high) = (scenes::LOW_THRESHOLD, scenes::HIGH_THRESHOLD);
    let n = m.measure("hysteresis (256x256)", || {
        threshold::hysteresis(black_box(&*img), low, high, ws, out)
    });
    // The weak blobs touch no vessel, so only the vessels survive.
    ensure!(n == vessels);
    ensure!(out.count() == vessels);
    Ok(())
}
