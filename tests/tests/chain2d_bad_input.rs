//! The per-view 2D chain (midway equalisation, field of view, enhancement, vesselness
//! segmentation) on bad input: all-zero, saturated and constant frames are a typed `Err`; pure
//! noise gives an empty mask and a view without vessels at most a trace; a vessel touching the
//! border is found; nothing panics.

use vesselnav_core::components::ComponentsWorkspace;
use vesselnav_core::enhance::{enhance, EnhanceError, EnhanceParams, EnhanceWorkspace};
use vesselnav_core::equalize::{midway_pair, EqualizeError, EqualizeWorkspace};
use vesselnav_core::image::{ImageF32, ImageU16, Mask};
use vesselnav_core::segment::{
    field_of_view_outside, FovParams, SegmentError, Segmenter, VesselnessParams,
    VesselnessSegmenter, VesselnessWorkspace,
};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_tests::scenes::{unit, H, W};

#[derive(Debug, PartialEq)]
enum ChainError {
    Equalize(EqualizeError),
    Enhance(EnhanceError),
    Segment(SegmentError),
}

/// Runs the chain on one view; returns the number of vessel pixels.
fn chain(raw: &ImageU16<W, H>) -> Result<usize, ChainError> {
    let mut eq_ws = boxed_zeroed::<EqualizeWorkspace>();
    let mut a = boxed_zeroed::<ImageF32<W, H>>();
    let mut b = boxed_zeroed::<ImageF32<W, H>>();
    midway_pair(raw, raw, &mut a, &mut b, &mut eq_ws).map_err(ChainError::Equalize)?;
    let mut seg_ws = boxed_zeroed::<VesselnessWorkspace<W, H>>();
    let mut dark = boxed_zeroed::<Mask<W, H>>();
    let mut scratch = boxed_zeroed::<Mask<W, H>>();
    let mut comps = boxed_zeroed::<ComponentsWorkspace<W, H>>();
    field_of_view_outside(
        &a,
        &FovParams::new(),
        &mut dark,
        &mut scratch,
        &mut *comps,
        &mut seg_ws.outside_fov,
    );
    let mut en = boxed_zeroed::<ImageF32<W, H>>();
    let mut en_ws = boxed_zeroed::<EnhanceWorkspace<W, H>>();
    enhance(&a, &mut en, &EnhanceParams::new(), &mut en_ws).map_err(ChainError::Enhance)?;
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    let mut seg = VesselnessSegmenter {
        params: VesselnessParams::new(),
        ws: &mut seg_ws,
    };
    seg.segment(&en, &mut mask).map_err(ChainError::Segment)?;
    Ok(mask.count())
}

fn filled(f: impl Fn(usize, usize) -> f32) -> Box<ImageU16<W, H>> {
    let mut img = boxed_zeroed::<ImageU16<W, H>>();
    for y in 0..H {
        for x in 0..W {
            img.set(x, y, (f(x, y).clamp(0.0, 1.0) * 65_535.0) as u16);
        }
    }
    img
}

#[test]
fn blank_frames_are_typed_errors() {
    for v in [0.0, 1.0, 0.37] {
        let img = filled(|_, _| v);
        assert_eq!(
            chain(&img),
            Err(ChainError::Equalize(EqualizeError::ConstantA)),
            "{v}"
        );
    }
}

#[test]
fn pure_noise_gives_an_empty_mask() {
    let img = filled(|x, y| unit((y * W + x) as u32));
    let n = chain(&img).unwrap();
    assert_eq!(n, 0, "noise segmented as {n} vessel pixels");
}

/// Not empty: the de-hazing's patch-shaped transmission leaves faint ridges that a few small
/// components survive; they stay a trace (under 0.5 % of the view).
#[test]
fn no_vessel_gives_at_most_a_trace() {
    // A smooth, hazy background with mild noise and no tubular structure.
    let img = filled(|x, y| {
        0.5 + 0.3 * x as f32 / W as f32
            + 0.1 * (y as f32 / 60.0).sin()
            + 0.01 * (unit((y * W + x) as u32) - 0.5)
    });
    let n = chain(&img).unwrap();
    assert!(n * 200 < W * H, "no vessel, but {n} vessel pixels");
}

#[test]
fn vessel_touching_the_border_is_found() {
    // A dark vessel 5 px wide running off the left and bottom edges.
    let img = filled(|x, y| {
        let d = (y as f32 - 0.8 * x as f32 - 60.0).abs() / 1.28;
        0.8 - 0.3 * (-d * d / (2.0 * 2.0 * 2.0)).exp() + 0.01 * (unit((y * W + x) as u32) - 0.5)
    });
    let n = chain(&img).unwrap();
    assert!(n > 300, "only {n} vessel pixels");
}

#[test]
fn saturated_view_with_a_few_pixels_does_not_panic() {
    // Nearly saturated: two grey levels only.
    let img = filled(|x, y| if (x * 7 + y * 13) % 97 == 0 { 0.9 } else { 1.0 });
    match chain(&img) {
        Ok(n) => assert!(n < 500, "{n}"),
        Err(e) => panic!("a two-level frame is valid input: {e:?}"),
    }
}

#[test]
fn non_finite_enhancement_input_is_an_error() {
    let mut img = boxed_zeroed::<ImageF32<W, H>>();
    img.set(3, 4, f32::NAN);
    img.set(5, 4, 0.5);
    let mut out = boxed_zeroed::<ImageF32<W, H>>();
    let mut ws = boxed_zeroed::<EnhanceWorkspace<W, H>>();
    assert_eq!(
        enhance(&img, &mut out, &EnhanceParams::new(), &mut ws),
        Err(EnhanceError::NonFinite)
    );
    let mut seg_ws = boxed_zeroed::<VesselnessWorkspace<W, H>>();
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    let mut seg = VesselnessSegmenter {
        params: VesselnessParams::new(),
        ws: &mut seg_ws,
    };
    assert_eq!(seg.segment(&img, &mut mask), Err(SegmentError::NonFinite));
}
