"""The gradient of a speed-limit surface: d(6 W speed)/d(breakpoint) for every course.

A surface (:func:`ridejax.speed_limit.speed_limit_surface`) gives, per course, the
lowest speed ``v*`` at which the driver's absorbed power reaches the limit (6 W).  Its
derivative with respect to a design parameter ``p`` follows from the implicit-function
rule that :func:`ridejax.speed_limit.limit_speed_gradient` applies to one course:
``P(p, v*(p)) = limit`` along the design, so

    dv*/dp = -(dP/dp) / (dP/dv)     at (p, v*).

Here it is batched: one ``jax.vmap`` of the reverse-mode gradient ``dP/dp`` over every
course that reaches the limit, each at its own solved speed (one compiled call, one
reverse pass per course, all of them in one batch), and one batched forward call for
``dP/dv`` (a central secant over ``v* (1 +/- speed_step)`` per course, two runs each,
for the reason given in :func:`~ridejax.speed_limit.limit_speed_gradient`: reverse mode
misses the road-table term of the speed derivative).  ``P`` is the absorbed power made
continuous in the run length (:func:`ridejax.speed_limit.absorbed_power_continuous_w`)
on the smoothed model (``DEFAULT_SMOOTHING``), the form whose derivatives exist; the
surface itself is solved on the same smoothed model, so ``v*`` and its gradient belong
to one model.  (The surface's root is that of the plain mean, which differs from the
continuous form's by about one sample's share of the mean, a few 1e-4 mph; the
derivative at a speed that close is the same to well below 1e-3 except at a kink of
``P(v)``.)  The speed derivative is a secant because ``P(v)`` carries a fine staircase
of jumps (wheels crossing road-table points at the sample times): its slope between
jumps (1.9 W/mph over 1e-3 mph on a 60 ft course) is not its slope over a range of
speeds (2.5 W/mph over 0.035 mph); ``dv*/dp`` is the derivative at the secant's scale,
``v* (1 +/- speed_step)``, which is what a design change of a typical size sees.

Courses whose power stays below the limit over the speed range are ``"not reached"``;
those at the limit already at the lowest speed ``"reached below the lowest speed"``;
neither has a crossing inside the range, hence no derivative (NaN rows).

Examples:
    >>> import ridejax
    >>> from ridejax.surface_gradient import limit_speed_gradients
    >>> veh = ridejax.load_vehicle("m151a1")
    >>> ters = [ridejax.load_terrain("terrains/random/RAND300.ter")]
    >>> g = limit_speed_gradients(veh, ters, [4.0, 8.0, 12.0])   # doctest: +SKIP
    >>> g.dv_dp.shape                                            # doctest: +SKIP
    (1, 24)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .design import DesignSpace
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import make_road, simulate, steps_for
from .speed_limit import (
    POWER_LIMIT_W,
    REACHED,
    absorbed_power_continuous_w,
    speed_limit_surface,
)
from .sweep import stack_roads
from .terrain import Terrain
from .units import MPH
from .vehicle import Vehicle

__all__ = ["SurfaceGradient", "limit_speed_gradients", "DEFAULT_SPEED_STEP"]

DEFAULT_SPEED_STEP = 2e-3
"""Relative half-width of the secant for ``dP/dv`` (as
:func:`ridejax.speed_limit.limit_speed_gradient`)."""


@dataclasses.dataclass
class SurfaceGradient:
    """The limiting speed of every course and its gradient in the design variables.

    Attributes:
        vehicle_name: the vehicle.
        names, labels: the courses, ``R`` each.
        status: per course, ``"reached"``, ``"not reached"``,
            ``"reached below the lowest speed"`` or ``"not determined"``
            (:mod:`ridejax.speed_limit`).
        speed_mph: ``(R,)`` limiting speeds, mph (NaN where not reached).
        dv_dp: ``(R, n)`` d(limiting speed)/d(variable), mph per unit of the variable
            (the space's units: ft, ft/s, lb, lb/ft, lb-s/ft); NaN rows where there is no
            crossing.
        dP_dp: ``(R, n)`` the absorbed power's partial derivatives at ``v*``, W per unit.
        dP_dv: ``(R,)`` the absorbed power's slope in speed at ``v*``, W per mph.
        space: the design variables (names, units).
        typical_change: ``(n,)`` :meth:`DesignSpace.typical_change`.
        limit_w: the limit, W.  speeds_mph: the grid.  smoothing: the model.
        speed_step: relative half-width of the ``dP/dv`` secant.
    """

    vehicle_name: str
    names: list[str]
    labels: list[str]
    status: list[str]
    speed_mph: np.ndarray
    dv_dp: np.ndarray
    dP_dp: np.ndarray
    dP_dv: np.ndarray
    space: DesignSpace
    typical_change: np.ndarray
    limit_w: float
    speeds_mph: np.ndarray
    smoothing: Smoothing
    speed_step: float

    @property
    def effect_mph(self) -> np.ndarray:
        """``(R, n)``: ``dv_dp`` times a typical change of each variable, mph."""
        return self.dv_dp * self.typical_change[None, :]

    def to_json(self) -> dict:
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        courses = []
        for i, name in enumerate(self.names):
            row = {"name": name, "label": self.labels[i], "status": self.status[i],
                   "limit_speed_mph": num(self.speed_mph[i])}
            if self.status[i] == REACHED and math.isfinite(float(self.speed_mph[i])):
                row["dP_dv_w_per_mph"] = num(self.dP_dv[i])
                row["d_limit_speed_mph"] = {
                    v.name: {"unit": v.unit, "d_limit_speed_mph": num(self.dv_dp[i, j]),
                             "d_absorbed_power_w": num(self.dP_dp[i, j]),
                             "effect_mph": num(self.effect_mph[i, j])}
                    for j, v in enumerate(self.space.variables)}
            else:
                row["d_limit_speed_mph"] = None
            courses.append(row)
        return {
            "vehicle": self.vehicle_name, "limit_w": self.limit_w,
            "speeds_mph": [float(v) for v in self.speeds_mph],
            "smoothing": dataclasses.asdict(self.smoothing),
            "derivative": "d_limit_speed_mph: derivative of the course's limiting speed "
                          "(where the absorbed power reaches limit_w) with respect to the "
                          "parameter, mph per unit of the parameter (units as in the "
                          "classic file), by the implicit-function rule -(dP/dp)/(dP/dv) "
                          "at the solved speed; d_absorbed_power_w is dP/dp there (W per "
                          "unit); effect_mph = d_limit_speed_mph x the parameter's typical "
                          "change",
            "typical_change": {v.name: float(t) for v, t in
                               zip(self.space.variables, self.typical_change, strict=True)},
            "courses": courses,
        }


def _power(veh, road, speed, n_steps, dt, smoothing):
    traj = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing,
                    checkpoint=True, save="driver")
    return absorbed_power_continuous_w(traj)


# Cached, so that repeated calls with the same space and shapes reuse the kernels.
@functools.lru_cache(maxsize=16)
def _grads_fn(space, n_steps, dt, smoothing):
    def one(p, vehicle, road, speed):
        return _power(space.apply(vehicle, p), road, speed, n_steps, dt, smoothing)

    return jax.jit(jax.vmap(jax.grad(one), in_axes=(None, None, 0, 0)))


@functools.lru_cache(maxsize=16)
def _values_fn(n_steps, dt, smoothing):
    return jax.jit(jax.vmap(lambda veh, road, speed: _power(veh, road, speed, n_steps, dt,
                                                            smoothing),
                            in_axes=(None, 0, 0)))


def limit_speed_gradients(
    vehicle: Vehicle,
    terrains: Sequence[Terrain],
    speeds_mph,
    *,
    limit_w: float = POWER_LIMIT_W,
    space: DesignSpace | None = None,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float | None = None,
    speed_step: float = DEFAULT_SPEED_STEP,
    xtol_mph: float = 1e-4,
    progress=False,
) -> SurfaceGradient:
    """Every course's ``limit_w`` speed and its derivative w.r.t. every design variable.

    Args:
        vehicle: the vehicle.
        terrains: the raw courses.
        speeds_mph: increasing grid speeds, mph (the range searched for the limit).
        limit_w: the absorbed-power limit, W (TR 12413: 6 W).
        space: the design variables (default: every spring and damper breakpoint and
            end slope, less what validation pins, as ``ridejax sensitivity``).
        smoothing: the model, for the surface and its gradient (default smoothed).
        dt: step, s (None: chosen as :func:`ridejax.run.ride` does).
        speed_step: relative half-width of the ``dP/dv`` secant.
        xtol_mph: refinement tolerance of the limiting speeds, mph.
        progress: a progress bar for the surface's sweep.

    Returns:
        A :class:`SurfaceGradient`.

    Raises:
        InputError: bad inputs (as :func:`~ridejax.speed_limit.speed_limit_surface`), or
            a course whose power does not change with speed at its crossing.
    """
    terrains = list(terrains)
    if not terrains:
        raise InputError("at least one course", field="terrain")
    if not 0 < speed_step < 0.1:
        raise InputError("a relative secant half-width between 0 and 0.1",
                         field="speed_step", value=speed_step)
    if space is None:
        space = DesignSpace.of(vehicle, vary=("spring", "damper"))
    surf = speed_limit_surface(vehicle, terrains, speeds_mph, limit_w=limit_w,
                               smoothing=smoothing, dt=dt, xtol_mph=xtol_mph,
                               progress=progress)
    cr = surf.crossings
    dt = float(surf.grid.dt)
    status = list(cr.status)
    speed = np.where([s == REACHED for s in status], np.asarray(cr.speed_mph, float), np.nan)
    rows = [i for i, s in enumerate(status) if s == REACHED and math.isfinite(speed[i])]
    n = space.size
    dv_dp = np.full((len(terrains), n), np.nan)
    dp_dp = np.full((len(terrains), n), np.nan)
    dp_dv = np.full(len(terrains), np.nan)
    if rows:
        roads = [make_road(vehicle, terrains[i]) for i in rows]
        v = speed[rows]
        n_steps = max(steps_for(vehicle, r, s * (1.0 - speed_step) * MPH, dt)
                      for r, s in zip(roads, v, strict=True))
        batch = stack_roads(roads)
        p0 = space.vector(vehicle)
        g = np.asarray(_grads_fn(space, n_steps, dt, smoothing)(
            p0, vehicle, batch, jnp.asarray(v * MPH)), float)
        both = stack_roads(roads + roads)
        vs = np.concatenate([v * (1.0 + speed_step), v * (1.0 - speed_step)])
        f = np.asarray(_values_fn(n_steps, dt, smoothing)(vehicle, both,
                                                           jnp.asarray(vs * MPH)), float)
        k = len(rows)
        slope = (f[:k] - f[k:]) / (2.0 * speed_step * v)  # W per mph
        for j, i in enumerate(rows):
            if not (math.isfinite(slope[j]) and slope[j] != 0.0):
                raise InputError("a crossing where the absorbed power changes with speed",
                                 field=f"terrain {surf.grid.names[i]}", value=float(v[j]))
            dp_dv[i] = slope[j]
            dp_dp[i] = g[j]
            dv_dp[i] = -g[j] / slope[j]
    return SurfaceGradient(
        vehicle_name=vehicle.name, names=list(surf.grid.names), labels=list(surf.grid.labels),
        status=status, speed_mph=speed, dv_dp=dv_dp, dP_dp=dp_dp, dP_dv=dp_dv, space=space,
        typical_change=space.typical_change(vehicle), limit_w=float(limit_w),
        speeds_mph=np.asarray(surf.grid.speeds_mph, float), smoothing=smoothing,
        speed_step=float(speed_step))
