//! Tests of the network segmenter with the bundled model (`models/lightweight.onnx`) through
//! ONNX Runtime. The runtime comes from `./venv` (tools/setup.sh; `.cargo/config.toml` points
//! `ORT_DYLIB_PATH` at it), so these tests always run where the README's test command ran.

use super::*;

// The pipeline's size: the bundled model is trained on whole 256x256 views (at 64x64 it finds
// nothing, see models/MODEL.md).
const W: usize = 256;
const H: usize = 256;

fn bundled() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/lightweight.onnx")
}

fn segmenter() -> OrtSegmenter<W, H> {
    OrtSegmenter::new(ModelSource::File(&bundled()), NetParams::new())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Column of the vessel's centre in row `y`: the parabola `u = 128 + 0.002 (v - 128)^2`.
fn centre(y: usize) -> f32 {
    let t = y as f32 - 128.0;
    128.0 + 0.002 * (t * t)
}

/// Distance of pixel `(x, y)` from the vessel's centre along its row.
fn off_centre(x: usize, y: usize) -> f32 {
    (x as f32 - centre(y)).abs()
}

/// A dark, slightly noisy background with a bright curved vessel 5 px wide, with a cylinder's
/// profile (tools/train/fixture_net.py makes the same view bit for bit).
fn vessel_view() -> Box<ImageF32<W, H>> {
    let mut img: Box<ImageF32<W, H>> = boxed_zeroed();
    let mut state = 12345u32;
    for y in 0..H {
        for x in 0..W {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (state >> 8) as f32 / (1u32 << 24) as f32 * 0.04;
            let d = off_centre(x, y);
            let profile = if d < 2.5 {
                (6.25 - d * d).sqrt() / 2.5
            } else {
                0.0
            };
            img.as_mut_slice()[y * W + x] = 0.05 + 0.6 * profile + noise;
        }
    }
    img
}

#[test]
fn finds_a_bright_vessel_and_nothing_on_a_flat_view() {
    let mut s = segmenter();
    let view = vessel_view();
    let mut mask: Box<Mask<W, H>> = boxed_zeroed();
    s.segment(&view, &mut mask).unwrap();
    let (mut vessel, mut inside, mut outside) = (0, 0, 0);
    for y in 8..H - 8 {
        for x in 0..W {
            let d = off_centre(x, y);
            vessel += usize::from(d < 2.5);
            if mask.as_slice()[y * W + x] {
                if d < 4.0 {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
    }
    // At least 40 % of the vessel's pixels (the model draws vessels a little narrower than
    // their full width) are found, and little off it.
    assert!(
        inside * 10 >= vessel * 4,
        "vessel pixels found: {inside} of {vessel}"
    );
    assert!(outside <= inside / 4, "{outside} pixels off the vessel");
    let flat: Box<ImageF32<W, H>> = boxed_zeroed();
    s.segment(&flat, &mut mask).unwrap();
    assert_eq!(mask.count(), 0);
}

#[test]
fn same_bits_run_to_run_and_across_sessions() {
    let view = vessel_view();
    let mut a = segmenter();
    let mut b = segmenter();
    a.predict(&view).unwrap();
    let first: Vec<u32> = a
        .probability
        .as_slice()
        .iter()
        .map(|p| p.to_bits())
        .collect();
    a.predict(&view).unwrap();
    let again: Vec<u32> = a
        .probability
        .as_slice()
        .iter()
        .map(|p| p.to_bits())
        .collect();
    b.predict(&view).unwrap();
    let other: Vec<u32> = b
        .probability
        .as_slice()
        .iter()
        .map(|p| p.to_bits())
        .collect();
    assert_eq!(first, again);
    assert_eq!(first, other);
}

#[test]
fn field_of_view_and_bad_input() {
    let mut s = segmenter();
    let view = vessel_view();
    let mut mask: Box<Mask<W, H>> = boxed_zeroed();
    s.outside_fov.fill(true);
    s.segment(&view, &mut mask).unwrap();
    assert_eq!(mask.count(), 0, "nothing outside the field of view");
    s.outside_fov.fill(false);
    let mut nan = vessel_view();
    nan.as_mut_slice()[100] = f32::NAN;
    assert_eq!(s.segment(&nan, &mut mask), Err(SegmentError::NonFinite));
    s.params.low = 0.9;
    assert_eq!(s.segment(&view, &mut mask), Err(SegmentError::BadParams));
}

#[test]
fn missing_or_broken_model_is_one_clear_error() {
    let missing = Path::new("/nonexistent/model.onnx");
    let e = OrtSegmenter::<W, H>::new(ModelSource::File(missing), NetParams::new())
        .err()
        .unwrap();
    let text = e.to_string();
    assert!(matches!(e, NetError::Model(_)), "{text}");
    assert!(text.contains("not found") && !text.contains('\n'), "{text}");
    let e = OrtSegmenter::<W, H>::new(ModelSource::Bytes(b"not a model"), NetParams::new())
        .err()
        .unwrap();
    assert!(matches!(e, NetError::Model(_)), "{e}");
    let bad = NetParams {
        threads: 0,
        ..NetParams::new()
    };
    let e = OrtSegmenter::<W, H>::new(ModelSource::File(&bundled()), bad);
    assert_eq!(e.err(), Some(NetError::BadParams));
}

#[test]
fn runtime_error_names_the_fix() {
    let e = NetError::Runtime("library not found".into()).to_string();
    assert!(
        e.contains("tools/setup.sh") && e.contains(RUNTIME_ENV),
        "{e}"
    );
}

#[test]
fn finds_the_newest_runtime_in_a_venv() {
    let root = std::env::temp_dir().join(format!("vesselnav-ort-venv-{}", std::process::id()));
    let capi = root.join("venv/lib/python3.11/site-packages/onnxruntime/capi");
    std::fs::create_dir_all(&capi).unwrap();
    assert_eq!(runtime_in_venv(&root.join("venv")), None);
    for f in [
        "libonnxruntime.so.1.31.0",
        "libonnxruntime.so.1.32.0",
        "libonnxruntime_providers_shared.so",
    ] {
        std::fs::write(capi.join(f), b"").unwrap();
    }
    assert_eq!(
        runtime_in_venv(&root.join("venv")),
        Some(capi.join("libonnxruntime.so.1.32.0"))
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn matches_python_onnxruntime_on_the_bundled_model() {
    // tools/train/fixture_net.py: the same view through Python's onnxruntime.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/net_reference.json"),
    )
    .unwrap();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut s = segmenter();
    s.predict(&vessel_view()).unwrap();
    let p = s.probability.as_slice();
    let mean = p.iter().map(|&v| v as f64).sum::<f64>() / p.len() as f64;
    let want = r["mean_probability"].as_f64().unwrap();
    assert!((mean - want).abs() < 1e-5, "mean {mean} vs {want}");
    for s in r["samples"].as_array().unwrap() {
        let (y, x) = (
            s[0].as_u64().unwrap() as usize,
            s[1].as_u64().unwrap() as usize,
        );
        let want = s[2].as_f64().unwrap();
        let got = p[y * W + x] as f64;
        assert!((got - want).abs() < 1e-5, "({y}, {x}): {got} vs {want}");
    }
}
