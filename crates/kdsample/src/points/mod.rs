//! Point trees of any dimension in float64, for nearest-neighbour, radius and pair queries that are
//! exact: the answers testing every point gives, distances computed as a brute force computes them (the
//! same operations in the same order, [`Metric::reduced`]), ties in distance broken by the lower index.
//!
//! The tree follows scipy's `cKDTree` (median split of the widest coordinate, points below the split on
//! the left and the rest on the right, node boxes fitted to their points, points stored in leaf order),
//! so `kdsample.spatial` can stand in for it; periodic boxes (`boxsize`) are supported as scipy's are.
//! Exactness rests on one fact: rounding is monotonic, so a box's distance computed coordinate by
//! coordinate is never more than a point's inside it (nor its far distance less), and a node is skipped
//! or taken whole only when that holds strictly. Periodic boxes skip nodes with a margin instead.

mod ball;
mod build;
mod knn;
mod metric;

pub use knn::Scratch;
pub use metric::Metric;

/// A k-d tree over `n` points of `dim` coordinates each, in float64, the caller's indices kept.
#[derive(Clone, Debug)]
pub struct PointIndex {
    dim: usize,
    /// The points in the leaves' order, row-major (`dim` values each).
    sorted: Vec<f64>,
    /// The caller's index of each point in `sorted`.
    perm: Vec<u32>,
    /// Flat node array, depth first: an inner node's left child follows it.
    nodes: Vec<Node>,
    /// Each node's box of its points (compact), `2 * dim` values: the lows, then the highs.
    boxes: Vec<f64>,
    leafsize: usize,
    /// The periodic box's size per coordinate (0: not periodic), when there is one.
    period: Option<Vec<f64>>,
}

/// A node over the leaf order's points `a..b`: a leaf (`axis == LEAF`), or an inner node splitting
/// `axis` at `split` (points below it on the left), its left child the next node, its right `right`.
#[derive(Clone, Copy, Debug)]
struct Node {
    split: f64,
    axis: u32,
    right: u32,
    a: u32,
    b: u32,
}

const LEAF: u32 = u32::MAX;

/// Why a point set cannot be indexed.
#[derive(Debug, Clone, PartialEq)]
pub enum PointsError {
    /// `data.len()` is not a multiple of `dim`, or `dim` is 0 with points given.
    Shape { len: usize, dim: usize },
    /// Point `index` has a coordinate that is NaN or infinite.
    NonFinite { index: usize },
    /// More points than 32-bit indices hold.
    TooMany { n: usize },
    /// `leafsize` must be at least 1.
    LeafSize,
    /// A periodic box needs one non-negative finite size per coordinate.
    BoxSize,
    /// Point `index`'s coordinate `axis` is outside the periodic box `[0, size)`.
    OutsideBox { index: usize, axis: usize },
}

impl std::fmt::Display for PointsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PointsError::Shape { len, dim } => write!(f, "{len} coordinates do not make points of {dim} coordinates"),
            PointsError::NonFinite { index } => write!(f, "point {index} has a non-finite coordinate"),
            PointsError::TooMany { n } => write!(f, "{n} points: at most {} are supported", u32::MAX),
            PointsError::LeafSize => write!(f, "leafsize must be at least 1"),
            PointsError::BoxSize => write!(f, "boxsize needs one finite size >= 0 per coordinate"),
            PointsError::OutsideBox { index, axis } => {
                write!(f, "point {index}'s coordinate {axis} is outside the periodic box [0, boxsize)")
            }
        }
    }
}

impl std::error::Error for PointsError {}

impl PointIndex {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.perm.len()
    }

    pub fn is_empty(&self) -> bool {
        self.perm.is_empty()
    }

    /// Coordinates per point.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Largest number of points in a leaf.
    pub fn leafsize(&self) -> usize {
        self.leafsize
    }

    /// Number of nodes, leaves included.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The periodic box's sizes (0: that coordinate is not periodic), if the tree has one.
    pub fn period(&self) -> Option<&[f64]> {
        self.period.as_deref()
    }

    /// Point `i` (the caller's index) as built from.
    pub fn point(&self, i: usize) -> Vec<f64> {
        let j = self.perm.iter().position(|&p| p as usize == i).expect("index in range");
        self.sorted[j * self.dim..(j + 1) * self.dim].to_vec()
    }

    /// The caller's indices in leaf order, and the points in that order (row-major): for walking every
    /// point of one tree against another.
    pub fn leaf_order(&self) -> (&[u32], &[f64]) {
        (&self.perm, &self.sorted)
    }

    /// The nodes, depth first (a node's left child follows it), as (split axis or None for a leaf, split
    /// value, leaf-order range `a..b`, right child): for views of the tree's structure.
    pub fn node_table(&self) -> impl Iterator<Item = (Option<usize>, f64, usize, usize, usize)> + '_ {
        self.nodes.iter().map(|n| {
            let axis = (n.axis != LEAF).then_some(n.axis as usize);
            (axis, n.split, n.a as usize, n.b as usize, n.right as usize)
        })
    }

    /// The lows and highs of every coordinate over all points (empty for no points).
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        if self.nodes.is_empty() {
            return (&[], &[]);
        }
        (&self.boxes[..self.dim], &self.boxes[self.dim..2 * self.dim])
    }

    /// `q` moved into the periodic box (scipy's `wrap_position`), or as it is without one.
    pub fn wrap(&self, q: &[f64], out: &mut Vec<f64>) {
        out.clear();
        match &self.period {
            None => out.extend_from_slice(q),
            Some(l) => out.extend(q.iter().zip(l).map(|(&x, &l)| metric::wrap_position(x, l))),
        }
    }
}
