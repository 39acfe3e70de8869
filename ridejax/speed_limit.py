"""Ride-limiting speeds: where absorbed power reaches 6 W, where peak g reaches 2.5 g.

TR 12413's two ride limits (BWHEELS section): an average vertical absorbed power of
6 W at the driver over cross-country terrain, and a peak vertical acceleration of
2.5 g over discrete obstacles.  Both limits are parameters here.

The limiting speed on a terrain is the first (lowest) speed at which the metric
reaches the limit.  It is found in two stages:

1. **Bracket on the grid.**  The metric on a speed grid (:mod:`ridejax.sweep`) gives,
   per terrain, the first grid speed at or above the limit.  Three outcomes:
   ``"reached"`` (a bracket ``[v_k-1, v_k]``), ``"not reached"`` (below the limit at
   every grid speed) and ``"reached below the lowest speed"`` (at or above the limit
   already at the lowest).  Linear interpolation in the bracket is the BWHEELS-style
   estimate (:func:`crossings_on_grid`).  A run that diverged
   (:func:`ridejax.validate.run_status`) is not used: a row keeps its speed when every
   run below its crossing is good, and is ``"not determined"`` when a diverged run
   lies below it (the limit might have been reached there); the bad runs are named.
2. **Refine.**  The Illinois variant of regula falsi inside each bracket, all brackets
   in one batch per iteration, re-simulating at the trial speeds through the grid's own
   compiled kernel (its step count is a runtime value, so an iteration costs the
   brackets' own runs, not the grid's longest, and compiles nothing).  The
   bracket always holds a sign change, so it converges even where the metric is not
   smooth (peak g); it stops when every bracket is narrower than ``xtol_mph``.  A row
   whose trial run diverges stops there, ``"not determined"``, with that speed kept.

The absorbed power of a run is a mean over its valid samples; their number,
``floor(T / dt) + 1`` with ``T`` the run length, drops by one at speeds where ``T / dt``
crosses an integer, which puts steps of about ``P / n`` (n ~ 10^4 samples) into P(v).
They do not matter for a reported speed (they move a root by ~1e-4 mph) but they do for
derivatives: autodiff sees none of the count's dependence on speed, which for a mean
over the run is the whole ``(y(T)^2 - P) dT/dv / T`` term, comparable to the rest.
:func:`absorbed_power_continuous_w` removes them by interpolating linearly between the
means over ``floor(T/dt)`` and ``floor(T/dt) + 1`` samples with the fractional part of
``T/dt`` (continuous in speed and parameters; it differs from the plain mean by less
than one sample's share).  The implicit-function-theorem gradient of the limiting
speed, :func:`limit_speed_gradient`, and the finite-difference check of it use that
form, on the smoothed model.

The modules: :mod:`ridejax.crossings` (the limits, grid crossings, refinement),
:mod:`ridejax.limit_gradient` (one course solved tightly and its gradient),
:mod:`ridejax.obstacles` (BWHEELS) and this one (surfaces: every course, every
obstacle height); this module also holds the others' public names.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .crossings import (
    BELOW_LOWEST,
    NOT_REACHED,
    PEAK_LIMIT_G,
    POWER_LIMIT_W,
    REACHED,
    UNDETERMINED,
    Crossings,
    checked_step,
    crossings_on_grid,
    peak_metric,
    refine_crossings,
)
from .dynamics import EXACT, Smoothing, host_key
from .limit_gradient import (
    LimitGradient,
    absorbed_power_continuous_w,
    continuous_power_metrics,
    limit_speed_gradient,
    solve_limit_speed,
)
from .obstacles import BWheelsResult, bwheels, bwheels_speeds, obstacle_terrain
from .sweep import (
    DEFAULT_MEMORY_MB,
    Plan,
    SweepResult,
    check_speeds,
    grid_on_plan,
)
from .terrain import Terrain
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
    "bad_runs",
    "refine_crossings",
    "absorbed_power_continuous_w",
    "continuous_power_metrics",
    "solve_limit_speed",
    "LimitGradient",
    "limit_speed_gradient",
    "LimitSurface",
    "speed_limit_surface",
    "obstacle_terrain",
    "obstacle_surface",
    "bwheels_speeds",
    "BWheelsResult",
    "bwheels",
]



@dataclass
class LimitSurface:
    """A metric on a (terrain or obstacle) x speed grid, and the limiting speed per row.

    Attributes:
        vehicle_name: the vehicle's identification.
        kind: ``"terrain"`` (absorbed power, 6 W) or ``"obstacle"`` (peak g, 2.5 g).
        grid: the :class:`~ridejax.sweep.SweepResult` (every metric on the grid).
        crossings: the limiting speeds (:class:`Crossings`).
        heights_in: obstacle heights, inches (``kind == "obstacle"``), else None.
        refine_s: wall time of the refinement, s.
    """

    vehicle_name: str
    kind: str
    grid: SweepResult
    crossings: Crossings
    heights_in: np.ndarray | None = None
    refine_s: float = 0.0
    notes: dict = field(default_factory=dict)

    @property
    def metric(self) -> str:
        return self.crossings.metric

    def to_xarray(self):
        """The grid and the limiting speeds as an ``xarray.Dataset`` (course x speed_mph;
        :func:`ridejax.tables.grid_to_xarray`, needs ``pip install "ridejax[notebook]"``)."""
        from .tables import grid_to_xarray

        return grid_to_xarray(self.grid, self)

    def to_pandas(self):
        """The limiting speed per course as a pandas DataFrame (``ridejax[notebook]``)."""
        from .tables import surface_to_pandas

        return surface_to_pandas(self)

    def _repr_html_(self) -> str:
        """Jupyter's view: the limiting speed per course (:func:`ridejax.tables.surface_html`)."""
        from .tables import surface_html

        return surface_html(self)

    def envelope_mph(self) -> np.ndarray | None:
        """Obstacle surfaces: the lowest limiting speed over every obstacle up to each
        row's height, mph (None for terrain surfaces).

        The peak over a semicircle need not grow with its height at a given speed (a
        taller semicircle is also longer, its radius being its height, so it rises more
        slowly), so the 2.5 g speed over 12 in can be above the one over 10 in.  A
        mobility model that asks for a speed that holds for every obstacle up to a height
        wants this running minimum.  NaN where a lower obstacle's limit is unknown
        (reached below the lowest speed, or not determined); +inf where no obstacle up to
        that height reaches it.
        """
        if self.heights_in is None:
            return None
        c = self.crossings
        order = np.argsort(self.heights_in, kind="stable")
        out = np.empty(len(order))
        low = math.inf
        for i in order:
            st = c.status[i]
            v = (float(c.speed_mph[i]) if st == REACHED
                 else math.inf if st == NOT_REACHED else math.nan)
            low = min(low, v) if not math.isnan(low) and not math.isnan(v) else math.nan
            out[i] = low
        return out

    def non_monotone_heights(self) -> list[tuple[float, float, float, float]]:
        """``(lower_in, its_mph, higher_in, its_mph)`` for each taller obstacle whose
        limiting speed is above a shorter one's (both reached); empty if none."""
        if self.heights_in is None:
            return []
        c = self.crossings
        got = sorted((float(self.heights_in[i]), float(c.speed_mph[i]))
                     for i in range(len(c.status)) if c.status[i] == REACHED)
        return [(h0, v0, h1, v1) for k, (h0, v0) in enumerate(got) for h1, v1 in got[k + 1:]
                if h1 > h0 and v1 > v0]

    def to_json(self) -> dict:
        """Every grid value and every limiting speed, with units in the keys."""
        g, c = self.grid, self.crossings
        env = self.envelope_mph()
        rows = []
        for i, name in enumerate(g.names):
            row = {
                "name": name,
                "label": g.labels[i],
                "rms_in": float(g.rms_in[i]),
                "limit_status": c.status[i],
                "limit_speed_mph": json_float(c.speed_mph[i]),
                "interpolated_speed_mph": json_float(c.interpolated_mph[i]),
                "bracket_mph": [json_float(x) for x in c.bracket_mph[i]],
                "diverged_speeds_mph": list(c.bad_mph[i]),
                "refine_diverged_speed_mph": json_float(c.refine_failed_mph[i]),
            }
            if self.heights_in is not None:
                row["height_in"] = float(self.heights_in[i])
                e = float(env[i])
                row["envelope_speed_mph"] = e if math.isfinite(e) else None
            for k, v in g.values.items():
                row[k] = [json_float(x) for x in v[i]]
            rows.append(row)
        return {
            "vehicle": self.vehicle_name,
            "kind": self.kind,
            "metric": c.metric,
            "limit": c.limit,
            "limit_units": "W" if c.metric.endswith("_w") else "g",
            "speeds_mph": [float(v) for v in g.speeds_mph],
            "refined": c.refined,
            "refine_iterations": c.iterations,
            "refine_runs": c.refine_runs,
            "dt_s": g.dt,
            "n_steps": g.n_steps,
            "executed_steps": g.executed_steps,
            "useful_steps": g.useful_steps,
            "chunk_size": g.chunk_size,
            "chunks": g.chunks_total,
            "groups_per_device": g.slots,
            "chunks_done": g.chunks_done,
            "complete": g.complete,
            "devices": g.n_devices,
            "grid_wall_s": g.wall_s,
            "refine_wall_s": self.refine_s,
            "rows": rows,
        }


def json_float(x):
    x = float(x)
    return x if math.isfinite(x) else None


def bad_runs(grid: SweepResult, metric: str) -> np.ndarray:
    """``(T, S)`` bool: the grid's runs that diverged (``run_ok`` false or ``metric``
    non-finite).  A run not made (an interrupted sweep) is not a bad run."""
    f = np.asarray(grid[metric], float)
    ok = grid.values.get("run_ok")
    made = np.ones(f.shape, bool) if ok is None else np.isfinite(np.asarray(ok, float))
    bad = made & ~np.isfinite(f)
    if ok is not None:
        bad |= made & (np.asarray(ok, float) < 0.5)
    return bad


def _surface(plan: Plan, names, labels, speeds_mph, *, metric: str, limit: float,
             refine: bool, xtol_mph: float, progress, kind: str, vehicle_name: str,
             heights_in=None, desc="sweep", journal=None) -> LimitSurface:
    import time

    grid = grid_on_plan(plan, names, labels, speeds_mph, progress=progress, desc=desc,
                        journal=journal)
    cr = crossings_on_grid(grid.speeds_mph, grid[metric], limit, metric,
                           bad=bad_runs(grid, metric))
    t0 = time.perf_counter()
    rows = [i for i, s in enumerate(cr.status) if s == REACHED]
    if refine and rows:
        v = grid.speeds_mph
        k = np.array([int(np.searchsorted(v, cr.bracket_mph[i, 1])) for i in rows])
        f = grid[metric]
        failed: list = []
        made = plan.runs_made
        speeds, it = refine_crossings(
            plan, rows, v[k - 1], v[k], f[rows, k - 1], f[rows, k], metric=metric,
            limit=limit, xtol_mph=xtol_mph, failed=failed)
        cr.speed_mph[rows] = speeds
        cr.refined, cr.iterations = True, it
        cr.refine_runs = plan.runs_made - made
        for j, x in failed:
            cr.status[rows[j]] = UNDETERMINED
            cr.refine_failed_mph[rows[j]] = x
    return LimitSurface(vehicle_name=vehicle_name, kind=kind, grid=grid, crossings=cr,
                        heights_in=heights_in, refine_s=time.perf_counter() - t0)


_LAST_PLAN: list = []  # [(key, vehicle, plan)]: the last plan made, for the next ask
_LAST_PLAN_LOCK = threading.Lock()


def surface_plan(vehicle: Vehicle, terrains: Sequence[Terrain], speeds_mph, *, dt: float,
                 smoothing: Smoothing = EXACT, chunk_size=None,
                 memory_mb: float = DEFAULT_MEMORY_MB, devices=None) -> Plan:
    """The :class:`~ridejax.sweep.Plan` of a terrain x speed surface (one kernel for the
    grid and its refinement).  Unchecked: :func:`speed_limit_surface` checks first.

    The last plan made is handed out again for the same vehicle object and equal
    terrains (their profiles' bytes), speeds and settings: ``ridejax surface`` makes the
    plan on its compile-ahead thread (:mod:`ridejax._ahead`), and the grid then takes
    that one instead of bridging and stacking the courses again.  A plan's counters
    (``executed_steps``, ``runs_made``) are read as differences, so a reused plan
    reports each job's own."""
    speeds_mph = np.asarray(speeds_mph, float)
    key = _plan_key(terrains, speeds_mph, dt, smoothing, chunk_size, memory_mb, devices)
    with _LAST_PLAN_LOCK:
        if key is not None and _LAST_PLAN and _LAST_PLAN[0][0] == key \
                and _LAST_PLAN[0][1] is vehicle:
            return _LAST_PLAN[0][2]
    plan = Plan(vehicle, terrains, min_speed_mph=float(speeds_mph.min()), dt=dt,
                smoothing=smoothing, chunk_size=chunk_size, memory_mb=memory_mb,
                max_batch=len(terrains) * speeds_mph.size, devices=devices,
                speeds_mph=speeds_mph)
    if key is not None:
        with _LAST_PLAN_LOCK:
            _LAST_PLAN[:] = [(key, vehicle, plan)]
    return plan


def _plan_key(terrains, speeds_mph, dt, smoothing, chunk_size, memory_mb, devices):
    """What a plan is made of, as a hashable key: the terrains'
    :func:`~ridejax.dynamics.host_key` (structure, names and every profile's bytes) and
    the settings; None for terrains that cannot be read on the host (traced): never
    reused."""
    try:
        courses = host_key(tuple(terrains))
    except Exception:  # noqa: BLE001 - traced
        return None
    devs = None if devices is None else tuple(d.id for d in devices)
    return (courses, speeds_mph.tobytes(), float(dt), repr(smoothing), chunk_size,
            float(memory_mb), devs, os.environ.get("RIDEJAX_SWEEP_PADDED", "0"))


def _grid_surface(vehicle: Vehicle, terrains: list[Terrain], speeds_mph, *, metric: str,
                  limit: float, kind: str, desc: str, heights_in=None, refine: bool,
                  xtol_mph: float, dt, smoothing: Smoothing, chunk_size, memory_mb: float,
                  progress, devices, validate: bool, journal=None) -> LimitSurface:
    """Validate, plan one kernel for every run, and build the :class:`LimitSurface`."""
    speeds_mph = check_speeds(speeds_mph)
    dt = checked_step(vehicle, terrains, dt, validate)
    plan = surface_plan(vehicle, terrains, speeds_mph, dt=dt, smoothing=smoothing,
                        chunk_size=chunk_size, memory_mb=memory_mb, devices=devices)
    return _surface(plan, [t.name for t in terrains], [t.label for t in terrains],
                    speeds_mph, metric=metric, limit=float(limit), refine=refine,
                    xtol_mph=xtol_mph, progress=progress, kind=kind,
                    vehicle_name=vehicle.name, heights_in=heights_in, desc=desc,
                    journal=journal)


def speed_limit_surface(
    vehicle: Vehicle,
    terrains: Sequence[Terrain],
    speeds_mph,
    *,
    limit_w: float = POWER_LIMIT_W,
    refine: bool = True,
    xtol_mph: float = 1e-3,
    dt: float | None = None,
    smoothing: Smoothing = EXACT,
    chunk_size: int | None = None,
    memory_mb: float = DEFAULT_MEMORY_MB,
    progress=False,
    devices=None,
    validate: bool = True,
    journal=None,
) -> LimitSurface:
    """Absorbed power on a terrain x speed grid and the ``limit_w`` speed per terrain.

    One compiled kernel serves the grid (chunked to ``memory_mb``, sharded over the
    devices) and the refinement (re-simulation inside each bracket, same shapes).

    Args:
        vehicle: the vehicle.
        terrains: the raw terrains.
        speeds_mph: increasing grid speeds, mph.
        limit_w: the absorbed-power limit, W (TR 12413: 6 W).
        refine: refine the crossings by re-simulation (else linear interpolation).
        xtol_mph: refinement tolerance, mph.
        dt: step, s; None to choose it as :func:`ridejax.run.ride` does.
        smoothing, chunk_size, memory_mb, progress, devices: as
            :func:`ridejax.sweep.sweep`.
        validate: check the vehicle, the terrains and the step first, as
            :func:`ridejax.run.ride` does (InputError naming the field, or a warning).
        journal: a file path where the grid's finished chunks are kept as they finish
            (a later call with the same arguments resumes from it; the refinement is
            re-done), as :func:`ridejax.sweep.sweep`'s.

    Returns:
        A :class:`LimitSurface` (``kind="terrain"``, metric ``absorbed_power_w``).
    """
    return _grid_surface(vehicle, list(terrains), speeds_mph, metric="absorbed_power_w",
                         limit=limit_w, kind="terrain", desc="terrains", refine=refine,
                         xtol_mph=xtol_mph, dt=dt, smoothing=smoothing,
                         chunk_size=chunk_size, memory_mb=memory_mb, progress=progress,
                         devices=devices, validate=validate,
                         journal=_journal(journal, "terrain", "speed_limit_surface"))


def _journal(journal, name: str, fn: str):
    from .journal import as_grid_journal

    return as_grid_journal(journal, name, f"ridejax.speed_limit.{fn}")


def obstacle_surface(
    vehicle: Vehicle,
    heights_in: Sequence[float],
    speeds_mph,
    *,
    limit_g: float = PEAK_LIMIT_G,
    lowpass: bool = False,
    refine: bool = True,
    xtol_mph: float = 1e-3,
    dt: float | None = None,
    smoothing: Smoothing = EXACT,
    chunk_size: int | None = None,
    memory_mb: float = DEFAULT_MEMORY_MB,
    progress=False,
    devices=None,
    validate: bool = True,
    journal=None,
) -> LimitSurface:
    """Peak g over semicircular obstacles of each height at each speed; the 2.5 g speeds.

    Args:
        vehicle: the vehicle.
        heights_in: obstacle heights, inches (:func:`obstacle_terrain`).
        speeds_mph: increasing grid speeds, mph.
        limit_g: the peak limit, g (TR 12413: 2.5 g).
        lowpass: apply the criterion to the peak after the 30 Hz low-pass (NRMM)
            instead of the raw peak (TR 12413).
        refine, xtol_mph, dt, smoothing, chunk_size, memory_mb, progress, devices,
            validate, journal: as :func:`speed_limit_surface`.

    Returns:
        A :class:`LimitSurface` (``kind="obstacle"``, metric ``peak_g`` or
        ``peak_g_30hz``), rows in the order of ``heights_in``.
    """
    heights = np.asarray([float(h) for h in heights_in])
    return _grid_surface(vehicle, [obstacle_terrain(h) for h in heights], speeds_mph,
                         metric=peak_metric(lowpass), limit=limit_g, kind="obstacle",
                         desc="obstacles", heights_in=heights, refine=refine,
                         xtol_mph=xtol_mph, dt=dt, smoothing=smoothing,
                         chunk_size=chunk_size, memory_mb=memory_mb, progress=progress,
                         devices=devices, validate=validate,
                         journal=_journal(journal, "obstacle", "obstacle_surface"))
