"""scipy's own kd-tree tests (``scipy/spatial/tests/test_kdtree.py``, from the installed scipy) run with
``kdsample.spatial``'s classes in place of scipy's: the file is copied, its imports of ``KDTree``,
``cKDTree`` and ``cKDTreeNode`` pointed at kdsample, and run by pytest in a subprocess. The helpers it
imports besides (``Rectangle``, ``distance_matrix``, ``minkowski_distance``) stay scipy's: they are not
trees (the file's 13 tests of them alone check scipy, and run all the same)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

scipy = pytest.importorskip("scipy", reason="scipy is not installed (it is in the test extra)")

# Tests of scipy internals kdsample does not copy, each with the reason (none at present; keep the
# mechanism, so a new scipy's internal test is named here with its reason instead of failing CI).
INTERNALS: dict[str, str] = {}

IMPORTS = {
    "from scipy.spatial import KDTree, Rectangle, distance_matrix, cKDTree": (
        "from scipy.spatial import Rectangle, distance_matrix\nfrom kdsample.spatial import KDTree, cKDTree"
    ),
    "from scipy.spatial._ckdtree import cKDTreeNode": "from kdsample.spatial import cKDTreeNode",
}


def scipy_test_file() -> Path:
    path = Path(scipy.__file__).parent / "spatial" / "tests" / "test_kdtree.py"
    if not path.is_file():
        pytest.skip(f"this scipy ({scipy.__version__}) ships no {path}")
    return path


def test_scipys_kdtree_suite_passes_against_kdsample_spatial(tmp_path):
    text = scipy_test_file().read_text()
    for old, new in IMPORTS.items():
        assert old in text, f"scipy {scipy.__version__}'s test_kdtree.py no longer has {old!r}: update IMPORTS"
        text = text.replace(old, new)
    assert not re.search(r"^from scipy\.spatial(\._ckdtree)? import .*\b(c?KDTree)\b", text, re.M)
    test = tmp_path / "test_kdtree_on_kdsample.py"
    test.write_text(text)
    # `fail_slow` is a plugin's marker (pytest-fail-slow); without the plugin it is only a warning.
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-W", "ignore::pytest.PytestUnknownMarkWarning"]
    args += [f"--deselect={test.name}::{name}" for name in INTERNALS]
    args += ["-rfE", str(test)]
    run = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=600, env={**os.environ})
    tail = run.stdout[-6000:] + run.stderr[-2000:]
    assert run.returncode == 0, f"scipy's test_kdtree.py failed against kdsample.spatial:\n{tail}"
    summary = run.stdout.strip().splitlines()[-1]
    passed = int(re.search(r"(\d+) passed", summary).group(1))
    # scipy 1.17's file has 235 tests; fewer passing means tests were skipped or not collected.
    assert passed >= 200, summary
    print(f"scipy {scipy.__version__}'s test_kdtree.py on kdsample.spatial: {summary}")


def test_the_float64_case_far_from_the_origin_gives_scipys_answer():
    import numpy as np
    from scipy.spatial import cKDTree as ScipyTree

    from kdsample.spatial import cKDTree

    data = np.array([[1e6, 0, 0], [1e6 + 0.03, 0, 0], [1e6 + 0.07, 0, 0]])
    d, i = cKDTree(data).query([1e6 + 0.03, 0, 0], k=3)
    ds, is_ = ScipyTree(data).query([1e6 + 0.03, 0, 0], k=3)
    assert list(i) == [1, 0, 2] == list(is_)
    np.testing.assert_array_equal(d, ds)
