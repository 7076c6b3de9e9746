//! Shortest paths between skeleton graph nodes (Dijkstra with a bounded binary heap).

use super::{GraphError, SkeletonGraph};
use crate::config::{MAX_GRAPH_EDGES, MAX_GRAPH_NODES};

const REVERSED: u32 = 1 << 31;
const NONE: u32 = u32::MAX;
const HEAP_CAP: usize = 2 * MAX_GRAPH_EDGES + 1;

/// A shortest path of a [`SkeletonGraph`] (the edges walked, in order) together with the scratch
/// memory [`SkeletonGraph::shortest_path`] needs. All-zero is a valid empty path.
#[derive(Clone)]
pub struct GraphPath {
    edges: [u32; MAX_GRAPH_NODES],
    n_edges: u32,
    length: f32,
    dist: [f32; MAX_GRAPH_NODES],
    prev: [u32; MAX_GRAPH_NODES],
    adj_start: [u32; MAX_GRAPH_NODES + 1],
    adj: [u32; 2 * MAX_GRAPH_EDGES],
    heap: [(f32, u32); HEAP_CAP],
}

impl Default for GraphPath {
    fn default() -> Self {
        Self::new()
    }
}

impl GraphPath {
    /// An empty path. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            edges: [0; MAX_GRAPH_NODES],
            n_edges: 0,
            length: 0.0,
            dist: [0.0; MAX_GRAPH_NODES],
            prev: [0; MAX_GRAPH_NODES],
            adj_start: [0; MAX_GRAPH_NODES + 1],
            adj: [0; 2 * MAX_GRAPH_EDGES],
            heap: [(0.0, 0); HEAP_CAP],
        }
    }

    /// Length of the path in pixels (sum of its edges' lengths).
    pub fn length(&self) -> f32 {
        self.length
    }

    /// Number of edges walked.
    pub fn num_edges(&self) -> usize {
        self.n_edges as usize
    }

    /// Step `i`: the edge index and whether it is walked from its second node to its first.
    pub fn edge(&self, i: usize) -> Option<(usize, bool)> {
        (i < self.num_edges()).then(|| {
            let e = self.edges[i];
            ((e & !REVERSED) as usize, e & REVERSED != 0)
        })
    }

    /// The pixels of the path in order, each node pixel once (`graph` is the graph the path was
    /// found in).
    pub fn pixels<'a>(&'a self, graph: &'a SkeletonGraph) -> impl Iterator<Item = [u16; 2]> + 'a {
        (0..self.num_edges()).flat_map(move |k| {
            let (e, rev) = self.edge(k).unwrap_or((usize::MAX, false));
            let pts = graph.edge_points(e);
            let n = pts.len();
            let skip = usize::from(k > 0);
            (skip..n).map(move |j| if rev { pts[n - 1 - j] } else { pts[j] })
        })
    }

    fn heap_push(&mut self, len: &mut usize, item: (f32, u32)) -> Result<(), GraphError> {
        if *len >= HEAP_CAP {
            return Err(GraphError::TooManyEdges);
        }
        let mut i = *len;
        self.heap[i] = item;
        *len += 1;
        while i > 0 {
            let parent = (i - 1) / 2;
            if less(self.heap[i], self.heap[parent]) {
                self.heap.swap(i, parent);
                i = parent;
            } else {
                break;
            }
        }
        Ok(())
    }

    fn heap_pop(&mut self, len: &mut usize) -> Option<(f32, u32)> {
        if *len == 0 {
            return None;
        }
        let top = self.heap[0];
        *len -= 1;
        self.heap[0] = self.heap[*len];
        let mut i = 0;
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            let mut m = i;
            if l < *len && less(self.heap[l], self.heap[m]) {
                m = l;
            }
            if r < *len && less(self.heap[r], self.heap[m]) {
                m = r;
            }
            if m == i {
                break;
            }
            self.heap.swap(i, m);
            i = m;
        }
        Some(top)
    }
}

/// Heap order: distance, then node index (deterministic ties).
fn less(a: (f32, u32), b: (f32, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

impl SkeletonGraph {
    /// Shortest path (by path length in pixels) from node `from` to node `to` into `out`
    /// (typically between two end points). Returns its length. Unconnected nodes are
    /// [`GraphError::NoPath`]; an index out of range is [`GraphError::BadNode`]. At most
    /// `2·E + 1` heap entries and `O((V + E)·log E)` work.
    pub fn shortest_path(
        &self,
        from: usize,
        to: usize,
        out: &mut GraphPath,
    ) -> Result<f32, GraphError> {
        out.n_edges = 0;
        out.length = 0.0;
        let (nv, ne) = (self.num_nodes(), self.num_edges());
        if from >= nv || to >= nv {
            return Err(GraphError::BadNode);
        }
        // Adjacency lists (counting sort of edge ends by node).
        out.adj_start[..=nv].fill(0);
        for e in &self.edge_nodes[..ne] {
            out.adj_start[e[0] as usize + 1] += 1;
            out.adj_start[e[1] as usize + 1] += 1;
        }
        for v in 0..nv {
            out.adj_start[v + 1] += out.adj_start[v];
        }
        out.prev[..nv].copy_from_slice(&out.adj_start[..nv]);
        for (i, e) in self.edge_nodes[..ne].iter().enumerate() {
            for (end, flag) in [(e[0], 0), (e[1], REVERSED)] {
                let slot = &mut out.prev[end as usize];
                out.adj[*slot as usize] = i as u32 | flag;
                *slot += 1;
            }
        }
        out.dist[..nv].fill(f32::INFINITY);
        out.prev[..nv].fill(NONE);
        out.dist[from] = 0.0;
        let mut len = 0usize;
        out.heap_push(&mut len, (0.0, from as u32))?;
        while let Some((d, v)) = out.heap_pop(&mut len) {
            let v = v as usize;
            if d > out.dist[v] {
                continue;
            }
            if v == to {
                break;
            }
            for slot in out.adj_start[v]..out.adj_start[v + 1] {
                let a = out.adj[slot as usize];
                let e = (a & !REVERSED) as usize;
                // An end stored with REVERSED is the edge's second node: walk it backwards.
                let w = self.edge_nodes[e][if a & REVERSED != 0 { 0 } else { 1 }] as usize;
                let nd = d + self.edge_length[e];
                if nd < out.dist[w] {
                    out.dist[w] = nd;
                    out.prev[w] = a;
                    out.heap_push(&mut len, (nd, w as u32))?;
                }
            }
        }
        if !out.dist[to].is_finite() {
            return Err(GraphError::NoPath);
        }
        // Walk back from `to`, then reverse the steps in place.
        let (mut v, mut n) = (to, 0usize);
        while v != from && n < nv {
            let a = out.prev[v];
            let e = (a & !REVERSED) as usize;
            out.edges[n] = a;
            n += 1;
            v = self.edge_nodes[e][if a & REVERSED != 0 { 1 } else { 0 }] as usize;
        }
        out.edges[..n].reverse();
        out.n_edges = n as u32;
        out.length = out.dist[to];
        Ok(out.length)
    }
}
