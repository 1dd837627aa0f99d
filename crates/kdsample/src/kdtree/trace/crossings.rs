//! Every hit along a ray, not just the closest: the walk behind counting and listing intersections
//! and the inside test. Each triangle counts once, and a ray through an edge or vertex that several
//! triangles share counts them by the tie rule of [`WatertightRay::intersect_once`].

use glam::Vec3;

use super::traverse::NoCounters;
use crate::geometry::{Hit, Ray, WatertightRay};
use crate::kdtree::KdTree;

/// Every triangle of `tris` (indexed as the tree's primitives) that `ray` hits within `[ray.t_min,
/// ray.t_max]` under the tie rule, into `hits` (cleared first), sorted by `t`, then by index: the
/// plain walk over a [`KdTree`], one scalar test per triangle. [`crate::TriangleAccel::all_hits`] is the
/// same walk with the kernels' wide tests, which [`crate::Accel`]'s queries use.
///
/// The walk visits every leaf the ray passes (nothing is pruned: there is no closest hit to stop at)
/// and a triangle in several of them is kept once.
pub fn all_hits(tree: &KdTree, tris: &[[Vec3; 3]], ray: &Ray, hits: &mut Vec<Hit>) {
    hits.clear();
    let wt = WatertightRay::new(ray);
    let prims = tree.prim_indices();
    let mut t_end = ray.t_max;
    tree.traverse(ray, &mut t_end, &mut NoCounters, |data: usize, count: usize, _: &mut f32, _: &mut NoCounters| {
        for &p in &prims[data..data + count] {
            let [a, b, c] = tris[p as usize];
            if let Some((t, u, v)) = wt.intersect_once(a, b, c, ray.t_min, ray.t_max) {
                hits.push(Hit { t, prim: p, u, v });
            }
        }
        false
    });
    sort_unique(hits);
}

/// [`all_hits`] by testing every triangle: the reference the tree must agree with.
pub fn brute_all_hits(tris: &[[Vec3; 3]], ray: &Ray, hits: &mut Vec<Hit>) {
    hits.clear();
    let wt = WatertightRay::new(ray);
    for (p, [a, b, c]) in tris.iter().enumerate() {
        if let Some((t, u, v)) = wt.intersect_once(*a, *b, *c, ray.t_min, ray.t_max) {
            hits.push(Hit { t, prim: p as u32, u, v });
        }
    }
    sort_unique(hits);
}

/// Sorts by (t, index) and drops repeats of a triangle (met in several leaves, always with the same
/// bits, so its copies are neighbours after the sort).
pub(crate) fn sort_unique(hits: &mut Vec<Hit>) {
    hits.sort_unstable_by(|a, b| a.t.total_cmp(&b.t).then(a.prim.cmp(&b.prim)));
    hits.dedup_by_key(|h| h.prim);
}
