"""The damper-tuning study's run (``studies/nbtools.tune_jeep_dampers``) in its quick size.

Notebook 02 tunes the Appendix I jeep's dampers for minimum mean absorbed power over
random terrains (reduced here to 2 terrains x 2 speeds, 6 steps) and must show the
improvement on the exact reference path; this checks the same run outside Jupyter, and
that the tuned vehicle file reads back to the design the tuning found.

Marked slow: notebook 02 runs this same quick tuning in CI (``tests/test_notebooks.py``)
and asserts the fall of the objective, the bounds and the 5 % on the reference path, so
in the default suite it would be the same minute twice.
"""

import sys

import numpy as np
import pytest

import ridejax
from helpers import REPO

sys.path.insert(0, str(REPO / "studies"))
from nbtools import reference_powers, tune_jeep_dampers  # noqa: E402


@pytest.mark.slow
def test_damper_tuning_study_quick(tmp_path):
    study = tune_jeep_dampers("quick", out=tmp_path)
    res, tuned = study["result"], study["tuned"]
    h = np.asarray(res.history.objective)
    assert len(h) == study["size"]["steps"] + 1 and h[-1] < h[0]
    assert all(study["bounds"].satisfied(p) for p in res.history.params)
    assert study["path"].stat().st_size > 0
    space = study["space"]
    np.testing.assert_allclose(space.vector(tuned), space.vector(res.vehicle), rtol=1e-6)
    ters, speeds = study["terrains"], study["speeds_mph"]
    before = reference_powers(study["vehicle"], ters, speeds)["power"].mean()
    after = reference_powers(tuned, ters, speeds)["power"].mean()
    assert after < 0.95 * before, (before, after)
    # The smoothed model the tuning used and the exact reference agree on the tuned design.
    sm = ridejax.sweep.sweep(tuned, ters, list(speeds), smoothing=ridejax.DEFAULT_SMOOTHING)
    assert abs(np.mean(sm["absorbed_power_w"]) / after - 1.0) < 0.01
