"""kdsample: an exact SAH k-d tree for ray casting meshes and point clouds, with sampled construction.

The compiled module is ``kdsample.kdsample``; everything it exports is here. ``kdsample.spatial`` holds
scipy-compatible point trees (``from kdsample.spatial import cKDTree``).
"""

from . import kdsample as _native
from .kdsample import *  # noqa: F401,F403

__all__ = list(_native.__all__)
__version__ = _native.__version__
