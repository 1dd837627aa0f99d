"""kdsample.trimesh.RayMeshIntersector against trimesh's own pure-Python intersector
(trimesh.ray.ray_triangle) on real meshes: the same faces, rays, locations and insides, except where a
ray meets an edge or a vertex that faces share (trimesh reports the hit on each face; kdsample on one)."""

import os
from pathlib import Path

import numpy as np
import pytest

import kdsample
from kdsample.trimesh import RayMeshIntersector

trimesh = pytest.importorskip("trimesh")
from trimesh.ray.ray_triangle import RayMeshIntersector as Reference  # noqa: E402

SCENES = Path(os.environ.get("KDSAMPLE_SCENES", Path(__file__).resolve().parents[2] / ".." / "shared" / "scenes"))


def mesh_of(name):
    if name.startswith("builtin:"):
        v, f = kdsample.load(name)
    else:
        p = SCENES / name
        if not p.exists():
            pytest.skip(f"skipped: {p} not found (set KDSAMPLE_SCENES)")
        v, f = kdsample.load(str(p))
    return trimesh.Trimesh(v.astype(np.float64), f.astype(np.int64), process=False)


def rays_at(mesh, n, seed):
    """Rays from around the mesh toward points in its box, and rays from inside the box."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    o = c + r * rng.normal(size=(n, 3))
    o[n // 2 :] = lo + rng.random((n - n // 2, 3)) * (hi - lo)
    target = lo + rng.random((n, 3)) * (hi - lo)
    return o, target - o


def same_spot(loc_a, loc_b, scale):
    return np.linalg.norm(loc_a - loc_b) <= 1e-5 * scale


def explained(extra, other, scale):
    """Every hit (ray, face, location) in `extra` has a hit of the same ray at the same spot in
    `other` (the same crossing, reported on another face that shares the edge or vertex)."""
    by_ray = {}
    for ray, face, loc in other:
        by_ray.setdefault(ray, []).append(loc)
    return all(any(same_spot(loc, o, scale) for o in by_ray.get(ray, [])) for ray, _, loc in extra)


@pytest.mark.parametrize("name", ["builtin:sphereflake:1", "stanford-bunny.obj", "fandisk.obj", "spot.obj"])
def test_hits_are_trimesh_pure_python_hits(name):
    mesh = mesh_of(name)
    ours, ref = RayMeshIntersector(mesh), Reference(mesh)
    o, d = rays_at(mesh, 1500 if len(mesh.faces) < 20000 else 300, seed=7)
    scale = float(np.linalg.norm(mesh.extents))

    # Every hit: the same (ray, face) pairs and locations, up to shared edges and vertices.
    tri, ray, loc = ours.intersects_id(o, d, multiple_hits=True, return_locations=True)
    rtri, rray, rloc = ref.intersects_id(o, d, multiple_hits=True, return_locations=True)
    assert tri.dtype == np.int64 and ray.dtype == np.int64 and loc.shape == (len(tri), 3)
    mine = {(int(r), int(t)): x for r, t, x in zip(ray, tri, loc)}
    theirs = {(int(r), int(t)): x for r, t, x in zip(rray, rtri, rloc)}
    assert len(mine) == len(tri), "each face at most once per ray"
    both = mine.keys() & theirs.keys()
    assert len(both) >= 0.99 * len(theirs) and len(both) > 50
    for key in both:
        assert same_spot(mine[key], theirs[key], scale), key
    only_ours = [(r, t, mine[(r, t)]) for r, t in mine.keys() - theirs.keys()]
    only_theirs = [(r, t, theirs[(r, t)]) for r, t in theirs.keys() - mine.keys()]
    assert explained(only_ours, list((r, t, x) for (r, t), x in theirs.items()), scale)
    assert explained(only_theirs, list((r, t, x) for (r, t), x in mine.items()), scale)
    # Ours comes in ray order, then by distance along the ray.
    assert (np.diff(ray) >= 0).all()
    t_along = np.einsum("ij,ij->i", loc - o[ray], d[ray]) / np.einsum("ij,ij->i", d[ray], d[ray])
    same_ray = ray[1:] == ray[:-1]
    assert (np.diff(t_along)[same_ray] >= -1e-6 * scale).all()

    # The first hit: the same face, or one at the same spot.
    first, rfirst = ours.intersects_first(o, d), ref.intersects_first(o, d)
    assert first.dtype == np.int64 and first.shape == (len(o),)
    np.testing.assert_array_equal(first >= 0, rfirst >= 0)
    # trimesh's intersects_any is "the ray has a hit in intersects_id".
    np.testing.assert_array_equal(ours.intersects_any(o, d), np.isin(np.arange(len(o)), rray))
    ftri, fray, floc = ours.intersects_id(o, d, multiple_hits=False, return_locations=True)
    np.testing.assert_array_equal(fray, np.flatnonzero(first >= 0))
    np.testing.assert_array_equal(ftri, first[fray])
    for r in np.flatnonzero((first != rfirst) & (first >= 0)):
        assert same_spot(mine[(r, first[r])], theirs[(r, rfirst[r])], scale), r

    # max_hits keeps each ray's nearest hits; intersects_location is intersects_id reordered.
    tri2, ray2 = ours.intersects_id(o, d, multiple_hits=True, max_hits=2)
    assert np.bincount(ray2, minlength=len(o)).max() <= 2
    np.testing.assert_array_equal(tri2[np.r_[True, ray2[1:] != ray2[:-1]]], first[first >= 0])
    loc3, ray3, tri3 = ours.intersects_location(o, d)
    np.testing.assert_array_equal(tri3, tri)
    np.testing.assert_array_equal(ray3, ray)
    np.testing.assert_array_equal(loc3, loc)


def test_contains_points_is_trimeshs_on_a_closed_mesh_and_mesh_ray_uses_kdsample():
    mesh = mesh_of("builtin:sphereflake:1")
    assert mesh.is_watertight
    rng = np.random.default_rng(3)
    lo, hi = mesh.bounds
    pts = lo - 0.1 * (hi - lo) + rng.random((3000, 3)) * 1.2 * (hi - lo)
    want = Reference(mesh).contains_points(pts)
    assert 0 < want.sum() < len(pts)
    ours = RayMeshIntersector(mesh)
    np.testing.assert_array_equal(ours.contains_points(pts), want)
    # trimesh's own functions cast through mesh.ray.
    mesh.ray = ours
    np.testing.assert_array_equal(mesh.contains(pts), want)
    assert isinstance(ours.tree, kdsample.KdTree) and len(ours.tree) == len(mesh.faces)


def test_the_tree_follows_the_mesh_when_it_changes():
    mesh = mesh_of("builtin:sphereflake:0")
    ours = RayMeshIntersector(mesh)
    o = np.array([[0.0, 0.0, 10.0]])
    d = (mesh.centroid - o) / np.linalg.norm(mesh.centroid - o)
    assert ours.intersects_any(o, d).all()
    first = ours.tree
    assert ours.tree is first, "not rebuilt while the mesh is unchanged"
    mesh.vertices = mesh.vertices + [100.0, 0.0, 0.0]
    assert not ours.intersects_any(o, d).any()
    assert ours.tree is not first


def test_bad_rays_raise_as_trimesh_or_miss():
    mesh = mesh_of("builtin:sphereflake:0")
    ours = RayMeshIntersector(mesh)
    with pytest.raises(ValueError, match="don't match"):
        ours.intersects_first(np.zeros((3, 3)), np.zeros((2, 3)))
    o = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]])
    d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.nan]])
    np.testing.assert_array_equal(ours.intersects_first(o, d), [-1, -1])
    tri, ray = ours.intersects_id(o, d)
    assert len(tri) == len(ray) == 0
