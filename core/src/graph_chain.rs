//! Paths through vessel crossings.
//!
//! Where two vessels cross in a projection, the skeleton meets in one junction of four edges, or
//! (at a shallow angle or with wide vessels) in two three-edge junctions joined by a short
//! *bridge*. One path per edge then cuts both vessels at the crossing, and the other view, where
//! the two seldom cross at the same place, sees each as one path: matching has to piece the cut
//! parts together again. [`SkeletonGraph::to_paths_through_crossings`] instead continues each
//! vessel through its crossings, one path per vessel: at a crossing, the edges are paired by
//! their directions when both pairs go on nearly straight ([`CrossingParams::max_turn_deg`]);
//! a bridge's two paths both run along it. Junctions that are no crossing (bifurcations, where
//! the two outer edges of a bridge's end leave on the same side) stay path ends, as do tips.
//!
//! Work: two passes over the edges and one over the nodes, plus at most three walks along each
//! edge; scratch of fixed size in the graph ([`MAX_GRAPH_EDGES`], [`MAX_GRAPH_NODES`]).

use super::SkeletonGraph;
use crate::config::{MAX_GRAPH_EDGES, MAX_GRAPH_NODES};
use crate::paths::{PathError, PathSet};

/// No edge end / no node.
const NONE: u16 = u16::MAX;

/// Parameters of [`SkeletonGraph::to_paths_through_crossings`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CrossingParams {
    /// Continue paths through crossings (`false`: one path per edge, [`SkeletonGraph::to_paths`]).
    pub enabled: bool,
    /// Longest bridge between two three-edge junctions that is read as one crossing, in pixels
    /// along the skeleton.
    pub max_bridge_px: f32,
    /// Largest change of direction of a vessel through a crossing, in degrees.
    pub max_turn_deg: f32,
    /// How far along an edge its direction at a junction is taken, in skeleton points.
    pub direction_points: usize,
    /// How much straighter (in cosine) the chosen pairing of a crossing's edges must be than
    /// the next best one; a crossing whose pairings are nearly as straight is left cut.
    pub min_margin: f32,
}

impl CrossingParams {
    /// Defaults: bridges up to 10 px, turns up to 30 degrees, directions over 12 points (the
    /// first few points of an edge bend into the junction), and a margin of 0.3 over the other
    /// pairings.
    pub const DEFAULT: Self = Self {
        enabled: true,
        max_bridge_px: 10.0,
        max_turn_deg: 30.0,
        direction_points: 12,
        min_margin: 0.3,
    };
}

impl Default for CrossingParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`SkeletonGraph::to_paths_through_crossings`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CrossingStats {
    /// Crossings at one four-edge junction.
    pub crossings: usize,
    /// Crossings at two three-edge junctions joined by a bridge.
    pub bridged: usize,
    /// Paths written.
    pub paths: usize,
}

/// Scratch of the crossing links, kept in the graph so that no caller has to provide it
/// (all-zero is a valid value; every field is written before it is read).
#[derive(Clone)]
pub(super) struct ChainScratch {
    /// Edge ends at each node: a linked list through `next_end`, headed here.
    first_end: [u16; MAX_GRAPH_NODES],
    /// Number of edge ends at each node.
    degree: [u8; MAX_GRAPH_NODES],
    /// Next edge end at the same node (`2 * edge + side`, side 0 the start).
    next_end: [u16; 2 * MAX_GRAPH_EDGES],
    /// The edge end a path continues into when it leaves through this one.
    link: [u16; 2 * MAX_GRAPH_EDGES],
    /// The bridge edge a link runs along (`NONE`: the ends meet at one junction).
    via: [u16; 2 * MAX_GRAPH_EDGES],
    /// Edges written to a path, or used as a bridge.
    used: [bool; MAX_GRAPH_EDGES],
}

impl ChainScratch {
    pub(super) const fn new() -> Self {
        Self {
            first_end: [0; MAX_GRAPH_NODES],
            degree: [0; MAX_GRAPH_NODES],
            next_end: [0; 2 * MAX_GRAPH_EDGES],
            link: [0; 2 * MAX_GRAPH_EDGES],
            via: [0; 2 * MAX_GRAPH_EDGES],
            used: [false; MAX_GRAPH_EDGES],
        }
    }
}

impl SkeletonGraph {
    /// The node at edge end `x` (`2 * edge + side`).
    fn end_node(&self, x: u16) -> usize {
        self.edge_nodes[usize::from(x / 2)][usize::from(x % 2)] as usize
    }

    /// Unit direction in which the edge of end `x` leaves its node, taken `k` points along it
    /// (`None` for an edge whose points all sit on the node).
    fn leave_direction(&self, x: u16, k: usize) -> Option<[f32; 2]> {
        let pts = self.edge_points(usize::from(x / 2));
        let n = pts.len();
        let k = k.min(n.saturating_sub(1));
        let (p0, pk) = if x & 1 == 0 {
            (pts[0], pts[k])
        } else {
            (pts[n - 1], pts[n - 1 - k])
        };
        let d = [
            f32::from(pk[0]) - f32::from(p0[0]),
            f32::from(pk[1]) - f32::from(p0[1]),
        ];
        let len = libm::sqrtf(d[0] * d[0] + d[1] * d[1]);
        (len > 0.0).then(|| [d[0] / len, d[1] / len])
    }

    /// The `N` edge ends at node `n` (its degree must be `N`; no loop to itself).
    fn ends_at<const N: usize>(&self, n: usize) -> Option<[u16; N]> {
        let c = &self.chain;
        if usize::from(c.degree[n]) != N {
            return None;
        }
        let mut out = [NONE; N];
        let mut x = c.first_end[n];
        for slot in out.iter_mut() {
            *slot = x;
            x = c.next_end[usize::from(x)];
        }
        // A loop edge has both its ends here: not a crossing of two vessels.
        let loops = out
            .iter()
            .enumerate()
            .any(|(i, a)| out[i + 1..].iter().any(|b| a / 2 == b / 2));
        (!loops).then_some(out)
    }

    fn set_link(&mut self, a: u16, b: u16, via: u16) {
        let c = &mut self.chain;
        c.link[usize::from(a)] = b;
        c.link[usize::from(b)] = a;
        c.via[usize::from(a)] = via;
        c.via[usize::from(b)] = via;
    }

    /// Finds the crossings and links their edge ends; returns (one-junction, bridged) counts.
    fn link_crossings(&mut self, params: &CrossingParams) -> (usize, usize) {
        let (ne, nn) = (self.num_edges(), self.num_nodes());
        let min_straight = libm::cosf(params.max_turn_deg.to_radians());
        let k = params.direction_points.max(1);
        {
            let c = &mut self.chain;
            c.first_end[..nn].fill(NONE);
            c.degree[..nn].fill(0);
            c.link[..2 * ne].fill(NONE);
            c.via[..2 * ne].fill(NONE);
            c.used[..ne].fill(false);
        }
        for x in (0..2 * ne as u16).rev() {
            let n = self.end_node(x);
            let c = &mut self.chain;
            c.next_end[usize::from(x)] = c.first_end[n];
            c.first_end[n] = x;
            c.degree[n] = c.degree[n].saturating_add(1);
        }
        let straight = |a: [f32; 2], b: [f32; 2]| -(a[0] * b[0] + a[1] * b[1]);
        let mut crossings = 0;
        // One junction of four edges: the pairing whose straighter pair is straightest.
        for n in 0..nn {
            let Some(ends) = self.ends_at::<4>(n) else {
                continue;
            };
            let mut d = [[0.0f32; 2]; 4];
            let mut ok = true;
            for (di, &x) in d.iter_mut().zip(&ends) {
                match self.leave_direction(x, k) {
                    Some(v) => *di = v,
                    None => ok = false,
                }
            }
            if !ok {
                continue;
            }
            let mut best = (f32::NEG_INFINITY, [0usize; 4]);
            let mut second = f32::NEG_INFINITY;
            for p in [[0, 1, 2, 3], [0, 2, 1, 3], [0, 3, 1, 2]] {
                let s = straight(d[p[0]], d[p[1]]).min(straight(d[p[2]], d[p[3]]));
                if s > best.0 {
                    second = best.0;
                    best = (s, p);
                } else if s > second {
                    second = s;
                }
            }
            if best.0 >= min_straight && best.0 - second >= params.min_margin {
                let p = best.1;
                self.set_link(ends[p[0]], ends[p[1]], NONE);
                self.set_link(ends[p[2]], ends[p[3]], NONE);
                crossings += 1;
            }
        }
        // Two junctions of three edges joined by a short bridge: each junction's two outer edges
        // leave away from the other junction, and each pairs with one across the bridge.
        let mut bridged = 0;
        for b in 0..ne {
            if self.edge_length(b) > params.max_bridge_px {
                continue;
            }
            let (xp, xq) = (2 * b as u16, 2 * b as u16 + 1);
            let (np, nq) = (self.end_node(xp), self.end_node(xq));
            if np == nq {
                continue;
            }
            let (Some(ep), Some(eq)) = (self.ends_at::<3>(np), self.ends_at::<3>(nq)) else {
                continue;
            };
            let outer = |ends: [u16; 3], bridge_end: u16| {
                let mut o = [NONE; 2];
                let mut i = 0;
                for x in ends {
                    if x != bridge_end && i < 2 {
                        o[i] = x;
                        i += 1;
                    }
                }
                o
            };
            let (op, oq) = (outer(ep, xp), outer(eq, xq));
            if op.iter().chain(&oq).any(|&x| {
                x == NONE || self.chain.link[usize::from(x)] != NONE || usize::from(x / 2) == b
            }) {
                continue;
            }
            // An edge from one junction to the other beside the bridge would be linked to
            // itself: a loop, not a crossing.
            if op.iter().any(|&x| oq.iter().any(|&y| x / 2 == y / 2)) {
                continue;
            }
            let (pp, pq) = (self.node_pos[np], self.node_pos[nq]);
            let t = [
                f32::from(pq[0]) - f32::from(pp[0]),
                f32::from(pq[1]) - f32::from(pp[1]),
            ];
            let dirs = |o: [u16; 2]| -> Option<[[f32; 2]; 2]> {
                Some([
                    self.leave_direction(o[0], k)?,
                    self.leave_direction(o[1], k)?,
                ])
            };
            let (Some(dp), Some(dq)) = (dirs(op), dirs(oq)) else {
                continue;
            };
            let away = dp.iter().all(|d| d[0] * t[0] + d[1] * t[1] < 0.0)
                && dq.iter().all(|d| d[0] * t[0] + d[1] * t[1] > 0.0);
            if !away {
                continue;
            }
            let s0 = straight(dp[0], dq[0]).min(straight(dp[1], dq[1]));
            let s1 = straight(dp[0], dq[1]).min(straight(dp[1], dq[0]));
            let (s, pair) = if s0 >= s1 { (s0, [0, 1]) } else { (s1, [1, 0]) };
            if s >= min_straight && (s0 - s1).abs() >= params.min_margin {
                self.set_link(op[0], oq[pair[0]], b as u16);
                self.set_link(op[1], oq[pair[1]], b as u16);
                self.chain.used[b] = true;
                bridged += 1;
            }
        }
        (crossings, bridged)
    }

    /// Clears `paths` and writes one path per vessel: edges joined through the crossings that
    /// `params` accepts, every other edge on its own, in the order of their first edge. A path's
    /// end kinds are those of the nodes where it stops. With `params.enabled` false, the same as
    /// [`Self::to_paths`]. A full `paths` is an `Err` (the paths written so far stay).
    pub fn to_paths_through_crossings(
        &mut self,
        params: &CrossingParams,
        paths: &mut PathSet,
    ) -> Result<CrossingStats, PathError> {
        if !params.enabled {
            self.to_paths(paths)?;
            return Ok(CrossingStats {
                paths: paths.num_paths(),
                ..CrossingStats::default()
            });
        }
        let (crossings, bridged) = self.link_crossings(params);
        paths.clear();
        let ne = self.num_edges();
        for e in 0..ne {
            if self.chain.used[e] {
                continue;
            }
            // Back to the chain's first edge end (a closed chain stops where it started).
            let mut head = 2 * e as u16;
            for _ in 0..ne {
                let y = self.chain.link[usize::from(head)];
                if y == NONE || usize::from(y / 2) == e {
                    break;
                }
                head = y ^ 1;
            }
            let start_kind = self.node_kind(self.end_node(head));
            // The chain's last edge end, marking its edges on the way.
            self.chain.used[usize::from(head / 2)] = true;
            let mut tail = head ^ 1;
            for _ in 0..ne {
                let y = self.chain.link[usize::from(tail)];
                if y == NONE || usize::from(y / 2) == usize::from(head / 2) {
                    break;
                }
                self.chain.used[usize::from(y / 2)] = true;
                tail = y ^ 1;
            }
            let end_kind = self.node_kind(self.end_node(tail));
            let this = &*self;
            let points = ChainPoints {
                graph: this,
                enter: head,
                stop: tail,
                idx: 0,
                state: Part::Edge,
                last: None,
                done: false,
            };
            paths.push_iter(
                points.map(|p| [f32::from(p[0]), f32::from(p[1])]),
                start_kind,
                end_kind,
            )?;
        }
        Ok(CrossingStats {
            crossings,
            bridged,
            paths: paths.num_paths(),
        })
    }
}

#[derive(Clone, Copy)]
enum Part {
    Edge,
    Bridge,
}

/// The pixels of one chain, from edge end `enter` to edge end `stop`, with the bridges between,
/// each shared pixel once.
struct ChainPoints<'a> {
    graph: &'a SkeletonGraph,
    /// The end through which the current edge (or, in `Bridge`, the next edge) is entered.
    enter: u16,
    stop: u16,
    idx: usize,
    state: Part,
    last: Option<[u16; 2]>,
    done: bool,
}

impl ChainPoints<'_> {
    /// Pixel `i` of edge `e` walked from end `from`; `None` past its end.
    fn pixel(&self, e: usize, from: u16, i: usize) -> Option<[u16; 2]> {
        let pts = self.graph.edge_points(e);
        let n = pts.len();
        (i < n).then(|| if from == 0 { pts[i] } else { pts[n - 1 - i] })
    }
}

impl Iterator for ChainPoints<'_> {
    type Item = [u16; 2];

    fn next(&mut self) -> Option<[u16; 2]> {
        let g = self.graph;
        let c = &g.chain;
        while !self.done {
            let p = match self.state {
                Part::Edge => {
                    let (e, side) = (usize::from(self.enter / 2), self.enter % 2);
                    match self.pixel(e, side, self.idx) {
                        Some(p) => {
                            self.idx += 1;
                            Some(p)
                        }
                        None => {
                            let exit = self.enter ^ 1;
                            if exit == self.stop {
                                self.done = true;
                                continue;
                            }
                            self.enter = c.link[usize::from(exit)];
                            self.idx = 0;
                            if c.via[usize::from(exit)] != NONE {
                                self.state = Part::Bridge;
                            }
                            // Guard against a malformed link (never when built above).
                            if self.enter == NONE {
                                self.done = true;
                            }
                            continue;
                        }
                    }
                }
                Part::Bridge => {
                    // The bridge runs from the node where the last edge ended to the node of
                    // the edge end entered next.
                    let exit = c.link[usize::from(self.enter)];
                    let b = c.via[usize::from(exit)];
                    let be = usize::from(b);
                    let from_start = g.end_node(2 * b) == g.end_node(exit);
                    match self.pixel(be, if from_start { 0 } else { 1 }, self.idx) {
                        Some(p) => {
                            self.idx += 1;
                            Some(p)
                        }
                        None => {
                            self.idx = 0;
                            self.state = Part::Edge;
                            continue;
                        }
                    }
                }
            };
            if let Some(p) = p {
                if self.last == Some(p) {
                    continue;
                }
                self.last = Some(p);
                return Some(p);
            }
        }
        None
    }
}
