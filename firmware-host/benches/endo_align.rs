//! The alignment of `endo-label` on one core: a simulated partial-nephrectomy scene (seed 201,
//! 4 s at 480×270, as in the README), its cues computed once (pulsation, appearance), then the
//! alignment from the scene's initial pose (the coarse levels on the 120×67 grid, the last on
//! the 240×135 grid), rigid and with the six vibration modes per structure. Target: ≤ 100 ms
//! per alignment.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vesselnav_core::endo::alignment::AlignParams;
use vesselnav_firmware_host::cmd::endo_cues::compute_endo;
use vesselnav_firmware_host::cmd::endo_label::{
    cue_args, load_models, read_pose, rigid_vessels, run_alignment, view_cues, AlignWorkspaces,
};
use vesselnav_firmware_host::endo_scene::SceneDir;
use vesselnav_hal_sim::endo::scene::{EndoScene, EndoSceneParams};

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("vesselnav_bench_align_{}", std::process::id()));
    EndoScene::new(EndoSceneParams::new(201, 4.0))
        .expect("scene")
        .write(&dir)
        .expect("scene written");
    let scene = SceneDir::open(&dir).expect("scene folder");
    let models = load_models(&dir.join("models")).expect("models");
    let init = read_pose(&dir.join("init_pose.json")).expect("initial pose");
    let cues = compute_endo(&scene, &cue_args(&dir, &dir.join("out"), false)).expect("cues");
    let view = view_cues(&scene, &cues, None);
    let mut ws = AlignWorkspaces::new();
    let mut g = c.benchmark_group("endo_align_240x135");
    g.sample_size(20);
    for (name, deform) in [("rigid", false), ("modes", true)] {
        // As `endo-label` runs by default: the vessels rigid when the others deform.
        let p = AlignParams {
            deform,
            rigid_structures: rigid_vessels(&models.structures),
            ..AlignParams::new()
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let (st, rep, _) = run_alignment(&models, &[&view], black_box(&init), &p, &mut ws)
                    .expect("aligns");
                black_box((st.pose.t, rep.energy))
            })
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
