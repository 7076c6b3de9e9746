//! The host's reconstructor on two threads (the views on the pool's two pinned threads, the
//! matching shared by them, `two_core_matching`) makes no heap operation in any thread once
//! warmed up, on scenes whose matching runs further searches: those started while the first
//! search finishes, batches of them, and rounds split between the threads.
//!
//! The counting is process-wide, so this binary holds this one test.

use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_tests::alloc_count::{count_allocations_all_threads, Allocations, CountingAllocator};
use vesselnav_tests::cases::{case, frames, geometry};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn zero_alloc_host_reconstructor_two_threads() {
    let scenes = [
        (Kind::Coronary, 2),
        (Kind::Coronary, 23),
        (Kind::Thin, 21),
        (Kind::Phantom, 23),
    ];
    let inputs: Vec<_> = scenes
        .iter()
        .map(|&(kind, seed)| {
            let c = case(kind, seed);
            (frames(&c), geometry(&c))
        })
        .collect();
    let mut rec = HostReconstructor::new(Default::default(), true);
    // Warm-up: the pool's threads start, and make their thread-locals, on the first calls.
    for (f, g) in &inputs {
        let _ = rec.run(&f[0], &f[1], g);
    }
    let mut most_searches = 0;
    for (scene, (f, g)) in scenes.iter().zip(&inputs) {
        let (searches, seen) = count_allocations_all_threads(|| {
            rec.run(&f[0], &f[1], g)
                .map(|_| rec.workspace.match_stats.hypotheses)
        });
        assert_eq!(
            seen,
            Allocations::default(),
            "{scene:?}: {} heap operations, {} bytes",
            seen.ops,
            seen.bytes
        );
        most_searches = most_searches.max(searches.unwrap_or(0));
    }
    // At least two further searches in one scene: both threads searched.
    assert!(
        most_searches >= 3,
        "at most {most_searches} searches per pair"
    );
}
