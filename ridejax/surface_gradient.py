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
to one model.  (The surface's root is that of the plain mean; the two forms differ by
less than one sample's share of the mean, ``P / n``, so the roots by up to
``(P / n) / (dP/dv)``: a few 1e-4 mph on a course of 10^4 samples, but measured 3.5e-3
mph on a 60 ft course at 11.4 mph and 1.4e-3 mph on an 80 ft one at 18.4 mph, 15 % and
4 % of the secant's half-width.)  The speed derivative is a secant because ``P(v)``
carries a fine staircase of jumps (wheels crossing road-table points at the sample
times): its slope between jumps (1.9 W/mph over 1e-3 mph on a 60 ft course) is not its
slope over a range of speeds (2.5 W/mph over 0.035 mph); ``dv*/dp`` is the derivative
at the secant's scale, ``v* (1 +/- speed_step)``, which is what a design change of a
typical size sees.

On a short rough course that scale is itself blurred, so the rule carries a sampling
spread of a few %.  Measured (2026-12-18) on the jeep by sliding the band's centre over
``v* (1 +/- 4e-4)`` (9 centres): the secant moves with a standard deviation of 1.9 %
(60 ft of 4 in RMS) and 2.4 % (80 ft of 3 in RMS), and ``dv*/dp`` of the front damper's
compression force and the rear spring force by 1.9-2.8 %, and 4.7 % for the rear spring
on the 80 ft course, whose ``dP/dp`` itself ranges over 0.78-1.12 of its value at
``v*`` inside the band.  Taking ``dP/dp`` as the mean over the secant's two ends
instead of at ``v*`` changes that little (4.7 % to 3.2 % for that spring, under 0.2
points elsewhere): the secant's two samples of the staircase dominate.  Re-solved
limits of perturbed vehicles carry the same kind of spread (their central difference
moves by up to 7.5 % between steps of h/2, h and 2h on the 80 ft course), which bounds
how closely the two can be made to agree there (``tests/test_surface_gradient.py``).
There the rear spring's power is rough in the parameter too, at a fixed speed: its
reverse-mode ``dP/dp`` at ``p + t h`` (``|t| <= 1``) ranges over 1.17-1.41e-3 W/lb, and
at the lower re-solved speed the power the step ``+h`` adds is 11 % more than ``h dP/dp``
there (at the upper 0.8 %; the damper's within 1.4 %).  That roughness is the time
step's, not the gradient's: RK4 does not resolve the rear tire's contact blends (and
less so the jounce stop's), crossed inside one 1 ms step; it falls 3.6x and 4.1x at
each halving of the step, and 4.9x at 4x the tires' contact width (numbers at
:data:`ridejax.dynamics.DEFAULT_SMOOTHING`).  Its ``dP/dp`` over the step also
rises by 25 % across the band, which shifts the re-solved speeds' band up by 0.004 mph
(12 % of its half-width) from the rule's, and the staircase's secant over the shifted
band is 5.6 % lower: with ``dP/dp`` at ``v*`` 1.7 % above the power added per unit
of step averaged over the two re-solved speeds, the course's -4 %.  At a step that
resolves those crossings, ``dt=2.5e-4`` for both the rule and the re-solves, the two
agree to 2 % on both test courses (3.2e-3 and 7.3e-3 on the 80 ft one;
``tests/test_surface_gradient.py``), so that is the default step of
:func:`limit_speed_gradients` (:data:`GRADIENT_DT`; ``dt=1e-3`` gives the 1 ms model's).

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

from . import objectives
from .design import DesignSpace
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import make_road, simulate, steps_for
from .speed_limit import (
    PEAK_LIMIT_G,
    POWER_LIMIT_W,
    REACHED,
    LimitSurface,
    absorbed_power_continuous_w,
    obstacle_surface,
    obstacle_terrain,
    speed_limit_surface,
)
from .sweep import stack_roads
from .terrain import Terrain
from .units import MPH
from .validate import choose_time_step
from .vehicle import Vehicle

__all__ = ["SurfaceGradient", "limit_speed_gradients", "obstacle_speed_gradients",
           "DEFAULT_SPEED_STEP", "GRADIENT_DT", "gradient_step"]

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
        limit_w: the limit, W (for ``metric="peak_g"``: g).  speeds_mph: the grid.
        smoothing: the model.
        speed_step: relative half-width of the ``dP/dv`` secant.
        metric: ``"absorbed_power_w"`` (:func:`limit_speed_gradients`: ``dP_dp`` in W per
            unit, ``dP_dv`` in W per mph) or ``"peak_g"``
            (:func:`obstacle_speed_gradients`: the true peak's, g per unit and g per mph).
        heights_in: ``(R,)`` obstacle heights, in (``metric="peak_g"``), else None.
        dt: the step, s, of the surface and of its gradient (the one given, or the one
            chosen as :func:`ridejax.run.ride` does).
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
    metric: str = "absorbed_power_w"
    heights_in: np.ndarray | None = None
    dt: float | None = None

    @property
    def effect_mph(self) -> np.ndarray:
        """``(R, n)``: ``dv_dp`` times a typical change of each variable, mph."""
        return self.dv_dp * self.typical_change[None, :]

    def to_json(self) -> dict:
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        peak = self.metric == "peak_g"
        slope_key, part_key = (("dP_dv_g_per_mph", "d_peak_g") if peak
                               else ("dP_dv_w_per_mph", "d_absorbed_power_w"))
        courses = []
        for i, name in enumerate(self.names):
            row = {"name": name, "label": self.labels[i], "status": self.status[i],
                   "limit_speed_mph": num(self.speed_mph[i])}
            if self.heights_in is not None:
                row["height_in"] = float(self.heights_in[i])
            if self.status[i] == REACHED and math.isfinite(float(self.speed_mph[i])):
                row[slope_key] = num(self.dP_dv[i])
                row["d_limit_speed_mph"] = {
                    v.name: {"unit": v.unit, "d_limit_speed_mph": num(self.dv_dp[i, j]),
                             part_key: num(self.dP_dp[i, j]),
                             "effect_mph": num(self.effect_mph[i, j])}
                    for j, v in enumerate(self.space.variables)}
            else:
                row["d_limit_speed_mph"] = None
            courses.append(row)
        what, sym, unit = (("the driver's true peak g", "A", "g") if peak
                           else ("the absorbed power", "P", "W"))
        return {
            "vehicle": self.vehicle_name, "metric": self.metric,
            ("limit_g" if peak else "limit_w"): self.limit_w,
            "speeds_mph": [float(v) for v in self.speeds_mph],
            "smoothing": dataclasses.asdict(self.smoothing),
            "dt_s": None if self.dt is None else float(self.dt),
            "derivative": f"d_limit_speed_mph: derivative of the course's limiting speed "
                          f"(where {what} reaches the limit) with respect to the "
                          f"parameter, mph per unit of the parameter (units as in the "
                          f"classic file), by the implicit-function rule "
                          f"-(d{sym}/dp)/(d{sym}/dv) at the solved speed; {part_key} is "
                          f"d{sym}/dp there ({unit} per unit); effect_mph = "
                          f"d_limit_speed_mph x the parameter's typical change",
            "typical_change": {v.name: float(t) for v, t in
                               zip(self.space.variables, self.typical_change, strict=True)},
            "courses": courses,
        }


GRADIENT_DT = 2.5e-4
"""The default step of :func:`limit_speed_gradients`, s (unless the vehicle's own,
:func:`ridejax.validate.choose_time_step`, is finer).

At 1 ms RK4 does not resolve the tires' contact blends crossed inside one step: the
absorbed power is rough in the design parameters below the scale of a typical change,
and the limit-speed derivative misses re-solved limits of perturbed vehicles by 2-7 %
on short courses (and the 1 ms derivatives differ from the 0.25 ms ones by up to 3 % on
the shipped 401-ft courses: RAND400 2.9 %, RAND500 0.7 %).  At 0.25 ms the two agree to
2 % (``tests/test_surface_gradient.py``).  Its cost is small beside compiling: the
command over the ten shipped courses took 19.0 s against 19.1 s at 1 ms (memory 733
against 656 MB).  Its limit speeds are that step's: within ~6e-3 mph of a 1 ms
surface's on the shipped courses (``ridejax surface --dt 0.00025`` prints the same)."""


def gradient_step(vehicle: Vehicle, dt=None):
    """The step, s, a surface gradient runs at: ``dt`` as given (the surface checks it,
    as :func:`ridejax.run.ride` does), or, for None, the finer of :data:`GRADIENT_DT`
    and the vehicle's own (:func:`ridejax.validate.choose_time_step`)."""
    return dt if dt is not None else min(choose_time_step(vehicle), GRADIENT_DT)


def _figure(veh, road, speed, peak, n_steps, dt, smoothing):
    """The figure a crossing is of: the driver's true peak g where ``peak`` (the 2.5 g
    limit; :func:`ridejax.objectives.peak_g`, its gradient the argmax sample's), else the
    absorbed power made continuous in the run length, W (the 6 W limit)."""
    traj = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing,
                    checkpoint=True, save="driver")
    return jnp.where(peak, objectives.peak_g(traj), absorbed_power_continuous_w(traj))


# Cached, so that repeated calls with the same space and shapes reuse the kernels.
@functools.lru_cache(maxsize=16)
def _grads_fn(space, n_steps, dt, smoothing):
    def one(p, vehicle, road, speed, peak):
        return _figure(space.apply(vehicle, p), road, speed, peak, n_steps, dt, smoothing)

    return jax.jit(jax.vmap(jax.value_and_grad(one), in_axes=(None, None, 0, 0, 0)))


@functools.lru_cache(maxsize=16)
def _values_fn(n_steps, dt, smoothing):
    return jax.jit(jax.vmap(lambda veh, road, speed, peak: _figure(
        veh, road, speed, peak, n_steps, dt, smoothing), in_axes=(None, 0, 0, 0)))


@dataclasses.dataclass(frozen=True)
class _Crossing:
    """One row of the implicit-function rule: a road, its solved speed (mph), the lower
    end of its grid bracket (mph), which figure (``peak``: 2.5 g, else 6 W) and its name."""

    road: object
    speed_mph: float
    bracket_lo_mph: float
    peak: bool
    name: str


def crossings_of(surf: LimitSurface, vehicle: Vehicle, terrains: Sequence[Terrain],
                 peak: bool) -> tuple[list, np.ndarray, list[int], list[_Crossing]]:
    """``(status, speed_mph (R,), rows reached, their crossings)`` of a surface."""
    cr = surf.crossings
    status = list(cr.status)
    speed = np.where([s == REACHED for s in status], np.asarray(cr.speed_mph, float), np.nan)
    rows = [i for i, s in enumerate(status) if s == REACHED and math.isfinite(speed[i])]
    out = [_Crossing(make_road(vehicle, terrains[i]), float(speed[i]),
                     float(cr.bracket_mph[i, 0]), peak, surf.grid.names[i]) for i in rows]
    return status, speed, rows, out


def implicit_rule(vehicle: Vehicle, space: DesignSpace, rows: Sequence[_Crossing], *,
                  dt: float, smoothing: Smoothing, speed_step: float,
                  stable_steps: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F (k,), dF/dp (k, n), dF/dv (k,) per mph)`` at every row's solved speed.

    Every row in one batch whatever its figure: one vmapped reverse pass
    (``value_and_grad``) at the solved speeds, one vmapped forward call at
    ``v* (1 +/- speed_step)`` for the secant.  The step count (static) is the slowest
    run's, at ``v* (1 - speed_step)``, or with ``stable_steps`` at the lower end of the
    crossing's grid bracket, which stays put while the crossing stays in its bracket.
    """
    v = np.array([r.speed_mph for r in rows])
    lo = np.array([r.bracket_lo_mph for r in rows]) if stable_steps else v
    roads = [r.road for r in rows]
    peak = jnp.asarray([r.peak for r in rows])
    n_steps = max(steps_for(vehicle, rd, s * (1.0 - speed_step) * MPH, dt)
                  for rd, s in zip(roads, np.minimum(lo, v), strict=True))
    f, g = _grads_fn(space, n_steps, dt, smoothing)(
        space.vector(vehicle), vehicle, stack_roads(roads), jnp.asarray(v * MPH), peak)
    vs = np.concatenate([v * (1.0 + speed_step), v * (1.0 - speed_step)])
    fs = np.asarray(_values_fn(n_steps, dt, smoothing)(
        vehicle, stack_roads(roads + roads), jnp.asarray(vs * MPH),
        jnp.concatenate([peak, peak])), float)
    k = len(rows)
    slope = (fs[:k] - fs[k:]) / (2.0 * speed_step * v)  # figure per mph
    for j, r in enumerate(rows):
        if not (math.isfinite(slope[j]) and slope[j] != 0.0):
            what = "peak g" if r.peak else "absorbed power"
            raise InputError(f"a crossing where the {what} changes with speed",
                             field=f"terrain {r.name}", value=float(v[j]))
    return np.asarray(f, float), np.asarray(g, float), slope


def _crossing_gradients(surf: LimitSurface, vehicle: Vehicle, terrains: Sequence[Terrain],
                        space: DesignSpace, peak: bool, *, smoothing: Smoothing,
                        speed_step: float, stable_steps: bool):
    """``(status, speed_mph, dv_dp, dF_dp, dF_dv)`` of a surface's crossings (NaN rows
    where there is none)."""
    status, speed, rows, crossings = crossings_of(surf, vehicle, terrains, peak)
    n = space.size
    dv_dp = np.full((len(terrains), n), np.nan)
    df_dp = np.full((len(terrains), n), np.nan)
    df_dv = np.full(len(terrains), np.nan)
    if rows:
        _, g, slope = implicit_rule(vehicle, space, crossings, dt=float(surf.grid.dt),
                                    smoothing=smoothing, speed_step=speed_step,
                                    stable_steps=stable_steps)
        df_dp[rows], df_dv[rows] = g, slope
        dv_dp[rows] = -g / slope[:, None]
    return status, speed, dv_dp, df_dp, df_dv


def _check_step(speed_step: float) -> None:
    if not 0 < speed_step < 0.1:
        raise InputError("a relative secant half-width between 0 and 0.1",
                         field="speed_step", value=speed_step)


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
    stable_steps: bool = False,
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
        dt: step, s, of the surface and of its gradient (None: :data:`GRADIENT_DT`,
            0.25 ms, which resolves the tires' contact events, or the vehicle's own
            step where that is finer: :func:`gradient_step`).
        speed_step: relative half-width of the ``dP/dv`` secant.
        xtol_mph: refinement tolerance of the limiting speeds, mph.
        progress: a progress bar for the surface's sweep.
        stable_steps: size the gradient's runs (a static step count) from each
            crossing's grid bracket (its lower grid speed) instead of the crossing
            itself: the same numbers (the extra samples are masked), and a sequence of
            calls whose crossings stay in their brackets (an optimizer's iterates,
            :func:`ridejax.speed_tune.tune_for_speed`) reuses one compiled kernel.

    Returns:
        A :class:`SurfaceGradient`.

    Raises:
        InputError: bad inputs (as :func:`~ridejax.speed_limit.speed_limit_surface`), or
            a course whose power does not change with speed at its crossing.
    """
    terrains = list(terrains)
    if not terrains:
        raise InputError("at least one course", field="terrain")
    _check_step(speed_step)
    if space is None:
        space = DesignSpace.of(vehicle, vary=("spring", "damper"))
    dt = gradient_step(vehicle, dt)
    surf = speed_limit_surface(vehicle, terrains, speeds_mph, limit_w=limit_w,
                               smoothing=smoothing, dt=dt, xtol_mph=xtol_mph,
                               progress=progress)
    status, speed, dv_dp, dp_dp, dp_dv = _crossing_gradients(
        surf, vehicle, terrains, space, False, smoothing=smoothing, speed_step=speed_step,
        stable_steps=stable_steps)
    return SurfaceGradient(
        vehicle_name=vehicle.name, names=list(surf.grid.names), labels=list(surf.grid.labels),
        status=status, speed_mph=speed, dv_dp=dv_dp, dP_dp=dp_dp, dP_dv=dp_dv, space=space,
        typical_change=space.typical_change(vehicle), limit_w=float(limit_w),
        speeds_mph=np.asarray(surf.grid.speeds_mph, float), smoothing=smoothing,
        speed_step=float(speed_step), dt=float(surf.grid.dt))


def obstacle_speed_gradients(
    vehicle: Vehicle,
    heights_in: Sequence[float],
    speeds_mph,
    *,
    limit_g: float = PEAK_LIMIT_G,
    space: DesignSpace | None = None,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float | None = None,
    speed_step: float = DEFAULT_SPEED_STEP,
    xtol_mph: float = 1e-4,
    progress=False,
    stable_steps: bool = False,
) -> SurfaceGradient:
    """Every obstacle's ``limit_g`` speed and its derivative w.r.t. every design variable.

    The same rule as :func:`limit_speed_gradients`, on the driver's true peak g over a
    semicircular obstacle of each height (:func:`ridejax.speed_limit.obstacle_surface`,
    raw peak): ``dv*/dp = -(dA/dp)/(dA/dv)`` at the solved speed ``v*``, ``A`` the peak of
    the sampled record (:func:`ridejax.objectives.peak_g`, whose derivative is that of
    ``|a_k|`` at the argmax sample: exact where that sample is unique, one-sided where
    another local peak is as high, see :func:`ridejax.objectives.peak_info`), ``dA/dp``
    by one vmapped reverse pass over the obstacles at their solved speeds and ``dA/dv``
    by a central secant over ``v* (1 +/- speed_step)``.  The rows' ``dP_dp`` / ``dP_dv``
    hold the peak's derivatives (g per unit, g per mph); ``metric`` says so.

    Args:
        vehicle: the vehicle.
        heights_in: obstacle heights, in (:func:`ridejax.speed_limit.obstacle_terrain`).
        speeds_mph: increasing grid speeds, mph (the range searched for the limit).
        limit_g: the peak limit, g (TR 12413: 2.5 g).
        space, smoothing, dt, speed_step, xtol_mph, progress, stable_steps: as
            :func:`limit_speed_gradients`.

    Returns:
        A :class:`SurfaceGradient` (``metric="peak_g"``, ``limit_w`` holding the limit in
        g), rows in the order of ``heights_in``.
    """
    heights = [float(h) for h in heights_in]
    if not heights:
        raise InputError("at least one obstacle height (inches)", field="heights_in")
    _check_step(speed_step)
    if space is None:
        space = DesignSpace.of(vehicle, vary=("spring", "damper"))
    surf = obstacle_surface(vehicle, heights, speeds_mph, limit_g=limit_g,
                            smoothing=smoothing, dt=dt, xtol_mph=xtol_mph, progress=progress)
    terrains = [obstacle_terrain(h) for h in heights]
    status, speed, dv_dp, da_dp, da_dv = _crossing_gradients(
        surf, vehicle, terrains, space, True, smoothing=smoothing, speed_step=speed_step,
        stable_steps=stable_steps)
    return SurfaceGradient(
        vehicle_name=vehicle.name, names=list(surf.grid.names), labels=list(surf.grid.labels),
        status=status, speed_mph=speed, dv_dp=dv_dp, dP_dp=da_dp, dP_dv=da_dv, space=space,
        typical_change=space.typical_change(vehicle), limit_w=float(limit_g),
        speeds_mph=np.asarray(surf.grid.speeds_mph, float), smoothing=smoothing,
        speed_step=float(speed_step), metric="peak_g", heights_in=np.asarray(heights),
        dt=float(surf.grid.dt))
