"""Type stubs of the kdsample module (an exact SAH k-d tree for ray casting; numpy in, numpy out).

Rays are arrays of shape (..., 6) (origin, direction) and points (..., 3); float32 is read in place,
float64 and nested lists are converted once. Results have the input's leading shape.
"""

from os import PathLike
from typing import Any, Optional, Sequence, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
INVALID_ID: int

ArrayLike = npt.ArrayLike
Floats = npt.NDArray[np.float32]

def load(path: Union[str, PathLike[str]]) -> tuple[Floats, npt.NDArray[np.uint32]]:
    """(vertices (V, 3) float32, faces (F, 3) uint32) of a mesh or point cloud, or `builtin:NAME[:SIZE]`."""

@overload
def create_rays_pinhole(
    fov_deg: float, center: ArrayLike, eye: ArrayLike, up: ArrayLike, width_px: int, height_px: int
) -> Floats:
    """Rays (height_px, width_px, 6) of a look-at pinhole camera, as Open3D's create_rays_pinhole."""

@overload
def create_rays_pinhole(intrinsic_matrix: ArrayLike, extrinsic_matrix: ArrayLike, width_px: int, height_px: int) -> Floats:
    """Rays (height_px, width_px, 6) of a camera given by its 3x3 intrinsic and 4x4 world-to-camera matrices."""

def brute_force_cast(vertices: ArrayLike, faces: ArrayLike, rays: ArrayLike) -> tuple[Floats, npt.NDArray[np.uint32]]:
    """(t_hit, primitive_ids) by testing every triangle (for checking trees)."""

def brute_force_list_intersections(
    vertices: ArrayLike, faces: ArrayLike, rays: ArrayLike
) -> tuple[npt.NDArray[np.int32], Floats, npt.NDArray[np.uint32]]:
    """(counts, t_hit, primitive_ids) of every hit by testing every triangle (for checking trees)."""

def brute_force_closest_points(
    vertices: ArrayLike, faces: ArrayLike, points: ArrayLike
) -> tuple[Floats, npt.NDArray[np.uint32]]:
    """(points (N, 3), primitive_ids) of the nearest surface points by testing every triangle."""

def brute_force_spheres(
    points: ArrayLike, radius: Union[float, ArrayLike], rays: ArrayLike
) -> tuple[Floats, npt.NDArray[np.uint32], npt.NDArray[np.int32]]:
    """(t_hit, primitive_ids, counts) of rays against every point's sphere (for checking sphere trees)."""

class KdTree:
    """An exact SAH k-d tree over a mesh's triangles, or a point cloud's points (without faces; rays
    hit them as spheres when `radius` is given)."""

    def __init__(
        self,
        vertices: ArrayLike,
        faces: Optional[ArrayLike] = None,
        *,
        radius: Optional[Union[float, ArrayLike]] = None,
        preset: Optional[str] = None,
        sample: Optional[float] = None,
        refine: bool = False,
        seed: int = 0,
        threads: Optional[int] = None,
        isect_cost: Optional[float] = None,
        trav_cost: Optional[float] = None,
        empty_bonus: Optional[float] = None,
        leaf_size: Optional[int] = None,
        max_depth: Optional[int] = None,
        bad_refines: Optional[int] = None,
        builder: Optional[str] = None,
    ) -> None: ...
    @staticmethod
    def from_meshes(
        meshes: Sequence[tuple[ArrayLike, ArrayLike]],
        *,
        preset: str = "fast",
        sample: Optional[float] = None,
        refine: bool = False,
        seed: int = 0,
        threads: Optional[int] = None,
        isect_cost: Optional[float] = None,
        trav_cost: Optional[float] = None,
        empty_bonus: Optional[float] = None,
        leaf_size: Optional[int] = None,
        max_depth: Optional[int] = None,
        bad_refines: Optional[int] = None,
        builder: Optional[str] = None,
    ) -> "KdTree":
        """One tree over several meshes; hits report the mesh as geometry_ids and its face as primitive_ids."""
    def save(self, path: Union[str, PathLike[str]]) -> None:
        """Writes the tree to `path` (temporary file, then rename); KdTree.load reads it back."""
    @staticmethod
    def load(path: Union[str, PathLike[str]], *, threads: Optional[int] = None) -> "KdTree":
        """A tree save wrote: the same answers and statistics, without building."""
    def to_bytes(self) -> bytes:
        """The tree as bytes (what save writes; pickling uses them)."""
    @staticmethod
    def from_bytes(data: bytes, *, threads: Optional[int] = None) -> "KdTree":
        """A tree from to_bytes' bytes."""
    def stats(self) -> dict[str, Any]:
        """The tree's statistics under the names of `kdsample build --json`."""
    def cast_rays(
        self,
        rays: ArrayLike,
        tnear: Union[float, ArrayLike, None] = None,
        tfar: Union[float, ArrayLike, None] = None,
        start_leaves: Optional[ArrayLike] = None,
        nthreads: int = 0,
    ) -> dict[str, npt.NDArray[Any]]:
        """Closest hits: t_hit, geometry_ids, primitive_ids, primitive_uvs, primitive_normals, start_leaves.
        A ray with a zero direction or a non-finite value is a miss."""
    def test_occlusion(
        self,
        rays: ArrayLike,
        tnear: Union[float, ArrayLike, None] = None,
        tfar: Union[float, ArrayLike, None] = None,
        start_leaves: Optional[ArrayLike] = None,
        nthreads: int = 0,
    ) -> npt.NDArray[np.bool_]:
        """Whether each ray is blocked within [tnear, tfar]."""
    def test_occlusions(
        self,
        rays: ArrayLike,
        tnear: Union[float, ArrayLike, None] = None,
        tfar: Union[float, ArrayLike, None] = None,
        start_leaves: Optional[ArrayLike] = None,
        nthreads: int = 0,
    ) -> npt.NDArray[np.bool_]:
        """Open3D's name of test_occlusion."""
    def count_intersections(
        self,
        rays: ArrayLike,
        tnear: Union[float, ArrayLike, None] = None,
        tfar: Union[float, ArrayLike, None] = None,
        nthreads: int = 0,
    ) -> npt.NDArray[np.int32]:
        """Crossings of each ray (each triangle once; a shared edge or vertex once)."""
    def list_intersections(
        self,
        rays: ArrayLike,
        tnear: Union[float, ArrayLike, None] = None,
        tfar: Union[float, ArrayLike, None] = None,
        nthreads: int = 0,
    ) -> dict[str, npt.NDArray[Any]]:
        """Every hit, sorted by t per ray: ray_splits, ray_ids, t_hit, geometry_ids, primitive_ids, primitive_uvs, primitive_normals."""
    def compute_closest_points(self, query_points: ArrayLike, nthreads: int = 0) -> dict[str, npt.NDArray[Any]]:
        """Nearest surface points: points, geometry_ids, primitive_ids, primitive_uvs, primitive_normals."""
    def compute_distance(self, query_points: ArrayLike, nthreads: int = 0) -> Floats:
        """Distance to the surface."""
    def compute_signed_distance(self, query_points: ArrayLike, nthreads: int = 0, nsamples: int = 1) -> Floats:
        """Distance to the surface, negative inside."""
    def compute_occupancy(self, query_points: ArrayLike, nthreads: int = 0, nsamples: int = 1) -> Floats:
        """1.0 inside the surface, 0.0 outside (parity of crossings; nsamples rays vote)."""
    def query(self, x: ArrayLike, k: int = 1, nthreads: int = 0) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        """The k nearest points (a point tree), as cKDTree.query: distances and indices."""
    def query_ball_point(self, x: ArrayLike, r: float, nthreads: int = 0) -> list[Any]:
        """Indices of the points within r of each query point (a point tree), sorted."""
    def __len__(self) -> int: ...
