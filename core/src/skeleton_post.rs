//! The steps of [`super::skeletonize`] around thinning: hole filling before it; clean-up,
//! pruning and removal of short pieces after it. After thinning every step visits only the
//! skeleton's pixels (a list built once), never the whole frame again. Each step leaves the
//! workspace's `mark` bytes all zero.

use super::thin::{next_bit, words};
use super::{code, step, REDUNDANT};

/// Fills 4-connected background regions of at most `max_area` pixels that do not touch the
/// border, in `s` and its bit rows. Returns (holes, pixels).
///
/// A pixel of such a hole lies in a row run of background of at most `max_area` pixels bounded
/// by foreground on both sides, so the row runs give the candidates (listed in `cands`, marked
/// in `mark`) and a breadth-first fill (`queue`) from each candidate is abandoned as soon as it
/// reaches a background pixel that is not one. `mark` is all zero on entry and on return. Work:
/// the runs of each row, then a few visits per candidate.
pub(super) fn fill_holes<const W: usize, const H: usize>(
    s: &mut [bool],
    bits: &mut [u32],
    max_area: usize,
    mark: &mut [u8],
    cands: &mut [u32],
    queue: &mut [u32],
) -> (u32, u32) {
    const CANDIDATE: u8 = 1;
    const DONE: u8 = 2;
    const OPEN: u8 = 3;
    let wr = words(W);
    let mut nc = 0usize;
    for y in 1..H.saturating_sub(1) {
        let row = &bits[y * wr..(y + 1) * wr];
        let mut x = next_bit(row, 0, W, false);
        while x < W {
            let end = next_bit(row, x, W, true);
            if x > 0 && end < W && end - x <= max_area {
                let run = y * W + x..y * W + end;
                mark[run.clone()].fill(CANDIDATE);
                for (slot, i) in cands[nc..nc + run.len()].iter_mut().zip(run.clone()) {
                    *slot = i as u32;
                }
                nc += run.len();
            }
            x = next_bit(row, end, W, false);
        }
    }
    let (mut holes, mut pixels) = (0u32, 0u32);
    for &first in &cands[..nc] {
        let first = first as usize;
        if mark[first] != CANDIDATE {
            continue;
        }
        mark[first] = DONE;
        queue[0] = first as u32;
        let (mut head, mut tail, mut open) = (0usize, 1usize, false);
        while head < tail && !open {
            let i = queue[head] as usize;
            head += 1;
            // Candidates are never in the first or last row or column.
            for j in [i - 1, i + 1, i - W, i + W] {
                if s[j] || mark[j] == DONE {
                    continue;
                }
                if mark[j] != CANDIDATE || tail >= max_area {
                    // An open region (or one too large): none of its pixels is a hole.
                    open = true;
                    break;
                }
                mark[j] = DONE;
                queue[tail] = j as u32;
                tail += 1;
            }
        }
        if open {
            for &q in &queue[..tail] {
                mark[q as usize] = OPEN;
            }
        } else {
            holes += 1;
            pixels += tail as u32;
            for &q in &queue[..tail] {
                let q = q as usize;
                s[q] = true;
                let (x, y) = (q % W, q / W);
                bits[y * wr + x / 32] |= 1 << (x % 32);
            }
        }
    }
    for &c in &cands[..nc] {
        mark[c as usize] = 0;
    }
    (holes, pixels)
}

/// Deletes redundant pixels (simple, at least two neighbours) among the listed skeleton pixels,
/// in list order, until none is left or `max_passes` passes were made.
pub(super) fn cleanup<const W: usize, const H: usize>(
    s: &mut [bool],
    pixels: &[u32],
    max_passes: u32,
) {
    for _ in 0..max_passes {
        let mut changed = false;
        for &p in pixels {
            let i = p as usize;
            if s[i] && REDUNDANT[code::<W, H>(s, i) as usize] {
                s[i] = false;
                changed = true;
            }
        }
        if !changed {
            return;
        }
    }
}

/// Length (pixels, the junction excluded) of the spur that starts at end point `e`, if it reaches
/// a junction within fewer than `max_len` pixels.
pub(super) fn trace_spur<const W: usize, const H: usize>(
    s: &[bool],
    e: usize,
    max_len: usize,
) -> Option<usize> {
    let c = code::<W, H>(s, e);
    if c.count_ones() != 1 {
        return None;
    }
    let mut prev = e;
    let mut cur = step::<W>(e, c.trailing_zeros() as usize);
    let mut len = 1usize;
    while len < max_len {
        let c = code::<W, H>(s, cur);
        match c.count_ones() {
            0 | 1 => return None,
            2 => {}
            _ => return Some(len),
        }
        len += 1;
        let mut next = cur;
        for k in 0..8 {
            if c & (1 << k) != 0 {
                let j = step::<W>(cur, k);
                if j != prev {
                    next = j;
                }
            }
        }
        prev = cur;
        cur = next;
    }
    None
}

/// Deletes the spur that starts at end point `e` (end points one after the other, at most
/// `max_len` pixels) and then the redundant pixels it leaves at its junction.
fn remove_spur<const W: usize, const H: usize>(s: &mut [bool], e: usize, max_len: usize) {
    let mut cur = e;
    let mut last = None;
    for _ in 0..max_len {
        let c = code::<W, H>(s, cur);
        if c.count_ones() != 1 {
            break;
        }
        s[cur] = false;
        last = Some(cur);
        cur = step::<W>(cur, c.trailing_zeros() as usize);
    }
    if let Some(l) = last {
        let c = code::<W, H>(s, l);
        for k in 0..8 {
            if c & (1 << k) != 0 {
                let j = step::<W>(l, k);
                if REDUNDANT[code::<W, H>(s, j) as usize] {
                    s[j] = false;
                }
            }
        }
    }
}

/// Prunes spurs shorter than `spur_len` among the listed skeleton pixels, round after round.
/// Returns (rounds, capped, removed).
pub(super) fn prune<const W: usize, const H: usize>(
    s: &mut [bool],
    pixels: &[u32],
    spur_len: usize,
    max_rounds: u32,
    ends: &mut [u32],
    lens: &mut [u32],
) -> (u32, bool, u32) {
    let mut removed = 0u32;
    for round in 1..=max_rounds {
        let mut n = 0usize;
        let (mut shortest, mut longest) = (usize::MAX, 0usize);
        for &p in pixels {
            let i = p as usize;
            if s[i] {
                if let Some(len) = trace_spur::<W, H>(s, i, spur_len) {
                    ends[n] = p;
                    lens[n] = len as u32;
                    n += 1;
                    shortest = shortest.min(len);
                    longest = longest.max(len);
                }
            }
        }
        let mut this_round = 0u32;
        // Shortest first; a spur is re-traced because earlier removals may have merged it into a
        // longer branch.
        for len in shortest..=longest {
            for k in 0..n {
                if lens[k] as usize != len {
                    continue;
                }
                let e = ends[k] as usize;
                if s[e] && trace_spur::<W, H>(s, e, spur_len).is_some() {
                    remove_spur::<W, H>(s, e, spur_len);
                    this_round += 1;
                }
            }
        }
        removed += this_round;
        if this_round == 0 {
            return (round, false, removed);
        }
    }
    (max_rounds, true, removed)
}

/// Removes 8-connected components of fewer than `min_len` pixels among the listed skeleton
/// pixels. Returns how many.
pub(super) fn remove_short<const W: usize, const H: usize>(
    s: &mut [bool],
    pixels: &[u32],
    min_len: usize,
    mark: &mut [u8],
    queue: &mut [u32],
) -> u32 {
    let mut removed = 0u32;
    for &p in pixels {
        let start = p as usize;
        if !s[start] || mark[start] != 0 {
            continue;
        }
        mark[start] = 1;
        queue[0] = p;
        let (mut head, mut tail) = (0usize, 1usize);
        while head < tail {
            let i = queue[head] as usize;
            head += 1;
            let c = code::<W, H>(s, i);
            for k in 0..8 {
                if c & (1 << k) != 0 {
                    let j = step::<W>(i, k);
                    if mark[j] == 0 {
                        mark[j] = 1;
                        queue[tail] = j as u32;
                        tail += 1;
                    }
                }
            }
        }
        if tail < min_len {
            removed += 1;
            for &q in &queue[..tail] {
                s[q as usize] = false;
            }
        }
    }
    for &p in pixels {
        mark[p as usize] = 0;
    }
    removed
}
