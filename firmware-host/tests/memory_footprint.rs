//! Static footprint of the biplane pipeline's memory at 256×256 and 512×512: `size_of` of the
//! workspace and of each part, as a controller would place them in static RAM (the host boxes the
//! same structs). Print the table with
//! `cargo test -p vesselnav-firmware-host --test memory_footprint -- --nocapture`
//! (figures in `docs/memory.md`).

use std::mem::size_of;
use vesselnav_core::equalize::{EqualizeWorkspace, MidwayState};
use vesselnav_core::graph::SkeletonGraph;
use vesselnav_core::image::{Image, ImageF32, Mask};
use vesselnav_core::matching::{MatchBuffers, MatchScratch, MatchStats, Matches};
use vesselnav_core::paths::PathSet;
use vesselnav_core::pipeline::{CompactWorkspace, ReconstructorWorkspace, ViewWorkspace};
use vesselnav_core::reconstruct::{ReconStats, Reconstruction};
use vesselnav_core::refine::RefineWorkspace;
use vesselnav_core::segment::VesselnessWorkspace;

/// The goal for the biplane workspace at 256×256 (issue: reliability), met by the compact
/// workspace; the per-frame memory (with the output and the two input frames) is reported
/// against it too.
const GOAL_256_BYTES: usize = 4 << 20;

/// `(part, bytes)` of one view's workspace, in field order; the sum before padding.
fn view_parts<const W: usize, const H: usize>() -> Vec<(&'static str, usize)> {
    vec![
        ("equalized (f32 image)", size_of::<ImageF32<W, H>>()),
        ("enhanced (f32 image)", size_of::<ImageF32<W, H>>()),
        ("mask", size_of::<Mask<W, H>>()),
        ("skeleton", size_of::<Mask<W, H>>()),
        ("graph (SkeletonGraph)", size_of::<SkeletonGraph>()),
        ("raw_paths (PathSet)", size_of::<PathSet>()),
        ("paths (PathSet)", size_of::<PathSet>()),
        // Also the field of view's and (7 images) all of the enhancement's scratch before the
        // segmentation, and (3 images) the skeleton's and its graph's after it.
        ("vesselness scratch", size_of::<VesselnessWorkspace<W, H>>()),
        // The skeleton's and its graph's fourth scratch image.
        ("skeleton marks (u8 image)", size_of::<Image<u8, W, H>>()),
        ("refine scratch", size_of::<RefineWorkspace>()),
    ]
}

/// `(part, bytes)` of the whole pipeline: both views, then the pair's parts, the output and the
/// two input frames.
fn pipeline_parts<const W: usize, const H: usize>() -> Vec<(&'static str, usize)> {
    vec![
        ("view A workspace", size_of::<ViewWorkspace<W, H>>()),
        ("view B workspace", size_of::<ViewWorkspace<W, H>>()),
        ("matches", size_of::<Matches>()),
        ("match stats", size_of::<MatchStats>()),
        ("recon stats", size_of::<ReconStats>()),
        ("midway state", size_of::<MidwayState>()),
        ("equalize scratch", size_of::<EqualizeWorkspace>()),
        // The compact workspace keeps this part in view B's vesselness filter images.
        ("match scratch (plain data)", size_of::<MatchScratch>()),
        ("match buffers", size_of::<MatchBuffers>()),
    ]
}

fn mib(b: usize) -> String {
    format!("{:.2} MiB", b as f64 / f64::from(1 << 20))
}

struct Footprint {
    workspace: usize,
    compact: usize,
    output: usize,
    frames: usize,
}

impl Footprint {
    fn total(&self) -> usize {
        self.workspace + self.output + self.frames
    }
}

fn footprint<const W: usize, const H: usize>() -> Footprint {
    println!(
        "\n{W}x{H}: one view's workspace ({})",
        mib(size_of::<ViewWorkspace<W, H>>())
    );
    let view = view_parts::<W, H>();
    for (name, b) in &view {
        println!("  {name:<28} {b:>10} B  {:>10}", mib(*b));
    }
    let sum: usize = view.iter().map(|p| p.1).sum();
    let vw = size_of::<ViewWorkspace<W, H>>();
    // Every field is listed: what is left is alignment padding.
    assert!(
        vw >= sum && vw - sum < 64,
        "view parts {sum} B vs the struct {vw} B"
    );
    println!("{W}x{H}: the pipeline");
    let parts = pipeline_parts::<W, H>();
    for (name, b) in &parts {
        println!("  {name:<28} {b:>10} B  {:>10}", mib(*b));
    }
    let sum: usize = parts.iter().map(|p| p.1).sum();
    let ws = size_of::<ReconstructorWorkspace<W, H>>();
    assert!(
        ws >= sum && ws - sum < 64,
        "pipeline parts {sum} B vs the struct {ws} B"
    );
    let f = Footprint {
        workspace: ws,
        compact: size_of::<CompactWorkspace<W, H>>(),
        output: size_of::<Reconstruction>(),
        frames: 2 * size_of::<Image<u16, W, H>>(),
    };
    println!(
        "  {:<28} {:>10} B  {:>10}",
        "= ReconstructorWorkspace",
        f.workspace,
        mib(f.workspace)
    );
    println!(
        "  {:<28} {:>10} B  {:>10}",
        "+ Reconstruction (output)",
        f.output,
        mib(f.output)
    );
    println!(
        "  {:<28} {:>10} B  {:>10}",
        "+ two u16 input frames",
        f.frames,
        mib(f.frames)
    );
    println!(
        "  {:<28} {:>10} B  {:>10}",
        "= per-frame memory",
        f.total(),
        mib(f.total())
    );
    // The compact workspace: one view workspace for both views, view A's paths, the pair's part
    // but the match scratch, which lives in the view's vesselness filter images.
    let cw = f.compact;
    let pair: usize = parts.iter().skip(2).map(|p| p.1).sum();
    let expected = vw + size_of::<PathSet>() + pair - size_of::<MatchScratch>();
    assert!(
        cw >= expected && cw - expected < 64,
        "compact workspace {cw} B vs its parts {expected} B"
    );
    println!(
        "{W}x{H}: CompactWorkspace (views one after the other)\n  {:<28} {:>10} B  {:>10}\n  {:<28} {:>10} B  {:>10}",
        "= CompactWorkspace",
        cw,
        mib(cw),
        "= per-frame memory",
        cw + f.output + f.frames,
        mib(cw + f.output + f.frames)
    );
    f
}

#[test]
fn workspace_footprint_at_256_and_512() {
    let small = footprint::<256, 256>();
    let large = footprint::<512, 512>();
    // The frame-sized parts grow with the pixels, the capacities of config.rs do not: four
    // times the pixels cost less than four times the memory, and more than the frame parts.
    assert!(large.total() < 4 * small.total());
    assert!(
        large.total() - small.total() >= 3 * (small.frames + 2 * size_of::<ImageF32<256, 256>>())
    );
    let per_frame = small.compact + small.output + small.frames;
    println!(
        "\ngoal at 256x256: <= {}; CompactWorkspace {} ({}); with the output and the two \
         input frames {} ({}); two-view ReconstructorWorkspace {}",
        mib(GOAL_256_BYTES),
        mib(small.compact),
        if small.compact <= GOAL_256_BYTES {
            "met"
        } else {
            "not met"
        },
        mib(per_frame),
        if per_frame <= GOAL_256_BYTES {
            "met"
        } else {
            "not met"
        },
        mib(small.workspace),
    );
    // A change that grows the compact workspace past the goal fails here.
    assert!(
        small.compact <= GOAL_256_BYTES,
        "CompactWorkspace at 256x256: {} B, goal {GOAL_256_BYTES} B",
        small.compact
    );
}
