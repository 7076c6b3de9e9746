//! The per-frame core entry points make no heap allocation.
//!
//! This binary installs a counting global allocator; each `zero_alloc_*` test builds its inputs and
//! workspaces first (frame-sized ones with `boxed_zeroed`, straight on the heap), then runs one
//! entry point inside [`assert_no_alloc`] and checks its result against the scene's known answer.
//! The inputs are those of `firmware-mcu/` (see `vesselnav_tests::scenes`).
//!
//! To add an entry point: one `#[test] fn zero_alloc_<module>_<call>()` in this file, set-up outside
//! `assert_no_alloc`, the call inside, a check of the result after.

use vesselnav_core::assignment::AssignmentWorkspace;
use vesselnav_core::components::{self, ComponentsWorkspace};
use vesselnav_core::epipolar;
use vesselnav_core::graph::{self, CrossingParams, GraphPath, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::{ImageF32, Mask};
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::shape_context::{self, ShapeContextParams, ShapeContexts};
use vesselnav_core::skeleton::{self, SkeletonParams, SkeletonWorkspace};
use vesselnav_core::threshold::{self, Histogram, HysteresisWorkspace};
use vesselnav_core::triangulate;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_tests::alloc_count::{assert_no_alloc, count_allocations, CountingAllocator};
use vesselnav_tests::scenes::{self, H, W};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

/// Guards every other test: if the counter were not installed, all of them would pass vacuously.
#[test]
fn counter_sees_allocations() {
    let (v, seen) = count_allocations(|| vec![1u8; 100]);
    assert_eq!(v.len(), 100);
    assert!(seen.ops >= 1 && seen.bytes >= 100, "{seen:?}");
    let (_, seen) = count_allocations(|| drop(v));
    assert_eq!(seen.ops, 1, "a free counts too");
}

fn vessel_image() -> Box<ImageF32<W, H>> {
    let mut img = boxed_zeroed::<ImageF32<W, H>>();
    scenes::vessel_image(&mut img);
    img
}

#[test]
fn zero_alloc_triangulate_dlt() {
    let (a, b) = scenes::biplane();
    let x = scenes::centerline_point(17, 100);
    let (pa, pb) = (a.project(&x).unwrap(), b.project(&x).unwrap());
    let t = assert_no_alloc("triangulate_dlt", || {
        triangulate::triangulate_dlt(&a, &b, &pa, &pb)
    })
    .unwrap();
    assert!((t.point - x).norm() < 1e-6, "{:?} vs {x:?}", t.point);
    assert!(t.reproj_px[0] < 1e-6 && t.reproj_px[1] < 1e-6);
}

#[test]
fn zero_alloc_fundamental_matrix() {
    let (a, b) = scenes::biplane();
    let f = assert_no_alloc("fundamental_matrix", || {
        epipolar::fundamental_matrix(&a, &b)
    })
    .unwrap();
    for i in 0..10 {
        let x = scenes::centerline_point(i, 10);
        let (pa, pb) = (a.project(&x).unwrap(), b.project(&x).unwrap());
        let line = epipolar::epipolar_line(&f, &pa);
        assert!(epipolar::distance_to_line(&line, &pb) < 1e-9);
    }
}

#[test]
fn zero_alloc_histogram_from_image() {
    let img = vessel_image();
    let mut hist = boxed_zeroed::<Histogram>();
    assert_no_alloc("Histogram::from_image", || hist.from_image(&img, None)).unwrap();
    assert_eq!(hist.total(), (W * H) as u64);
}

#[test]
fn zero_alloc_multi_otsu() {
    let img = vessel_image();
    let mut hist = boxed_zeroed::<Histogram>();
    hist.from_image(&img, None).unwrap();
    let mut t = [0.0f32; 2];
    assert_no_alloc("multi_otsu", || threshold::multi_otsu(&hist, &mut t)).unwrap();
    // Thresholds are bin centres: the first one is the centre of the last background bin at the
    // earliest, so it may sit up to one bin below the background's top.
    let bin = (hist.hi - hist.lo) / threshold::HISTOGRAM_BINS as f32;
    assert!(
        scenes::BACKGROUND_MAX - bin < t[0] && t[0] < scenes::BLOB_LEVEL,
        "{t:?}"
    );
    assert!(
        scenes::BLOB_LEVEL <= t[1] && t[1] < scenes::VESSEL_MIN,
        "{t:?}"
    );
}

#[test]
fn zero_alloc_hysteresis() {
    let mut img = boxed_zeroed::<ImageF32<W, H>>();
    let vessels = scenes::vessel_image(&mut img);
    let (low, high) = (scenes::LOW_THRESHOLD, scenes::HIGH_THRESHOLD);
    let mut ws = boxed_zeroed::<HysteresisWorkspace<W, H>>();
    let mut out = boxed_zeroed::<Mask<W, H>>();
    let n = assert_no_alloc("hysteresis", || {
        threshold::hysteresis(&img, low, high, &mut ws, &mut out)
    });
    // The weak blobs touch no vessel, so only the vessels survive.
    assert_eq!(n, vessels);
    assert_eq!(out.count(), vessels);
}

#[test]
fn zero_alloc_components_label() {
    let img = vessel_image();
    let low = scenes::LOW_THRESHOLD;
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    mask.map_from(&img, |p| p > low);
    let mut ws = boxed_zeroed::<ComponentsWorkspace<W, H>>();
    let n = assert_no_alloc("components::label", || components::label(&mask, &mut *ws));
    assert_eq!(n, scenes::VESSEL_COMPONENTS + scenes::BLOBS.len());
}

#[test]
fn zero_alloc_components_remove_small() {
    let img = vessel_image();
    let low = scenes::LOW_THRESHOLD;
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    mask.map_from(&img, |p| p > low);
    let mut ws = boxed_zeroed::<ComponentsWorkspace<W, H>>();
    // Larger than a blob (about π·4² pixels), far smaller than a vessel.
    let min_size = 100;
    let stats = assert_no_alloc("components::remove_small", || {
        components::remove_small(&mut mask, min_size, &mut *ws)
    });
    assert_eq!(stats.kept, scenes::VESSEL_COMPONENTS);
    assert_eq!(stats.removed, scenes::BLOBS.len());
}

#[test]
fn zero_alloc_shape_context_compute() {
    let mut pts = [[0.0f32; 2]; scenes::SKELETON_POINTS];
    let mut moved = [[0.0f32; 2]; scenes::SKELETON_POINTS];
    let n = scenes::skeleton_points(&mut pts, 0.0, 0.0);
    scenes::skeleton_points(&mut moved, -7.0, 3.0);
    let params = ShapeContextParams::default();
    let mut sa = boxed_zeroed::<ShapeContexts>();
    let mut sb = boxed_zeroed::<ShapeContexts>();
    assert_no_alloc("shape_context::compute", || {
        shape_context::compute(&pts[..n], &pts[..n], &params, &mut sa)
    })
    .unwrap();
    shape_context::compute(&moved[..n], &moved[..n], &params, &mut sb).unwrap();
    assert_eq!(sa.len(), n);
    // Shape contexts are translation invariant: a whole-pixel shift changes no count.
    for i in 0..n {
        assert_eq!(sa.counts(i), sb.counts(i), "descriptor {i}");
        assert_eq!(shape_context::chi_square(&sa, i, &sb, i), 0.0);
    }
}

#[test]
fn zero_alloc_assignment_solve() {
    let mut ws = boxed_zeroed::<AssignmentWorkspace>();
    let optimum = scenes::assignment_problem(&mut ws);
    let total = assert_no_alloc("AssignmentWorkspace::solve", || ws.solve()).unwrap();
    assert!((total - optimum).abs() < 1e-9, "{total} vs {optimum}");
    for r in 0..scenes::ASSIGNMENT_SIDE {
        assert_eq!(ws.col_of_row(r), Some(scenes::optimal_column(r)));
    }
}

/// A raw 16-bit view of the scene: vessels dark on a sloping background.
fn raw_view() -> Box<vesselnav_core::image::ImageU16<W, H>> {
    let v = vessel_image();
    let mut raw = boxed_zeroed::<vesselnav_core::image::ImageU16<W, H>>();
    for (i, (r, &p)) in raw.as_mut_slice().iter_mut().zip(v.as_slice()).enumerate() {
        let slope = 0.1 * (i % W) as f32 / W as f32;
        *r = ((0.8 + slope - 0.4 * p.min(1.0)) * 65_535.0) as u16;
    }
    raw
}

#[test]
fn zero_alloc_equalize_midway_pair() {
    use vesselnav_core::equalize::{midway_pair, EqualizeWorkspace};
    let raw = raw_view();
    let mut ws = boxed_zeroed::<EqualizeWorkspace>();
    let (mut a, mut b) = (
        boxed_zeroed::<ImageF32<W, H>>(),
        boxed_zeroed::<ImageF32<W, H>>(),
    );
    assert_no_alloc("midway_pair", || {
        midway_pair(&raw, &raw, &mut a, &mut b, &mut ws)
    })
    .unwrap();
    assert!(a.as_slice().iter().all(|v| (0.0..=1.0).contains(v)));
    assert_eq!(a.as_slice(), b.as_slice());
}

#[test]
fn zero_alloc_equalize_streaming() {
    use vesselnav_core::equalize::{EqualizeWorkspace, MidwayParams, MidwayState};
    let raw = raw_view();
    let mut st = MidwayState::new(MidwayParams::new());
    let mut ws = boxed_zeroed::<EqualizeWorkspace>();
    let (mut a, mut b) = (
        boxed_zeroed::<ImageF32<W, H>>(),
        boxed_zeroed::<ImageF32<W, H>>(),
    );
    for _ in 0..3 {
        assert_no_alloc("MidwayState::equalize_pair", || {
            st.equalize_pair(&raw, &raw, &mut a, &mut b, &mut ws)
        })
        .unwrap();
    }
    assert_eq!(st.frames(), 3);
}

/// The equalised view, its enhancement and their workspaces.
fn enhanced_view() -> (Box<ImageF32<W, H>>, Box<ImageF32<W, H>>) {
    use vesselnav_core::enhance::{enhance, EnhanceParams, EnhanceWorkspace};
    use vesselnav_core::equalize::{midway_pair, EqualizeWorkspace};
    let raw = raw_view();
    let mut ws = boxed_zeroed::<EqualizeWorkspace>();
    let (mut a, mut b) = (
        boxed_zeroed::<ImageF32<W, H>>(),
        boxed_zeroed::<ImageF32<W, H>>(),
    );
    midway_pair(&raw, &raw, &mut a, &mut b, &mut ws).unwrap();
    let mut en = boxed_zeroed::<ImageF32<W, H>>();
    let mut ews = boxed_zeroed::<EnhanceWorkspace<W, H>>();
    enhance(&a, &mut en, &EnhanceParams::new(), &mut ews).unwrap();
    (a, en)
}

#[test]
fn zero_alloc_enhance() {
    use vesselnav_core::enhance::{enhance, EnhanceParams, EnhanceWorkspace};
    let (eq, _) = enhanced_view();
    let mut out = boxed_zeroed::<ImageF32<W, H>>();
    let mut ws = boxed_zeroed::<EnhanceWorkspace<W, H>>();
    let p = EnhanceParams::new();
    assert_no_alloc("enhance", || enhance(&eq, &mut out, &p, &mut ws)).unwrap();
    // Vessels bright: the mean over vessel pixels is above the mean over the rest.
    let (mut sv, mut nv, mut sb, mut nb) = (0.0f64, 0usize, 0.0f64, 0usize);
    for (i, &v) in out.as_slice().iter().enumerate() {
        if scenes::is_vessel(i % W, i / W) {
            sv += v as f64;
            nv += 1;
        } else {
            sb += v as f64;
            nb += 1;
        }
    }
    assert!(sv / nv as f64 > sb / nb as f64 + 0.1);
}

#[test]
fn zero_alloc_guided_filter() {
    use vesselnav_core::guided::{guided_filter, GuidedWorkspace};
    let (eq, en) = enhanced_view();
    let mut out = boxed_zeroed::<ImageF32<W, H>>();
    let mut ws = boxed_zeroed::<GuidedWorkspace<W, H>>();
    assert_no_alloc("guided_filter", || {
        guided_filter(&eq, &en, 8, 1e-3, &mut ws, &mut out)
    });
    assert!(out.as_slice().iter().all(|v| v.is_finite()));
}

#[test]
fn zero_alloc_vesselness_frangi() {
    use vesselnav_core::vesselness::{frangi, FrangiParams, HessianWorkspace};
    let (_, en) = enhanced_view();
    let mut out = boxed_zeroed::<ImageF32<W, H>>();
    let mut ws = boxed_zeroed::<HessianWorkspace<W, H>>();
    let p = FrangiParams::new();
    assert_no_alloc("frangi", || frangi(&en, &p, &mut ws, &mut out)).unwrap();
    // On the first vessel, away from the crossing (vesselness is low where vessels cross).
    let on = out.get(60, 62).unwrap();
    assert!(on > 0.3, "vesselness on a vessel centre: {on}");
}

#[test]
fn zero_alloc_segment_vesselness() {
    use vesselnav_core::segment::{
        field_of_view_outside, FovParams, Segmenter, VesselnessParams, VesselnessSegmenter,
        VesselnessWorkspace,
    };
    let (eq, en) = enhanced_view();
    let mut ws = boxed_zeroed::<VesselnessWorkspace<W, H>>();
    let mut dark = boxed_zeroed::<Mask<W, H>>();
    let mut scratch = boxed_zeroed::<Mask<W, H>>();
    let mut comps = boxed_zeroed::<ComponentsWorkspace<W, H>>();
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    let fp = FovParams::new();
    let n = assert_no_alloc("field_of_view_outside", || {
        field_of_view_outside(
            &eq,
            &fp,
            &mut dark,
            &mut scratch,
            &mut *comps,
            &mut ws.outside_fov,
        )
    });
    assert_eq!(n, 0, "the scene has no surround");
    let mut seg = VesselnessSegmenter {
        params: VesselnessParams::new(),
        ws: &mut ws,
    };
    assert_no_alloc("VesselnessSegmenter::segment", || {
        seg.segment(&en, &mut mask)
    })
    .unwrap();
    let (mut tp, mut fp_, mut fn_) = (0usize, 0usize, 0usize);
    for (i, &m) in mask.as_slice().iter().enumerate() {
        match (m, scenes::is_vessel(i % W, i / W)) {
            (true, true) => tp += 1,
            (true, false) => fp_ += 1,
            (false, true) => fn_ += 1,
            _ => {}
        }
    }
    let dice = 2.0 * tp as f64 / (2 * tp + fp_ + fn_) as f64;
    assert!(dice > 0.7, "Dice {dice}");
}

fn vessel_mask() -> Box<Mask<W, H>> {
    let mut mask = boxed_zeroed::<Mask<W, H>>();
    for y in 0..H {
        for x in 0..W {
            mask.set(x, y, scenes::is_vessel(x, y));
        }
    }
    mask
}

fn vessel_skeleton() -> Box<Mask<W, H>> {
    let mask = vessel_mask();
    let mut skel = boxed_zeroed::<Mask<W, H>>();
    let mut ws = boxed_zeroed::<SkeletonWorkspace<W, H>>();
    skeleton::skeletonize(&mask, &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap();
    skel
}

fn vessel_graph() -> Box<SkeletonGraph> {
    let skel = vessel_skeleton();
    let mut g = boxed_zeroed::<SkeletonGraph>();
    let mut ws = boxed_zeroed::<GraphWorkspace<W, H>>();
    graph::build(&skel, &mut g, &mut ws).unwrap();
    g
}

#[test]
fn zero_alloc_skeleton_skeletonize() {
    let mask = vessel_mask();
    let mut skel = boxed_zeroed::<Mask<W, H>>();
    let mut ws = boxed_zeroed::<SkeletonWorkspace<W, H>>();
    let st = assert_no_alloc("skeleton::skeletonize", || {
        skeleton::skeletonize(&mask, &mut skel, &SkeletonParams::DEFAULT, &mut ws)
    })
    .unwrap();
    assert!(!st.thin_capped && !st.prune_capped, "{st:?}");
    let mut cws = boxed_zeroed::<ComponentsWorkspace<W, H>>();
    assert_eq!(
        components::label(&skel, &mut *cws),
        scenes::VESSEL_COMPONENTS
    );
    assert!(skel
        .as_slice()
        .iter()
        .zip(mask.as_slice())
        .all(|(&s, &m)| !s || m));
}

#[test]
fn zero_alloc_graph_build() {
    let skel = vessel_skeleton();
    let mut g = boxed_zeroed::<SkeletonGraph>();
    let mut ws = boxed_zeroed::<GraphWorkspace<W, H>>();
    let st = assert_no_alloc("graph::build", || graph::build(&skel, &mut g, &mut ws)).unwrap();
    // The crossing pair has four tips, the separate segment two.
    assert_eq!(st.endpoints, 6, "{st:?}");
    assert!(st.junctions >= 1 && st.loops == 0, "{st:?}");
}

#[test]
fn zero_alloc_graph_shortest_path() {
    let g = vessel_graph();
    let nearest = |p: [f32; 2]| {
        (0..g.num_nodes())
            .filter(|&n| g.node_kind(n) == NodeKind::Endpoint)
            .min_by_key(|&n| {
                let q = g.node_pos(n).unwrap();
                let (dx, dy) = (f32::from(q[0]) - p[0], f32::from(q[1]) - p[1]);
                (dx * dx + dy * dy) as u32
            })
            .unwrap()
    };
    let s = scenes::VESSELS[0];
    let (a, b) = (nearest([s[0], s[1]]), nearest([s[2], s[3]]));
    let mut out = boxed_zeroed::<GraphPath>();
    let len = assert_no_alloc("SkeletonGraph::shortest_path", || {
        g.shortest_path(a, b, &mut out)
    })
    .unwrap();
    let straight = ((s[2] - s[0]).powi(2) + (s[3] - s[1]).powi(2)).sqrt();
    assert!(
        len > straight - 4.0 * scenes::VESSEL_RADIUS && len < straight * 1.1,
        "{len} vs {straight}"
    );
}

#[test]
fn zero_alloc_graph_to_paths() {
    let g = vessel_graph();
    let mut paths = boxed_zeroed::<PathSet>();
    assert_no_alloc("SkeletonGraph::to_paths", || g.to_paths(&mut paths)).unwrap();
    assert_eq!(paths.num_paths(), g.num_edges());
    assert_eq!(paths.num_points(), g.num_points());
}

#[test]
fn zero_alloc_graph_to_paths_through_crossings() {
    let mut g = vessel_graph();
    let mut paths = boxed_zeroed::<PathSet>();
    let st = assert_no_alloc("SkeletonGraph::to_paths_through_crossings", || {
        g.to_paths_through_crossings(&CrossingParams::DEFAULT, &mut paths)
    })
    .unwrap();
    assert!(st.paths >= 1 && st.paths <= g.num_edges(), "{st:?}");
}
