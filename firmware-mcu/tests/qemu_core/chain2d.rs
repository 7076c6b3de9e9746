//! The per-view 2D chain on the MCU, stage by stage on view A of the scene's pair: midway
//! equalisation of the pair, field of view, inversion and de-haze, vesselness segmentation,
//! thinning and pruning, skeleton graph. Checked against the drawn tube: the mask covers it and
//! little else, the skeleton has a graph. At the pipeline size, 256×256.

use crate::scenes;
use core::hint::black_box;
use vesselnav_core::components::ComponentsWorkspace;
use vesselnav_core::enhance::{enhance, EnhanceParams, EnhanceWorkspace};
use vesselnav_core::equalize::{midway_pair, EqualizeWorkspace};
use vesselnav_core::graph::{build, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::{ImageF32, ImageU16, Mask};
use vesselnav_core::segment::{
    field_of_view_outside, FovParams, Segmenter, VesselnessParams, VesselnessSegmenter,
    VesselnessWorkspace,
};
use vesselnav_core::skeleton::{skeletonize, SkeletonParams, SkeletonWorkspace};
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Meter};

/// Frame side of the check.
const N: usize = 256;

pub const CHECKS: &[Check] = &[Check::new("chain2d::view", view)];

fn view(m: &mut Meter, a: &Arena) -> CheckResult {
    let fa = a.zeroed::<ImageU16<N, N>>()?;
    let fb = a.zeroed::<ImageU16<N, N>>()?;
    scenes::biplane_frames(fa, fb);
    let eq = a.zeroed::<EqualizeWorkspace>()?;
    let (ea, eb) = (a.zeroed::<ImageF32<N, N>>()?, a.zeroed::<ImageF32<N, N>>()?);
    let r = m.measure("midway_pair (two 256x256 views)", || {
        midway_pair(black_box(&*fa), &*fb, ea, eb, eq)
    });
    require(r.ok(), "midway_pair failed")?;
    let seg_ws = a.zeroed::<VesselnessWorkspace<N, N>>()?;
    {
        let dark = a.zeroed::<Mask<N, N>>()?;
        let scratch = a.zeroed::<Mask<N, N>>()?;
        let comps = a.zeroed::<ComponentsWorkspace<N, N>>()?;
        let fp = FovParams::new();
        let n = m.measure("field_of_view_outside (256x256)", || {
            field_of_view_outside(
                black_box(&*ea),
                &fp,
                dark,
                scratch,
                comps,
                &mut seg_ws.outside_fov,
            )
        });
        // The scene has no collimation.
        ensure!(n == 0, "a surround was found on a view without one");
    }
    let en_ws = a.zeroed::<EnhanceWorkspace<N, N>>()?;
    let enhanced = a.zeroed::<ImageF32<N, N>>()?;
    let ep = EnhanceParams::new();
    let r = m.measure("enhance (256x256)", || {
        enhance(black_box(&*ea), enhanced, &ep, en_ws)
    });
    require(r.ok(), "enhance failed")?;
    let mask = a.zeroed::<Mask<N, N>>()?;
    let r = m.measure("VesselnessSegmenter::segment (256x256)", || {
        let mut s = VesselnessSegmenter {
            params: VesselnessParams::new(),
            ws: seg_ws,
        };
        s.segment(black_box(&*enhanced), mask)
    });
    require(r.ok(), "segment failed")?;
    // The tube's core as drawn (see `tube_level`) against the mask.
    let (mut drawn, mut hit, mut extra) = (0usize, 0usize, 0usize);
    for y in 0..N {
        for x in 0..N {
            let on_tube = fa.get(x, y).unwrap_or(0) < tube_level(x, y);
            drawn += on_tube as usize;
            match (mask.get(x, y) == Some(true), on_tube) {
                (true, true) => hit += 1,
                (true, false) => extra += 1,
                _ => {}
            }
        }
    }
    ensure!(drawn > 500, "the scene drew no tube");
    ensure!(2 * hit > drawn, "the mask misses most of the tube");
    ensure!(extra < drawn, "the mask covers more background than tube");
    let skel = a.zeroed::<Mask<N, N>>()?;
    let sk_ws = a.zeroed::<SkeletonWorkspace<N, N>>()?;
    let sp = SkeletonParams::DEFAULT;
    let r = m.measure("skeletonize (256x256)", || {
        skeletonize(black_box(&*mask), skel, &sp, sk_ws)
    });
    let st = require(r.ok(), "skeletonize failed")?;
    ensure!(st.pixels > 50, "skeleton too short");
    let graph = a.zeroed::<SkeletonGraph>()?;
    let g_ws = a.zeroed::<GraphWorkspace<N, N>>()?;
    let r = m.measure("graph::build (256x256)", || {
        build(black_box(&*skel), graph, g_ws)
    });
    require(r.ok(), "graph::build failed")?;
    ensure!(graph.num_edges() > 0, "no graph edge");
    Ok(())
}

/// Below this raw value a pixel at `(x, y)` is on the drawn tube: the scene's background there
/// less its noise amplitude and a margin (the tube darkens by up to 35 %).
fn tube_level(x: usize, y: usize) -> u16 {
    let s = scenes::W as f32 / N as f32;
    let bg = 36_000.0 + 40.0 * x as f32 * s + 25.0 * y as f32 * s;
    (bg * 0.93 - 300.0) as u16
}
