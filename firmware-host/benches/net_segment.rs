//! The network segmenter on one 256×256 view, one ONNX Runtime thread (the default): the bundled
//! lightweight MultiResUNet's inference alone (`predict`: quantisation, the network, sigmoid) and
//! with its post-processing (`segment`: field of view, hysteresis, small components). The input
//! is the enhanced view of a simulated coronary case (seed 1), as the host chain makes it.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::Duration;
use vesselnav_core::segment::Segmenter;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_drivers::net_segment::NetParams;
use vesselnav_firmware_host::cmd::segment::Chain2d;
use vesselnav_firmware_host::imageio::GrayImage;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn bench(c: &mut Criterion) {
    let case = generate(&CaseParams::new(Kind::Coronary, 1, 256)).expect("simulated case");
    let [view, _] = &case.frame.views;
    let gray = GrayImage {
        width: 256,
        height: 256,
        bits: 16,
        pixels: view.clone(),
    };
    let mut chain = Chain2d::with_net(None, NetParams::new()).unwrap_or_else(|e| panic!("{e}"));
    chain.run(&gray).expect("chain");
    let enhanced = chain.enhanced.clone();
    let mut net = chain.net.take().expect("network");
    let mut mask = boxed_zeroed();
    let mut g = c.benchmark_group("net_segment_256");
    g.sample_size(30).measurement_time(Duration::from_secs(6));
    g.bench_function("predict", |b| {
        b.iter(|| net.predict(black_box(&enhanced)).expect("predict"))
    });
    g.bench_function("segment", |b| {
        b.iter(|| {
            net.segment(black_box(&enhanced), &mut mask)
                .expect("segment")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
