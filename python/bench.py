"""kdsample against what Python users have: Open3D's RaycastingScene and trimesh with embreex.

Casts the standard view's primary rays (1024 x 1024, the camera of `kdsample render`) and shadow rays
toward its light through each library, on the same numpy arrays, in one process, and checks the hit
fractions agree. Build time counts everything before the first ray can be answered (Open3D and trimesh
build their Embree BVH lazily: their "build" is the first cast minus a warm cast).

    python3 python/bench.py [SCENE] [--repeat 5] [--size 1024] [--json]
    python3 python/bench.py [SCENE] --methods [--points 1000000]
    python3 python/bench.py [SCENE] --neighbours [--points 1000000]
    python3 python/bench.py [SCENE ...] --spatial [--points 1000000] [--queries 200000]

`--table` measures every method against the fastest installed peer, in one run, on 1024 x 1024 pinhole
rays from `create_rays_pinhole` (Open3D's camera) and 200,000 points uniform in the box: the build
(`KdTree(v, f)` against `add_triangles` + the first cast minus a warm cast), build + one view, `cast_rays`,
`test_occlusion`, `count_intersections`, `list_intersections`, `compute_closest_points`, and
`kdsample.trimesh.RayMeshIntersector.intersects_first` against trimesh's `ray_pyembree` one. Each round runs
kdsample then each peer; a ratio is the median of the rounds' ratios (peer time / kdsample time: above 1,
kdsample is faster). It also counts the rays whose crossing counts differ from Open3D's and checks a
sample of them against brute force.

    python3 python/bench.py SCENE... --table [--repeat 5] [--points 200000]

`--methods` times every RaycastingScene method kdsample has (count and list intersections on the
primary rays, closest points, distances, signed distances and occupancy on points uniform in the box)
against Open3D's on the same arrays, and checks the answers agree where both are exact.

`--neighbours` times a point tree's build plus `query` (k = 1 and 8) and `query_ball_point` against
scipy's `cKDTree` (all cores, `workers=-1`), on points uniform in the unit cube and on the scene's
vertices, with as many uniform query points; each round runs both in turn, and the speed ratio is the
median of the rounds' ratios.

`--spatial` times `kdsample.spatial.cKDTree` (float64, scipy's interface) against scipy's `cKDTree`
(`workers=-1`) and pykdtree, on each SCENE's vertices and on uniform points in 2 and 3 dimensions: the
build alone, build + QUERIES queries at k = 1, 8 and 32, and `query_ball_point`, `query_pairs` and
`count_neighbors` (radii holding about 8 points). Each round runs the libraries in turn; a ratio is the
median of the rounds' ratios (peer time / kdsample time: above 1, kdsample is faster). pykdtree answers
k-nearest queries only.

Needs `pip install ./python` and, for the peers, `pip install open3d-cpu trimesh embreex` (each peer is
skipped, with a note, when missing).
"""

import argparse
import json
import statistics
import sys
import time

import numpy as np

import kdsample


def standard_view(vertices, faces, size):
    """Primary rays of kdsample's standard view over the triangles' box, and its light."""
    used = vertices[faces.reshape(-1)]
    lo, hi = used.min(0).astype(np.float64), used.max(0).astype(np.float64)
    c, d = (lo + hi) / 2, np.linalg.norm(hi - lo)
    eye = c + d * np.array([0.6, 0.5, 1.0]) / np.linalg.norm([0.6, 0.5, 1.0])
    fwd = (c - eye) / np.linalg.norm(c - eye)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    tan_half = np.tan(np.radians(22.5))
    s = (2 * (np.arange(size) + 0.5) / size - 1) * tan_half
    sx, sy = np.meshgrid(s, -s)
    dirs = fwd + sx[..., None] * right + sy[..., None] * up
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    rays = np.empty((size * size, 6), np.float32)
    rays[:, :3] = eye
    rays[:, 3:] = dirs.reshape(-1, 3)
    return rays, (c + d * np.array([0.3, 1.0, 0.2])).astype(np.float32), d


def shadow_rays(primary, t_hit, normals, light, diag):
    """From each primary hit (nudged off the surface) toward the light, tfar at the light."""
    hit = np.isfinite(t_hit)
    o = primary[hit, :3] + t_hit[hit, None] * primary[hit, 3:]
    n = normals[hit]
    n = np.where((np.einsum("ij,ij->i", n, primary[hit, 3:]) > 0)[:, None], -n, n)
    o = o + 1e-4 * diag * n
    to = light - o
    dist = np.linalg.norm(to, axis=1)
    rays = np.empty((len(o), 6), np.float32)
    rays[:, :3] = o
    rays[:, 3:] = to / dist[:, None]
    return rays, dist.astype(np.float32)


def median_time(f, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_kdsample(v, f, rays, srays, sfar, repeat, **kw):
    build = median_time(lambda: kdsample.KdTree(v, f, **kw), repeat)
    tree = kdsample.KdTree(v, f, **kw)
    hits = tree.cast_rays(rays)
    cast = median_time(lambda: tree.cast_rays(rays), repeat)
    occ = tree.test_occlusion(srays, 0.0, sfar)
    shadow = median_time(lambda: tree.test_occlusion(srays, 0.0, sfar), repeat)
    # The same shadow rays started in their primary hit's leaf (cast_rays' start_leaves).
    starts = hits["start_leaves"][np.isfinite(hits["t_hit"])]
    assert (tree.test_occlusion(srays, 0.0, sfar, start_leaves=starts) == occ).all()
    from_leaf = median_time(lambda: tree.test_occlusion(srays, 0.0, sfar, start_leaves=starts), repeat)
    return build, cast, shadow, np.isfinite(hits["t_hit"]).mean(), occ.mean(), from_leaf


def bench_open3d(v, f, rays, srays, sfar, repeat):
    import open3d as o3d

    def make():
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
        return scene

    t_rays = o3d.core.Tensor(rays)

    def first_cast():
        s = make()
        t0 = time.perf_counter()
        s.cast_rays(t_rays)
        return time.perf_counter() - t0

    scene = make()
    hits = scene.cast_rays(t_rays)
    cast = median_time(lambda: scene.cast_rays(t_rays), repeat)
    build = statistics.median([first_cast() for _ in range(repeat)]) - cast
    s_rays = srays.copy()
    # Open3D's test_occlusion takes tnear/tfar as scalars: scale directions so tfar = 1 means the light.
    s_rays[:, 3:] *= sfar[:, None]
    t_s = o3d.core.Tensor(np.ascontiguousarray(s_rays))
    occ = scene.test_occlusions(t_s, tnear=0.0, tfar=1.0).numpy()
    shadow = median_time(lambda: scene.test_occlusions(t_s, tnear=0.0, tfar=1.0), repeat)
    return build, cast, shadow, np.isfinite(hits["t_hit"].numpy()).mean(), occ.mean(), None


def bench_trimesh(v, f, rays, repeat):
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    mesh = trimesh.Trimesh(v, f, process=False)
    o, d = rays[:, :3], rays[:, 3:]

    def first_cast():
        r = RayMeshIntersector(mesh)
        t0 = time.perf_counter()
        r.intersects_first(o, d)
        return time.perf_counter() - t0

    r = RayMeshIntersector(mesh)
    ids = r.intersects_first(o, d)
    cast = median_time(lambda: r.intersects_first(o, d), repeat)
    build = statistics.median([first_cast() for _ in range(repeat)]) - cast
    return build, cast, None, (ids >= 0).mean(), None


def pinhole_view(v, f, size):
    """The standard view's camera as `create_rays_pinhole` rays (size x size, 45 degrees), flattened."""
    used = v[f.reshape(-1)].astype(np.float64)
    lo, hi = used.min(0), used.max(0)
    c, d = (lo + hi) / 2, np.linalg.norm(hi - lo)
    eye = c + d * np.array([0.6, 0.5, 1.0]) / np.linalg.norm([0.6, 0.5, 1.0])
    return kdsample.create_rays_pinhole(45.0, c, eye, [0.0, 1.0, 0.0], size, size).reshape(-1, 6)


def uv_sphere(seg=64, stacks=32):
    """A unit UV sphere with shared vertices (float32 corners, uint32 faces)."""
    th = np.pi * np.arange(1, stacks) / stacks
    ph = 2 * np.pi * np.arange(seg) / seg
    ring = np.stack(np.broadcast_arrays(np.sin(th)[:, None] * np.cos(ph), np.sin(th)[:, None] * np.sin(ph), np.cos(th)[:, None]), -1)
    v = np.vstack([[0, 0, 1], ring.reshape(-1, 3), [0, 0, -1]]).astype(np.float32)
    at = lambda i, j: 1 + (i - 1) * seg + j % seg  # noqa: E731
    j = np.arange(seg)
    faces = [np.stack([np.zeros(seg, int), at(1, j), at(1, j + 1)], 1)]
    for i in range(1, stacks - 1):
        a, b, c, d = at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)
        faces += [np.stack([a, c, d], 1), np.stack([a, d, b], 1)]
    faces.append(np.stack([at(stacks - 1, j), np.full(seg, len(v) - 1), at(stacks - 1, j + 1)], 1))
    return v, np.vstack(faces).astype(np.uint32)


def closest_points_f64(v, f, pts, chunk=128):
    """The nearest surface point of each point by testing every triangle in float64 (numpy), the plain
    way: the projection onto the plane when inside, else the nearest point of the three edges."""
    a, b, c = (v[f[:, k]].astype(np.float64) for k in range(3))
    n = np.cross(b - a, c - a)
    out = np.empty((len(pts), 3))
    for s in range(0, len(pts), chunk):
        p = pts[s : s + chunk, None, :].astype(np.float64)
        q = p - n * (np.einsum("ptk,tk->pt", p - a, n) / np.einsum("tk,tk->t", n, n))[..., None]
        inside = np.ones(q.shape[:2], bool)
        for s0, t0 in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("ptk,tk->pt", np.cross(t0 - s0, q - s0), n) >= 0
        best = np.where(inside[..., None], q, np.inf)
        for s0, t0 in ((a, b), (b, c), (c, a)):
            e = t0 - s0
            u = np.clip(np.einsum("ptk,tk->pt", p - s0, e) / np.einsum("tk,tk->t", e, e), 0, 1)
            cand = s0 + u[..., None] * e
            closer = np.linalg.norm(cand - p, axis=-1) < np.linalg.norm(best - p, axis=-1)
            best = np.where(closer[..., None], cand, best)
        d = np.linalg.norm(best - p, axis=-1)
        out[s : s + chunk] = best[np.arange(len(p)), d.argmin(1)]
    return out


def closest_point_errors(n=5000, seed=6):
    """Median and max distance of kdsample's and Open3D's closest points from a float64 reference, on a
    UV sphere at points near its shared vertices and edges (pushed off the surface by 1e-3 to 0.5)."""
    v, f = uv_sphere()
    rng = np.random.default_rng(seed)
    face, corner = f[rng.integers(0, len(f), n)], rng.integers(0, 3, n)
    k = np.arange(n)
    midpoints = (v[face[k, corner]].astype(np.float64) + v[face[k, (corner + 1) % 3]]) / 2
    base = np.where((rng.random(n) < 0.5)[:, None], v[rng.integers(0, len(v), n)], midpoints)
    h = 10 ** rng.uniform(-3, np.log10(0.5), n) * rng.choice([-1, 1], n)
    pts = (base + base / np.linalg.norm(base, axis=1, keepdims=True) * h[:, None]).astype(np.float32)
    ref = closest_points_f64(v, f, pts)
    got = {"kdsample": kdsample.KdTree(v, f).compute_closest_points(pts)["points"]}
    try:
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
        got["Open3D"] = scene.compute_closest_points(o3d.core.Tensor(pts))["points"].numpy()
    except ImportError as e:
        print(f"skipped Open3D: {e}", file=sys.stderr)
    p64 = pts.astype(np.float64)
    d_ref = np.linalg.norm(ref - p64, axis=1)
    out = {}
    for name, q in got.items():
        # The point's error, and its distance's excess over the nearest (where two places of the
        # surface are equally near, either point is right: its distance is).
        err = np.linalg.norm(q - ref, axis=1)
        excess = np.linalg.norm(q.astype(np.float64) - p64, axis=1) - d_ref
        out[name] = (float(np.median(err)), float(np.percentile(err, 99.9)), float(np.abs(excess).max()))
    return out


def bench_table(v, f, size, n_points, repeat):
    """Rows (method, kdsample s, peer name, peer s, median ratio) of every method against each installed
    peer, and a note on crossing counts that differ from Open3D's."""
    rays = pinhole_view(v, f, size)
    rng = np.random.default_rng(5)
    lo, hi = v.min(0), v.max(0)
    pts = (lo + rng.random((n_points, 3)) * (hi - lo)).astype(np.float32)
    tree = kdsample.KdTree(v, f)
    ours = {
        "build": lambda: kdsample.KdTree(v, f),
        "build + one view": lambda: kdsample.KdTree(v, f).cast_rays(rays),
        "cast_rays": lambda: tree.cast_rays(rays),
        "test_occlusion": lambda: tree.test_occlusion(rays),
        "count_intersections": lambda: tree.count_intersections(rays),
        "list_intersections": lambda: tree.list_intersections(rays),
        f"compute_closest_points ({n_points} points)": lambda: tree.compute_closest_points(pts),
    }
    peers = {}
    notes = []
    try:
        import open3d as o3d

        t_rays, t_pts = o3d.core.Tensor(rays), o3d.core.Tensor(pts)
        ov, of = o3d.core.Tensor(np.ascontiguousarray(v, np.float32)), o3d.core.Tensor(np.ascontiguousarray(f, np.uint32))

        def o3d_scene():
            s = o3d.t.geometry.RaycastingScene()
            s.add_triangles(ov, of)
            return s

        scene = o3d_scene()
        scene.cast_rays(t_rays)

        def o3d_build():
            # Open3D builds its BVH on the first query: its build is add_triangles + the first cast
            # minus a warm cast (the warm one timed right after, on the same scene).
            t0 = time.perf_counter()
            s = o3d_scene()
            s.cast_rays(t_rays)
            t1 = time.perf_counter()
            s.cast_rays(t_rays)
            t2 = time.perf_counter()
            return (t1 - t0) - (t2 - t1)

        peers["Open3D"] = {
            "build": o3d_build,
            "build + one view": lambda: o3d_scene().cast_rays(t_rays),
            "cast_rays": lambda: scene.cast_rays(t_rays),
            "test_occlusion": lambda: scene.test_occlusions(t_rays),
            "count_intersections": lambda: scene.count_intersections(t_rays),
            "list_intersections": lambda: scene.list_intersections(t_rays),
            f"compute_closest_points ({n_points} points)": lambda: scene.compute_closest_points(t_pts),
        }
        ours_n, theirs_n = tree.count_intersections(rays), scene.count_intersections(t_rays).numpy()
        differ = np.flatnonzero(ours_n != theirs_n)
        note = f"count_intersections: {len(differ)} of {len(rays)} rays differ from Open3D's"
        if len(differ):
            sample = differ[np.linspace(0, len(differ) - 1, min(len(differ), 50)).astype(int)]
            brute, _, _ = kdsample.brute_force_list_intersections(v, f, rays[sample])
            note += (
                f"; of {len(sample)} checked by brute force, kdsample's count is brute force's on "
                f"{int((brute == ours_n[sample]).sum())}, Open3D's on {int((brute == theirs_n[sample]).sum())}"
            )
        notes.append(note)
    except ImportError as e:
        print(f"skipped Open3D: {e}", file=sys.stderr)
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeIntersector

        from kdsample.trimesh import RayMeshIntersector

        mesh = trimesh.Trimesh(v.astype(np.float64), f.astype(np.int64), process=False)
        o, d = rays[:, :3], rays[:, 3:]
        ours_tm, theirs_tm = RayMeshIntersector(mesh), EmbreeIntersector(mesh)
        ours_tm.intersects_first(o, d)
        theirs_tm.intersects_first(o, d)
        ours["trimesh intersects_first"] = lambda: ours_tm.intersects_first(o, d)
        peers["trimesh + embreex"] = {"trimesh intersects_first": lambda: theirs_tm.intersects_first(o, d)}
        a, b = ours_tm.intersects_first(o, d), theirs_tm.intersects_first(o, d)
        notes.append(f"intersects_first: the same face on {float((a == b).mean()):.6f} of the rays")
    except ImportError as e:
        print(f"skipped trimesh + embreex: {e}", file=sys.stderr)

    def timed(fn):
        t0 = time.perf_counter()
        r = fn()
        dt = time.perf_counter() - t0
        return r if isinstance(r, float) else dt

    rows = []
    for method, mine in ours.items():
        for peer, methods in peers.items():
            if method not in methods:
                continue
            t_ours, t_peer, ratio = [], [], []
            for _ in range(repeat):
                a, b = timed(mine), timed(methods[method])
                t_ours.append(a)
                t_peer.append(b)
                ratio.append(b / a)
            med = statistics.median
            rows.append((method, med(t_ours), peer, med(t_peer), med(ratio)))
    return rows, notes, len(rays)


def bench_methods(v, f, rays, n_points, repeat):
    """Rows (method, ours s, Open3D s, agreement) for the RaycastingScene methods beyond cast_rays."""
    import open3d as o3d

    rng = np.random.default_rng(1)
    lo, hi = v.min(0), v.max(0)
    pts = (lo + rng.random((n_points, 3)) * (hi - lo)).astype(np.float32)
    tree = kdsample.KdTree(v, f)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
    t_rays, t_pts = o3d.core.Tensor(rays), o3d.core.Tensor(pts)
    scene.cast_rays(t_rays)  # Open3D builds its BVH on the first call

    def same(a, b):
        return float((a == b).mean())

    def close(a, b):
        return float((np.abs(a - b) <= 1e-5 * (1 + np.abs(b))).mean())

    cases = [
        ("count_intersections", lambda: tree.count_intersections(rays), lambda: scene.count_intersections(t_rays), same),
        (
            "list_intersections",
            lambda: tree.list_intersections(rays)["ray_splits"],
            lambda: scene.list_intersections(t_rays)["ray_splits"],
            same,
        ),
        (
            "compute_closest_points",
            lambda: tree.compute_closest_points(pts)["points"],
            lambda: scene.compute_closest_points(t_pts)["points"],
            close,
        ),
        ("compute_distance", lambda: tree.compute_distance(pts), lambda: scene.compute_distance(t_pts), close),
        ("compute_signed_distance", lambda: tree.compute_signed_distance(pts), lambda: scene.compute_signed_distance(t_pts), close),
        ("compute_occupancy", lambda: tree.compute_occupancy(pts), lambda: scene.compute_occupancy(t_pts), same),
    ]
    rows = []
    for name, ours, theirs, agree in cases:
        a, b = ours(), theirs()
        b = b.numpy() if hasattr(b, "numpy") else b
        rows.append((name, median_time(ours, repeat), median_time(theirs, repeat), agree(np.asarray(a), np.asarray(b))))
    return rows


def bench_neighbours(v, n_points, repeat):
    """Rows (cloud, query, kdsample s, cKDTree s, median speed ratio, agreement) of build + queries: the
    fraction of queries with the same k distances (to 1e-6) or the same points within the radius."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(2)
    clouds = [
        (f"{n_points} uniform", rng.random((n_points, 3)).astype(np.float32)),
        (f"{len(v)} scene vertices", np.ascontiguousarray(v, np.float32)),
    ]
    rows = []
    for label, pts in clouds:
        lo, hi = pts.min(0), pts.max(0)
        qs = (lo + rng.random((n_points, 3)) * (hi - lo)).astype(np.float32)
        # A radius that holds about 8 points on average.
        r = float(np.cbrt(8 * np.prod(hi - lo) / len(pts) * 3 / (4 * np.pi)))
        nb = min(len(qs), 200_000)
        cases = [
            ("query k=1", lambda t: t.query(qs, k=1)[0], lambda t: t.query(qs, k=1, workers=-1)[0]),
            ("query k=8", lambda t: t.query(qs, k=8)[0], lambda t: t.query(qs, k=8, workers=-1)[0]),
            (
                f"query_ball_point r={r:.3g} ({nb} queries)",
                lambda t: t.query_ball_point(qs[:nb], r),
                lambda t: t.query_ball_point(qs[:nb], r, workers=-1),
            ),
        ]
        for name, ours, theirs in cases:
            times, ratios = ([], []), []
            for _ in range(repeat):
                t0 = time.perf_counter()
                a = ours(kdsample.KdTree(pts))
                t1 = time.perf_counter()
                b = theirs(cKDTree(pts))
                t2 = time.perf_counter()
                times[0].append(t1 - t0)
                times[1].append(t2 - t1)
                ratios.append((t2 - t1) / (t1 - t0))
            if name.startswith("query_ball"):
                agree = float(np.mean([sorted(x) == sorted(y) for x, y in zip(a, b)]))
            else:
                # Distances (float32 here, float64 there; duplicate points tie, and the indices may differ).
                close = np.isclose(a, b, rtol=1e-6, atol=0)
                agree = float((close.all(axis=-1) if close.ndim > 1 else close).mean())
            rows.append((label, name, statistics.median(times[0]), statistics.median(times[1]), statistics.median(ratios), agree))
    return rows


def bench_spatial(clouds, n_queries, repeat):
    """Rows (cloud, task, kdsample s, cKDTree s, pykdtree s or None, ratio to cKDTree, ratio to pykdtree
    or None, answers agree) for kdsample.spatial against scipy's cKDTree and pykdtree."""
    from scipy.spatial import cKDTree as ScipyTree

    from kdsample.spatial import cKDTree

    try:
        from pykdtree.kdtree import KDTree as PyKDTree
    except ImportError as e:
        print(f"skipped pykdtree: {e}", file=sys.stderr)
        PyKDTree = None
    rng = np.random.default_rng(3)
    rows = []
    for label, pts in clouds:
        pts = np.ascontiguousarray(pts, np.float64)
        n, m = pts.shape
        lo, hi = pts.min(0), pts.max(0)
        qs = lo + rng.random((n_queries, m)) * (hi - lo)
        # A radius holding about 8 points for uniform points in the box (fewer in empty space, more on surfaces).
        vol = float(np.prod(hi - lo))
        unit_ball = {2: np.pi, 3: 4 * np.pi / 3}[m]
        r = float((8 * vol / n / unit_ball) ** (1 / m))
        rp = r / 4  # pairs: few per point
        sub = pts[rng.choice(n, min(n, 100_000), replace=False)]
        tasks = [
            ("build", lambda T: T(pts), lambda T: T(pts), lambda: PyKDTree(pts, leafsize=16)),
        ]
        for k in (1, 8, 32):
            tasks.append(
                (
                    f"build + {n_queries} queries k={k}",
                    lambda T, k=k: T(pts).query(qs, k=k, workers=-1)[0],
                    lambda T, k=k: T(pts).query(qs, k=k, workers=-1)[0],
                    lambda k=k: PyKDTree(pts, leafsize=16).query(qs, k=k)[0],
                )
            )
        tasks += [
            (
                f"query_ball_point r={r:.3g}, {n_queries} queries",
                lambda T: T(pts).query_ball_point(qs, r, workers=-1, return_length=True),
                lambda T: T(pts).query_ball_point(qs, r, workers=-1, return_length=True),
                None,
            ),
            (
                f"query_pairs r={rp:.3g}",
                lambda T: len(T(pts).query_pairs(rp, output_type="ndarray")),
                lambda T: len(T(pts).query_pairs(rp, output_type="ndarray")),
                None,
            ),
            (
                f"count_neighbors {len(sub)} against all, r={r:.3g} x (0.5, 1, 2)",
                lambda T: T(sub).count_neighbors(T(pts), [r / 2, r, 2 * r]),
                lambda T: T(sub).count_neighbors(T(pts), [r / 2, r, 2 * r]),
                None,
            ),
        ]
        for name, ours, theirs, pyk in tasks:
            t_ours, t_sc, t_pk, r_sc, r_pk = [], [], [], [], []
            for _ in range(repeat):
                t0 = time.perf_counter()
                a = ours(cKDTree)
                t1 = time.perf_counter()
                b = theirs(ScipyTree)
                t2 = time.perf_counter()
                t_ours.append(t1 - t0)
                t_sc.append(t2 - t1)
                r_sc.append((t2 - t1) / (t1 - t0))
                if pyk is not None and PyKDTree is not None:
                    t3 = time.perf_counter()
                    c = pyk()
                    t4 = time.perf_counter()
                    t_pk.append(t4 - t3)
                    r_pk.append((t4 - t3) / (t1 - t0))
            if name == "build":
                agree = True
            else:
                agree = bool(np.array_equal(np.asarray(a), np.asarray(b)))
            med = statistics.median
            rows.append(
                (
                    label,
                    name,
                    med(t_ours),
                    med(t_sc),
                    med(t_pk) if t_pk else None,
                    med(r_sc),
                    med(r_pk) if r_pk else None,
                    agree,
                )
            )
    return rows


def load_or_exit(ap, scene):
    """The mesh of `scene`, or exit 2 with one line, as the command line says it (a missing file, a
    folder, a malformed mesh)."""
    try:
        return kdsample.load(scene)
    except (OSError, ValueError) as e:
        ap.exit(2, f"bench.py: {e}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene", nargs="*", default=["../shared/scenes/dragon_vrip.ply.gz"])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--methods", action="store_true", help="time the other RaycastingScene methods against Open3D's")
    ap.add_argument("--neighbours", action="store_true", help="time point queries against scipy's cKDTree")
    ap.add_argument("--points", type=int, default=1_000_000, help="query points for --methods and --neighbours")
    ap.add_argument("--spatial", action="store_true", help="time kdsample.spatial against scipy's cKDTree and pykdtree")
    ap.add_argument("--queries", type=int, default=200_000, help="query points for --spatial")
    ap.add_argument("--table", action="store_true", help="every method against the fastest installed peer")
    a = ap.parse_args()
    if a.table:
        points = a.points if a.points != 1_000_000 else 200_000
        # Every scene read before anything runs: a bad one is the only line printed.
        meshes = [(scene, *load_or_exit(ap, scene)) for scene in a.scene]
        errs = closest_point_errors()
        print(
            "closest points on a UV sphere (64 x 32) near its shared vertices and edges, distance from a float64 "
            "reference (median and 99.9th percentile of the point's error, largest excess distance): "
            + ", ".join(f"{k} {m:.3g}, {p:.3g}, {x:.3g}" for k, (m, p, x) in errs.items())
        )
        print(f"both cores, {a.size} x {a.size} pinhole rays, {points} points, medians of {a.repeat} rounds")
        print("| scene | method | kdsample s | peer | peer s | kdsample speed / peer |")
        print("|---|---|---|---|---|---|")
        for scene, v, f in meshes:
            rows, notes, _ = bench_table(v, f, a.size, points, a.repeat)
            name = f"{scene.split('/')[-1]} ({len(f)} triangles)"
            for method, ours, peer, theirs, ratio in rows:
                print(f"| {name} | {method} | {ours:.3f} | {peer} | {theirs:.3f} | {ratio:.2f}x |", flush=True)
            for n in notes:
                print(f"{name}: {n}", file=sys.stderr)
        return
    if a.spatial:
        rng = np.random.default_rng(4)
        clouds = []
        for scene in a.scene:
            v, _ = load_or_exit(ap, scene)
            clouds.append((f"{scene.split('/')[-1]} vertices ({len(v)})", np.unique(v.astype(np.float64), axis=0)))
        clouds += [(f"uniform 3-D ({a.points})", rng.random((a.points, 3))), (f"uniform 2-D ({a.points})", rng.random((a.points, 2)))]
        rows = bench_spatial(clouds, a.queries, a.repeat)
        print(f"kdsample.spatial.cKDTree against scipy.spatial.cKDTree (workers=-1) and pykdtree, both cores, medians of {a.repeat} rounds")
        print("| points | task | kdsample s | cKDTree s | pykdtree s | speed vs cKDTree | speed vs pykdtree | same answers |")
        print("|---|---|---|---|---|---|---|---|")
        for label, name, ours, sc, pk, rsc, rpk, agree in rows:
            pks = f"{pk:.3f}" if pk is not None else "-"
            rpks = f"{rpk:.2f}x" if rpk is not None else "-"
            print(f"| {label} | {name} | {ours:.3f} | {sc:.3f} | {pks} | {rsc:.2f}x | {rpks} | {'yes' if agree else 'NO'} |")
        return
    if len(a.scene) != 1:
        ap.exit(2, "bench.py: one SCENE, except with --spatial\n")
    a.scene = a.scene[0]
    v, f = load_or_exit(ap, a.scene)
    if a.neighbours:
        rows = bench_neighbours(v, a.points, a.repeat)
        print(f"{a.scene}: build + {a.points} queries per round, both cores, medians of {a.repeat} rounds")
        print("| points | query | kdsample s | cKDTree s | kdsample / cKDTree speed | same distances / points |")
        print("|---|---|---|---|---|---|")
        for label, name, ours, theirs, ratio, agree in rows:
            print(f"| {label} | {name} | {ours:.3f} | {theirs:.3f} | {ratio:.2f}x | {agree:.6f} |")
        return
    rays, light, diag = standard_view(v, f, a.size)
    if a.methods:
        rows = bench_methods(v, f, rays, a.points, a.repeat)
        print(f"{a.scene}: {len(f)} triangles, {len(rays)} rays, {a.points} points, both cores, medians of {a.repeat}")
        print("| method | kdsample s | Open3D s | kdsample / Open3D speed | answers agree |")
        print("|---|---|---|---|---|")
        for name, ours, theirs, agree in rows:
            print(f"| {name} | {ours:.3f} | {theirs:.3f} | {theirs / ours:.2f}x | {agree:.6f} |")
        return
    ref = kdsample.KdTree(v, f).cast_rays(rays)
    srays, sfar = shadow_rays(rays, ref["t_hit"], ref["primitive_normals"], light, diag)
    rows = []
    for name, kw in [
        ("kdsample fast", dict(preset="fast")),
        ("kdsample pbrt", dict(preset="pbrt")),
        ("kdsample fast, 10% refine", dict(preset="fast", sample=10, refine=True, seed=1)),
    ]:
        rows.append((name, *bench_kdsample(v, f, rays, srays, sfar, a.repeat, **kw)))
    for name, run in [
        ("open3d RaycastingScene", lambda: bench_open3d(v, f, rays, srays, sfar, a.repeat)),
        ("trimesh + embreex", lambda: bench_trimesh(v, f, rays, a.repeat)),
    ]:
        try:
            rows.append((name, *run()))
        except ImportError as e:
            print(f"skipped {name}: {e}", file=sys.stderr)
    n, ns = len(rays), len(srays)
    out = [
        dict(
            name=r[0],
            build_seconds=r[1],
            primary_seconds=r[2],
            primary_mrays=n / r[2] * 1e-6,
            shadow_mrays=(ns / r[3] * 1e-6) if r[3] else None,
            build_plus_view_seconds=r[1] + r[2],
            hit_fraction=r[4],
            occluded_fraction=r[5],
            shadow_from_leaf_mrays=(ns / r[6] * 1e-6) if len(r) > 6 and r[6] else None,
        )
        for r in rows
    ]
    if a.json:
        print(json.dumps(dict(scene=a.scene, triangles=len(f), rays=n, shadow_rays=ns, rows=out), indent=1))
    else:
        print(f"{a.scene}: {len(f)} triangles, {n} primary and {ns} shadow rays, medians of {a.repeat}")
        print(
            "| library | build s | primary Mrays/s | shadow Mrays/s | shadow from hit leaf Mrays/s "
            "| build + view s | hit fraction |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in out:
            sh = f"{r['shadow_mrays']:.2f}" if r["shadow_mrays"] else "-"
            sl = f"{r['shadow_from_leaf_mrays']:.2f}" if r["shadow_from_leaf_mrays"] else "-"
            print(
                f"| {r['name']} | {r['build_seconds']:.3f} | {r['primary_mrays']:.2f} | {sh} | {sl} | "
                f"{r['build_plus_view_seconds']:.3f} | {r['hit_fraction']:.5f} |"
            )
    spread = max(r["hit_fraction"] for r in out) - min(r["hit_fraction"] for r in out)
    if spread > 1e-3:
        print(f"hit fractions differ by {spread:.5f}", file=sys.stderr)
        sys.exit(1)
    print(f"hit fractions agree (spread {spread:.6f})")


if __name__ == "__main__":
    main()
