"""Point clouds as ray targets: `KdTree(points, radius=r)` makes rays hit each point as a sphere,
exactly as testing every sphere does (closest hit, occlusion, every crossing)."""

import numpy as np
import pytest

import kdsample


def cloud(n, seed):
    rng = np.random.default_rng(seed)
    # Clustered and on a grid: spheres overlap, touch and share planes with the tree's splits.
    pts = np.concatenate([rng.normal(0, 1, (n // 2, 3)), np.round(rng.uniform(-3, 3, (n - n // 2, 3)) * 2) / 2])
    return pts.astype(np.float32)


def aimed_rays(pts, radius, n, seed):
    """Rays from outside at random points, at sphere centres, tangent to spheres along the axes (exact
    on the grid), from inside spheres, and arbitrary."""
    rng = np.random.default_rng(seed)
    r = np.broadcast_to(np.asarray(radius, np.float32), (len(pts),))
    k = rng.integers(0, len(pts), n)
    o = rng.uniform(-6, 6, (n, 3)).astype(np.float32)
    d = rng.normal(0, 1, (n, 3)).astype(np.float32)
    kind = np.arange(n) % 5
    at_centre = pts[k] - o
    tangent_o = pts[k] + np.array([0, 1, 0], np.float32) * r[k, None] - np.array([4, 0, 0], np.float32)
    inside_o = pts[k] + 0.3 * r[k, None] * d / np.linalg.norm(d, axis=1, keepdims=True)
    origin = np.where((kind == 2)[:, None], tangent_o, np.where((kind == 3)[:, None], inside_o, o))
    direction = np.where(
        (kind == 1)[:, None], at_centre, np.where((kind == 2)[:, None], np.array([1, 0, 0], np.float32), d)
    )
    return np.concatenate([origin, direction], axis=1).astype(np.float32)


@pytest.mark.parametrize("per_point", [False, True])
@pytest.mark.parametrize("sample", [None, 20.0])
def test_rays_hit_points_as_spheres_exactly_as_brute_force(per_point, sample):
    pts = cloud(3000, 1)
    radius = np.random.default_rng(2).uniform(0.01, 0.3, len(pts)).astype(np.float32) if per_point else 0.25
    tree = kdsample.KdTree(pts, radius=radius, sample=sample)
    assert "spheres" in repr(tree)
    rays = aimed_rays(pts, radius, 4000, 3)
    t_want, id_want, count_want = kdsample.brute_force_spheres(pts, radius, rays)
    got = tree.cast_rays(rays)
    np.testing.assert_array_equal(got["t_hit"], t_want)
    np.testing.assert_array_equal(got["primitive_ids"], id_want)
    hit = np.isfinite(t_want)
    assert 0.2 < hit.mean() < 0.95
    np.testing.assert_array_equal(tree.test_occlusion(rays), hit)
    np.testing.assert_array_equal(tree.count_intersections(rays), count_want)
    listed = tree.list_intersections(rays)
    np.testing.assert_array_equal(np.diff(listed["ray_splits"]), count_want)
    first = listed["ray_splits"][:-1][hit]
    np.testing.assert_array_equal(listed["t_hit"][first], t_want[hit])
    np.testing.assert_array_equal(listed["primitive_ids"][first], id_want[hit])
    # The normal points out of the hit sphere, from its centre to the hit point.
    p = rays[hit, :3] + rays[hit, 3:] * t_want[hit, None]
    r = np.broadcast_to(np.asarray(radius, np.float32), (len(pts),))[id_want[hit]]
    expect = (p - pts[id_want[hit]]) / r[:, None]
    np.testing.assert_allclose(got["primitive_normals"][hit], expect, atol=2e-3)
    assert (got["geometry_ids"][hit] == 0).all() and (got["primitive_ids"][~hit] == kdsample.INVALID_ID).all()


def test_sphere_tree_takes_camera_rays_segments_and_point_queries():
    pts = cloud(2000, 4)
    tree = kdsample.KdTree(pts, radius=0.2)
    rays = kdsample.create_rays_pinhole(60.0, [0, 0, 0], [0, 0, 10], [0, 1, 0], 32, 24)
    got = tree.cast_rays(rays, tfar=12.0)
    assert got["t_hit"].shape == (24, 32) and got["primitive_normals"].shape == (24, 32, 3)
    t_want, ids, _ = kdsample.brute_force_spheres(pts, 0.2, rays.reshape(-1, 6))
    t_want = np.where(t_want <= 12.0, t_want, np.inf)
    np.testing.assert_array_equal(got["t_hit"].ravel(), t_want)
    # Point queries go through the same tree.
    d, i = tree.query(pts[:5] + 0.01, k=1)
    np.testing.assert_array_equal(i, np.arange(5))
    assert len(tree) == 2000


def test_radius_errors_name_the_argument():
    pts = cloud(10, 5)
    with pytest.raises(ValueError, match="radius 3: must be finite and > 0"):
        kdsample.KdTree(pts, radius=np.where(np.arange(10) == 3, -1.0, 0.5))
    with pytest.raises(ValueError, match="radius: expected 10 values"):
        kdsample.KdTree(pts, radius=np.ones(4))
    with pytest.raises(TypeError, match="radius"):
        kdsample.KdTree(pts, radius=np.ones(10, bool))
    with pytest.raises(ValueError, match="radius: only for a point cloud"):
        kdsample.KdTree(pts[:3], np.array([[0, 1, 2]]), radius=1.0)
    bad = pts.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="vertices: point 4 has a non-finite coordinate"):
        kdsample.KdTree(bad, radius=0.5)
    with pytest.raises(ValueError, match="radius 0: must be finite and > 0, got inf"):
        kdsample.KdTree(pts, radius=float("inf"))
    with pytest.raises(ValueError, match="radius=r"):
        kdsample.KdTree(pts).cast_rays(np.zeros((1, 6), np.float32))
    with pytest.raises(ValueError, match="surface queries need triangles"):
        kdsample.KdTree(pts, radius=0.5).compute_distance(pts)
