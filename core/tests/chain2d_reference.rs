//! The 2D chain against scikit-image and OpenCV (fixtures written by `tools/fixtures_chain2d.py`):
//! multi-level Otsu thresholds equal to `threshold_multiotsu`'s, Frangi responses at each scale
//! rank-correlated (Spearman >= 0.95) with `skimage.filters.frangi`'s, guided filter equal to
//! `cv2.ximgproc.guidedFilter`'s.

use std::collections::HashMap;
use vesselnav_core::guided::{guided_filter, GuidedWorkspace};
use vesselnav_core::image::ImageF32;
use vesselnav_core::threshold::{multi_otsu, Histogram};
use vesselnav_core::vesselness::{frangi, FrangiParams, HessianWorkspace};

const FIXTURE: &str = include_str!("fixtures/chain2d.txt");
const N: usize = 64;
/// Pixels next to the border left out of the rank correlation.
const BORDER: usize = 2;

fn floats(line: &str) -> Vec<f32> {
    line.split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Records of the fixture: (header words, following data lines).
fn records() -> Vec<(Vec<String>, Vec<Vec<f32>>)> {
    let mut out: Vec<(Vec<String>, Vec<Vec<f32>>)> = Vec::new();
    for line in FIXTURE.lines() {
        let first = line.chars().next().unwrap_or(' ');
        if first.is_ascii_alphabetic() && !line.starts_with("nan") && !line.starts_with("inf") {
            out.push((
                line.split_whitespace().map(String::from).collect(),
                Vec::new(),
            ));
        } else if let Some(last) = out.last_mut() {
            last.1.push(floats(line));
        }
    }
    out
}

fn images() -> HashMap<String, Box<ImageF32<N, N>>> {
    let mut m = HashMap::new();
    for (head, data) in records() {
        if head[0] == "image" {
            assert_eq!((head[2].as_str(), head[3].as_str()), ("64", "64"));
            let mut img = Box::new(ImageF32::filled(0.0));
            img.copy_from_slice(&data[0]).unwrap();
            m.insert(head[1].clone(), img);
        }
    }
    assert!(m.len() >= 2, "fixture has too few images");
    m
}

/// Ranks with ties averaged.
fn ranks(v: &[f32]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

fn spearman(a: &[f32], b: &[f32]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

#[test]
fn otsu_thresholds_equal_scikit_image() {
    let imgs = images();
    let mut checked = 0;
    for (head, data) in records() {
        if head[0] != "otsu" {
            continue;
        }
        let img = &imgs[&head[1]];
        let classes: usize = head[2].parse().unwrap();
        let mut h = Histogram::new();
        h.from_image(img, None).unwrap();
        let mut t = vec![0.0f32; classes - 1];
        multi_otsu(&h, &mut t).unwrap();
        let bin = (h.hi - h.lo) / 256.0;
        for (ours, theirs) in t.iter().zip(&data[0]) {
            // Same bin centre (up to float rounding, far below a bin width).
            assert!(
                (ours - theirs).abs() < 1e-3 * bin,
                "{} classes {classes}: {ours} vs {theirs}",
                head[1]
            );
        }
        checked += 1;
    }
    assert!(checked >= 6);
}

#[test]
fn frangi_rank_correlates_with_scikit_image() {
    let imgs = images();
    let mut ws = Box::new(HessianWorkspace::<N, N>::new());
    let mut out = Box::new(ImageF32::filled(0.0));
    let mut checked = 0;
    for (head, data) in records() {
        if head[0] != "frangi" {
            continue;
        }
        let sigma: f32 = head[2].parse().unwrap();
        // One scale: the width whose scale is `sigma` (w = 2√3·σ).
        let w = 2.0 * 3f32.sqrt() * sigma;
        let p = FrangiParams {
            min_width_px: w,
            max_width_px: w,
            scales: 1,
            c: 0.0,
            kappa: 0.0,
            truncate: 4.0,
            ..FrangiParams::new()
        };
        assert!((p.sigma(0) - sigma).abs() < 1e-4);
        frangi(&imgs[&head[1]], &p, &mut ws, &mut out).unwrap();
        // The stencils' border conventions differ from scikit-image's within 2 px of the edge.
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for y in BORDER..N - BORDER {
            for x in BORDER..N - BORDER {
                a.push(out.as_slice()[y * N + x]);
                b.push(data[0][y * N + x]);
            }
        }
        let rho = spearman(&a, &b);
        assert!(rho >= 0.95, "{} sigma {sigma}: Spearman {rho}", head[1]);
        eprintln!("{} sigma {sigma}: Spearman {rho:.4}", head[1]);
        checked += 1;
    }
    assert!(checked >= 2);
}

#[test]
fn guided_filter_equals_opencv() {
    let imgs = images();
    let mut ws = Box::new(GuidedWorkspace::<N, N>::new());
    let mut src = Box::new(ImageF32::filled(0.0));
    let mut out = Box::new(ImageF32::filled(0.0));
    let mut checked = 0;
    for (head, data) in records() {
        if head[0] != "guided" {
            continue;
        }
        let r: usize = head[2].parse().unwrap();
        let eps: f32 = head[3].parse().unwrap();
        src.copy_from_slice(&data[0]).unwrap();
        guided_filter(&imgs[&head[1]], &src, r, eps, &mut ws, &mut out);
        let worst = out
            .as_slice()
            .iter()
            .zip(&data[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{} r={r}: max |diff| {worst}", head[1]);
        checked += 1;
    }
    assert!(checked >= 2);
}
