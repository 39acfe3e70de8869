"""BCRET's vehicle data in engineering units: the checks both routes share, the
assembly into a :class:`~ridejax.vehicle.Vehicle` and the digits the 1978 file carried.

The dialogue (:mod:`ridejax.bcret_dialogue`) and the TOML spec
(:mod:`ridejax.vehicle_spec`) both end in :func:`assemble`, in model units (lb, ft, s;
curves in breakpoint form), so they cannot disagree.  :func:`classic_round` rounds what
BCRET converted (inches to feet, lb/in to lb/ft, breakpoints to card slopes and
intercepts) to the digits BCRET printed in its file (Appendix I).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from .curves import PiecewiseLinear, from_card
from .errors import InputError
from .units import INCH
from .vehicle import CardOptions, Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

__all__ = [
    "MAX_SEGMENTS",
    "MAX_WHEELS",
    "MAX_NAME",
    "CurveData",
    "WheelData",
    "assemble",
    "check_name",
    "check_wheel_x",
    "check_knot",
    "check_tandems",
    "compression_only",
    "classic_round",
]


MAX_SEGMENTS = 9  # one digit per curve on card 4
MAX_WHEELS = 99  # I2 on card 2
MAX_NAME = 60  # card 1, 6A10


# -- the data, in model units --------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CurveData:
    """A curve in breakpoint form, model units (lb and ft, or lb and ft/s).

    ``knots`` are ``(x, force)`` pairs; with no knots the curve is the line of slope
    ``initial_slope`` through ``(0, force_at_zero)``.
    """

    initial_slope: float
    knots: tuple[tuple[float, float], ...] = ()
    final_slope: float = 0.0
    force_at_zero: float = 0.0

    def curve(self) -> PiecewiseLinear:
        if not self.knots:
            return PiecewiseLinear([0.0], [self.force_at_zero], self.initial_slope)
        xs, ys = zip(*self.knots, strict=True)
        return PiecewiseLinear(list(xs), list(ys), self.initial_slope, self.final_slope)


@dataclasses.dataclass(frozen=True)
class WheelData:
    """One wheel station, model units.

    ``spring`` / ``damper`` / tire rates of ``None`` mean "the previous wheel's"
    (BCRET's "0 FOR PREVIOUS CURVE"); ``damper = "none"`` is an undamped wheel.
    """

    x: float  # ft, + forward of the CG
    spring: CurveData | None
    damper: CurveData | str | None
    one_way: bool = False
    tire_rate: float | None = None  # lb/ft
    tire_damping: float | None = None  # lb-s/ft
    weight: float | None = None  # lb, one side; None = WU split evenly


def assemble(
    *,
    name: str,
    sprung_weight: float,
    unsprung_weight: float,
    pitch_inertia: float,
    driver_x: float,
    driver_y: float,
    wheels: Sequence[WheelData],
    tandems: Sequence[tuple[int, float]] = (),
    rolling_radius: float,
    sprocket: tuple[float, float, float] | None = None,
    hitch: tuple[float, float, float] | None = None,
) -> Vehicle:
    """Build the :class:`~ridejax.vehicle.Vehicle` from checked data in model units.

    Args:
        name: identification (card 1).
        sprung_weight, unsprung_weight: whole-vehicle weights, lb.
        pitch_inertia: whole-vehicle sprung pitch inertia, slug-ft^2.
        driver_x, driver_y: driver's station from the CG, ft (forward, up).
        wheels: the wheels of one side, front to rear.
        tandems: ``(front wheel index 0-based, beam pitch inertia slug-ft^2)``; the
            pivot is midway between the pair, the arm half their spacing.
        rolling_radius: ft; the bridging diameter is twice it (0 = no bridging).
        sprocket: ``(clearance ft, x ft, rate lb/ft)`` or None.
        hitch: ``(x ft, rate lb/ft, damping lb-s/ft)`` or None.
    """
    n = len(wheels)
    if any(w.weight is None for w in wheels):
        weights = [unsprung_weight / (2.0 * n)] * n
        even = True
    else:
        weights = [float(w.weight) for w in wheels]
        even = False
    built = []
    last = {"spring": None, "damper": None, "tire": None}
    shared = {"spring": [], "damper": [], "tire_spring": [], "tire_damper": []}
    for i, w in enumerate(wheels):
        if w.spring is None:
            spring = last["spring"]
            shared["spring"].append(True)
        else:
            spring = last["spring"] = w.spring.curve()
            shared["spring"].append(False)
        if w.damper == "none":
            damper = None
        elif w.damper is None:
            damper = last["damper"]
        else:
            damper = last["damper"] = Damper(w.damper.curve(), two_way=not w.one_way)
        # BCRET wrote every damped wheel's curve out (Appendix I: NODSEG 4 4, DAMOPT 2).
        shared["damper"].append(False)
        if w.tire_rate is None:
            tk, tc = last["tire"]
            shared["tire_spring"].append(True)
            shared["tire_damper"].append(True)
        else:
            tk = from_card([w.tire_rate], [0.0], [100.0])
            tc = from_card([w.tire_damping], [0.0], [100.0])
            last["tire"] = (tk, tc)
            shared["tire_spring"].append(False)
            shared["tire_damper"].append(False)
        built.append(Wheel(jnp.asarray(w.x), jnp.asarray(weights[i]), spring, damper, tk, tc))
    tnd = []
    for front, inertia in tandems:
        xf, xr = wheels[front].x, wheels[front + 1].x
        tnd.append(Tandem(front=front, inertia=jnp.asarray(inertia),
                          arm=jnp.asarray((xf - xr) / 2.0), pivot_x=jnp.asarray((xf + xr) / 2.0)))
    options = CardOptions(shared=tuple((k, tuple(v)) for k, v in shared.items()),
                          even_split=even)
    return Vehicle(
        name=name,
        sprung_weight=jnp.asarray(sprung_weight),
        pitch_inertia=jnp.asarray(pitch_inertia),
        driver_x=jnp.asarray(driver_x),
        driver_y=jnp.asarray(driver_y),
        wheels=tuple(built),
        tandems=tuple(tnd),
        sprocket=None if sprocket is None else Sprocket(*(jnp.asarray(v) for v in sprocket)),
        hitch=None if hitch is None else Hitch(*(jnp.asarray(v) for v in hitch)),
        tire_diameter=jnp.asarray(2.0 * rolling_radius),
        options=options,
    )


# -- checks shared by the dialogue and the spec reader ----------------------------------


def check_name(name: str) -> str | None:
    if not name.strip():
        return "the identification must not be blank"
    if len(name.strip()) > MAX_NAME:
        return f"at most {MAX_NAME} characters (card 1), this has {len(name.strip())}"
    if not name.isascii():
        return "plain ASCII characters only (the card file is ASCII)"
    return None


def check_wheel_x(xs: Sequence[float], ncg: int) -> str | None:
    """Wheels 1..NCG ahead of (or at) the CG, the rest behind, strictly front to rear."""
    for i, x in enumerate(xs):
        if i < ncg and x < 0:
            return f"wheel {i + 1} is ahead of the CG (NCG = {ncg}): its x must be >= 0"
        if i >= ncg and x > 0:
            return f"wheel {i + 1} is behind the CG (NCG = {ncg}): its x must be <= 0"
        if i > 0 and not x < xs[i - 1]:
            return f"wheels go front to rear: wheel {i + 1} must be behind wheel {i}"
    return None


def check_knot(prev: tuple[float, float] | None, knot: tuple[float, float],
                xunit: str, funit: str) -> str | None:
    if prev is None:
        return None
    if not knot[0] > prev[0]:
        return (f"breakpoints go left to right: {knot[0]:g} {xunit} must be more than the "
                f"previous {prev[0]:g} {xunit}")
    if knot[1] < prev[1]:
        return (f"the curve must not fall: {knot[1]:g} {funit} is less than the previous "
                f"breakpoint's {prev[1]:g} {funit}")
    return None


def check_tandems(tandems: Sequence[tuple[int, float]], n: int) -> str | None:
    used = -2
    for k, (front, inertia) in enumerate(tandems):
        if not 0 <= front < n - 1:
            return f"tandem {k + 1}: the front wheel must be 1 to {n - 1}"
        if front <= used + 1:
            return (f"tandem {k + 1}: tandems go front to rear and share no wheel (its front "
                    f"wheel must be after wheel {used + 2})")
        if not inertia > 0:
            return f"tandem {k + 1}: the beam pitch inertia must be > 0"
        used = front
    return None


def compression_only(c: CurveData) -> bool:
    """True for a damping curve with no force at any rebound rate (DMPTYP 1).

    The force below the first breakpoint follows the initial slope, so the curve is
    zero for every rate <= 0 when that slope is 0 and every breakpoint at a rate <= 0
    has zero force (and at least one breakpoint is at a rate <= 0, pinning the level).
    A straight line (no breakpoints) through zero pushes both ways.
    """
    if not c.knots or c.initial_slope != 0.0:
        return False
    rebound = [f for x, f in c.knots if x <= 0.0]
    return bool(rebound) and all(f == 0.0 for f in rebound)


# -- the 1978 file's digits -------------------------------------------------------------

# Decimals BCRET printed (Appendix I file): positions F10.3 ft; spring slopes and
# intercepts F10.0 (1716., -40570.); damper slopes and intercepts F10.1 (165.5, -480.0);
# segment ends F10.3 (.833, -2.900); tire damping F10.1 (9.0).
_FT_DP, _SPRING_DP, _DAMPER_DP, _END_DP = 3, 0, 1, 3


def _round_curve(c: PiecewiseLinear, dp: int, field: str) -> PiecewiseLinear:
    s, b, e = (np.asarray(v, float) for v in c.to_card())
    e_r = np.concatenate([np.round(e[:-1], _END_DP), e[-1:]])
    try:
        r = from_card(np.round(s, dp), np.round(b, dp), e_r, field=field)
    except InputError:
        return c
    # Keep the exact curve when the printed digits would move it (close knots, slope
    # changes too small for the rounding): 0.01 in and 0.5 lb.
    if (r.n_segments != c.n_segments
            or np.max(np.abs(np.asarray(r.x) - np.asarray(c.x))) > 0.01 * INCH
            or np.max(np.abs(np.asarray(r.y) - np.asarray(c.y))) > 0.5):
        return c
    return r


def classic_round(vehicle: Vehicle) -> Vehicle:
    """The vehicle with BCRET's converted values rounded to the digits of its file.

    What the engineer typed in the card's own units (weights, inertias, the rolling
    radius) is kept as typed; what BCRET converted is rounded as the Appendix I file
    prints it: positions to 0.001 ft, spring slopes and intercepts to 1 lb/ft and 1 lb,
    damper and tire-damping slopes and intercepts to 0.1, segment ends to 0.001 (the
    card reader then puts each knot where the rounded lines meet).  A curve that the
    rounding would move by more than 0.01 in or 0.5 lb is kept exact.
    """
    r3 = lambda v: jnp.asarray(round(float(v), _FT_DP))  # noqa: E731
    wheels = []
    for i, w in enumerate(vehicle.wheels):
        damper = None if w.damper is None else Damper(
            _round_curve(w.damper.curve, _DAMPER_DP, f"wheel {i + 1} damper"), w.damper.two_way)
        wheels.append(Wheel(
            r3(w.x), w.weight, _round_curve(w.spring, _SPRING_DP, f"wheel {i + 1} spring"),
            damper, _round_curve(w.tire_spring, _SPRING_DP, f"wheel {i + 1} tire spring"),
            _round_curve(w.tire_damper, _DAMPER_DP, f"wheel {i + 1} tire damper")))
    tandems = tuple(Tandem(front=t.front, inertia=t.inertia, arm=r3(t.arm),
                           pivot_x=r3(t.pivot_x)) for t in vehicle.tandems)
    s, h = vehicle.sprocket, vehicle.hitch
    return dataclasses.replace(
        vehicle, driver_x=r3(vehicle.driver_x), driver_y=r3(vehicle.driver_y),
        wheels=tuple(wheels), tandems=tandems,
        sprocket=None if s is None else Sprocket(r3(s.clearance), r3(s.x),
                                                 jnp.asarray(round(float(s.rate)))),
        hitch=None if h is None else Hitch(r3(h.x), jnp.asarray(round(float(h.rate))),
                                           jnp.asarray(round(float(h.damping), 1))))
