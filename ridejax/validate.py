"""Checks before and after a run: physical validation, the time step, divergence.

The card readers (:mod:`ridejax.cards`) check that a file is well formed; this module
checks that what it describes can be simulated honestly, and that a run did not go
wrong.  Everything here is eager (NumPy on concrete values) except :func:`run_status`,
which is pure JAX and vmaps over a batch of trajectories.

* :func:`validate_vehicle` -- masses, positions, tandems, every curve, the static
  equilibrium (can the springs and tires carry the weight?), the fastest linear mode.
  Errors are :class:`~ridejax.errors.InputError` naming the field (``WS``, ``L(2)``,
  ``wheel 1 tire spring``, ...); doubtful data gets a
  :class:`~ridejax.errors.ModelWarning`.
* :func:`validate_terrain` -- spacing, elevations, steps a wheel cannot climb, a
  profile shorter than the wheelbase (warning: it is extended level).
* :func:`fastest_mode`, :func:`choose_time_step` -- RK4's step against the fastest mode
  of the vehicle linearised at its static state, on its static curve segments and on
  the stiffest segment of every curve (the jounce stops).
* :func:`run_status` (vmappable), :func:`check_run`, :func:`failures` -- a run that
  diverged (non-finite, beyond ``MAX_ACCEL_G`` or ``MAX_DISPLACEMENT_FT``), which run of
  a batch and when; :func:`check_run` raises :class:`~ridejax.errors.SimulationError`.

:func:`ridejax.run.ride` calls all of them; other entry points (sweeps, tuning, the
analyzer's data check) call :func:`validate_vehicle`, :func:`validate_terrain` and
:func:`choose_time_step` on their concrete inputs before batching, and
:func:`run_status` inside or after their ``vmap``.

The checks live in four modules, whose public names this one also holds:
:mod:`ridejax.validate` itself (the vehicle, the time step, the run's size),
:mod:`ridejax.linear_modes` (the linearised vehicle's fastest and unstable modes),
:mod:`ridejax.terrain_checks` (:func:`validate_terrain`) and :mod:`ridejax.run_checks`
(:func:`run_status`, :func:`check_run`, :func:`failures`).
"""

from __future__ import annotations

import contextlib
import math
from typing import NamedTuple

import jax
import numpy as np

from . import _ahead, _aot
from .curves import PiecewiseLinear, force_scale, host_slope_at, host_slopes, host_value
from .dynamics import host_float, n_dof
from .equilibrium import precompile_static, solve_static
from .errors import InputError, warn
from .integrate import DEFAULT_DT
from .linear_modes import (
    ModeInfo,
    fastest_of,
    linearised,
    precompile_linearised,
    unstable_mode,
)
from .run_checks import (
    ACCELERATION,
    ANGLE,
    DISPLACEMENT,
    MAX_ACCEL_G,
    MAX_DISPLACEMENT_FT,
    NONFINITE,
    OK,
    RunStatus,
    check_run,
    describe_failure,
    failures,
    run_status,
    sample_code,
)
from .terrain_checks import (
    MAX_DROP_FT,
    MAX_ELEVATION_FT,
    MAX_ROAD_POINTS,
    MAX_TERRAIN_FT,
    validate_terrain,
)
from .units import INCH
from .vehicle import Vehicle, physics_only

__all__ = [
    "OK",
    "NONFINITE",
    "ACCELERATION",
    "DISPLACEMENT",
    "ANGLE",
    "sample_code",
    "STEP_MARGIN",
    "RK4_LIMIT",
    "MIN_DT",
    "MAX_ACCEL_G",
    "MAX_DISPLACEMENT_FT",
    "MAX_ELEVATION_FT",
    "MAX_DROP_FT",
    "MAX_EXTENT_FT",
    "MAX_TERRAIN_FT",
    "MAX_ROAD_POINTS",
    "MAX_RUN_BYTES",
    "ModeInfo",
    "VehicleCheck",
    "RunStatus",
    "physics_only",
    "validate_vehicle",
    "validate_terrain",
    "fastest_mode",
    "choose_time_step",
    "as_step",
    "check_run_size",
    "run_status",
    "check_run",
    "failures",
    "describe_failure",
]

STEP_MARGIN = 1.0
"""Largest ``|lambda| dt`` accepted: RK4's phase error there is ~0.3 % per cycle."""

RK4_LIMIT = 2.83
"""RK4's stability limit on the imaginary axis, ``|lambda| dt = 2 sqrt(2)``."""

MIN_DT = DEFAULT_DT / 128
"""Smallest step chosen automatically, s (7.8 us): a faster mode (above ~20 kHz) in a
ride model is a data error (a unit slip in a mass or a rate), not physics."""

MAX_EXTENT_FT = 100.0
"""Positions on the vehicle (wheels, driver, sprocket, hitch) and the wheel diameter
beyond 100 ft from the CG are refused: no ground vehicle is that large."""

MAX_POINT_RATE = 1e10
"""Largest hitch or sprocket spring rate (lb/ft) or hitch damping (lb-s/ft) accepted:
8e8 lb/in, far past any real one.  Above it the fastest mode is so fast that its
eigenvector is rounding noise and would blame an innocent mass: the rate is named."""

MAX_RUN_BYTES = 2 * 1024**3
"""A run whose time histories would take more memory than this (2 GiB) is refused."""


# -- helpers ---------------------------------------------------------------------------


def _concrete(vehicle: Vehicle, file) -> None:
    try:
        leaves = [np.asarray(leaf, dtype=float) for leaf in jax.tree.leaves(vehicle)]
    except Exception:
        raise InputError("a concrete vehicle (validate it outside jit, vmap and grad)",
                         file=file, field="vehicle") from None
    if any(a.ndim > 1 for a in leaves) or np.ndim(leaves[0]) or np.ndim(vehicle.sprung_weight):
        raise InputError("one vehicle, not a batch (validate each member before stacking)",
                         file=file, field="vehicle")


def _curves(vehicle: Vehicle):
    """``(wheel index, kind, label, curve, one_way)`` for every curve of the vehicle."""
    out = []
    for i, w in enumerate(vehicle.wheels):
        out.append((i, "spring", f"wheel {i + 1} spring", w.spring, False))
        if w.damper is not None:
            out.append((i, "damper", f"wheel {i + 1} damper", w.damper.curve,
                        not w.damper.two_way))
        out.append((i, "tire_spring", f"wheel {i + 1} tire spring", w.tire_spring, False))
        out.append((i, "tire_damper", f"wheel {i + 1} tire damper", w.tire_damper, False))
    return out


class VehicleCheck(NamedTuple):
    """What :func:`validate_vehicle` found (the vehicle passed).

    Attributes:
        static_q: ``(ndof,)`` static positions on level ground at 0 (ft, rad).
        static_residual_lb: largest generalized force the static solve left, lb.
        static_deflection_ft: ``(N,)`` static suspension deflections, ft, jounce +.
        static_tire_deflection_ft: ``(N,)`` static tire deflections, ft.
        modes: the fastest mode at static and on the stiffest segments.
        fastest: the faster of the two (what limits the step).
        warnings: the messages of the ModelWarnings issued.
    """

    static_q: np.ndarray
    static_residual_lb: float
    static_deflection_ft: np.ndarray
    static_tire_deflection_ft: np.ndarray
    modes: tuple[ModeInfo, ModeInfo]
    fastest: ModeInfo
    warnings: tuple[str, ...]


# -- vehicle ---------------------------------------------------------------------------


def validate_vehicle(vehicle: Vehicle, *, file: str | None = None,
                     margin: float = STEP_MARGIN) -> VehicleCheck:
    """Check that a vehicle can be simulated honestly; raise or warn naming the field.

    Errors (:class:`~ridejax.errors.InputError`, field in brackets): a non-finite value
    (its field); a position or the wheel diameter beyond :data:`MAX_EXTENT_FT` (its
    field); non-positive sprung weight, pitch inertia or wheel weight (``WS``, ``J``,
    ``MW(i)``); wheels not strictly front to rear (``L(i)``); no wheel ahead of or
    behind the CG, or one wheel only (``NCG``, ``N``); a tandem with non-positive inertia
    or arm, or its pivot not between its two wheels (``TNDJ(k)``, ``LWB(k)``,
    ``LK(k)``); curve breakpoints not increasing, or a segment count that disagrees with
    them (``wheel i spring`` ...); a tire spring with force at zero deflection or
    negative force at any deflection >= 0; a damper (suspension or tire) that is not
    dissipative (force at zero rate, or a force of the wrong sign at any rate); a spring
    whose force falls in jounce (last slope < 0), or that cannot carry the static load
    (no static equilibrium, static deflection far past its jounce stop, or a falling
    force at the static point); a static suspension or tire deflection beyond
    :data:`MAX_DISPLACEMENT_FT` (the run could not start from it); an unstable static
    equilibrium; a tire spring that cannot carry its load; a negative DIAM; a sprocket
    with non-positive clearance or negative rate (``SPRCL``, ``SPRK``); a hitch with a
    negative rate (``SRHT``, ``DRHT``).

    Warnings (:class:`~ridejax.errors.ModelWarning`): the driver station (``XC``,
    ``YC``), the sprocket (``SPROC``) or the hitch (``CGHT``) more than half a
    wheelbase outside the wheels; a sprocket with zero rate; a spring that rests on its
    jounce stop at static; a spring with a falling segment.

    Args:
        vehicle: a concrete, unbatched vehicle.
        file: the file it came from, for the messages.
        margin: ``|lambda| dt`` bound used for :attr:`ModeInfo.dt_max`.

    Returns:
        A :class:`VehicleCheck` (static state, fastest modes, warnings issued).

    Raises:
        InputError: the first problem found.
    """
    _concrete(vehicle, file)
    notes: list[str] = []

    def err(expected: str, field: str, value=None) -> InputError:
        return InputError(expected, file=file, field=field,
                          value=None if value is None else _plain(value))

    def note(field: str, message: str) -> None:
        text = f"{file + ': ' if file else ''}{field}: {message}"
        notes.append(text)
        warn(text)

    v = vehicle
    n = v.n_wheels
    # Finite scalars first: every later comparison assumes them.
    scalars = [("WS", v.sprung_weight), ("J", v.pitch_inertia), ("XC", v.driver_x),
               ("YC", v.driver_y), ("DIAM", v.tire_diameter)]
    scalars += [(f"L({i + 1})", w.x) for i, w in enumerate(v.wheels)]
    scalars += [(f"MW({i + 1})", w.weight) for i, w in enumerate(v.wheels)]
    for k, t in enumerate(v.tandems):
        scalars += [(f"TNDJ({k + 1})", t.inertia), (f"LWB({k + 1})", t.arm),
                    (f"LK({k + 1})", t.pivot_x)]
    if v.sprocket is not None:
        scalars += [("SPRCL", v.sprocket.clearance), ("SPROC", v.sprocket.x),
                    ("SPRK", v.sprocket.rate)]
    if v.hitch is not None:
        scalars += [("CGHT", v.hitch.x), ("SRHT", v.hitch.rate), ("DRHT", v.hitch.damping)]
    for name, val in scalars:
        if not math.isfinite(host_float(val)):
            raise err("a finite number", name, host_float(val))
    for name, val in scalars:
        if name in ("SRHT", "DRHT", "SPRK") and abs(host_float(val)) > MAX_POINT_RATE:
            raise err(f"a rate within {MAX_POINT_RATE:g} lb/ft or lb-s/ft (no hitch or "
                      "sprocket is that stiff: a unit slip?)", name, host_float(val))
    lengths = {"L", "XC", "YC", "LK", "LWB", "SPROC", "CGHT", "SPRCL"}
    for name, val in scalars + [("DIAM", v.tire_diameter)]:
        if name.split("(")[0] in lengths | {"DIAM"} and abs(host_float(val)) > MAX_EXTENT_FT:
            what = "an effective wheel diameter" if name == "DIAM" else "a distance"
            raise err(f"{what} within {MAX_EXTENT_FT:g} ft (no ground vehicle is larger: a "
                      "unit slip?)", name, host_float(val))

    if not host_float(v.sprung_weight) > 0:
        raise err("a positive sprung weight (lb)", "WS", host_float(v.sprung_weight))
    if not host_float(v.pitch_inertia) > 0:
        raise err("a positive pitch inertia (slug-ft^2)", "J", host_float(v.pitch_inertia))
    for i, w in enumerate(v.wheels):
        if not host_float(w.weight) > 0:
            raise err(f"a positive unsprung weight for wheel {i + 1} (lb)", f"MW({i + 1})",
                      host_float(w.weight))
    if not host_float(v.tire_diameter) >= 0:
        raise err("an effective wheel diameter >= 0 (0 = no bridging)", "DIAM",
                  host_float(v.tire_diameter) * 12.0)

    # Geometry.
    x = np.asarray(v.wheel_x, float)
    for i in range(1, n):
        if not x[i] < x[i - 1]:
            raise err(f"wheels front to rear (wheel {i + 1} at x = {x[i]:g} ft is not behind "
                      f"wheel {i} at x = {x[i - 1]:g} ft)", f"L({i + 1})", x[i])
    if n < 2:
        raise err("at least 2 wheels per side (one wheel cannot hold the hull in pitch)",
                  "N", n)
    if x[0] < 0:
        raise err(f"at least one wheel ahead of the CG (NCG >= 1): all {n} wheels are "
                  "behind it, so the vehicle cannot balance in pitch", "NCG", 0)
    if x[-1] > 0:
        raise err(f"at least one wheel behind the CG (NCG < N = {n}): all {n} wheels are "
                  "ahead of it, so the vehicle cannot balance in pitch", "NCG", n)
    for k, t in enumerate(v.tandems):
        tj, arm, px = host_float(t.inertia), host_float(t.arm), host_float(t.pivot_x)
        if not tj > 0:
            raise err(f"a positive pitch inertia for tandem {k + 1} (slug-ft^2)",
                      f"TNDJ({k + 1})", tj)
        if not arm > 0:
            raise err(f"a positive wheel-to-pivot distance for tandem {k + 1} (ft)",
                      f"LWB({k + 1})", arm)
        a, b = x[t.front], x[t.front + 1]
        if not b < px < a:
            raise err(f"the pivot of tandem {k + 1} between its wheels {t.front + 1} and "
                      f"{t.front + 2} (x = {a:g} and {b:g} ft)", f"LK({k + 1})", px)
    wheelbase = float(x[0] - x[-1])
    reach = 0.5 * wheelbase
    lo, hi = float(x[-1]) - reach, float(x[0]) + reach

    def outside(field: str, what: str, value: float) -> None:
        if not lo <= value <= hi:
            note(field, f"{what} at x = {value:g} ft is more than half a wheelbase "
                 f"({reach:g} ft) outside the wheels (x = {x[-1]:g} to {x[0]:g} ft)")

    outside("XC", "the driver station", host_float(v.driver_x))
    if abs(host_float(v.driver_y)) > max(wheelbase, 1.0):
        note("YC", f"the driver station is {host_float(v.driver_y):g} ft above the CG, more than "
             f"the wheelbase ({wheelbase:g} ft)")
    if v.sprocket is not None:
        s = v.sprocket
        if not host_float(s.clearance) > 0:
            raise err("a sprocket clearance > 0 (ft): the sprocket would carry load at "
                      "static, which the model does not support", "SPRCL", host_float(s.clearance))
        if not host_float(s.rate) >= 0:
            raise err("a sprocket contact rate >= 0 (lb/ft)", "SPRK", host_float(s.rate))
        if host_float(s.rate) == 0:
            note("SPRK", "the sprocket's contact rate is 0: it never pushes")
        outside("SPROC", "the sprocket", host_float(s.x))
    if v.hitch is not None:
        h = v.hitch
        if not host_float(h.rate) >= 0:
            raise err("a hitch spring rate >= 0 (lb/ft)", "SRHT", host_float(h.rate))
        if not host_float(h.damping) >= 0:
            raise err("a hitch damping rate >= 0 (lb-s/ft)", "DRHT", host_float(h.damping))
        outside("CGHT", "the hitch", host_float(h.x))

    # Curves, on their own.
    for _, kind, label, c, one_way in _curves(v):
        _check_curve(c, label, kind, one_way, err, note)

    # The static state and the linearisation.
    # The static solve is its own program, shared with the run (ridejax.equilibrium).
    # The two programs (the static solve, the linearisation) compiled side by side: the
    # solve's on a second thread, traced first (the traces share the GIL), then the
    # linearisation's here while XLA compiles the solve (it needs only the vehicle's
    # structure: the static state is data to it).  Joined before anything runs.
    if _aot.enabled():
        ahead = _ahead.start(lambda lowered: precompile_static(v, lowered=lowered))
        try:
            ahead.wait_traced()
            with contextlib.suppress(Exception):  # speculative: the calls below say it
                precompile_linearised(v)
        finally:
            ahead.join()
    q0, residual = solve_static(v)
    q0, residual = np.asarray(q0, float), float(residual)
    weight = host_float(v.sprung_weight) / 2 + sum(host_float(w.weight) for w in v.wheels)
    if not (np.all(np.isfinite(q0)) and residual <= 1e-6 * weight):
        raise _no_static(v, x, residual, err)
    defl, j_static, j_stiff = (np.asarray(a, float) for a in linearised(v, q0))
    tire_defl = -q0[2 : 2 + n]
    # The run starts from this state: it must be one the divergence check accepts.
    for i in range(n):
        for what, d, field in (("tire", tire_defl[i], f"wheel {i + 1} tire spring"),
                               ("suspension", defl[i], f"wheel {i + 1} spring")):
            if abs(d) > MAX_DISPLACEMENT_FT:
                raise err(f"a static {what} deflection a run can start from (it is "
                          f"{d:.3g} ft, beyond {MAX_DISPLACEMENT_FT:g} ft: check the "
                          "weights and this curve)", field)
    for i, w in enumerate(v.wheels):
        _check_static_spring(w.spring, f"wheel {i + 1} spring", float(defl[i]), err, note)
    grow = unstable_mode(j_static, v)
    if grow is not None:
        rate, (dof, field) = grow
        raise err(f"a stable static equilibrium: the {dof} mode grows at {rate:.3g} 1/s "
                  "(a falling spring or tire force at the static point?)", field)
    modes = (fastest_of(j_static, v, "static", margin), fastest_of(j_stiff, v, "stiffest", margin))
    fastest = max(modes, key=lambda m: m.rate)
    return VehicleCheck(q0, residual, defl, tire_defl, modes, fastest, tuple(notes))


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


def _check_curve(c: PiecewiseLinear, label: str, kind: str, one_way: bool, err, note) -> None:
    xs, ys = np.asarray(c.x, float), np.asarray(c.y, float)
    s = host_slopes(c)
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys)) and np.all(np.isfinite(s))):
        raise err("finite breakpoints and slopes", label)
    if xs.ndim != 1 or ys.shape != xs.shape:
        raise err("as many knot values as knots", label)
    if c.n_segments not in (1, xs.size + 1) or (c.n_segments == 1 and xs.size != 1):
        raise err(f"1 or {xs.size + 1} segments for {xs.size} breakpoints", label,
                  c.n_segments)
    if xs.size > 1 and not np.all(np.diff(xs) > 0):
        k = int(np.flatnonzero(np.diff(xs) <= 0)[0])
        raise err(f"strictly increasing breakpoints (breakpoint {k + 2} at {xs[k + 1]:g} is "
                  f"not past breakpoint {k + 1} at {xs[k]:g})", label, xs.tolist())
    tol = 1e-9 * force_scale(c)
    s_end = float(s[-1])
    if kind == "tire_spring":
        f0 = host_value(c, 0.0)
        if abs(f0) > tol:
            raise err(f"zero force at zero tire deflection (it is {f0:g} lb): a tire cannot "
                      "push when it is off the ground", label, f0)
        for u in xs[xs > 0]:
            fu = host_value(c, float(u))
            if fu < -tol:
                raise err(f"a tire force >= 0 at every deflection >= 0 (at {u / INCH:g} in "
                          f"it is {fu:g} lb)", label, fu)
        if s_end < 0:
            raise err(f"a tire force >= 0 at every deflection >= 0 (the last slope "
                      f"{s_end:g} lb/ft drives it negative)", label, s_end)
    elif kind in ("damper", "tire_damper"):
        f0 = host_value(c, 0.0)
        if abs(f0) > tol:
            raise err(f"zero force at zero rate (it is {f0:g} lb): a damper cannot push at "
                      "rest", label, f0)
        for r in xs if not one_way else xs[xs >= 0]:
            fr = host_value(c, float(r))
            if fr * np.sign(r) < -tol:
                raise err(f"a force that resists the motion at every rate (at {r / INCH:g} "
                          f"in/s it is {fr:g} lb): this damper would add energy", label, fr)
        if s_end < 0:
            raise err(f"a damper force that keeps resisting at high rate (the last slope "
                      f"{s_end:g} lb-s/ft turns it over)", label, s_end)
        if not one_way and float(s[0]) < 0:
            raise err(f"a damper force that keeps resisting at high rebound rate (the first "
                      f"slope {float(s[0]):g} lb-s/ft turns it over)", label, float(s[0]))
    elif kind == "spring":
        if s_end < 0:
            raise err(f"a spring force that does not fall in jounce (the last slope is "
                      f"{s_end:g} lb/ft: the wheel would pass through the hull)", label,
                      s_end)
        if np.any(s < 0):
            j = int(np.flatnonzero(s < 0)[0])
            note(label, f"segment {j + 1} has a negative slope ({s[j]:g} lb/ft): the force "
                 "falls as the spring compresses there")


def _check_static_spring(c: PiecewiseLinear, label: str, d: float, err, note) -> None:
    s = host_slopes(c)
    slope = host_slope_at(c, d)
    if not slope > 0:
        raise err(f"a rising spring force at the static deflection ({d / INCH:.3g} in; the "
                  f"slope there is {slope:g} lb/ft): no stable static position", label)
    if c.n_segments > 1 and s[-1] > s[-2]:
        last = float(np.asarray(c.x)[-1])
        span = max(float(np.ptp(np.asarray(c.x))), abs(last), INCH)
        if d > last + span:
            raise err(f"a spring that carries the static load on its curve: at static it is "
                      f"deflected {d / INCH:.3g} in, far past its jounce stop at "
                      f"{last / INCH:.3g} in (too soft for WS? the card is in lb/ft)", label)
        if d > last:
            note(label, f"at static the suspension rests on its jounce stop (deflection "
                 f"{d / INCH:.3g} in, past the last breakpoint {last / INCH:.3g} in)")


def _sup_jounce(c: PiecewiseLinear) -> float:
    """The largest force a curve reaches at deflections >= 0 (inf if it keeps rising)."""
    s = host_slopes(c)
    if s[-1] > 0:
        return math.inf
    xs, ys = np.asarray(c.x, float), np.asarray(c.y, float)
    vals = [host_value(c, 0.0)] + [float(y) for u, y in zip(xs, ys, strict=True) if u >= 0]
    return max(vals)


def _no_static(v: Vehicle, x: np.ndarray, residual: float, err) -> InputError:
    """The error for a vehicle without a static equilibrium, naming the weak curve.

    Each wheel's share of half the sprung weight is estimated with a rigid hull on
    equal springs (loads linear in x, summing to WS/2 with no moment about the CG).
    """
    n = v.n_wheels
    a = np.array([[n, x.sum()], [x.sum(), (x * x).sum()]])
    c0, c1 = np.linalg.solve(a, [host_float(v.sprung_weight) / 2, 0.0])
    loads = c0 + c1 * x
    for i, w in enumerate(v.wheels):
        top = _sup_jounce(w.spring)
        if top < loads[i]:
            return err(f"a spring that can carry its static load (about {loads[i]:.0f} lb "
                       f"from the wheel positions); its force never exceeds {top:.0f} lb",
                       f"wheel {i + 1} spring")
        top = _sup_jounce(w.tire_spring)
        need = loads[i] + host_float(w.weight)
        if top < need:
            return err(f"a tire that can carry its static load (about {need:.0f} lb); its "
                       f"force never exceeds {top:.0f} lb", f"wheel {i + 1} tire spring")
    return err(f"a static equilibrium on level ground (Newton leaves {residual:.3g} lb "
               "unbalanced): check WS, the wheel positions and the spring and tire curves",
               "static equilibrium")


# -- time step -------------------------------------------------------------------------


def fastest_mode(vehicle: Vehicle, *, margin: float = STEP_MARGIN) -> ModeInfo:
    """The fastest mode of the linearised vehicle (static and stiffest segments).

    Validates the vehicle (it needs its static state); see :func:`validate_vehicle`.
    """
    return validate_vehicle(vehicle, margin=margin).fastest


def choose_time_step(vehicle: Vehicle, dt: float | None = None, *,
                     check: VehicleCheck | None = None, margin: float = STEP_MARGIN,
                     file: str | None = None) -> float:
    """The RK4 step for a vehicle: checked if given, chosen if not.

    The vehicle is linearised at its static state twice (:func:`validate_vehicle`): on
    the curve segments it rests on and on the stiffest segment of every curve (a wheel
    on its jounce stop, the sprocket in contact).  Its fastest mode, ``|lambda|``, sets
    the step: RK4 is stable up to ``|lambda| dt = 2.83`` on the imaginary axis, and
    accurate (phase error ~0.3 % per cycle) at ``|lambda| dt <= margin = 1``.

    Args:
        vehicle: the vehicle.
        dt: the step asked for, s, or None to choose one.
        check: a :class:`VehicleCheck` already computed for this vehicle (saves a solve).
        margin: the ``|lambda| dt`` bound.
        file: the vehicle's file, for messages.

    Returns:
        ``dt`` itself when it passes; with ``dt=None``, :data:`DEFAULT_DT` (1 ms) when
        that passes, else the largest ``DEFAULT_DT / 2^m`` that does (the sample rate
        stays a multiple of 1 kHz), with a :class:`~ridejax.errors.ModelWarning` saying
        so.

    Raises:
        InputError: ``dt`` given and too large (field ``dt``; the message names the
            mode, its frequency, the step and the largest allowed step), or not a
            positive number; or the step needed is below :data:`MIN_DT` (the field of
            the mode's dominant degree of freedom: such a mode is a data error).
    """
    m = (check or validate_vehicle(vehicle, file=file, margin=margin)).fastest
    dt_max = margin / m.rate if m.rate > 0 else math.inf
    where = "on the stiffest curve segments" if m.case == "stiffest" else "at static"
    what = f"the fastest mode of the linearised vehicle is {m.freq_hz:.4g} Hz ({m.dof}, {where})"
    if dt is not None:
        dt = as_step(dt, file=file)
        if dt > dt_max * (1 + 1e-12):
            raise InputError(
                f"a step dt <= {dt_max:.3g} s: {what}, and RK4 needs |lambda| dt <= {margin:g} "
                f"for accuracy (unstable past {RK4_LIMIT}); pass a smaller dt, or none to "
                "have one chosen", file=file, field="dt", value=dt)
        return dt
    if DEFAULT_DT <= dt_max:
        return DEFAULT_DT
    k = math.ceil(math.log2(DEFAULT_DT / dt_max) - 1e-12)
    step = DEFAULT_DT / 2**k
    if step < MIN_DT:
        raise InputError(
            f"a vehicle whose modes RK4 can follow: {what}, which needs a step of "
            f"{dt_max:.3g} s, below the {MIN_DT:.3g} s floor (a unit slip in a mass or a "
            "rate?)", file=file, field=m.field)
    warn(f"{file + ': ' if file else ''}dt: step reduced from {DEFAULT_DT:g} s to {step:g} s: "
         f"{what}, and RK4 needs |lambda| dt <= {margin:g} (largest allowed step "
         f"{dt_max:.3g} s)")
    return step


def as_step(dt, *, file: str | None = None) -> float:
    """``dt`` as a positive, finite float (s), or :class:`InputError` (field ``dt``)."""
    try:
        step = float(dt)
    except (TypeError, ValueError):
        raise InputError("a step in seconds", file=file, field="dt", value=dt) from None
    if not (math.isfinite(step) and step > 0):
        raise InputError("a positive step (s)", file=file, field="dt", value=step)
    return step


def check_run_size(n_steps: int, vehicle: Vehicle, *, what: str = "the run") -> None:
    """Refuse a run whose time histories would not fit in :data:`MAX_RUN_BYTES`.

    Raises:
        InputError: field ``run length``, naming the number of steps.
    """
    per_step = 8 * (3 * n_dof(vehicle) + 2 * vehicle.n_wheels + 4)
    if n_steps * per_step > MAX_RUN_BYTES:
        raise InputError(
            f"a run that fits in memory: {what} needs {n_steps:.3g} steps "
            f"({n_steps * per_step / 1024**3:.3g} GiB of time histories); check the terrain "
            "length (NTER x DISINC), the speed and dt", field="run length", value=n_steps)
