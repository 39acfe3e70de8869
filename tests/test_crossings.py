"""The crossing refinement (:func:`ridejax.crossings.refine_crossings`, Illinois) against
a stand-in plan whose metric is a known function of speed: the roots are worked out
here, and the stand-in counts the kernel calls a refinement costs."""

from __future__ import annotations

import numpy as np

from ridejax.crossings import refine_crossings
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


def test_illinois_finds_every_root_batched_one_trial_a_bracket_a_call():
    roots = {i: 10.1 + 0.37 * i for i in range(8)}
    plan = _Plan(_power(roots), chunk_size=4)
    lo = [np.floor(roots[i]) for i in range(8)]
    v, it = _refine(plan, list(range(8)), lo, [x + 1.0 for x in lo])
    np.testing.assert_allclose(v, [roots[i] for i in range(8)], atol=1e-6)
    # xtol 1e-3 mph: the final secant on a parabola over < 1e-3 mph is off by
    # ~(f''/f') w^2 / 8 ~ 1e-8 mph.  Each call takes one trial a bracket, every bracket
    # (the kernel's cost does not depend on how many lanes are wanted); Illinois
    # converges superlinearly (order ~1.44): from 1 mph to 1e-3 in a handful of calls.
    assert all(n == 8 for n in plan.sizes) and it == len(plan.sizes) <= 12


