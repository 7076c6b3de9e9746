//! The whole biplane reconstruction of a 256×256 pair (equalisation, both views' 2D chains,
//! matching, triangulation) on simulated cases: on one core (the core's
//! `BiplaneReconstructor::reconstruct`), and with the two views' chains on two threads
//! (`HostReconstructor`). `tools/reference_pipeline.py` times the same steps in Python on the
//! same case folders (`vesselnav simulate --kind K --seed 1`).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vesselnav_core::clock::NoClock;
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::Image;
use vesselnav_core::pipeline::{BiplaneReconstructor, ReconstructorWorkspace};
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

type Frame = Image<u16, W, H>;

fn case(kind: Kind) -> ([Box<Frame>; 2], BiplaneGeometry) {
    let c = generate(&CaseParams::new(kind, 1, W)).expect("simulated case");
    let frames = c.frame.views.clone().map(|v| {
        let mut img = boxed_zeroed::<Frame>();
        img.copy_from_slice(&v).expect("256x256");
        img
    });
    let [a, b] = *c.cameras();
    (frames, BiplaneGeometry { a, b })
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("reconstruct_256");
    for kind in [Kind::Phantom, Kind::Coronary, Kind::Thin] {
        let ([a, b], geom) = case(kind);
        let rec = BiplaneReconstructor::default();
        let mut ws = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
        let mut out = boxed_zeroed::<Reconstruction>();
        g.bench_function(format!("{}_one_core", kind.name()), |bch| {
            bch.iter(|| {
                rec.reconstruct(
                    black_box(&a),
                    black_box(&b),
                    &geom,
                    &mut ws,
                    &NoClock,
                    &mut out,
                )
                .ok();
                black_box(out.num_branches())
            })
        });
        let mut host = HostReconstructor::new(Default::default(), true);
        g.bench_function(format!("{}_two_threads", kind.name()), |bch| {
            bch.iter(|| {
                host.run(black_box(&a), black_box(&b), &geom).ok();
                black_box(host.output.num_branches())
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
