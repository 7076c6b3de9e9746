//! Time to simulate one biplane pair (both views, ground truth included) per kind and size.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_pair");
    g.sample_size(10);
    for (kind, name) in [
        (Kind::Phantom, "phantom"),
        (Kind::Coronary, "coronary"),
        (Kind::Thin, "thin"),
    ] {
        g.bench_function(format!("{name}_256"), |b| {
            let p = CaseParams::new(kind, 7, 256);
            b.iter(|| black_box(generate(black_box(&p)).unwrap()))
        });
    }
    g.bench_function("coronary_512", |b| {
        let p = CaseParams::new(Kind::Coronary, 7, 512);
        b.iter(|| black_box(generate(black_box(&p)).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
