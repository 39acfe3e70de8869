"""The crossing refinement (:func:`ridejax.crossings.refine_crossings`) against a stand-in
plan whose metric is a known function of speed: the roots are worked out here, and the
stand-in counts the kernel calls a refinement costs."""

from __future__ import annotations

import numpy as np
import pytest

from ridejax.crossings import _ladder, refine_crossings
from ridejax.units import MPH


class _Plan:
    """``evaluate`` of ``f(row, v_mph)``; one call per :meth:`evaluate` (the kernel's
    cost does not depend on how many of a chunk's lanes are wanted)."""

    def __init__(self, f, chunk_size, sick=lambda row, v: False):
        self.f, self.chunk_size, self.sick = f, chunk_size, sick
        self.calls, self.runs, self.sizes = 0, 0, []

    def evaluate(self, rows, speeds_ftps):
        rows, v = np.asarray(rows), np.asarray(speeds_ftps) / MPH
        self.calls += -(-rows.size // self.chunk_size)
        self.runs += rows.size
        self.sizes.append(rows.size)
        ok = np.array([not self.sick(r, x) for r, x in zip(rows, v, strict=True)])
        return {"absorbed_power_w": np.array([self.f(r, x) for r, x in zip(rows, v, strict=True)]),
                "run_ok": ok.astype(float)}


def _power(roots):
    # P = 6 (v / c)^2: rises with speed like a course's absorbed power; 6 W at v = c.
    return lambda row, v: 6.0 * (v / roots[row]) ** 2


def _refine(plan, rows, lo, hi, **kw):
    f = [plan.f(r, v) for r, v in zip(rows, lo, strict=True)]
    g = [plan.f(r, v) for r, v in zip(rows, hi, strict=True)]
    return refine_crossings(plan, rows, lo, hi, f, g, metric="absorbed_power_w", limit=6.0,
                            **kw)


def test_two_brackets_in_a_wide_chunk_take_two_calls():
    roots = {0: 22.7169, 1: 18.049}
    plan = _Plan(_power(roots), chunk_size=40)
    v, it = _refine(plan, [0, 1], [22.0, 18.0], [23.0, 19.0])
    # xtol 1e-3 mph: each bracket ends narrower than that, and the final secant on a
    # parabola over 1e-3 mph is off by ~(f''/f') w^2 / 8 ~ 1e-8 mph.
    np.testing.assert_allclose(v, [roots[0], roots[1]], atol=1e-6)
    assert it == plan.calls == 2
    assert plan.runs == 80  # the chunk's lanes, spent on trials: 20 a bracket a call


def test_more_brackets_than_lanes_is_the_illinois_method():
    roots = {i: 10.1 + 0.37 * i for i in range(8)}
    plan = _Plan(_power(roots), chunk_size=4)  # 8 brackets, 4 lanes: one trial each
    lo = [np.floor(roots[i]) for i in range(8)]
    v, it = _refine(plan, list(range(8)), lo, [x + 1.0 for x in lo])
    np.testing.assert_allclose(v, [roots[i] for i in range(8)], atol=1e-6)
    # One trial a bracket while there are more brackets than a chunk's lanes can give
    # two each (8 in two chunks of 4), so the first step is Illinois's; Illinois converges
    # superlinearly (order ~1.44): from 1 mph to 1e-3 in a handful of steps.
    assert plan.sizes[0] == 8 and it == len(plan.sizes) <= 12
    assert all(n <= 8 for n in plan.sizes)


def test_the_first_crossing_among_the_trials_is_kept():
    # Power crosses 6 W upwards at 20.2, falls back below it at 20.5 and crosses again at
    # 20.8: the grid's rule (the first upward crossing) applies inside the bracket too.
    def f(row, v):
        return 6.0 + (v - 20.2) * (v - 20.5) * (v - 20.8) * 10.0
    plan = _Plan(f, chunk_size=40)
    v, _ = _refine(plan, [0], [20.0], [21.0])
    assert v[0] == pytest.approx(20.2, abs=1e-3)


def test_a_bad_trial_run_below_the_crossing_stops_the_bracket_one_above_does_not():
    roots = {0: 14.0, 1: 10.0}
    failed: list = []
    # Row 0's runs diverge at 14.5 mph and above (above its 6 W speed): not used.  Row
    # 1's diverge between 8.5 and 10 mph (below its 6 W speed).
    plan = _Plan(_power(roots), chunk_size=40,
                 sick=lambda r, v: (r == 0 and v >= 14.5) or (r == 1 and 8.5 < v < 10.0))
    v, _ = _refine(plan, [0, 1], [12.0, 8.0], [16.0, 12.0], failed=failed)
    assert v[0] == pytest.approx(14.0, abs=1e-6)
    assert np.isnan(v[1])
    assert len(failed) == 1 and failed[0][0] == 1 and 8.5 < failed[0][1] < 10.0


@pytest.mark.parametrize("x", [22.4, 22.0001, 22.999])
@pytest.mark.parametrize("n", [2, 3, 20, 40])
def test_a_ladder_is_inside_its_bracket_and_brackets_its_estimate_to_the_step(x, n):
    t = _ladder(22.0, 23.0, x, n, 9e-4)
    assert 1 <= t.size <= n and np.all(np.diff(t) > 0)
    assert t[0] > 22.0 and t[-1] < 23.0 and x in t
    if n >= 3:
        # A root within one step either side of the estimate ends in a bracket of at
        # most that step (a side with less room than the step ends at the bracket's end).
        i = int(np.flatnonzero(t == x)[0])
        below = t[i - 1] if i > 0 else 22.0
        above = t[i + 1] if i + 1 < t.size else 23.0
        assert x - below <= 9e-4 + 1e-12 or below == 22.0
        assert above - x <= 9e-4 + 1e-12 or above == 23.0
