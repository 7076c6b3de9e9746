//! Tests of [`super`] (the vesselness filter).

use super::*;

fn line_image(width: f32) -> Box<ImageF32<48, 48>> {
    let mut img = Box::new(ImageF32::filled(0.1));
    for y in 0..48 {
        for x in 0..48 {
            let d = (x as f32 - 24.0).abs();
            if d <= width / 2.0 {
                img.set(x, y, 0.9);
            }
        }
    }
    img
}

#[test]
fn bright_line_answers_dark_line_does_not() {
    let img = line_image(5.0);
    let mut ws = Box::new(HessianWorkspace::new());
    let mut out = Box::new(ImageF32::filled(0.0));
    let p = FrangiParams::new();
    frangi(&img, &p, &mut ws, &mut out).unwrap();
    let on = out.get(24, 24).unwrap();
    let off = out.get(8, 24).unwrap();
    assert!(on > 0.5 && off < 0.01, "on {on} off {off}");
    let mut dark = Box::new(ImageF32::filled(0.0));
    dark.map_from(&img, |v| 1.0 - v);
    frangi(&dark, &p, &mut ws, &mut out).unwrap();
    assert!(out.get(24, 24).unwrap() < 0.01);
}

#[test]
fn blob_answers_less_than_line() {
    let mut img = Box::new(ImageF32::<48, 48>::filled(0.1));
    for y in 20..29 {
        for x in 20..29 {
            img.set(x, y, 0.9);
        }
    }
    for y in 0..48 {
        for x in 5..10 {
            img.set(x, y, 0.9);
        }
    }
    let mut ws = Box::new(HessianWorkspace::new());
    let mut out = Box::new(ImageF32::filled(0.0));
    frangi(&img, &FrangiParams::new(), &mut ws, &mut out).unwrap();
    assert!(out.get(24, 24).unwrap() < 0.5 * out.get(7, 24).unwrap());
}

/// The relative `c` makes the answer independent of the view's contrast (the plain `c` does
/// not), and the plain peak it reports is the plain filter's.
#[test]
fn relative_c_follows_the_contrast() {
    let faint = {
        let mut img = line_image(5.0);
        for v in img.as_mut_slice() {
            *v = 0.4 + 0.05 * (*v - 0.1);
        }
        // Noise-like texture, so the median strength is not zero.
        for (i, v) in img.as_mut_slice().iter_mut().enumerate() {
            *v += 0.002 * ((i * 7919 % 97) as f32 / 97.0 - 0.5);
        }
        img
    };
    let mut strong = Box::new(ImageF32::filled(0.0));
    strong.map_from(&faint, |v| 16.0 * (v - 0.4));
    let mut ws = Box::new(HessianWorkspace::new());
    let (mut a, mut b) = (
        Box::new(ImageF32::filled(0.0)),
        Box::new(ImageF32::filled(0.0)),
    );
    let rel = FrangiParams {
        c_relative: 8.0,
        ..FrangiParams::new()
    };
    let sa = frangi_masked(&faint, &rel, None, &mut ws, &mut a).unwrap();
    let sb = frangi_masked(&strong, &rel, None, &mut ws, &mut b).unwrap();
    for (x, y) in a.as_slice().iter().zip(b.as_slice()) {
        assert!((x - y).abs() < 1e-3, "{x} vs {y}");
    }
    assert!(a.get(24, 24).unwrap() > 0.5);
    assert!(
        (sb.c[0] / sa.c[0] - 16.0).abs() < 0.05,
        "{:?} {:?}",
        sa.c,
        sb.c
    );
    // The plain peak: the fixed-c filter's.
    let plain = FrangiParams::new();
    frangi(&faint, &plain, &mut ws, &mut b).unwrap();
    let peak = b.as_slice().iter().fold(0.0f32, |m, &v| m.max(v));
    assert!(
        (sa.peak_plain - peak).abs() < 1e-6,
        "{} vs {peak}",
        sa.peak_plain
    );
    // The lower bound holds, and excluded pixels are not in the plain peak.
    let floor = FrangiParams { c_min: 1.0, ..rel };
    let s = frangi_masked(&faint, &floor, None, &mut ws, &mut a).unwrap();
    assert!(s.c[..floor.scales].iter().all(|&c| (c - 1.0).abs() < 1e-4));
    let mut ex = Box::new(Mask::filled(false));
    for y in 0..48 {
        for x in 18..31 {
            ex.set(x, y, true);
        }
    }
    let s = frangi_masked(&faint, &rel, Some(&ex), &mut ws, &mut a).unwrap();
    assert!(s.peak_plain < 0.5 * sa.peak_plain, "{}", s.peak_plain);
}

#[test]
fn exp_neg_matches_libm() {
    let mut x = 0.0f32;
    while x > -87.0 {
        let (a, b) = (exp_neg(x), libm::expf(x));
        assert!((a - b).abs() <= 2e-6 * b + 1e-37, "{x}: {a} vs {b}");
        x -= 0.0137;
    }
    assert!(exp_neg(f32::NAN) < 1e-37);
    assert!(exp_neg(f32::NEG_INFINITY) < 1e-37);
    assert_eq!(exp_neg(0.0), 1.0);
}

#[test]
fn sqrt_nonneg_matches_libm() {
    let mut x = 1e-30f32;
    while x < 1e30 {
        let (a, b) = (sqrt_nonneg(x), libm::sqrtf(x));
        assert!((a - b).abs() <= 1e-6 * b, "{x}: {a} vs {b}");
        x *= 1.37;
    }
    assert_eq!(sqrt_nonneg(0.0), 0.0);
    assert_eq!(sqrt_nonneg(-1.0), 0.0);
}

#[test]
fn scales_follow_widths() {
    let p = FrangiParams::new();
    let s0 = p.sigma(0);
    assert!((s0 - 2.5 / (2.0 * 3f32.sqrt())).abs() < 1e-6);
    assert!((p.sigma(3) - 12.0 / (2.0 * 3f32.sqrt())).abs() < 1e-5);
}

#[test]
fn bad_params_and_input() {
    let mut ws = Box::new(HessianWorkspace::<16, 16>::new());
    let mut out = Box::new(ImageF32::filled(0.0));
    let img = ImageF32::<16, 16>::filled(0.0);
    let wide = FrangiParams {
        max_width_px: 40.0,
        ..FrangiParams::new()
    };
    assert_eq!(
        frangi(&img, &wide, &mut ws, &mut out),
        Err(VesselnessError::BadParams)
    );
    let mut nan = ImageF32::<16, 16>::filled(0.0);
    nan.set(0, 0, f32::INFINITY);
    let p = FrangiParams {
        max_width_px: 5.0,
        ..FrangiParams::new()
    };
    assert_eq!(
        frangi(&nan, &p, &mut ws, &mut out),
        Err(VesselnessError::NonFinite)
    );
    frangi(&img, &p, &mut ws, &mut out).unwrap();
    assert!(out.as_slice().iter().all(|&v| v == 0.0));
}

/// The separable smoothing equals the direct sum with reflected borders, at every pixel
/// (the border columns are computed from reflected copies of the row ends).
#[test]
fn gaussian_matches_direct_sum() {
    let mut img = Box::new(ImageF32::<40, 24>::filled(0.0));
    for (i, v) in img.as_mut_slice().iter_mut().enumerate() {
        *v = ((i * 7919) % 101) as f32 / 101.0;
    }
    let (mut tmp, mut out) = (
        Box::new(ImageF32::filled(0.0)),
        Box::new(ImageF32::filled(0.0)),
    );
    for (sigma, radius) in [(0.8f32, 3usize), (2.0, 6), (3.5, 11)] {
        gaussian(&img, sigma, radius, &mut tmp, &mut out);
        let k: Vec<f32> = (0..=2 * radius)
            .map(|j| {
                let d = j as f32 - radius as f32;
                libm::expf(-0.5 * d * d / (sigma * sigma))
            })
            .collect();
        let sum: f32 = k.iter().sum();
        for y in 0..24 {
            for x in 0..40 {
                let mut acc = 0.0f32;
                for (jy, &ky) in k.iter().enumerate() {
                    let yy = reflect(y as isize + jy as isize - radius as isize, 24);
                    for (jx, &kx) in k.iter().enumerate() {
                        let xx = reflect(x as isize + jx as isize - radius as isize, 40);
                        acc += ky * kx * img.get(xx, yy).unwrap();
                    }
                }
                let want = acc / (sum * sum);
                let got = out.get(x, y).unwrap();
                assert!(
                    (got - want).abs() < 1e-5,
                    "σ {sigma} ({x}, {y}): {got} vs {want}"
                );
            }
        }
    }
}

/// The AVX2 build of the filter gives the baseline's bits (responses and statistics), on a
/// 256² view of curved bars of several widths over noise and a smooth background, for the
/// segmenter's parameters (relative `c`, local noise gain, an excluded field of view), plain
/// Frangi, scikit-image's `c` (half the largest `S`) and the off-centre penalty.
#[test]
fn avx2_build_gives_the_baselines_bits() {
    #[cfg(target_arch = "x86_64")]
    crate::test_support::big_stack(|| {
        let Isa::Avx2(token) = Isa::detect() else {
            std::println!("skipped: this CPU has no AVX2, the baseline is the only build");
            return;
        };
        const N: usize = 256;
        let mut rng = crate::test_support::xorshift(0x9e37_79b9);
        let mut img: Box<ImageF32<N, N>> = Box::new(ImageF32::filled(0.0));
        for y in 0..N {
            for x in 0..N {
                let (xf, yf) = (x as f32, y as f32);
                let mut v = 0.2 + 0.1 * libm::sinf(xf * 0.03) * libm::cosf(yf * 0.02);
                for (k, w) in [1.5f32, 3.0, 6.0, 11.0].iter().enumerate() {
                    let cx = 40.0 + 55.0 * k as f32 + 12.0 * libm::sinf(yf * 0.05 + k as f32);
                    if (xf - cx).abs() <= w / 2.0 {
                        v += 0.5;
                    }
                }
                let noise = (rng() % 1000) as f32 / 1000.0 - 0.5;
                img.set(x, y, v + 0.08 * noise);
            }
        }
        let mut excluded: Box<Mask<N, N>> = Box::new(Mask::filled(false));
        for y in 0..N {
            for x in 0..N {
                let (dx, dy) = (x as f32 - 128.0, y as f32 - 128.0);
                excluded.set(x, y, dx * dx + dy * dy > 120.0 * 120.0);
            }
        }
        let segmenter = crate::segment::VesselnessParams::new().frangi;
        let variants = [
            (segmenter, Some(&*excluded)),
            (FrangiParams::new(), None),
            (
                FrangiParams {
                    c: 0.0,
                    ..FrangiParams::new()
                },
                None,
            ),
            (
                FrangiParams {
                    kappa: 0.5,
                    ..FrangiParams::new()
                },
                Some(&*excluded),
            ),
        ];
        let mut ws: Box<HessianWorkspace<N, N>> = Box::default();
        let (mut base, mut wide): (Box<ImageF32<N, N>>, Box<ImageF32<N, N>>) = (
            Box::new(ImageF32::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
        );
        for (i, (params, ex)) in variants.iter().enumerate() {
            let sb = frangi_on(Isa::Baseline, &img, params, *ex, &mut ws, &mut base).unwrap();
            let sw = frangi_on(Isa::Avx2(token), &img, params, *ex, &mut ws, &mut wide).unwrap();
            assert_eq!(
                sb.peak_plain.to_bits(),
                sw.peak_plain.to_bits(),
                "variant {i}"
            );
            for (a, b) in sb.c.iter().zip(sw.c.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "variant {i}: c");
            }
            let differ = base
                .as_slice()
                .iter()
                .zip(wide.as_slice())
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(differ, 0, "variant {i}: pixels that differ");
            assert!(
                base.as_slice().iter().any(|&v| v > 0.5),
                "variant {i}: bars found"
            );
        }
    });
}

/// `peak_plain_row` against every answer computed, for one row of `N` pixels.
fn check_peak_plain_row<const N: usize>(
    row: &[(f32, f32, bool)],
    scale: f32,
    peak: f32,
    use_excluded: bool,
) -> Result<(), proptest::test_runner::TestCaseError> {
    let (mut sh, mut s2, mut ex) = ([0.0f32; N], [0.0f32; N], [false; N]);
    for (i, &(h, s, e)) in row.iter().take(N).enumerate() {
        // Strengths over many decades: 10^(-6..6) of `s`.
        (sh[i], s2[i], ex[i]) = (h, s * libm::powf(10.0, 4.0 * scale - 6.0), e);
    }
    let inv_two_c2 = 50.0;
    let excluded = use_excluded.then_some(&ex);
    let mut want = peak;
    for i in 0..N {
        let p = sh[i] * (1.0 - exp_neg(-s2[i] * inv_two_c2));
        if !(use_excluded && ex[i]) && p > want {
            want = p;
        }
    }
    for lanes in [true, false] {
        let mut plain = [0.0f32; N];
        let got = peak_plain_row(&sh, &s2, inv_two_c2, excluded, peak, &mut plain, lanes);
        proptest::prop_assert_eq!(got.to_bits(), want.to_bits());
    }
    Ok(())
}

proptest::proptest! {
    /// The plain answers' peak with blocks skipped by the bound is the peak of every answer,
    /// bit for bit: strengths from none to far beyond saturation, peaks before the row from 0 to
    /// 1, with and without excluded pixels; rows of whole blocks and lanes (40 = 16 + 16 + 8)
    /// and with a last block shorter than a lane group (37 = 16 + 16 + 5); the bounds in lanes
    /// and by one running maximum (as without vector units).
    #[test]
    fn peak_plain_row_skips_only_blocks_that_cannot_raise_the_peak(
        row in proptest::collection::vec((0.0f32..=1.0, 0.0f32..4.0, proptest::prelude::any::<bool>()), 40),
        scale in 0.0f32..3.0,
        peak in 0.0f32..=1.0,
        use_excluded in proptest::prelude::any::<bool>(),
    ) {
        check_peak_plain_row::<40>(&row, scale, peak, use_excluded)?;
        check_peak_plain_row::<37>(&row, scale, peak, use_excluded)?;
    }
}
