//! Building a [`PointIndex`] as scipy's `cKDTree` does by default (`balanced_tree=True`,
//! `compact_nodes=True`): each node's box fitted to its points, split on its widest coordinate at the
//! median value, the points below it on the left and the others on the right (so the two sides never
//! overlap on that coordinate), the split moved up to the next float above the minimum when no point is
//! below the median; a leaf at `leafsize` points or fewer, or where all the node's points are the same.

use super::{LEAF, Node, PointIndex, PointsError};

impl PointIndex {
    /// The tree over `data`: `n = data.len() / dim` points, row-major. Zero points give an empty tree.
    pub fn build(data: &[f64], dim: usize, leafsize: usize) -> Result<PointIndex, PointsError> {
        Self::build_in(data, dim, leafsize, None)
    }

    /// The tree in a periodic box of `period[i]` along coordinate `i` (0: that coordinate is not periodic);
    /// every coordinate must lie in `[0, period[i])`. Distances are then taken the short way round.
    pub fn build_periodic(
        data: &[f64],
        dim: usize,
        leafsize: usize,
        period: &[f64],
    ) -> Result<PointIndex, PointsError> {
        if period.len() != dim || period.iter().any(|l| !l.is_finite() || *l < 0.0) {
            return Err(PointsError::BoxSize);
        }
        Self::build_in(data, dim, leafsize, Some(period))
    }

    /// [`Self::build`] with every split at the exact median, large nodes included (scipy's own rule): the
    /// same answers, for measuring what the sampled splits save.
    pub fn build_exact_median(data: &[f64], dim: usize, leafsize: usize) -> Result<PointIndex, PointsError> {
        Self::build_with(data, dim, leafsize, None, false)
    }

    fn build_in(data: &[f64], dim: usize, leafsize: usize, period: Option<&[f64]>) -> Result<PointIndex, PointsError> {
        Self::build_with(data, dim, leafsize, period, true)
    }

    fn build_with(
        data: &[f64],
        dim: usize,
        leafsize: usize,
        period: Option<&[f64]>,
        sampled: bool,
    ) -> Result<PointIndex, PointsError> {
        if leafsize == 0 {
            return Err(PointsError::LeafSize);
        }
        if (dim == 0 && !data.is_empty()) || (dim > 0 && !data.len().is_multiple_of(dim)) {
            return Err(PointsError::Shape { len: data.len(), dim });
        }
        let n = data.len().checked_div(dim).unwrap_or(0);
        if n > u32::MAX as usize - 1 {
            return Err(PointsError::TooMany { n });
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(PointsError::NonFinite { index: i / dim });
        }
        if let Some(l) = period {
            for (i, v) in data.iter().enumerate() {
                let l = l[i % dim];
                if l > 0.0 && !(0.0..l).contains(v) {
                    return Err(PointsError::OutsideBox { index: i / dim, axis: i % dim });
                }
            }
        }
        // The points are moved with their indices (row and index swapped together): every pass over a
        // node's points reads memory in order, where an index array would jump about the input.
        let mut sorted = data.to_vec();
        let mut perm: Vec<u32> = (0..n as u32).collect();
        let b = Builder { dim, leafsize, sampled };
        let (mut nodes, mut boxes) = (Vec::new(), Vec::new());
        if n > 0 {
            b.subtree(&mut sorted, &mut perm, 0, &mut nodes, &mut boxes, &mut Vec::new());
        }
        // A periodic tree with no periodic coordinate is an ordinary one (scipy: `boxsize=0`).
        let period = period.filter(|l| l.iter().any(|&l| l > 0.0)).map(<[f64]>::to_vec);
        Ok(PointIndex { dim, sorted, perm, nodes, boxes, leafsize, period })
    }
}

/// Below this many points a subtree is built on the calling thread.
const PARALLEL_MIN: usize = 32 * 1024;

/// Above this many points a node's split is the median of a sample of [`SAMPLE`] of its points (the
/// thesis's idea: choose from a sample, partition all once), below it the exact median.
const SAMPLED_MIN: usize = 16 * 1024;
const SAMPLE: usize = 1023;

struct Builder {
    dim: usize,
    leafsize: usize,
    /// Large nodes split at a sample's median ([`SAMPLED_MIN`]), else every node at the exact median.
    sampled: bool,
}

impl Builder {
    /// Appends the subtree over the rows `pts` (indices `idx`; the leaf order's `start..`) to `nodes` and
    /// `boxes`, depth first, child indices counted in `nodes`; `keys` is scratch space. The rows end in
    /// leaf order. The halves of large nodes are built in parallel, the right one into its own arrays,
    /// appended after the left.
    fn subtree(
        &self,
        pts: &mut [f64],
        idx: &mut [u32],
        start: usize,
        nodes: &mut Vec<Node>,
        boxes: &mut Vec<f64>,
        keys: &mut Vec<f64>,
    ) {
        let dim = self.dim;
        let n = idx.len();
        let me = nodes.len();
        // The node's box, fitted to its points, written in place.
        let at = boxes.len();
        boxes.extend(std::iter::repeat_n(f64::INFINITY, dim));
        boxes.extend(std::iter::repeat_n(f64::NEG_INFINITY, dim));
        {
            let (lo, hi) = boxes[at..].split_at_mut(dim);
            for p in pts.chunks_exact(dim) {
                for a in 0..dim {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        let (lo, hi) = boxes[at..].split_at(dim);
        // The first coordinate of the largest spread, as scipy picks it.
        let (axis, spread) = (0..dim).map(|a| (a, hi[a] - lo[a])).fold((0, 0.0), |b, c| if c.1 > b.1 { c } else { b });
        let low = lo[axis];
        let (a, b) = (start as u32, (start + n) as u32);
        nodes.push(Node { split: 0.0, axis: LEAF, right: 0, a, b });
        if n <= self.leafsize || spread <= 0.0 {
            return;
        }
        // The median value (of a sample, for large nodes); the points below it go left, so the
        // minimum's points go left whenever the median is above it.
        let step = if self.sampled && n > SAMPLED_MIN { n / SAMPLE } else { 1 };
        keys.clear();
        keys.extend(pts.chunks_exact(dim).step_by(step).map(|p| p[axis]));
        let mid = keys.len() / 2;
        let mut split = *keys.select_nth_unstable_by(mid, f64::total_cmp).1;
        let mut p = partition(pts, idx, dim, axis, split);
        if p == 0 {
            // The median is the minimum: split just above it (the spread is positive, so some are above).
            split = low.next_up();
            p = partition(pts, idx, dim, axis, split);
        }
        let (lp, rp) = pts.split_at_mut(p * dim);
        let (li, ri) = idx.split_at_mut(p);
        let right = if n >= PARALLEL_MIN {
            let (_, (rn, rb)) = rayon::join(
                || self.subtree(lp, li, start, nodes, boxes, keys),
                || {
                    let (mut rn, mut rb) = (Vec::new(), Vec::new());
                    self.subtree(rp, ri, start + p, &mut rn, &mut rb, &mut Vec::new());
                    (rn, rb)
                },
            );
            let offset = nodes.len() as u32;
            nodes.extend(rn.into_iter().map(|mut x| {
                if x.axis != LEAF {
                    x.right += offset;
                }
                x
            }));
            boxes.extend(rb);
            offset
        } else {
            self.subtree(lp, li, start, nodes, boxes, keys);
            let right = nodes.len() as u32;
            self.subtree(rp, ri, start + p, nodes, boxes, keys);
            right
        };
        nodes[me] = Node { split, axis: axis as u32, right, a, b };
    }
}
/// Moves the rows (and their indices) whose coordinate `axis` is below `split` to the front, in no
/// particular order; returns how many.
fn partition(pts: &mut [f64], idx: &mut [u32], dim: usize, axis: usize, split: f64) -> usize {
    let (mut i, mut j) = (0, idx.len());
    loop {
        while i < j && pts[i * dim + axis] < split {
            i += 1;
        }
        while i < j && pts[(j - 1) * dim + axis] >= split {
            j -= 1;
        }
        if i + 1 >= j {
            return i;
        }
        j -= 1;
        for c in 0..dim {
            pts.swap(i * dim + c, j * dim + c);
        }
        idx.swap(i, j);
        i += 1;
    }
}
