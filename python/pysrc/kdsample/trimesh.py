"""trimesh's ray interface on a kdsample tree: ``mesh.ray = RayMeshIntersector(mesh)``.

``kdsample.trimesh.RayMeshIntersector`` has the methods and return conventions of trimesh's own
intersectors (``trimesh.ray.ray_triangle`` and ``trimesh.ray.ray_pyembree``): ``intersects_first``,
``intersects_any``, ``intersects_id`` (``multiple_hits``, ``max_hits``, ``return_locations``),
``intersects_location`` and ``contains_points``. Assigned to ``mesh.ray``, it answers trimesh's own
functions that cast rays (``mesh.contains``, ``trimesh.proximity``'s ray queries, ...).

What differs from trimesh's intersectors, by design: the answers are exact (a ray through an edge or a
vertex that triangles share hits one of them, so counts along a ray are exact; trimesh's pure-Python
intersector reports such a hit on each triangle, and embree's may miss it), several hits of one ray come
in ray order and then by distance, and a ray with a zero direction or a non-finite value hits nothing.
The tree is built on the first query (on the mesh's vertices in float32) and rebuilt when the mesh
changes. trimesh itself is not needed to import this module; ``mesh`` is anything with ``vertices`` and
``faces`` arrays (and ``bounds`` for ``contains_points``).
"""

import numpy as np

from .kdsample import KdTree

__all__ = ["RayMeshIntersector"]

# trimesh's default direction for inside tests (ray_util.contains_points), kept so that the same
# points give the same rays.
_CHECK_DIRECTION = np.array([0.4395064455, 0.617598629942, 0.652231566745])


class RayMeshIntersector:
    """Ray queries of a trimesh mesh through a kdsample tree; ``options`` go to ``KdTree``."""

    def __init__(self, mesh, **options):
        self.mesh = mesh
        self._options = options
        self._tree = None
        self._key = None

    @property
    def tree(self):
        """The ``KdTree`` over the mesh's faces, built on first use and again when the mesh changes."""
        key = _mesh_key(self.mesh)
        if self._tree is None or key != self._key:
            vertices = np.ascontiguousarray(self.mesh.vertices, dtype=np.float32)
            faces = np.ascontiguousarray(self.mesh.faces).reshape(-1, 3)
            self._tree = KdTree(vertices, faces, **self._options)
            self._key = key
        return self._tree

    def intersects_first(self, ray_origins, ray_directions, **kwargs):
        """The index of the first face each ray hits, -1 where it hits none: int64 (n,)."""
        hits = self.tree.cast_rays(_rays(ray_origins, ray_directions))
        first = hits["primitive_ids"].astype(np.int64)
        first[~np.isfinite(hits["t_hit"])] = -1
        return first

    def intersects_any(self, ray_origins, ray_directions, **kwargs):
        """Whether each ray hits the mesh: bool (n,)."""
        return self.tree.test_occlusion(_rays(ray_origins, ray_directions))

    def intersects_id(
        self,
        ray_origins,
        ray_directions,
        multiple_hits=True,
        max_hits=100,
        return_locations=False,
        **kwargs,
    ):
        """The faces rays hit: ``(index_tri, index_ray)``, int64 (h,), and with ``return_locations``
        the hit points, float64 (h, 3). With ``multiple_hits`` every hit of a ray (at most
        ``max_hits``, the nearest), else its first; hits in ray order, then by distance."""
        rays = _rays(ray_origins, ray_directions)
        if multiple_hits:
            found = self.tree.list_intersections(rays)
            index_ray = found["ray_ids"].astype(np.int64)
            index_tri = found["primitive_ids"].astype(np.int64)
            t = found["t_hit"]
            if max_hits is not None:
                splits = found["ray_splits"].astype(np.int64)
                rank = np.arange(len(index_ray)) - splits[index_ray]
                keep = rank < max(int(max_hits), 0)
                index_ray, index_tri, t = index_ray[keep], index_tri[keep], t[keep]
        else:
            hits = self.tree.cast_rays(rays)
            index_ray = np.flatnonzero(np.isfinite(hits["t_hit"])).astype(np.int64)
            index_tri = hits["primitive_ids"][index_ray].astype(np.int64)
            t = hits["t_hit"][index_ray]
        if not return_locations:
            return index_tri, index_ray
        origins, directions = _origins_directions(ray_origins, ray_directions)
        locations = origins[index_ray] + t[:, None].astype(np.float64) * directions[index_ray]
        return index_tri, index_ray, locations

    def intersects_location(self, ray_origins, ray_directions, multiple_hits=True, **kwargs):
        """Where rays hit the mesh: ``(locations, index_ray, index_tri)`` (see ``intersects_id``)."""
        index_tri, index_ray, locations = self.intersects_id(
            ray_origins, ray_directions, multiple_hits=multiple_hits, return_locations=True, **kwargs
        )
        return locations, index_ray, index_tri

    def contains_points(self, points, check_direction=None):
        """Whether each point is inside the mesh: bool (n,), by trimesh's test (a ray each way along
        one direction, inside when both cross the surface an odd number of times; where the two
        disagree and both cross, again along another direction), on exact crossing counts."""
        points = np.asanyarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError("points must be (n,3)")
        contains = np.zeros(len(points), dtype=bool)
        lo, hi = np.asarray(self.mesh.bounds, dtype=np.float64)
        inside_box = np.all((points >= lo) & (points <= hi), axis=1)
        if not inside_box.any():
            return contains
        direction = _CHECK_DIRECTION if check_direction is None else np.asarray(check_direction, np.float64).reshape(3)
        p = points[inside_box]
        d = np.broadcast_to(direction, p.shape)
        counts = self.tree.count_intersections(_rays(np.vstack((p, p)), np.vstack((d, -d)))).reshape(2, -1)
        odd = counts % 2 == 1
        agree = odd[0] == odd[1]
        result = np.where(agree, odd[0], False)
        broken = ~agree & ~(counts == 0).any(axis=0)
        if broken.any() and check_direction is None:
            # trimesh retries along a random direction; a fixed one gives the same answer every run.
            again = np.array([-0.5773502691896258, 0.2113248654051871, 0.7886751345948129])
            result[broken] = self.contains_points(p[broken], check_direction=again)
        contains[inside_box] = result
        return contains


def _mesh_key(mesh):
    """What identifies the mesh's geometry: trimesh's content hash, else the arrays' identity and size."""
    try:
        return hash(mesh)
    except TypeError:
        return (id(mesh.vertices), id(mesh.faces), len(mesh.vertices), len(mesh.faces))


def _origins_directions(ray_origins, ray_directions):
    origins = np.asarray(ray_origins, dtype=np.float64).reshape(-1, 3)
    directions = np.asarray(ray_directions, dtype=np.float64).reshape(-1, 3)
    if origins.shape != directions.shape:
        raise ValueError("Ray origin and direction don't match!")
    return origins, directions


def _rays(ray_origins, ray_directions):
    """Origins and directions (n, 3) as kdsample's rays (n, 6), float32."""
    origins = np.asarray(ray_origins)
    directions = np.asarray(ray_directions)
    if origins.shape != directions.shape or origins.ndim != 2 or origins.shape[1:] != (3,):
        if origins.shape != directions.shape:
            raise ValueError("Ray origin and direction don't match!")
        raise ValueError(f"rays: expected origins and directions of shape (n, 3), got {origins.shape}")
    rays = np.empty((len(origins), 6), np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = directions
    return rays
