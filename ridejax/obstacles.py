"""BWHEELS: the semicircular obstacle of a height, and the 1978 program's speed sequence
over it up to the 2.5 g limit (:func:`bwheels`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .crossings import PEAK_LIMIT_G, Crossings, checked_step, crossings_on_grid, peak_metric
from .dynamics import EXACT, Smoothing
from .errors import InputError
from .integrate import DEFAULT_DT
from .sweep import (
    Plan,
)
from .terrain import Terrain, semicircle
from .units import MPH
from .vehicle import Vehicle

__all__ = [
    "obstacle_terrain",
    "bwheels_speeds",
    "BWheelsResult",
    "bwheels",
]


# -- discrete obstacles (BWHEELS) ----------------------------------------------------------

_OBSTACLE_LEAD_FT = 5.0
_OBSTACLE_POINTS = 370  # the catalog's ROUND8/ROUND12: 370 points at 1 in, 30.75 ft


def obstacle_terrain(height_in: float) -> Terrain:
    """BWHEELS' obstacle: one semicircular bump of ``height_in`` inches on level ground.

    Sampled every inch, 5 ft of level ground before it, and the same 370 points
    (30.75 ft) as the catalog's ROUND8 and ROUND12, so that 8 and 12 in give exactly
    those files; taller bumps get a longer profile, keeping 20 ft of level ground after
    the bump for the vehicle to pass it (the report does not give BWHEELS' profile).
    """
    try:
        h_in = float(height_in)
    except (TypeError, ValueError):
        raise InputError("a number (inches)", field="height", value=height_in) from None
    if not (math.isfinite(h_in) and h_in > 0):
        raise InputError("a positive obstacle height (inches)", field="height", value=height_in)
    inch = 1.0 / 12.0
    # Heights on the inch grid put the bump's feet and top on points.
    n_in = round(h_in)
    on_grid = abs(h_in - n_in) < 1e-9
    h = n_in * inch if on_grid else h_in / 12.0
    span = max((_OBSTACLE_POINTS - 1) * inch, _OBSTACLE_LEAD_FT + 2 * h + 20.0)
    points = math.ceil(span / inch - 1e-9)
    tail = points * inch - _OBSTACLE_LEAD_FT - 2 * h
    word = f"{n_in}" if on_grid else f"{h_in:g}"
    return semicircle(h, spacing_ft=inch, lead_ft=_OBSTACLE_LEAD_FT, tail_ft=tail,
                      label=f"ONE {word} INCH SEMICIRCULAR BUMP",
                      name=f"SEMI{word.replace('.', 'P')}")


def bwheels_speeds(initial_mph: float, delta_mph: float, final_mph: float,
                   max_runs: int = 10) -> np.ndarray:
    """BWHEELS' speeds: from ``initial`` by ``delta`` while not past ``final``, at most 10.

    ``final_mph == 0`` means the single ``initial`` speed (BWHEELS' record-file run).
    """
    v0, dv, v1 = float(initial_mph), float(delta_mph), float(final_mph)
    if not (math.isfinite(v0) and v0 > 0):
        raise InputError("a positive initial speed (mph)", field="initial", value=initial_mph)
    if v1 == 0.0:
        return np.array([v0])
    if not (math.isfinite(dv) and dv > 0):
        raise InputError("a positive speed increment (mph)", field="delta", value=delta_mph)
    if not (math.isfinite(v1) and v1 >= v0):
        raise InputError("a final speed >= the initial speed, or 0 for one run (mph)",
                         field="final", value=final_mph)
    n = min(int(max_runs), int(math.floor((v1 - v0) / dv + 1e-9)) + 1)
    return np.round(v0 + dv * np.arange(n), 10)


@dataclass
class BWheelsResult:
    """A BWHEELS table: speeds run and the driver's peak g at each.

    Attributes:
        vehicle_name, height_in, terrain: the vehicle, the obstacle height (in) and the
            obstacle profile.
        speeds_mph, peak_g, peak_g_30hz: the runs made, in order (raw and 30 Hz peaks).
        criterion: ``"peak_g"`` or ``"peak_g_30hz"``, the one the stop rule used.
        limit_g: the limit, g.
        stop_reason: why the runs stopped: ``"limit"`` (a run reached the limit),
            ``"ten speeds"``, ``"final speed"`` or ``"single run"``.
        crossing: :class:`Crossings` for the limit on these runs (interpolated).
        batched: whether the speeds were run as one batch.
        absorbed_power_w: the runs' absorbed power, W.
        dt: the step used, s.
    """

    vehicle_name: str
    height_in: float
    terrain: Terrain
    speeds_mph: np.ndarray
    peak_g: np.ndarray
    peak_g_30hz: np.ndarray
    criterion: str
    limit_g: float
    stop_reason: str
    crossing: Crossings
    batched: bool
    absorbed_power_w: np.ndarray | None = None
    dt: float = DEFAULT_DT

    def table(self) -> str:
        """The table of speed against peak g, in the report's style."""
        lines = [
            f"VEHICLE IDENTIFICATION {self.vehicle_name}",
            f"{self.terrain.n_points} POINTS FOR {self.terrain.label}",
            "",
            "   VELOCITY     PEAK ACCELERATION   (30 HZ LOW-PASS)",
            "     (MPH)            (G S)               (G S)",
        ]
        for v, g, g30 in zip(self.speeds_mph, self.peak_g, self.peak_g_30hz, strict=True):
            lines.append(f"   {v:8.1f}     {g:12.2f}        {g30:12.2f}")
        lines.append("")
        why = {
            "limit": f"a run reached {self.limit_g:g} G",
            "ten speeds": "ten speeds were run",
            "final speed": "the next speed is past the final speed",
            "single run": "single run (final speed 0)",
        }[self.stop_reason]
        lines.append(f"STOPPED: {why}")
        return "\n".join(lines)


def bwheels(
    vehicle: Vehicle,
    height_in: float,
    initial_mph: float,
    delta_mph: float,
    final_mph: float,
    *,
    limit_g: float = PEAK_LIMIT_G,
    lowpass: bool = False,
    batched: bool = False,
    max_runs: int = 10,
    dt: float | None = None,
    smoothing: Smoothing = EXACT,
    validate: bool = True,
) -> BWheelsResult:
    """BWHEELS: the driver's peak g over a semicircular obstacle at increasing speeds.

    The rules of TR 12413: speeds from ``initial`` by ``delta``; the runs stop after
    ten speeds, when the next speed would pass ``final``, or after the first run whose
    peak is at least ``limit_g`` (that run is in the table).  ``final == 0`` makes the
    single run at ``initial``.  One compiled kernel serves every run (``n_steps`` of
    the slowest, masked for the others); ``batched`` runs all the candidate speeds at
    once and then applies the same stop rule, giving the same table.

    Args:
        vehicle: the vehicle.
        height_in: obstacle height, inches (:func:`obstacle_terrain`).
        initial_mph, delta_mph, final_mph: the speeds, mph.
        limit_g: the stop limit, g.
        lowpass: the stop rule uses the 30 Hz low-passed peak (NRMM) instead of the raw.
        batched: run every candidate speed in one batch.
        max_runs: the most speeds run (BWHEELS: 10).
        dt: step, s; None to choose it as :func:`ridejax.run.ride` does.
        smoothing: as :func:`ridejax.integrate.simulate`.
        validate: check the vehicle, the obstacle and the step first (as ``ride``).

    Returns:
        A :class:`BWheelsResult`.
    """
    terrain = obstacle_terrain(height_in)
    speeds = bwheels_speeds(initial_mph, delta_mph, final_mph, max_runs)
    dt = checked_step(vehicle, [terrain], dt, validate)
    key = peak_metric(lowpass)
    plan = Plan(vehicle, [terrain], min_speed_mph=float(speeds[0]), dt=dt,
                smoothing=smoothing, chunk_size=speeds.size if batched else 1,
                max_batch=speeds.size if batched else 1)
    if batched:
        res = plan.evaluate(np.zeros(speeds.size, int), speeds * MPH)
        hit = np.flatnonzero(res[key] >= limit_g)
        n = int(hit[0]) + 1 if hit.size else speeds.size
        res = {k: v[:n] for k, v in res.items()}
    else:
        cols: dict[str, list] = {}
        for v in speeds:
            r = plan.evaluate([0], [v * MPH])
            for k, x in r.items():
                cols.setdefault(k, []).append(float(x[0]))
            if r[key][0] >= limit_g:
                break
        res = {k: np.array(x) for k, x in cols.items()}
    n = res[key].size
    uncapped = bwheels_speeds(initial_mph, delta_mph, final_mph, max_runs=10**9).size
    if float(final_mph) == 0.0:
        reason = "single run"
    elif res[key][-1] >= limit_g:
        reason = "limit"
    elif n == max_runs and uncapped > max_runs:
        reason = "ten speeds"
    else:
        reason = "final speed"
    run = speeds[:n]
    return BWheelsResult(
        vehicle_name=vehicle.name, height_in=float(height_in), terrain=terrain,
        speeds_mph=run, peak_g=res["peak_g"], peak_g_30hz=res["peak_g_30hz"],
        criterion=key, limit_g=float(limit_g), stop_reason=reason,
        crossing=crossings_on_grid(run, res[key], limit_g, key), batched=batched,
        absorbed_power_w=res["absorbed_power_w"], dt=dt,
    )
