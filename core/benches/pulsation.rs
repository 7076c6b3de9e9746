//! The pulsation cue streaming at paper B's 480×270, 2 s window at 30 fps: the cost of one
//! `push_frame` (the per-frame work, the same for every frame) and of one `probability` query.
//! Target: ≥ 30 frames per second on one core (≤ 33 ms per frame).
//!
//! Run: `cargo bench -p vesselnav-core --bench pulsation`

use criterion::{criterion_group, Criterion};
use std::hint::black_box;
use vesselnav_core::config::{ENDO_HEIGHT as H, ENDO_PULSE_WINDOW_FRAMES as N, ENDO_WIDTH as W};
use vesselnav_core::endo::pulsation::{PulsationParams, PulsationState, PulsationWorkspace};
use vesselnav_core::endo::Rgb8;
use vesselnav_core::image::{Image, ImageF32};

/// A textured frame with a pulsating patch, displaced by `d` pixels.
fn frame(d: f32, out: &mut Image<Rgb8, W, H>) {
    for y in 0..H {
        for x in 0..W {
            let dx = if (100..200).contains(&x) { d } else { 0.0 };
            let (xf, yf) = (x as f32 - dx, y as f32);
            let v = 128.0
                + 30.0 * (0.9 * xf + 0.4 * yf).sin() * (0.2 * yf).cos()
                + 20.0 * (0.31 * xf - 0.7 * yf).sin();
            let g = v.clamp(0.0, 255.0) as u8;
            out.set(x, y, [g, g.saturating_sub(30), g.saturating_sub(60)]);
        }
    }
}

fn bench(c: &mut Criterion) {
    let p = PulsationParams::paper();
    let mut st = Box::new(PulsationState::<W, H, N>::new());
    let mut ws = Box::new(PulsationWorkspace::<W, H>::new());
    let frames: Vec<Box<Image<Rgb8, W, H>>> = (0..30)
        .map(|t| {
            let mut f = Box::new(Image::filled([0; 3]));
            frame(
                0.3 * (2.0 * std::f32::consts::PI * 1.2 * t as f32 / 30.0).sin(),
                &mut f,
            );
            f
        })
        .collect();
    for t in 0..N {
        st.push_frame(&frames[t % 30], &p, &mut ws).expect("frame");
    }
    let mut t = 0;
    c.bench_function("pulsation push_frame 480x270", |b| {
        b.iter(|| {
            t += 1;
            st.push_frame(black_box(&frames[t % 30]), &p, &mut ws)
                .expect("frame");
        })
    });
    let mut out = Box::new(ImageF32::<W, H>::filled(0.0));
    c.bench_function("pulsation probability 480x270", |b| {
        b.iter(|| black_box(st.probability(&p, &mut ws, &mut out).expect("window")))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}

fn main() {
    // The state and workspace are tens of megabytes; build them on a thread with room for
    // the temporaries of `Box::new`.
    std::thread::Builder::new()
        .stack_size(512 << 20)
        .spawn(|| {
            benches();
            Criterion::default().configure_from_args().final_summary();
        })
        .expect("spawn")
        .join()
        .expect("bench thread");
}
