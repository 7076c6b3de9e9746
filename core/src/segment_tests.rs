//! Tests of the vesselness segmenter and the field of view.

use super::*;

fn tree() -> Box<ImageF32<64, 64>> {
    let mut img = Box::new(ImageF32::filled(0.1));
    for y in 0..64 {
        for x in 30..34 {
            img.set(x, y, 0.8);
        }
    }
    for x in 0..30 {
        for y in 20..23 {
            img.set(x, y, 0.7);
        }
    }
    img
}

fn small_params() -> VesselnessParams {
    VesselnessParams {
        frangi: FrangiParams {
            min_width_px: 2.5,
            max_width_px: 6.0,
            ..FrangiParams::new()
        },
        ..VesselnessParams::new()
    }
}

#[test]
fn finds_lines_and_not_background() {
    let img = tree();
    let mut ws = Box::new(VesselnessWorkspace::new());
    let mut seg = VesselnessSegmenter {
        params: small_params(),
        ws: &mut ws,
    };
    let mut m = Box::new(Mask::filled(false));
    seg.segment(&img, &mut m).unwrap();
    assert!(m.get(31, 40).unwrap() && m.get(10, 21).unwrap());
    assert!(!m.get(10, 50).unwrap() && !m.get(50, 5).unwrap());
}

/// Regression: thresholded vesselness stopped 1-2 px inside the edges of a wide vessel (the
/// phantom's 10-15 px tubes lost a quarter of their area); the half-maximum edges restore
/// the width.
#[test]
fn wide_vessel_keeps_its_width() {
    /// Blur of the imaging, pixels (σ).
    const BLUR: f32 = 0.6;
    let mut img = Box::new(ImageF32::<64, 64>::filled(0.1));
    for y in 0..64 {
        for x in 0..64 {
            // The projection of a cylinder 14 px across (columns 25..=38), contrast ∝ its
            // thickness, blurred: half of the centre's at |d| ≈ 6.06, so its full width at
            // half maximum covers the 12 columns 26..=37.
            let (mut v, mut wsum) = (0.0, 0.0);
            for k in 0..41 {
                let u = (k as f32 - 20.0) * 0.1;
                let d = (x as f32 - 31.5 + u) / 7.0;
                let w = libm::expf(-0.5 * u * u / (BLUR * BLUR));
                v += w * libm::sqrtf((1.0 - d * d).max(0.0));
                wsum += w;
            }
            img.set(x, y, 0.1 + 0.8 * v / wsum);
        }
    }
    let width = |edges: EdgeParams| {
        let mut ws = Box::new(VesselnessWorkspace::new());
        let params = VesselnessParams {
            frangi: FrangiParams {
                min_width_px: 10.0,
                max_width_px: 15.0,
                scales: 2,
                ..FrangiParams::new()
            },
            edges,
            ..VesselnessParams::new()
        };
        let mut seg = VesselnessSegmenter {
            params,
            ws: &mut ws,
        };
        let mut m = Box::new(Mask::filled(false));
        seg.segment(&img, &mut m).unwrap();
        (0..64).filter(|&x| m.get(x, 32).unwrap()).count()
    };
    let off = EdgeParams {
        grow_px: 0,
        ..EdgeParams::new()
    };
    let (narrow, grown) = (width(off), width(EdgeParams::new()));
    assert!(narrow <= 10, "{narrow} (the test no longer shows the bug)");
    assert_eq!(grown, 12);
}

#[test]
fn surround_is_ignored() {
    let img = tree();
    let mut ws = Box::new(VesselnessWorkspace::new());
    for y in 0..64 {
        for x in 0..64 {
            let (dx, dy) = (x as f32 - 31.5, y as f32 - 31.5);
            ws.outside_fov.set(x, y, dx * dx + dy * dy > 30.0 * 30.0);
        }
    }
    let mut seg = VesselnessSegmenter {
        params: small_params(),
        ws: &mut ws,
    };
    let mut m = Box::new(Mask::filled(false));
    seg.segment(&img, &mut m).unwrap();
    assert!(m.get(31, 32).unwrap());
    assert!(!m.get(0, 0).unwrap() && !m.get(31, 0).unwrap());
}

#[test]
fn flat_and_bad_inputs() {
    let mut ws = Box::new(VesselnessWorkspace::<64, 64>::new());
    let mut m = Box::new(Mask::filled(true));
    let flat = Box::new(ImageF32::filled(0.4));
    let mut seg = VesselnessSegmenter {
        params: small_params(),
        ws: &mut ws,
    };
    seg.segment(&flat, &mut m).unwrap();
    assert_eq!(m.count(), 0);
    let mut nan = Box::new(ImageF32::filled(0.4));
    nan.set(3, 3, f32::NAN);
    assert_eq!(seg.segment(&nan, &mut m), Err(SegmentError::NonFinite));
    seg.params.classes = 1;
    assert_eq!(seg.segment(&flat, &mut m), Err(SegmentError::BadParams));
    seg.params.classes = 3;
    for bad in [-1.0, f32::NAN, f32::INFINITY] {
        seg.params.min_elongation = bad;
        assert_eq!(seg.segment(&flat, &mut m), Err(SegmentError::BadParams));
    }
    seg.params.min_elongation = 0.0;
    seg.ws.outside_fov.fill(true);
    assert_eq!(
        seg.segment(&flat, &mut m),
        Err(SegmentError::EmptyFieldOfView)
    );
}

#[test]
fn fov_surround_found_on_dark_corners() {
    let mut view = Box::new(ImageF32::<64, 64>::filled(0.0));
    for y in 0..64 {
        for x in 0..64 {
            let (dx, dy) = (x as f32 - 31.5, y as f32 - 31.5);
            let inside = dx * dx + dy * dy <= 30.0 * 30.0;
            view.set(x, y, if inside { 0.5 + 0.004 * x as f32 } else { 0.02 });
        }
    }
    let mut dark = Box::new(Mask::filled(false));
    let mut scratch = Box::new(Mask::filled(false));
    let mut ws = Box::new(crate::components::ComponentsWorkspace::new());
    let mut out = Box::new(Mask::filled(false));
    let p = FovParams {
        min_radius_px: 2,
        ..FovParams::new()
    };
    let n = field_of_view_outside(&view, &p, &mut dark, &mut scratch, &mut *ws, &mut out);
    assert!(n > 0 && out.get(0, 0).unwrap() && !out.get(32, 32).unwrap());
    // Without a surround, a dark vessel 3 px wide running off the border is not surround.
    view.fill(0.6);
    for y in 0..40 {
        for x in 31..34 {
            view.set(x, y, 0.02);
        }
    }
    let n = field_of_view_outside(&view, &p, &mut dark, &mut scratch, &mut *ws, &mut out);
    assert_eq!(n, 0, "the vessel was taken for surround");
    let flat = Box::new(ImageF32::<64, 64>::filled(0.3));
    assert_eq!(
        field_of_view_outside(&flat, &p, &mut dark, &mut scratch, &mut *ws, &mut out),
        0
    );
}

use crate::noise_map::tests::hash_noise;

/// Regression: with `c` relative to the view's median structure, a region whose noise the
/// de-haze amplified (a dense part of the patient, low transmission) was segmented as a mesh of
/// vessels, and the view's skeleton overflowed the path set (44 of the first 58 pairs of a
/// simulated coronary recording gave no centerline). The local noise gain keeps that region
/// empty and the vessel in the quiet region whole.
#[test]
fn amplified_noise_region_is_not_vessel() {
    // Debug builds construct the 128×128 workspace on the stack before boxing it.
    crate::test_support::big_stack(amplified_noise_region_is_not_vessel_body);
}

fn amplified_noise_region_is_not_vessel_body() {
    const N: usize = 128;
    // Detector noise is blurred by the detector: 3×3 means of white noise.
    let noise = |x: usize, y: usize| {
        let mut acc = 0.0;
        for dy in 0..3 {
            for dx in 0..3 {
                acc += hash_noise((y + dy) * (N + 2) + x + dx);
            }
        }
        acc / 3.0
    };
    let mut img = Box::new(ImageF32::<N, N>::filled(0.0));
    for y in 0..N {
        for x in 0..N {
            // A 4 px vessel (blurred bar) in faint noise; from x = 80 on, ten times the noise.
            let dx = x as f32 - 32.0;
            let bar = 0.35 * libm::expf(-dx * dx / (2.0 * 1.6 * 1.6));
            let amp = if x < 80 { 0.03 } else { 0.3 };
            img.set(x, y, 0.3 + bar + amp * noise(x, y));
        }
    }
    let run = |params: VesselnessParams| {
        let mut ws = Box::new(VesselnessWorkspace::new());
        let mut seg = VesselnessSegmenter {
            params,
            ws: &mut ws,
        };
        let mut m = Box::new(Mask::<N, N>::filled(false));
        seg.segment(&img, &mut m).unwrap();
        let right = (0..N)
            .flat_map(|y| (88..N).map(move |x| (x, y)))
            .filter(|&(x, y)| m.get(x, y).unwrap())
            .count();
        let on_bar = (8..N - 8).filter(|&y| m.get(32, y).unwrap()).count();
        (right, on_bar)
    };
    // The noise gain off: the scenario reproduces the failure.
    let mut plain = VesselnessParams::new();
    plain.frangi.noise_radius = 0;
    let (right_plain, _) = run(plain);
    assert!(
        right_plain > 500,
        "only {right_plain} px without the noise gain"
    );
    let (right, on_bar) = run(VesselnessParams::new());
    // 40 × 128 px right of x = 88.
    assert!(right < 150, "{right} mask pixels in the noisy region");
    assert!(on_bar > (N - 16) * 9 / 10, "vessel found on {on_bar} rows");
}
