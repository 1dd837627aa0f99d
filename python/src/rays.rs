//! `KdTree`'s ray queries, after Open3D's `RaycastingScene`: the closest hit, occlusion, and every
//! crossing (counted or listed). Rays are read once ([`RayArgs`]), traced without the GIL on the tree's
//! threads (or `nthreads`), and answered in numpy arrays shaped like the rays' leading axes. An
//! untraceable ray (zero direction, non-finite value) and a tree without triangles answer misses.

use kd::kdtree::packet::LANES as PACKET;
use kd::{Ray, RayHit, StartLeaf};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use crate::arrays::{RayArgs, RayView, read_starts};
use crate::results::{Columns, INVALID_ID, shaped};
use crate::tree::{KdTree, Target};

/// Rays per parallel task.
const CHUNK: usize = 1024;

/// Up to 8 rays from `first` on, the last repeated to fill the packet.
#[inline]
fn packet(rays: &RayView<'_>, first: usize, m: usize) -> [Ray; PACKET] {
    std::array::from_fn(|j| rays.ray(first + j.min(m - 1)))
}

#[pymethods]
impl KdTree {
    /// Closest hits of `rays` (..., 6): origin, direction; float32 is read in place, float64 and
    /// lists are converted) within [tnear, tfar] (floats, or one value per ray; default 0 and inf).
    /// Returns a dict like Open3D's `cast_rays`, shaped like the rays' leading axes: `t_hit` (inf
    /// where missed), `geometry_ids` and `primitive_ids` (uint32, 2^32 - 1 where missed; primitive ids
    /// index the faces given), `primitive_uvs` (..., 2) and `primitive_normals` (..., 3, unit, zero where
    /// missed), and `start_leaves` (uint32: the tree leaf holding each hit's point, 2^32 - 1 where missed
    /// or when `start_leaves` was given). Pass them as `start_leaves` with rays that leave those hits
    /// (shadow rays to `test_occlusion`, bounce rays here): each then starts in that leaf instead of at
    /// the root. Starts never change an answer, only the speed. A ray with a zero direction or a
    /// non-finite value is a miss.
    #[pyo3(signature = (rays, tnear=None, tfar=None, start_leaves=None, nthreads=0))]
    fn cast_rays<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        start_leaves: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let rays = args.view();
        let n = rays.len();
        let starts = read_starts(start_leaves, n)?;
        let mut hits = Columns::misses(n);
        let mut leaves = vec![INVALID_ID; n];
        self.run(py, nthreads, || {
            hits.chunks_mut(CHUNK).zip(leaves.par_chunks_mut(CHUNK)).enumerate().for_each(|(c, (mut rows, lf))| {
                let (first, len) = (c * CHUNK, lf.len());
                let mut put = |k: usize, (hit, leaf): (Option<RayHit>, StartLeaf)| {
                    if let Some(h) = hit {
                        rows.put(k, &h);
                        lf[k] = leaf.0;
                    }
                };
                let accel = match target {
                    Target::Surface(a) => a,
                    Target::Spheres(s) => {
                        return (0..len).for_each(|k| put(k, (s.closest_hit(&rays.ray(first + k)), StartLeaf::NONE)));
                    }
                    Target::Nothing => return,
                };
                match &starts {
                    Some(s) => (0..len).for_each(|k| {
                        let i = first + k;
                        put(k, (accel.closest_hit_from(&rays.ray(i), StartLeaf(s[i])), StartLeaf::NONE))
                    }),
                    // From the root: packets of 8 neighbouring rays (the same answers, faster on coherent rays).
                    None if accel.packets() => (0..len).step_by(PACKET).for_each(|k| {
                        let m = PACKET.min(len - k);
                        let hits = accel.closest_hits_leaf_packet(&packet(&rays, first + k, m)[..m]);
                        hits.into_iter().take(m).enumerate().for_each(|(j, h)| put(k + j, h));
                    }),
                    None => (0..len).for_each(|k| put(k, accel.closest_hit_leaf(&rays.ray(first + k)))),
                }
            })
        })?;
        let lead = args.lead();
        let d = hits.into_dict(py, "t_hit", lead, |f| self.ids(f))?;
        d.set_item("start_leaves", shaped(py, leaves, lead, &[])?)?;
        Ok(d)
    }

    /// Whether each of `rays` (..., 6) is blocked within [tnear, tfar]: a bool array shaped like the
    /// rays' leading axes. `start_leaves` (from `cast_rays`) starts each ray in the leaf of the hit it
    /// leaves. A ray with a zero direction or a non-finite value is not blocked.
    #[pyo3(signature = (rays, tnear=None, tfar=None, start_leaves=None, nthreads=0))]
    fn test_occlusion<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        start_leaves: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let rays = args.view();
        let starts = read_starts(start_leaves, rays.len())?;
        let mut out = vec![false; rays.len()];
        self.run(py, nthreads, || {
            out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, o)| {
                let first = c * CHUNK;
                let accel = match target {
                    Target::Surface(a) => a,
                    Target::Spheres(s) => {
                        return o.iter_mut().enumerate().for_each(|(k, x)| *x = s.any_hit(&rays.ray(first + k)));
                    }
                    Target::Nothing => return,
                };
                match &starts {
                    Some(s) => o.iter_mut().enumerate().for_each(|(k, x)| {
                        let i = first + k;
                        *x = accel.any_hit_from(&rays.ray(i), StartLeaf(s[i]));
                    }),
                    None if accel.packets() => o.chunks_mut(PACKET).enumerate().for_each(|(p, x)| {
                        let (k, m) = (p * PACKET, x.len());
                        let hits = accel.occluded_packet(&packet(&rays, first + k, m)[..m]);
                        x.iter_mut().enumerate().for_each(|(j, x)| *x = hits >> j & 1 != 0);
                    }),
                    None => o.iter_mut().enumerate().for_each(|(k, x)| *x = accel.any_hit(&rays.ray(first + k))),
                }
            })
        })?;
        shaped(py, out, args.lead(), &[])
    }

    /// Open3D's name of [`Self::test_occlusion`] (the same arguments and answers), for code ported
    /// from `RaycastingScene.test_occlusions`.
    #[pyo3(signature = (rays, tnear=None, tfar=None, start_leaves=None, nthreads=0))]
    fn test_occlusions<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        start_leaves: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.test_occlusion(py, rays, tnear, tfar, start_leaves, nthreads)
    }

    /// How many times each of `rays` (..., 6) crosses the surface within [tnear, tfar]: int32, shaped
    /// like the rays' leading axes (Open3D's `count_intersections`). Each triangle counts once; a ray
    /// through an edge or vertex that triangles share counts the crossing there once (the triangles
    /// that hold the ray moved infinitesimally off it count), so counts on closed meshes are exact.
    #[pyo3(signature = (rays, tnear=None, tfar=None, nthreads=0))]
    fn count_intersections<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let view = args.view();
        let counts = self.run(py, nthreads, || match target {
            Target::Surface(a) => a.count_intersections(&view.rays()),
            Target::Spheres(s) => s.count_intersections(&view.rays()),
            Target::Nothing => vec![0; view.len()],
        })?;
        shaped(py, counts.into_iter().map(|c| c as i32).collect(), args.lead(), &[])
    }

    /// Every hit of each ray within [tnear, tfar], sorted by `t` per ray (Open3D's
    /// `list_intersections`): a dict of `ray_splits` (uint32, rays + 1: ray i's hits are
    /// `ray_splits[i]:ray_splits[i + 1]`), `ray_ids`, `t_hit`, `geometry_ids`, `primitive_ids`,
    /// `primitive_uvs` (hits, 2), `primitive_normals` (hits, 3). Rays of shape (..., 6) are numbered
    /// in C order. Crossings count as in `count_intersections`.
    #[pyo3(signature = (rays, tnear=None, tfar=None, nthreads=0))]
    fn list_intersections<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let view = args.view();
        let (list, hits) = self.run(py, nthreads, || {
            let list = match target {
                Target::Surface(a) => a.list_intersections(&view.rays()),
                Target::Spheres(s) => s.list_intersections(&view.rays()),
                Target::Nothing => kd::Intersections { ray_splits: vec![0; view.len() + 1], ..Default::default() },
            };
            let hits = Columns::of_hits(&list.hits);
            (list, hits)
        })?;
        let m = hits.len();
        let d = hits.into_dict(py, "t_hit", &[m], |f| self.ids(f))?;
        d.set_item("ray_splits", PyArray1::from_vec(py, list.ray_splits))?;
        d.set_item("ray_ids", PyArray1::from_vec(py, list.ray_ids))?;
        Ok(d)
    }
}
