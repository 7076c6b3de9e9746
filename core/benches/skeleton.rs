//! Skeletonization and skeleton-graph building on 256×256 vessel masks (the masks of
//! `core/tests/fixtures/skeleton.txt`; `tools/bench_skeleton_reference.py` times scikit-image
//! and OpenCV on the same masks).
//!
//! Run: `cargo bench -p vesselnav-core --bench skeleton`

use criterion::{criterion_group, Criterion};
use std::hint::black_box;
use vesselnav_core::graph::{build, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::Mask;
use vesselnav_core::paths::PathSet;
use vesselnav_core::skeleton::{skeletonize, SkeletonParams, SkeletonWorkspace};

const N: usize = 256;
/// Masks timed: the real coronary masks and the synthetic tree.
const CASES: [&str; 6] = ["tree", "real_1", "real_8", "real_15", "real_22", "real_33"];

fn masks() -> Vec<(String, Box<Mask<N, N>>)> {
    let text = include_str!("../tests/fixtures/skeleton.txt");
    let mut out = Vec::new();
    let mut name = String::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("case") => name = it.next().unwrap_or_default().to_string(),
            Some("mask") if CASES.contains(&name.as_str()) => {
                let mut m = Box::new(Mask::<N, N>::filled(false));
                let nums: Vec<usize> = it.filter_map(|t| t.parse().ok()).collect();
                let mut pos = 0;
                for pair in nums.chunks(2) {
                    pos += pair[0];
                    m.as_mut_slice()[pos..pos + pair[1]].fill(true);
                    pos += pair[1];
                }
                out.push((name.clone(), m));
            }
            _ => {}
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let masks = masks();
    let mut skel = Box::new(Mask::<N, N>::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<N, N>::new());
    let mut graph = Box::new(SkeletonGraph::new());
    let mut gws = Box::new(GraphWorkspace::<N, N>::new());
    let mut paths = Box::new(PathSet::new());
    let mut group = c.benchmark_group("skeleton_256");
    for (name, m) in &masks {
        group.bench_function(format!("skeletonize/{name}"), |b| {
            b.iter(|| {
                skeletonize(black_box(m), &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap()
            })
        });
        group.bench_function(format!("thin_only/{name}"), |b| {
            b.iter(|| {
                skeletonize(black_box(m), &mut skel, &SkeletonParams::THIN_ONLY, &mut ws).unwrap()
            })
        });
        skeletonize(m, &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap();
        group.bench_function(format!("graph_build/{name}"), |b| {
            b.iter(|| {
                build(black_box(&skel), &mut graph, &mut gws).unwrap();
                graph.to_paths(&mut paths).unwrap();
            })
        });
    }
    group.finish();
}

fn main_stack() {
    // The 256×256 workspaces are built on the stack before boxing in unoptimised builds.
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(|| {
            benches();
            Criterion::default().configure_from_args().final_summary();
        })
        .unwrap()
        .join()
        .unwrap();
}

criterion_group!(benches, bench);

fn main() {
    main_stack();
}
