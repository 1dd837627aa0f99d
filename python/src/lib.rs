//! Python bindings of kdsample: `kdsample.load(path)` and `kdsample.KdTree(vertices, faces)` with the
//! methods of Open3D's `RaycastingScene` (numpy in, numpy out), and the float64 point tree behind
//! `kdsample.spatial`.
//!
//! One file per concern: `arrays` reads and checks every input, `results` builds every output,
//! `tree` holds `KdTree` and its construction, `rays`, `surface` and `points` its queries, `brute` the
//! brute-force references, `camera` the pinhole rays, `spatial` scipy's `cKDTree`'s engine. Arrays are
//! read in place when they are C-contiguous float32 (vertices may also be float64, faces any integer
//! type); queries release the GIL and run on the tree's threads.

mod arrays;
mod brute;
mod camera;
mod errors;
mod points;
mod rays;
mod results;
mod spatial;
mod surface;
mod tree;

use std::path::Path;

use kd::scene::{builtin, load_mesh};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use errors::scene_err;
use results::INVALID_ID;

/// `load(path) -> (vertices float32 (V, 3), faces uint32 (F, 3))`: any mesh or point cloud kdsample
/// reads (OBJ, PLY, STL, OFF, glTF, pbrt, XYZ; .gz), or `builtin:NAME[:SIZE]`. Polygons come
/// fan-triangulated; zero-area faces are kept, so `primitive_ids` of a tree over these arrays index
/// them. A point cloud has faces of shape (0, 3).
#[pyfunction]
fn load<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyTuple>> {
    let mesh = py
        .detach(|| match path.strip_prefix("builtin:") {
            Some(rest) => {
                let (name, size) = rest.split_once(':').map_or((rest, None), |(n, s)| (n, Some(s)));
                builtin::generate(name, size)
            }
            None => load_mesh(Path::new(path)),
        })
        .map_err(scene_err)?;
    let (nv, nf) = (mesh.positions.len(), mesh.triangles.len());
    let v: Vec<f32> = mesh.positions.iter().flat_map(|p| p.to_array()).collect();
    let vertices = results::shaped(py, v, &[nv], &[3])?;
    let faces = results::shaped(py, mesh.triangles.into_flattened(), &[nf], &[3])?;
    PyTuple::new(py, [vertices, faces])
}

#[pymodule]
#[pyo3(name = "kdsample")]
fn kdsample_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(brute::brute_force_cast, m)?)?;
    m.add_function(wrap_pyfunction!(brute::brute_force_list_intersections, m)?)?;
    m.add_function(wrap_pyfunction!(brute::brute_force_closest_points, m)?)?;
    m.add_function(wrap_pyfunction!(brute::brute_force_spheres, m)?)?;
    m.add_function(wrap_pyfunction!(camera::create_rays_pinhole, m)?)?;
    m.add_class::<tree::KdTree>()?;
    m.add_class::<spatial::PyPointIndex>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("INVALID_ID", INVALID_ID)?;
    // The wheel wraps this module in a package (for its type stubs) whose `__init__` re-exports
    // `__all__`: list everything, `__version__` included.
    let names = [
        "load",
        "KdTree",
        "create_rays_pinhole",
        "brute_force_cast",
        "brute_force_list_intersections",
        "brute_force_closest_points",
        "brute_force_spheres",
        "INVALID_ID",
        "__version__",
    ];
    m.add("__all__", names.to_vec())?;
    Ok(())
}
