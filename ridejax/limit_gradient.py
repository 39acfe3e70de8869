"""One course's limiting speed solved tightly, and its gradient in the design by the
implicit-function rule, on the absorbed power made continuous in the run length (why:
:mod:`ridejax.speed_limit`'s notes on the sample count)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import metrics
from .crossings import POWER_LIMIT_W, refine_crossings
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError, SimulationError
from .integrate import DEFAULT_DT, Road, Trajectory, make_road, simulate, steps_for
from .sweep import (
    Plan,
)
from .terrain import Terrain
from .units import MPH
from .vehicle import Vehicle

__all__ = [
    "absorbed_power_continuous_w",
    "continuous_power_metrics",
    "solve_limit_speed",
    "LimitGradient",
    "limit_speed_gradient",
]


# -- a form of the absorbed power that is continuous in speed ----------------------------


def absorbed_power_continuous_w(traj: Trajectory) -> jax.Array:
    """Absorbed power, W, made continuous in the run length (see the module notes).

    ``P_lo + theta (P_hi - P_lo)`` with ``m = T / dt``, ``j = floor(m)``,
    ``theta = m - j``, and ``P_lo``, ``P_hi`` the time-domain absorbed power
    (:func:`ridejax.metrics.absorbed_power_w`) averaged over samples ``0..j-1`` and
    ``0..j``.  ``traj`` needs at least ``floor(T / dt) + 1`` samples.
    """
    a, dt = traj.driver_accel, traj.dt
    m = traj.length_of_run / dt
    j = jnp.floor(m)
    k = jnp.arange(a.shape[0])
    p_hi = metrics.absorbed_power_w(a, dt, k <= j)
    p_lo = metrics.absorbed_power_w(a, dt, k <= j - 1)
    return p_lo + (m - j) * (p_hi - p_lo)


def continuous_power_metrics(traj: Trajectory) -> dict:
    """``{"absorbed_power_cont_w": absorbed_power_continuous_w(traj)}`` (a metric_fn)."""
    return {"absorbed_power_cont_w": absorbed_power_continuous_w(traj)}


def solve_limit_speed(
    vehicle: Vehicle,
    terrain: Terrain | Road,
    lo_mph: float,
    hi_mph: float,
    *,
    limit: float = POWER_LIMIT_W,
    metric: str = "absorbed_power_cont_w",
    metric_fn: Callable[[Trajectory], dict] = continuous_power_metrics,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float = DEFAULT_DT,
    xtol_mph: float = 1e-9,
    n_steps: int | None = None,
) -> float:
    """The speed in ``[lo_mph, hi_mph]`` (mph) at which ``metric`` equals ``limit``.

    One terrain, refined to ``xtol_mph`` by :func:`refine_crossings` (so the compiled
    kernel is reused when only vehicle values change: what a finite difference of the
    re-solved speed needs).  Defaults: the continuous absorbed power on the smoothed
    model, the form :func:`limit_speed_gradient` differentiates.

    Raises:
        InputError: if the bracket does not hold an upward crossing.
        SimulationError: a run inside the bracket diverged.
    """
    plan = Plan(vehicle, [terrain], min_speed_mph=lo_mph, dt=dt, smoothing=smoothing,
                metric_fn=metric_fn, n_steps=n_steps, max_batch=1)
    f = plan.evaluate([0, 0], np.array([lo_mph, hi_mph]) * MPH)[metric]
    if not (f[0] < limit <= f[1]):
        raise InputError(f"a bracket with {metric} below {limit} at the low end and at or "
                         f"above it at the high end (got {f[0]:.6g}, {f[1]:.6g})",
                         field="bracket", value=(lo_mph, hi_mph))
    failed: list = []
    v, _ = refine_crossings(plan, [0], [lo_mph], [hi_mph], [f[0]], [f[1]], metric=metric,
                            limit=limit, xtol_mph=xtol_mph, failed=failed)
    if failed:
        raise SimulationError(f"the run at {failed[0][1]:.6g} mph diverged while solving for "
                              f"the {limit:g} {metric} speed", quantity=metric)
    return float(v[0])


@dataclass
class LimitGradient:
    """The limiting speed's gradient (implicit function theorem) and its ingredients.

    Attributes:
        speed_mph: the limiting speed ``v*``, mph.
        dv_dp: Vehicle-shaped pytree of ``dv*/dp``, mph per unit of each leaf.
        dP_dp: Vehicle-shaped pytree of the metric's partial derivatives at ``v*``.
        dP_dv: the metric's slope in speed used, metric units per mph.
        dP_dv_autodiff: the same slope by reverse mode (reported, not used by default;
            see :func:`limit_speed_gradient`).
        speed_step_mph: half-width of the central secant in speed, mph (0 if autodiff).
    """

    speed_mph: float
    dv_dp: Vehicle
    dP_dp: Vehicle
    dP_dv: float
    dP_dv_autodiff: float
    speed_step_mph: float


def limit_speed_gradient(
    vehicle: Vehicle,
    terrain: Terrain | Road,
    speed_mph: float,
    *,
    metric: str = "absorbed_power_cont_w",
    metric_fn: Callable[[Trajectory], dict] = continuous_power_metrics,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float = DEFAULT_DT,
    speed_derivative: str = "secant",
    speed_step: float = 2e-3,
    n_steps: int | None = None,
) -> LimitGradient:
    """Gradient of the limiting speed by the implicit function theorem.

    At the limiting speed ``v*`` the metric ``P(p, v*) = limit``, so
    ``dv*/dp = -(dP/dp) / (dP/dv)``.  ``dP/dp`` (every array leaf of the vehicle at
    once) is one reverse-mode pass through :func:`ridejax.integrate.simulate`
    (checkpointed scan) at ``v*``.  Use a smoothed model (default
    :data:`~ridejax.dynamics.DEFAULT_SMOOTHING`) and a metric continuous in speed
    (default :func:`absorbed_power_continuous_w`).

    ``dP/dv`` is by default a central secant over ``v* (1 +/- speed_step)``, not reverse
    mode: the road is a piecewise-linear table, so the profile's rate under a wheel is
    piecewise constant along the road and, at each fixed sample time, jumps as the
    speed moves a wheel across a table point.  Reverse mode differentiates between
    those jumps and misses their sum, the road-curvature term ``v t z''(s)`` of the
    rate's speed derivative, which the tire damper passes on (on a 3 in random profile
    at 10.7 mph: 2.06 W/mph by reverse mode against 0.77 W/mph by secants of 0.01 to
    0.05 mph; with the tire damping set to zero the two come within 8 %).  Vehicle
    parameters move no wheel along the road, so ``dP/dp`` has no such term (reverse
    mode agrees with finite differences to 1e-3).  ``speed_derivative="autodiff"``
    uses the reverse-mode slope anyway.  The tire diameter's entry is zero: bridging
    is eager preprocessing, outside the gradient.

    Args:
        vehicle: the vehicle (its array leaves are the design parameters p).
        terrain: the terrain (or its Road).
        speed_mph: the limiting speed ``v*``, mph (e.g. from :func:`solve_limit_speed`).
        metric, metric_fn, smoothing, dt: as :func:`solve_limit_speed`.
        speed_derivative: ``"secant"`` (default) or ``"autodiff"``.
        speed_step: relative half-width of the secant (default 0.2 %: wide enough to
            average the rate jumps, whose effect on a secant is below 1 % from 0.1 % to
            0.5 % of the speed on the test profiles, narrow enough that the secant's own
            curvature error is ~1e-4).  On short rough courses (60-80 ft) the secant
            still moves by about 2 % (standard deviation) as its centre slides by up to
            0.04 % of the speed, and ``dP/dp`` is no better taken as the mean over its
            two ends than at ``v*``: see :mod:`ridejax.surface_gradient`.
        n_steps: samples (static); default a run at ``v* (1 - speed_step)``.  Give the
            ``n_steps`` of the :func:`solve_limit_speed` call to reuse its kernel.

    Returns:
        A :class:`LimitGradient`.
    """
    road = terrain if isinstance(terrain, Road) else make_road(vehicle, terrain)
    v = float(speed_mph) * MPH
    if speed_derivative not in ("secant", "autodiff"):
        raise ValueError(f"speed_derivative must be 'secant' or 'autodiff', "
                         f"not {speed_derivative!r}")
    if n_steps is None:
        n_steps = steps_for(vehicle, road, v * (1.0 - speed_step), dt)

    def value(veh, speed):
        traj = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing,
                        checkpoint=True, save="driver")
        return metric_fn(traj)[metric]

    g_veh, g_v = eqx.filter_jit(eqx.filter_grad(lambda args: value(*args)))(
        (vehicle, jnp.asarray(v)))
    dp_dv_ad = float(g_v) * MPH  # per mph
    if speed_derivative == "secant":
        # Through the batched kernel: the same one solve_limit_speed compiled, when the
        # statics (n_steps, metric, smoothing) agree.
        plan = Plan(vehicle, [road], min_speed_mph=float(speed_mph) * (1.0 - speed_step),
                    dt=dt, smoothing=smoothing, metric_fn=metric_fn, n_steps=n_steps,
                    max_batch=1)
        step_mph = float(speed_mph) * speed_step
        lo, hi = plan.evaluate([0, 0], np.array([v - step_mph * MPH, v + step_mph * MPH]))[
            metric]
        dp_dv = (hi - lo) / (2.0 * step_mph)
    else:
        step_mph, dp_dv = 0.0, dp_dv_ad
    if not (math.isfinite(dp_dv) and dp_dv != 0.0):
        raise InputError("a crossing where the metric changes with speed",
                         field="speed_mph", value=speed_mph)
    dv_dp = jax.tree.map(lambda g: -g / dp_dv, g_veh)
    return LimitGradient(speed_mph=float(speed_mph), dv_dp=dv_dp, dP_dp=g_veh, dP_dv=dp_dv,
                         dP_dv_autodiff=dp_dv_ad, speed_step_mph=step_mph)
