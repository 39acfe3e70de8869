"""The vehicle: an immutable pytree covering everything in TR 12413 Appendix II.

One side of the vehicle is modelled (the pitch plane).  Conventions, used everywhere:

* ``x`` is horizontal distance from the sprung CG, **positive forward** (ft).
* Vertical positions are **up-positive** (ft); pitch ``theta`` is front-up positive (rad).
* Suspension deflection is **jounce (compression) positive**; a spring or damper force
  is positive when it pushes the wheel down and the hull up (lb).
* Weights and the pitch inertia are the *whole vehicle's*, as on the card; the model
  uses half of each (one side).

Array leaves (weights, positions, curve knots, rates) are differentiable and can be
batched; counts, options and labels are static fields.  Build a modified vehicle
functionally, e.g. ``eqx.tree_at(lambda v: v.wheels[0].spring.y, veh, new_y)``.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .curves import PiecewiseLinear
from .errors import InputError

__all__ = ["Damper", "Wheel", "Tandem", "Sprocket", "Hitch", "CardOptions", "Vehicle",
           "physics_only"]

Scalar = Float[Array, ""]


def _f(v) -> Array:
    return jnp.asarray(v, dtype=float)


class Damper(eqx.Module):
    """A suspension damper: force (lb) against deflection rate (ft/s, jounce positive).

    Attributes:
        curve: the force curve.
        two_way: True for a two-way damper; False for one-way (compression only): the
            force is the curve's value at ``max(rate, 0)``.  Static.
    """

    curve: PiecewiseLinear
    two_way: bool = eqx.field(static=True, default=True)


class Wheel(eqx.Module):
    """One wheel (road wheel) station.

    Attributes:
        x: horizontal position from the CG, ft, positive forward.
        weight: unsprung weight of this wheel, lb.
        spring: suspension spring, force (lb) against deflection (ft, jounce positive).
            Its deflection axis is shared by all wheels (Appendix I: "consistent from
            wheel to wheel").
        damper: suspension damper, or None for no damper.
        tire_spring: tire force (lb) against tire deflection (ft); zero at zero.
        tire_damper: tire damping force (lb) against tire deflection rate (ft/s).
    """

    x: Scalar
    weight: Scalar
    spring: PiecewiseLinear
    damper: Damper | None
    tire_spring: PiecewiseLinear
    tire_damper: PiecewiseLinear


class Tandem(eqx.Module):
    """A walking-beam (tandem) pair: wheels ``front`` and ``front + 1`` on one beam.

    The beam pivots on the hull at ``pivot_x`` and has its own pitch freedom (angle
    ``phi``, front-up positive).  Each wheel's suspension spring and damper act between
    the wheel and its end of the beam, ``arm`` ahead of or behind the pivot; the pivot
    carries the sum of both wheels' suspension forces into the hull.  The beam's mass is
    part of the wheels' unsprung weight; only its pitch inertia is its own.

    Attributes:
        front: index (0-based) of the front wheel of the pair.  Static.
        inertia: pitch moment of inertia about the pivot, slug-ft^2 (Appendix II TNDJ).
        arm: distance from each wheel centre to the pivot, ft (LWB).
        pivot_x: horizontal position of the pivot from the CG, ft, positive forward (LK).
    """

    front: int = eqx.field(static=True)
    inertia: Scalar
    arm: Scalar
    pivot_x: Scalar


class Sprocket(eqx.Module):
    """One impact point on the hull (sprocket or bumper); it only pushes.

    Attributes:
        clearance: vertical clearance above the ground at static, ft (SPRCL, > 0).
        x: horizontal position from the CG, ft, positive forward (SPROC, signed).
        rate: contact spring rate, lb/ft (SPRK).
    """

    clearance: Scalar
    x: Scalar
    rate: Scalar


class Hitch(eqx.Module):
    """A fifth-wheel hitch (tractor of a tractor-trailer).

    Interpretation (the report gives only position, spring and damping rates): the
    trailer is not modelled; its kingpin is a vertical spring and damper from the
    hitch point on the hull to a reference that stays at the hitch point's static
    height, transmitting no moment ("full pitch freedom").  The static kingpin load is
    taken to be part of the sprung weight, so the hitch carries no force at static.

    Attributes:
        x: horizontal position from the CG, ft, positive forward (CGHT, signed).
        rate: vertical spring rate, lb/ft (SRHT).
        damping: vertical damping rate, lb-s/ft (DRHT).
    """

    x: Scalar
    rate: Scalar
    damping: Scalar


@dataclasses.dataclass(frozen=True)
class CardOptions:
    """How the classic file stored shared curves (Appendix II card 5); for writing it back.

    ``spopt, damopt, srubop, drubop`` are the card's SPOPT, DAMOPT, SRUBOP and DRUBOP;
    ``shared`` records, per curve kind (``"spring", "damper", "tire_spring",
    "tire_damper"``), which wheels reused the previous wheel's curve (NOxSEG = 0).
    """

    spopt: int = 1
    damopt: int = 1
    srubop: int = 1
    drubop: int = 1
    shared: tuple[tuple[str, tuple[bool, ...]], ...] = ()
    even_split: bool = True

    def reused(self, kind: str, n: int) -> tuple[bool, ...]:
        for k, flags in self.shared:
            if k == kind and len(flags) == n:
                return flags
        return (False,) * n


class Vehicle(eqx.Module):
    """A pitch-plane vehicle model (TR 12413 Appendix II).

    Attributes:
        name: identification (card 1, up to 60 characters).  Static.
        sprung_weight: sprung weight of the whole vehicle, lb (WS).
        pitch_inertia: sprung pitch moment of inertia of the whole vehicle about the CG,
            slug-ft^2 (J).
        driver_x, driver_y: the driver's station (the output point) from the CG, ft;
            x positive forward, y positive up (XC, YC).
        wheels: the wheels of one side, front to rear.
        tandems: walking-beam pairs, front to rear.
        sprocket: the impact point, or None.
        hitch: the fifth-wheel hitch, or None.
        tire_diameter: effective rigid-wheel diameter for tire bridging, ft (card 11
            DIAM, in inches on the card); 0 turns bridging off.
        leveled: the file was written by the zero-pitch leveling (card 2 column 60).
            Static.
        options: how the card file shared curves, for writing it back.  Static.
    """

    name: str = eqx.field(static=True)
    sprung_weight: Scalar
    pitch_inertia: Scalar
    driver_x: Scalar
    driver_y: Scalar
    wheels: tuple[Wheel, ...]
    tandems: tuple[Tandem, ...] = ()
    sprocket: Sprocket | None = None
    hitch: Hitch | None = None
    tire_diameter: Scalar = dataclasses.field(default_factory=lambda: jnp.asarray(0.0))
    leveled: bool = eqx.field(static=True, default=False)
    options: CardOptions = eqx.field(static=True, default=CardOptions())

    def __check_init__(self):
        if len(self.wheels) < 1:
            raise InputError("at least one wheel per side", field="N")
        fronts = [t.front for t in self.tandems]
        for t in self.tandems:
            if not 0 <= t.front < len(self.wheels) - 1:
                raise InputError(
                    f"a tandem front wheel index between 1 and {len(self.wheels) - 1}",
                    field="TNDARY",
                    value=t.front + 1,
                )
        if len(set(fronts)) != len(fronts) or any(
            b - a < 2 for a, b in zip(sorted(fronts), sorted(fronts)[1:])
        ):
            raise InputError("tandems that do not share a wheel", field="TNDARY")

    # -- derived quantities (differentiable) ---------------------------------------

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    @property
    def unsprung_weight(self) -> Array:
        """Unsprung weight of the whole vehicle, lb (twice one side's wheel weights)."""
        weights = [w.weight for w in self.wheels]
        if any(isinstance(x, jax.core.Tracer) for x in weights):
            return 2.0 * sum(weights)
        return jax.device_put(np.float64(2.0 * sum(float(x) for x in weights)))  # as wheel_x

    @property
    def wheel_x(self) -> Float[Array, " N"]:
        """Wheel positions from the CG, ``(N,)`` ft, positive forward."""
        xs = [w.x for w in self.wheels]
        if any(isinstance(x, jax.core.Tracer) for x in xs):
            return jnp.stack(xs)
        # Concrete ones on the host: eager jax operations compile a program each per
        # process (~25 ms apiece, on the path of a cold ``ridejax surface``).
        return jax.device_put(np.stack([np.asarray(x, float) for x in xs]))

    @property
    def wheelbase(self) -> Array:
        """Distance from the front to the rear wheel, ft."""
        x = self.wheel_x
        if isinstance(x, jax.core.Tracer):
            return jnp.max(x) - jnp.min(x)
        x = np.asarray(x)
        return jax.device_put(np.max(x) - np.min(x))

    def tandem_of(self, i: int) -> tuple[int, int] | None:
        """``(tandem index, +1 front / -1 rear)`` for wheel ``i``, or None."""
        for k, t in enumerate(self.tandems):
            if i == t.front:
                return k, 1
            if i == t.front + 1:
                return k, -1
        return None

    def summary(self) -> dict:
        """Plain-number description for printouts (eager)."""
        return {
            "name": self.name,
            "gross_weight_lb": float(self.sprung_weight + self.unsprung_weight),
            "sprung_weight_lb": float(self.sprung_weight),
            "unsprung_weight_lb": float(self.unsprung_weight),
            "pitch_inertia_slug_ft2": float(self.pitch_inertia),
            "wheels_per_side": self.n_wheels,
            "wheel_x_ft": [float(v) for v in np.asarray(self.wheel_x)],
            "tandems": len(self.tandems),
            "sprocket": self.sprocket is not None,
            "hitch": self.hitch is not None,
            "tire_diameter_in": float(self.tire_diameter) * 12.0,
            "leveled": self.leveled,
        }


def physics_only(vehicle: Vehicle) -> Vehicle:
    """The vehicle without its labels (name, card options, printed curve ends).

    Those static fields do not enter the equations but are part of the pytree's
    structure, so a jitted function would recompile for every vehicle name.  Pass
    ``physics_only(v)`` to jitted code that is called for many vehicles.
    """

    def strip(c):
        if isinstance(c, PiecewiseLinear) and c.last_end != 100.0:
            return dataclasses.replace(c, last_end=100.0)
        return c

    v = jax.tree.map(strip, vehicle, is_leaf=lambda c: isinstance(c, PiecewiseLinear))
    return dataclasses.replace(v, name="", options=CardOptions())
