"""Zero-pitch leveling (BCRET's "ZERO PITCH" option): shift the spring curves so the
vehicle sits level with the travel the engineer asks for.

TR 12413: settle the vehicle on level ground (3.8 s at 5 mph), record the force each
spring needs to hold it, ask for the static-to-jounce-stop travel at each wheel,
translate each spring curve "first along the deflection axis and then along the force
axis", and write the file with a 1 in column 60 of card 2.

What ridejax does, and why:

* **The static state is the static equilibrium**
  (:func:`ridejax.equilibrium.static_equilibrium`, Newton on the exact curves), not a
  3.8 s settle.  The 1978 settle existed to damp out an approximate initial condition
  and only approaches the equilibrium; the equilibrium is its limit, exact and
  instant.  (``ridejax check`` still runs the 3.8 s, and shows the vehicle stays put.)
* **The jounce stop** of a spring curve is its last knot: the start of its final
  segment, which BCRET asks for as the "JOUNCE STOP SLOPE".  A one-segment spring has
  no stop and cannot be leveled.
* **The leveled static state** has the hull level (``theta = 0``), every tandem beam
  level, the same spring forces ``F_i`` as the original equilibrium (they balance the
  weight and the pitch moment whatever the pitch: the moment equation is
  ``cos(theta) sum x_i F_i = 0``), so each wheel carries its static load and sits at
  the same height ``w_i`` on its tire.  The hull sits at ``z* = mean(w_i)``, and wheel
  ``i``'s deflection is ``d*_i = w_i - z*``: zero at every wheel when the tires are
  equally loaded, otherwise the few hundredths of an inch by which the tires' static
  deflections differ (a rigid level hull cannot touch wheels at different heights
  with zero deflection everywhere; keeping ``theta = 0`` exact is the point of
  leveling).
* **The translation**: with ``s_i`` the stop and ``t_i`` the requested travel, the new
  curve is ``S'_i(d) = S_i(d + a_i) + b_i`` with ``a_i = s_i - d*_i - t_i`` (the stop
  lands ``t_i`` above ``d*_i``) and ``b_i = F_i - S_i(s_i - t_i)`` (the curve carries
  ``F_i`` there).  Knots move by ``-a_i`` and forces by ``+b_i``; slopes are unchanged.

Every equation of the static equilibrium then holds at the leveled state, so the
leveled vehicle's own static solve finds ``theta = 0`` (the tests check it with
``static_equilibrium``, independently of this module).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from .curves import PiecewiseLinear
from .dynamics import suspension_deflections
from .equilibrium import solve_static
from .errors import InputError
from .units import INCH
from .vehicle import CardOptions, Vehicle

__all__ = ["StaticState", "jounce_stop_ft", "static_state", "level_vehicle"]

# A static solve leaving more than this fraction of the weight unbalanced has failed
# (springs that cannot carry the load); 40 Newton steps leave ~1e-10 lb when it works.
_RESIDUAL_REL = 1e-6


@dataclasses.dataclass(frozen=True)
class StaticState:
    """A vehicle at rest on level ground.

    Attributes:
        q: ``(ndof,)`` positions (ft, rad; see :mod:`ridejax.dynamics`).
        pitch_rad: hull pitch, front up, rad.
        deflection_ft: ``(N,)`` suspension deflections, jounce positive, ft.
        spring_force_lb: ``(N,)`` spring forces, lb.
        jounce_travel_ft: ``(N,)`` travel left to each jounce stop, ft (nan: no stop).
        residual_lb: largest unbalanced generalized force of the solve, lb.
    """

    q: np.ndarray
    pitch_rad: float
    deflection_ft: np.ndarray
    spring_force_lb: np.ndarray
    jounce_travel_ft: np.ndarray
    residual_lb: float


def jounce_stop_ft(spring: PiecewiseLinear) -> float:
    """The jounce stop of a spring curve: its last knot, ft (nan for a straight line)."""
    if spring.n_segments == 1:
        return float("nan")
    return float(np.asarray(spring.x)[-1])


def static_state(vehicle: Vehicle) -> StaticState:
    """The static equilibrium on level ground, with each spring's force and travel.

    Raises:
        InputError: the static solve does not balance (the springs cannot carry the
            vehicle, e.g. a curve that never reaches the load).
    """
    q, res = solve_static(vehicle)
    q = np.asarray(q, float)
    res = float(res)
    weight = float(vehicle.sprung_weight + vehicle.unsprung_weight)
    if not (np.all(np.isfinite(q)) and res <= _RESIDUAL_REL * weight):
        raise InputError(
            f"a vehicle with a static equilibrium ({vehicle.name}: the solve leaves "
            f"{res:.3g} lb unbalanced; can the spring and tire curves carry the weight?)",
            field="spring curves")
    d, _ = suspension_deflections(jnp.asarray(q), jnp.zeros_like(jnp.asarray(q)), vehicle)
    d = np.asarray(d, float)
    f = np.array([float(w.spring(d[i])) for i, w in enumerate(vehicle.wheels)])
    stops = np.array([jounce_stop_ft(w.spring) for w in vehicle.wheels])
    return StaticState(q=q, pitch_rad=float(q[1]), deflection_ft=d, spring_force_lb=f,
                       jounce_travel_ft=stops - d, residual_lb=res)


def _shifted(curve: PiecewiseLinear, dx: float, df: float) -> PiecewiseLinear:
    """``curve`` translated by ``dx`` along the deflection axis, then ``df`` in force."""
    return PiecewiseLinear(np.asarray(curve.x, float) + dx, np.asarray(curve.y, float) + df,
                           curve.slope_lo, curve.slope_hi, n_segments=curve.n_segments,
                           last_end=curve.last_end)


def level_vehicle(vehicle: Vehicle, travel_ft: Sequence[float] | float) -> Vehicle:
    """The zero-pitch leveled vehicle (``leveled=True``), with the requested travel.

    Args:
        vehicle: the vehicle as entered.
        travel_ft: static-to-jounce-stop travel at each wheel, ft: one value for every
            wheel or ``N`` values, front to rear.

    Returns:
        The vehicle with each spring curve translated (see the module docstring); the
        leveled vehicle's static pitch is 0 and wheel ``i`` has ``travel_ft[i]`` to its
        jounce stop.

    Raises:
        InputError: a travel that is not positive, a spring with no jounce stop, a
            travel that puts the static point on a flat part of the curve, or no
            static equilibrium.
    """
    n = vehicle.n_wheels
    t = np.atleast_1d(np.asarray(travel_ft, float))
    if t.size == 1:
        t = np.full(n, t[0])
    if t.size != n:
        raise InputError(f"one travel, or {n} (one per wheel, front to rear)",
                         field="travel", value=[float(v / INCH) for v in t])
    for i, ti in enumerate(t):
        if not (np.isfinite(ti) and ti > 0):
            raise InputError("a positive static-to-jounce-stop travel (in)",
                             field=f"wheel {i + 1} travel", value=float(ti / INCH))
    st = static_state(vehicle)
    w_heights = st.q[2:2 + n]
    z_level = float(np.mean(w_heights))
    d_level = w_heights - z_level
    wheels = []
    for i, w in enumerate(vehicle.wheels):
        stop = jounce_stop_ft(w.spring)
        if not np.isfinite(stop):
            raise InputError("a spring curve with a jounce stop (at least 2 segments) to "
                             "level", field=f"wheel {i + 1} spring")
        u = stop - t[i]  # where, on the old curve, the new static point falls
        slopes = np.asarray(w.spring.segment_slopes, float)
        seg = int(np.searchsorted(np.asarray(w.spring.x, float), u, side="left"))
        seg_hi = int(np.searchsorted(np.asarray(w.spring.x, float), u, side="right"))
        if min(slopes[seg], slopes[seg_hi]) <= 0:
            raise InputError(
                f"a travel that leaves the static point on a rising part of the spring "
                f"curve (at {u / INCH:g} in the curve is flat)",
                field=f"wheel {i + 1} travel", value=float(t[i] / INCH))
        a = stop - d_level[i] - t[i]
        b = st.spring_force_lb[i] - float(w.spring(u))
        wheels.append(dataclasses.replace(w, spring=_shifted(w.spring, -a, b)))
    opts = vehicle.options
    # Each wheel now has its own spring curve: none is shared with the previous wheel.
    shared = tuple((k, (False,) * n if k == "spring" else f) for k, f in opts.shared)
    options = CardOptions(spopt=opts.spopt, damopt=opts.damopt, srubop=opts.srubop,
                          drubop=opts.drubop, shared=shared, even_split=opts.even_split)
    return dataclasses.replace(vehicle, wheels=tuple(wheels), leveled=True, options=options)

