use super::*;
use crate::config::MAX_PATHS;
use crate::skeleton::{skeletonize, SkeletonParams, SkeletonWorkspace};
use crate::test_support::big_stack;
use proptest::prelude::*;

/// Draws a one-pixel 8-connected digital line from `a` to `b` (both included).
fn line<const W: usize, const H: usize>(m: &mut Mask<W, H>, a: (i32, i32), b: (i32, i32)) {
    let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
    for t in 0..=n {
        let x = a.0 + ((b.0 - a.0) * t + n / 2 * (b.0 - a.0).signum()) / n;
        let y = a.1 + ((b.1 - a.1) * t + n / 2 * (b.1 - a.1).signum()) / n;
        m.set(x as usize, y as usize, true);
    }
}

fn capsule<const W: usize, const H: usize>(
    m: &mut Mask<W, H>,
    a: (f32, f32),
    b: (f32, f32),
    r: f32,
) {
    for y in 0..H {
        for x in 0..W {
            let (px, py) = (x as f32, y as f32);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let t = (((px - a.0) * dx + (py - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            let (qx, qy) = (a.0 + t * dx - px, a.1 + t * dy - py);
            if qx * qx + qy * qy <= r * r {
                m.set(x, y, true);
            }
        }
    }
}

fn graph_of<const W: usize, const H: usize>(
    m: &Mask<W, H>,
) -> (Box<SkeletonGraph>, Result<GraphStats, GraphError>) {
    let mut g = Box::new(SkeletonGraph::new());
    let mut ws = Box::new(GraphWorkspace::<W, H>::new());
    let r = build(m, &mut g, &mut ws);
    (g, r)
}

fn skeleton_of<const W: usize, const H: usize>(m: &Mask<W, H>) -> Box<Mask<W, H>> {
    let mut s = Box::new(Mask::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<W, H>::new());
    skeletonize(m, &mut s, &SkeletonParams::DEFAULT, &mut ws).unwrap();
    s
}

fn cheb(a: [u16; 2], b: [u16; 2]) -> u16 {
    a[0].abs_diff(b[0]).max(a[1].abs_diff(b[1]))
}

/// Every edge starts and ends at its nodes' pixels, and its points are 8-adjacent except for the
/// step between a junction's representative pixel and the cluster pixel where the edge leaves.
fn check_edges(g: &SkeletonGraph, max_jump: u16) {
    for e in 0..g.num_edges() {
        let [a, b] = g.edge_nodes(e).unwrap();
        let pts = g.edge_points(e);
        assert!(pts.len() >= 2, "edge {e}");
        assert_eq!(pts[0], g.node_pos(a).unwrap(), "edge {e} start");
        assert_eq!(*pts.last().unwrap(), g.node_pos(b).unwrap(), "edge {e} end");
        for (k, w) in pts.windows(2).enumerate() {
            let inner = k > 0 && k + 2 < pts.len();
            let limit = if inner { 1 } else { max_jump };
            assert!(cheb(w[0], w[1]) <= limit, "edge {e} step {k}: {:?}", w);
        }
    }
}

#[test]
fn y_shape_gives_three_paths_with_the_right_ends() {
    let mut m = Box::new(Mask::<48, 48>::filled(false));
    line(&mut m, (20, 44), (20, 20));
    line(&mut m, (20, 20), (5, 5));
    line(&mut m, (20, 20), (35, 5));
    let (g, st) = graph_of(&m);
    let st = st.unwrap();
    assert_eq!(
        (st.endpoints, st.junctions, st.edges, st.loops),
        (3, 1, 3, 0)
    );
    check_edges(&g, 1);
    let j = (0..g.num_nodes())
        .find(|&i| g.node_kind(i) == NodeKind::Junction)
        .unwrap();
    assert_eq!(g.node_pos(j), Some([20, 20]));
    assert_eq!(g.node_degree(j), 3);
    // Every skeleton pixel is on a path; the junction pixel is shared by the three.
    assert_eq!(st.points, m.count() + 2);

    let mut paths = Box::new(PathSet::new());
    g.to_paths(&mut paths).unwrap();
    assert_eq!(paths.num_paths(), 3);
    let mut tips = vec![];
    for i in 0..3 {
        let ends = paths.ends(i);
        let p = paths.path(i);
        let (tip, junction) = match ends {
            [NodeKind::Endpoint, NodeKind::Junction] => (p[0], *p.last().unwrap()),
            [NodeKind::Junction, NodeKind::Endpoint] => (*p.last().unwrap(), p[0]),
            other => panic!("path {i} ends {other:?}"),
        };
        assert_eq!(junction, [20.0, 20.0]);
        tips.push((tip[0] as i32, tip[1] as i32));
        for w in p.windows(2) {
            let d = (w[0][0] - w[1][0]).abs().max((w[0][1] - w[1][1]).abs());
            assert_eq!(d, 1.0, "path {i} not ordered: {w:?}");
        }
    }
    tips.sort();
    assert_eq!(tips, vec![(5, 5), (20, 44), (35, 5)]);
    let lens: Vec<usize> = (0..3).map(|i| paths.path(i).len()).collect();
    assert!(
        lens.contains(&25) && lens.iter().filter(|&&l| l == 16).count() == 2,
        "{lens:?}"
    );
}

#[test]
fn thick_shapes_through_skeletonize() {
    let mut y = Box::new(Mask::<96, 96>::filled(false));
    capsule(&mut y, (48.0, 92.0), (48.0, 48.0), 4.0);
    capsule(&mut y, (48.0, 48.0), (10.0, 8.0), 3.5);
    capsule(&mut y, (48.0, 48.0), (86.0, 8.0), 3.0);
    let (g, st) = graph_of(&skeleton_of(&y));
    let st = st.unwrap();
    assert_eq!((st.endpoints, st.junctions, st.edges), (3, 1, 3), "{st:?}");
    check_edges(&g, 2);

    let mut cross = Box::new(Mask::<96, 96>::filled(false));
    capsule(&mut cross, (8.0, 48.0), (88.0, 48.0), 4.0);
    capsule(&mut cross, (48.0, 8.0), (48.0, 88.0), 4.0);
    let (g, st) = graph_of(&skeleton_of(&cross));
    let st = st.unwrap();
    assert_eq!((st.endpoints, st.edges), (4, 4), "{st:?}");
    assert!(st.junctions == 1 || st.junctions == 2, "{st:?}");
    check_edges(&g, 2);
}

#[test]
fn ring_is_one_closed_loop() {
    let mut m = Box::new(Mask::<64, 64>::filled(false));
    for y in 0..64 {
        for x in 0..64 {
            let r2 = (x as f32 - 32.0).powi(2) + (y as f32 - 32.0).powi(2);
            if (144.0..=324.0).contains(&r2) {
                m.set(x, y, true);
            }
        }
    }
    let s = skeleton_of(&m);
    let (g, st) = graph_of(&s);
    let st = st.unwrap();
    assert_eq!((st.nodes, st.loops, st.edges), (1, 1, 1), "{st:?}");
    assert_eq!(g.node_kind(0), NodeKind::Other);
    let p = g.edge_points(0);
    assert_eq!(p[0], *p.last().unwrap(), "closed");
    assert_eq!(p.len(), s.count() + 1);
    check_edges(&g, 1);
    assert!(g.edge_length(0) > 2.0 * 3.0 * 14.0, "{}", g.edge_length(0));
}

#[test]
fn straight_line_length_and_empty_skeleton() {
    let mut m = Box::new(Mask::<32, 8>::filled(false));
    line(&mut m, (2, 3), (29, 3));
    let (g, st) = graph_of(&m);
    assert_eq!(st.unwrap().edges, 1);
    assert_eq!(g.edge_length(0), 27.0);
    assert_eq!(g.edge_points(0).len(), 28);
    let (g, st) = graph_of(&Mask::<32, 8>::filled(false));
    assert_eq!(st.unwrap(), GraphStats::default());
    assert_eq!(g.num_nodes(), 0);
    // An isolated pixel is an end point with no edge; two touching pixels are one edge.
    let mut m = Mask::<8, 8>::filled(false);
    m.set(1, 1, true);
    m.set(5, 5, true);
    m.set(6, 5, true);
    let (g, st) = graph_of(&m);
    assert_eq!((st.unwrap().endpoints, g.num_edges()), (3, 1));
    assert_eq!(g.edge_points(0), &[[5, 5], [6, 5]]);
}

#[test]
fn shortest_path_takes_the_short_branch() {
    // A ---- J1 ==(short top / long bottom detour)== J2 ---- B, plus a separate line.
    let mut m = Box::new(Mask::<64, 48>::filled(false));
    line(&mut m, (2, 10), (20, 10));
    line(&mut m, (20, 10), (40, 10));
    line(&mut m, (40, 10), (60, 10));
    // Corners cut diagonally, as a thinned skeleton has them.
    line(&mut m, (20, 10), (20, 29));
    line(&mut m, (21, 30), (39, 30));
    line(&mut m, (40, 29), (40, 10));
    line(&mut m, (5, 44), (50, 44));
    let (g, st) = graph_of(&m);
    let st = st.unwrap();
    assert_eq!((st.endpoints, st.junctions), (4, 2), "{st:?}");
    let find = |p: [u16; 2]| {
        (0..g.num_nodes())
            .find(|&i| g.node_pos(i) == Some(p))
            .unwrap()
    };
    let (a, b, c) = (find([2, 10]), find([60, 10]), find([5, 44]));
    let mut out = Box::new(GraphPath::new());
    let len = g.shortest_path(a, b, &mut out).unwrap();
    assert_eq!(len, 58.0);
    assert_eq!(out.num_edges(), 3);
    let px: Vec<[u16; 2]> = out.pixels(&g).collect();
    assert_eq!(px.len(), 59);
    assert_eq!((px[0], px[58]), ([2, 10], [60, 10]));
    assert!(px.iter().all(|p| p[1] == 10), "took the detour");
    // Backwards gives the same length, the reversed pixels.
    assert_eq!(g.shortest_path(b, a, &mut out).unwrap(), 58.0);
    let back: Vec<[u16; 2]> = out.pixels(&g).collect();
    assert_eq!(back.iter().rev().copied().collect::<Vec<_>>(), px);
    assert_eq!(g.shortest_path(a, c, &mut out), Err(GraphError::NoPath));
    assert_eq!(g.shortest_path(a, 999, &mut out), Err(GraphError::BadNode));
    assert_eq!(g.shortest_path(a, a, &mut out), Ok(0.0));
    assert_eq!(out.num_edges(), 0);
}

#[test]
fn capacities_are_errors() {
    big_stack(capacities_are_errors_body);
}

fn capacities_are_errors_body() {
    // Isolated pixels every other pixel: far more end points than MAX_GRAPH_NODES.
    let mut dots = Box::new(Mask::<128, 128>::filled(false));
    for y in (0..128).step_by(2) {
        for x in (0..128).step_by(2) {
            dots.set(x, y, true);
        }
    }
    assert_eq!(graph_of(&dots).1, Err(GraphError::TooManyNodes));
    // A serpentine line longer than MAX_GRAPH_POINTS.
    let mut snake = Box::new(Mask::<256, 256>::filled(false));
    for r in 0..64 {
        let y = 4 * r;
        line(&mut snake, (1, y), (254, y));
        let x = if r % 2 == 0 { 254 } else { 1 };
        if r < 63 {
            line(&mut snake, (x, y), (x, y + 4));
        }
    }
    assert!(snake.count() > MAX_GRAPH_POINTS);
    assert_eq!(graph_of(&snake).1, Err(GraphError::TooManyPoints));
    // More edges than a PathSet holds.
    let mut dashes = Box::new(Mask::<128, 128>::filled(false));
    for k in 0..(MAX_PATHS + 10) {
        let (x, y) = (4 * (k % 30) as i32, 4 * (k / 30) as i32);
        line(&mut dashes, (x, y), (x + 2, y));
    }
    let (g, st) = graph_of(&dashes);
    assert_eq!(st.unwrap().edges, MAX_PATHS + 10);
    let mut paths = Box::new(PathSet::new());
    assert_eq!(g.to_paths(&mut paths), Err(PathError::TooManyPaths));
}

fn random_mask(bits: &[u8], density: u8) -> Box<Mask<32, 32>> {
    let mut m = Box::new(Mask::<32, 32>::filled(false));
    for (p, &b) in m.as_mut_slice().iter_mut().zip(bits) {
        *p = b < density;
    }
    m
}

/// The largest Chebyshev extent (bounding box) of a junction cluster of skeleton `s` (8-connected
/// pixels with three or more skeleton neighbours): the farthest a junction's representative pixel
/// can lie from the cluster pixel where one of its edges leaves. Regression: a fixed bound of 3
/// failed on a cluster 6 px wide (representative (24, 21), an edge leaving at (28, 21)).
fn max_cluster_extent(s: &Mask<32, 32>) -> u16 {
    let sl = s.as_slice();
    let is_junction = |i: usize| sl[i] && crate::skeleton::code::<32, 32>(sl, i).count_ones() >= 3;
    let mut seen = [false; 32 * 32];
    let mut best = 0usize;
    for i in 0..32 * 32 {
        if seen[i] || !is_junction(i) {
            continue;
        }
        seen[i] = true;
        let mut stack = std::vec![i];
        let (mut x0, mut x1, mut y0, mut y1) = (i % 32, i % 32, i / 32, i / 32);
        while let Some(p) = stack.pop() {
            let (x, y) = (p % 32, p / 32);
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            for ny in y.saturating_sub(1)..=(y + 1).min(31) {
                for nx in x.saturating_sub(1)..=(x + 1).min(31) {
                    let j = ny * 32 + nx;
                    if !seen[j] && is_junction(j) {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        best = best.max((x1 - x0).max(y1 - y0));
    }
    best as u16
}

fn check_cover(m: &Mask<32, 32>, g: &SkeletonGraph) {
    let mut seen = Box::new(Mask::<32, 32>::filled(false));
    for e in 0..g.num_edges() {
        for p in g.edge_points(e) {
            assert_eq!(
                m.get(p[0] as usize, p[1] as usize),
                Some(true),
                "point off the skeleton"
            );
            seen.set(p[0] as usize, p[1] as usize, true);
        }
    }
    for n in 0..g.num_nodes() {
        let p = g.node_pos(n).unwrap();
        seen.set(p[0] as usize, p[1] as usize, true);
    }
    let s = m.as_slice();
    for i in 0..32 * 32 {
        if s[i] && code::<32, 32>(s, i).count_ones() <= 2 {
            assert!(seen.as_slice()[i], "pixel {i} on no edge");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn any_mask_builds_or_errs(bits in proptest::collection::vec(any::<u8>(), 32 * 32), density in 10u8..250) {
        let m = random_mask(&bits, density);
        let (g, st) = graph_of(&m);
        if st.is_ok() {
            check_cover(&m, &g);
            let degrees: usize = (0..g.num_nodes()).map(|n| g.node_degree(n)).sum();
            prop_assert_eq!(degrees, 2 * g.num_edges());
        }
        let s = skeleton_of(&m);
        let (g, st) = graph_of(&s);
        let st = st.unwrap();
        check_cover(&s, &g);
        check_edges(&g, max_cluster_extent(&s).max(1));
        prop_assert_eq!(st.nodes, st.endpoints + st.junctions + st.loops);
        let mut out = GraphPath::new();
        for a in 0..g.num_nodes().min(4) {
            for b in 0..g.num_nodes().min(4) {
                match g.shortest_path(a, b, &mut out) {
                    Ok(len) => {
                        let px: Vec<[u16; 2]> = out.pixels(&g).collect();
                        if a != b {
                            prop_assert_eq!(px[0], g.node_pos(a).unwrap());
                            prop_assert_eq!(*px.last().unwrap(), g.node_pos(b).unwrap());
                        }
                        prop_assert!(len >= 0.0);
                    }
                    Err(e) => prop_assert_eq!(e, GraphError::NoPath),
                }
            }
        }
    }
}

#[test]
fn building_in_the_skeleton_scratch_gives_the_same_graph() {
    big_stack(|| {
        const N: usize = 96;
        // Two crossing capsules and a branch: junctions, ends and loops.
        let mut m: Box<Mask<N, N>> = Box::new(Mask::filled(false));
        capsule(&mut m, (10.0, 12.0), (85.0, 80.0), 3.0);
        capsule(&mut m, (12.0, 82.0), (84.0, 10.0), 2.5);
        capsule(&mut m, (48.0, 46.0), (50.0, 90.0), 2.0);
        let mut ws = Box::new(SkeletonWorkspace::<N, N>::new());
        let mut skel = Box::new(Mask::filled(false));
        skeletonize(&m, &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap();
        let (want, r) = graph_of(&skel);
        // The skeleton workspace holds what the thinning left; a second pass reuses scratch the
        // first graph wrote, as a pipeline does frame after frame; a third finds what another
        // stage left there (the pipeline lends the segmenter's queues and labels): out-of-range
        // words and stale marks.
        for pass in 0..3 {
            if pass == 2 {
                let s = ws.scratch();
                for img in [s.list, s.aux, s.cand] {
                    for (i, v) in img.as_mut_slice().iter_mut().enumerate() {
                        *v = (i as u32).wrapping_mul(2_654_435_761);
                    }
                }
                for (i, v) in s.mark.as_mut_slice().iter_mut().enumerate() {
                    *v = i as u8;
                }
            }
            let mut g = Box::new(SkeletonGraph::new());
            assert_eq!(build_in(&skel, &mut g, &mut ws.scratch()), r);
            let (mut pa, mut pb) = (Box::new(PathSet::new()), Box::new(PathSet::new()));
            want.to_paths(&mut pa).unwrap();
            g.to_paths(&mut pb).unwrap();
            assert!(pa.num_paths() > 3);
            assert_eq!(pa.num_paths(), pb.num_paths());
            for i in 0..pa.num_paths() {
                assert_eq!(pa.path(i), pb.path(i));
                assert_eq!(pa.ends(i), pb.ends(i));
            }
            // And thinning after the graph borrowed the scratch still gives the same skeleton.
            let mut again = Box::new(Mask::filled(false));
            skeletonize(&m, &mut again, &SkeletonParams::DEFAULT, &mut ws).unwrap();
            assert!(*again == *skel);
        }
    });
}

// Paths through crossings.

/// The graph of `mask`'s skeleton and its paths through crossings with the default parameters.
fn crossing_paths<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
) -> (Box<SkeletonGraph>, Box<PathSet>, CrossingStats) {
    let s = skeleton_of(mask);
    let (mut g, st) = graph_of(&s);
    st.unwrap();
    let mut paths = Box::new(PathSet::new());
    let stats = g
        .to_paths_through_crossings(&CrossingParams::DEFAULT, &mut paths)
        .unwrap();
    (g, paths, stats)
}

fn tip_pair(paths: &PathSet, i: usize) -> [[f32; 2]; 2] {
    let p = paths.path(i);
    let mut t = [p[0], *p.last().unwrap()];
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t
}

fn near(a: [f32; 2], b: (f32, f32), tol: f32) -> bool {
    (a[0] - b.0).abs() <= tol && (a[1] - b.1).abs() <= tol
}

/// Each path runs between two tips, its points 8-adjacent (up to `max_jump` at a junction
/// cluster), and its two tips are the ends of one of `vessels`; every vessel is one path.
/// A vessel's two tips.
type Vessel = ((f32, f32), (f32, f32));

fn check_vessel_paths(paths: &PathSet, vessels: &[Vessel], max_jump: f32) {
    assert_eq!(paths.num_paths(), vessels.len(), "one path per vessel");
    let mut found = vec![false; vessels.len()];
    for i in 0..paths.num_paths() {
        assert_eq!(
            paths.ends(i),
            [NodeKind::Endpoint, NodeKind::Endpoint],
            "path {i}"
        );
        let [a, b] = tip_pair(paths, i);
        let k = vessels
            .iter()
            .position(|&(u, v)| {
                (near(a, u, 3.0) && near(b, v, 3.0)) || (near(a, v, 3.0) && near(b, u, 3.0))
            })
            .unwrap_or_else(|| panic!("path {i} from {a:?} to {b:?} joins two vessels"));
        assert!(!found[k], "vessel {k} twice");
        found[k] = true;
        for w in paths.path(i).windows(2) {
            let d = (w[0][0] - w[1][0]).abs().max((w[0][1] - w[1][1]).abs());
            assert!(d > 0.0 && d <= max_jump, "path {i} steps {w:?}");
        }
    }
}

#[test]
fn a_right_angle_crossing_gives_one_path_per_vessel() {
    let mut m = Box::new(Mask::<64, 64>::filled(false));
    line(&mut m, (32, 4), (32, 60));
    line(&mut m, (4, 30), (60, 30));
    let (g, paths, stats) = crossing_paths(&m);
    assert_eq!(g.num_edges(), 4, "cut at the crossing");
    assert_eq!((stats.crossings, stats.bridged, stats.paths), (1, 0, 2));
    check_vessel_paths(
        &paths,
        &[((32.0, 4.0), (32.0, 60.0)), ((4.0, 30.0), (60.0, 30.0))],
        1.0,
    );
}

#[test]
fn a_crossing_of_wide_vessels_runs_both_paths_along_the_bridge() {
    // Two vessels 6 px wide crossing at 57 degrees: the skeleton meets in two junctions joined
    // by a bridge.
    let mut m = Box::new(Mask::<96, 64>::filled(false));
    let (a0, a1) = ((4.0, 8.0), (92.0, 56.0));
    let (b0, b1) = ((4.0, 56.0), (92.0, 8.0));
    capsule(&mut m, a0, a1, 3.0);
    capsule(&mut m, b0, b1, 3.0);
    let (g, paths, stats) = crossing_paths(&m);
    assert_eq!(g.num_edges(), 5, "two junctions and a bridge");
    assert_eq!((stats.crossings, stats.bridged, stats.paths), (0, 1, 2));
    check_vessel_paths(&paths, &[(a0, a1), (b0, b1)], 2.0);
}

#[test]
fn bifurcations_stay_path_ends() {
    // A Y, and a trunk with two branches close together on one side: no crossing.
    let mut y = Box::new(Mask::<48, 48>::filled(false));
    line(&mut y, (20, 44), (20, 20));
    line(&mut y, (20, 20), (5, 5));
    line(&mut y, (20, 20), (35, 5));
    let mut comb = Box::new(Mask::<64, 64>::filled(false));
    line(&mut comb, (4, 40), (60, 40));
    line(&mut comb, (28, 40), (10, 10));
    line(&mut comb, (34, 40), (52, 10));
    let (g, paths, stats) = crossing_paths(&y);
    assert_eq!((stats.crossings, stats.bridged), (0, 0));
    assert_eq!(paths.num_paths(), g.num_edges());
    let (g, paths, stats) = crossing_paths(&comb);
    assert_eq!(
        (stats.crossings, stats.bridged),
        (0, 0),
        "two branches on one side"
    );
    assert_eq!(paths.num_paths(), g.num_edges());
    // A trifurcation: the middle branch continues the trunk, the outer two do not pair.
    let mut tri = Box::new(Mask::<64, 64>::filled(false));
    line(&mut tri, (32, 60), (32, 30));
    line(&mut tri, (32, 30), (32, 4));
    line(&mut tri, (32, 30), (8, 10));
    line(&mut tri, (32, 30), (56, 10));
    let (g, paths, stats) = crossing_paths(&tri);
    assert_eq!(g.num_edges(), 4);
    assert_eq!(stats.crossings, 0, "the outer branches turn too far");
    assert_eq!(paths.num_paths(), 4);
}

#[test]
fn disabled_crossings_give_one_path_per_edge_and_stale_scratch_changes_nothing() {
    let mut m = Box::new(Mask::<64, 64>::filled(false));
    line(&mut m, (32, 4), (32, 60));
    line(&mut m, (4, 30), (60, 30));
    line(&mut m, (10, 50), (50, 10));
    let s = skeleton_of(&m);
    let (mut g, st) = graph_of(&s);
    st.unwrap();
    let mut want = Box::new(PathSet::new());
    g.to_paths(&mut want).unwrap();
    let mut got = Box::new(PathSet::new());
    let off = CrossingParams {
        enabled: false,
        ..CrossingParams::DEFAULT
    };
    let st = g.to_paths_through_crossings(&off, &mut got).unwrap();
    assert_eq!(st.paths, want.num_paths());
    assert_eq!(got.all_points(), want.all_points());
    // The same call twice, and after another graph used the scratch: the same paths.
    let mut first = Box::new(PathSet::new());
    g.to_paths_through_crossings(&CrossingParams::DEFAULT, &mut first)
        .unwrap();
    let mut other = Box::new(Mask::<64, 64>::filled(false));
    line(&mut other, (5, 5), (60, 60));
    line(&mut other, (5, 60), (60, 5));
    let (mut g2, _) = graph_of(&skeleton_of(&other));
    g2.to_paths_through_crossings(&CrossingParams::DEFAULT, &mut got)
        .unwrap();
    std::mem::swap(&mut g2, &mut g);
    let mut again = Box::new(PathSet::new());
    g2.to_paths_through_crossings(&CrossingParams::DEFAULT, &mut again)
        .unwrap();
    assert_eq!(again.all_points(), first.all_points());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// On any skeleton, the paths through crossings cover every edge's points, are no more than
    /// the edges, step between neighbours (or across a junction cluster), and end at nodes of
    /// the kinds they carry.
    #[test]
    fn paths_through_crossings_cover_the_edges(bits in proptest::collection::vec(any::<u8>(), 32 * 32), density in 10u8..250) {
        let m = random_mask(&bits, density);
        let s = skeleton_of(&m);
        let (mut g, st) = graph_of(&s);
        st.unwrap();
        let mut paths = Box::new(PathSet::new());
        let Ok(stats) = g.to_paths_through_crossings(&CrossingParams::DEFAULT, &mut paths) else {
            return Ok(());
        };
        prop_assert!(stats.paths <= g.num_edges());
        // Each crossing joins two pairs of edges, a bridge is no path of its own, and a closed
        // chain of joined edges is one path.
        let joined = g.num_edges() - stats.bridged - 2 * (stats.crossings + stats.bridged);
        prop_assert!(stats.paths >= joined, "{:?}", stats);
        let jump = f32::from(max_cluster_extent(&s).max(1)) + 1.0;
        let pts = paths.all_points();
        for e in 0..g.num_edges() {
            for p in g.edge_points(e) {
                let q = [f32::from(p[0]), f32::from(p[1])];
                prop_assert!(pts.contains(&q), "edge {} point {:?} on no path", e, p);
            }
        }
        for i in 0..paths.num_paths() {
            let p = paths.path(i);
            for w in p.windows(2) {
                let d = (w[0][0] - w[1][0]).abs().max((w[0][1] - w[1][1]).abs());
                prop_assert!(d <= jump, "path {} jumps {:?}", i, w);
            }
            for (end, q) in [(0, p[0]), (1, *p.last().unwrap())] {
                let kind = paths.ends(i)[end];
                let at_node = (0..g.num_nodes()).any(|n| {
                    let np = g.node_pos(n).unwrap();
                    g.node_kind(n) == kind && [f32::from(np[0]), f32::from(np[1])] == q
                });
                prop_assert!(at_node || kind == NodeKind::Other, "path {} end {} at {:?}", i, end, q);
            }
        }
    }
}

#[test]
fn an_edge_beside_the_bridge_is_no_crossing() {
    // Two junctions on a vessel joined by a short bridge and by an arc above it that leaves each
    // junction away from the other: a loop on the vessel. With loose angles the arc's two ends
    // would pair across the bridge with the vessel's, linking the arc to itself and losing the
    // bridge's points; it must stay uncrossed.
    let mut m = Box::new(Mask::<64, 64>::filled(false));
    line(&mut m, (4, 40), (60, 40));
    line(&mut m, (34, 40), (38, 34));
    line(&mut m, (38, 34), (44, 12));
    line(&mut m, (44, 12), (20, 12));
    line(&mut m, (20, 12), (26, 34));
    line(&mut m, (26, 34), (30, 40));
    let s = skeleton_of(&m);
    let (mut g, st) = graph_of(&s);
    st.unwrap();
    assert_eq!(g.num_edges(), 4, "trunk ends, bridge and arc");
    let loose = CrossingParams {
        max_turn_deg: 70.0,
        min_margin: 0.0,
        ..CrossingParams::DEFAULT
    };
    let mut paths = Box::new(PathSet::new());
    let stats = g.to_paths_through_crossings(&loose, &mut paths).unwrap();
    assert_eq!(stats.bridged, 0, "{stats:?}");
    let pts = paths.all_points();
    for e in 0..g.num_edges() {
        for p in g.edge_points(e) {
            assert!(
                pts.contains(&[f32::from(p[0]), f32::from(p[1])]),
                "edge {e}"
            );
        }
    }
}
