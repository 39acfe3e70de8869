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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import metrics
from .dynamics import DEFAULT_SMOOTHING, EXACT, Smoothing
from .errors import InputError, SimulationError
from .integrate import DEFAULT_DT, Road, Trajectory, make_road, simulate, steps_for
from .sweep import (
    DEFAULT_MEMORY_MB,
    Plan,
    SweepResult,
    check_speeds,
    grid_on_plan,
)
from .terrain import Terrain, semicircle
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


# -- surfaces ------------------------------------------------------------------------------


def _checked(vehicle: Vehicle, terrains: Sequence[Terrain], dt, validate: bool) -> float:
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


def _grid_surface(vehicle: Vehicle, terrains: list[Terrain], speeds_mph, *, metric: str,
                  limit: float, kind: str, desc: str, heights_in=None, refine: bool,
                  xtol_mph: float, dt, smoothing: Smoothing, chunk_size, memory_mb: float,
                  progress, devices, validate: bool, journal=None) -> LimitSurface:
    """Validate, plan one kernel for every run, and build the :class:`LimitSurface`."""
    speeds_mph = check_speeds(speeds_mph)
    dt = _checked(vehicle, terrains, dt, validate)
    plan = Plan(vehicle, terrains, min_speed_mph=float(speeds_mph.min()), dt=dt,
                smoothing=smoothing, chunk_size=chunk_size, memory_mb=memory_mb,
                max_batch=len(terrains) * speeds_mph.size, devices=devices,
                speeds_mph=speeds_mph)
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


def _journal(journal, name: str, fn: str):
    from .journal import as_grid_journal

    return as_grid_journal(journal, name, f"ridejax.speed_limit.{fn}")


def _peak_metric(lowpass: bool) -> str:
    return "peak_g_30hz" if lowpass else "peak_g"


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
                         metric=_peak_metric(lowpass), limit=limit_g, kind="obstacle",
                         desc="obstacles", heights_in=heights, refine=refine,
                         xtol_mph=xtol_mph, dt=dt, smoothing=smoothing,
                         chunk_size=chunk_size, memory_mb=memory_mb, progress=progress,
                         devices=devices, validate=validate,
                         journal=_journal(journal, "obstacle", "obstacle_surface"))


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
    dt = _checked(vehicle, [terrain], dt, validate)
    key = _peak_metric(lowpass)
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
