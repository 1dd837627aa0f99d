"""Open3D's conventions where they serve users: a ray that cannot be traced (zero direction, NaN or inf)
is a miss instead of an error for the whole batch, a scene without faces answers misses and infinite
distances, and every method takes `nthreads`."""

import pickle

import numpy as np
import pytest

import kdsample
from test_raycasting import awkward_rays, grid_cube

BAD_ROWS = [
    [0, 0, 0, 0, 0, 0],  # zero direction
    [0.5, 0.5, np.nan, 0, 0, 1],
    [0.5, 0.5, 5, 0, 0, -np.inf],
    [np.inf, 0, 0, -1, 0, 0],
    [0.5, 0.5, 5, np.nan, np.nan, np.nan],
]


def with_bad_rows(rays, seed):
    """`rays` with the untraceable rows of BAD_ROWS scattered among them; the bad rows' positions."""
    rng = np.random.default_rng(seed)
    n = len(rays) + 8 * len(BAD_ROWS)
    bad = np.sort(rng.choice(n, 8 * len(BAD_ROWS), replace=False))
    good = np.setdiff1d(np.arange(n), bad)
    out = np.empty((n, 6), np.float32)
    out[good] = rays
    out[bad] = np.array(BAD_ROWS * 8, np.float32)
    return out, good, bad


@pytest.mark.parametrize("mesh", ["builtin:sphereflake:1", "grid_cube"])
def test_untraceable_rays_are_misses_and_leave_the_other_answers_unchanged(mesh):
    v, f = grid_cube(4) if mesh == "grid_cube" else kdsample.load(mesh)
    tree = kdsample.KdTree(v, f)
    rays = awkward_rays(v, 3000, seed=3)
    mixed, good, bad = with_bad_rows(rays, seed=5)
    want, got = tree.cast_rays(rays), tree.cast_rays(mixed)
    for key in want:
        np.testing.assert_array_equal(got[key][good], want[key])
    assert np.isinf(got["t_hit"][bad]).all()
    assert (got["primitive_ids"][bad] == kdsample.INVALID_ID).all()
    assert (got["geometry_ids"][bad] == kdsample.INVALID_ID).all()
    assert (got["primitive_normals"][bad] == 0).all() and (got["start_leaves"][bad] == kdsample.INVALID_ID).all()
    # Against brute force on the rays not aimed at edges and vertices (awkward_rays' last quarter).
    free = slice(3 * len(rays) // 4, None)
    t_brute, _ = kdsample.brute_force_cast(v, f, rays[free])
    np.testing.assert_array_equal(got["t_hit"][good][free], t_brute)

    occ = tree.test_occlusion(mixed)
    np.testing.assert_array_equal(occ[good], tree.test_occlusion(rays))
    assert not occ[bad].any()
    starts = np.full(len(mixed), kdsample.INVALID_ID, np.uint32)
    starts[good] = want["start_leaves"]
    np.testing.assert_array_equal(tree.test_occlusion(mixed, start_leaves=starts), occ)
    np.testing.assert_array_equal(tree.cast_rays(mixed, start_leaves=starts)["t_hit"], got["t_hit"])

    counts = tree.count_intersections(mixed)
    np.testing.assert_array_equal(counts[good], tree.count_intersections(rays))
    assert (counts[bad] == 0).all()
    listed, alone = tree.list_intersections(mixed), tree.list_intersections(rays)
    splits = listed["ray_splits"].astype(np.int64)
    np.testing.assert_array_equal(np.diff(splits)[good], np.diff(alone["ray_splits"].astype(np.int64)))
    assert (np.diff(splits)[bad] == 0).all()
    np.testing.assert_array_equal(listed["primitive_ids"], alone["primitive_ids"])
    np.testing.assert_array_equal(listed["ray_ids"], good[alone["ray_ids"]])
    n_brute, t_all, _ = kdsample.brute_force_list_intersections(v, f, rays)
    np.testing.assert_array_equal(counts[good], n_brute)
    np.testing.assert_array_equal(listed["t_hit"], t_all)


def test_untraceable_rays_miss_point_spheres_too():
    rng = np.random.default_rng(2)
    pts = rng.random((500, 3)).astype(np.float32)
    tree = kdsample.KdTree(pts, radius=0.02)
    o = rng.random((2000, 3)) * 3 - 1
    rays = np.hstack([o, rng.random((2000, 3)) - o]).astype(np.float32)
    mixed, good, bad = with_bad_rows(rays, seed=1)
    got, want = tree.cast_rays(mixed), tree.cast_rays(rays)
    np.testing.assert_array_equal(got["t_hit"][good], want["t_hit"])
    assert np.isinf(got["t_hit"][bad]).all()
    assert not tree.test_occlusion(mixed)[bad].any()
    assert (tree.count_intersections(mixed)[bad] == 0).all()


def empty_trees():
    v, f = grid_cube(1)
    none = np.zeros((0, 3), np.uint32)
    return {
        "no vertices, no faces": kdsample.KdTree(np.zeros((0, 3), np.float32), none),
        "vertices, no faces": kdsample.KdTree(v, none),
        "no meshes": kdsample.KdTree.from_meshes([]),
        "meshes without faces": kdsample.KdTree.from_meshes([(v, none), (v + 2, none)]),
    }


@pytest.mark.parametrize("name", list(empty_trees()))
def test_a_scene_without_faces_answers_misses_and_infinite_distances(name, tmp_path):
    tree = empty_trees()[name]
    v, _ = grid_cube(2)
    rays = awkward_rays(v, 200, seed=1)
    pts = rays[:, :3].copy()
    for t in [tree, pickle.loads(pickle.dumps(tree))]:
        assert len(t) == 0 and t.stats()["primitives"] == 0
        hits = t.cast_rays(rays)
        assert np.isinf(hits["t_hit"]).all() and (hits["primitive_ids"] == kdsample.INVALID_ID).all()
        assert hits["primitive_uvs"].shape == (200, 2) and (hits["primitive_normals"] == 0).all()
        assert not t.test_occlusion(rays).any() and not t.test_occlusions(rays).any()
        assert (t.count_intersections(rays) == 0).all()
        listed = t.list_intersections(rays)
        assert (listed["ray_splits"] == 0).all() and len(listed["ray_splits"]) == 201 and len(listed["t_hit"]) == 0
        assert listed["primitive_normals"].shape == (0, 3)
        near = t.compute_closest_points(pts)
        assert np.isinf(near["points"]).all() and (near["primitive_ids"] == kdsample.INVALID_ID).all()
        assert np.isinf(t.compute_distance(pts)).all() and np.isinf(t.compute_signed_distance(pts)).all()
        assert (t.compute_occupancy(pts) == 0).all()
    with pytest.raises(ValueError, match="no triangles"):
        tree.save(tmp_path / "empty.kdt")


def test_every_method_takes_nthreads_and_answers_the_same_with_any():
    v, f = kdsample.load("builtin:sphereflake:1")
    tree = kdsample.KdTree(v, f)
    rays = awkward_rays(v, 4000, seed=8)
    pts = rays[:1000, :3].copy()
    calls = {
        "cast_rays": lambda n: tree.cast_rays(rays, nthreads=n)["t_hit"],
        "test_occlusion": lambda n: tree.test_occlusion(rays, nthreads=n),
        "test_occlusions": lambda n: tree.test_occlusions(rays, nthreads=n),
        "count_intersections": lambda n: tree.count_intersections(rays, nthreads=n),
        "list_intersections": lambda n: tree.list_intersections(rays, nthreads=n)["t_hit"],
        "compute_closest_points": lambda n: tree.compute_closest_points(pts, nthreads=n)["points"],
        "compute_distance": lambda n: tree.compute_distance(pts, nthreads=n),
        "compute_signed_distance": lambda n: tree.compute_signed_distance(pts, nthreads=n),
        "compute_occupancy": lambda n: tree.compute_occupancy(pts, nthreads=n),
    }
    for name, call in calls.items():
        want = call(0)
        for n in (1, 3):
            np.testing.assert_array_equal(call(n), want, err_msg=f"{name}(nthreads={n})")
    cloud = kdsample.KdTree(pts.astype(np.float64))
    for n in (0, 1, 2):
        d, i = cloud.query(pts[:50], k=4, nthreads=n)
        assert d.shape == (50, 4)
        assert cloud.query_ball_point(pts[:5], 0.1, nthreads=n) == cloud.query_ball_point(pts[:5], 0.1)
