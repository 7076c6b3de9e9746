//! Matching on simulated scenes with their true vessel masks in place of the segmentation, so the
//! figures measure the skeleton, matching and triangulation stages alone. Floors are regression
//! guards below what the pipeline measures today (`vesselnav eval-recon --gt-masks`).

use nalgebra::Rotation3;
use vesselnav_core::pipeline::ReconstructorParams;
use vesselnav_firmware_host::centerline::{accuracy, Accuracy};
use vesselnav_firmware_host::cmd::reconstruct::{branches, to_centerline};
use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::case::Case;
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_tests::cases::{case, frames, geometry, masks, truth};

/// Reconstructs case `c` from its true masks with `params`; accuracy against the whole truth.
fn with_true_masks(c: &Case, params: ReconstructorParams) -> Accuracy {
    let (frames, masks, g) = (frames(c), masks(c), geometry(c));
    let mut rec = HostReconstructor::new(params, false);
    rec.run_with_masks(&frames[0], &frames[1], &g, [&masks[0], &masks[1]])
        .expect("reconstruction");
    let recon = to_centerline(&branches(&rec.output));
    accuracy(&recon, &truth(c), &[], 1.0)
}

/// Coronary seed 4 without the width cue and with one path per graph edge: the tree grown from
/// the confident seeds alone stays small and partly wrong (measured: coverage 27%, mean 3.0 mm);
/// a search from another seed hypothesis explains more of both views (50%, 0.76 mm). (With the
/// paths continued through crossings the single search already reaches 40%, 2.2 mm.)
#[test]
fn seed_hypotheses_recover_from_a_wrong_first_seed() {
    let c = case(Kind::Coronary, 4);
    let mut single = ReconstructorParams::default();
    single.matching.seed_hypotheses = 0;
    single.matching.width_weight = 0.0;
    single.crossings.enabled = false;
    let one = with_true_masks(&c, single);
    let mut several = single;
    several.matching.seed_hypotheses = 4;
    let many = with_true_masks(&c, several);
    assert!(many.coverage > 0.45, "{many:?}");
    assert!(many.mean_mm < 1.5, "{many:?}");
    assert!(many.coverage > one.coverage + 0.15, "{one:?} vs {many:?}");
}

/// The same case with the width cue (the default): the wrong first seed pairs a wide vessel
/// with a narrow one, so it is no seed, and the confident seeds alone grow the right tree
/// (measured: mean 0.39 mm, coverage 48%).
#[test]
fn the_width_cue_keeps_a_wide_vessel_from_a_narrow_one() {
    let c = case(Kind::Coronary, 4);
    let mut p = ReconstructorParams::default();
    p.matching.seed_hypotheses = 0;
    let widths = with_true_masks(&c, p);
    assert!(widths.mean_mm < 0.6, "{widths:?}");
    assert!(widths.coverage > 0.4, "{widths:?}");
}

/// Coronary seed 34: branch 2 runs on the trunk in view B for its first centimetres, and its
/// rest, which view B shows apart, meets view B's trunk at a junction that is none in 3D, so it
/// never attached to the tree grown from the seeds (`eval-recon --gt-masks`: coverage 53.5 %).
/// Its tip is anchored and the pair cheap: the orphan round starts a part of the tree from it
/// (70.0 %, mean 0.36 -> 0.33 mm).
#[test]
fn the_orphan_round_recovers_a_branch_superposed_on_its_trunk_in_one_view() {
    let c = case(Kind::Coronary, 34);
    let mut no_orphans = ReconstructorParams::default();
    no_orphans.matching.orphans = false;
    let without = with_true_masks(&c, no_orphans);
    let with = with_true_masks(&c, ReconstructorParams::default());
    assert!(without.coverage < 0.6, "{without:?}");
    assert!(with.coverage > 0.65, "{with:?}");
    assert!(with.mean_mm < 0.4, "{with:?}");
}

/// The phantom of `seed` with its branches turned about the trunk into the plane that holds the
/// trunk and view A's optical axis, and rendered again: the tree is edge-on to view A, whose
/// branches then lie on the trunk (paper A's phantom placed that way on the table).
fn edge_on_phantom(seed: u64) -> Case {
    let mut c = case(Kind::Phantom, seed);
    let axis_a = c.cameras()[0].r().row(2).transpose();
    let trunk = &c.tree.branches[0].points;
    let d = (trunk[trunk.len() - 1] - trunk[0]).normalize();
    // The in-plane direction across the trunk that view A looks along.
    let across = (axis_a - d * axis_a.dot(&d)).normalize();
    for b in c.tree.branches.iter_mut().skip(1) {
        let j = b.points[0];
        let tip = b.points[b.points.len() - 1] - j;
        let off = (tip - d * tip.dot(&d)).normalize();
        let rot = Rotation3::rotation_between(&off, &across).expect("branch leaves the trunk");
        for p in b.points.iter_mut() {
            *p = j + rot * (*p - j);
        }
    }
    c.frame = c.scene.render(&c.tree, None, 0, 1.0);
    c
}

/// An edge-on phantom: the branches lie on the trunk in view A (one or two paths there, five in
/// B). The overlap pass matches the B branches to the trunk's shared points: more of the tree,
/// at a larger error.
#[test]
fn overlap_pass_matches_vessels_superposed_in_view_a() {
    for seed in [3, 5] {
        let c = edge_on_phantom(seed);
        let mut off = ReconstructorParams::default();
        off.matching.reuse_overlaps = false;
        let without = with_true_masks(&c, off);
        let with = with_true_masks(&c, ReconstructorParams::default());
        // Measured: seed 3 coverage 0.50 -> 0.61, mean 0.32 -> 0.85 mm; seed 5 0.46 -> 0.78,
        // 0.24 -> 0.40 mm (A's skeleton runs along the middle of the superposed vessels).
        assert!(
            with.coverage > without.coverage + 0.1,
            "{without:?} vs {with:?}"
        );
        assert!(with.mean_mm < 1.0, "{with:?}");
    }
}

/// Phantom seed 19: in view A the trunk's first branch leaves it on top of it, so A's skeleton
/// junction lies about 24 px further along the trunk than B's. The stretch of A between the two
/// junctions is trunk and branch at once; the branch's pair takes it, which left the trunk's
/// continuation 27 px from any match in both views, unattached (measured: coverage 0.32). The
/// overlap pass offers that stretch to B's unmatched trunk path, as a partial share that the
/// rounds after it must continue along B (measured: 0.58, mean 0.47 mm).
#[test]
fn a_branch_superposed_on_its_trunk_in_one_view_keeps_the_trunk_attached() {
    let c = case(Kind::Phantom, 19);
    let acc = with_true_masks(&c, ReconstructorParams::default());
    eprintln!("{acc:?}");
    assert!(acc.coverage > 0.5, "{acc:?}");
    assert!(acc.mean_mm < 0.6, "{acc:?}");
}

/// Phantom seed 3: in view B both branches leave the trunk superposed on it, for 14 and 33
/// rows, so B's skeleton junctions lie that far down the trunk and each branch's B path starts
/// away from the tree. Its pair with the A branch starts that far from the trunk in 3D and never
/// attaches; the mirror overlap pass would give the branch's first stretch to the trunk's B
/// points, but with the width cue (B's width there is trunk and branch together) that share
/// cost too much. Without the cue in the overlap passes both branches are reconstructed
/// (measured: coverage 0.48 -> 0.73, mean 0.24 -> 0.52 mm; the lower branch alone, 0.60, before
/// a line through B's junction counted as one 3D point in the overlap passes).
#[test]
fn overlap_pass_without_the_width_cue_attaches_a_branch_superposed_on_its_trunk() {
    let c = case(Kind::Phantom, 3);
    let mut with_cue = ReconstructorParams::default();
    with_cue.matching.share_width_weight = with_cue.matching.width_weight;
    let before = with_true_masks(&c, with_cue);
    let after = with_true_masks(&c, ReconstructorParams::default());
    eprintln!("{before:?} -> {after:?}");
    assert!(
        after.coverage > before.coverage + 0.1,
        "{before:?} -> {after:?}"
    );
    assert!(after.mean_mm < 0.6, "{after:?}");
}
