"""Tests of the Python module: exact hits on real meshes, sampled trees, bad input, the GIL."""

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import kdsample

SCENES = Path(os.environ.get("KDSAMPLE_SCENES", Path(__file__).resolve().parents[2] / ".." / "shared" / "scenes"))
MESHES = ["stanford-bunny.obj", "spot.obj", "teapot.obj", "fandisk.obj", "suzanne.obj", "dragon_vrip_res4.ply.gz"]


def shared(name):
    p = SCENES / name
    if not p.exists():
        pytest.skip(f"skipped: {p} not found (set KDSAMPLE_SCENES)")
    return str(p)


def random_rays(vertices, n, seed):
    """Rays from a sphere around the mesh toward random points of its box, plus axis-parallel rays
    through vertices and rays starting inside the box."""
    rng = np.random.default_rng(seed)
    lo, hi = vertices.min(0), vertices.max(0)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo)
    d = rng.normal(size=(n, 3))
    o = c + r * d / np.linalg.norm(d, axis=1, keepdims=True)
    o[: n // 4] = lo + rng.random((n // 4, 3)) * (hi - lo)  # inside the box
    target = lo + rng.random((n, 3)) * (hi - lo)
    k = n // 8  # axis-parallel through vertices
    axis = rng.integers(0, 3, k)
    target[:k] = vertices[rng.integers(0, len(vertices), k)]
    o[:k] = target[:k]
    o[np.arange(k), axis] = lo[axis] - r
    rays = np.empty((n, 6), np.float32)
    rays[:, :3] = o
    rays[:, 3:] = target - o
    return rays


@pytest.mark.parametrize("name", MESHES)
def test_hits_equal_brute_force_on_shared_meshes(name):
    v, f = kdsample.load(shared(name))
    rays = random_rays(v, 1500 if len(f) < 20000 else 400, seed=len(f))
    want_t, want_id = kdsample.brute_force_cast(v, f, rays)
    for preset in ["pbrt", "fast", "thesis", "thesis-pbrt", "thesis-fit"]:
        got = kdsample.KdTree(v, f, preset=preset).cast_rays(rays)
        np.testing.assert_array_equal(got["t_hit"], want_t, err_msg=preset)
        np.testing.assert_array_equal(got["primitive_ids"], want_id, err_msg=preset)
    assert np.isfinite(want_t).mean() > 0.2, "the rays should hit the mesh often"


def test_hits_agree_with_an_independent_numpy_ray_triangle_test():
    v, f = kdsample.load(shared("spot.obj"))
    rays = random_rays(v, 300, seed=2)
    got = kdsample.KdTree(v, f).cast_rays(rays)
    # Moller-Trumbore over every triangle, in numpy (float64): a different test, so compare with a
    # tolerance and allow the rare ray through an edge to differ.
    p0, p1, p2 = (v[f[:, i]].astype(np.float64) for i in range(3))
    e1, e2 = p1 - p0, p2 - p0
    agree = 0
    for i, ray in enumerate(rays.astype(np.float64)):
        o, d = ray[:3], ray[3:]
        pv = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = o - p0
            u = np.einsum("ij,ij->i", tv, pv) * inv
            qv = np.cross(tv, e1)
            w = (qv @ d) * inv
            t = np.einsum("ij,ij->i", e2, qv) * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t >= 0)
        t_np = t[ok].min() if ok.any() else np.inf
        t_kd = got["t_hit"][i]
        if np.isinf(t_np) and np.isinf(t_kd) or abs(t_np - t_kd) <= 1e-4 * max(1.0, abs(t_np)):
            agree += 1
    assert agree >= 0.99 * len(rays), f"{agree} of {len(rays)} agree"
    hit = np.isfinite(got["t_hit"])
    n = got["primitive_normals"][hit]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-5)
    uv = got["primitive_uvs"][hit]
    ids = got["primitive_ids"][hit]
    pts = (1 - uv.sum(1))[:, None] * v[f[ids, 0]] + uv[:, :1] * v[f[ids, 1]] + uv[:, 1:] * v[f[ids, 2]]
    want = rays[hit, :3] + got["t_hit"][hit, None] * rays[hit, 3:]
    np.testing.assert_allclose(pts, want, atol=1e-3)


def test_secondary_rays_started_in_their_hit_leaf_answer_as_from_the_root():
    v, f = kdsample.load(shared("dragon_vrip_res4.ply.gz"))
    tree = kdsample.KdTree(v, f, preset="fast")
    primary = random_rays(v, 4000, seed=5)
    hit = tree.cast_rays(primary)
    assert hit["start_leaves"].dtype == np.uint32
    ok = np.isfinite(hit["t_hit"])
    assert (hit["start_leaves"][~ok] == 2**32 - 1).all() and (hit["start_leaves"][ok] != 2**32 - 1).all()
    # From each hit, pushed off the surface: one ray toward a light (segment) and one bounce ray.
    n = hit["primitive_normals"][ok]
    n = np.where((np.einsum("ij,ij->i", n, primary[ok, 3:]) > 0)[:, None], -n, n)
    o = primary[ok, :3] + hit["t_hit"][ok, None] * primary[ok, 3:] + 1e-4 * n
    light = v.max(0) * 2.0
    shadow = np.hstack([o, light - o]).astype(np.float32)
    bounce = np.hstack([o, n + np.float32(0.3)]).astype(np.float32)
    starts = hit["start_leaves"][ok]
    assert len(starts) > 500
    np.testing.assert_array_equal(tree.test_occlusion(shadow, 0.0, 1.0, start_leaves=starts),
                                  tree.test_occlusion(shadow, 0.0, 1.0))
    for key in ["t_hit", "primitive_ids"]:
        np.testing.assert_array_equal(tree.cast_rays(bounce, start_leaves=starts)[key], tree.cast_rays(bounce)[key])
    # Any start is safe: random values give the same answers.
    junk = np.random.default_rng(1).integers(0, 2**32, len(starts), dtype=np.uint32)
    np.testing.assert_array_equal(tree.test_occlusion(shadow, 0.0, 1.0, start_leaves=junk),
                                  tree.test_occlusion(shadow, 0.0, 1.0))
    with pytest.raises(TypeError, match="start_leaves"):
        tree.test_occlusion(shadow, start_leaves=starts.astype(np.int64))
    with pytest.raises(ValueError, match="start_leaves: expected"):
        tree.cast_rays(bounce, start_leaves=starts[:-1])


@pytest.mark.parametrize("percent,refine", [(50, True), (10, True), (1, True), (10, False), (1, False)])
def test_sampled_trees_give_the_same_hits_as_full_ones(percent, refine):
    v, f = kdsample.load(shared("stanford-bunny.obj"))
    rays = random_rays(v, 20000, seed=5)
    full = kdsample.KdTree(v, f).cast_rays(rays)
    t = kdsample.KdTree(v, f, sample=percent, refine=refine, seed=3)
    got = t.cast_rays(rays)
    for k in ["t_hit", "primitive_ids", "primitive_uvs", "primitive_normals"]:
        np.testing.assert_array_equal(got[k], full[k], err_msg=k)
    s = t.stats()
    assert s["sample_percent"] == percent and s["refine"] == refine
    occ = t.test_occlusion(rays, 0.0, np.where(np.isfinite(full["t_hit"]), full["t_hit"] * 0.999, np.inf).astype(np.float32))
    assert occ.dtype == bool and occ.sum() < 0.05 * len(rays), "stopping short of the closest hit is mostly unblocked"


def test_stats_use_the_names_of_build_json():
    v, f = kdsample.load("builtin:mountain:4")
    s = kdsample.KdTree(v, f, preset="fast").stats()
    for k in ["primitives", "nodes", "inner_nodes", "leaves", "max_depth", "sah_cost", "build_seconds"]:
        assert k in s, k
    assert s["nodes"] == s["inner_nodes"] + s["leaves"]
    assert s["primitives"] == len(f)
    pts = kdsample.KdTree(v, leaf_size=8, preset="thesis")
    assert pts.stats()["primitives"] == len(np.unique(v, axis=0))


def test_faces_of_any_integer_type_and_polygons_index_the_callers_faces():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], np.float64)
    quads = np.array([[0, 1, 2, 3]], np.int64)
    rays = np.array([[0.2, 0.8, 1, 0, 0, -1], [0.8, 0.2, 1, 0, 0, -1], [5, 5, 1, 0, 0, -1]], np.float32)
    r = kdsample.KdTree(v, quads).cast_rays(rays)
    assert list(r["primitive_ids"]) == [0, 0, kdsample.INVALID_ID]
    assert list(r["geometry_ids"]) == [0, 0, kdsample.INVALID_ID]
    tris = np.array([[0, 1, 4], [0, 1, 2], [0, 2, 3]], np.int32)  # face 0 has zero area
    r = kdsample.KdTree(v.astype(np.float32), tris).cast_rays(rays)
    assert list(r["primitive_ids"]) == [2, 1, kdsample.INVALID_ID]
    np.testing.assert_array_equal(r["primitive_normals"][:2], [[0, 0, 1], [0, 0, 1]])
    strided = np.repeat(rays, 2, axis=0)[::2]
    assert not strided.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(kdsample.KdTree(v, tris).cast_rays(strided)["t_hit"], r["t_hit"])


def test_bad_arrays_raise_saying_which_argument_and_why():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2]], np.uint32)
    tree = kdsample.KdTree(v, f)
    ok = np.array([[0.2, 0.2, 1, 0, 0, -1]], np.float32)
    cases = [
        (TypeError, "rays", lambda: tree.cast_rays(ok.astype(bool))),
        (ValueError, "rays", lambda: tree.cast_rays(ok[:, :5].copy())),
        (ValueError, "tfar", lambda: tree.cast_rays(ok, tfar=np.ones(3, np.float32))),
        (TypeError, "tnear", lambda: tree.cast_rays(ok, tnear="near")),
        (TypeError, "vertices", lambda: kdsample.KdTree(v.astype(np.int32), f)),
        (ValueError, "vertices", lambda: kdsample.KdTree(v[:, :2].copy(), f)),
        (TypeError, "faces", lambda: kdsample.KdTree(v, f.astype(np.float32))),
        (ValueError, "vertex index 7", lambda: kdsample.KdTree(v, np.array([[0, 1, 7]], np.uint32))),
        (ValueError, "vertex index -1", lambda: kdsample.KdTree(v, np.array([[0, 1, -1]], np.int32))),
        (ValueError, "non-finite", lambda: kdsample.KdTree(np.array([[0, 0, np.inf]] * 3, np.float32), f)),
        (ValueError, "preset", lambda: kdsample.KdTree(v, f, preset="embree")),
        (ValueError, "sample percent", lambda: kdsample.KdTree(v, f, sample=0)),
        (ValueError, "refine", lambda: kdsample.KdTree(v, f, refine=True)),
        (ValueError, "intersection cost", lambda: kdsample.KdTree(v, f, isect_cost=-1)),
        (ValueError, "threads", lambda: kdsample.KdTree(v, f, threads=0)),
        (ValueError, "points", lambda: kdsample.KdTree(v).cast_rays(ok)),
    ]
    for exc, words, call in cases:
        with pytest.raises(exc, match=words):
            call()


def test_load_raises_file_not_found_and_value_errors_naming_file_and_line(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.obj"):
        kdsample.load(str(tmp_path / "missing.obj"))
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(ValueError, match=r"bad\.obj:4"):
        kdsample.load(str(bad))
    cloud = tmp_path / "cloud.xyz"
    cloud.write_text("0 0 0\n1 2 3\n")
    v, f = kdsample.load(str(cloud))
    assert v.shape == (2, 3) and f.shape == (0, 3)


def test_casts_release_the_gil():
    v, f = kdsample.load("builtin:mountain:6")
    tree = kdsample.KdTree(v, f, threads=1)
    rays = random_rays(v, 1_500_000, seed=1)
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=tick)
    th.start()
    time.sleep(0.02)
    t0 = time.perf_counter()
    tree.cast_rays(rays)
    t1 = time.perf_counter()
    stop.set()
    th.join()
    during = [t for t in ticks if t0 < t < t1]
    assert t1 - t0 > 0.05, "the cast should take a while"
    assert len(during) >= 5, f"{len(during)} ticks of the other thread during a {t1 - t0:.2f} s cast"


def test_builder_kwarg_builds_with_another_builder_and_the_same_answers():
    # What an experiment's verdict prints for a full build by another builder: `builder="pruned"` under
    # the `pbrt` preset builds the exact builder's tree; a bad name is a ValueError naming `builder`.
    v, f = kdsample.load("builtin:tetra:4")
    exact = kdsample.KdTree(v, f, preset="pbrt")
    pruned = kdsample.KdTree(v, f, preset="pbrt", builder="pruned:64")
    binned = kdsample.KdTree(v, f, preset="pbrt", builder="binned", sample=20, refine=True)
    assert pruned.stats()["nodes"] == exact.stats()["nodes"]
    rng = np.random.default_rng(5)
    origins = rng.uniform(-2, 2, (2000, 3)).astype(np.float32)
    dirs = rng.normal(size=(2000, 3)).astype(np.float32)
    rays = np.hstack([origins, dirs])
    want = exact.cast_rays(rays)["t_hit"]
    for t in (pruned, binned):
        np.testing.assert_array_equal(t.cast_rays(rays)["t_hit"], want)
    with pytest.raises(ValueError, match="builder"):
        kdsample.KdTree(v, f, builder="fastest")


@pytest.mark.parametrize("mode", [[], ["--table"], ["--spatial"]])
def test_bench_script_answers_a_missing_mesh_in_one_line(tmp_path, mode):
    import subprocess
    import sys

    bench = Path(__file__).resolve().parents[1] / "bench.py"
    missing = tmp_path / "MISSING.ply.gz"
    out = subprocess.run([sys.executable, str(bench), str(missing), *mode], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and "Traceback" not in out.stderr, out.stderr
