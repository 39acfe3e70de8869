"""Every study notebook (``studies/*.ipynb``) runs top to bottom in quick mode.

Each notebook executes in a fresh Jupyter kernel (nbclient; ``studies/run_notebooks.py``)
with ``RIDEJAX_QUICK=1``; a cell that raises, such as a failed ``nbtools.check`` against
the report, the reference path or a finite difference, fails its test.  The notebooks of
one session share an output folder (notebook 03 reads notebook 02's tuned vehicle) and a
JAX compilation cache that starts empty, as on a clean clone.  Needs the ``test`` extra
(nbclient, nbformat, ipykernel), not pandas or xarray.
"""

from __future__ import annotations

import os
import sys

import pytest

from helpers import REPO

sys.path.insert(0, str(REPO / "studies"))
import run_notebooks  # noqa: E402

NOTEBOOKS = run_notebooks.notebooks()

# The test session compiles at XLA's lowest back-end level (tests/conftest.py): quicker
# compiles, slower machine code, a gain where the runs are short.  Notebook 06's quick
# mode runs long ones (552 runs over 401-ft courses, then four courses solved alone): its
# kernels' run time outweighs their compile time, so its kernel compiles at XLA's default
# level.  Measured, quick mode, box at load ~4, the same minutes: 118 s at the lowest level,
# 54 s at the default (the compile-bound notebooks 00-04 go the other way: 208 -> 320 s).
_DEFAULT_BACKEND_LEVEL = {"06_limit_uncertainty"}
_LOWEST_LEVEL = "--xla_backend_optimization_level=0"


@pytest.fixture(scope="session")
def study_out(tmp_path_factory):
    return tmp_path_factory.mktemp("study_out")


def test_every_study_is_a_notebook():
    names = [p.name for p in NOTEBOOKS]
    assert len(names) >= 5, names
    left = sorted(REPO.glob("studies/[0-9][0-9]_*.py"))
    assert not left, f"study scripts left beside the notebooks: {left}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_quick_mode(path, study_out, monkeypatch):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    if path.stem in _DEFAULT_BACKEND_LEVEL:
        flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if f != _LOWEST_LEVEL]
        monkeypatch.setenv("XLA_FLAGS", " ".join(flags))
    nb, seconds = run_notebooks.execute(path, quick=True, out=study_out, timeout=900,
                                        keep_failed=study_out / "failed" / path.name)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "mode: quick" in text
    assert "FAIL" not in text
    assert "checks passed" in text  # every notebook ends with nbtools.summary()


def test_committed_outputs_are_full_mode():
    """The committed notebooks carry full-mode outputs, figures inline (run_notebooks.py)."""
    import nbformat

    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        outs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
        text = "".join(o.get("text", "") for o in outs)
        assert "mode: full" in text, f"{path.name}: not executed in full mode"
        assert any("image/png" in o.get("data", {}) for o in outs), f"{path.name}: no figure"
        assert "FAIL" not in text and not any(o.get("output_type") == "error" for o in outs)


def test_pandas_is_optional_for_the_notebooks():
    """The notebooks import neither pandas nor xarray (only try the conversions)."""
    import nbformat

    for path in NOTEBOOKS:
        src = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells
                        if c.cell_type == "code")
        assert "import pandas" not in src and "import xarray" not in src, path.name
