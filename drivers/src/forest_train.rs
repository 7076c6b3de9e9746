//! Host-side training of the appearance cue's random forest (`std`), exported to the flat node
//! arrays that [`vesselnav_core::endo::appearance::Forest`] reads.
//!
//! Breiman's random forest: each tree is a CART tree grown on a bootstrap sample, splitting on
//! the best Gini decrease over `features_per_split` features drawn at random per node (the
//! square root of the feature count by default), thresholds at midpoints between distinct
//! values. Nodes are numbered in pre-order, so every child comes after its parent. Leaves hold
//! the class frequencies of their training samples. Deterministic for a given seed.

use std::fmt;
use vesselnav_core::config::{APPEARANCE_FEATURES, MAX_TREE_DEPTH, TISSUE_CLASSES};
use vesselnav_core::endo::appearance::{AppearanceError, Forest, LEAF};

/// One training sample's features.
pub type Sample = [f32; APPEARANCE_FEATURES];

/// Training parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrainParams {
    /// Trees in the forest (default 70, paper B).
    pub trees: usize,
    /// Deepest split level (default 12), at most `MAX_TREE_DEPTH`.
    pub max_depth: usize,
    /// Fewest samples in a leaf (default 2).
    pub min_samples_leaf: usize,
    /// Features tried per split; 0 means `round(√APPEARANCE_FEATURES)` (default 0).
    pub features_per_split: usize,
    /// Seed of the bootstrap and feature draws (default 1).
    pub seed: u64,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            trees: 70,
            max_depth: 12,
            min_samples_leaf: 2,
            features_per_split: 0,
            seed: 1,
        }
    }
}

/// Why training refused its input.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainError {
    /// No samples, or features and labels of different lengths.
    NoSamples,
    /// A label is not below `TISSUE_CLASSES`.
    BadLabel(u8),
    /// A feature value is not finite.
    NonFinite,
    /// `trees` is 0, `max_depth` above `MAX_TREE_DEPTH`, or `min_samples_leaf` 0.
    InvalidParams,
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoSamples => f.write_str("no training samples (or features and labels differ)"),
            Self::BadLabel(l) => write!(f, "label {l} is not a tissue class"),
            Self::NonFinite => f.write_str("a training feature is not finite"),
            Self::InvalidParams => f.write_str("invalid forest training parameters"),
        }
    }
}

impl std::error::Error for TrainError {}

/// A trained forest as flat arrays (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlatForest {
    /// Split feature per node, [`LEAF`] at leaves.
    pub feature: Vec<u16>,
    /// Split threshold per node (left when `x <= threshold`).
    pub threshold: Vec<f32>,
    /// Left child per node (0 at leaves).
    pub left: Vec<u32>,
    /// Right child per node (0 at leaves).
    pub right: Vec<u32>,
    /// Class frequencies per node (zero at split nodes).
    pub value: Vec<[f32; TISSUE_CLASSES]>,
    /// First node of each tree.
    pub roots: Vec<u32>,
}

impl FlatForest {
    /// The core's checked view of these arrays.
    pub fn as_forest(&self) -> Result<Forest<'_>, AppearanceError> {
        Forest::new(
            &self.feature,
            &self.threshold,
            &self.left,
            &self.right,
            &self.value,
            &self.roots,
        )
    }
}

/// SplitMix64, the draws of bootstrap and feature subsets.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Trains a forest on `x` with labels `y` (0 background, 1 kidney, 2 tumour).
pub fn train(x: &[Sample], y: &[u8], p: &TrainParams) -> Result<FlatForest, TrainError> {
    if x.is_empty() || x.len() != y.len() {
        return Err(TrainError::NoSamples);
    }
    if let Some(&l) = y.iter().find(|&&l| l as usize >= TISSUE_CLASSES) {
        return Err(TrainError::BadLabel(l));
    }
    if x.iter().flatten().any(|v| !v.is_finite()) {
        return Err(TrainError::NonFinite);
    }
    if p.trees == 0 || p.max_depth > MAX_TREE_DEPTH || p.min_samples_leaf == 0 {
        return Err(TrainError::InvalidParams);
    }
    let mtry = match p.features_per_split {
        0 => ((APPEARANCE_FEATURES as f64).sqrt().round() as usize).max(1),
        m => m.min(APPEARANCE_FEATURES),
    };
    let mut rng = Rng(p.seed);
    let mut out = FlatForest::default();
    for _ in 0..p.trees {
        let mut idx: Vec<usize> = (0..x.len()).map(|_| rng.below(x.len())).collect();
        out.roots.push(out.feature.len() as u32);
        let mut g = Grower {
            x,
            y,
            p,
            mtry,
            rng: &mut rng,
            out: &mut out,
        };
        g.grow(&mut idx, 0);
    }
    Ok(out)
}

struct Grower<'a> {
    x: &'a [Sample],
    y: &'a [u8],
    p: &'a TrainParams,
    mtry: usize,
    rng: &'a mut Rng,
    out: &'a mut FlatForest,
}

fn gini(c: &[usize; TISSUE_CLASSES], n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let n = n as f64;
    1.0 - c.iter().map(|&k| (k as f64 / n).powi(2)).sum::<f64>()
}

impl Grower<'_> {
    /// Grows the subtree of samples `idx` at `depth`; returns its node index.
    fn grow(&mut self, idx: &mut [usize], depth: usize) -> u32 {
        let node = self.out.feature.len();
        let mut counts = [0usize; TISSUE_CLASSES];
        for &i in idx.iter() {
            counts[self.y[i] as usize] += 1;
        }
        self.out.feature.push(LEAF);
        self.out.threshold.push(0.0);
        self.out.left.push(0);
        self.out.right.push(0);
        self.out
            .value
            .push(counts.map(|k| k as f32 / idx.len().max(1) as f32));
        let pure = counts.iter().filter(|&&k| k > 0).count() <= 1;
        if pure || depth >= self.p.max_depth || idx.len() < 2 * self.p.min_samples_leaf {
            return node as u32;
        }
        let Some((f, t)) = self.best_split(idx, &counts) else {
            return node as u32;
        };
        let mut k = 0;
        for j in 0..idx.len() {
            if self.x[idx[j]][f] <= t {
                idx.swap(j, k);
                k += 1;
            }
        }
        let (l, r) = idx.split_at_mut(k);
        self.out.feature[node] = f as u16;
        self.out.threshold[node] = t;
        self.out.value[node] = [0.0; TISSUE_CLASSES];
        let li = self.grow(l, depth + 1);
        let ri = self.grow(r, depth + 1);
        self.out.left[node] = li;
        self.out.right[node] = ri;
        node as u32
    }

    /// The best Gini split over `mtry` random features, if any decreases the impurity.
    fn best_split(
        &mut self,
        idx: &[usize],
        counts: &[usize; TISSUE_CLASSES],
    ) -> Option<(usize, f32)> {
        let n = idx.len();
        let parent = gini(counts, n);
        let mut best: Option<(f64, usize, f32)> = None;
        let mut feats: Vec<usize> = (0..APPEARANCE_FEATURES).collect();
        let mut vals: Vec<(f32, u8)> = Vec::with_capacity(n);
        for m in 0..self.mtry {
            let j = m + self.rng.below(APPEARANCE_FEATURES - m);
            feats.swap(m, j);
            let f = feats[m];
            vals.clear();
            vals.extend(idx.iter().map(|&i| (self.x[i][f], self.y[i])));
            vals.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut left = [0usize; TISSUE_CLASSES];
            for s in 1..n {
                left[vals[s - 1].1 as usize] += 1;
                if vals[s].0 <= vals[s - 1].0
                    || s < self.p.min_samples_leaf
                    || n - s < self.p.min_samples_leaf
                {
                    continue;
                }
                let right: [usize; TISSUE_CLASSES] = core::array::from_fn(|c| counts[c] - left[c]);
                let w = s as f64 / n as f64;
                let imp = w * gini(&left, s) + (1.0 - w) * gini(&right, n - s);
                if imp < parent - 1e-12 && best.is_none_or(|b| imp < b.0) {
                    // The midpoint, unless rounding puts it on the upper value.
                    let mid = 0.5 * (vals[s - 1].0 + vals[s].0);
                    let t = if mid < vals[s].0 { mid } else { vals[s - 1].0 };
                    best = Some((imp, f, t));
                }
            }
        }
        best.map(|(_, f, t)| (f, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vesselnav_core::endo::appearance::{
        features, tissue_probabilities, AppearanceParams, AppearanceWorkspace,
    };
    use vesselnav_core::endo::Rgb8;
    use vesselnav_core::image::{Image, ImageF32};

    const W: usize = 96;
    const H: usize = 64;

    fn truth(x: usize, y: usize) -> u8 {
        let (dx, dy) = (x as f32 - 60.0, y as f32 - 32.0);
        if dx * dx + dy * dy < 14.0 * 14.0 {
            2
        } else if x < 80 {
            1
        } else {
            0
        }
    }

    /// Kidney (dark red, fine texture), tumour (paler, yellower), background (grey-brown), each
    /// with independent per-channel noise of ±`noise` grey levels.
    fn scene(seed: u64, noise: i32, img: &mut Image<Rgb8, W, H>) {
        let mut rng = Rng(seed);
        for y in 0..H {
            for x in 0..W {
                let base: [i32; 3] = match truth(x, y) {
                    1 => [150, 60, 50],
                    2 => [175, 120, 80],
                    _ => [110, 95, 85],
                };
                let c = base.map(|v| {
                    let n = rng.below(2 * noise as usize + 1) as i32 - noise;
                    (v + n).clamp(0, 255) as u8
                });
                img.set(x, y, c);
            }
        }
    }

    /// 20×20 seed patches, one per tissue, as a surgeon would mark them.
    fn seeds(img: &Image<Rgb8, W, H>, radius: usize) -> (Vec<Sample>, Vec<u8>) {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (x0, y0, label) in [(10, 10, 1u8), (50, 22, 2), (80, 30, 0)] {
            for py in y0..y0 + 20 {
                for px in x0..(x0 + 20).min(W) {
                    let mut f = [0.0; APPEARANCE_FEATURES];
                    features(img, px, py, radius, &mut f);
                    x.push(f);
                    y.push(label);
                }
            }
        }
        (x, y)
    }

    #[test]
    fn forest_trained_on_seed_patches_labels_a_new_frame() {
        let p = AppearanceParams::new();
        let mut img = Box::new(Image::<Rgb8, W, H>::filled([0; 3]));
        scene(1, 25, &mut img);
        let (x, y) = seeds(&img, p.radius);
        let tp = TrainParams {
            trees: 20,
            ..TrainParams::default()
        };
        let flat = train(&x, &y, &tp).expect("trained");
        assert_eq!(flat, train(&x, &y, &tp).expect("trained"), "deterministic");
        let forest = flat.as_forest().expect("valid arrays");
        assert_eq!(forest.trees(), 20);

        scene(2, 25, &mut img);
        let (mut pk, mut pt) = (
            Box::new(ImageF32::<W, H>::filled(0.0)),
            Box::new(ImageF32::<W, H>::filled(0.0)),
        );
        let mut ws = Box::new(AppearanceWorkspace::<W, H>::new());
        tissue_probabilities(&img, &forest, &p, &mut ws, &mut pk, &mut pt).expect("labels");
        let (mut right, mut total) = (0usize, 0usize);
        for yy in 0..H {
            for xx in 0..W {
                let t = truth(xx, yy);
                let (k, u) = (pk.get(xx, yy).unwrap(), pt.get(xx, yy).unwrap());
                let guess = if k >= u && k >= 1.0 - k - u {
                    1
                } else if u >= 1.0 - k - u {
                    2
                } else {
                    0
                };
                right += (guess == t) as usize;
                total += 1;
            }
        }
        let acc = right as f64 / total as f64;
        println!(
            "pixel accuracy {acc:.3} on a new frame, {} nodes",
            flat.feature.len()
        );
        assert!(acc > 0.9, "accuracy {acc}");
    }

    #[test]
    fn bad_training_input_is_refused() {
        let p = TrainParams::default();
        assert_eq!(train(&[], &[], &p), Err(TrainError::NoSamples));
        let x = [[0.0; APPEARANCE_FEATURES]; 2];
        assert_eq!(train(&x, &[0], &p), Err(TrainError::NoSamples));
        assert_eq!(train(&x, &[0, 3], &p), Err(TrainError::BadLabel(3)));
        let mut nan = x;
        nan[1][4] = f32::NAN;
        assert_eq!(train(&nan, &[0, 1], &p), Err(TrainError::NonFinite));
        let deep = TrainParams {
            max_depth: MAX_TREE_DEPTH + 1,
            ..p
        };
        assert_eq!(train(&x, &[0, 1], &deep), Err(TrainError::InvalidParams));
    }
}
