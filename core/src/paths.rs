//! Ordered 2D paths of one view: the input of matching.
//!
//! A [`PathSet`] holds up to [`MAX_PATHS`] ordered pixel paths with [`MAX_PATH_POINTS`] points
//! in all, in pixel coordinates (column `u`, row `v`, pixel centres at integers). Each path runs
//! from one skeleton node to another; its two ends carry [`NodeKind`] flags (a vessel tip or a
//! junction), because tips are the stable anchors of matching (paper A, section 2.4) while
//! junctions are not. The pipeline fills a `PathSet` from its skeleton graph (one path per graph
//! edge); matching never sees the graph itself.

use crate::config::{MAX_PATHS, MAX_PATH_POINTS};
use core::fmt;

/// What a path end is attached to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NodeKind {
    /// A free end of the skeleton (degree 1): a vessel tip or where a vessel leaves the image.
    Endpoint,
    /// A junction (degree ≥ 3): a bifurcation or a crossing of two projected vessels.
    Junction,
    /// Anything else (an isolated loop closure, a cut made by the caller).
    Other,
}

impl NodeKind {
    pub(crate) const fn code(self) -> u8 {
        match self {
            Self::Endpoint => 1,
            Self::Junction => 2,
            Self::Other => 0,
        }
    }

    pub(crate) const fn from_code(c: u8) -> Self {
        match c {
            1 => Self::Endpoint,
            2 => Self::Junction,
            _ => Self::Other,
        }
    }
}

/// Why a path could not be stored.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PathError {
    /// [`MAX_PATHS`] paths are already stored.
    TooManyPaths,
    /// The points would exceed [`MAX_PATH_POINTS`].
    TooManyPoints,
    /// A path needs at least two points.
    TooShort,
    /// A coordinate is NaN or infinite.
    NonFinite,
}

impl fmt::Display for PathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TooManyPaths => "too many paths for the path set capacity",
            Self::TooManyPoints => "too many path points for the path set capacity",
            Self::TooShort => "a path needs at least two points",
            Self::NonFinite => "non-finite path coordinate",
        })
    }
}

impl core::error::Error for PathError {}

/// Up to [`MAX_PATHS`] ordered 2D paths of one view, [`MAX_PATH_POINTS`] points in all.
///
/// Plain arrays only: the all-zero value is a valid empty set, so it can live in a `static` or be
/// allocated zeroed on the host. Points are `[u, v]` pixels (`f32` is exact for skeleton pixels and
/// leaves sub-pixel room for smoothed paths). Each point may carry the vessel's width there
/// ([`Self::widths_mut`], pixels; 0, as pushed, is unknown), which matching compares between views.
#[derive(Clone)]
pub struct PathSet {
    points: [[f32; 2]; MAX_PATH_POINTS],
    widths: [f32; MAX_PATH_POINTS],
    start: [u32; MAX_PATHS],
    len: [u32; MAX_PATHS],
    ends: [[u8; 2]; MAX_PATHS],
    n_paths: u32,
    n_points: u32,
}

impl Default for PathSet {
    fn default() -> Self {
        Self::new()
    }
}

impl PathSet {
    /// An empty path set (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            points: [[0.0; 2]; MAX_PATH_POINTS],
            widths: [0.0; MAX_PATH_POINTS],
            start: [0; MAX_PATHS],
            len: [0; MAX_PATHS],
            ends: [[0; 2]; MAX_PATHS],
            n_paths: 0,
            n_points: 0,
        }
    }

    /// Makes this set a copy of `other`, in place (copying only the stored points and paths;
    /// no set-sized value on the stack).
    pub fn copy_from(&mut self, other: &PathSet) {
        let (np, nq) = (other.num_paths(), other.num_points());
        self.points[..nq].copy_from_slice(&other.points[..nq]);
        self.widths[..nq].copy_from_slice(&other.widths[..nq]);
        self.start[..np].copy_from_slice(&other.start[..np]);
        self.len[..np].copy_from_slice(&other.len[..np]);
        self.ends[..np].copy_from_slice(&other.ends[..np]);
        self.n_paths = other.n_paths;
        self.n_points = other.n_points;
    }

    /// Removes every path.
    pub fn clear(&mut self) {
        self.n_paths = 0;
        self.n_points = 0;
    }

    /// Number of stored paths.
    pub fn num_paths(&self) -> usize {
        self.n_paths as usize
    }

    /// Number of stored points, all paths together.
    pub fn num_points(&self) -> usize {
        self.n_points as usize
    }

    /// `true` when no path is stored.
    pub fn is_empty(&self) -> bool {
        self.n_paths == 0
    }

    /// Appends a path of `[u, v]` pixel points, ordered from its `start` node to its `end` node.
    /// Returns the path's index. A full set or a bad point is an `Err` and leaves the set unchanged.
    pub fn push(
        &mut self,
        points: &[[f32; 2]],
        start: NodeKind,
        end: NodeKind,
    ) -> Result<usize, PathError> {
        self.push_iter(points.iter().copied(), start, end)
    }

    /// Appends a path of integer pixel positions `[u, v]` (a skeleton graph edge).
    pub fn push_pixels(
        &mut self,
        pixels: &[[u16; 2]],
        start: NodeKind,
        end: NodeKind,
    ) -> Result<usize, PathError> {
        self.push_iter(
            pixels.iter().map(|p| [f32::from(p[0]), f32::from(p[1])]),
            start,
            end,
        )
    }

    /// Appends a path from an iterator of `[u, v]` points (at most [`MAX_PATH_POINTS`] are read).
    pub fn push_iter(
        &mut self,
        points: impl IntoIterator<Item = [f32; 2]>,
        start: NodeKind,
        end: NodeKind,
    ) -> Result<usize, PathError> {
        let idx = self.n_paths as usize;
        if idx >= MAX_PATHS {
            return Err(PathError::TooManyPaths);
        }
        let first = self.n_points as usize;
        let mut n = first;
        for p in points {
            if n >= MAX_PATH_POINTS {
                return Err(PathError::TooManyPoints);
            }
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(PathError::NonFinite);
            }
            self.points[n] = p;
            self.widths[n] = 0.0;
            n += 1;
        }
        if n - first < 2 {
            return Err(PathError::TooShort);
        }
        self.start[idx] = first as u32;
        self.len[idx] = (n - first) as u32;
        self.ends[idx] = [start.code(), end.code()];
        self.n_paths += 1;
        self.n_points = n as u32;
        Ok(idx)
    }

    /// The vessel width at each point of path `i`, pixels (0: unknown; empty for an index out of
    /// range).
    pub fn widths(&self, i: usize) -> &[f32] {
        if i >= self.num_paths() {
            return &[];
        }
        let s = self.start[i] as usize;
        &self.widths[s..s + self.len[i] as usize]
    }

    /// The widths of path `i`, to set.
    pub fn widths_mut(&mut self, i: usize) -> &mut [f32] {
        if i >= self.num_paths() {
            return &mut [];
        }
        let s = self.start[i] as usize;
        &mut self.widths[s..s + self.len[i] as usize]
    }

    /// The points of path `i` (empty for an index out of range).
    pub fn path(&self, i: usize) -> &[[f32; 2]] {
        if i >= self.num_paths() {
            return &[];
        }
        let s = self.start[i] as usize;
        &self.points[s..s + self.len[i] as usize]
    }

    /// Index of the first point of path `i` in [`PathSet::all_points`].
    pub fn path_start(&self, i: usize) -> usize {
        if i >= self.num_paths() {
            return self.num_points();
        }
        self.start[i] as usize
    }

    /// The node kinds at the start and at the end of path `i`.
    pub fn ends(&self, i: usize) -> [NodeKind; 2] {
        if i >= self.num_paths() {
            return [NodeKind::Other; 2];
        }
        let e = self.ends[i];
        [NodeKind::from_code(e[0]), NodeKind::from_code(e[1])]
    }

    /// Marks as [`NodeKind::Other`] (a cut) every [`NodeKind::Endpoint`] end that lies within
    /// `margin_px` of the border of a `width`×`height` image (pixel centres at `0..width`): a
    /// vessel that leaves the field of view ends there, which is no vessel tip, and the two
    /// views cut it at different points. Returns the number of ends marked.
    pub fn cut_ends_at_border(&mut self, width: usize, height: usize, margin_px: f32) -> usize {
        let (w, h) = (width as f32 - 1.0, height as f32 - 1.0);
        let mut n = 0;
        for i in 0..self.num_paths() {
            let (s, len) = (self.start[i] as usize, self.len[i] as usize);
            for (e, at) in [s, s + len - 1].into_iter().enumerate() {
                let [u, v] = self.points[at];
                let gap = u.min(v).min(w - u).min(h - v);
                if self.ends[i][e] == NodeKind::Endpoint.code() && gap <= margin_px {
                    self.ends[i][e] = NodeKind::Other.code();
                    n += 1;
                }
            }
        }
        n
    }

    /// Every stored point, paths one after the other in insertion order.
    pub fn all_points(&self) -> &[[f32; 2]] {
        &self.points[..self.num_points()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_and_read_back() {
        let mut s = PathSet::new();
        let a = s
            .push(
                &[[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]],
                NodeKind::Endpoint,
                NodeKind::Junction,
            )
            .unwrap();
        let b = s
            .push_pixels(&[[5, 5], [6, 6]], NodeKind::Junction, NodeKind::Endpoint)
            .unwrap();
        assert_eq!((a, b), (0, 1));
        assert_eq!(s.num_paths(), 2);
        assert_eq!(s.num_points(), 5);
        assert_eq!(s.path(1), &[[5.0, 5.0], [6.0, 6.0]]);
        assert_eq!(s.ends(0), [NodeKind::Endpoint, NodeKind::Junction]);
        assert_eq!(s.path_start(1), 3);
        assert!(s.path(7).is_empty());
    }

    #[test]
    fn ends_at_the_border_are_cuts_not_tips() {
        let mut p = PathSet::new();
        // A tip 2 px from the right border, another in the middle; a junction at the border.
        p.push(
            &[[253.0, 100.0], [200.0, 100.0]],
            NodeKind::Endpoint,
            NodeKind::Endpoint,
        )
        .unwrap();
        p.push(
            &[[0.0, 50.0], [40.0, 60.0]],
            NodeKind::Junction,
            NodeKind::Endpoint,
        )
        .unwrap();
        p.push(
            &[[100.0, 7.0], [100.0, 250.0]],
            NodeKind::Endpoint,
            NodeKind::Endpoint,
        )
        .unwrap();
        assert_eq!(p.cut_ends_at_border(256, 256, 8.0), 3);
        assert_eq!(p.ends(0), [NodeKind::Other, NodeKind::Endpoint]);
        assert_eq!(p.ends(1), [NodeKind::Junction, NodeKind::Endpoint]);
        assert_eq!(p.ends(2), [NodeKind::Other, NodeKind::Other]);
        // Nothing left to cut; points untouched.
        assert_eq!(p.cut_ends_at_border(256, 256, 8.0), 0);
        assert_eq!(p.path(2), &[[100.0, 7.0], [100.0, 250.0]]);
    }

    #[test]
    fn bad_input_leaves_set_unchanged() {
        let mut s = PathSet::new();
        assert_eq!(
            s.push(&[[0.0, 0.0]], NodeKind::Other, NodeKind::Other),
            Err(PathError::TooShort)
        );
        assert_eq!(
            s.push(
                &[[0.0, 0.0], [f32::NAN, 1.0]],
                NodeKind::Other,
                NodeKind::Other
            ),
            Err(PathError::NonFinite)
        );
        assert!(s.is_empty());
        let many = (0..MAX_PATH_POINTS + 1).map(|i| [i as f32, 0.0]);
        assert_eq!(
            s.push_iter(many, NodeKind::Other, NodeKind::Other),
            Err(PathError::TooManyPoints)
        );
        assert_eq!(s.num_points(), 0);
        for _ in 0..MAX_PATHS {
            s.push(&[[0.0, 0.0], [1.0, 1.0]], NodeKind::Other, NodeKind::Other)
                .unwrap();
        }
        assert_eq!(
            s.push(&[[0.0, 0.0], [1.0, 1.0]], NodeKind::Other, NodeKind::Other),
            Err(PathError::TooManyPaths)
        );
    }
}
