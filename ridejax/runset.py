"""A study's runs and what a tuning minimises over them.

:class:`RunSet`: every (terrain, speed) pair, bridged and stacked for one compiled,
vmapped call.  :func:`make_objective`: the mean over the runs of a per-run figure
(:data:`OBJECTIVES`), pure and jittable; the 6 W speed hook of ``objective="speed_6w"``.
Used by :func:`ridejax.tune.tune`, :mod:`ridejax.speed_tune` and :mod:`ridejax.pareto`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from . import objectives
from .design import DesignSpace
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import DEFAULT_DT, Road, make_road, simulate, steps_for
from .terrain import Terrain
from .units import MPH
from .vehicle import Vehicle

# -- the runs ----------------------------------------------------------------------------


def stack_roads(roads: Sequence[Road]) -> Road:
    """One Road with a leading batch axis; tables padded level with their last point."""
    nw = max(r.wheels.n_points for r in roads)
    ng = max(r.ground.n_points for r in roads)

    def pad(z, n):
        z = np.asarray(z, float)
        return np.concatenate([z, np.full(n - z.size, z[-1])])

    return Road(
        wheels=Terrain(np.stack([pad(r.wheels.elevation, nw) for r in roads]),
                       np.array([float(r.wheels.spacing) for r in roads])),
        ground=Terrain(np.stack([pad(r.ground.elevation, ng) for r in roads]),
                       np.array([float(r.ground.spacing) for r in roads])),
        length=np.array([float(r.length) for r in roads]),
    )


@dataclasses.dataclass(frozen=True)
class RunSet:
    """Every (terrain, speed) pair of a study, batched for one compiled call.

    Attributes:
        roads: the bridged roads stacked on a leading axis ``(B, ...)`` (tables padded
            level; each keeps its own length).
        speeds: ``(B,)`` speeds, ft/s.
        n_steps: samples per run: the longest run's (static).
        terrains: ``(B,)`` terrain names, for reports.
        speeds_mph: ``(B,)`` speeds, mph.
        dt: step, s.
    """

    roads: Road
    speeds: np.ndarray
    n_steps: int
    terrains: tuple[str, ...]
    speeds_mph: tuple[float, ...]
    dt: float
    raw: tuple[Terrain, ...] = ()

    @classmethod
    def of(cls, vehicle: Vehicle, terrains: Sequence[Terrain], speeds_mph: Sequence[float],
           *, dt: float = DEFAULT_DT) -> RunSet:
        """Every terrain at every speed (bridged with ``vehicle``'s tire diameter).

        Args:
            vehicle: the vehicle (its tire diameter sets the bridging).
            terrains: raw terrains.
            speeds_mph: speeds, mph (> 0).
            dt: step, s.
        """
        terrains = list(terrains)
        speeds_mph = [float(v) for v in speeds_mph]
        if not terrains:
            raise InputError("at least one terrain", field="terrain")
        if not speeds_mph or not all(math.isfinite(v) and v > 0 for v in speeds_mph):
            raise InputError("positive speeds (mph)", field="speeds", value=speeds_mph)
        roads = [make_road(vehicle, t) for t in terrains]
        pairs = [(i, v) for i in range(len(terrains)) for v in speeds_mph]
        n = max(steps_for(vehicle, roads[i], v * MPH, dt) for i, v in pairs)
        names = tuple(terrains[i].name or terrains[i].label or f"terrain {i + 1}"
                      for i, _ in pairs)
        return cls(
            roads=stack_roads([roads[i] for i, _ in pairs]),
            speeds=np.array([v * MPH for _, v in pairs]),
            n_steps=n,
            terrains=names,
            speeds_mph=tuple(v for _, v in pairs),
            dt=float(dt),
            raw=tuple(terrains),
        )

    @property
    def size(self) -> int:
        return int(self.speeds.size)


# -- objectives --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class _Figure:
    """A per-run figure ``fn(trajectory, vehicle)``, or ``fn(trajectory, aux)`` with a
    per-run number (``aux=True``: the signal-chosen temperature).  Hashable by ``fn``,
    so the compiled kernels are reused."""

    fn: Callable
    aux: bool = False

    def __call__(self, tr, veh, a):
        return self.fn(tr, a) if self.aux else self.fn(tr, veh)


_PER_RUN = {
    "absorbed_power": _Figure(lambda tr, veh: objectives.absorbed_power_w(tr)),
    "smooth_peak": _Figure(lambda tr, veh: objectives.smooth_peak_g(tr)),
    "smooth_peak_1pct": _Figure(lambda tr, t: objectives.smooth_peak_g(tr, t), aux=True),
    "rms": _Figure(lambda tr, veh: objectives.rms_g(tr)),
}
OBJECTIVE_UNITS = {"absorbed_power": "W", "smooth_peak": "g", "smooth_peak_1pct": "g",
                   "rms": "g", "speed_6w": "mph"}
SPEED_OBJECTIVES = {"limit_speed_mean": "mean 6 W speed",
                    "limit_speed_min": "smooth minimum 6 W speed"}
"""The :mod:`ridejax.speed_tune` objectives (minus a statistic of the 6 W speeds, mph)."""

OBJECTIVES = {
    "absorbed_power": "mean absorbed power over the runs, W",
    "smooth_peak": "mean log-sum-exp smooth peak |acceleration| at the fixed temperature "
                   f"{objectives.DEFAULT_PEAK_TEMPERATURE_G:g} g (reads up to ~15 % above "
                   "the true peak on long records)",
    "smooth_peak_1pct": "mean log-sum-exp smooth peak |acceleration|, each run at its own "
                        "temperature, chosen from the starting design's record so that "
                        "its smooth peak is within 1 % of its true peak, then held "
                        "(objective_info['temperatures_g'])",
    "rms": "mean RMS acceleration, g",
    "speed_6w": "minus the mean 6 W speed over the terrains, mph",
}
"""The named objectives of :func:`tune`, in words."""


def run_temperatures(vehicle: Vehicle, runs: RunSet, smoothing: Smoothing,
                     excess: float = objectives.DEFAULT_PEAK_EXCESS) -> np.ndarray:
    """Per run, the temperature at which its smooth peak is within ``excess`` of its
    true peak (:func:`ridejax.objectives.peak_temperature_g`), at ``vehicle``."""
    trs = jax.jit(jax.vmap(lambda road, speed: simulate(
        vehicle, road, speed, dt=runs.dt, n_steps=runs.n_steps, smoothing=smoothing)))(
        runs.roads, jnp.asarray(runs.speeds))
    return np.array([objectives.peak_temperature_g(jax.tree.map(lambda x, i=i: x[i], trs),
                                                   excess) for i in range(runs.size)])


def make_objective(
    space: DesignSpace,
    vehicle: Vehicle,
    runs: RunSet,
    objective: str | Callable = "absorbed_power",
    *,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
) -> Callable:
    """``f(p) -> scalar``: the mean over the runs of a per-run figure (pure, jittable).

    Args:
        space: the design variables.
        vehicle: the vehicle the fixed leaves come from.
        runs: the runs.
        objective: ``"absorbed_power"`` (W), ``"smooth_peak"`` (g, the log-sum-exp
            peak of :func:`ridejax.objectives.smooth_peak_g` at 0.01 g),
            ``"smooth_peak_1pct"`` (g, the same at per-run temperatures chosen at
            ``vehicle`` so that each is within 1 % of the true peak), ``"rms"`` (g), or
            a function ``f(trajectory, vehicle) -> scalar`` (to be minimised).
        smoothing: curve smoothing of the runs.

    Returns:
        The function of the design vector ``p`` (``(n,)``, the space's units).
    """
    per_run = per_run_figure(objective)
    roads, speeds = runs.roads, jnp.asarray(runs.speeds)
    aux = jnp.asarray(run_temperatures(vehicle, runs, smoothing) if per_run.aux
                      else np.zeros(runs.size))
    return lambda p: _mean_objective(p, vehicle, roads, speeds, aux, space, per_run,
                                     runs.n_steps, runs.dt, smoothing)


def per_run_figure(objective) -> _Figure:
    if isinstance(objective, str):
        per_run = _PER_RUN.get(objective)
    else:
        per_run = _Figure(objective) if callable(objective) else None
    if per_run is None:
        raise InputError(f"an objective from {', '.join(_PER_RUN)}, 'speed_6w' or a function",
                         field="objective", value=objective)
    return per_run


def _mean_objective(p, vehicle, roads, speeds, aux, space, per_run, n_steps, dt, smoothing):
    veh = space.apply(vehicle, p)

    def one(road, speed, a):
        tr = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing)
        return per_run(tr, veh, a)

    return jnp.mean(jax.vmap(one)(roads, speeds, aux))


# Module-level, so that every tune() call with the same space, vehicle structure, batch
# shape and settings reuses one compiled kernel (the space is hashed by identity).
mean_value_and_grad = jax.jit(jax.value_and_grad(_mean_objective),
                              static_argnums=(5, 6, 7, 8, 9))


def speed_6w_value_and_grad(space, vehicle, runs, smoothing):
    """The 6 W speed hook: ``-mean v*`` over the terrains and its gradient."""
    try:
        from . import speed_limit
    except ImportError as exc:  # pragma: no cover - depends on the speed-limit module
        raise InputError("ridejax.speed_limit (the 6 W speed) to be installed",
                         field="objective", value="speed_6w") from exc
    lo, hi = min(runs.speeds_mph), max(runs.speeds_mph)

    def vg(p):
        veh = space.apply(vehicle, jnp.asarray(p))
        vals, grads = [], []
        for ter in runs.raw:
            v = speed_limit.solve_limit_speed(veh, ter, lo, hi, smoothing=smoothing,
                                              dt=runs.dt)
            g = speed_limit.limit_speed_gradient(veh, ter, v, smoothing=smoothing, dt=runs.dt)
            vals.append(v)
            grads.append(np.asarray(space.vector(g.dv_dp)))
        return -float(np.mean(vals)), -np.mean(grads, axis=0)

    return vg
