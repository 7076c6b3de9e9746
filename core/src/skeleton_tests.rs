use super::*;
use crate::components::{label, ComponentsWorkspace};
use proptest::prelude::*;

pub(crate) fn draw_line<const W: usize, const H: usize>(
    m: &mut Mask<W, H>,
    a: (f32, f32),
    b: (f32, f32),
    radius: f32,
) {
    for y in 0..H {
        for x in 0..W {
            let (px, py) = (x as f32, y as f32);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let l2 = dx * dx + dy * dy;
            let t = if l2 > 0.0 {
                (((px - a.0) * dx + (py - a.1) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (qx, qy) = (a.0 + t * dx - px, a.1 + t * dy - py);
            if qx * qx + qy * qy <= radius * radius {
                m.set(x, y, true);
            }
        }
    }
}

fn run<const W: usize, const H: usize>(
    m: &Mask<W, H>,
    p: &SkeletonParams,
) -> (Box<Mask<W, H>>, SkeletonStats) {
    let mut skel = Box::new(Mask::<W, H>::filled(false));
    let mut ws = Box::new(SkeletonWorkspace::<W, H>::new());
    let st = skeletonize(m, &mut skel, p, &mut ws).unwrap();
    (skel, st)
}

fn fg_components<const W: usize, const H: usize>(m: &Mask<W, H>) -> usize {
    let mut ws = Box::new(ComponentsWorkspace::<W, H>::new());
    label(m, &mut *ws)
}

/// 4-connected background components, the outside of the image counted as one background region
/// joined to every border pixel.
fn bg_components<const W: usize, const H: usize>(m: &Mask<W, H>) -> usize {
    let s = m.as_slice();
    let mut seen = vec![false; W * H];
    let mut n = 0;
    let mut border_seen = false;
    for start in 0..W * H {
        if s[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut stack = vec![start];
        let mut border = false;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % W, i / W);
            border |= x == 0 || y == 0 || x + 1 == W || y + 1 == H;
            let mut nb = vec![];
            if x + 1 < W {
                nb.push(i + 1);
            }
            if x > 0 {
                nb.push(i - 1);
            }
            if y + 1 < H {
                nb.push(i + W);
            }
            if y > 0 {
                nb.push(i - W);
            }
            for j in nb {
                if !s[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if border {
            if !border_seen {
                n += 1;
                border_seen = true;
            }
        } else {
            n += 1;
        }
    }
    if !border_seen {
        n += 1; // the outside
    }
    n
}

fn degree<const W: usize, const H: usize>(m: &Mask<W, H>, x: usize, y: usize) -> u32 {
    code::<W, H>(m.as_slice(), y * W + x).count_ones()
}

fn endpoints<const W: usize, const H: usize>(m: &Mask<W, H>) -> Vec<(usize, usize)> {
    let mut v = vec![];
    for y in 0..H {
        for x in 0..W {
            if m.get(x, y) == Some(true) && degree(m, x, y) == 1 {
                v.push((x, y));
            }
        }
    }
    v
}

fn redundant_pixels<const W: usize, const H: usize>(m: &Mask<W, H>) -> usize {
    let s = m.as_slice();
    (0..W * H)
        .filter(|&i| s[i] && REDUNDANT[code::<W, H>(s, i) as usize])
        .count()
}

/// Hole filling on its own (packs the bit rows first).
fn fill_only<const W: usize, const H: usize>(
    s: &mut [bool],
    max_area: usize,
    ws: &mut SkeletonWorkspace<W, H>,
) -> (u32, u32) {
    ws.mark.fill(0);
    thin::pack::<W, H>(s, ws.aux.as_mut_slice());
    let r = fill_holes::<W, H>(
        s,
        ws.aux.as_mut_slice(),
        max_area,
        ws.mark.as_mut_slice(),
        ws.cand.as_mut_slice(),
        ws.list.as_mut_slice(),
    );
    assert!(
        ws.mark.as_slice().iter().all(|&m| m == 0),
        "marks left behind"
    );
    r
}

#[allow(dead_code)]
pub(crate) fn show<const W: usize, const H: usize>(m: &Mask<W, H>, s: &Mask<W, H>) {
    for y in 0..H {
        let row: String = (0..W)
            .map(|x| match (m.get(x, y).unwrap(), s.get(x, y).unwrap()) {
                (_, true) => '#',
                (true, false) => '.',
                _ => ' ',
            })
            .collect();
        eprintln!("|{row}|");
    }
}

fn subset<const W: usize, const H: usize>(a: &Mask<W, H>, b: &Mask<W, H>) -> bool {
    a.as_slice()
        .iter()
        .zip(b.as_slice())
        .all(|(&p, &q)| !p || q)
}

#[test]
fn tables_match_definitions() {
    assert!(!SIMPLE[0], "isolated pixel");
    assert!(SIMPLE[BIT_E as usize], "end point");
    assert!(!SIMPLE[(BIT_E | BIT_W) as usize], "middle of a line");
    assert!(!SIMPLE[0xFF], "interior");
    assert!(SIMPLE[(BIT_N | BIT_E) as usize], "staircase corner");
    assert!(REDUNDANT[(BIT_N | BIT_E) as usize]);
    assert!(!REDUNDANT[BIT_E as usize]);
    // Zhang–Suen: an end point is never a candidate; a north-east corner is one in pass 0.
    assert!(!ZS[0][BIT_E as usize]);
    let corner = BIT_W | BIT_S | (1 << 5); // W, S, SW set: pixel at the NE corner of a block
    assert!(ZS[0][corner as usize]);
}

#[test]
fn bit_parallel_candidates_match_the_tables() {
    // Every neighbourhood, at every bit position of a word (and across word borders).
    for x in [0usize, 1, 30, 31, 32, 33, 62] {
        for n in 0..=255u8 {
            let mut m = Mask::<64, 3>::filled(false);
            m.set(x, 1, true);
            for k in 0..8 {
                if n & (1 << k) != 0 {
                    let (nx, ny) = (x as isize + DX[k], 1 + DY[k]);
                    if !(0..64).contains(&nx) {
                        continue;
                    }
                    m.set(nx as usize, ny as usize, true);
                }
            }
            let c = code::<64, 3>(m.as_slice(), 64 + x);
            let mut bits = [0u32; 6];
            thin::pack::<64, 3>(m.as_slice(), &mut bits);
            for (pass, table) in ZS.iter().enumerate() {
                let (cand, tips) = thin::candidates(
                    Some(&bits[0..2]),
                    &bits[2..4],
                    Some(&bits[4..6]),
                    x / 32,
                    pass,
                );
                let got = cand & (1 << (x % 32)) != 0;
                assert_eq!(got, table[c as usize], "x {x} code {c:#010b} pass {pass}");
                let tip = tips & (1 << (x % 32)) != 0;
                assert_eq!(tip, got && c.count_ones() == 2);
            }
        }
    }
}

#[test]
fn thick_bar_becomes_centred_line() {
    let mut m = Box::new(Mask::<64, 32>::filled(false));
    for y in 12..19 {
        for x in 5..59 {
            m.set(x, y, true);
        }
    }
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert!(!st.thin_capped);
    assert_eq!(fg_components(&s), 1);
    let ends = endpoints(&s);
    assert_eq!(ends.len(), 2, "{ends:?}");
    for y in 0..32 {
        for x in 0..64 {
            // Zhang–Suen leaves a short diagonal at a square end; the middle is centred.
            if s.get(x, y) == Some(true) && (10..54).contains(&x) && !(14..=16).contains(&y) {
                show(&m, &s);
                panic!("pixel ({x},{y}) off centre");
            }
        }
    }
    assert!(st.pixels >= 45, "{st:?}");
    assert_eq!(redundant_pixels(&s), 0);
}

#[test]
fn small_square_is_not_erased() {
    let mut m = Mask::<8, 8>::filled(false);
    for (x, y) in [(3, 3), (4, 3), (3, 4), (4, 4)] {
        m.set(x, y, true);
    }
    let (s, _) = run(&m, &SkeletonParams::THIN_ONLY);
    assert_eq!(fg_components(&s), 1);
    assert!(s.count() >= 1 && s.count() <= 2);
}

#[test]
fn ring_keeps_its_loop() {
    let mut m = Box::new(Mask::<48, 48>::filled(false));
    for y in 0..48 {
        for x in 0..48 {
            let r2 = (x as f32 - 24.0).powi(2) + (y as f32 - 24.0).powi(2);
            if (100.0..=256.0).contains(&r2) {
                m.set(x, y, true);
            }
        }
    }
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert_eq!(fg_components(&s), 1);
    assert_eq!(bg_components(&s), 2, "the hole survives as a loop");
    assert!(endpoints(&s).is_empty());
    assert!(subset(&s, &m), "{st:?}");
}

#[test]
fn tiny_hole_is_filled_but_only_when_asked() {
    let mut m = Box::new(Mask::<40, 24>::filled(false));
    for y in 8..17 {
        for x in 4..36 {
            m.set(x, y, true);
        }
    }
    m.set(20, 12, false);
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert_eq!(st.holes_filled, 1);
    assert_eq!(st.hole_pixels, 1);
    assert_eq!(bg_components(&s), 1, "no loop left");
    let p = SkeletonParams {
        max_hole_area: 0,
        ..SkeletonParams::DEFAULT
    };
    let (s, st) = run(&m, &p);
    assert_eq!(st.holes_filled, 0);
    assert_eq!(bg_components(&s), 2, "the hole becomes a loop");
}

#[test]
fn holes_open_to_the_outside_are_not_filled() {
    // A 3×3 hole inside a square frame, then the same frame with a one-pixel gap: the second
    // region is small and narrow but reaches the outside, so it is no hole.
    let mut m = Box::new(Mask::<16, 16>::filled(false));
    for y in 4..9 {
        for x in 4..9 {
            m.set(x, y, !(5..8).contains(&x) || !(5..8).contains(&y));
        }
    }
    let mut filled = m.clone();
    let mut ws = Box::new(SkeletonWorkspace::<16, 16>::new());
    assert_eq!(fill_only(filled.as_mut_slice(), 9, &mut ws), (1, 9));
    assert_eq!(
        fill_only(m.clone().as_mut_slice(), 8, &mut ws),
        (0, 0),
        "too large"
    );
    m.set(8, 6, false);
    let mut open = m.clone();
    assert_eq!(fill_only(open.as_mut_slice(), 9, &mut ws), (0, 0));
    assert_eq!(*open, *m);
}

#[test]
fn y_shape_keeps_three_branches_and_loses_its_spurs() {
    let mut m = Box::new(Mask::<64, 64>::filled(false));
    draw_line(&mut m, (32.0, 60.0), (32.0, 32.0), 2.5);
    draw_line(&mut m, (32.0, 32.0), (10.0, 6.0), 2.5);
    draw_line(&mut m, (32.0, 32.0), (54.0, 6.0), 2.5);
    // A bump on the stem makes a short spur in the raw thinning.
    draw_line(&mut m, (32.0, 46.0), (37.0, 46.0), 2.0);
    let (raw, _) = run(&m, &SkeletonParams::THIN_ONLY);
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert!(endpoints(&raw).len() >= 3);
    assert_eq!(endpoints(&s).len(), 3, "{:?}", endpoints(&s));
    assert!(st.prune_rounds >= 1 && !st.prune_capped);
    assert_eq!(fg_components(&s), 1);
    assert!(subset(&s, &raw));
    for (x, y) in endpoints(&s) {
        assert!(trace_spur::<64, 64>(s.as_slice(), y * 64 + x, 10).is_none());
    }
    let junctions = (0..64 * 64)
        .filter(|&i| s.as_slice()[i] && code::<64, 64>(s.as_slice(), i).count_ones() >= 3)
        .count();
    assert!((1..=4).contains(&junctions), "{junctions}");
}

#[test]
fn pruning_repeats_until_no_spur_is_left() {
    // A comb: a long line with teeth of 4 px whose tips carry 2-px hooks. Every pruning round
    // ends with a fixed point, which a second run confirms.
    let mut m = Box::new(Mask::<64, 32>::filled(false));
    for x in 2..62 {
        m.set(x, 16, true);
    }
    for t in 0..6 {
        let x = 8 + 9 * t;
        for y in 12..16 {
            m.set(x, y, true);
        }
        m.set(x - 1, 11, true);
        m.set(x + 1, 11, true);
    }
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert!(st.spurs_removed >= 6, "{st:?}");
    assert_eq!(endpoints(&s).len(), 2, "only the line's ends are left");
    let (again, st2) = run(&s, &SkeletonParams::DEFAULT);
    assert_eq!(st2.spurs_removed, 0);
    assert_eq!(*again, *s, "skeletonize is idempotent");
}

#[test]
fn short_pieces_are_removed() {
    let mut m = Box::new(Mask::<48, 16>::filled(false));
    for x in 2..8 {
        m.set(x, 4, true); // 6 px
    }
    for x in 10..40 {
        m.set(x, 10, true); // 30 px
    }
    let (s, st) = run(&m, &SkeletonParams::DEFAULT);
    assert_eq!(st.components_removed, 1);
    assert_eq!(s.count(), 30);
}

#[test]
fn vessel_touching_the_border_reaches_it() {
    let mut m = Box::new(Mask::<64, 32>::filled(false));
    draw_line(&mut m, (-5.0, 10.0), (70.0, 22.0), 3.0);
    let (s, _) = run(&m, &SkeletonParams::DEFAULT);
    let ends = endpoints(&s);
    assert_eq!(ends.len(), 2);
    // Outside the image is background, so the ends sit within the vessel's radius of the border.
    assert!(
        ends.iter().any(|e| e.0 <= 3) && ends.iter().any(|e| e.0 >= 60),
        "{ends:?}"
    );
}

#[test]
fn bad_input_is_empty_or_an_error() {
    let empty = Box::new(Mask::<32, 32>::filled(false));
    let (s, st) = run(&empty, &SkeletonParams::DEFAULT);
    assert_eq!((s.count(), st.pixels), (0, 0));
    let full = Box::new(Mask::<32, 32>::filled(true));
    let (s, st) = run(&full, &SkeletonParams::DEFAULT);
    assert!(!st.thin_capped);
    assert_eq!(s.count(), 0, "a full frame has no vessel: {st:?}");
    assert_eq!(st.components_removed, 1);
    let (s, st) = run(&full, &SkeletonParams::THIN_ONLY);
    assert_eq!(
        fg_components(&s),
        1,
        "thinning alone keeps the component: {st:?}"
    );
    assert!(s.count() <= 4);

    let mut skel = Mask::<8, 8>::filled(false);
    let mut ws = SkeletonWorkspace::<8, 8>::new();
    for p in [
        SkeletonParams {
            max_thin_iterations: 0,
            ..SkeletonParams::DEFAULT
        },
        SkeletonParams {
            max_prune_rounds: 0,
            ..SkeletonParams::DEFAULT
        },
    ] {
        assert_eq!(
            skeletonize(&Mask::filled(true), &mut skel, &p, &mut ws),
            Err(SkeletonError::InvalidParams)
        );
    }
}

#[test]
fn iteration_cap_is_reported() {
    let full = Box::new(Mask::<32, 32>::filled(true));
    let p = SkeletonParams {
        max_thin_iterations: 2,
        ..SkeletonParams::THIN_ONLY
    };
    let (s, st) = run(&full, &p);
    assert!(st.thin_capped);
    assert_eq!(st.thin_iterations, 2);
    assert_eq!(fg_components(&s), 1);
}

fn noise_mask(bits: &[u8], density: u8) -> Box<Mask<32, 32>> {
    let mut m = Box::new(Mask::<32, 32>::filled(false));
    for (p, &b) in m.as_mut_slice().iter_mut().zip(bits) {
        *p = b < density;
    }
    m
}

fn blob_mask(strokes: &[(u8, u8, u8, u8, u8)]) -> Box<Mask<32, 32>> {
    let mut m = Box::new(Mask::<32, 32>::filled(false));
    for &(x0, y0, x1, y1, r) in strokes {
        draw_line(
            &mut m,
            (f32::from(x0 % 36) - 2.0, f32::from(y0 % 36) - 2.0),
            (f32::from(x1 % 36) - 2.0, f32::from(y1 % 36) - 2.0),
            f32::from(r % 5) * 0.7,
        );
    }
    m
}

fn check_invariants<const W: usize, const H: usize>(m: &Mask<W, H>) {
    for fill in [0, 8] {
        let p = SkeletonParams {
            max_hole_area: fill,
            min_component_len: 0,
            ..SkeletonParams::DEFAULT
        };
        let (s, st) = run(m, &p);
        assert!(!st.thin_capped && !st.prune_capped, "{st:?}");
        let mut filled = Box::new(Mask::<W, H>::filled(false));
        filled.copy_from(m);
        let mut ws = Box::new(SkeletonWorkspace::<W, H>::new());
        if fill > 0 {
            fill_only(filled.as_mut_slice(), fill, &mut ws);
        }
        assert!(subset(&s, &filled), "skeleton outside the mask");
        assert_eq!(fg_components(&s), fg_components(&filled), "components");
        assert_eq!(bg_components(&s), bg_components(&filled), "holes");
        let (thin, _) = run(
            m,
            &SkeletonParams {
                max_hole_area: fill,
                ..SkeletonParams::THIN_ONLY
            },
        );
        assert_eq!(redundant_pixels(&thin), 0, "not one pixel thick");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn noise_keeps_topology(bits in proptest::collection::vec(any::<u8>(), 32 * 32), density in 40u8..220) {
        check_invariants(&noise_mask(&bits, density));
    }

    #[test]
    fn odd_sizes_keep_topology(bits in proptest::collection::vec(any::<u8>(), 45 * 21), density in 60u8..200) {
        // Widths that are not a multiple of the 32-pixel words.
        let mut m = Box::new(Mask::<45, 21>::filled(false));
        for (p, &b) in m.as_mut_slice().iter_mut().zip(&bits) {
            *p = b < density;
        }
        check_invariants(&m);
        let mut wide = Box::new(Mask::<70, 9>::filled(false));
        for (p, &b) in wide.as_mut_slice().iter_mut().zip(&bits) {
            *p = b < density;
        }
        check_invariants(&wide);
    }

    #[test]
    fn strokes_keep_topology(strokes in proptest::collection::vec(any::<(u8, u8, u8, u8, u8)>(), 1..8)) {
        check_invariants(&blob_mask(&strokes));
    }
}

/// Scratch holding what an earlier stage left (the pipeline lends the segmenter's queues and
/// labels): every word a large, out-of-range value or a stale index.
fn stale_scratch<const W: usize, const H: usize>(salt: u32) -> Box<SkeletonWorkspace<W, H>> {
    let mut ws = Box::new(SkeletonWorkspace::<W, H>::new());
    let s = ws.scratch();
    for (i, v) in s.list.as_mut_slice().iter_mut().enumerate() {
        *v = (i as u32).wrapping_mul(2_654_435_761) ^ salt;
    }
    for (i, v) in s.aux.as_mut_slice().iter_mut().enumerate() {
        *v = !(i as u32) ^ salt;
    }
    for (i, v) in s.cand.as_mut_slice().iter_mut().enumerate() {
        *v = (i as u32 % 7) * (W * H / 7) as u32 + salt % 5;
    }
    for (i, v) in s.mark.as_mut_slice().iter_mut().enumerate() {
        *v = (i as u32 ^ salt) as u8;
    }
    ws
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn stale_scratch_gives_the_same_skeleton(
        strokes in proptest::collection::vec(any::<(u8, u8, u8, u8, u8)>(), 1..8),
        salt in any::<u32>(),
    ) {
        let m = blob_mask(&strokes);
        for p in [SkeletonParams::DEFAULT, SkeletonParams { max_hole_area: 8, ..SkeletonParams::DEFAULT }] {
            let (want, want_stats) = run(&m, &p);
            let mut ws = stale_scratch::<32, 32>(salt);
            let mut skel = Box::new(Mask::<32, 32>::filled(true));
            let stats = skeletonize_in(&m, &mut skel, &p, &mut ws.scratch()).unwrap();
            prop_assert_eq!(stats, want_stats);
            prop_assert!(skel.as_slice() == want.as_slice());
        }
    }
}
