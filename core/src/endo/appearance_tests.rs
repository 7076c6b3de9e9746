//! Features on uniform patches, forest checks, and a hand-built forest on a three-tissue frame.

use super::*;

const W: usize = 64;
const H: usize = 48;
const KIDNEY: Rgb8 = [180, 80, 70];
const TUMOUR: Rgb8 = [200, 170, 90];
const BACKGROUND: Rgb8 = [20, 20, 20];
/// Indices of the two texture features, after the six histograms.
const STD: usize = 6 * APPEARANCE_BINS;
const GRAD: usize = STD + 1;

fn hist_index(channel: usize, bin: usize) -> usize {
    channel * APPEARANCE_BINS + bin
}

#[test]
fn uniform_patch_gives_one_hot_histograms_and_no_texture() {
    let img = Image::<Rgb8, W, H>::filled([200, 100, 50]);
    let mut f = [0.0; APPEARANCE_FEATURES];
    features(&img, 10, 10, 5, &mut f);
    // r, g, b = 0.571, 0.286, 0.143; Y, Cb, Cr = 124.2, 86.1, 182.1 (8 bins each).
    for (ch, bin) in [(0, 4), (1, 2), (2, 1), (3, 3), (4, 2), (5, 5)] {
        assert_eq!(f[hist_index(ch, bin)], 1.0, "channel {ch}");
        let total: f32 = f[hist_index(ch, 0)..hist_index(ch + 1, 0)].iter().sum();
        assert!((total - 1.0).abs() < 1e-6);
    }
    assert!(f[STD].abs() < 1e-3, "std {}", f[STD]);
    assert_eq!(f[GRAD], 0.0);
    // Half-and-half window at a vertical edge: two bins at 1/2, texture present.
    let mut edge = Image::<Rgb8, W, H>::filled([200, 100, 50]);
    for y in 0..H {
        for x in 0..W / 2 {
            edge.set(x, y, [0, 0, 0]);
        }
    }
    features(&edge, W / 2, 10, 3, &mut f);
    assert!((f[hist_index(3, 0)] - 3.0 / 7.0).abs() < 1e-6);
    assert!((f[hist_index(3, 3)] - 4.0 / 7.0).abs() < 1e-6);
    assert!(
        f[STD] > 50.0 && f[GRAD] > 5.0,
        "texture {} {}",
        f[STD],
        f[GRAD]
    );
}

#[test]
fn local_binary_patterns_of_hand_drawn_neighbourhoods() {
    // Flat: every neighbour ties with the centre, all eight count as 1.
    let flat = Image::<Rgb8, W, H>::filled([90, 90, 90]);
    assert_eq!(lbp_code(&flat, 10, 10, 1), 8);
    assert_eq!(lbp_code(&flat, 0, 0, 1), 8, "border replicated");
    // A bright dot is a local maximum (no neighbour as bright), a dark one a minimum.
    let mut dot = flat.clone();
    dot.set(10, 10, [200, 200, 200]);
    dot.set(30, 10, [10, 10, 10]);
    assert_eq!(lbp_code(&dot, 10, 10, 1), 0);
    assert_eq!(lbp_code(&dot, 30, 10, 1), 8);
    // Vertical edge, bright on the right from x = 20: on its bright side the three left
    // neighbours are darker (one run of 0s, two transitions): 5.
    let mut edge = flat.clone();
    for y in 0..H {
        for x in 20..W {
            edge.set(x, y, [180, 180, 180]);
        }
    }
    assert_eq!(lbp_code(&edge, 20, 10, 1), 5);
    assert_eq!(lbp_code(&edge, 19, 10, 1), 8);
    // The ring at distance 2 reaches across the edge from one pixel farther.
    assert_eq!(lbp_code(&edge, 21, 10, 2), 5);
    assert_eq!(lbp_code(&edge, 21, 10, 1), 8);
    assert_eq!(lbp_code(&edge, 18, 10, 2), 8);
    // A checkerboard's bright squares see dark 4-neighbours and bright diagonals: eight
    // transitions, the non-uniform bin.
    let mut check = flat.clone();
    for y in 0..H {
        for x in 0..W {
            if (x + y) % 2 == 0 {
                check.set(x, y, [150, 150, 150]);
            }
        }
    }
    assert_eq!(lbp_code(&check, 10, 10, 1), APPEARANCE_LBP_BINS - 1);
    assert_eq!(lbp_code(&check, 11, 10, 1), 8);
    // At distance 2 every neighbour is of the centre's colour.
    assert_eq!(lbp_code(&check, 10, 10, 2), 8);
    // The histogram is normalised: a 7x7 window on the checkerboard, 25 bright, 24 dark.
    let mut f = [0.0; APPEARANCE_FEATURES];
    features(&check, 10, 10, 3, &mut f);
    assert!((f[LBP_FIRST + APPEARANCE_LBP_BINS - 1] - 25.0 / 49.0).abs() < 1e-6);
    assert!((f[LBP_FIRST + 8] - 24.0 / 49.0).abs() < 1e-6);
    assert_eq!(f[LBP_FIRST + APPEARANCE_LBP_BINS + 8], 1.0, "distance 2");
    let total: f32 = f[LBP_FIRST..].iter().sum();
    assert!((total - APPEARANCE_LBP_RINGS as f32).abs() < 1e-6);
}

#[test]
fn local_binary_patterns_ignore_the_illumination_gain_unlike_the_contrast() {
    // A noisy texture and the same under half the light (exact halving of every channel).
    let mut bright = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
    let mut seed = 5u32;
    for y in 0..H {
        for x in 0..W {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let n = (seed >> 26) as u8 * 2; // even 0..126
            bright.set(x, y, [100 + n, 50 + n / 4 * 2, 30 + n / 8 * 2]);
        }
    }
    let mut dim = bright.clone();
    for y in 0..H {
        for x in 0..W {
            dim.set(x, y, bright.get(x, y).unwrap().map(|v| v / 2));
        }
    }
    let (mut fb, mut fd) = ([0.0; APPEARANCE_FEATURES], [0.0; APPEARANCE_FEATURES]);
    features(&bright, 30, 20, 7, &mut fb);
    features(&dim, 30, 20, 7, &mut fd);
    assert_eq!(fb[LBP_FIRST..], fd[LBP_FIRST..]);
    assert!(
        (fb[STD] / fd[STD] - 2.0).abs() < 0.02,
        "{} {}",
        fb[STD],
        fd[STD]
    );
    // Noise spreads over many patterns, the non-uniform bin among them.
    assert!(fb[LBP_FIRST..].iter().filter(|&&v| v > 0.0).count() >= 6);
    assert!(fb[LBP_FIRST + APPEARANCE_LBP_BINS - 1] > 0.1);
}

#[test]
fn features_from_the_workspace_equal_those_computed_on_the_fly() {
    let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
    scene(&mut img);
    // Shading across the frame, so that neighbouring brightnesses differ in every direction.
    for y in 0..H {
        for x in 0..W {
            let c = img.get(x, y).unwrap();
            img.set(
                x,
                y,
                c.map(|v| v.saturating_sub(((x * 7 + y * 3) % 23) as u8)),
            );
        }
    }
    let mut ws = Box::new(AppearanceWorkspace::<W, H>::new());
    ws.prepare(&img);
    let (mut a, mut b) = ([0.0; APPEARANCE_FEATURES], [0.0; APPEARANCE_FEATURES]);
    for radius in [0, 3, 7] {
        for y in 0..H {
            for x in 0..W {
                features(&img, x, y, radius, &mut a);
                ws.features(&img, x, y, radius, &mut b);
                assert_eq!(a, b, "({x}, {y}) radius {radius}");
            }
        }
    }
    assert!(a[LBP_FIRST..].iter().filter(|&&v| v > 0.0).count() >= 3);
}

/// Two trees over three classes (background, kidney, tumour), in scikit-learn's node order.
/// Tree 1: bright (Y bin 5) → tumour; else dark (Y bin 0) → background; else kidney.
/// Tree 2: dark → background; else greenish (normalised g bin 2) → tumour; else kidney.
struct Hand {
    feature: [u16; 10],
    threshold: [f32; 10],
    left: [u32; 10],
    right: [u32; 10],
    value: [[f32; 3]; 10],
    roots: [u32; 2],
}

fn hand_forest() -> Hand {
    let (y5, y0, g2) = (
        hist_index(3, 5) as u16,
        hist_index(3, 0) as u16,
        hist_index(1, 2) as u16,
    );
    let bg = [0.8, 0.1, 0.1];
    let kid = [0.1, 0.8, 0.1];
    let tum = [0.1, 0.1, 0.8];
    let z = [0.0; 3];
    Hand {
        feature: [y5, y0, LEAF, LEAF, LEAF, y0, LEAF, g2, LEAF, LEAF],
        threshold: [0.5, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.5, 0.0, 0.0],
        left: [1, 2, 0, 0, 0, 7, 0, 8, 0, 0],
        right: [4, 3, 0, 0, 0, 6, 0, 9, 0, 0],
        value: [z, z, kid, bg, tum, z, bg, z, kid, tum],
        roots: [0, 5],
    }
}

fn scene(img: &mut Image<Rgb8, W, H>) {
    let mut seed = 11u32;
    for y in 0..H {
        for x in 0..W {
            let c = match x {
                0..24 => KIDNEY,
                24..44 => TUMOUR,
                _ => BACKGROUND,
            };
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let n = (seed >> 29) as u8; // 0..7 grey levels of texture
            img.set(x, y, c.map(|v| v.saturating_add(n)));
        }
    }
}

#[test]
fn hand_built_forest_labels_the_three_tissues() {
    let h = hand_forest();
    let forest = Forest::new(
        &h.feature,
        &h.threshold,
        &h.left,
        &h.right,
        &h.value,
        &h.roots,
    )
    .unwrap();
    assert_eq!(forest.trees(), 2);
    let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
    scene(&mut img);
    let (mut pk, mut pt) = (
        Box::new(ImageF32::<W, H>::filled(0.0)),
        Box::new(ImageF32::<W, H>::filled(0.0)),
    );
    let mut ws = Box::new(AppearanceWorkspace::<W, H>::new());
    let p = AppearanceParams::new();
    tissue_probabilities(&img, &forest, &p, &mut ws, &mut pk, &mut pt).unwrap();
    // Pixel accuracy of the argmax away from the tissue borders (window + grid step).
    let margin = p.radius + p.stride;
    let (mut right, mut total) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let truth = match x {
                0..24 => 1,
                24..44 => 2,
                _ => 0,
            };
            if [24usize, 44].iter().any(|&b| x.abs_diff(b) <= margin) {
                continue;
            }
            let (k, t) = (pk.get(x, y).unwrap(), pt.get(x, y).unwrap());
            let guess = if k > 0.5 {
                1
            } else if t > 0.5 {
                2
            } else {
                0
            };
            right += (guess == truth) as usize;
            total += 1;
        }
    }
    let acc = right as f32 / total as f32;
    std::println!("pixel accuracy {acc:.3} over {total} pixels");
    assert!(total > 1000 && acc > 0.99, "accuracy {acc}");
    assert!((pk.get(5, 20).unwrap() - 0.8).abs() < 1e-5);
    assert!((pt.get(34, 20).unwrap() - 0.8).abs() < 1e-5);
    assert!((pk.get(60, 20).unwrap() - 0.1).abs() < 1e-5);
}

#[test]
fn malformed_forests_and_params_are_refused() {
    let h = hand_forest();
    let mut back = h.left;
    back[7] = 3; // a child before its parent could loop
    let r = Forest::new(
        &h.feature,
        &h.threshold,
        &back,
        &h.right,
        &h.value,
        &h.roots,
    );
    assert_eq!(r.unwrap_err(), AppearanceError::ForestNode { node: 7 });
    let mut feat = h.feature;
    feat[0] = APPEARANCE_FEATURES as u16;
    let r = Forest::new(&feat, &h.threshold, &h.left, &h.right, &h.value, &h.roots);
    assert_eq!(r.unwrap_err(), AppearanceError::ForestNode { node: 0 });
    let r = Forest::new(
        &h.feature,
        &h.threshold[..9],
        &h.left,
        &h.right,
        &h.value,
        &h.roots,
    );
    assert_eq!(r.unwrap_err(), AppearanceError::ForestShape);
    let r = Forest::new(&h.feature, &h.threshold, &h.left, &h.right, &h.value, &[]);
    assert_eq!(r.unwrap_err(), AppearanceError::ForestShape);
    let r = Forest::new(&h.feature, &h.threshold, &h.left, &h.right, &h.value, &[10]);
    assert_eq!(r.unwrap_err(), AppearanceError::ForestNode { node: 0 });

    // A chain deeper than MAX_TREE_DEPTH is caught at inference.
    const D: usize = MAX_TREE_DEPTH + 2;
    let feature: [u16; D] = core::array::from_fn(|i| if i + 1 == D { LEAF } else { 0 });
    let left: [u32; D] = core::array::from_fn(|i| (i + 1).min(D - 1) as u32);
    let forest = Forest::new(&feature, &[1.0; D], &left, &left, &[[0.0; 3]; D], &[0]).unwrap();
    assert_eq!(
        forest.predict(&[0.0; APPEARANCE_FEATURES]),
        Err(AppearanceError::TooDeep)
    );

    let forest = Forest::new(
        &h.feature,
        &h.threshold,
        &h.left,
        &h.right,
        &h.value,
        &h.roots,
    )
    .unwrap();
    let img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
    let (mut pk, mut pt) = (
        Box::new(ImageF32::<W, H>::filled(0.0)),
        Box::new(ImageF32::<W, H>::filled(0.0)),
    );
    let mut ws = Box::new(AppearanceWorkspace::<W, H>::new());
    for p in [
        AppearanceParams {
            radius: MAX_APPEARANCE_RADIUS + 1,
            stride: 4,
        },
        AppearanceParams {
            radius: 7,
            stride: 0,
        },
        AppearanceParams {
            radius: 2,
            stride: 4,
        },
    ] {
        let r = tissue_probabilities(&img, &forest, &p, &mut ws, &mut pk, &mut pt);
        assert_eq!(r, Err(AppearanceError::InvalidParams));
    }
}
