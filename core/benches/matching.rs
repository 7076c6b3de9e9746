//! Matching and reconstruction of a synthetic ~300-point biplane pair (a tree of a main vessel and
//! four branches, projected into a ~90° biplane and rasterised into pixel paths).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vesselnav_core::matching::{match_views, MatchParams, MatchWorkspace, Matches};
use vesselnav_core::reconstruct::{reconstruct, ReconstructParams, Reconstruction};

#[path = "../tests/support/synth.rs"]
mod synth;

fn bench(c: &mut Criterion) {
    let mut rng = synth::Rng(1);
    let tree = synth::random_tree(&mut rng, 4, 22.0);
    let geom = synth::biplane(&mut rng, 90.0);
    let a = synth::view_paths(&tree, &geom.a, &synth::CLEAN, false, &mut rng);
    let b = synth::view_paths(&tree, &geom.b, &synth::CLEAN, true, &mut rng);
    println!(
        "pair: A {} paths / {} points, B {} paths / {} points",
        a.num_paths(),
        a.num_points(),
        b.num_paths(),
        b.num_points()
    );
    let mut ws = Box::new(MatchWorkspace::new());
    let mut m = Box::new(Matches::new());
    let mut rec = Box::new(Reconstruction::new());
    let mp = MatchParams::default();
    let rp = ReconstructParams::default();
    // The fastest of many single calls: on a shared, loaded machine the minimum is the figure
    // least disturbed by other processes (criterion's mean follows below).
    let mut best = [f64::INFINITY; 2];
    for _ in 0..300 {
        let t0 = std::time::Instant::now();
        match_views(black_box(&a), black_box(&b), &geom, &mp, &mut ws, &mut m).unwrap();
        let t1 = std::time::Instant::now();
        reconstruct(black_box(&a), black_box(&b), &m, &geom, &rp, &mut rec).unwrap();
        let t2 = std::time::Instant::now();
        best[0] = best[0].min((t1 - t0).as_secs_f64());
        best[1] = best[1].min((t2 - t1).as_secs_f64());
    }
    println!(
        "fastest of 300: match_views {:.3} ms, reconstruct {:.3} ms",
        best[0] * 1e3,
        best[1] * 1e3
    );
    c.bench_function("match_views", |bch| {
        bch.iter(|| match_views(black_box(&a), black_box(&b), &geom, &mp, &mut ws, &mut m).unwrap())
    });
    c.bench_function("reconstruct", |bch| {
        bch.iter(|| reconstruct(black_box(&a), black_box(&b), &m, &geom, &rp, &mut rec).unwrap())
    });
    c.bench_function("match_views+reconstruct", |bch| {
        bch.iter(|| {
            match_views(black_box(&a), black_box(&b), &geom, &mp, &mut ws, &mut m).unwrap();
            reconstruct(&a, &b, &m, &geom, &rp, &mut rec).unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
