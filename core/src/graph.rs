//! The skeleton graph: end points, junctions and the ordered pixel paths between them.
//!
//! [`build`] reads a one-pixel-thick skeleton (from [`crate::skeleton::skeletonize`]) and
//! classifies its pixels by their number of 8-neighbours: end points (at most one neighbour),
//! path pixels (two) and junction pixels (three or more). 8-connected junction pixels are merged
//! into one junction node, placed at the cluster pixel nearest the cluster's centroid. Every chain
//! of path pixels between two nodes becomes an edge, stored as an ordered pixel path in one shared
//! point array: it starts at its first node's pixel and ends at its second node's pixel (so the
//! paths of a bifurcation share the junction pixel). A closed loop without any node gets an
//! anchor node of kind [`NodeKind::Other`] and one edge from the anchor back to itself.
//!
//! Capacities are [`MAX_GRAPH_NODES`], [`MAX_GRAPH_EDGES`] and [`MAX_GRAPH_POINTS`]; exceeding
//! one is an `Err`. [`SkeletonGraph::shortest_path`] runs Dijkstra over the edges (weights: path
//! lengths in pixels) with a bounded binary heap, and [`SkeletonGraph::to_paths`] hands the edges
//! to matching as a [`PathSet`].

use crate::config::{MAX_GRAPH_EDGES, MAX_GRAPH_NODES, MAX_GRAPH_POINTS};
use crate::image::{Image, Mask};
use crate::paths::{NodeKind, PathError, PathSet};
use crate::skeleton::{code, step, SkeletonScratch};
use core::fmt;

#[path = "graph_path.rs"]
mod path;
pub use path::GraphPath;

#[path = "graph_chain.rs"]
mod chain;
use chain::ChainScratch;
pub use chain::{CrossingParams, CrossingStats};

/// Errors of the skeleton graph.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GraphError {
    /// More than [`MAX_GRAPH_NODES`] nodes.
    TooManyNodes,
    /// More than [`MAX_GRAPH_EDGES`] edges.
    TooManyEdges,
    /// More than [`MAX_GRAPH_POINTS`] edge points.
    TooManyPoints,
    /// The image is wider or taller than 65 536 pixels (points are stored as `u16`).
    ImageTooLarge,
    /// A node index is out of range.
    BadNode,
    /// The two nodes are not connected.
    NoPath,
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TooManyNodes => "too many skeleton graph nodes for the graph capacity",
            Self::TooManyEdges => "too many skeleton graph edges for the graph capacity",
            Self::TooManyPoints => "too many skeleton graph points for the graph capacity",
            Self::ImageTooLarge => "image too large for skeleton graph coordinates",
            Self::BadNode => "skeleton graph node index out of range",
            Self::NoPath => "no path between the two skeleton graph nodes",
        })
    }
}

impl core::error::Error for GraphError {}

/// What [`build`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GraphStats {
    /// Nodes of every kind.
    pub nodes: usize,
    /// End-point nodes.
    pub endpoints: usize,
    /// Junction nodes (merged clusters).
    pub junctions: usize,
    /// Closed loops without a node (each has an anchor node of kind [`NodeKind::Other`]).
    pub loops: usize,
    /// Edges.
    pub edges: usize,
    /// Edge points, all edges together.
    pub points: usize,
}

/// A skeleton graph of fixed capacity (all-zero is a valid empty graph).
#[derive(Clone)]
pub struct SkeletonGraph {
    node_pos: [[u16; 2]; MAX_GRAPH_NODES],
    node_kind: [u8; MAX_GRAPH_NODES],
    n_nodes: u32,
    edge_nodes: [[u32; 2]; MAX_GRAPH_EDGES],
    edge_start: [u32; MAX_GRAPH_EDGES],
    edge_count: [u32; MAX_GRAPH_EDGES],
    edge_length: [f32; MAX_GRAPH_EDGES],
    n_edges: u32,
    points: [[u16; 2]; MAX_GRAPH_POINTS],
    n_points: u32,
    /// Scratch of [`SkeletonGraph::to_paths_through_crossings`].
    chain: ChainScratch,
}

impl Default for SkeletonGraph {
    fn default() -> Self {
        Self::new()
    }
}

impl SkeletonGraph {
    /// An empty graph. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            node_pos: [[0; 2]; MAX_GRAPH_NODES],
            node_kind: [0; MAX_GRAPH_NODES],
            n_nodes: 0,
            edge_nodes: [[0; 2]; MAX_GRAPH_EDGES],
            edge_start: [0; MAX_GRAPH_EDGES],
            edge_count: [0; MAX_GRAPH_EDGES],
            edge_length: [0.0; MAX_GRAPH_EDGES],
            n_edges: 0,
            points: [[0; 2]; MAX_GRAPH_POINTS],
            n_points: 0,
            chain: ChainScratch::new(),
        }
    }

    /// Removes every node and edge.
    pub fn clear(&mut self) {
        self.n_nodes = 0;
        self.n_edges = 0;
        self.n_points = 0;
    }

    /// Number of nodes.
    pub fn num_nodes(&self) -> usize {
        self.n_nodes as usize
    }

    /// Number of edges.
    pub fn num_edges(&self) -> usize {
        self.n_edges as usize
    }

    /// Number of edge points, all edges together.
    pub fn num_points(&self) -> usize {
        self.n_points as usize
    }

    /// Kind of node `i` ([`NodeKind::Other`] for an index out of range).
    pub fn node_kind(&self, i: usize) -> NodeKind {
        if i >= self.num_nodes() {
            return NodeKind::Other;
        }
        NodeKind::from_code(self.node_kind[i])
    }

    /// Pixel `[u, v]` (column, row) of node `i` (`None` out of range).
    pub fn node_pos(&self, i: usize) -> Option<[u16; 2]> {
        (i < self.num_nodes()).then(|| self.node_pos[i])
    }

    /// Number of edge ends at node `i` (a loop from the node to itself counts twice).
    pub fn node_degree(&self, i: usize) -> usize {
        self.edge_nodes[..self.num_edges()]
            .iter()
            .map(|e| (e[0] as usize == i) as usize + (e[1] as usize == i) as usize)
            .sum()
    }

    /// The nodes `[first, second]` of edge `i`: its path runs from the first to the second
    /// (`None` out of range).
    pub fn edge_nodes(&self, i: usize) -> Option<[usize; 2]> {
        (i < self.num_edges()).then(|| {
            let e = self.edge_nodes[i];
            [e[0] as usize, e[1] as usize]
        })
    }

    /// The ordered pixels `[u, v]` of edge `i`, from its first node's pixel to its second's
    /// (empty out of range).
    pub fn edge_points(&self, i: usize) -> &[[u16; 2]] {
        if i >= self.num_edges() {
            return &[];
        }
        let s = self.edge_start[i] as usize;
        &self.points[s..s + self.edge_count[i] as usize]
    }

    /// Length of edge `i` along its path, in pixels (steps of 1 or √2; 0 out of range).
    pub fn edge_length(&self, i: usize) -> f32 {
        if i >= self.num_edges() {
            return 0.0;
        }
        self.edge_length[i]
    }

    /// Clears `paths` and writes one path per edge, in edge order, with the kinds of its two
    /// nodes as end kinds. A full `paths` is an `Err` (the paths written so far stay).
    pub fn to_paths(&self, paths: &mut PathSet) -> Result<(), PathError> {
        paths.clear();
        for i in 0..self.num_edges() {
            let [a, b] = self.edge_nodes[i];
            paths.push_pixels(
                self.edge_points(i),
                self.node_kind(a as usize),
                self.node_kind(b as usize),
            )?;
        }
        Ok(())
    }

    fn add_node(&mut self, kind: NodeKind, pos: [u16; 2]) -> Result<u32, GraphError> {
        let i = self.n_nodes as usize;
        if i >= MAX_GRAPH_NODES {
            return Err(GraphError::TooManyNodes);
        }
        self.node_kind[i] = kind.code();
        self.node_pos[i] = pos;
        self.n_nodes += 1;
        Ok(i as u32)
    }

    fn push_point(&mut self, p: [u16; 2]) -> Result<(), GraphError> {
        let n = self.n_points as usize;
        if n >= MAX_GRAPH_POINTS {
            return Err(GraphError::TooManyPoints);
        }
        self.points[n] = p;
        self.n_points += 1;
        Ok(())
    }

    /// Closes the edge whose points start at `first` (already pushed).
    fn close_edge(&mut self, a: u32, b: u32, first: u32) -> Result<(), GraphError> {
        let i = self.n_edges as usize;
        if i >= MAX_GRAPH_EDGES {
            return Err(GraphError::TooManyEdges);
        }
        let pts = &self.points[first as usize..self.n_points as usize];
        let mut len = 0.0f32;
        for w in pts.windows(2) {
            let (dx, dy) = (w[0][0].abs_diff(w[1][0]), w[0][1].abs_diff(w[1][1]));
            len += libm::sqrtf(f32::from(dx * dx + dy * dy));
        }
        self.edge_nodes[i] = [a, b];
        self.edge_start[i] = first;
        self.edge_count[i] = self.n_points - first;
        self.edge_length[i] = len;
        self.n_edges += 1;
        Ok(())
    }
}

/// Scratch memory of [`build`] for `W × H` skeletons (all-zero is a valid value).
pub struct GraphWorkspace<const W: usize, const H: usize> {
    class: Image<u8, W, H>,
    node: Image<u32, W, H>,
    queue: Image<u32, W, H>,
    list: Image<u32, W, H>,
}

impl<const W: usize, const H: usize> GraphWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            class: Image::filled(0),
            node: Image::filled(0),
            queue: Image::filled(0),
            list: Image::filled(0),
        }
    }
}

impl<const W: usize, const H: usize> Default for GraphWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

const PATH: u8 = 1;
const END: u8 = 2;
const JUNCTION: u8 = 3;
const VISITED: u8 = 0x80;

#[inline]
fn pos<const W: usize>(i: usize) -> [u16; 2] {
    [(i % W) as u16, (i / W) as u16]
}

/// Builds the graph of skeleton `skel` into `graph` (cleared first). On an `Err` the graph holds
/// what was built before the capacity ran out. One pass over the frame, then about 30 visits per
/// skeleton pixel.
pub fn build<const W: usize, const H: usize>(
    skel: &Mask<W, H>,
    graph: &mut SkeletonGraph,
    ws: &mut GraphWorkspace<W, H>,
) -> Result<GraphStats, GraphError> {
    let GraphWorkspace {
        class,
        node,
        queue,
        list,
    } = ws;
    build_on(skel, graph, class, node, queue, list)
}

/// [`build`] in the skeleton's scratch ([`SkeletonScratch`], for example
/// [`crate::skeleton::SkeletonWorkspace::scratch`]), which is free once
/// [`crate::skeleton::skeletonize_in`] has written the skeleton: a caller that runs the two one
/// after the other needs no [`GraphWorkspace`]. The same result as [`build`].
pub fn build_in<const W: usize, const H: usize>(
    skel: &Mask<W, H>,
    graph: &mut SkeletonGraph,
    ws: &mut SkeletonScratch<'_, W, H>,
) -> Result<GraphStats, GraphError> {
    build_on(skel, graph, ws.mark, ws.list, ws.aux, ws.cand)
}

fn build_on<const W: usize, const H: usize>(
    skel: &Mask<W, H>,
    graph: &mut SkeletonGraph,
    class: &mut Image<u8, W, H>,
    node: &mut Image<u32, W, H>,
    queue: &mut Image<u32, W, H>,
    list: &mut Image<u32, W, H>,
) -> Result<GraphStats, GraphError> {
    graph.clear();
    if W > 1 << 16 || H > 1 << 16 || W.checked_mul(H).is_none_or(|n| n > u32::MAX as usize) {
        return Err(GraphError::ImageTooLarge);
    }
    let s = skel.as_slice();
    let class = class.as_mut_slice();
    let node = node.as_mut_slice();
    let queue = queue.as_mut_slice();
    // The skeleton's pixels in scan order; only they (and their neighbours, which are skeleton
    // pixels too) are read from `class` and `node` below, so the scratch's earlier content does
    // not matter.
    let list = list.as_mut_slice();
    let mut n = 0usize;
    for (i, &p) in s.iter().enumerate() {
        if p {
            list[n] = i as u32;
            n += 1;
            class[i] = match code::<W, H>(s, i).count_ones() {
                0 | 1 => END,
                2 => PATH,
                _ => JUNCTION,
            };
            node[i] = u32::MAX;
        }
    }
    let list = &list[..n];
    let mut stats = GraphStats::default();

    // Nodes: end points, and junction clusters merged by a breadth-first fill.
    for &i in list {
        let i = i as usize;
        match class[i] {
            END => {
                node[i] = graph.add_node(NodeKind::Endpoint, pos::<W>(i))?;
                stats.endpoints += 1;
            }
            JUNCTION if node[i] == u32::MAX => {
                let id = graph.add_node(NodeKind::Junction, pos::<W>(i))?;
                stats.junctions += 1;
                node[i] = id;
                queue[0] = i as u32;
                let (mut head, mut tail) = (0usize, 1usize);
                let (mut sx, mut sy) = (0u64, 0u64);
                while head < tail {
                    let p = queue[head] as usize;
                    head += 1;
                    sx += (p % W) as u64;
                    sy += (p / W) as u64;
                    let c = code::<W, H>(s, p);
                    for k in 0..8 {
                        if c & (1 << k) != 0 {
                            let q = step::<W>(p, k);
                            if class[q] == JUNCTION && node[q] == u32::MAX {
                                node[q] = id;
                                queue[tail] = q as u32;
                                tail += 1;
                            }
                        }
                    }
                }
                // Representative: the cluster pixel nearest the centroid (first in scan order).
                let (n, mut best, mut best_d) = (tail as u64, i, u64::MAX);
                for &q in &queue[..tail] {
                    let q = q as usize;
                    let dx = ((q % W) as u64 * n).abs_diff(sx);
                    let dy = ((q / W) as u64 * n).abs_diff(sy);
                    let d = dx * dx + dy * dy;
                    if d < best_d || (d == best_d && q < best) {
                        best = q;
                        best_d = d;
                    }
                }
                graph.node_pos[id as usize] = pos::<W>(best);
            }
            _ => {}
        }
    }

    // Edges from every node pixel into each of its chains.
    for &p in list {
        let p = p as usize;
        if class[p] != END && class[p] != JUNCTION {
            continue;
        }
        let c = code::<W, H>(s, p);
        for k in 0..8 {
            if c & (1 << k) == 0 {
                continue;
            }
            let q = step::<W>(p, k);
            let a = node[p];
            if class[q] == END || class[q] == JUNCTION {
                // Two node pixels side by side: a two-pixel edge, made once.
                if node[q] != a && p < q {
                    let first = graph.n_points;
                    push_end(graph, a, pos::<W>(p), true)?;
                    push_end(graph, node[q], pos::<W>(q), false)?;
                    graph.close_edge(a, node[q], first)?;
                }
                continue;
            }
            if class[q] != PATH {
                continue; // already traced from its other end
            }
            let first = graph.n_points;
            push_end(graph, a, pos::<W>(p), true)?;
            let b = trace::<W, H>(s, class, node, graph, p, q)?;
            graph.close_edge(a, b, first)?;
        }
    }

    // Closed loops with no node: an anchor node and one edge around.
    for &p in list {
        let p = p as usize;
        if class[p] != PATH {
            continue;
        }
        let a = graph.add_node(NodeKind::Other, pos::<W>(p))?;
        stats.loops += 1;
        node[p] = a;
        class[p] = JUNCTION;
        let first = graph.n_points;
        graph.push_point(pos::<W>(p))?;
        let c = code::<W, H>(s, p);
        let q = step::<W>(p, c.trailing_zeros() as usize);
        let b = trace::<W, H>(s, class, node, graph, p, q)?;
        graph.close_edge(a, b, first)?;
    }

    stats.nodes = graph.num_nodes();
    stats.edges = graph.num_edges();
    stats.points = graph.num_points();
    Ok(stats)
}

/// Pushes the points of an edge end at pixel `p` of node `n`: the node's representative pixel
/// and, when it differs (a junction cluster), the cluster pixel `p` where the edge leaves it;
/// representative first at the edge's start, last at its end.
fn push_end(graph: &mut SkeletonGraph, n: u32, p: [u16; 2], start: bool) -> Result<(), GraphError> {
    let rep = graph.node_pos[n as usize];
    if start {
        graph.push_point(rep)?;
    }
    if p != rep {
        graph.push_point(p)?;
    }
    if !start {
        graph.push_point(rep)?;
    }
    Ok(())
}

/// Walks the chain of path pixels that starts at `q` (a neighbour of node pixel `p`), marking and
/// pushing its pixels, up to the node pixel that ends it; pushes that end and returns its node.
fn trace<const W: usize, const H: usize>(
    s: &[bool],
    class: &mut [u8],
    node: &mut [u32],
    graph: &mut SkeletonGraph,
    p: usize,
    q: usize,
) -> Result<u32, GraphError> {
    let (mut prev, mut cur) = (p, q);
    for _ in 0..W * H {
        if class[cur] == END || class[cur] == JUNCTION {
            let b = node[cur];
            push_end(graph, b, pos::<W>(cur), false)?;
            return Ok(b);
        }
        if class[cur] != PATH {
            break; // a visited path pixel: only a malformed chain gets here
        }
        class[cur] |= VISITED;
        graph.push_point(pos::<W>(cur))?;
        let c = code::<W, H>(s, cur);
        let mut next = None;
        for k in 0..8 {
            if c & (1 << k) != 0 {
                let j = step::<W>(cur, k);
                if j != prev && next.is_none() {
                    next = Some(j);
                }
            }
        }
        match next {
            Some(j) => {
                prev = cur;
                cur = j;
            }
            None => break,
        }
    }
    // The chain ended without reaching a node (three path pixels in a triangle): anchor it.
    let last = graph.points[graph.n_points as usize - 1];
    let b = graph.add_node(NodeKind::Other, last)?;
    Ok(b)
}

#[cfg(test)]
#[path = "graph_tests.rs"]
mod tests;
