"""Tune for speed: maximise the 6 W speed over courses, keep the 2.5 g obstacle speeds.

What a mobility program asks of a suspension is speed (TR 12413's two ride limits): how
fast the driver can go across country before the absorbed power reaches 6 W, and over
a discrete obstacle before the peak reaches 2.5 g.  :func:`tune_for_speed` states it as

    maximise    S(v_1(p), ..., v_R(p))                   (mph)
    subject to  u_j(p) >= floor_j,  j = 1..H             (mph)
                the box, knot order and force monotonicity of :func:`ridejax.tune.default_bounds`,
                and its static ride-height and jounce-travel limits (``bounds.static``)

with ``v_i`` the 6 W speed of course ``i`` and ``u_j`` the 2.5 g speed over a
semicircular obstacle of height ``h_j`` (:func:`ridejax.speed_limit.obstacle_terrain`),
``p`` the design variables (default: the damper breakpoints), and ``S`` the mean
(default) or a smooth minimum (``statistic="min"``: ``-T log(sum_i exp(-v_i / T))``, the
log-sum-exp soft minimum at ``T = softmin_mph``, between ``min v - T ln R`` and
``min v``; one smooth function for both methods, rather than IPOPT's epigraph variable,
so that the projected optax path can use it too).  ``floor_j`` defaults to the
starting design's ``u_j`` (the tune may not make any obstacle slower), or is given.

One evaluation per iterate, batched.  Both surfaces are solved on the smoothed model
(:func:`ridejax.speed_limit.speed_limit_surface`, :func:`~ridejax.speed_limit.obstacle_surface`:
one compiled kernel per surface, refined by the Illinois method to ``xtol_mph``), then
every crossing, courses and obstacles alike, goes through one vmapped reverse pass and
one vmapped secant (:mod:`ridejax.surface_gradient`: the implicit-function rule
``dv*/dp = -(dF/dp)/(dF/dv)``, ``F`` the continuous absorbed power for a course and the
true sampled peak for an obstacle, whose derivative is the argmax sample's).  The
kernels are sized from each crossing's grid bracket, so they compile once and are
reused while the crossings stay in their brackets.  Each solved speed is then polished by
one Newton step on ``F`` from the values the same kernels return
(``v - (F(v) - limit) / (dF/dv)``): the surface's root is that of the plain mean, the
gradient's that of the continuous form, and the polish makes value and gradient belong
to one function (it moves a speed by up to a few hundredths of a mph: 0.02 mph, 3e-4
relative, measured on a 61-ft course at 71 mph).

Constraints, by method.  ``method="ipopt"``: the obstacle speeds are nonlinear
constraints with their implicit-function Jacobian, at ``floor + margin_mph`` (IPOPT
meets a constraint only to its tolerance, 1e-4 absolute), and a recorded iterate that
breaks one is replaced by the previous row.  ``method="optax"`` (default): projected
Adam on the objective, then a feasibility-restoring step: a candidate whose obstacle
speeds fall below a floor is moved by the least-norm linearised correction (in
typical-change units, from the candidate's own Jacobian) onto ``floor + margin_mph``,
projected on the box and chains again, and re-solved; if it is still infeasible, the
step is halved towards the previous (feasible) iterate up to ``backtracks`` times, and
otherwise the previous iterate is kept.  Every row of the history is feasible on the
model the tune uses.  A candidate on which a course's 6 W speed leaves the speed range
(not reached below the top speed, or reached below the lowest) is treated the same way:
the range bounds what the tune can claim, so give one with room above the start.

The speeds are those of the smoothed model the gradients need; the file the tune
writes holds exact curves, and ``ridejax tune --maximize limit-speed`` reports the
limit speeds of that file re-solved on the exact curves (the model ``ridejax surface``
uses).  The exact reference path (:mod:`ridejax.reference`) checks the tuned file on
held-out courses in ``tests/test_tune_speed.py`` and in the README.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax.numpy as jnp
import numpy as np

from .bounds import Bounds, start_design
from .design import DesignSpace, check_vehicle
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .runset import SPEED_OBJECTIVES
from .speed_limit import (
    BELOW_LOWEST,
    NOT_REACHED,
    PEAK_LIMIT_G,
    POWER_LIMIT_W,
    REACHED,
    obstacle_surface,
    obstacle_terrain,
    speed_limit_surface,
)
from .surface_gradient import DEFAULT_SPEED_STEP, crossings_of, implicit_rule
from .terrain import Terrain
from .tune import tune_optax
from .tune_ipopt import tune_ipopt
from .tune_result import TuneResult
from .vehicle import Vehicle

__all__ = ["STATISTICS", "DEFAULT_SOFTMIN_MPH", "DEFAULT_MARGIN_MPH", "SpeedTuneResult",
           "tune_for_speed"]

STATISTICS = ("mean", "min")
"""What :func:`tune_for_speed` maximises over the courses' 6 W speeds."""

DEFAULT_SOFTMIN_MPH = 0.5
"""Temperature of the smooth minimum (``statistic="min"``), mph."""

DEFAULT_MARGIN_MPH = 0.01
"""What a restoring step (optax) or IPOPT aims above an obstacle floor, mph."""


@dataclasses.dataclass(frozen=True)
class _Evaluation:
    """The limit speeds of one design on the tune's model, and their gradients.

    ``course_mph`` ``(R,)`` (NaN where not reached), ``d_course`` ``(R, n)``;
    ``obstacle_mph`` ``(H,)`` (the top of the range where not reached, the bottom where
    reached below it, NaN if not determined), ``d_obstacle`` ``(H, n)`` (zero rows where
    not reached); statuses per row.
    """

    course_mph: np.ndarray
    d_course: np.ndarray
    course_status: tuple[str, ...]
    obstacle_mph: np.ndarray
    d_obstacle: np.ndarray
    obstacle_status: tuple[str, ...]

    @property
    def courses_ok(self) -> bool:
        return all(s == REACHED for s in self.course_status) and bool(
            np.all(np.isfinite(self.course_mph)))


class _Problem:
    """The tune's limit speeds as functions of the design vector, cached per design."""

    def __init__(self, vehicle, space, courses, speeds_mph, heights_in, obstacle_speeds_mph,
                 *, smoothing, dt, xtol_mph, speed_step, limit_w, limit_g):
        self.vehicle, self.space = vehicle, space
        self.courses, self.heights = list(courses), list(heights_in)
        self.obstacles = [obstacle_terrain(h) for h in self.heights]
        self.speeds = np.asarray(speeds_mph, float)
        self.obstacle_speeds = np.asarray(obstacle_speeds_mph, float)
        self.smoothing, self.dt, self.xtol = smoothing, dt, xtol_mph
        self.speed_step, self.limit_w, self.limit_g = speed_step, limit_w, limit_g
        self.evaluations = 0
        self._cache: dict[bytes, _Evaluation] = {}

    def __call__(self, p, *, validate: bool = False) -> _Evaluation:
        p = np.asarray(p, float)
        key = p.tobytes()
        if key not in self._cache:
            self._cache[key] = self._evaluate(p, validate)
        return self._cache[key]

    def _evaluate(self, p, validate: bool) -> _Evaluation:
        veh = self.space.apply(self.vehicle, jnp.asarray(p))
        kw = dict(smoothing=self.smoothing, dt=self.dt, xtol_mph=self.xtol, validate=validate)
        surf = speed_limit_surface(veh, self.courses, self.speeds, limit_w=self.limit_w, **kw)
        if self.dt is None:  # chosen once (validated), then held: one kernel throughout
            self.dt = float(surf.grid.dt)
        c_status, c_speed, c_rows, c_cross = crossings_of(surf, veh, self.courses, False)
        rows, o_status, o_rows = list(c_cross), [], []
        if self.heights:
            obs = obstacle_surface(veh, self.heights, self.obstacle_speeds,
                                   limit_g=self.limit_g, **kw)
            o_status, o_speed, o_rows, o_cross = crossings_of(obs, veh, self.obstacles, True)
            rows += o_cross
        n = self.space.size
        course = np.full(len(self.courses), np.nan)
        d_course = np.full((len(self.courses), n), np.nan)
        obstacle = np.full(len(self.heights), np.nan)
        d_obstacle = np.zeros((len(self.heights), n))
        for j, st in enumerate(o_status):
            if st == NOT_REACHED:
                obstacle[j] = self.obstacle_speeds[-1]  # a lower bound: the constraint holds
            elif st == BELOW_LOWEST:
                obstacle[j] = self.obstacle_speeds[0]  # an upper bound
        if rows:
            f, g, slope = implicit_rule(veh, self.space, rows, dt=self.dt,
                                        smoothing=self.smoothing, speed_step=self.speed_step,
                                        stable_steps=True)
            v = np.array([r.speed_mph for r in rows])
            limit = np.array([self.limit_g if r.peak else self.limit_w for r in rows])
            v = v - (f - limit) / slope  # one Newton step on F (see the module notes)
            dv = -g / slope[:, None]
            k = len(c_rows)
            course[c_rows], d_course[c_rows] = v[:k], dv[:k]
            obstacle[o_rows], d_obstacle[o_rows] = v[k:], dv[k:]
        self.evaluations += 1
        return _Evaluation(course, d_course, tuple(c_status), obstacle, d_obstacle,
                           tuple(o_status))


def _statistic(v, dv, statistic: str, softmin_mph: float):
    """``S(v)`` (mph) and its gradient ``(n,)`` from the courses' speeds and gradients."""
    if statistic == "mean":
        return float(np.mean(v)), np.mean(dv, axis=0)
    t = float(softmin_mph)
    u = -v / t
    m = float(np.max(u))
    w = np.exp(u - m)
    s = -t * (m + math.log(float(np.sum(w))))
    return s, (w / np.sum(w)) @ dv


@dataclasses.dataclass
class SpeedTuneResult:
    """What :func:`tune_for_speed` returns (speeds on the tune's smoothed model, mph).

    Attributes:
        tune: the :class:`~ridejax.tune.TuneResult` (tuned ``vehicle``, ``initial``,
            ``space``, ``bounds``, ``history`` of minus the statistic, ``method``).
        courses: the courses' names; ``speeds_mph`` the range searched for 6 W.
        course_mph_before, course_mph_after: ``(R,)`` 6 W speeds, mph.
        heights_in: ``(H,)`` obstacle heights, in; ``obstacle_speeds_mph`` the range
            searched for 2.5 g.
        obstacle_mph_before, obstacle_mph_after: ``(H,)`` 2.5 g speeds, mph (for an
            obstacle that stays below 2.5 g over the range: the range's top speed).
        obstacle_floor_mph: ``(H,)`` the constraints, mph.
        obstacle_status_after: per obstacle, the tuned design's status.
        statistic, softmin_mph: what was maximised.
        history_course_mph, history_obstacle_mph: ``(K + 1, R)``, ``(K + 1, H)``: the
            speeds at every row of ``tune.history``.
        evaluations: designs solved (iterates, restoring steps and line searches).
        smoothing, dt: the model of these speeds.
    """

    tune: TuneResult
    courses: list[str]
    speeds_mph: np.ndarray
    course_mph_before: np.ndarray
    course_mph_after: np.ndarray
    heights_in: np.ndarray
    obstacle_speeds_mph: np.ndarray
    obstacle_mph_before: np.ndarray
    obstacle_mph_after: np.ndarray
    obstacle_floor_mph: np.ndarray
    obstacle_status_after: list[str]
    statistic: str
    softmin_mph: float
    history_course_mph: np.ndarray
    history_obstacle_mph: np.ndarray
    evaluations: int
    smoothing: Smoothing
    dt: float

    @property
    def vehicle(self) -> Vehicle:
        """The tuned vehicle."""
        return self.tune.vehicle

    @property
    def objective_before(self) -> float:
        """The statistic of the starting design's 6 W speeds, mph."""
        return -float(self.tune.history.objective[0])

    @property
    def objective_after(self) -> float:
        """The statistic of the tuned design's 6 W speeds, mph."""
        return -float(self.tune.history.objective[-1])

    def table(self) -> str:
        """BEFORE / AFTER limit speeds, mph."""
        return speed_table(self.courses, self.course_mph_before, self.course_mph_after,
                           self.heights_in, self.obstacle_mph_before,
                           self.obstacle_mph_after, self.obstacle_floor_mph)

    def to_json(self) -> dict:
        def nums(a):
            return [float(x) if math.isfinite(float(x)) else None for x in a]

        return {
            "statistic": self.statistic, "softmin_mph": self.softmin_mph,
            "objective_before_mph": self.objective_before,
            "objective_after_mph": self.objective_after,
            "speeds_mph": nums(self.speeds_mph),
            "obstacle_speeds_mph": nums(self.obstacle_speeds_mph),
            "courses": [{"name": n, "limit_speed_mph_before": b, "limit_speed_mph_after": a}
                        for n, b, a in zip(self.courses, nums(self.course_mph_before),
                                           nums(self.course_mph_after), strict=True)],
            "obstacles": [{"height_in": h, "limit_speed_mph_before": b,
                           "limit_speed_mph_after": a, "floor_mph": f, "status_after": s}
                          for h, b, a, f, s in zip(nums(self.heights_in),
                                                   nums(self.obstacle_mph_before),
                                                   nums(self.obstacle_mph_after),
                                                   nums(self.obstacle_floor_mph),
                                                   self.obstacle_status_after, strict=True)],
            "method": self.tune.method, "message": self.tune.message,
            "evaluations": self.evaluations,
            "smoothing": dataclasses.asdict(self.smoothing), "dt_s": self.dt,
        }


def speed_table(courses, before, after, heights, o_before, o_after, floor) -> str:
    def f(x):
        return f"{x:10.2f}" if math.isfinite(float(x)) else f"{'-':>10}"

    lines = [f"{'6 W SPEED':<34} {'BEFORE':>10} {'AFTER':>10} {'CHANGE':>10}   (MPH)"]
    for n, b, a in zip(courses, before, after, strict=True):
        lines.append(f"  {n:<32} {f(b)} {f(a)} {f(a - b)}")
    lines.append(f"  {'mean':<32} {f(np.mean(before))} {f(np.mean(after))} "
                 f"{f(np.mean(after) - np.mean(before))}")
    if len(heights):
        lines.append(f"{'2.5 G SPEED':<34} {'BEFORE':>10} {'AFTER':>10} {'FLOOR':>10}   (MPH)")
        for h, b, a, fl in zip(heights, o_before, o_after, floor, strict=True):
            lines.append(f"  {f'{h:g} in semicircle':<32} {f(b)} {f(a)} {f(fl)}")
    return "\n".join(lines)


def _check_range(speeds_mph, field: str) -> np.ndarray:
    v = np.atleast_1d(np.asarray(speeds_mph, float))
    if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)) or np.any(v <= 0) or np.any(
            np.diff(v) <= 0):
        raise InputError("at least two increasing positive speeds (mph)", field=field,
                         value=speeds_mph)
    return v


def tune_for_speed(
    vehicle: Vehicle,
    terrains: Sequence[Terrain],
    obstacle_heights_in: Sequence[float] = (),
    speeds_mph=None,
    *,
    obstacle_speeds_mph=None,
    space: DesignSpace | None = None,
    statistic: str = "mean",
    softmin_mph: float = DEFAULT_SOFTMIN_MPH,
    min_obstacle_mph=None,
    margin_mph: float = DEFAULT_MARGIN_MPH,
    bounds: Bounds | None = None,
    method: str = "optax",
    optimizer=None,
    learning_rate: float = 0.1,
    steps: int = 10,
    backtracks: int = 3,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float | None = None,
    xtol_mph: float = 1e-4,
    speed_step: float = DEFAULT_SPEED_STEP,
    limit_w: float = POWER_LIMIT_W,
    limit_g: float = PEAK_LIMIT_G,
    progress: bool = True,
    callback: Callable | None = None,
) -> SpeedTuneResult:
    """Maximise the mean (or smooth minimum) 6 W speed over courses, keeping the 2.5 g
    speed over each obstacle height at or above a floor (see the module notes).

    Args:
        vehicle: the starting design.
        terrains: the courses (raw terrains) whose 6 W speeds are maximised.
        obstacle_heights_in: semicircular obstacle heights, in, whose 2.5 g speeds are
            constrained (empty: no obstacle constraint).
        speeds_mph: increasing grid speeds for the 6 W search, mph (default 4 to 80 by
            4); every course must reach 6 W inside it at the start.
        obstacle_speeds_mph: increasing grid speeds for the 2.5 g search, mph (default
            2 to 40 by 2).
        space: the design variables (default: the damper breakpoints,
            ``DesignSpace.of(vehicle, vary=("damper",))``).
        statistic: ``"mean"`` or ``"min"`` (the smooth minimum at ``softmin_mph``).
        softmin_mph: the smooth minimum's temperature, mph.
        min_obstacle_mph: the floors, mph: one number for every obstacle, one per
            obstacle, or None for the starting design's own 2.5 g speeds.
        margin_mph: what a restoring step or IPOPT aims above a floor, mph.
        bounds: the bounds (default :func:`ridejax.tune.default_bounds`; its ``static``
            limits on ride height and jounce travel hold at every iterate).
        method: ``"optax"`` (projected Adam with feasibility restoration) or ``"ipopt"``.
        optimizer: an optax transformation on the typical-change variables (default
            ``optax.adam(learning_rate)``).
        learning_rate: the default optimizer's step, typical changes.
        steps: optimizer steps (optax) or IPOPT's iteration limit.
        backtracks: optax: halvings of a step that stays infeasible after restoration.
        smoothing: the model (smoothed curves: the derivatives need them).
        dt: step, s (None: chosen as ``ride`` does, once, then held).
        xtol_mph: refinement tolerance of the limit speeds, mph.
        speed_step: relative half-width of the speed secant (implicit-function rule).
        limit_w, limit_g: the limits, W and g (TR 12413: 6 W, 2.5 g).
        progress: a progress line on stderr.
        callback: ``callback(k, p, f)`` after each iterate (eager).

    Returns:
        A :class:`SpeedTuneResult`.

    Raises:
        InputError: bad settings (naming the argument), a course that does not reach
            6 W inside ``speeds_mph`` or an obstacle whose 2.5 g speed is not inside
            ``obstacle_speeds_mph`` at the start (widen the range), a starting design
            below its floors, or a vehicle the model refuses.
    """
    import optax

    check_vehicle(vehicle, "starting vehicle")
    terrains = list(terrains)
    if not terrains:
        raise InputError("at least one course", field="terrain")
    heights = [float(h) for h in obstacle_heights_in]
    for h in heights:
        if not (math.isfinite(h) and 0 < h <= 120):
            raise InputError("obstacle heights > 0 and <= 120 (inches)",
                             field="obstacle_heights_in", value=h)
    if statistic not in STATISTICS:
        raise InputError(f"one of {', '.join(STATISTICS)}", field="statistic", value=statistic)
    if not (math.isfinite(softmin_mph) and softmin_mph > 0):
        raise InputError("a positive temperature (mph)", field="softmin_mph", value=softmin_mph)
    if not (math.isfinite(margin_mph) and margin_mph >= 0):
        raise InputError("a margin >= 0 (mph)", field="margin_mph", value=margin_mph)
    if method not in ("optax", "ipopt"):
        raise InputError("'optax' or 'ipopt'", field="method", value=method)
    if int(steps) != steps or steps < 1:
        raise InputError("at least one step (a whole number)", field="steps", value=steps)
    speeds = _check_range(np.arange(4.0, 80.5, 4.0) if speeds_mph is None else speeds_mph,
                          "speeds_mph")
    o_speeds = _check_range(np.arange(2.0, 40.5, 2.0) if obstacle_speeds_mph is None
                            else obstacle_speeds_mph, "obstacle_speeds_mph")
    space = space if space is not None else DesignSpace.of(vehicle, vary=("damper",))
    bounds, p0, typ = start_design(vehicle, space, bounds)

    prob = _Problem(vehicle, space, terrains, speeds, heights, o_speeds, smoothing=smoothing,
                    dt=dt, xtol_mph=xtol_mph, speed_step=speed_step, limit_w=limit_w,
                    limit_g=limit_g)
    e0 = prob(p0, validate=True)
    for t, st in zip(prob.courses, e0.course_status, strict=True):
        name = t.name or t.label or "?"
        if st != REACHED:
            raise InputError(f"a course that reaches {limit_w:g} W inside the speed range "
                             f"{speeds[0]:g}-{speeds[-1]:g} mph at the start (it is {st}; "
                             "widen the range)", field=f"terrain {name}",
                             value=st)
    if min_obstacle_mph is None:
        for h, st in zip(heights, e0.obstacle_status, strict=True):
            if st != REACHED:
                raise InputError(f"an obstacle whose {limit_g:g} g speed lies inside the "
                                 f"obstacle speed range {o_speeds[0]:g}-{o_speeds[-1]:g} mph "
                                 f"at the start, to be its floor (it is {st}; widen the range "
                                 "or give the floor)", field=f"obstacle {h:g} in", value=st)
        floor = e0.obstacle_mph.copy()
    else:
        floor = np.broadcast_to(np.asarray(min_obstacle_mph, float), (len(heights),)).copy() \
            if np.ndim(min_obstacle_mph) == 0 or len(np.atleast_1d(min_obstacle_mph)) == len(
                heights) else None
        if floor is None or not np.all(np.isfinite(floor)) or np.any(floor <= 0):
            raise InputError(f"one positive floor (mph) or one per obstacle ({len(heights)})",
                             field="min_obstacle_mph", value=min_obstacle_mph)
        if np.any(e0.obstacle_mph < floor):
            j = int(np.flatnonzero(~(e0.obstacle_mph >= floor))[0])
            raise InputError(f"floors the starting design meets (its {limit_g:g} g speed over "
                             f"{heights[j]:g} in is {e0.obstacle_mph[j]:.3f} mph)",
                             field="min_obstacle_mph", value=float(floor[j]))

    def feasible(e: _Evaluation) -> bool:
        return e.courses_ok and bool(np.all(e.obstacle_mph >= floor))

    def vg_np(p):
        e = prob(p)
        if not e.courses_ok:
            return math.nan, np.full(space.size, math.nan)
        s, ds = _statistic(e.course_mph, e.d_course, statistic, softmin_mph)
        return -s, -ds

    name = f"limit_speed_{statistic}"
    info = {"name": name, "unit": "mph",
            "description": f"minus the {SPEED_OBJECTIVES[name]} over the courses, mph "
                           f"(the 2.5 g speed over each obstacle at or above its floor)"}
    if statistic == "min":
        info["softmin_mph"] = float(softmin_mph)

    if method == "ipopt":
        def c_fn(p):
            e = prob(p)
            return np.where(np.isfinite(e.obstacle_mph), e.obstacle_mph, -1e3)

        cons = None
        if heights:
            cons = (len(heights), c_fn, lambda p: prob(p).d_obstacle, floor + margin_mph,
                    lambda p: feasible(prob(p)))
        res = tune_ipopt(vehicle, space, bounds, vg_np, typ, p0, steps, name, "mph",
                         progress, callback, constraints=cons)
        res.objective_info = info
    else:
        def accept(p_prev, cand):
            if bounds.static.active:
                cand = bounds.restore(p_prev, cand)
            e = prob(cand)
            if feasible(e):
                return cand
            low = ~(e.obstacle_mph >= floor)
            if e.courses_ok and np.any(low) and np.all(np.isfinite(e.obstacle_mph)):
                # The least-norm linearised step (typical-change units) onto floor + margin.
                jz = e.d_obstacle[low] * typ[None, :]
                need = floor[low] + margin_mph - e.obstacle_mph[low]
                dz = jz.T @ np.linalg.lstsq(jz @ jz.T, need, rcond=None)[0]
                fixed = bounds.project(cand + typ * dz)
                if bounds.static.active:
                    fixed = bounds.restore(p_prev, fixed)
                if feasible(prob(fixed)):
                    return fixed
            t = 1.0
            for _ in range(int(backtracks)):
                t *= 0.5
                half = bounds.project(p_prev + t * (cand - p_prev))
                if bounds.static.active:
                    half = bounds.restore(p_prev, half)
                if feasible(prob(half)):
                    return half
            return p_prev

        opt = optimizer if optimizer is not None else optax.adam(learning_rate)
        res = tune_optax(vehicle, space, bounds, vg_np, typ, p0, int(steps), opt, name,
                         "mph", progress, callback, info, accept=accept)
    rows = [prob(p) for p in res.history.params]
    last = rows[-1]
    return SpeedTuneResult(
        tune=res, courses=[t.name or t.label or f"course {i + 1}"
                           for i, t in enumerate(terrains)],
        speeds_mph=speeds, course_mph_before=e0.course_mph.copy(),
        course_mph_after=last.course_mph.copy(), heights_in=np.asarray(heights, float),
        obstacle_speeds_mph=o_speeds, obstacle_mph_before=e0.obstacle_mph.copy(),
        obstacle_mph_after=last.obstacle_mph.copy(), obstacle_floor_mph=floor,
        obstacle_status_after=list(last.obstacle_status), statistic=statistic,
        softmin_mph=float(softmin_mph),
        history_course_mph=np.stack([r.course_mph for r in rows]),
        history_obstacle_mph=np.stack([r.obstacle_mph for r in rows]).reshape(
            len(rows), len(heights)),
        evaluations=prob.evaluations, smoothing=smoothing, dt=float(prob.dt))
