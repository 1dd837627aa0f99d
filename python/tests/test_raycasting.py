"""Open3D's RaycastingScene methods beyond cast_rays: every hit along a ray, closest points, distances,
occupancy, camera rays, arrays of any shape, and one tree shared by threads. Exact against brute force."""

import os
import threading
from pathlib import Path

import numpy as np
import pytest

import kdsample

SCENES = Path(os.environ.get("KDSAMPLE_SCENES", Path(__file__).resolve().parents[2] / ".." / "shared" / "scenes"))


def shared(name):
    p = SCENES / name
    if not p.exists():
        pytest.skip(f"skipped: {p} not found (set KDSAMPLE_SCENES)")
    return str(p)


def grid_cube(n):
    """A closed box [0, n]^3, each face n x n unit squares cut in two: integer vertices, so rays with
    dyadic origins and directions meet edges and vertices exactly."""
    verts, faces = {}, []

    def vid(p):
        return verts.setdefault(tuple(p), len(verts))

    for axis in range(3):
        for side in (0, n):
            for i in range(n):
                for j in range(n):
                    def at(a, b):
                        p = [0, 0, 0]
                        p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = side, a, b
                        return vid(p)

                    q = at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)
                    faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])] if (i + j) % 2 == 0 else [(q[0], q[1], q[3]), (q[1], q[2], q[3])]
    v = np.array(sorted(verts, key=verts.get), np.float32)
    return v, np.array(faces, np.uint32)


def awkward_rays(v, n, seed):
    """Random rays, rays aimed at vertices and at edge midpoints, axis-parallel rays through vertices,
    and rays from inside the box."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(0), v.max(0)
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    o = c + r * rng.normal(size=(n, 3))
    target = lo + rng.random((n, 3)) * (hi - lo)
    k = n // 4
    target[:k] = v[rng.integers(0, len(v), k)]
    a, b = v[rng.integers(0, len(v), k)], v[rng.integers(0, len(v), k)]
    target[k : 2 * k] = (a + b) / 2
    axis = rng.integers(0, 3, k)
    o[2 * k : 3 * k] = target[2 * k : 3 * k] = v[rng.integers(0, len(v), k)]
    o[2 * k + np.arange(k), axis] -= r
    o[3 * k :] = lo + rng.random((n - 3 * k, 3)) * (hi - lo)
    rays = np.empty((n, 6), np.float32)
    rays[:, :3], rays[:, 3:] = o, target - o
    rays[np.all(rays[:, 3:] == 0, axis=1), 3:] = (0, 0, 1)
    return rays


@pytest.mark.parametrize("mesh", ["builtin:sphereflake:1", "builtin:mountain:4", "stanford-bunny.obj", "fandisk.obj"])
def test_every_hit_along_a_ray_is_brute_forces(mesh):
    v, f = kdsample.load(mesh if mesh.startswith("builtin:") else shared(mesh))
    rays = awkward_rays(v, 2000, seed=3)
    for tree in [kdsample.KdTree(v, f), kdsample.KdTree(v, f, preset="pbrt", sample=10, refine=True)]:
        got = tree.list_intersections(rays)
        counts, t, ids = kdsample.brute_force_list_intersections(v, f, rays)
        np.testing.assert_array_equal(np.diff(got["ray_splits"]), counts)
        np.testing.assert_array_equal(tree.count_intersections(rays), counts)
        np.testing.assert_array_equal(got["t_hit"], t)
        np.testing.assert_array_equal(got["primitive_ids"], ids)
        np.testing.assert_array_equal(got["ray_ids"], np.repeat(np.arange(len(rays)), counts))
        assert got["primitive_uvs"].shape == (len(t), 2) and got["primitive_normals"].shape == (len(t), 3)
        # The first hit of each ray is its closest hit, or later where the tie rule gave a shared edge's
        # crossing to the other triangle or none (a silhouette); rays not aimed at edges and vertices
        # (the last quarter) meet no edges.
        first = got["ray_splits"][:-1][counts > 0]
        hit = tree.cast_rays(rays)["t_hit"]
        assert np.all(got["t_hit"][first] >= hit[counts > 0])
        free = np.arange(len(rays)) >= 3 * len(rays) // 4
        np.testing.assert_array_equal(got["t_hit"][got["ray_splits"][:-1][free & (counts > 0)]], hit[free & (counts > 0)])


def test_rays_through_edges_and_vertices_cross_a_closed_box_exactly():
    v, f = grid_cube(3)
    tree = kdsample.KdTree(v, f)
    rng = np.random.default_rng(5)
    # From the centre to every vertex (and every edge midpoint): one crossing each.
    targets = np.concatenate([v, (v[f[:, 0]] + v[f[:, 1]]) / 2])
    rays = np.concatenate([np.full((len(targets), 3), 1.5, np.float32), targets - 1.5], axis=1).astype(np.float32)
    assert np.all(tree.count_intersections(rays) == 1)
    # From outside through a vertex with dyadic directions: 0 or 2 crossings.
    d = rng.integers(-4, 5, (4000, 3)).astype(np.float32) / 2
    d[np.all(d == 0, axis=1)] = (0.5, 0, 0)
    through = v[rng.integers(0, len(v), 4000)]
    rays = np.concatenate([through - 8 * d, d], axis=1).astype(np.float32)
    counts = tree.count_intersections(rays)
    assert set(np.unique(counts)) <= {0, 2}, np.unique(counts)
    assert (counts == 2).sum() > 1000


def test_closest_points_and_distances_are_brute_forces():
    v, f = kdsample.load("builtin:sphereflake:1")
    rng = np.random.default_rng(7)
    lo, hi = v.min(0), v.max(0)
    pts = np.concatenate([lo - 0.5 + rng.random((3000, 3)) * (hi - lo + 1), v[:500], (v[f[:500, 0]] + v[f[:500, 1]]) / 2])
    pts = pts.astype(np.float32)
    want_p, want_ids = kdsample.brute_force_closest_points(v, f, pts)
    for tree in [kdsample.KdTree(v, f), kdsample.KdTree(v, f, preset="pbrt", sample=5)]:
        got = tree.compute_closest_points(pts)
        np.testing.assert_array_equal(got["points"], want_p)
        np.testing.assert_array_equal(got["primitive_ids"], want_ids)
        # The distance is the float64 distance to the nearest point, rounded once; the point is rounded
        # to float32, so the distance from it differs by up to that rounding (half an ulp per coordinate).
        d = tree.compute_distance(pts)
        rounding = 2 * np.spacing(np.abs(want_p).max(axis=1))
        assert (np.abs(d - np.linalg.norm(pts - want_p, axis=1)) <= 1e-6 * d + rounding).all()
        # Barycentrics rebuild the point; normals are the faces' unit normals.
        tri = v[f[got["primitive_ids"]]]
        uv = got["primitive_uvs"]
        rebuilt = tri[:, 0] * (1 - uv[:, :1] - uv[:, 1:]) + tri[:, 1] * uv[:, :1] + tri[:, 2] * uv[:, 1:]
        np.testing.assert_allclose(rebuilt, got["points"], atol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(got["primitive_normals"], axis=1), 1, rtol=1e-5)


def test_occupancy_and_signed_distance_of_a_closed_box_are_exact_on_its_grid():
    v, f = grid_cube(3)
    tree = kdsample.KdTree(v, f)
    g = np.arange(-2, 9) / 2
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).astype(np.float32)  # (11, 11, 11, 3)
    inside = np.all((pts > 0) & (pts < 3), axis=-1)
    on_surface = np.all((pts >= 0) & (pts <= 3), axis=-1) & ~inside
    for nsamples in (1, 3, 5):
        occ = tree.compute_occupancy(pts, nsamples=nsamples)
        assert occ.shape == (11, 11, 11) and occ.dtype == np.float32
        np.testing.assert_array_equal(occ[~on_surface], inside[~on_surface].astype(np.float32))
        sd = tree.compute_signed_distance(pts, nsamples=nsamples)
        np.testing.assert_array_equal((sd < 0)[~on_surface], inside[~on_surface])
        np.testing.assert_array_equal(sd[on_surface], 0)
    np.testing.assert_allclose(np.abs(tree.compute_signed_distance(pts)), tree.compute_distance(pts))


def test_pinhole_rays_are_open3ds():
    r = kdsample.create_rays_pinhole(90.0, [0, 0, 0], [0, 0, 5], [0, 1, 0], 4, 2)
    assert r.shape == (2, 4, 6) and r.dtype == np.float32
    # Open3D 0.20's rays for this view, printed by Open3D itself.
    np.testing.assert_allclose(r[0, 0], [0, 0, 5, 0.75, -0.25, -1], atol=1e-6)
    np.testing.assert_allclose(r[1, 3], [0, 0, 5, -0.75, 0.25, -1], atol=1e-6)
    k = np.array([[2.0, 0, 2], [0, 2, 1], [0, 0, 1]])
    e = np.eye(4)
    e[:3, 3] = [1, 2, 3]
    r = kdsample.create_rays_pinhole(k, e, 4, 2)
    np.testing.assert_allclose(r[0, 0], [-1, -2, -3, -0.75, -0.25, 1], atol=1e-6)
    r2 = kdsample.create_rays_pinhole(intrinsic_matrix=k, extrinsic_matrix=e, width_px=4, height_px=2)
    np.testing.assert_array_equal(r, r2)
    try:
        import open3d as o3d
    except ImportError:
        return
    a = 0.3
    e[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    k[0, 1] = 0.5
    theirs = o3d.t.geometry.RaycastingScene.create_rays_pinhole(o3d.core.Tensor(k), o3d.core.Tensor(e), 7, 5).numpy()
    np.testing.assert_allclose(kdsample.create_rays_pinhole(k, e, 7, 5), theirs, rtol=1e-6, atol=1e-6)
    args = dict(fov_deg=60, center=[0.5, 0.5, 0.5], eye=[-1, -1, -1], up=[0, 0, 1], width_px=32, height_px=24)
    theirs = o3d.t.geometry.RaycastingScene.create_rays_pinhole(**args).numpy()
    np.testing.assert_allclose(kdsample.create_rays_pinhole(**args), theirs, rtol=1e-6, atol=1e-6)


def test_rays_of_any_shape_float64_and_lists_give_the_same_answers():
    v, f = kdsample.load("builtin:mountain:4")
    tree = kdsample.KdTree(v, f)
    c = (v.min(0) + v.max(0)) / 2
    rays = kdsample.create_rays_pinhole(60.0, c, c + [0, 3, 3], [0, 1, 0], 16, 12)
    flat = rays.reshape(-1, 6)
    hit = tree.cast_rays(rays)
    assert hit["t_hit"].shape == (12, 16) and hit["primitive_uvs"].shape == (12, 16, 2)
    assert hit["primitive_normals"].shape == (12, 16, 3) and hit["start_leaves"].shape == (12, 16)
    flat_hit = tree.cast_rays(flat)
    for key in hit:
        np.testing.assert_array_equal(hit[key].reshape(flat_hit[key].shape), flat_hit[key])
    np.testing.assert_array_equal(tree.cast_rays(rays.astype(np.float64))["t_hit"], hit["t_hit"])
    np.testing.assert_array_equal(tree.cast_rays(flat[:5].tolist())["t_hit"], flat_hit["t_hit"][:5])
    assert tree.test_occlusion(rays).shape == (12, 16)
    assert tree.count_intersections(rays).shape == (12, 16)
    np.testing.assert_array_equal(tree.cast_rays(flat[3])["t_hit"], flat_hit["t_hit"][3])
    tfar = np.full((12, 16), 0.5)
    np.testing.assert_array_equal(tree.test_occlusion(rays, tfar=tfar), tree.test_occlusion(flat, tfar=0.5).reshape(12, 16))
    assert tree.compute_distance(np.zeros((2, 3, 3))).shape == (2, 3)


def test_one_tree_answers_eight_threads_as_one():
    v, f = kdsample.load("builtin:sphereflake:1")
    tree = kdsample.KdTree(v, f)
    rays = awkward_rays(v, 20000, seed=11)
    pts = rays[:5000, :3].copy()
    want = (tree.cast_rays(rays)["t_hit"], tree.count_intersections(rays), tree.compute_distance(pts), tree.test_occlusion(rays))
    results, errors = [None] * 8, []

    def work(i):
        try:
            results[i] = (tree.cast_rays(rays)["t_hit"], tree.count_intersections(rays), tree.compute_distance(pts), tree.test_occlusion(rays))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for r in results:
        for got, exp in zip(r, want):
            np.testing.assert_array_equal(got, exp)


def test_default_tree_is_the_fast_preset():
    v, f = kdsample.load("builtin:mountain:5")
    default, fast = kdsample.KdTree(v, f), kdsample.KdTree(v, f, preset="fast")
    assert default.stats()["nodes"] == fast.stats()["nodes"]
    assert default.stats()["sah_cost"] == fast.stats()["sah_cost"]


def test_bad_queries_raise_naming_the_argument():
    v, f = grid_cube(1)
    tree = kdsample.KdTree(v, f)
    ok = np.array([[0.5, 0.5, 2, 0, 0, -1]], np.float32)
    cases = [
        (TypeError, "rays", lambda: tree.count_intersections(ok.astype(bool))),
        (TypeError, "rays", lambda: tree.list_intersections("rays")),
        (ValueError, "rays", lambda: tree.list_intersections(ok[:, :4])),
        (ValueError, "query_points", lambda: tree.compute_closest_points(np.zeros((4, 2)))),
        (ValueError, "non-finite", lambda: tree.compute_distance(np.array([[0, np.nan, 0]]))),
        (TypeError, "query_points", lambda: tree.compute_occupancy([["a", "b", "c"]])),
        (ValueError, "nsamples", lambda: tree.compute_occupancy(np.zeros((1, 3)), nsamples=2)),
        (ValueError, "tfar", lambda: tree.count_intersections(ok, tfar=np.ones(2))),
        (ValueError, "fov_deg", lambda: kdsample.create_rays_pinhole(0.0, [0, 0, 0], [0, 0, 1], [0, 1, 0], 4, 4)),
        (ValueError, "up", lambda: kdsample.create_rays_pinhole(60.0, [0, 0, 0], [0, 0, 1], [0, 0, 1], 4, 4)),
        (ValueError, "center", lambda: kdsample.create_rays_pinhole(60.0, [0, 0, 0], [0, 0, 0], [0, 1, 0], 4, 4)),
        (ValueError, "width_px", lambda: kdsample.create_rays_pinhole(60.0, [0, 0, 0], [0, 0, 1], [0, 1, 0], 0, 4)),
        (ValueError, "intrinsic_matrix", lambda: kdsample.create_rays_pinhole(np.eye(2), np.eye(4), 4, 4)),
        (ValueError, "singular", lambda: kdsample.create_rays_pinhole(np.zeros((3, 3)), np.eye(4), 4, 4)),
        (TypeError, "missing", lambda: kdsample.create_rays_pinhole(60.0, [0, 0, 0])),
        (ValueError, "points", lambda: kdsample.KdTree(v).compute_distance(np.zeros((1, 3)))),
    ]
    for exc, words, call in cases:
        with pytest.raises(exc, match=words):
            call()


def test_type_stubs_name_every_public_function_and_method():
    import ast

    stub = ast.parse((Path(__file__).resolve().parents[1] / "pysrc" / "kdsample" / "__init__.pyi").read_text())
    top = {n.name for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    top |= {t.id for n in stub.body if isinstance(n, ast.AnnAssign) for t in [n.target]}
    public = {n for n in kdsample.__all__}
    assert public - top == set(), "functions without stubs"
    assert kdsample.__version__ and kdsample.INVALID_ID == 2**32 - 1
    (cls,) = [n for n in stub.body if isinstance(n, ast.ClassDef) and n.name == "KdTree"]
    methods = {n.name for n in cls.body if isinstance(n, ast.FunctionDef)}
    have = {m for m in dir(kdsample.KdTree) if not m.startswith("_")} | {"__init__", "__len__"}
    assert have - methods == set(), "methods without stubs"


def test_several_meshes_in_one_tree_report_their_geometry_and_face():
    a, fa = grid_cube(1)
    b, fb = kdsample.load("builtin:sphereflake:0")
    b = (b - b.min(0)) / (b.max(0) - b.min(0)).max() + [3.0, 0.0, 0.0]  # beside the box
    quad = np.array([[0, 0, -2], [1, 0, -2], [1, 1, -2], [0, 1, -2]], np.float32)
    meshes = [(a, fa), (b.astype(np.float32), fb), (quad, np.array([[0, 1, 2, 3]]))]
    tree = kdsample.KdTree.from_meshes(meshes)
    whole_v = np.concatenate([m[0] for m in meshes[:2]])
    whole_f = np.concatenate([fa, fb + len(a)])
    rays = awkward_rays(whole_v, 3000, seed=2)
    hit = tree.cast_rays(rays)
    # Against one tree per mesh: the nearest of their hits, with its mesh's index.
    per = [kdsample.KdTree(v, f).cast_rays(rays) for v, f in meshes]
    t = np.stack([p["t_hit"] for p in per])
    best = np.argmin(t, axis=0)
    missed = np.isinf(t.min(0))
    np.testing.assert_array_equal(hit["t_hit"], t.min(0))
    np.testing.assert_array_equal(hit["geometry_ids"][~missed], best[~missed])
    want_prim = np.choose(best, [p["primitive_ids"] for p in per])
    # The same t everywhere (above); a tie at a shared edge (two triangles, one t) may name either
    # triangle, as verify's hits_agree allows, so a handful of these rays aimed at edges may differ.
    assert (hit["primitive_ids"] != want_prim)[~missed].mean() < 0.005
    assert np.all(hit["geometry_ids"][missed] == kdsample.INVALID_ID)
    assert set(np.unique(hit["geometry_ids"][~missed])) >= {0, 1}
    # A ray down through the quad and the box: the box's top and bottom, then the quad (its face 0).
    down = np.array([[0.25, 0.75, 5, 0, 0, -1]], np.float32)
    every = tree.list_intersections(down)
    np.testing.assert_array_equal(every["geometry_ids"], [0, 0, 2])
    assert every["primitive_ids"][-1] == 0
    near = tree.compute_closest_points(np.array([[3.5, 0.5, 0.5], [0.5, 0.5, -3]], np.float32))
    np.testing.assert_array_equal(near["geometry_ids"], [1, 2])
    del whole_f
    with pytest.raises(ValueError, match="mesh 1: face 0: vertex index"):
        kdsample.KdTree.from_meshes([(a, fa), (a, fa + 100)])
    with pytest.raises(TypeError, match="meshes"):
        kdsample.KdTree.from_meshes([a])


def test_saved_and_pickled_trees_answer_as_the_tree_saved(tmp_path):
    import pickle

    v, f = kdsample.load("builtin:sphereflake:1")
    rays = awkward_rays(v, 3000, seed=4)
    a, fa = grid_cube(1)
    for tree in [kdsample.KdTree(v, f, sample=10, refine=True), kdsample.KdTree.from_meshes([(v, f), (a + 5, fa)])]:
        want = tree.cast_rays(rays)
        path = tmp_path / "tree.kdt"
        tree.save(path)
        for back in [kdsample.KdTree.load(str(path), threads=1), pickle.loads(pickle.dumps(tree))]:
            got = back.cast_rays(rays)
            for key in want:
                np.testing.assert_array_equal(got[key], want[key])
            assert back.stats() == tree.stats()
        assert not list(tmp_path.glob("*.tmp-*")), "no temporary file left"
    with pytest.raises(FileNotFoundError, match="missing.kdt"):
        kdsample.KdTree.load(tmp_path / "missing.kdt")
    (tmp_path / "bad.kdt").write_bytes(b"KDSAMPLE-ACCEL\x00\x01" + b"\x00" * 20)
    with pytest.raises(ValueError, match=r"bad\.kdt: not a saved kdsample tree"):
        kdsample.KdTree.load(tmp_path / "bad.kdt")
    with pytest.raises(ValueError, match="points"):
        kdsample.KdTree(v).save(tmp_path / "points.kdt")


def test_point_queries_keep_float64_points_far_from_the_origin():
    # Issue 41's case: float32 storage gave distances 0, 0, 0.0625 and indices 0, 1, 2.
    pts = np.array([[1e6, 0, 0], [1e6 + 0.03, 0, 0], [1e6 + 0.07, 0, 0]])
    d, i = kdsample.KdTree(pts).query([1e6 + 0.03, 0, 0], k=3)
    assert list(i) == [1, 0, 2]
    np.testing.assert_array_equal(d, [0.0, (1e6 + 0.03) - 1e6, (1e6 + 0.07) - (1e6 + 0.03)])
    assert kdsample.KdTree(pts).query_ball_point([1e6 + 0.03, 0, 0], 0.035) == [0, 1]


def test_point_trees_answer_k_nearest_and_ball_queries_as_brute_force():
    rng = np.random.default_rng(9)
    pts = np.round(rng.random((3000, 3)) * 8) / 4  # a coarse grid: duplicates and tied distances
    pts = pts.astype(np.float32)
    tree = kdsample.KdTree(pts)
    q = np.concatenate([rng.random((300, 3)) * 2, pts[:100]]).astype(np.float32)
    # Exact in float64 (the float32 points and queries widened), coordinate by coordinate.
    q64, p64 = q.astype(np.float64), pts.astype(np.float64)
    d2 = ((q64[:, None, :] - p64[None, :, :]) ** 2).sum(-1)
    order = np.lexsort((np.broadcast_to(np.arange(len(pts)), d2.shape), d2), axis=1)
    for k in (1, 8):
        d, i = tree.query(q, k=k)
        assert d.dtype == np.float64 and i.dtype == np.int64
        want = order[:, :k] if k > 1 else order[:, 0]
        np.testing.assert_array_equal(i, want)
        np.testing.assert_array_equal(d, np.sqrt(np.take_along_axis(d2, want.reshape(len(q), -1), 1)).reshape(d.shape))
    lists = tree.query_ball_point(q, 0.5)
    for row, dd in zip(lists, d2):
        assert row == list(np.nonzero(dd <= 0.25)[0])
    assert tree.query_ball_point(q[0], 0.5) == lists[0]
    d, i = kdsample.KdTree(pts[:3]).query(q[:2], k=5)
    assert np.all(np.isinf(d[:, 3:])) and np.all(i[:, 3:] == 3)
    with pytest.raises(ValueError, match="over triangles"):
        kdsample.KdTree(*kdsample.load("builtin:tetra:1")).query(q)
