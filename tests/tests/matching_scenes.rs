//! Matching on simulated scenes with their true vessel masks in place of the segmentation, so the
//! figures measure the skeleton, matching and triangulation stages alone. Floors are regression
//! guards below what the pipeline measures today (`vesselnav eval-recon --gt-masks`).

use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::{Image, Mask};
use vesselnav_core::pipeline::ReconstructorParams;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::centerline::{accuracy, Accuracy, Branch};
use vesselnav_firmware_host::cmd::reconstruct::{branches, to_centerline};
use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::case::{generate, Case, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn case(kind: Kind, seed: u64) -> Case {
    generate(&CaseParams::new(kind, seed, W)).expect("simulated case")
}

fn truth(c: &Case) -> Vec<Branch> {
    c.tree
        .branches
        .iter()
        .map(|b| Branch {
            points: b.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            radii: Vec::new(),
        })
        .collect()
}

/// Reconstructs case `c` from its true masks with `params`; accuracy against the whole truth.
fn with_true_masks(c: &Case, params: ReconstructorParams) -> Accuracy {
    let frames = c.frame.views.clone().map(|v| {
        let mut img = boxed_zeroed::<Image<u16, W, H>>();
        img.copy_from_slice(&v).expect("pipeline-size frame");
        img
    });
    let masks = c.frame.masks.clone().map(|m| {
        let mut mask = boxed_zeroed::<Mask<W, H>>();
        mask.copy_from_slice(&m).expect("pipeline-size mask");
        mask
    });
    let [a, b] = *c.cameras();
    let g = BiplaneGeometry { a, b };
    let mut rec = HostReconstructor::new(params, false);
    rec.run_with_masks(&frames[0], &frames[1], &g, [&masks[0], &masks[1]])
        .expect("reconstruction");
    let recon = to_centerline(&branches(&rec.output));
    accuracy(&recon, &truth(c), &[], 1.0)
}

/// Coronary seed 2: the cheapest first pair is a wrong one, and the tree grown from it stays
/// small; a search from another seed hypothesis explains more of both views.
#[test]
fn seed_hypotheses_recover_from_a_wrong_first_seed() {
    let c = case(Kind::Coronary, 2);
    let mut single = ReconstructorParams::default();
    single.matching.seed_hypotheses = 0;
    let one = with_true_masks(&c, single);
    let many = with_true_masks(&c, ReconstructorParams::default());
    assert!(many.coverage > 0.45, "{many:?}");
    assert!(many.mean_mm < 1.5, "{many:?}");
    assert!(many.coverage > one.coverage + 0.15, "{one:?} vs {many:?}");
}

/// Phantom seed 5, its tree edge-on to view A: the branches lie on the trunk in A (one path
/// there, five in B). The overlap pass matches the B branches to the trunk's shared points.
#[test]
fn overlap_pass_matches_vessels_superposed_in_view_a() {
    let c = case(Kind::Phantom, 5);
    let mut off = ReconstructorParams::default();
    off.matching.reuse_overlaps = false;
    let without = with_true_masks(&c, off);
    let with = with_true_masks(&c, ReconstructorParams::default());
    assert!(
        with.coverage > without.coverage + 0.2,
        "{without:?} vs {with:?}"
    );
    assert!(with.coverage > 0.8, "{with:?}");
    assert!(with.mean_mm < 0.45, "{with:?}");
}
