"""The Python examples in README.md and docs/*.md run as written (a renamed function, argument or
result key fails here, not in a reader's hands). A block right after `<!-- not run: REASON -->` is
skipped (e.g. one that needs a cluster), and so is one after `<!-- run by tests/cluster.rs: NAME -->` (the Ray
recipe, which crates/kdsample-cli/tests/cluster.rs runs against a Ray cluster it starts)."""

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"(<!-- (?:not run|run by tests/cluster\.rs): [^>]*-->\s*)?```python\n(.*?)```", re.S)


def blocks():
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        for m in BLOCK.finditer(text):
            line = text[: m.start(2)].count("\n") + 1
            yield pytest.param(m.group(2), bool(m.group(1)), id=f"{doc.name}:{line}")


@pytest.mark.parametrize("code, skipped", list(blocks()))
def test_doc_example_runs(code, skipped, monkeypatch):
    if skipped:
        pytest.skip("marked not run here")
    monkeypatch.chdir(ROOT)
    exec(compile(code, "<doc>", "exec"), {"__name__": "__doc__"})


def test_docs_have_python_examples():
    assert len(list(blocks())) >= 1
