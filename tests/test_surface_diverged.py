"""``ridejax surface`` with diverged runs: the good runs' limiting speeds, the bad named.

The batched kernel is replaced by a stand-in (no simulation), as in
tests/test_speed_limit.py's Ctrl-C test: terrain ``k`` absorbs ``P = 6 W (v / c_k)^2``
(so its 6 W speed is exactly ``c_k``) and chosen runs come back diverged
(``run_ok = 0``).  What is under test is what the command and
:mod:`ridejax.speed_limit` do with them; every expected number is worked out from
that formula here.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from ridejax import speed_limit as sl
from ridejax import sweep as sw
from ridejax.cards import write_terrain
from ridejax.catalog import load_vehicle
from ridejax.cli import main
from ridejax.terrain import Terrain
from ridejax.units import MPH

SPEEDS = "4,8,12,16,20"
# terrain length (ft) -> its 6 W speed c (mph)
LIMIT_MPH = {40: 10.0, 50: 14.0, 60: 100.0}


def _terrains():
    return {n: Terrain(np.zeros(n + 1), 1.0, label=f"LEVEL {n} FT", name=f"L{n}")
            for n in LIMIT_MPH}


def _fake(bad: dict, refine_bad=None):
    """A stand-in for a Plan's kernel call (``sweep.Plan._chunk``).

    Args:
        bad: ``{(length ft, speed mph): power W}``: these runs diverged; the power they
            report (NaN, or a huge finite number, as a run flung off the road gives).
        refine_bad: a length whose runs at off-grid speeds (the refinement's) diverge.
    """
    grid = {float(v) for v in SPEEDS.split(",")}

    def fake(vehicle, roads, speeds, **kw):
        length = np.round(np.asarray(roads.length, float)).astype(int)
        v = np.asarray(speeds, float) / MPH
        c = np.array([LIMIT_MPH[n] for n in length])
        p = 6.0 * (v / c) ** 2
        sick = np.zeros(v.size, bool)
        for e, (n, x) in enumerate(zip(length, v, strict=True)):
            key = (int(n), round(float(x), 9))
            if key in bad:
                sick[e], p[e] = True, bad[key]
            elif n == refine_bad and round(float(x), 9) not in grid:
                sick[e], p[e] = True, np.nan
        out = {k: np.full(v.size, 0.5) for k in sw.METRICS}
        out["absorbed_power_w"] = p
        out["run_ok"] = (~sick).astype(float)
        out["first_bad_time_s"] = np.where(sick, 0.25, np.inf)
        return out

    return fake


def _patch(monkeypatch, fake):
    """Put ``fake`` in place of the kernel: each chunk of a Plan gets its rows' roads."""

    def chunk(self, sel, speeds, n_steps):
        return fake(self.vehicle, jax.tree.map(lambda x: x[sel], self._host), speeds)

    monkeypatch.setattr(sw.Plan, "_chunk", chunk)


def _files(tmp_path):
    return [str(write_terrain(t, tmp_path / f"{t.name}.ter")) for t in _terrains().values()]


def test_surface_prints_good_speeds_and_names_the_diverged_runs(tmp_path, capsys,
                                                                  monkeypatch):
    # L40 diverges above its crossing (20 mph): its speed stands.  L50 diverges below
    # its crossing (8 mph) with a huge finite power, which must not count as reaching
    # 6 W there: its speed is not determined, but 6 W is reached by 16 mph (P = 7.84).
    _patch(monkeypatch, _fake({(40, 20.0): np.nan, (50, 8.0): 1e9}))
    files = _files(tmp_path)
    rc = main(["surface", "m151a1", "--terrain", *files, "--speeds", SPEEDS, "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 3
    lines = cap.out.splitlines()
    row8 = next(s for s in lines if s.startswith("    8.0 "))
    row20 = next(s for s in lines if s.startswith("   20.0 "))
    # 8 mph: L40 6 (8/10)^2 = 3.84 W, L50 diverged, L60 6 (8/100)^2 = 0.04 W.
    assert row8.split() == ["8.0", "3.84", "diverged", "0.04"]
    assert row20.split()[1] == "diverged"
    l40 = next(s for s in lines if s.strip().startswith("L40"))
    l50 = next(s for s in lines if s.strip().startswith("L50"))
    l60 = next(s for s in lines if s.strip().startswith("L60"))
    # Illinois inside 8-12 mph on 6 (v/10)^2 converges to v = 10 (xtol 0.001 mph).
    assert "10.00 MPH (refined in 8-12 MPH)" in l40
    assert "the run at 20 MPH diverged (not used)" in l40
    assert "not determined: the run at 8 MPH diverged; 6 W is reached by 16 MPH" in l50
    assert "not reached (below 6 W up to 20 MPH)" in l60 and "diverged" not in l60
    err = cap.err
    assert "the run over L40 at 20 mph diverged at t = 0.250 s" in err
    assert "the run over L50 at 8 mph diverged at t = 0.250 s" in err
    assert "Traceback" not in err

    rc = main(["surface", "m151a1", "--terrain", *files, "--speeds", SPEEDS, "--no-progress",
               "--json", "--out", str(tmp_path / "s.json")])
    cap = capsys.readouterr()
    assert rc == 3 and "the run over L50 at 8 mph diverged" in cap.err
    rows = json.loads(cap.out)["terrains"]["rows"]
    assert json.loads((tmp_path / "s.json").read_text())["terrains"]["rows"] == rows
    assert [r["limit_status"] for r in rows] == [sl.REACHED, sl.UNDETERMINED, sl.NOT_REACHED]
    assert rows[0]["limit_speed_mph"] == pytest.approx(10.0, abs=1e-3)
    assert rows[1]["limit_speed_mph"] is None and rows[1]["bracket_mph"] == [None, 16.0]
    assert [r["diverged_speeds_mph"] for r in rows] == [[20.0], [8.0], []]
    assert rows[1]["run_ok"] == [1.0, 0.0, 1.0, 1.0, 1.0]


def test_a_diverged_refinement_run_leaves_the_row_undetermined(monkeypatch):
    # Every off-grid run on L40 diverges: its bracket 8-12 mph stays, its speed does
    # not; L50's refinement (12-16 mph, root 14) is unaffected.
    _patch(monkeypatch, _fake({}, refine_bad=40))
    ter = _terrains()
    surf = sl.speed_limit_surface(load_vehicle("m151a1"), [ter[40], ter[50]],
                                  [4.0, 8.0, 12.0, 16.0, 20.0], validate=False)
    c = surf.crossings
    assert c.status == [sl.UNDETERMINED, sl.REACHED]
    assert np.isnan(c.speed_mph[0]) and 8.0 < c.refine_failed_mph[0] < 12.0
    assert c.speed_mph[1] == pytest.approx(14.0, abs=1e-3)
    text = c.describe(0, 4.0, 20.0, "W")
    assert text.startswith("not determined: the refinement run at ") and "8-12 MPH" in text


def test_crossings_leave_out_bad_runs():
    v = [2.0, 4.0, 6.0]
    f = [[7.0, 8.0, 9.0],    # at the limit from the lowest speed; the bad run above is moot
         [1.0, 2.0, 3.0],    # never reaches it, but a bad run might have: undetermined
         [1.0, 99.0, 9.0],   # the bad run's 99 does not count: reached by 6 mph, not 4
         [1.0, 2.0, 9.0]]    # a bad run below the crossing: undetermined, bound 6 mph
    bad = [[False, False, True], [False, True, False], [False, True, False],
           [True, False, False]]
    c = sl.crossings_on_grid(v, f, 6.0, "absorbed_power_w", bad=bad)
    assert c.status == [sl.BELOW_LOWEST, sl.UNDETERMINED, sl.UNDETERMINED, sl.UNDETERMINED]
    assert c.bad_mph == [(6.0,), (4.0,), (4.0,), (2.0,)]
    np.testing.assert_array_equal(c.bracket_mph[2:], [[np.nan, 6.0], [np.nan, 6.0]])
    assert "(not used)" in c.describe(0, 2.0, 6.0, "W")
    # with no bad runs, the third row crosses between 2 and 4 mph: 2 + 5/98 * 2
    c = sl.crossings_on_grid(v, f, 6.0, "absorbed_power_w")
    assert c.status[2] == sl.REACHED and c.speed_mph[2] == pytest.approx(2 + 10 / 98)
