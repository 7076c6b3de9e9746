//! `skeleton` against scikit-image's `skeletonize`/`thin` and OpenCV's `ximgproc.thinning` on
//! synthetic and real vessel masks (fixtures written by `tools/fixtures_skeleton.py`).

use vesselnav_core::graph::{build, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::Mask;
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::skeleton::{skeletonize, SkeletonParams, SkeletonWorkspace};

const N: usize = 256;

/// Runs `f` on a thread with a large stack: debug builds construct the 256×256 workspaces on the
/// stack before boxing them.
fn big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

struct Case {
    name: String,
    mask: Box<Mask<N, N>>,
    refs: Vec<(String, Box<Mask<N, N>>)>,
}

fn parse() -> Vec<Case> {
    let text = include_str!("fixtures/skeleton.txt");
    let mut cases: Vec<Case> = Vec::new();
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let mut it = line.split_whitespace();
        let tag = it.next().unwrap();
        let nums: Vec<usize> = it.clone().filter_map(|t| t.parse().ok()).collect();
        match tag {
            "case" => {
                let v: Vec<&str> = it.collect();
                assert_eq!((v[1], v[2]), ("256", "256"));
                cases.push(Case {
                    name: v[0].to_string(),
                    mask: Box::new(Mask::filled(false)),
                    refs: Vec::new(),
                });
            }
            "mask" => {
                let m = &mut cases.last_mut().unwrap().mask;
                let mut pos = 0;
                for pair in nums.chunks(2) {
                    pos += pair[0];
                    m.as_mut_slice()[pos..pos + pair[1]].fill(true);
                    pos += pair[1];
                }
            }
            name => {
                let mut m = Box::new(Mask::filled(false));
                let mut pos = 0;
                for (k, d) in nums.iter().enumerate() {
                    pos = if k == 0 { *d } else { pos + d };
                    m.as_mut_slice()[pos] = true;
                }
                cases.last_mut().unwrap().refs.push((name.to_string(), m));
            }
        }
    }
    cases
}

/// Fraction of the pixels of `a` within Chebyshev distance 1 of a pixel of `b` (1 when `a` is
/// empty).
fn hit_rate(a: &Mask<N, N>, b: &Mask<N, N>) -> f64 {
    let (mut hit, mut total) = (0usize, 0usize);
    for y in 0..N {
        for x in 0..N {
            if a.get(x, y) != Some(true) {
                continue;
            }
            total += 1;
            let near = (y.saturating_sub(1)..=(y + 1).min(N - 1)).any(|v| {
                (x.saturating_sub(1)..=(x + 1).min(N - 1)).any(|u| b.get(u, v) == Some(true))
            });
            hit += near as usize;
        }
    }
    if total == 0 {
        1.0
    } else {
        hit as f64 / total as f64
    }
}

fn f1(ours: &Mask<N, N>, reference: &Mask<N, N>) -> f64 {
    let (p, r) = (hit_rate(ours, reference), hit_rate(reference, ours));
    if p + r == 0.0 {
        0.0
    } else {
        2.0 * p * r / (p + r)
    }
}

#[test]
fn thinning_agrees_with_scikit_image_and_opencv() {
    big_stack(thinning_agrees_with_scikit_image_and_opencv_body);
}

fn thinning_agrees_with_scikit_image_and_opencv_body() {
    let cases = parse();
    assert!(cases.len() >= 8, "fixture cases missing");
    let mut skel = Box::new(Mask::<N, N>::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<N, N>::new());
    let mut worst = 1.0f64;
    for c in &cases {
        let st = skeletonize(&c.mask, &mut skel, &SkeletonParams::THIN_ONLY, &mut ws).unwrap();
        assert!(!st.thin_capped, "{}", c.name);
        let mut line = format!("{:<10} {:>5} px", c.name, st.pixels);
        for (name, r) in &c.refs {
            let f = f1(&skel, r);
            line += &format!(
                "  {name} F1 {f:.4} (p {:.3} r {:.3})",
                hit_rate(&skel, r),
                hit_rate(r, &skel)
            );
            if name == "skimage_skeletonize" {
                worst = worst.min(f);
                assert!(f >= 0.95, "{}: F1 {f:.4} against {name}", c.name);
            }
        }
        println!("{line}");
    }
    println!("lowest F1 against skimage.skeletonize: {worst:.4}");
}

#[test]
fn pruned_skeleton_stays_on_the_reference() {
    big_stack(pruned_skeleton_stays_on_the_reference_body);
}

fn pruned_skeleton_stays_on_the_reference_body() {
    // Pruning and removal of short pieces only take pixels away: what is left lies on
    // scikit-image's skeleton (within 1 px) almost everywhere.
    let mut skel = Box::new(Mask::<N, N>::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<N, N>::new());
    for c in parse() {
        let st = skeletonize(&c.mask, &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap();
        assert!(!st.thin_capped && !st.prune_capped, "{}: {st:?}", c.name);
        let r = &c
            .refs
            .iter()
            .find(|r| r.0 == "skimage_skeletonize")
            .unwrap()
            .1;
        let p = hit_rate(&skel, r);
        println!("{:<10} {st:?} precision {p:.4}", c.name);
        assert!(p >= 0.95, "{}: precision {p:.4}", c.name);
    }
}

#[test]
fn real_skeletons_fit_the_graph_and_path_set() {
    big_stack(real_skeletons_fit_the_graph_and_path_set_body);
}

fn real_skeletons_fit_the_graph_and_path_set_body() {
    let mut skel = Box::new(Mask::<N, N>::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<N, N>::new());
    let mut g = Box::new(SkeletonGraph::new());
    let mut gws = Box::new(GraphWorkspace::<N, N>::new());
    let mut paths = Box::new(PathSet::new());
    for c in parse() {
        skeletonize(&c.mask, &mut skel, &SkeletonParams::DEFAULT, &mut ws).unwrap();
        let st = build(&skel, &mut g, &mut gws).unwrap();
        g.to_paths(&mut paths).unwrap();
        println!("{:<10} {st:?}", c.name);
        assert_eq!(paths.num_paths(), st.edges);
        if c.name.starts_with("real_") {
            // A coronary tree: tips and bifurcations, every path attached to at least one of them.
            assert!(st.endpoints >= 3 && st.junctions >= 1, "{}: {st:?}", c.name);
            for i in 0..paths.num_paths() {
                assert!(paths.ends(i).iter().any(|&k| k != NodeKind::Other));
            }
        }
    }
}
