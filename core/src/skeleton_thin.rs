//! Bit-parallel, topology-preserving Zhang–Suen thinning.
//!
//! The mask is packed into rows of 32-pixel words (bit `b` of word `k` is column `32·k + b`).
//! A sub-iteration evaluates Zhang–Suen's deletion conditions for 32 pixels at once with bitwise
//! logic on the eight neighbour planes (counts and transitions are bit-sliced), which gives the
//! candidates of the sub-iteration from the image as it was when the sub-iteration started. The
//! candidates are then deleted one by one in raster order, each only if it is still a simple point
//! (and, for one that had two neighbours, not an end point) in the current image, so the topology
//! is kept. A row is evaluated again only if it or a neighbouring row changed during the last two
//! sub-iterations; otherwise its result could not differ from the last one of the same kind.

use super::{code, SIMPLE};

/// Words per packed row of a `w`-pixel-wide image.
pub(super) const fn words(w: usize) -> usize {
    w.div_ceil(32)
}

/// Packs the bool mask `s` into bit rows `bits` (`H · words(W)` words).
pub(super) fn pack<const W: usize, const H: usize>(s: &[bool], bits: &mut [u32]) {
    let wr = words(W);
    for y in 0..H {
        let row = &s[y * W..(y + 1) * W];
        for (k, chunk) in row.chunks(32).enumerate() {
            let mut v = 0u32;
            let mut eights = chunk.chunks_exact(8);
            for (j, c) in eights.by_ref().enumerate() {
                // Eight 0/1 bytes gathered into eight bits by one multiplication.
                let x = u64::from_le_bytes([
                    c[0] as u8, c[1] as u8, c[2] as u8, c[3] as u8, c[4] as u8, c[5] as u8,
                    c[6] as u8, c[7] as u8,
                ]);
                v |= ((x.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32) << (8 * j);
            }
            let done = chunk.len() / 8 * 8;
            for (b, &p) in eights.remainder().iter().enumerate() {
                v |= u32::from(p) << (done + b);
            }
            bits[y * wr + k] = v;
        }
    }
}

/// Calls `f(index)` for every set pixel of the bit rows, in raster order.
pub(super) fn for_each_set<const W: usize, const H: usize>(bits: &[u32], mut f: impl FnMut(usize)) {
    let wr = words(W);
    for y in 0..H {
        for k in 0..wr {
            let mut v = bits[y * wr + k];
            while v != 0 {
                let b = v.trailing_zeros() as usize;
                v &= v - 1;
                f(y * W + 32 * k + b);
            }
        }
    }
}

/// Word `k` of `row` and its east and west neighbour planes (pixel `x ± 1` at bit `x`); a row
/// outside the image (`None`) is background.
#[inline(always)]
fn planes(row: Option<&[u32]>, k: usize) -> (u32, u32, u32) {
    let Some(row) = row else {
        return (0, 0, 0);
    };
    let c = row[k];
    let next = if k + 1 < row.len() {
        row[k + 1] << 31
    } else {
        0
    };
    let prev = if k > 0 { row[k - 1] >> 31 } else { 0 };
    (c, (c >> 1) | next, (c << 1) | prev)
}

/// Zhang–Suen candidates of word `k` of row `cur`: (candidates, candidates with exactly two
/// neighbours).
#[inline(always)]
pub(super) fn candidates(
    up: Option<&[u32]>,
    cur: &[u32],
    dn: Option<&[u32]>,
    k: usize,
    pass: usize,
) -> (u32, u32) {
    let (n, ne, nw) = planes(up, k);
    let (c, e, w) = planes(Some(cur), k);
    let (s, se, sw) = planes(dn, k);
    let ring = [n, ne, e, se, s, sw, w, nw];
    // Bit-sliced "at least 1/2/3 neighbours", "at least 2 background neighbours" and "exactly
    // one 0→1 transition around the pixel".
    let (mut c1, mut c2, mut c3, mut z1, mut z2, mut t1, mut t2) = (0u32, 0, 0, 0, 0, 0, 0);
    for i in 0..8 {
        let p = ring[i];
        c3 |= c2 & p;
        c2 |= c1 & p;
        c1 |= p;
        z2 |= z1 & !p;
        z1 |= !p;
        let t = !p & ring[(i + 1) % 8];
        t2 |= t1 & t;
        t1 |= t;
    }
    // Pass 0: N·E·S = 0 and E·S·W = 0 (south-east border); pass 1: N·E·W = 0 and N·S·W = 0.
    let dir = if pass == 0 {
        !(e & s & (n | w))
    } else {
        !(n & w & (e | s))
    };
    let cand = c & c2 & z2 & t1 & !t2 & dir;
    (cand, cand & !c3)
}

/// Thins `s` in place (its bit rows in `bits`, kept in step). `cand` and `tips` hold one word per
/// packed word; `rows` holds one change-history byte per row (left zeroed). Returns (iterations,
/// capped).
pub(super) fn thin<const W: usize, const H: usize>(
    s: &mut [bool],
    bits: &mut [u32],
    cand: &mut [u32],
    tips: &mut [u32],
    rows: &mut [u8],
    max_iter: u32,
) -> (u32, bool) {
    const CHANGED_NOW: u8 = 4;
    const HAS_CANDIDATES: u8 = 8;
    let wr = words(W);
    // History bits: 1 = changed in the last sub-iteration, 2 = in the one before; every row is
    // evaluated in the first two sub-iterations.
    rows[..H].fill(3);
    // Rows that hold foreground; thinning never adds any.
    let Some(y0) = (0..H).find(|&y| bits[y * wr..(y + 1) * wr].iter().any(|&v| v != 0)) else {
        return (1, false);
    };
    let y1 = (y0..H)
        .rev()
        .find(|&y| bits[y * wr..(y + 1) * wr].iter().any(|&v| v != 0))
        .unwrap_or(y0);
    for iter in 1..=max_iter {
        let mut deleted = 0usize;
        for pass in 0..2 {
            for y in y0..=y1 {
                let above = if y > 0 { rows[y - 1] } else { 0 };
                let below = if y + 1 < H { rows[y + 1] } else { 0 };
                let active = rows[y] | above | below;
                let out = y * wr..(y + 1) * wr;
                if active & 3 == 0 {
                    cand[out].fill(0);
                    rows[y] &= !HAS_CANDIDATES;
                    continue;
                }
                let cur = &bits[y * wr..(y + 1) * wr];
                let up = (y > 0).then(|| &bits[(y - 1) * wr..y * wr]);
                let dn = (y + 1 < H).then(|| &bits[(y + 1) * wr..(y + 2) * wr]);
                let mut any = 0u32;
                for k in 0..wr {
                    let (c, t) = if cur[k] == 0 {
                        (0, 0)
                    } else {
                        candidates(up, cur, dn, k, pass)
                    };
                    cand[y * wr + k] = c;
                    tips[y * wr + k] = t;
                    any |= c;
                }
                if any != 0 {
                    rows[y] |= HAS_CANDIDATES;
                } else {
                    rows[y] &= !HAS_CANDIDATES;
                }
            }
            for y in y0..=y1 {
                if rows[y] & HAS_CANDIDATES == 0 {
                    continue;
                }
                for k in 0..wr {
                    let mut v = cand[y * wr + k];
                    let t = tips[y * wr + k];
                    while v != 0 {
                        let b = v.trailing_zeros();
                        v &= v - 1;
                        let i = y * W + 32 * k + b as usize;
                        let c = code::<W, H>(s, i);
                        let tip = t & (1 << b) != 0;
                        if !SIMPLE[c as usize] || (tip && c.count_ones() < 2) {
                            continue;
                        }
                        s[i] = false;
                        bits[y * wr + k] &= !(1 << b);
                        rows[y] |= CHANGED_NOW;
                        deleted += 1;
                    }
                }
            }
            for r in rows[y0..=y1].iter_mut() {
                *r = ((*r << 1) & 2) | (*r >> 2 & 1);
            }
        }
        if deleted == 0 {
            rows[..H].fill(0);
            return (iter, false);
        }
    }
    rows[..H].fill(0);
    (max_iter, true)
}

/// The first column at or after `x` whose bit in `row` equals `set` (`w` if none).
pub(super) fn next_bit(row: &[u32], x: usize, w: usize, set: bool) -> usize {
    if x >= w {
        return w;
    }
    let flip = if set { 0 } else { u32::MAX };
    let mut k = x / 32;
    let mut v = (row[k] ^ flip) & (u32::MAX << (x % 32));
    while v == 0 {
        k += 1;
        if k >= row.len() {
            return w;
        }
        v = row[k] ^ flip;
    }
    (32 * k + v.trailing_zeros() as usize).min(w)
}
