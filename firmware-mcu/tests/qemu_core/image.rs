//! `core::image` on the MCU, at the pipeline's working size.

use core::hint::black_box;
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::image::{ImageF32, ImageU16, ImageU8, Mask, SizeMismatch};
use vesselnav_firmware_mcu::{ensure, Arena, Check, CheckResult, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("image::fill_u8", fill_u8),
    Check::new("image::copy_from_f32", copy_from_f32),
    Check::new("image::map_from_u16_to_f32", map_from_u16_to_f32),
    Check::new("image::copy_from_slice", copy_from_slice),
    Check::new(
        "image::copy_from_slice_size_mismatch",
        copy_from_slice_size_mismatch,
    ),
    Check::new("image::pixel_access", pixel_access),
    Check::new("image::mask_count", mask_count),
];

/// A deterministic, non-constant test pattern.
fn pattern(i: usize) -> u16 {
    ((i * 2654435761) >> 7) as u16
}

fn fill_u8(m: &mut Meter, a: &Arena) -> CheckResult {
    let img = a.zeroed::<ImageU8<W, H>>()?;
    m.measure("Image<u8, 256, 256>::fill", || img.fill(black_box(200)));
    ensure!(img.as_slice().iter().all(|&p| p == 200));
    Ok(())
}

fn copy_from_f32(m: &mut Meter, a: &Arena) -> CheckResult {
    let src = a.zeroed::<ImageF32<W, H>>()?;
    let dst = a.zeroed::<ImageF32<W, H>>()?;
    for (i, p) in src.as_mut_slice().iter_mut().enumerate() {
        *p = f32::from(pattern(i)) * 0.5;
    }
    m.measure("Image<f32, 256, 256>::copy_from", || dst.copy_from(src));
    ensure!(dst == src);
    Ok(())
}

fn map_from_u16_to_f32(m: &mut Meter, a: &Arena) -> CheckResult {
    let src = a.zeroed::<ImageU16<W, H>>()?;
    let dst = a.zeroed::<ImageF32<W, H>>()?;
    for (i, p) in src.as_mut_slice().iter_mut().enumerate() {
        *p = pattern(i);
    }
    let scale = black_box(1.0 / 65535.0);
    m.measure("Image<f32, 256, 256>::map_from(u16 -> f32)", || {
        dst.map_from(src, |p| f32::from(p) * scale)
    });
    for (d, s) in dst.as_slice().iter().zip(src.as_slice()) {
        ensure!(*d == f32::from(*s) * scale);
    }
    ensure!(dst
        .get(W - 1, H - 1)
        .is_some_and(|p| (0.0..=1.0).contains(&p)));
    Ok(())
}

fn copy_from_slice(m: &mut Meter, a: &Arena) -> CheckResult {
    let src = a.zeroed::<ImageU16<W, H>>()?;
    let dst = a.zeroed::<ImageU16<W, H>>()?;
    for (i, p) in src.as_mut_slice().iter_mut().enumerate() {
        *p = pattern(i);
    }
    let r = m.measure("Image<u16, 256, 256>::copy_from_slice", || {
        dst.copy_from_slice(black_box(src.as_slice()))
    });
    ensure!(r == Ok(()));
    ensure!(dst.as_slice() == src.as_slice());
    Ok(())
}

fn copy_from_slice_size_mismatch(m: &mut Meter, a: &Arena) -> CheckResult {
    let src = a.zeroed::<ImageU16<W, H>>()?;
    src.fill(3);
    let dst = a.zeroed::<ImageU16<W, H>>()?;
    dst.fill(9);
    let short = &src.as_slice()[..W * H - 1];
    let r = m.measure(
        "Image<u16, 256, 256>::copy_from_slice (short slice)",
        || dst.copy_from_slice(black_box(short)),
    );
    ensure!(
        r == Err(SizeMismatch {
            expected: W * H,
            got: W * H - 1
        })
    );
    ensure!(
        dst.as_slice().iter().all(|&p| p == 9),
        "a rejected copy changed the image"
    );
    Ok(())
}

fn pixel_access(m: &mut Meter, a: &Arena) -> CheckResult {
    let img = a.zeroed::<ImageF32<W, H>>()?;
    let (x, y) = black_box((17usize, 201usize));
    m.measure("Image<f32, 256, 256>::set", || {
        img.set(x, y, black_box(2.5))
    });
    let got = m.measure("Image<f32, 256, 256>::get", || {
        img.get(black_box(x), black_box(y))
    });
    ensure!(got == Some(2.5));
    ensure!(
        img.get(W, 0).is_none(),
        "get outside the image returned a pixel"
    );
    img.set(black_box(W), 0, 1.0);
    ensure!(
        img.as_slice().iter().filter(|&&p| p != 0.0).count() == 1,
        "set outside wrote"
    );
    img.set(0, H - 1, 7.0);
    let c = m.measure("Image<f32, 256, 256>::get_clamped", || {
        img.get_clamped(black_box(-5), black_box(H as isize + 3))
    });
    ensure!(c == 7.0);
    Ok(())
}

fn mask_count(m: &mut Meter, a: &Arena) -> CheckResult {
    let mask = a.zeroed::<Mask<W, H>>()?;
    let mut expected = 0;
    for (i, p) in mask.as_mut_slice().iter_mut().enumerate() {
        *p = pattern(i).is_multiple_of(3);
        expected += usize::from(*p);
    }
    let n = m.measure("Mask<256, 256>::count", || mask.count());
    ensure!(n == expected);
    ensure!(n > 0 && n < W * H);
    Ok(())
}
