"""The ride limits (6 W, 2.5 g), where a metric crosses one on a speed grid, and the
batched Illinois refinement of every bracket (:mod:`ridejax.speed_limit` describes the
two stages and the statuses)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .integrate import DEFAULT_DT
from .sweep import (
    Plan,
)
from .terrain import Terrain
from .units import MPH
from .vehicle import Vehicle

__all__ = [
    "POWER_LIMIT_W",
    "PEAK_LIMIT_G",
    "REACHED",
    "NOT_REACHED",
    "BELOW_LOWEST",
    "UNDETERMINED",
    "Crossings",
    "crossings_on_grid",
    "refine_crossings",
    "checked_step",
    "peak_metric",
]

POWER_LIMIT_W = 6.0
"""Cross-country ride limit: average vertical absorbed power at the driver, W."""

PEAK_LIMIT_G = 2.5
"""Discrete-obstacle ride limit: peak vertical acceleration at the driver, g."""

REACHED = "reached"
NOT_REACHED = "not reached"
BELOW_LOWEST = "reached below the lowest speed"
UNDETERMINED = "not determined"
"""A row whose limiting speed a diverged run hides (a bad run below the crossing)."""


# -- stage 1: brackets on the grid -----------------------------------------------------


@dataclass
class Crossings:
    """Per-row limiting speeds of a metric on a speed grid.

    Attributes:
        metric: the metric's name (units in it), limit: the limit, same units.
        status: per row, :data:`REACHED`, :data:`NOT_REACHED`, :data:`BELOW_LOWEST` or
            :data:`UNDETERMINED`.
        bracket_mph: ``(R, 2)`` grid speeds either side of the crossing (NaN if none;
            for :data:`UNDETERMINED`, ``[NaN, the first good grid speed at the limit]``
            when there is one).
        interpolated_mph: ``(R,)`` linear interpolation in the bracket (NaN if none).
        speed_mph: ``(R,)`` the limiting speed: refined if ``refined``, else the
            interpolated one (NaN where not reached).
        refined: whether ``speed_mph`` was refined by re-simulation.
        iterations: refinement iterations used (0 if not refined).
        refine_runs: runs the refinement made (the grid's kernel, no compile).
        bad_mph: per row, the grid speeds whose runs diverged (not used), mph.
        refine_failed_mph: ``(R,)`` the trial speed whose refinement run diverged, mph
            (NaN: none; such a row is :data:`UNDETERMINED`).
    """

    metric: str
    limit: float
    status: list[str]
    bracket_mph: np.ndarray
    interpolated_mph: np.ndarray
    speed_mph: np.ndarray
    refined: bool = False
    iterations: int = 0
    refine_runs: int = 0
    bad_mph: list[tuple[float, ...]] = field(default_factory=list)
    refine_failed_mph: np.ndarray | None = None

    def __post_init__(self):
        r = len(self.status)
        if not self.bad_mph:
            self.bad_mph = [()] * r
        if self.refine_failed_mph is None:
            self.refine_failed_mph = np.full(r, np.nan)

    def describe(self, i: int, lowest_mph: float, highest_mph: float, unit: str) -> str:
        """One line for row ``i``: the speed, or why there is none (bad runs named)."""
        st = self.status[i]
        bad = self.bad_mph[i]
        runs = (f"the run{'s' if len(bad) > 1 else ''} at "
                f"{', '.join(f'{v:g}' for v in bad)} MPH diverged") if bad else ""
        if st == UNDETERMINED:
            failed = self.refine_failed_mph[i]
            why = runs if bad else (f"the refinement run at {failed:.4g} MPH diverged (in "
                                    f"{self.bracket_mph[i, 0]:g}-{self.bracket_mph[i, 1]:g} MPH)")
            hi = self.bracket_mph[i, 1]
            bound = (f"; {self.limit:g} {unit} is reached by {hi:g} MPH"
                     if bad and math.isfinite(hi) else "")
            return f"not determined: {why}{bound}"
        note = f"; {runs} (not used)" if bad else ""
        if st == REACHED:
            lo, hi = self.bracket_mph[i]
            how = "refined" if self.refined else "interpolated"
            return f"{self.speed_mph[i]:6.2f} MPH ({how} in {lo:g}-{hi:g} MPH){note}"
        if st == NOT_REACHED:
            return (f"not reached (below {self.limit:g} {unit} up to {highest_mph:g} MPH)"
                    f"{note}")
        return (f"reached below the lowest speed ({self.limit:g} {unit} at {lowest_mph:g} MPH)"
                f"{note}")


def crossings_on_grid(speeds_mph, values, limit: float, metric: str = "",
                      bad=None) -> Crossings:
    """First upward crossing of ``limit`` along each row of ``values`` (eager, NumPy).

    Args:
        speeds_mph: ``(S,)`` increasing speeds, mph.
        values: ``(R, S)`` (or ``(S,)``) metric values; NaN (a run not made) counts as
            not reached.
        limit: the limit, in the metric's units.
        metric: the metric's name, kept in the result.
        bad: ``(R, S)`` bool, runs that diverged (default none).  They are not used: a
            row whose first good run at the limit has a bad run below it, or that has
            bad runs and no good run at the limit, is :data:`UNDETERMINED`.

    Returns:
        :class:`Crossings`, unrefined: ``speed_mph`` is the linear interpolation
        ``v_lo + (limit - f_lo) (v_hi - v_lo) / (f_hi - f_lo)``.
    """
    v = np.asarray(speeds_mph, float)
    f = np.atleast_2d(np.asarray(values, float))
    if f.shape[-1] != v.size:
        raise ValueError(f"values have {f.shape[-1]} speeds, speeds_mph {v.size}")
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise InputError("increasing speeds (mph)", field="speeds", value=v.tolist())
    r = f.shape[0]
    bad = np.zeros(f.shape, bool) if bad is None else np.atleast_2d(np.asarray(bad, bool))
    if bad.shape != f.shape:
        raise ValueError(f"bad has shape {bad.shape}, values {f.shape}")
    status, br = [], np.full((r, 2), np.nan)
    interp = np.full(r, np.nan)
    at = np.where(np.isnan(f) | bad, False, f >= limit)
    for i in range(r):
        if not at[i].any():
            status.append(UNDETERMINED if bad[i].any() else NOT_REACHED)
            continue
        k = int(np.argmax(at[i]))
        if bad[i, :k].any():
            status.append(UNDETERMINED)
            br[i, 1] = v[k]
            continue
        if k == 0:
            status.append(BELOW_LOWEST)
            continue
        status.append(REACHED)
        br[i] = v[k - 1], v[k]
        f0, f1 = f[i, k - 1], f[i, k]
        interp[i] = v[k - 1] + (limit - f0) * (v[k] - v[k - 1]) / (f1 - f0)
    return Crossings(metric=metric, limit=float(limit), status=status, bracket_mph=br,
                     interpolated_mph=interp, speed_mph=interp.copy(),
                     bad_mph=[tuple(float(x) for x in v[bad[i]]) for i in range(r)])


# -- stage 2: refinement ----------------------------------------------------------------


def refine_crossings(plan: Plan, rows: Sequence[int], lo_mph, hi_mph, f_lo, f_hi, *,
                     metric: str, limit: float, xtol_mph: float = 1e-3,
                     max_iter: int = 60, failed: list | None = None) -> tuple[np.ndarray, int]:
    """Limiting speeds inside brackets by the Illinois method, all rows batched.

    Args:
        plan: the :class:`~ridejax.sweep.Plan` whose roads the rows index (its
            ``n_steps`` must cover a run at the lowest bracket speed).
        rows: road index of each bracket.
        lo_mph, hi_mph: bracket ends, mph, with ``f_lo < limit <= f_hi``.
        f_lo, f_hi: the metric at the ends.
        metric: the key of ``plan.metric_fn``'s result to bring to ``limit``.
        limit: the limit, in the metric's units.
        xtol_mph: stop when every bracket is narrower than this, mph.
        max_iter: at most this many batched evaluations.
        failed: if given, ``(position in rows, speed mph)`` is appended for each bracket
            whose trial run diverged (``run_ok`` false, or a non-finite metric): that
            bracket stops there and its speed is NaN.

    Returns:
        ``(speeds_mph, iterations)``: the crossing of the final secant in each bracket
        (NaN for a bracket whose trial run diverged).
    """
    rows = np.asarray(rows, dtype=int)
    a, b = np.array(lo_mph, float), np.array(hi_mph, float)
    fa = np.array(f_lo, float) - limit
    fb = np.array(f_hi, float) - limit
    if rows.size == 0:
        return np.zeros(0), 0
    if np.any(fa >= 0) or np.any(fb < 0):
        raise ValueError("each bracket must have f(lo) < limit <= f(hi)")
    side = np.zeros(rows.size, dtype=int)  # which end was kept last time (Illinois)
    dead = np.zeros(rows.size, dtype=bool)  # a trial run diverged: stop that bracket
    it = 0
    while np.any((b - a > xtol_mph) & ~dead) and it < max_iter:
        x = (a * fb - b * fa) / (fb - fa)
        # Keep trial points strictly inside (regula falsi can land on an end in rounding).
        x = np.clip(x, a + 0.01 * (b - a), b - 0.01 * (b - a))
        done = (b - a <= xtol_mph) | dead
        res = plan.evaluate(rows, x * MPH)
        fx = res[metric] - limit
        it += 1
        sick = ~np.isfinite(fx) & ~done
        if "run_ok" in res:
            sick |= (np.asarray(res["run_ok"]) < 0.5) & ~done
        for j in np.flatnonzero(sick):
            if failed is not None:
                failed.append((int(j), float(x[j])))
        dead |= sick
        done |= sick
        up = (fx >= 0) & ~done  # crossing in [a, x]
        dn = (fx < 0) & ~done  # crossing in [x, b]
        # Illinois: when the same end survives twice, halve its function value.
        fa = np.where(up & (side == 1), 0.5 * fa, fa)
        fb = np.where(dn & (side == -1), 0.5 * fb, fb)
        b, fb = np.where(up, x, b), np.where(up, fx, fb)
        a, fa = np.where(dn, x, a), np.where(dn, fx, fa)
        side = np.where(up, 1, np.where(dn, -1, side))
    return np.where(dead, np.nan, (a * fb - b * fa) / (fb - fa)), it


# -- what a limit search starts with ------------------------------------------------------


def checked_step(vehicle: Vehicle, terrains: Sequence[Terrain], dt, validate: bool) -> float:
    """Validate like :func:`ridejax.run.ride` (raise/warn naming the field); the step, s.

    With ``validate``: the vehicle and every terrain are checked
    (:func:`ridejax.validate.validate_vehicle`, :func:`~ridejax.validate.validate_terrain`)
    and the step is checked, or chosen when None
    (:func:`~ridejax.validate.choose_time_step`: 1 ms for ordinary vehicles).
    """
    from . import validate as _v

    if not validate:
        return DEFAULT_DT if dt is None else _v.as_step(dt)
    check = _v.validate_vehicle(vehicle)
    for t in terrains:
        _v.validate_terrain(t, vehicle=vehicle)
    return _v.choose_time_step(vehicle, dt, check=check)


def peak_metric(lowpass: bool) -> str:
    return "peak_g_30hz" if lowpass else "peak_g"
