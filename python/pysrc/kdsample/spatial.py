"""scipy.spatial's ``cKDTree`` and ``KDTree`` on kdsample's float64 point tree.

Port scipy code with one line: ``from kdsample.spatial import cKDTree`` (or ``KDTree``). The
constructor, attributes and methods take scipy's arguments and return scipy's types and shapes; the
answers are exact in float64 (distances computed coordinate by coordinate as a brute force does, ties
to the lower index). Differences, all within scipy's documented contracts:

- with ``eps > 0``, ``query_ball_point``, ``query_ball_tree`` and ``query_pairs`` return exactly the
  points within ``r * (1 + eps)`` (scipy's answer depends on its tree's shape; both find every point
  within ``r / (1 + eps)`` and none beyond ``r * (1 + eps)``);
- index lists are always sorted, whatever ``return_sorted`` says;
- the tree is always built with median splits and fitted boxes (``balanced_tree`` and
  ``compact_nodes`` are accepted and change nothing but scipy's speed trade-off, never an answer);
- ``count_neighbors``, ``query_ball_tree``, ``query_pairs`` and ``sparse_distance_matrix`` run on
  all cores (scipy's have no ``workers``).

The node views (``tree``, ``cKDTreeNode``, ``KDTree.node``) and ``_build_weights`` show this tree's
structure as scipy shows its own: points below ``split`` on the ``lesser`` side, the rest ``greater``.

scipy is not needed at run time, except for ``sparse_distance_matrix``'s scipy.sparse outputs.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .kdsample import _PointIndex

__all__ = ["cKDTree", "KDTree", "cKDTreeNode"]


def _workers(workers: Any) -> int:
    """scipy's ``workers``: None is 1, -1 is every CPU."""
    if workers is None:
        return 1
    w = int(workers)
    if w == -1:
        n = os.cpu_count()
        if n is None:
            raise NotImplementedError(
                "Cannot determine the number of cpus using os.cpu_count(), cannot use -1 for the number of workers"
            )
        return n
    if w < 1:
        raise ValueError(f"Invalid number of workers {w}, must be -1 or > 0")
    return w


def _all_cores() -> int:
    """Threads for the methods scipy gives no ``workers``: every CPU (one where Python cannot tell)."""
    return os.cpu_count() or 1


def _refuse_complex(a: np.ndarray) -> None:
    if a.dtype.kind == "c":
        raise TypeError("KDTree does not work with complex data")


def _float_array(x: Any, what: str) -> np.ndarray:
    a = np.asarray(x)
    _refuse_complex(a)
    try:
        a = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{what}: expected real numbers, got {a.dtype}") from e
    return a


def _p(p: Any) -> float:
    p = float(p)
    if not p >= 1:
        raise ValueError(f"Only p-norms with 1<=p<=infinity permitted, got p={p}")
    return p


def _eps(eps: Any) -> float:
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"eps must be non-negative, got {eps}")
    return eps


class cKDTreeNode:
    """A node of a :class:`cKDTree`, as scipy's ``cKDTreeNode``: ``split_dim`` (-1 for a leaf), ``split``,
    ``children`` (its number of points), ``start_idx``/``end_idx`` (its range of the leaf order),
    ``indices`` and ``data_points`` (its points), ``lesser`` and ``greater`` (None for a leaf)."""

    def __init__(self, table: Any = None, at: int = 0, level: int = 0) -> None:
        self._table, self._at, self.level = table, at, level
        if table is None:
            self.split_dim, self.split, self.start_idx, self.end_idx = -1, 0.0, 0, 0
        else:
            axis, split, a, b, _, _, _ = table
            self.split_dim = int(axis[at])
            self.split = float(split[at]) if self.split_dim >= 0 else 0.0
            self.start_idx, self.end_idx = int(a[at]), int(b[at])
        self.children = self.end_idx - self.start_idx

    @property
    def indices(self) -> np.ndarray:
        if self._table is None:
            return np.empty(0, dtype=np.intp)
        return self._table[5][self.start_idx : self.end_idx].astype(np.intp)

    @property
    def data_points(self) -> np.ndarray:
        if self._table is None:
            return np.empty((0, 0))
        return self._table[6][self.indices]

    @property
    def lesser(self) -> cKDTreeNode | None:
        if self.split_dim < 0:
            return None
        return cKDTreeNode(self._table, self._at + 1, self.level + 1)

    @property
    def greater(self) -> cKDTreeNode | None:
        if self.split_dim < 0:
            return None
        return cKDTreeNode(self._table, int(self._table[4][self._at]), self.level + 1)


class cKDTree:
    """kd-tree for quick nearest-neighbor lookup, as ``scipy.spatial.cKDTree``.

    ``data`` is any (n, m) array-like of real numbers (lists and integers included, n = 0 allowed);
    ``boxsize`` (a scalar or one size per coordinate, 0 for a coordinate that is not periodic) makes
    the space a torus, the data then having to lie in ``[0, boxsize)``.
    """

    def __init__(
        self,
        data: Any,
        leafsize: int = 16,
        compact_nodes: bool = True,
        copy_data: bool = False,
        balanced_tree: bool = True,
        boxsize: Any = None,
    ) -> None:
        a = np.asarray(data)
        _refuse_complex(a)
        self.data = np.array(a, dtype=np.float64) if copy_data else np.asarray(a, dtype=np.float64)
        if self.data.ndim != 2:
            raise ValueError(f"data must be of shape (n, m), got shape {self.data.shape}")
        if not np.all(np.isfinite(self.data)):
            raise ValueError("data must be finite, check for nan or inf values")
        leafsize = int(leafsize)
        if leafsize < 1:
            raise ValueError("leafsize must be at least 1")
        self.n, self.m = (int(v) for v in self.data.shape)
        self.leafsize = leafsize
        self.compact_nodes = bool(compact_nodes)
        self.balanced_tree = bool(balanced_tree)
        self.copy_data = bool(copy_data)
        if boxsize is None:
            self.boxsize = None
        else:
            b = np.broadcast_to(np.asarray(boxsize, dtype=np.float64), (self.m,))
            self.boxsize = np.array(b)
            if not np.all(np.isfinite(self.boxsize)) or np.any(self.boxsize < 0):
                raise ValueError("boxsize must be finite and >= 0")
            periodic = self.boxsize > 0
            if np.any(self.data[:, periodic] >= self.boxsize[periodic]):
                raise ValueError("Some input data are greater than the size of the periodic box.")
            if np.any(self.data[:, periodic] < 0):
                raise ValueError("Negative input data are outside of the periodic box.")
        self._index = _PointIndex(np.ascontiguousarray(self.data), leafsize, self.boxsize)
        self.size = int(self._index.size)
        # The root's box (numpy's amin / amax along axis 0 would take a third of the build's time).
        self.mins, self.maxes = self._index.bounds()

    @property
    def tree(self) -> cKDTreeNode:
        """The root node (a view of the tree's structure, as scipy's ``cKDTree.tree``)."""
        return cKDTreeNode((*self._index.nodes(), self.data))

    def _build_weights(self, weights: Any) -> np.ndarray:
        """The weight of every node (depth first), the sum of its points' ``weights``."""
        w = np.asarray(weights, dtype=np.float64).ravel()
        if len(w) != self.n:
            raise ValueError(f"weights: {len(w)} weights for a tree of {self.n} points")
        _, _, a, b, _, perm = self._index.nodes()
        prefix = np.concatenate([[0.0], np.cumsum(w[perm])])
        return prefix[b] - prefix[a]

    # Pickling: the arguments, rebuilt on loading (a build costs less than reading a stored tree).
    def __getstate__(self) -> dict[str, Any]:
        return {
            "data": self.data,
            "leafsize": self.leafsize,
            "compact_nodes": self.compact_nodes,
            "copy_data": self.copy_data,
            "balanced_tree": self.balanced_tree,
            "boxsize": self.boxsize,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        cKDTree.__init__(self, **state)

    def _queries(self, x: Any) -> np.ndarray:
        """``x`` as float64 points of this tree's dimension, checked finite."""
        x = _float_array(x, "x")
        if x.ndim == 0 or x.shape[-1] != self.m:
            raise ValueError(f"x must consist of vectors of length {self.m} but has shape {np.shape(x)}")
        if not np.all(np.isfinite(x)):
            raise ValueError("'x' must be finite, check for nan or inf values")
        return x

    def query(
        self,
        x: Any,
        k: Any = 1,
        eps: float = 0,
        p: float = 2,
        distance_upper_bound: float = np.inf,
        workers: Any = 1,
    ) -> tuple[Any, Any]:
        """The k nearest neighbours of each point of ``x`` (..., m): distances and indices.

        ``k`` an int (k = 1 drops the last axis) or a list of ranks (1-based); missing neighbours have
        distance ``inf`` and index ``n``. Ties go to the lower index.
        """
        if k is None:
            raise ValueError("k must be an integer or a sequence of integers")
        x = self._queries(x)
        if np.ndim(k) == 0:
            try:
                kint = int(k)
            except (TypeError, ValueError) as e:
                raise ValueError("k must be an integer or a sequence of integers") from e
            if kint != k or kint < 1:
                raise ValueError(f"k must be an integer >= 1, got {k}")
            ranks = None
            kmax = kint
        else:
            ranks = np.asarray(k)
            if ranks.ndim != 1 or ranks.size == 0 or ranks.dtype.kind not in "iu" or np.any(ranks < 1):
                raise ValueError("k must be an integer or a sequence of integers >= 1")
            ranks = ranks.astype(np.intp)
            kmax = int(ranks.max())
        lead = x.shape[:-1]
        q = np.ascontiguousarray(x.reshape(-1, self.m))
        d, i = self._index.query(q, kmax, _eps(eps), _p(p), float(distance_upper_bound), _workers(workers))
        i = i.astype(np.intp, copy=False)
        if ranks is not None:
            d, i = d[:, ranks - 1], i[:, ranks - 1]
            tail: tuple[int, ...] = (len(ranks),)
        elif kmax == 1:
            d, i = d[:, 0], i[:, 0]
            tail = ()
        else:
            tail = (kmax,)
        d, i = d.reshape(lead + tail), i.reshape(lead + tail)
        if not lead and not tail:
            return float(d), int(i)
        return d, i

    def _radii(self, r: Any, lead: tuple[int, ...]) -> np.ndarray:
        r = _float_array(r, "r")
        return np.ascontiguousarray(np.broadcast_to(r, lead).ravel())

    def query_ball_point(
        self,
        x: Any,
        r: Any,
        p: float = 2.0,
        eps: float = 0,
        workers: Any = 1,
        return_sorted: Any = None,
        return_length: bool = False,
    ) -> Any:
        """Indices of the points within distance ``r`` (a scalar or one per point) of each point of ``x``.

        One point (m,) gives a list; more give an object array of lists shaped like ``x``'s leading
        axes; ``return_length`` gives the counts instead. Lists are sorted.
        """
        x = self._queries(x)
        lead = x.shape[:-1]
        q = np.ascontiguousarray(x.reshape(-1, self.m))
        res = self._index.ball_point(q, self._radii(r, lead), _p(p), _eps(eps), _workers(workers), bool(return_length))
        if return_length:
            return int(res[0]) if not lead else res.astype(np.intp, copy=False).reshape(lead)
        if not lead:
            return res[0]
        out = np.empty(len(res), dtype=object)
        for j, ids in enumerate(res):
            out[j] = ids
        return out.reshape(lead)

    def _other(self, other: Any) -> _PointIndex:
        if not isinstance(other, cKDTree):
            raise TypeError(f"other must be a cKDTree or KDTree, got {type(other).__name__}")
        if other.m != self.m:
            raise ValueError(f"the trees' points differ in dimension: {self.m} and {other.m}")
        return other._index

    def query_ball_tree(self, other: cKDTree, r: float, p: float = 2.0, eps: float = 0) -> list[list[int]]:
        """For each point of this tree, the indices of ``other``'s points within ``r`` (sorted)."""
        o = self._other(other)
        return self._index.ball_tree(o, float(r), _p(p), _eps(eps), _all_cores())

    def query_pairs(self, r: float, p: float = 2.0, eps: float = 0, output_type: str = "set") -> Any:
        """Every pair ``(i, j)``, ``i < j``, within distance ``r``: a set of tuples, or an (n, 2) array
        (in the tree's order, as scipy's is in its own)."""
        pairs = self._index.pairs(float(r), _p(p), _eps(eps), _all_cores()).astype(np.intp, copy=False)
        if output_type == "set":
            return set(map(tuple, pairs.tolist()))
        if output_type == "ndarray":
            return pairs
        raise ValueError("Invalid output type")

    def count_neighbors(
        self, other: cKDTree, r: Any, p: float = 2.0, weights: Any = None, cumulative: bool = True
    ) -> Any:
        """Pairs (one point of each tree) within each distance of ``r``, weighted if asked.

        ``weights`` is None, one array (when ``other`` is this tree) or a pair (either may be None);
        ``cumulative=False`` counts the pairs between consecutive radii (``r`` then non-decreasing).
        """
        o = self._other(other)
        r = _float_array(r, "r")
        radii = np.ascontiguousarray(r.ravel())
        if not cumulative and np.any(np.diff(radii) < 0):
            raise ValueError("r must be non-decreasing for non-cumulative counting.")
        if weights is None:
            w1 = w2 = None
        elif isinstance(weights, tuple):
            w1, w2 = weights
        else:
            if other is not self:
                raise ValueError("Two different trees are used. Specify weights for both in a tuple.")
            w1 = w2 = weights
        weighted = w1 is not None or w2 is not None

        def as_weights(w: Any, n: int) -> np.ndarray | None:
            if w is None:
                return None
            w = np.ascontiguousarray(np.asarray(w, dtype=np.float64).ravel())
            if len(w) != n:
                raise ValueError(f"weights: {len(w)} weights for a tree of {n} points")
            return w

        w1, w2 = as_weights(w1, self.n), as_weights(w2, other.n)
        order = np.argsort(radii, kind="stable")
        bands = self._index.count_bands(o, np.ascontiguousarray(radii[order]), _p(p), w1, w2, _all_cores())
        counts = np.cumsum(bands) if cumulative else bands
        res = np.empty_like(counts)
        res[order] = counts
        if not weighted:
            res = np.rint(res).astype(np.intp)
        if r.ndim == 0:
            return res[0].item()
        return res.reshape(r.shape)

    def sparse_distance_matrix(
        self, other: cKDTree, max_distance: float, p: float = 2.0, output_type: str = "dok_matrix"
    ) -> Any:
        """The distances of the pairs within ``max_distance``: a scipy.sparse ``dok_matrix`` (default) or
        ``coo_matrix``, a dict ``{(i, j): d}``, or a structured array with fields ``i``, ``j``, ``v``."""
        o = self._other(other)
        if output_type not in ("dok_matrix", "coo_matrix", "dict", "ndarray"):
            raise ValueError("Invalid output type")
        i, j, v = self._index.distances(o, float(max_distance), _p(p), _all_cores())
        if output_type == "dict":
            return dict(zip(zip(i.tolist(), j.tolist()), v.tolist()))
        if output_type == "ndarray":
            res = np.empty(len(i), dtype=np.dtype([("i", np.intp), ("j", np.intp), ("v", np.float64)], align=True))
            res["i"], res["j"], res["v"] = i, j, v
            return res
        import scipy.sparse  # only these two outputs need scipy

        coo = scipy.sparse.coo_matrix((v, (i, j)), shape=(self.n, other.n))
        return coo if output_type == "coo_matrix" else coo.todok()


class KDTree(cKDTree):
    """kd-tree for quick nearest-neighbor lookup, as ``scipy.spatial.KDTree`` (leafsize 10 by default,
    one query's index as ``numpy.intp``, nodes as ``KDTree.innernode`` and ``KDTree.leafnode``)."""

    class node:
        """A node view wrapping a :class:`cKDTreeNode` (``_node``), ordered by identity as scipy's."""

        @staticmethod
        def _create(ckdtree_node: cKDTreeNode | None = None) -> KDTree.node:
            if ckdtree_node is None:
                return KDTree.node(ckdtree_node)
            if ckdtree_node.split_dim == -1:
                return KDTree.leafnode(ckdtree_node)
            return KDTree.innernode(ckdtree_node)

        def __init__(self, ckdtree_node: cKDTreeNode | None = None) -> None:
            self._node = cKDTreeNode() if ckdtree_node is None else ckdtree_node

        def __lt__(self, other: Any) -> bool:
            return id(self) < id(other)

        def __gt__(self, other: Any) -> bool:
            return id(self) > id(other)

        def __le__(self, other: Any) -> bool:
            return id(self) <= id(other)

        def __ge__(self, other: Any) -> bool:
            return id(self) >= id(other)

        def __eq__(self, other: Any) -> bool:
            return id(self) == id(other)

        __hash__ = object.__hash__

        @property
        def children(self) -> int:
            return self._node.children

    class leafnode(node):
        @property
        def idx(self) -> np.ndarray:
            return self._node.indices

    class innernode(node):
        def __init__(self, ckdtreenode: cKDTreeNode) -> None:
            super().__init__(ckdtreenode)
            self.less = KDTree.node._create(ckdtreenode.lesser)
            self.greater = KDTree.node._create(ckdtreenode.greater)

        @property
        def split_dim(self) -> int:
            return self._node.split_dim

        @property
        def split(self) -> float:
            return self._node.split

    @property
    def tree(self) -> KDTree.node:  # type: ignore[override]
        """The root as a :class:`KDTree.node` (scipy's ``KDTree.tree``)."""
        return KDTree.node._create(super().tree)

    def __init__(
        self,
        data: Any,
        leafsize: int = 10,
        compact_nodes: bool = True,
        copy_data: bool = False,
        balanced_tree: bool = True,
        boxsize: Any = None,
    ) -> None:
        super().__init__(data, leafsize, compact_nodes, copy_data, balanced_tree, boxsize)

    def query(
        self,
        x: Any,
        k: Any = 1,
        eps: float = 0,
        p: float = 2,
        distance_upper_bound: float = np.inf,
        workers: Any = 1,
    ) -> tuple[Any, Any]:
        d, i = super().query(x, k, eps, p, distance_upper_bound, workers)
        if isinstance(i, int):
            i = np.intp(i)
        return d, i
