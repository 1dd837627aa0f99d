//! The brute-force references: every ray or point against every triangle (or sphere) with the tree's
//! own tests and tie rules, for checking trees from Python (slow: O(queries x primitives)).

use glam::Vec3;
use kd::RayHit;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use rayon::prelude::*;

use crate::arrays::{RayArgs, read_faces, read_points, read_query_points, read_radius};
use crate::errors::core_err;
use crate::results::{INVALID_ID, shaped};

/// `brute_force_cast(vertices, faces, rays) -> (t_hit, primitive_ids)`: every ray against every
/// triangle with the same watertight test, for checking trees (slow: O(rays x triangles)).
#[pyfunction]
pub fn brute_force_cast<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let scene = read_faces(faces)?.scene(&positions).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view();
    let tris = scene.triangle_soup();
    let (t, ids): (Vec<f32>, Vec<u32>) = py.detach(|| {
        (0..rays.len())
            .into_par_iter()
            .map(|i| match kd::kdtree::query::brute_closest_hit(&tris, &rays.ray(i)) {
                Some(h) => (h.t, scene.face_ids[h.prim as usize]),
                None => (f32::INFINITY, INVALID_ID),
            })
            .unzip()
    });
    PyTuple::new(py, [PyArray1::from_vec(py, t).into_any(), PyArray1::from_vec(py, ids).into_any()])
}

/// `brute_force_list_intersections(vertices, faces, rays) -> (counts int32 (N,), t_hit, primitive_ids)`:
/// every hit of every ray by testing every triangle with the tie rule of `list_intersections`
/// (hits of ray i are the `counts[i]` after those of the rays before it, sorted by t), for checking.
#[pyfunction]
pub fn brute_force_list_intersections<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let scene = read_faces(faces)?.scene(&positions).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view().rays();
    let tris = scene.triangle_soup();
    let per_ray: Vec<Vec<kd::Hit>> = py.detach(|| {
        rays.par_iter()
            .map(|r| {
                let mut hits = Vec::new();
                kd::kdtree::crossings::brute_all_hits(&tris, r, &mut hits);
                hits
            })
            .collect()
    });
    let counts: Vec<i32> = per_ray.iter().map(|h| h.len() as i32).collect();
    let t: Vec<f32> = per_ray.iter().flatten().map(|h| h.t).collect();
    let ids: Vec<u32> = per_ray.iter().flatten().map(|h| scene.face_ids[h.prim as usize]).collect();
    PyTuple::new(
        py,
        [
            PyArray1::from_vec(py, counts).into_any(),
            PyArray1::from_vec(py, t).into_any(),
            PyArray1::from_vec(py, ids).into_any(),
        ],
    )
}

/// `brute_force_closest_points(vertices, faces, points) -> (points (N, 3), primitive_ids)`: the nearest
/// surface point of each query point by testing every triangle, for checking.
#[pyfunction]
pub fn brute_force_closest_points<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let scene = read_faces(faces)?.scene(&positions).map_err(core_err)?;
    let (pts, _) = read_query_points(points, "points")?;
    let tris = scene.triangle_soup();
    let near: Vec<Option<kd::kdtree::nearest::Nearest>> =
        py.detach(|| pts.par_iter().map(|&p| kd::kdtree::nearest::brute_nearest_triangle(&tris, p)).collect());
    let mut out = Vec::with_capacity(3 * pts.len());
    let mut ids = Vec::with_capacity(pts.len());
    for n in near {
        let n = n.ok_or_else(|| PyValueError::new_err("faces: no triangle to be near"))?;
        out.extend(n.point.to_array());
        ids.push(scene.face_ids[n.prim as usize]);
    }
    PyTuple::new(py, [shaped(py, out, &[pts.len()], &[3])?, PyArray1::from_vec(py, ids).into_any()])
}

/// `brute_force_spheres(points, radius, rays) -> (t_hit, primitive_ids, counts int32)`: each ray's
/// first hit and its number of crossings with every point's sphere (`KdTree(points, radius=r)`'s
/// answers), by testing every sphere, for checking.
#[pyfunction]
pub fn brute_force_spheres<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    radius: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let centers: Vec<Vec3> = read_points(points, "points")?.into_iter().map(Vec3::from_array).collect();
    let radii = read_radius(radius, centers.len())?;
    let spheres = kd::spheres::spheres_from(&centers, &radii).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view().rays();
    let (first, counts): (Vec<Option<RayHit>>, Vec<i32>) = py.detach(|| {
        rays.par_iter()
            .map(|r| {
                let all = kd::spheres::brute_all_spheres(&spheres, r);
                (kd::spheres::brute_closest_sphere(&spheres, r), all.len() as i32)
            })
            .unzip()
    });
    let (t, ids): (Vec<f32>, Vec<u32>) =
        first.iter().map(|h| h.map_or((f32::INFINITY, INVALID_ID), |h| (h.t, h.prim))).unzip();
    PyTuple::new(
        py,
        [
            PyArray1::from_vec(py, t).into_any(),
            PyArray1::from_vec(py, ids).into_any(),
            PyArray1::from_vec(py, counts).into_any(),
        ],
    )
}
