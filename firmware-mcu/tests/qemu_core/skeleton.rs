//! `core::skeleton` and `core::graph` on the MCU: the scene's vessel mask thinned, pruned and
//! turned into its graph and paths.

use crate::scenes::{self, H, W};
use core::hint::black_box;
use vesselnav_core::graph::{self, GraphPath, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::Mask;
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::skeleton::{self, SkeletonParams, SkeletonWorkspace};
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Failure, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("skeleton::skeletonize", skeletonize),
    Check::new("graph::build", build),
    Check::new("graph::shortest_path+to_paths", paths),
];

/// The scene's vessels as a mask (the crossing pair and the separate segment).
fn vessel_mask(a: &Arena) -> Result<&mut Mask<W, H>, Failure> {
    let mask = a.zeroed::<Mask<W, H>>()?;
    for y in 0..H {
        for x in 0..W {
            mask.set(x, y, scenes::is_vessel(x, y));
        }
    }
    Ok(mask)
}

fn skeleton_of<'a>(a: &'a Arena, m: Option<&mut Meter>) -> Result<&'a mut Mask<W, H>, Failure> {
    let mask = vessel_mask(a)?;
    let skel = a.zeroed::<Mask<W, H>>()?;
    let ws = a.zeroed::<SkeletonWorkspace<W, H>>()?;
    let p = SkeletonParams::DEFAULT;
    let st = match m {
        Some(m) => m.measure("skeleton::skeletonize (256x256)", || {
            skeleton::skeletonize(black_box(&*mask), skel, &p, ws)
        }),
        None => skeleton::skeletonize(mask, skel, &p, ws),
    };
    let st = require(st.ok(), "skeletonize")?;
    ensure!(!st.thin_capped && !st.prune_capped);
    ensure!(st.pixels > 0);
    Ok(skel)
}

fn skeletonize(m: &mut Meter, a: &Arena) -> CheckResult {
    let skel = skeleton_of(a, Some(m))?;
    // One pixel thick: no 2×2 block of skeleton pixels on these straight vessels.
    for y in 0..H - 1 {
        for x in 0..W - 1 {
            let block = [(x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1)];
            ensure!(!block.iter().all(|&(u, v)| skel.get(u, v) == Some(true)));
        }
    }
    Ok(())
}

fn build(m: &mut Meter, a: &Arena) -> CheckResult {
    let skel = skeleton_of(a, None)?;
    let g = a.zeroed::<SkeletonGraph>()?;
    let ws = a.zeroed::<GraphWorkspace<W, H>>()?;
    let st = m.measure("graph::build (256x256)", || {
        graph::build(black_box(&*skel), g, ws)
    });
    let st = require(st.ok(), "graph::build")?;
    // The crossing pair has four tips, the separate segment two.
    ensure!(st.endpoints == 6 && st.junctions >= 1 && st.loops == 0);
    Ok(())
}

fn paths(m: &mut Meter, a: &Arena) -> CheckResult {
    let skel = skeleton_of(a, None)?;
    let g = a.zeroed::<SkeletonGraph>()?;
    let ws = a.zeroed::<GraphWorkspace<W, H>>()?;
    require(graph::build(skel, g, ws).ok(), "graph::build")?;
    let mut ends = [0usize; 6];
    let mut n = 0;
    for i in 0..g.num_nodes() {
        if g.node_kind(i) == NodeKind::Endpoint && n < ends.len() {
            ends[n] = i;
            n += 1;
        }
    }
    ensure!(n == 6);
    let out = a.zeroed::<GraphPath>()?;
    // The first two end points in scan order are tips of the crossing pair: connected.
    let len = m.measure("SkeletonGraph::shortest_path", || {
        g.shortest_path(black_box(ends[0]), ends[1], out)
    });
    let len = require(len.ok(), "shortest_path")?;
    ensure!(len > 50.0);
    let paths = a.zeroed::<PathSet>()?;
    let r = m.measure("SkeletonGraph::to_paths", || g.to_paths(paths));
    ensure!(r.is_ok() && paths.num_paths() == g.num_edges());
    Ok(())
}
