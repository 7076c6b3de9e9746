//! Synthetic sequences for the pulsation cue: a textured scene whose left band moves
//! sub-pixel at the heart rate, a static band and a band of camera noise.

use super::*;
use crate::test_support::big_stack as with_big_stack;

const W: usize = 64;
const H: usize = 64;
const N: usize = 60;
const FPS: f32 = 30.0;
/// Heart rate of the synthetic pulsation: 72 bpm.
const HEART_HZ: f32 = 1.2;

type State = PulsationState<W, H, N>;
type Ws = PulsationWorkspace<W, H>;

/// Region of the synthetic scene a pixel belongs to.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Region {
    Pulsating,
    Static,
    Noisy,
    Margin,
}

fn region(x: usize, y: usize) -> Region {
    match x {
        8..=23 if (6..58).contains(&y) => Region::Pulsating,
        40..=57 if (6..28).contains(&y) => Region::Static,
        40..=57 if (36..58).contains(&y) => Region::Noisy,
        _ => Region::Margin,
    }
}

/// Band-limited texture: a sum of plane waves at several wavelengths and orientations.
fn texture(x: f32, y: f32) -> f32 {
    const WAVES: [(f32, f32, f32); 5] = [
        (5.0, 0.3, 0.0),
        (7.0, 1.9, 1.0),
        (9.0, 0.9, 2.0),
        (13.0, 2.6, 0.5),
        (21.0, 1.2, 1.5),
    ];
    let mut v = 0.0;
    for (lambda, theta, ph) in WAVES {
        let k = 2.0 * core::f32::consts::PI / lambda;
        v += libm::sinf(k * (x * libm::cosf(theta) + y * libm::sinf(theta)) + ph);
    }
    128.0 + 18.0 * v
}

/// Deterministic uniform noise in `[-1, 1]` (a 32-bit LCG).
struct Lcg(u32);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (self.0 >> 8) as f32 / (1u32 << 23) as f32 - 1.0
    }
}

/// Frame `t` of the scene: the pulsating band is displaced by `amp_px · sin(2π hz t)` along x
/// (with a smooth profile across the band), the noisy band gets uniform noise of `noise` grey
/// levels (standard deviation `noise / √3`), the rest is static.
fn frame(t: usize, hz: f32, amp_px: f32, noise: f32, rng: &mut Lcg, out: &mut Image<Rgb8, W, H>) {
    let phase = 2.0 * core::f32::consts::PI * hz * t as f32 / FPS;
    let d = amp_px * libm::sinf(phase);
    for y in 0..H {
        for x in 0..W {
            let mut dx = 0.0;
            if region(x, y) == Region::Pulsating {
                let u = (x as f32 - 15.5) / 8.0;
                dx = d * (1.0 - u * u).max(0.0);
            }
            let mut v = texture(x as f32 - dx, y as f32);
            if region(x, y) == Region::Noisy {
                v += noise * rng.next();
            }
            let g = v.round().clamp(0.0, 255.0) as u8;
            out.set(x, y, [g, g, g]);
        }
    }
}

fn params() -> PulsationParams {
    PulsationParams {
        median_radius: 2,
        // The synthetic regions are 16-18 px wide: denoise at their scale, not at that of
        // renal vessels at 480x270 (the default).
        denoise_sigma: 2.0,
        ..PulsationParams::paper()
    }
}

/// Mean of `img` over a region, shrunk by `inset` pixels from the region's border.
fn region_mean(img: &ImageF32<W, H>, which: Region, inset: usize) -> f32 {
    let (mut s, mut n) = (0.0, 0);
    for y in inset..H - inset {
        for x in inset..W - inset {
            let inside = (x - inset..=x + inset)
                .all(|xx| (y - inset..=y + inset).all(|yy| region(xx, yy) == which));
            if inside {
                s += img.get(x, y).unwrap_or(0.0);
                n += 1;
            }
        }
    }
    assert!(n > 0, "region {which:?} is empty");
    s / n as f32
}

/// Pushes `frames` frames of the scene, returns `P_v` and the summary.
fn run(
    st: &mut State,
    ws: &mut Ws,
    start: usize,
    frames: usize,
    amp_px: f32,
    noise: f32,
) -> (Box<ImageF32<W, H>>, PulsationSummary) {
    let p = params();
    let mut rng = Lcg(7 + start as u32);
    let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
    for t in start..start + frames {
        frame(t, HEART_HZ, amp_px, noise, &mut rng, &mut img);
        st.push_frame(&img, &p, ws).expect("frame accepted");
    }
    let mut pv = Box::new(ImageF32::<W, H>::filled(0.0));
    let sum = st.probability(&p, ws, &mut pv).expect("window full");
    (pv, sum)
}

#[test]
fn pulsating_region_is_found_static_and_noise_are_not() {
    with_big_stack(|| {
        let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
        // 5 s: the band-pass settles, then a full 2 s window.
        let (pv, sum) = run(&mut st, &mut ws, 0, 150, 0.3, 6.0);
        let mean = |img: &ImageF32<W, H>| {
            [Region::Pulsating, Region::Static, Region::Noisy].map(|r| region_mean(img, r, 3))
        };
        let [p, s, n] = mean(&pv);
        let [lp, ls, ln] = mean(ws.l_normalised());
        std::println!(
            "P_v pulsating {p:.3} static {s:.3} noise {n:.3}; L/C {lp:.3} {ls:.3} {ln:.3}, C = {:.4} px",
            sum.norm_px
        );
        // Eq. 8 maps L = 0 to 1/2 - atan(3)/π = 0.102: static and noise sit near that floor.
        assert!(p > 0.8, "pulsating P_v {p}");
        assert!(s < 0.15 && ls < 0.1, "static P_v {s}, L/C {ls}");
        assert!(n < 0.2 && ln < 0.2, "noise P_v {n}, L/C {ln}");
        // A sanity bound only: the absolute displacement scale is not calibrated (the band's
        // peak frequency stands in for each pixel's local frequency), P_v is relative to C.
        assert!(
            sum.norm_px > 0.03 && sum.norm_px < 0.6,
            "C = {}",
            sum.norm_px
        );
    });
}

#[test]
fn breathing_rate_motion_is_rejected() {
    // The same 0.3 px motion at 0.25 Hz (breathing) must not look like a pulse: its L stays
    // well below that of the heart-rate motion.
    with_big_stack(|| {
        let p = params();
        let mut l = [0.0f32; 2];
        for (k, hz) in [HEART_HZ, 0.25].into_iter().enumerate() {
            let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
            let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
            let mut rng = Lcg(3);
            for t in 0..210 {
                frame(t, hz, 0.3, 6.0, &mut rng, &mut img);
                st.push_frame(&img, &p, &mut ws).expect("frame accepted");
            }
            let mut pv = Box::new(ImageF32::<W, H>::filled(0.0));
            let sum = st.probability(&p, &mut ws, &mut pv).expect("window full");
            l[k] = sum.max_px;
        }
        std::println!("max L: heart {:.4} px, breathing {:.4} px", l[0], l[1]);
        assert!(
            l[1] < 0.25 * l[0],
            "breathing L {} vs heart L {}",
            l[1],
            l[0]
        );
    });
}

#[test]
fn window_forgets_a_pulsation_that_stopped() {
    // Streaming: after the motion stops, L falls back once the window and the band-pass have
    // moved past it, with the same state and no reset.
    with_big_stack(|| {
        let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
        let (_, during) = run(&mut st, &mut ws, 0, 150, 0.3, 6.0);
        let (_, after) = run(&mut st, &mut ws, 150, 120, 0.0, 6.0);
        std::println!(
            "max L during {:.4} px, after {:.4} px",
            during.max_px,
            after.max_px
        );
        assert_eq!(after.frames, 270);
        assert_eq!(st.frames_in_window(), N);
        assert!(
            after.max_px < 0.3 * during.max_px,
            "{} vs {}",
            after.max_px,
            during.max_px
        );
    });
}

#[test]
fn bad_input_gets_clear_errors() {
    with_big_stack(|| {
        let p = params();
        let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
        let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
        let mut pv = Box::new(ImageF32::<W, H>::filled(0.0));
        let mut rng = Lcg(1);
        // Clip shorter than the window.
        for t in 0..10 {
            frame(t, HEART_HZ, 0.3, 6.0, &mut rng, &mut img);
            st.push_frame(&img, &p, &mut ws).expect("frame accepted");
        }
        let short = st.probability(&p, &mut ws, &mut pv);
        assert_eq!(
            short,
            Err(PulsationError::WindowNotFull { have: 10, need: N })
        );
        // A frozen feed repeats the last frame.
        assert_eq!(
            st.push_frame(&img, &p, &mut ws),
            Err(PulsationError::FrozenFrame)
        );
        // Saturated (glare) and blank frames.
        img.fill([255; 3]);
        assert_eq!(
            st.push_frame(&img, &p, &mut ws),
            Err(PulsationError::SaturatedFrame)
        );
        img.fill([40; 3]);
        assert_eq!(
            st.push_frame(&img, &p, &mut ws),
            Err(PulsationError::BlankFrame)
        );
        // Refused frames leave the state unchanged.
        assert_eq!(st.frames_in_window(), 10);
        // A window that does not match the state's N, and inconsistent cut-offs.
        let long = PulsationParams { window_s: 3.0, ..p };
        frame(10, HEART_HZ, 0.3, 6.0, &mut rng, &mut img);
        assert_eq!(
            st.push_frame(&img, &long, &mut ws),
            Err(PulsationError::WindowMismatch {
                need: 90,
                capacity: N
            })
        );
        let inverted = PulsationParams {
            low_hz: 3.0,
            high_hz: 2.0,
            ..p
        };
        assert_eq!(
            st.push_frame(&img, &inverted, &mut ws),
            Err(PulsationError::InvalidParams)
        );
        let deep = PulsationParams { levels: 5, ..p };
        assert_eq!(
            st.push_frame(&img, &deep, &mut ws),
            Err(PulsationError::TooManyLevels)
        );
        std::println!("{}", PulsationError::WindowNotFull { have: 10, need: N });
    });
}

#[test]
fn faint_pulsation_is_found_across_the_heart_rate_band() {
    // 0.1 px, the faintest motion of the target range, at 60 and 100 bpm.
    for hz in [1.0f32, 100.0 / 60.0] {
        with_big_stack(move || {
            let p = params();
            let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
            let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
            let mut rng = Lcg(5);
            for t in 0..150 {
                frame(t, hz, 0.1, 6.0, &mut rng, &mut img);
                st.push_frame(&img, &p, &mut ws).expect("frame accepted");
            }
            let mut pv = Box::new(ImageF32::<W, H>::filled(0.0));
            st.probability(&p, &mut ws, &mut pv).expect("window full");
            let [pp, ps, pn] =
                [Region::Pulsating, Region::Static, Region::Noisy].map(|r| region_mean(&pv, r, 3));
            std::println!("{hz:.2} Hz, 0.1 px: P_v pulsating {pp:.3} static {ps:.3} noise {pn:.3}");
            assert!(pp > 0.7 && ps < 0.15 && pn < 0.3, "{pp} {ps} {pn}");
        });
    }
}

#[test]
fn a_tool_that_passed_before_the_window_leaves_no_pulsation_behind() {
    // A dark bar (a tool shaft) sweeps over the static region at 2 px per frame during frames
    // 40-60; the window holds frames 60-119. With the motion gate its wake stays near the
    // static floor; without it (gate thresholds out of reach) the band-pass rings there.
    let wake = |gated: bool| -> f32 {
        let (tx, rx) = std::sync::mpsc::channel();
        with_big_stack(move || {
            let mut p = params();
            if !gated {
                p.gate_rad = 1.0e9;
                p.gate_amplitude_ratio = 1.0e9;
            }
            let (mut st, mut ws) = (Box::new(State::new()), Box::new(Ws::new()));
            let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
            let mut rng = Lcg(9);
            for t in 0..120 {
                frame(t, HEART_HZ, 0.3, 2.0, &mut rng, &mut img);
                if (40..60).contains(&t) {
                    let x0 = 30 + 2 * (t - 40);
                    for y in 4..30 {
                        for x in x0..(x0 + 6).min(W) {
                            img.set(x, y, [40, 40, 44]);
                        }
                    }
                }
                st.push_frame(&img, &p, &mut ws).expect("frame accepted");
            }
            let mut pv = Box::new(ImageF32::<W, H>::filled(0.0));
            let sum = st.probability(&p, &mut ws, &mut pv).expect("window full");
            let l = ws.l_normalised();
            let (s, q) = (
                region_mean(l, Region::Static, 3),
                region_mean(l, Region::Pulsating, 3),
            );
            std::println!(
                "static {:.4} px, pulsating {:.4} px",
                s * sum.norm_px,
                q * sum.norm_px
            );
            tx.send(s / q).expect("send");
        });
        rx.recv().expect("result")
    };
    let (on, off) = (wake(true), wake(false));
    std::println!("wake L over pulsation L: gated {on:.3}, ungated {off:.3}");
    assert!(on < 0.15, "gated wake {on} of the pulsation");
    assert!(on < 0.5 * off, "gate {on} vs none {off}");
}
