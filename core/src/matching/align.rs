//! Order-preserving alignment of one path of A to one path of B, and the refinement of an
//! accepted alignment into sub-pixel correspondences.
//!
//! The alignment is a local dynamic program over `K` samples of path A (rows) and `S` segments of
//! path B (columns, in either direction). `H[k][m]` is the best score of an alignment of A's first
//! `k + 1` samples with B's first `m + 1` segments; a sample matched to a segment whose φ range
//! holds the sample's φ scores 1 (less in the tolerance band), a skipped sample of A costs the gap
//! penalty, skipping B segments is free (B may be foreshortened), consecutive samples may share a
//! segment (A may be foreshortened), and scores never drop below zero (free start and end, so
//! partial overlap is allowed). Claimed points of A and segments of B are barriers. Work: `K·S`
//! cells per direction, `K, S ≤ MAX_ALIGN_SAMPLES`.

use super::prepare::{Epipolar, ViewData};
use super::{Correspondence, Ctx, MatchError, MatchParams, MatchStats, MatchedPair, Matches, Ws};
use crate::config::{MAX_ALIGN_SAMPLES, MAX_MATCHED_BRANCHES, MAX_MATCHES};
use crate::flag::Flag;
use crate::geometry::GeometryError;
use crate::triangulate::{triangulate_midpoint_with, Triangulated};
use nalgebra::Point2;

const N: usize = MAX_ALIGN_SAMPLES;
const CODE_ZERO: u8 = 0;
const CODE_MATCH: u8 = 1;
const CODE_SKIP_A: u8 = 2;
const CODE_SKIP_B: u8 = 3;
/// Trace bit: the match at this cell continues the alignment of the cell above.
const PRED_UP: u8 = 4;

/// Scratch of the alignment (part of [`MatchScratch`]).
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct AlignScratch {
    // Ordered by alignment, so the layout has no padding on any target.
    seg_lo: [f64; N],
    seg_hi: [f64; N],
    a_idx: [u32; N],
    b_idx: [u32; N],
    h_cur: [f32; N],
    a_phi: [f32; N],
    dlo: [f32; N],
    dhi: [f32; N],
    n_path: u32,
    n_best: u32,
    k_count: u32,
    s_count: u32,
    path_k: [u16; N],
    path_m: [u16; N],
    best_k: [u16; N],
    best_m: [u16; N],
    a_ok: [Flag; N],
    seg_ok: [Flag; N],
    dok: [Flag; N],
    trace: [u8; N * N],
}

impl AlignScratch {
    pub const fn new() -> Self {
        Self {
            a_idx: [0; N],
            a_ok: [Flag::NO; N],
            b_idx: [0; N],
            seg_lo: [0.0; N],
            seg_hi: [0.0; N],
            seg_ok: [Flag::NO; N],
            h_cur: [0.0; N],
            a_phi: [0.0; N],
            dlo: [0.0; N],
            dhi: [0.0; N],
            dok: [Flag::NO; N],
            trace: [0; N * N],
            path_k: [0; N],
            path_m: [0; N],
            best_k: [0; N],
            best_m: [0; N],
            n_path: 0,
            n_best: 0,
            k_count: 0,
            s_count: 0,
        }
    }
}

/// The best alignment of a pair of paths.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Alignment {
    pub matched: usize,
    pub cov_a: f32,
    pub cov_b: f32,
    pub reversed: bool,
    /// Segments of B spanned, in samples.
    pub span: usize,
    /// First and last point of A used (absolute indices).
    pub a_range: [u32; 2],
    /// First and last vertex of B spanned (absolute indices).
    pub b_range: [u32; 2],
}

/// Samples pair `(i, j)` without aligning it; returns (available samples of A, available
/// segments of B), `(0, 0)` when their free parts' epipolar bands do not meet.
pub(crate) fn recount(i: usize, j: usize, margin: f64, ws: &mut Ws<'_>) -> (usize, usize) {
    setup(&ws.s.view_a, &ws.s.view_b, i, j, margin, &mut ws.s.align)
}

/// Sampling stride that keeps at most `N` samples of an `n`-point path (first and last included).
fn stride(n: usize) -> usize {
    (n.saturating_sub(1)).div_ceil(N - 2).max(1)
}

/// Samples path `i` of A into `a_idx`/`k_count` and path `j` of B into `b_idx`/`s_count`
/// (segments between consecutive samples), at most `N` points each, first and last included.
/// Returns B's range and stride.
fn sample_pair(
    va: &ViewData,
    vb: &ViewData,
    i: usize,
    j: usize,
    s: &mut AlignScratch,
) -> (core::ops::Range<usize>, usize) {
    s.k_count = sample_path(va.range(i), &mut s.a_idx).0 as u32;
    let rb = vb.range(j);
    let (m, sb) = sample_path(rb.clone(), &mut s.b_idx);
    s.s_count = m.saturating_sub(1) as u32;
    (rb, sb)
}

/// Writes the indices of the samples of the points `r` (every [`stride`]-th, the last
/// included) into `idx`; returns how many, and the stride.
fn sample_path(r: core::ops::Range<usize>, idx: &mut [u32; N]) -> (usize, usize) {
    let step = stride(r.len());
    let mut n = 0;
    let mut q = r.start;
    while q < r.end && n < N {
        idx[n] = q as u32;
        n += 1;
        if q == r.end - 1 {
            break;
        }
        q = (q + step).min(r.end - 1);
    }
    (n, step)
}

/// Samples path `i` of A and path `j` of B into the scratch; returns (available samples of A,
/// available segments of B).
fn setup(
    va: &ViewData,
    vb: &ViewData,
    i: usize,
    j: usize,
    margin: f64,
    s: &mut AlignScratch,
) -> (usize, usize) {
    let (rb, sb) = sample_pair(va, vb, i, j, s);
    let kc = s.k_count as usize;
    for k in 0..kc {
        let idx = s.a_idx[k] as usize;
        s.a_ok[k] = Flag::from(!va.used[idx].get());
        s.a_phi[k] = va.phi[idx] as f32;
    }
    let sc = s.s_count as usize;
    if sb == 1 {
        // Every point sampled: segment `m` is points `m, m + 1` of the path (vectorises).
        let phi = &vb.phi[rb.start..rb.start + sc + 1];
        let used = &vb.used[rb.start..rb.start + sc];
        let segs = s.seg_lo[..sc]
            .iter_mut()
            .zip(s.seg_hi[..sc].iter_mut())
            .zip(s.seg_ok[..sc].iter_mut());
        for (((lo, hi), ok), ((&p, &q), &u)) in segs.zip(phi.iter().zip(&phi[1..]).zip(used)) {
            *lo = f64::INFINITY.min(p).min(q);
            *hi = f64::NEG_INFINITY.max(p).max(q);
            *ok = Flag::from(!u.get());
        }
    } else {
        for m in 0..sc {
            let (lo, hi, ok) = segment_range(vb, s.b_idx[m] as usize, s.b_idx[m + 1] as usize);
            s.seg_lo[m] = lo;
            s.seg_hi[m] = hi;
            s.seg_ok[m] = Flag::from(ok);
        }
    }
    let a_phi = |k: usize| va.phi[s.a_idx[k] as usize];
    let (avail_a, a_lo, a_hi) = free_range(kc, a_phi, a_phi, |k| s.a_ok[k].get());
    let (avail_b, b_lo, b_hi) =
        free_range(sc, |m| s.seg_lo[m], |m| s.seg_hi[m], |m| s.seg_ok[m].get());
    // Free parts whose epipolar bands do not meet cannot align: skip the dynamic program.
    if a_lo > b_hi + margin || b_lo > a_hi + margin {
        return (0, 0);
    }
    (avail_a, avail_b)
}

/// The epipolar range (lowest, highest) of B's points `p0..=p1`, and whether the segment between
/// them is free (none of `p0..p1` claimed).
fn segment_range(vb: &ViewData, p0: usize, p1: usize) -> (f64, f64, bool) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut ok = true;
    for p in p0..=p1 {
        lo = lo.min(vb.phi[p]);
        hi = hi.max(vb.phi[p]);
        if p < p1 && vb.used[p].get() {
            ok = false;
        }
    }
    (lo, hi, ok)
}

/// How many of items `0..n` are `free`, and the smallest `lo` and largest `hi` of those, in
/// interleaved lanes (the minimum and maximum do not depend on the order; `f64::min`/`max` as
/// one chain would give them too).
#[inline(always)]
fn free_range(
    n: usize,
    lo: impl Fn(usize) -> f64,
    hi: impl Fn(usize) -> f64,
    free: impl Fn(usize) -> bool,
) -> (usize, f64, f64) {
    const LANES: usize = 4;
    let (mut los, mut his, mut count) = ([f64::INFINITY; LANES], [f64::NEG_INFINITY; LANES], 0);
    for i in 0..n {
        let (l, ok) = (i % LANES, free(i));
        los[l] = los[l].min(if ok { lo(i) } else { f64::INFINITY });
        his[l] = his[l].max(if ok { hi(i) } else { f64::NEG_INFINITY });
        count += usize::from(ok);
    }
    let lo = los.iter().fold(f64::INFINITY, |m, &v| m.min(v));
    let hi = his.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
    (count, lo, hi)
}

/// Score of matching sample `k` (epipolar coordinate `phi`) to segment `m`; `None` when it is no
/// candidate.
fn weight(s: &AlignScratch, phi: f64, k: usize, m: usize, margin: f64) -> Option<f32> {
    if !s.a_ok[k].get() || !s.seg_ok[m].get() {
        return None;
    }
    let (lo, hi) = (s.seg_lo[m], s.seg_hi[m]);
    let d = if phi < lo {
        lo - phi
    } else if phi > hi {
        phi - hi
    } else {
        return Some(1.0);
    };
    if d <= margin {
        Some((1.0 - 0.5 * d / margin) as f32)
    } else {
        None
    }
}

/// Runs the dynamic program in one direction and traces the best alignment back into
/// `path_k`/`path_m` (increasing `k`; `m` in DP order). Returns the best score.
fn run(s: &mut AlignScratch, reversed: bool, margin: f64, gap: f32) -> f32 {
    run_over(s, reversed, margin, gap, window, fill_rows)
}

/// The rows `k0..=k1` and columns `m0..=m1` of the program that [`run_over`] runs, given the
/// scratch, the sample and segment counts and the margin; `None`: no cell can match.
type Cells = fn(&AlignScratch, usize, usize, f32) -> Option<(usize, usize, usize, usize)>;

/// The program's rows `k0..=k1` over columns `m0..=m1` into the trace and `h_cur`, given the
/// margin, `0.5 / margin` and the gap: the best match score and its cell ([`fill_rows`]; the
/// tests also fill them cell by cell).
type Rows = fn(&mut AlignScratch, [usize; 4], f32, f32, f32) -> (f32, (usize, usize));

/// [`run`] over the cells that `cells` picks ([`window`]; the tests also run every cell), its
/// rows filled by `rows`.
fn run_over(
    s: &mut AlignScratch,
    reversed: bool,
    margin: f64,
    gap: f32,
    cells: Cells,
    rows: Rows,
) -> f32 {
    let (kc, sc) = (s.k_count as usize, s.s_count as usize);
    s.n_path = 0;
    if kc == 0 || sc == 0 {
        return 0.0;
    }
    // Segment brackets in DP order, in f32 (φ is centred on the field of view, so f32 keeps far
    // below a thousandth of a pixel).
    for m in 0..sc {
        let seg = if reversed { sc - 1 - m } else { m };
        s.dlo[m] = s.seg_lo[seg] as f32;
        s.dhi[m] = s.seg_hi[seg] as f32;
        s.dok[m] = s.seg_ok[seg];
    }
    let margin = margin as f32;
    let half_inv_margin = 0.5 / margin;
    // Only the rows and columns between the first and the last that hold a candidate cell are
    // run: before them every value stays 0, after them values only carry on and decay, and the
    // trace back starts at a candidate cell and never moves down or right. Kept a little wide
    // (`slack`), so the window never cuts a candidate; the result is the full program's.
    let Some((k0, k1, m0, m1)) = cells(s, kc, sc, margin) else {
        return 0.0;
    };
    let (best, end) = rows(s, [k0, k1, m0, m1], margin, half_inv_margin, gap);
    if best <= 0.0 {
        return 0.0;
    }
    // Trace back from the best match. A step lowers k or m, except the step onto a match cell,
    // which the next step leaves by lowering k; so 2·(k + m) + 2 steps suffice.
    let (mut k, mut m) = end;
    let mut at_match = true;
    let mut n = 0usize;
    for _ in 0..2 * (kc + sc) + 2 {
        let t = s.trace[k * N + m];
        if at_match {
            s.path_k[n] = k as u16;
            s.path_m[n] = m as u16;
            n += 1;
            if t & PRED_UP == 0 || k == 0 {
                break;
            }
            k -= 1;
            at_match = false;
            continue;
        }
        match t & 3 {
            CODE_MATCH => at_match = true,
            CODE_SKIP_A if k > 0 => k -= 1,
            CODE_SKIP_B if m > 0 => m -= 1,
            _ => break,
        }
    }
    s.path_k[..n].reverse();
    s.path_m[..n].reverse();
    s.n_path = n as u32;
    best
}

/// The program's rows `k0..=k1` over columns `m0..=m1` (see [`Rows`]), each in two passes.
fn fill_rows(
    s: &mut AlignScratch,
    [k0, k1, m0, m1]: [usize; 4],
    margin: f32,
    half_inv_margin: f32,
    gap: f32,
) -> (f32, (usize, usize)) {
    s.h_cur[m0..=m1].fill(0.0);
    let mut best = 0.0f32;
    let mut end = (0usize, 0usize);
    let (dlo, dhi, dok) = (&s.dlo[m0..=m1], &s.dhi[m0..=m1], &s.dok[m0..=m1]);
    for k in k0..=k1 {
        let row = &mut s.trace[k * N + m0..k * N + m1 + 1];
        let h = &mut s.h_cur[m0..=m1];
        if !s.a_ok[k].get() {
            // A claimed point is a barrier: nothing continues across it.
            h.fill(0.0);
            row.fill(CODE_ZERO);
            continue;
        }
        let phi = s.a_phi[k];
        // Each cell from the one above, without a branch (vectorises): a match where B's
        // segment is within the margin, else the cell above less the gap, else 0. A match
        // always beats the cell above (its score is at least 1/2 above it, the gap is not
        // negative), so a match cell holds its match score. The values are not NaN, so the
        // comparisons pick what `f32::max` would.
        for ((((hv, code), &lo), &hi), &ok) in
            h.iter_mut().zip(row.iter_mut()).zip(dlo).zip(dhi).zip(dok)
        {
            let up = *hv;
            let (below, above) = (lo - phi, phi - hi);
            let d = if below > above { below } else { above };
            let d = if d > 0.0 { d } else { 0.0 };
            let matched = d <= margin;
            let sv = 1.0 - d * half_inv_margin + if up > 0.0 { up } else { 0.0 };
            let v = if matched { sv } else { 0.0 };
            let skip_a = up - gap > v;
            let v = if skip_a { up - gap } else { v };
            let c = if skip_a {
                CODE_SKIP_A
            } else {
                u8::from(matched)
            } | (u8::from(matched & (up > 0.0)) << 2);
            // A claimed segment is a barrier too.
            *hv = if ok.get() { v } else { 0.0 };
            *code = if ok.get() { c } else { CODE_ZERO };
        }
        // Along the row, in order: the best match so far, and the cell to the left where it
        // is higher (skipping B costs nothing).
        let mut left = 0.0f32;
        for (i, ((hv, code), &ok)) in h.iter_mut().zip(row.iter_mut()).zip(dok).enumerate() {
            let v = *hv;
            if *code & 3 == CODE_MATCH && v > best {
                best = v;
                end = (k, m0 + i);
            }
            if !ok.get() {
                left = 0.0;
            } else if left > v {
                *hv = left;
                *code = (*code & PRED_UP) | CODE_SKIP_B;
            } else {
                left = v;
            }
        }
    }
    (best, end)
}

/// The rows `k0..=k1` and columns `m0..=m1` (DP order) of [`run`] that can hold candidate cells:
/// free samples of A within `margin` of the free segments' epipolar span, and free segments
/// within `margin` of the free samples' span. `None` when no cell is a candidate.
fn window(
    s: &AlignScratch,
    kc: usize,
    sc: usize,
    margin: f32,
) -> Option<(usize, usize, usize, usize)> {
    let slack = margin * 1e-3 + 1e-3;
    let reach = margin + slack;
    let (mut b_lo, mut b_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for m in (0..sc).filter(|&m| s.dok[m].get()) {
        b_lo = b_lo.min(s.dlo[m]);
        b_hi = b_hi.max(s.dhi[m]);
    }
    let (mut a_lo, mut a_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let (mut k0, mut k1) = (usize::MAX, 0);
    for k in (0..kc).filter(|&k| s.a_ok[k].get()) {
        let phi = s.a_phi[k];
        if phi >= b_lo - reach && phi <= b_hi + reach {
            k0 = k0.min(k);
            k1 = k;
            a_lo = a_lo.min(phi);
            a_hi = a_hi.max(phi);
        }
    }
    if k0 == usize::MAX {
        return None;
    }
    let (mut m0, mut m1) = (usize::MAX, 0);
    for m in (0..sc).filter(|&m| s.dok[m].get()) {
        if s.dhi[m] >= a_lo - reach && s.dlo[m] <= a_hi + reach {
            m0 = m0.min(m);
            m1 = m;
        }
    }
    (m0 != usize::MAX).then_some((k0, k1, m0, m1))
}

/// Aligns path `i` of A with path `j` of B in both directions and keeps the better one (its path
/// stays in the scratch for [`commit_pair`]). `None` when nothing aligns.
pub(crate) fn best_alignment(
    i: usize,
    j: usize,
    params: &MatchParams,
    margin: f64,
    ws: &mut Ws<'_>,
) -> Option<Alignment> {
    best_alignment_in(
        i,
        j,
        params,
        margin,
        &ws.s.view_a,
        &ws.s.view_b,
        &mut ws.s.align,
    )
}

/// [`best_alignment`] of the views `va` and `vb` in the scratch `s` (another core's, where the
/// round's evaluations are split, `super::rounds::evaluate_dirty`).
pub(crate) fn best_alignment_in(
    i: usize,
    j: usize,
    params: &MatchParams,
    margin: f64,
    va: &ViewData,
    vb: &ViewData,
    s: &mut AlignScratch,
) -> Option<Alignment> {
    let (avail_a, avail_b) = setup(va, vb, i, j, margin, s);
    if avail_a < params.min_match_points || avail_b == 0 {
        return None;
    }
    let mut result: Option<(f32, Alignment)> = None;
    // Two paths whose epipolar coordinate runs monotonically can only align in the direction
    // that pairs their trends; otherwise both directions are tried.
    let dirs: &[bool] = match (trend(va, i, margin), trend(vb, j, margin)) {
        (Some(ta), Some(tb)) if ta == tb => &[false],
        (Some(_), Some(_)) => &[true],
        _ => &[false, true],
    };
    for &reversed in dirs {
        let score = run(s, reversed, margin, params.gap_penalty);
        let n = s.n_path as usize;
        if n == 0 || result.is_some_and(|(b, _)| b >= score) {
            continue;
        }
        let span = usize::from(s.path_m[n - 1] - s.path_m[0]) + 1;
        let sc = s.s_count as usize;
        let seg = |m: u16| {
            if reversed {
                sc - 1 - usize::from(m)
            } else {
                usize::from(m)
            }
        };
        let (s0, s1) = (seg(s.path_m[0]), seg(s.path_m[n - 1]));
        let (lo, hi) = (s0.min(s1), s0.max(s1));
        result = Some((
            score,
            Alignment {
                matched: n,
                cov_a: n as f32 / avail_a as f32,
                cov_b: (span as f32 / avail_b as f32).min(1.0),
                reversed,
                span,
                a_range: [
                    s.a_idx[usize::from(s.path_k[0])],
                    s.a_idx[usize::from(s.path_k[n - 1])],
                ],
                b_range: [s.b_idx[lo], s.b_idx[hi + 1]],
            },
        ));
        s.best_k[..n].copy_from_slice(&s.path_k[..n]);
        s.best_m[..n].copy_from_slice(&s.path_m[..n]);
        s.n_best = n as u32;
    }
    result.map(|(_, a)| a)
}

/// The direction of path `i`'s epipolar coordinate (`true` increasing) when it is monotone within
/// `margin`, `None` otherwise.
fn trend(v: &ViewData, i: usize, margin: f64) -> Option<bool> {
    let r = v.range(i);
    let (first, last) = (v.phi[r.start], v.phi[r.end - 1]);
    let [lo, hi] = v.phi_range[i];
    let net = last - first;
    // Monotone: the whole range is spanned by the net change, up to the tolerance at each end.
    if net.abs() > 2.0 * margin && hi - lo <= net.abs() + margin {
        Some(net > 0.0)
    } else {
        None
    }
}

/// Position on path B (absolute indices `seg..=seg+1`) at fraction `t` of the segment, and its arc.
fn on_segment(vb: &ViewData, seg: usize, t: f64) -> ([f32; 2], f32) {
    let (p, q) = (vb.pts[seg], vb.pts[seg + 1]);
    let t = t as f32;
    let pos = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
    let arc = vb.arc[seg] + t * (vb.arc[seg + 1] - vb.arc[seg]);
    (pos, arc)
}

/// The sub-pixel intersection of the epipolar coordinate `phi` with B's full-resolution segments
/// `p0..p1` (absolute), taking the first crossing beyond `prev` in the pair's direction; the
/// nearest vertex when no segment crosses. Returns (segment, fraction).
fn intersect(
    vb: &ViewData,
    p0: usize,
    p1: usize,
    phi: f64,
    reversed: bool,
    prev: f32,
) -> (usize, f64) {
    let n = p1 - p0;
    let mut fallback: Option<(usize, f64)> = None;
    for step in 0..n {
        let p = if reversed { p1 - 1 - step } else { p0 + step };
        let (f0, f1) = (vb.phi[p], vb.phi[p + 1]);
        if (f0 - phi) * (f1 - phi) <= 0.0 && f0 != f1 {
            let t = ((phi - f0) / (f1 - f0)).clamp(0.0, 1.0);
            let (_, arc) = on_segment(vb, p, t);
            let beyond = if reversed { arc < prev } else { arc > prev };
            if beyond {
                return (p, t);
            }
            fallback.get_or_insert((p, t));
        }
    }
    if let Some(f) = fallback {
        return f;
    }
    // No crossing: the vertex with the closest φ (within the tolerance band by construction).
    let mut best = (p0, 0.0, f64::INFINITY);
    for p in p0..=p1 {
        let d = (vb.phi[p] - phi).abs();
        if d < best.2 {
            best = if p < p1 { (p, 0.0, d) } else { (p - 1, 1.0, d) };
        }
    }
    (best.0, best.1)
}

/// Refines the alignment kept by [`best_alignment`] for pair `(i, j)` into correspondences,
/// filters them (order, re-projection, attachment) and appends the pair to `out`. Returns whether
/// the pair was kept.
#[allow(clippy::too_many_arguments)]
pub(crate) fn commit_pair(
    ctx: &Ctx<'_>,
    i: usize,
    j: usize,
    cost: f32,
    attach: bool,
    ws: &mut Ws<'_>,
    out: &mut Matches,
    stats: &mut MatchStats,
) -> Result<bool, MatchError> {
    let (epi, params, margin) = (ctx.epi, ctx.params, ctx.margin);
    let Some(al) = best_alignment(i, j, params, margin, ws) else {
        ws.s.pair_valid[i][j] = Flag::NO;
        return Ok(false);
    };
    let rev = al.reversed;
    let n = refine(i, rev, margin, ws);
    interpolate_ambiguous(i, n, params.ambiguity_sin, ws);
    // Order, re-projection; survivors go straight to `out`.
    let first = out.n_corr as usize;
    // Overlap passes share points, so the correspondences can outnumber the points of A.
    if first + n > MAX_MATCHES {
        return Err(MatchError::CapacityExceeded);
    }
    let mut kept = 0usize;
    let mut last_s = if rev {
        f32::INFINITY
    } else {
        f32::NEG_INFINITY
    };
    let (mut seg_lo, mut seg_hi) = (usize::MAX, 0usize);
    let (mut a_lo, mut a_hi) = (usize::MAX, 0usize);
    let start_a = ws.s.view_a.range(i).start;
    for q in 0..n {
        let c = ws.tmp[q];
        let ordered = if rev { c.s_b < last_s } else { c.s_b > last_s };
        if !ordered || (!ctx.shared && claimed(out, j, c.s_b)) {
            stats.rejected_order += 1;
            continue;
        }
        let t = match midpoint(epi, params, c.pa, c.pb) {
            Ok(t) if t.reproj_px[0].max(t.reproj_px[1]) <= f64::from(params.max_reproj_px) => t,
            _ => {
                stats.rejected_reproj += 1;
                continue;
            }
        };
        last_s = c.s_b;
        let idx = first + kept;
        out.corr[idx] = Correspondence {
            epipolar_px: epi.distance_px(c.pa, c.pb) as f32,
            reproj_px: t.reproj_px[0].max(t.reproj_px[1]) as f32,
            ..c
        };
        ws.s.x3[idx] = point_f32(&t);
        kept += 1;
        let seg = ws.s.tmp_seg[q] as usize;
        seg_lo = seg_lo.min(seg);
        seg_hi = seg_hi.max(seg);
        let ia = start_a + c.index_a as usize;
        a_lo = a_lo.min(ia);
        a_hi = a_hi.max(ia);
    }
    if kept < params.min_match_points {
        ws.s.pair_valid[i][j] = Flag::NO;
        return Ok(false);
    }
    if attach && !attached(ws, out, epi, first, kept, params) {
        stats.rejected_unattached += 1;
        ws.s.pair_valid[i][j] = Flag::NO;
        ws.s.pair_deferred[i][j] = Flag::YES;
        return Ok(false);
    }
    let np = out.n_pairs as usize;
    if np >= MAX_MATCHED_BRANCHES {
        return Err(MatchError::CapacityExceeded);
    }
    for q in 0..kept {
        stats.interpolated += u32::from(out.corr[first + q].interpolated);
    }
    out.pairs[np] = MatchedPair {
        path_a: i as u16,
        path_b: j as u16,
        reversed: rev,
        round: ctx.round as u8,
        shared: ctx.shared,
        cost,
        first: first as u32,
        len: kept as u32,
    };
    out.n_pairs += 1;
    out.n_corr += kept as u32;
    ws.s.view_a.used[a_lo..=a_hi].fill(Flag::YES);
    ws.s.view_b.used[seg_lo..=seg_hi].fill(Flag::YES);
    Ok(true)
}

/// Midpoint triangulation of a correspondence's two pixels, with the matching's parameters.
fn midpoint(
    epi: &Epipolar,
    params: &MatchParams,
    pa: [f32; 2],
    pb: [f32; 2],
) -> Result<Triangulated, GeometryError> {
    let pa = Point2::new(f64::from(pa[0]), f64::from(pa[1]));
    let pb = Point2::new(f64::from(pb[0]), f64::from(pb[1]));
    triangulate_midpoint_with(&params.triangulate, &epi.cams[0], &epi.cams[1], &pa, &pb)
}

/// A triangulated point as `ws.s.x3` keeps it.
fn point_f32(t: &Triangulated) -> [f32; 3] {
    [t.point.x as f32, t.point.y as f32, t.point.z as f32]
}

/// Fills `ws.s.x3` with the midpoint triangulation of every correspondence of `out` (the points
/// [`attached`] compares against), for an `out` that was copied back from an earlier search
/// while `x3` holds a later one's. Each triangulation succeeded when its pair was committed.
pub(crate) fn retriangulate(epi: &Epipolar, params: &MatchParams, ws: &mut Ws<'_>, out: &Matches) {
    for (x, c) in ws.s.x3.iter_mut().zip(out.all()) {
        if let Ok(t) = midpoint(epi, params, c.pa, c.pb) {
            *x = point_f32(&t);
        }
    }
}

/// Turns the kept alignment path into raw correspondences in `ws.tmp`; returns their number.
fn refine(i: usize, rev: bool, margin: f64, ws: &mut Ws<'_>) -> usize {
    let (va, vb, s) = (&ws.s.view_a, &ws.s.view_b, &ws.s.align);
    let sc = s.s_count as usize;
    let start_a = va.range(i).start;
    let mut prev = if rev {
        f32::INFINITY
    } else {
        f32::NEG_INFINITY
    };
    let n = s.n_best as usize;
    for q in 0..n {
        let k = usize::from(s.best_k[q]);
        let m = usize::from(s.best_m[q]);
        let seg = if rev { sc - 1 - m } else { m };
        let ia = s.a_idx[k] as usize;
        let phi = va.phi[ia];
        let (p0, p1) = (s.b_idx[seg] as usize, s.b_idx[seg + 1] as usize);
        let (p, t) = intersect(vb, p0, p1, phi, rev, prev);
        let (pb, arc) = on_segment(vb, p, t);
        prev = arc;
        let sin_b = vb.sin[p] + (t as f32) * (vb.sin[p + 1] - vb.sin[p]);
        let w = weight(s, phi, k, seg, margin).unwrap_or(0.5);
        ws.tmp[q] = Correspondence {
            index_a: (ia - start_a) as u32,
            pa: va.pts[ia],
            pb,
            s_b: arc,
            epipolar_px: 0.0,
            reproj_px: 0.0,
            confidence: w,
            interpolated: false,
        };
        ws.s.tmp_seg[q] = p as u32;
        ws.s.tmp_cond[q] = va.sin[ia].min(sin_b);
    }
    n
}

/// Interpolates along B, by A's arc length, the correspondences whose intersection is
/// ill-conditioned and that lie between two well-conditioned ones; lowers their confidence.
fn interpolate_ambiguous(i: usize, n: usize, min_sin: f32, ws: &mut Ws<'_>) {
    let (va, vb) = (&ws.s.view_a, &ws.s.view_b);
    let start_a = va.range(i).start;
    let arc_a = |c: &Correspondence| va.arc[start_a + c.index_a as usize];
    let mut q = 0;
    while q < n {
        if ws.s.tmp_cond[q] >= min_sin {
            q += 1;
            continue;
        }
        let r0 = q;
        while q < n && ws.s.tmp_cond[q] < min_sin {
            q += 1;
        }
        let r1 = q; // the first well-conditioned one after the run, or n
        for r in r0..r1 {
            let scale = (ws.s.tmp_cond[r] / min_sin).max(0.1);
            ws.tmp[r].confidence *= scale;
        }
        if r0 == 0 || r1 == n {
            continue;
        }
        let (c0, c1) = (ws.tmp[r0 - 1], ws.tmp[r1]);
        let (a0, a1) = (arc_a(&c0), arc_a(&c1));
        let (seg0, seg1) = (ws.s.tmp_seg[r0 - 1] as usize, ws.s.tmp_seg[r1] as usize);
        let (sl, sh) = (seg0.min(seg1), seg0.max(seg1));
        for r in r0..r1 {
            let frac = if a1 > a0 {
                ((arc_a(&ws.tmp[r]) - a0) / (a1 - a0)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let target = c0.s_b + frac * (c1.s_b - c0.s_b);
            // The segment of B holding arc `target`, between the neighbours' segments.
            let mut seg = sl;
            while seg < sh && vb.arc[seg + 1] < target {
                seg += 1;
            }
            let len = vb.arc[seg + 1] - vb.arc[seg];
            let t = if len > 0.0 {
                ((target - vb.arc[seg]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (pb, arc) = on_segment(vb, seg, f64::from(t));
            let c = &mut ws.tmp[r];
            c.pb = pb;
            c.s_b = arc;
            c.interpolated = true;
            ws.s.tmp_seg[r] = seg as u32;
        }
    }
}

/// `true` when arc `s` of B path `j` lies within (or at an end of) the B arc of a kept pair.
fn claimed(out: &Matches, j: usize, s: f32) -> bool {
    out.pairs().iter().any(|p| {
        if usize::from(p.path_b) != j || p.len == 0 {
            return false;
        }
        let (f, l) = (p.first as usize, (p.first + p.len - 1) as usize);
        let (s0, s1) = (out.corr[f].s_b, out.corr[l].s_b);
        s >= s0.min(s1) && s <= s0.max(s1)
    })
}

/// `true` when the first or last new correspondence continues an older one: within `join_px`
/// of it in both views, and within `join_mm` plus 1.5 times the larger pixel gap (in millimetres
/// at the point's depth) of it in 3D. A pair that images the wrong vessel triangulates at the
/// wrong depth along A's rays, so it misses its neighbours in 3D even where it touches them in 2D.
fn attached(
    ws: &Ws<'_>,
    out: &Matches,
    epi: &Epipolar,
    first: usize,
    kept: usize,
    p: &MatchParams,
) -> bool {
    let px2 = p.join_px * p.join_px;
    let d2 =
        |x: [f32; 2], y: [f32; 2]| (x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]);
    let mut attached = false;
    for end in [first, first + kept - 1] {
        let x = ws.s.x3[end];
        let c = &out.corr[end];
        let xp = nalgebra::Point3::new(f64::from(x[0]), f64::from(x[1]), f64::from(x[2]));
        let mm_per_px =
            |cam: &crate::geometry::Camera| (cam.to_camera(&xp).z / cam.k()[(0, 0)]) as f32;
        let (sa, sb) = (mm_per_px(&epi.cams[0]), mm_per_px(&epi.cams[1]));
        let (mut near, mut joined) = (false, false);
        for (q, o) in ws.s.x3[..first].iter().zip(&out.corr[..first]) {
            let (da2, db2) = (d2(c.pa, o.pa), d2(c.pb, o.pb));
            if da2 > px2 || db2 > px2 {
                continue;
            }
            near = true;
            let gap = (libm::sqrtf(da2) * sa).max(libm::sqrtf(db2) * sb);
            let allowed = p.join_mm + 1.5 * gap;
            let d = [x[0] - q[0], x[1] - q[1], x[2] - q[2]];
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= allowed * allowed {
                joined = true;
                break;
            }
        }
        // An end that meets matched vessels in both views but not in 3D contradicts them.
        if near && !joined {
            return false;
        }
        attached |= joined;
    }
    attached
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The program's rows cell by cell, each cell's step to the left taken with it (the order
    /// before the rows were split in two passes): what [`fill_rows`] must give, bit for bit.
    fn rows_cell_by_cell(
        s: &mut AlignScratch,
        [k0, k1, m0, m1]: [usize; 4],
        margin: f32,
        half_inv_margin: f32,
        gap: f32,
    ) -> (f32, (usize, usize)) {
        s.h_cur[m0..=m1].fill(0.0);
        let mut best = 0.0f32;
        let mut end = (0usize, 0usize);
        for k in k0..=k1 {
            let row = &mut s.trace[k * N + m0..k * N + m1 + 1];
            let h = &mut s.h_cur[m0..=m1];
            if !s.a_ok[k].get() {
                h.fill(0.0);
                row.fill(CODE_ZERO);
                continue;
            }
            let phi = s.a_phi[k];
            let mut left = 0.0f32;
            for (i, m) in (m0..=m1).enumerate() {
                let up = h[i];
                if !s.dok[m].get() {
                    h[i] = 0.0;
                    row[i] = CODE_ZERO;
                    left = 0.0;
                    continue;
                }
                let d = (s.dlo[m] - phi).max(phi - s.dhi[m]).max(0.0);
                let (mut hv, mut code) = (0.0f32, CODE_ZERO);
                let mut pred = 0u8;
                if d <= margin {
                    let sv = 1.0 - d * half_inv_margin + up.max(0.0);
                    if up > 0.0 {
                        pred = PRED_UP;
                    }
                    if sv > best {
                        best = sv;
                        end = (k, m);
                    }
                    hv = sv;
                    code = CODE_MATCH;
                }
                if up - gap > hv {
                    hv = up - gap;
                    code = CODE_SKIP_A;
                }
                if left > hv {
                    hv = left;
                    code = CODE_SKIP_B;
                }
                row[i] = code | pred;
                h[i] = hv;
                left = hv;
            }
        }
        (best, end)
    }

    /// [`setup`] point by point, each range one chain (the form before the stride-1 segments
    /// and the ranges in lanes; every segment by [`segment_range`], which `setup` keeps for
    /// strides above 1): what it must give, bit for bit.
    fn setup_point_by_point(
        va: &ViewData,
        vb: &ViewData,
        i: usize,
        j: usize,
        margin: f64,
        s: &mut AlignScratch,
    ) -> (usize, usize) {
        sample_pair(va, vb, i, j, s);
        let mut avail_a = 0;
        let (mut a_lo, mut a_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..s.k_count as usize {
            let idx = s.a_idx[k] as usize;
            let ok = !va.used[idx].get();
            s.a_ok[k] = Flag::from(ok);
            s.a_phi[k] = va.phi[idx] as f32;
            avail_a += usize::from(ok);
            if ok {
                a_lo = a_lo.min(va.phi[idx]);
                a_hi = a_hi.max(va.phi[idx]);
            }
        }
        let mut avail_b = 0;
        let (mut b_lo, mut b_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for m in 0..s.s_count as usize {
            let (lo, hi, ok) = segment_range(vb, s.b_idx[m] as usize, s.b_idx[m + 1] as usize);
            s.seg_lo[m] = lo;
            s.seg_hi[m] = hi;
            s.seg_ok[m] = Flag::from(ok);
            avail_b += usize::from(ok);
            if ok {
                b_lo = b_lo.min(lo);
                b_hi = b_hi.max(hi);
            }
        }
        // Free parts whose epipolar bands do not meet cannot align: skip the dynamic program.
        if a_lo > b_hi + margin || b_lo > a_hi + margin {
            return (0, 0);
        }
        (avail_a, avail_b)
    }

    /// A view holding one path of `phi` (claimed where `used`) starting at `start`.
    fn one_path_view(start: usize, phi: &[(f64, bool)]) -> Box<ViewData> {
        let mut v = Box::new(ViewData::new());
        v.start[0] = start as u32;
        v.len[0] = phi.len() as u32;
        for (k, &(f, u)) in phi.iter().enumerate() {
            v.phi[start + k] = f;
            v.used[start + k] = Flag::from(u);
        }
        v
    }

    proptest! {
        /// The sampling and the free ranges are those of the point-by-point form, bit for bit,
        /// with every point sampled (paths up to 255 points) and with a stride.
        #[test]
        fn setup_gives_the_point_by_point_samples(
            a in proptest::collection::vec((-3.0f64..3.0, proptest::bool::weighted(0.2)), 1..600),
            b in proptest::collection::vec((-3.0f64..3.0, proptest::bool::weighted(0.2)), 1..600),
            (start_a, start_b) in (0usize..40, 0usize..40),
            margin in 0.01f64..2.0,
        ) {
            let (va, vb) = (one_path_view(start_a, &a), one_path_view(start_b, &b));
            let mut got = Box::new(AlignScratch::new());
            let mut want = Box::new(AlignScratch::new());
            let counts = setup(&va, &vb, 0, 0, margin, &mut got);
            prop_assert_eq!(counts, setup_point_by_point(&va, &vb, 0, 0, margin, &mut want));
            prop_assert_eq!(bytemuck::bytes_of(&*got), bytemuck::bytes_of(&*want));
        }
    }

    proptest! {
        /// The windowed program gives the score and alignment of the program over every cell,
        /// bit for bit, and so does the program cell by cell (its trace and last row too).
        #[test]
        fn the_window_gives_the_full_programs_alignment(
            a0 in -60.0f32..60.0,
            a in proptest::collection::vec((-0.6f32..2.0, proptest::bool::weighted(0.9)), 1..200),
            b0 in -60.0f64..60.0,
            b in proptest::collection::vec((-0.6f64..2.0, proptest::bool::weighted(0.9)), 1..200),
            reversed in any::<bool>(),
            margin in 0.5f64..4.0,
            gap in 0.0f32..1.0,
        ) {
            // Two paths' epipolar coordinates (mostly rising, with turns back), partly
            // overlapping or not at all, with claimed points in both.
            let mut s = Box::new(AlignScratch::new());
            s.k_count = a.len() as u32;
            let mut phi = a0;
            for (k, &(step, ok)) in a.iter().enumerate() {
                phi += step;
                s.a_phi[k] = phi;
                s.a_ok[k] = Flag::from(ok);
            }
            s.s_count = b.len() as u32;
            let mut q = b0;
            for (m, &(step, ok)) in b.iter().enumerate() {
                s.seg_lo[m] = q.min(q + step);
                s.seg_hi[m] = q.max(q + step);
                s.seg_ok[m] = Flag::from(ok);
                q += step;
            }
            let mut full = s.clone();
            let mut cells = s.clone();
            let windowed = run(&mut s, reversed, margin, gap);
            let every_cell: Cells = |_, kc, sc, _| Some((0, kc - 1, 0, sc - 1));
            let reference = run_over(&mut full, reversed, margin, gap, every_cell, fill_rows);
            prop_assert_eq!(windowed.to_bits(), reference.to_bits());
            let n = full.n_path as usize;
            prop_assert_eq!(s.n_path as usize, n);
            prop_assert_eq!(&s.path_k[..n], &full.path_k[..n]);
            prop_assert_eq!(&s.path_m[..n], &full.path_m[..n]);
            let by_cell = run_over(&mut cells, reversed, margin, gap, every_cell, rows_cell_by_cell);
            prop_assert_eq!(by_cell.to_bits(), reference.to_bits());
            prop_assert_eq!(cells.n_path as usize, n);
            prop_assert_eq!(&cells.path_k[..n], &full.path_k[..n]);
            prop_assert_eq!(&cells.path_m[..n], &full.path_m[..n]);
            prop_assert_eq!(&cells.trace[..], &full.trace[..]);
            prop_assert_eq!(&cells.h_cur[..], &full.h_cur[..]);
        }
    }
}
