"""Pitch-plane equations of motion, derived from Newton's laws (not transcribed).

The printed equations of TR 12413 are not sign-consistent (see the reading notes); these
are derived afresh with the conventions of :mod:`ridejax.vehicle`: up-positive heights,
front-up pitch, jounce-positive deflections, forward-positive ``x``.

Degrees of freedom ``q`` (``ndof = 2 + N + NT``), all heights in ft, angles in rad:

* ``q[0] = z``: height of the hull reference at the sprung CG;
* ``q[1] = theta``: hull pitch, front up;
* ``q[2 + i] = w_i``: height of wheel ``i`` (its tire touches the ground when
  ``w_i`` is at or below the profile height under it: tire deflection is
  ``r_i - w_i``, with ``r_i`` the bridged profile under the wheel);
* ``q[2 + N + k] = phi_k``: pitch of tandem beam ``k``, front up.

The hull point above wheel ``i`` (its suspension attachment) is at height
``z + x_i sin(theta)``; for a tandem wheel the attachment is its end of the beam,
``z + X_k sin(theta) +/- a_k sin(phi_k)``.  Suspension deflection is
``d_i = w_i - attachment_i`` (jounce positive; the deflection axis is shared by all
wheels as Appendix I requires).  With ``F_i = spring_i(d_i) + damper_i(d'_i)`` (positive
pushes the hull up and the wheel down) and tire force ``T_i >= 0``:

    M  z''      = sum_i F_i + F_sprocket + F_hitch - M g
    J  theta''  = cos(theta) * (sum_i x_att_i F_i + x_s F_sprocket + x_h F_hitch)
    m_i w_i''   = -F_i + T_i - m_i g
    J_k phi_k'' = a_k cos(phi_k) (F_front - F_rear)

where ``M, J`` are half the sprung mass and pitch inertia (one side) and ``x_att`` is
``x_i``, or the pivot position ``X_k`` for a tandem wheel.  The mass matrix is diagonal.

The equations are written once, over a small backend (``ops``) that supplies ``sin``,
``cos``, the contact ramp and curve evaluation; :class:`JaxOps` evaluates them with
``jax.numpy`` (exact or smoothed curves), and the CasADi reference path supplies its own.
One wheel's forces are one function (``_wheel_force``); the scalar backends call it
wheel by wheel, ``jax.numpy`` maps it over arrays of wheels (:class:`WheelArrays`), so
the program XLA compiles stays nearly the same size whatever the wheel count.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._aot import top_level
from .curves import (
    PiecewiseLinear,
    as_prepared,
    knot_abscissae,
    pad_prepared,
    smooth_ramp,
    smooth_step,
)
from .units import G
from .vehicle import Vehicle

__all__ = [
    "Smoothing",
    "EXACT",
    "DEFAULT_SMOOTHING",
    "RoadInput",
    "StaticReference",
    "JaxOps",
    "n_dof",
    "masses",
    "generalized_forces",
    "vector_field",
    "driver_acceleration",
    "point_acceleration",
    "suspension_deflections",
    "WheelArrays",
    "wheel_arrays",
]


@dataclasses.dataclass(frozen=True)
class Smoothing:
    """Half-widths of the smoothed kinks (static configuration).

    Attributes:
        deflection: half-width for curves of a deflection and for tire/sprocket contact,
            ft.  0 gives the exact kinked curves.
        rate: half-width for damper curves (and the one-way damper's switch), ft/s.
        force: half-width of the clip that keeps the total tire force (spring plus
            damper) from pulling, lb.

    The smoothing is the C1 quadratic blend of :func:`ridejax.curves.smooth_ramp`: the
    curve is exact more than one half-width from every knot.
    """

    deflection: float = 0.0
    rate: float = 0.0
    force: float = 0.0

    @property
    def exact(self) -> bool:
        return self.deflection == 0.0 and self.rate == 0.0 and self.force == 0.0


EXACT = Smoothing(0.0, 0.0, 0.0)
"""The exact, kinked curves (``jnp.where``): the classic model."""

DEFAULT_SMOOTHING = Smoothing(deflection=0.01 / 12.0, rate=0.05 / 12.0, force=1.0)
"""Smoothed curves used for gradients: 0.01 in on deflections, 0.05 in/s on rates, 1 lb.

Small enough that the smoothed model's metrics stay within a fraction of a percent of
the exact ones on the Appendix I runs, large enough that the kinks are resolved by the
default 1 ms step (a jounce-stop crossing at 1 ft/s spans the blend in ~1.4 steps).

Faster crossings are not resolved, and then a metric is rough in a design parameter at
a fixed speed: RK4's error across a blend crossed inside one step depends on where the
crossing falls between the samples, so it repeats each time a design change moves the
crossing by one step.  Measured (2026-12-18, issue 13) on the Appendix I jeep over an
80 ft course of 3 in RMS at 18.44 mph, where the rear tire leaves and meets the ground
14 times at 7-115 in/s (11 of the blends crossed in 0.17-0.68 of a step) and the rear
spring hits its jounce stop at 45 in/s: the absorbed power along +-17.4 lb of the rear
spring force at 10 in leaves 1.9e-4 W of quadratic-fit residual and its reverse-mode
derivative spreads by 17 %.  The residual falls with the step, 1.9e-4, 5.1e-5,
1.2e-5 W at 1, 0.5, 0.25 ms, and with the tires' contact blend: 3.8e-5 W at 4x the
width on the tires alone (1.5e-4 W at 4x on the suspension springs alone; unchanged at
4x the rate or force widths); 3.2e-5 W (spread 4.6 %) at 4x the deflection width,
which moves the power by -1.4e-3 W (the limit speed by ~2e-3 mph).  The static
equilibrium and the form of the power mean carry none of it.  Where a gradient must
hold at the design-change scale on such a course, use a shorter step: at 0.25 ms the
6 W speed's implicit-function gradient agrees with re-solved limits of perturbed
vehicles to 2 % on this course and a 60 ft one (``tests/test_surface_gradient.py``),
where a 4x deflection width (+2.0e-2, +3.4e-2), a 4x tire-contact blend alone
(-2.5e-2, -4.0e-2) or 0.5 ms (-2.6e-2 on the 60 ft course) do not.
"""


class RoadInput(NamedTuple):
    """The ground seen by the vehicle at one instant.

    Attributes:
        height: ``(N,)`` (bridged) profile height under each wheel, ft.
        rate: ``(N,)`` its time derivative at the run's speed, ft/s.
        sprocket_height: profile height under the sprocket (raw profile), ft; 0 if none.
    """

    height: Float[Array, " N"]
    rate: Float[Array, " N"]
    sprocket_height: Float[Array, ""]


class StaticReference(NamedTuple):
    """Heights at the static equilibrium that the sprocket and hitch are measured from.

    Attributes:
        sprocket: static height of the sprocket point on the hull, ft.
        hitch: static height of the hitch point on the hull, ft.
        ground: ground height the static equilibrium was found on, ft.
    """

    sprocket: Float[Array, ""]
    hitch: Float[Array, ""]
    ground: Float[Array, ""]


# Serializable with jax.export (ridejax._aot keeps exported programs whose state holds them).
jax.export.register_namedtuple_serialization(RoadInput, serialized_name="ridejax.RoadInput")
jax.export.register_namedtuple_serialization(StaticReference,
                                             serialized_name="ridejax.StaticReference")


# fdlibm's __kernel_sin / __kernel_cos minimax coefficients (|r| <= pi/4, < 1 ulp).
_SIN_C = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
          2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
          -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
# pi/2 in three parts (Cody-Waite), each exact in float64 when multiplied by a small k.
_PIO2 = (1.57079632673412561417e+00, 6.07710050650619224932e-11, 2.02226624879595063154e-21)


@jax.custom_jvp
def sincos(x):
    """``(sin x, cos x)`` from ``jax.numpy`` arithmetic only, within 1 ulp of libm for |x| < pi/4.

    Why not ``jnp.sin``: XLA on CPU lowers a float64 sine to one scalar libm call per
    element, which cannot be vectorized and was about half of a batched RK4 step.  This
    is the classic fdlibm algorithm (Cody-Waite reduction by pi/2, minimax polynomials on
    ``[-pi/4, pi/4]``, quadrant selection), written with elementwise ops so XLA vectorizes
    it.  Within 1 ulp for ``|x| < pi/4`` (every physical pitch angle), within a few ulp
    (absolute error ~2e-16) up to ``|x| ~ 1e5``; the reduction loses accuracy beyond.
    """
    x = jnp.asarray(x)
    k = jnp.round(x * (2.0 / jnp.pi))
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    ps = _SIN_C[5]
    for a in _SIN_C[4::-1]:
        ps = a + z * ps
    pc = _COS_C[5]
    for a in _COS_C[4::-1]:
        pc = a + z * pc
    s = r + r * z * ps
    c = 1.0 - 0.5 * z + z * z * pc
    quadrant = k - 4.0 * jnp.floor(0.25 * k)  # 0, 1, 2, 3
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin = jnp.where(odd, c, s)
    cos = jnp.where(odd, s, c)
    return (jnp.where(quadrant >= 2.0, -sin, sin),
            jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos, cos))


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


def _sin(x):
    return sincos(x)[0]


def _cos(x):
    return sincos(x)[1]


@jax.custom_jvp
def _tangent_barrier(a):
    """Identity; its tangent (hence, in reverse mode, its cotangent) is grouped."""
    return a


@_tangent_barrier.defjvp
def _tangent_barrier_jvp(primals, tangents):
    return primals[0], jax.lax.optimization_barrier(tangents[0])


def unstack(a) -> tuple:
    """The rows of ``a`` (leading axis), by one ``lax.split``.

    Indexing row by row (``a[i]``) transposes, in reverse mode, into one zero-padded
    full-size cotangent per row, summed: 100+ pad kernels per step of the gradient;
    ``split`` transposes into a single concatenate.
    """
    return tuple(jnp.squeeze(p, 0) for p in jax.lax.split(a, [1] * a.shape[0]))


@dataclasses.dataclass(frozen=True)
class JaxOps:
    """``jax.numpy`` backend of the equations of motion.

    Attributes:
        smoothing: the curves' smoothing (:class:`Smoothing`).
        wheel_arrays: evaluate the wheels over arrays (:class:`WheelArrays`: the program
            does not grow with the wheel count; for the static solve, the validation's
            linearisation, anything compiled per vehicle and run once) or wheel by wheel
            (False: the RK4 time loop, where the per-dof scalars of
            :func:`ridejax.integrate.setup_run` vectorize across a batch of runs; the
            arrays layout measured 0.7-0.85x the batched throughput on the jeep and
            0.5x on tracked6).
    """

    smoothing: Smoothing = EXACT
    wheel_arrays: bool = True

    sin = staticmethod(_sin)
    cos = staticmethod(_cos)

    @staticmethod
    def group(values, forward: bool = True):
        """The same values, evaluated together once: a fusion boundary for XLA.

        XLA fuses elementwise producers into every consumer, recomputing them: left
        alone, each wheel's spring and damper were evaluated three times per stage (for
        heave, pitch and the wheel) and the pitch sine once per wheel.  Stacking the
        shared intermediates behind an ``optimization_barrier`` makes them one fused
        kernel whose results are stored and read back.  No effect on values; grad, vmap
        and jit pass through it.  With ``forward=False`` only the tangents (in reverse
        mode: the cotangents) are grouped and the values pass untouched: for
        intermediates whose cotangents feed many others only in the gradient.
        """
        values = tuple(values)
        if not values:
            return values
        barrier = jax.lax.optimization_barrier if forward else _tangent_barrier
        return unstack(barrier(jnp.stack(values)))

    def ramp(self, u, kind: str = "deflection"):
        return smooth_ramp(u, self._w(kind))

    def step(self, u, kind: str = "deflection"):
        return smooth_step(u, self._w(kind))

    def curve(self, c: PiecewiseLinear, u, kind: str):
        return c(u, self._w(kind))

    def _w(self, kind: str) -> float:
        return getattr(self.smoothing, kind)

    @staticmethod
    def stack(xs):
        return jnp.stack(xs)


def n_dof(vehicle: Vehicle) -> int:
    """Number of degrees of freedom: hull heave and pitch, each wheel, each tandem."""
    return 2 + vehicle.n_wheels + len(vehicle.tandems)


def masses(vehicle: Vehicle, arrays: WheelArrays | None = None) -> Float[Array, " ndof"]:
    """Diagonal of the mass matrix, ``(ndof,)``: slug for heights, slug-ft^2 for angles.

    ``arrays``: the vehicle's :func:`wheel_arrays`, if the caller has them: the wheel
    masses are then one array operation, not one per wheel (the same values).
    """
    hull = [vehicle.sprung_weight / (2.0 * G), vehicle.pitch_inertia / 2.0]
    beams = [t.inertia for t in vehicle.tandems]
    if arrays is not None:
        parts = [jnp.stack([jnp.asarray(v, dtype=float) for v in hull]),
                 jnp.asarray(arrays.weight, dtype=float) / G]
        if beams:
            parts.append(jnp.stack([jnp.asarray(v, dtype=float) for v in beams]))
        return jnp.concatenate(parts)
    m = hull + [w.weight / G for w in vehicle.wheels] + beams
    return jnp.stack([jnp.asarray(v, dtype=float) for v in m])


def pitch_trig(q, vehicle: Vehicle, ops):
    """``(sin, cos)`` of the hull pitch and of each tandem beam's pitch, evaluated once."""
    n = vehicle.n_wheels
    angles = [q[1]] + [q[2 + n + k] for k in range(len(vehicle.tandems))]
    values = []
    for a in angles:
        values += [ops.sin(a), ops.cos(a)]
    group = getattr(ops, "group", None)
    if group is not None:
        values = group(values)
    return [(values[2 * j], values[2 * j + 1]) for j in range(len(angles))]


def _attachments(q, v, vehicle: Vehicle, ops, trig=None):
    """Height, rate and moment arm (horizontal x) of each wheel's suspension attachment."""
    z = q[0]
    zd, thd = v[0], v[1]
    n = vehicle.n_wheels
    trig = pitch_trig(q, vehicle, ops) if trig is None else trig
    s, c = trig[0]
    out = []
    for i, w in enumerate(vehicle.wheels):
        tw = vehicle.tandem_of(i)
        if tw is None:
            out.append((z + w.x * s, zd + w.x * c * thd, w.x))
        else:
            k, sign = tw
            t = vehicle.tandems[k]
            phid = v[2 + n + k]
            s_phi, c_phi = trig[1 + k]
            h = z + t.pivot_x * s + sign * t.arm * s_phi
            hd = zd + t.pivot_x * c * thd + sign * t.arm * c_phi * phid
            out.append((h, hd, t.pivot_x))
    return out


def suspension_deflections(q, v, vehicle: Vehicle, ops=JaxOps(), arrays=None):
    """Deflection (ft) and deflection rate (ft/s) of each suspension, jounce positive.

    ``arrays``: as for :func:`generalized_forces`.
    """
    n = vehicle.n_wheels
    if isinstance(ops, JaxOps) and ops.wheel_arrays:
        arrays = wheel_arrays(vehicle) if arrays is None else arrays
        h, hd = _attachment_arrays(q, v, vehicle, pitch_trig(q, vehicle, ops), arrays)
        return _wheels_of(q, n) - h, _wheels_of(v, n) - hd
    att = _attachments(q, v, vehicle, ops)
    d = [q[2 + i] - att[i][0] for i in range(n)]
    dd = [v[2 + i] - att[i][1] for i in range(n)]
    return ops.stack(d), ops.stack(dd)


def generalized_forces(q, v, road: RoadInput, vehicle: Vehicle, ref: StaticReference, ops,
                       arrays=None):
    """Generalized forces ``(ndof,)`` (lb, or lb-ft for angles), gravity included.

    ``arrays``: the vehicle's :func:`wheel_arrays`, when a caller that evaluates the
    forces many times (a solver loop) made them once; ``jax.numpy`` backend only.
    """
    return forces_given_trig(q, v, road, vehicle, ref, ops, pitch_trig(q, vehicle, ops), arrays)


def _wheel_force(w, d, dd, td, tdd, ops):
    """One wheel's suspension force (lb, positive pushes the hull up and the wheel down)
    and tire force (lb, >= 0), at suspension deflection ``d`` (ft, jounce +) and rate
    ``dd`` (ft/s), tire deflection ``td`` (ft) and rate ``tdd`` (ft/s)."""
    f = ops.curve(w.spring, d, "deflection")
    if w.damper is not None:
        rate = dd if w.damper.two_way else ops.ramp(dd, "rate")
        f = f + ops.curve(w.damper.curve, rate, "rate")
    # Tire: deflection r - w; it only pushes, and its damper acts only in contact.
    contact = ops.ramp(td, "deflection")
    t_force = ops.curve(w.tire_spring, contact, "deflection") + ops.step(
        td, "deflection"
    ) * ops.curve(w.tire_damper, tdd, "rate")
    return f, ops.ramp(t_force, "force")


def forces_given_trig(q, v, road, vehicle, ref, ops, trig, arrays=None):
    """:func:`generalized_forces` given the pitch angles' ``(sin, cos)`` (see ``pitch_trig``).

    The same equations in two layouts: wheel by wheel (the CasADi reference, the NumPy
    baseline: scalar backends), and over arrays of wheels for ``jax.numpy``
    (:func:`_forces_over_wheels`, with ``arrays`` the vehicle's :func:`wheel_arrays`
    when the caller made them once), so that the program XLA compiles does not grow
    with the wheel count.
    """
    if isinstance(ops, JaxOps) and ops.wheel_arrays:
        arrays = wheel_arrays(vehicle) if arrays is None else arrays
        return _forces_over_wheels(q, v, road, vehicle, ref, ops, trig, arrays)
    n = vehicle.n_wheels
    att = _attachments(q, v, vehicle, ops, trig)
    group = getattr(ops, "group", None)
    defl = [q[2 + i] - att[i][0] for i in range(n)] + [v[2 + i] - att[i][1] for i in range(n)]
    if group is not None:
        # Only the gradient needs these grouped: their cotangents feed every state's.
        defl = group(defl, forward=False)
    f_susp, t_forces = [], []
    for i, w in enumerate(vehicle.wheels):
        f, t = _wheel_force(w, defl[i], defl[n + i], road.height[i] - q[2 + i],
                            road.rate[i] - v[2 + i], ops)
        f_susp.append(f)
        t_forces.append(t)
    if group is not None:
        # Each force feeds heave, pitch and its wheel: evaluate it once, not three times.
        both = group(f_susp + t_forces)
        f_susp, t_forces = list(both[:n]), list(both[n:])
    f_heave = -(vehicle.sprung_weight / 2.0)
    moment = 0.0
    f_wheel = []
    for i, w in enumerate(vehicle.wheels):
        f_heave = f_heave + f_susp[i]
        moment = moment + att[i][2] * f_susp[i]
        f_wheel.append(-f_susp[i] + t_forces[i] - w.weight)
    f_heave, moment = _hull_extras(q, v, road, vehicle, ref, ops, trig, f_heave, moment)
    f_beam = [t.arm * trig[1 + k][1] * (f_susp[t.front] - f_susp[t.front + 1])
              for k, t in enumerate(vehicle.tandems)]
    return ops.stack([f_heave, moment * trig[0][1], *f_wheel, *f_beam])


def _hull_extras(q, v, road, vehicle, ref, ops, trig, f_heave, moment):
    """Heave force and pitch moment with the sprocket's and the hitch's added."""
    z, zd, thd = q[0], v[0], v[1]
    s, c = trig[0]
    if vehicle.sprocket is not None:
        sp = vehicle.sprocket
        gap = sp.clearance + (z + sp.x * s - ref.sprocket) - (road.sprocket_height - ref.ground)
        f_sp = sp.rate * ops.ramp(-gap, "deflection")
        f_heave = f_heave + f_sp
        moment = moment + sp.x * f_sp
    if vehicle.hitch is not None:
        hi = vehicle.hitch
        f_h = -hi.rate * (z + hi.x * s - ref.hitch) - hi.damping * (zd + hi.x * c * thd)
        f_heave = f_heave + f_h
        moment = moment + hi.x * f_h
    return f_heave, moment


def _wheels_of(x, n: int):
    """Entries ``2 .. 2 + n`` of a state (a tuple of per-dof scalars, or an array), as
    an ``(n,)`` array."""
    return jnp.stack(x[2 : 2 + n]) if isinstance(x, tuple) else x[2 : 2 + n]


def _forces_over_wheels(q, v, road, vehicle, ref, ops, trig, arrays):
    """:func:`forces_given_trig` with every per-wheel quantity an ``(N,)`` array.

    The wheels are evaluated by one ``jax.vmap`` of :func:`_wheel_force` per group of
    wheels with the same structure (curves padded to a common knot count with zero
    slope changes, which add exact zeros), so a vehicle of identical road wheels is one
    group whatever their number.  The fusion boundaries of :meth:`JaxOps.group` hold the
    deflections' cotangents and the forces, as in the wheel-by-wheel layout.
    """
    n = vehicle.n_wheels
    c = trig[0][1]
    h, hd = _attachment_arrays(q, v, vehicle, trig, arrays)
    w_q, w_v = _wheels_of(q, n), _wheels_of(v, n)
    # Only the gradient needs these grouped: their cotangents feed every state's.
    d, dd = ops.group([w_q - h, w_v - hd], forward=False)
    f_susp, t_forces = arrays.over(lambda w, *u: _wheel_force(w, *u, ops), d, dd,
                                   road.height - w_q, road.rate - w_v)
    # Each force feeds heave, pitch and its wheel: evaluate it once, not three times.
    f_susp, t_forces = ops.group([f_susp, t_forces])
    f_heave = -(vehicle.sprung_weight / 2.0) + jnp.sum(f_susp)
    moment = jnp.sum(arrays.x_att * f_susp)
    f_heave, moment = _hull_extras(q, v, road, vehicle, ref, ops, trig, f_heave, moment)
    parts = [jnp.stack([f_heave, moment * c]), -f_susp + t_forces - arrays.weight]
    if vehicle.tandems:
        parts.append(jnp.stack([t.arm * trig[1 + k][1] * (f_susp[t.front] - f_susp[t.front + 1])
                                for k, t in enumerate(vehicle.tandems)]))
    return jnp.concatenate(parts)


def _attachment_arrays(q, v, vehicle: Vehicle, trig, arrays):
    """:func:`_attachments` as ``(N,)`` arrays: height (ft) and rate (ft/s)."""
    n = vehicle.n_wheels
    z, zd, thd = q[0], v[0], v[1]
    s, c = trig[0]
    h = z + arrays.x_att * s
    hd = zd + arrays.x_att * c * thd
    if vehicle.tandems:
        # A tandem wheel hangs from its end of the beam: +-a sin(phi) from the pivot.
        # Per beam, then gathered to the wheels (row 0: a zero for the wheels on none),
        # so the program has one gather, not one term per wheel.
        nt = len(vehicle.tandems)
        zero = jnp.zeros(())
        s_phi = jnp.stack([zero] + [trig[1 + k][0] for k in range(nt)])
        c_phi_rate = jnp.stack([zero] + [trig[1 + k][1] * v[2 + n + k] for k in range(nt)])
        beam = np.asarray(arrays.beam)
        h = h + arrays.arm * s_phi[beam]
        hd = hd + arrays.arm * c_phi_rate[beam]
    return h, hd


class WheelArrays(eqx.Module):
    """A vehicle's per-wheel constants as arrays over the wheels, made once per run.

    Attributes:
        x: ``(N,)`` wheel positions from the CG, ft, positive forward.
        x_att: ``(N,)`` moment arm of each suspension (its ``x``, or its tandem's pivot),
            ft.
        weight: ``(N,)`` unsprung weights, lb.
        arm: ``(N,)`` signed beam arm of a tandem wheel (+a front, -a rear), 0 for the
            others, ft.
        groups: the wheels of each structure, stacked (:func:`wheel_groups`).
        knots: ``(2N, K)`` the knot abscissae of each suspension spring, then of each
            tire spring with its contact (0) first, NaN-padded to the longest, ft: where
            the static forces bend (:func:`ridejax.equilibrium.static_equilibrium`).
        indices: the wheel indices of each group (static).
        beam: for each wheel, ``1 + k`` for a wheel of tandem ``k``, 0 for the others
            (static).
    """

    x: Array
    x_att: Array
    weight: Array
    arm: Array
    groups: tuple
    knots: Array
    indices: tuple = eqx.field(static=True)
    beam: tuple = eqx.field(static=True, default=())

    def over(self, fun, *arrays):
        """``fun(wheel, *row)`` for every wheel by one ``jax.vmap`` per group; ``arrays``
        and the results are ``(N,)`` (or pytrees of them), in wheel order."""
        vfun = jax.vmap(fun)
        if len(self.groups) == 1:
            return vfun(self.groups[0], *arrays)
        outs, order = [], []
        for idx, stacked in zip(self.indices, self.groups, strict=True):
            sel = np.asarray(idx)
            outs.append(vfun(stacked, *jax.tree.map(lambda a: a[sel], arrays)))
            order += list(idx)
        back = np.argsort(np.asarray(order))
        return jax.tree.map(lambda *xs: jnp.concatenate(xs)[back], *outs)


def wheel_arrays(vehicle: Vehicle) -> WheelArrays:
    """The :class:`WheelArrays` of ``vehicle`` (make it outside a time loop: the stacking
    is then done once, not at every stage).

    Called eagerly (no trace active: the eager entry points, e.g.
    :func:`ridejax.equilibrium.solve_static`) they are made with NumPy, on the host: a
    program that takes them as an argument then has no per-wheel operation at all (it
    does not see each wheel's leaves), and no small eager XLA program is compiled to
    stack them.  Under a trace (jit, vmap, grad; a concrete vehicle closed over
    included) they are made with ``jax.numpy``, inside the traced program, as before
    (differentiable; the program XLA compiles is the one it was).  The values are the
    same either way (the same IEEE operations).
    """
    xp = np if top_level() and not _traced(vehicle) else jnp
    if xp is np:
        # Building them costs ~2 ms a wheel in Python (module constructions); an eager
        # ride asks for them several times (static solve, validation, the blocks), so
        # the last few are kept, keyed by the vehicle's values (its structure and every
        # leaf's bytes: ~2 ms to read at 12 wheels a side).
        vehicle = jax.tree.map(np.asarray, vehicle)
        return host_cached(_HOST_ARRAYS, vehicle, lambda: _wheel_arrays(vehicle, np))
    return _wheel_arrays(vehicle, jnp)


# The host WheelArrays last made (see wheel_arrays): NumPy arrays never written to.
_HOST_ARRAYS: dict = {}

_HOST_KEEP = 8
"""How many host results :func:`host_cached` keeps per table (the last made)."""


def host_float(x) -> float:
    """A concrete scalar (Python, NumPy or JAX) as a Python float, for checks and
    messages made on the host."""
    return float(np.asarray(x, dtype=float))


def host_key(tree) -> tuple:
    """A dict key for a concrete pytree's values: its structure and every leaf's shape,
    dtype and bytes (~2 ms to read at 12 wheels a side).  Two trees with equal keys
    hold bitwise-equal leaves, so anything computed from one serves the other."""
    leaves, structure = jax.tree.flatten(jax.tree.map(np.asarray, tree))
    return structure, tuple((x.shape, x.dtype.str, x.tobytes()) for x in leaves)


def host_cached(table: dict, tree, make):
    """``make()``, kept in ``table`` under :func:`host_key` of ``tree`` (concrete).

    For what eager callers build on the host from a vehicle, several times per call
    (the stacked wheels, the validation's stiffest wheels): a second call with the same
    values takes the first result (never written to) instead of building it again.
    The last :data:`_HOST_KEEP` are kept, the oldest dropped first.  A result holding
    tracers (``make`` called inside a caller's ``jit``: a concrete vehicle closed over)
    is returned, not kept: a later eager call would get that trace's leaked values.
    """
    key = host_key(tree)
    hit = table.get(key)
    if hit is None:
        hit = make()
        if _traced(hit):  # made under a caller's trace (jax.numpy): not a host result
            return hit
        table[key] = hit
        while len(table) > _HOST_KEEP:
            table.pop(next(iter(table)))
    return hit


def _wheel_arrays(vehicle: Vehicle, xp) -> WheelArrays:
    """:func:`wheel_arrays` made with ``xp`` (``numpy`` or ``jax.numpy``), uncached."""
    x_att, arm, beam = [], [], []
    for i, w in enumerate(vehicle.wheels):
        tw = vehicle.tandem_of(i)
        if tw is None:
            x_att.append(w.x)
            arm.append(xp.zeros(()))
            beam.append(0)
        else:
            t = vehicle.tandems[tw[0]]
            x_att.append(t.pivot_x)
            arm.append(tw[1] * t.arm)
            beam.append(1 + tw[0])
    groups = wheel_groups(vehicle.wheels, xp)
    return WheelArrays(xp.stack([w.x for w in vehicle.wheels]), xp.stack(x_att),
                       xp.stack([w.weight for w in vehicle.wheels]), xp.stack(arm), tuple(g for _, g in groups),
                       _knot_rows(vehicle.wheels, xp), tuple(tuple(i) for i, _ in groups),
                       tuple(beam))


def _traced(tree) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(tree))


def _knot_rows(wheels, xp):
    """:attr:`WheelArrays.knots`: each spring's knots, then each tire's (0 first)."""
    rows = [knot_abscissae(w.spring, xp) for w in wheels]
    rows += [xp.concatenate([xp.zeros(1), knot_abscissae(w.tire_spring, xp)]) for w in wheels]
    width = max(r.shape[0] for r in rows)
    return xp.stack([xp.concatenate([r, xp.full(width - r.shape[0], xp.nan)]) for r in rows])


def wheel_groups(wheels, xp=jnp) -> list[tuple[list[int], object]]:
    """The wheels in groups of one structure: ``[(indices, stacked wheel), ...]``.

    Every curve is in ramp-sum form, padded to the largest knot count of its kind on
    the vehicle (:func:`ridejax.curves.pad_prepared`: same values), so wheels differ in
    structure only by their damper (none, one-way, two-way).  The stacked wheel has
    every leaf with a leading axis of the group's size, for ``jax.vmap``.  ``xp``:
    ``jax.numpy``, or ``numpy`` for concrete wheels (:func:`wheel_arrays`).
    """
    uniform = _uniform_wheels(wheels, xp)
    groups: dict = {}
    for i, w in enumerate(uniform):
        key = (jax.tree.structure(w), tuple(np.shape(x) for x in jax.tree.leaves(w)))
        groups.setdefault(key, []).append(i)
    return [(idx, jax.tree.map(lambda *xs: xp.stack(xs), *[uniform[i] for i in idx]))
            for idx in groups.values()]


def _uniform_wheels(wheels, xp=jnp):
    """The wheels with every curve in ramp-sum form (:class:`ridejax.curves.PreparedCurve`),
    each kind of curve padded to the largest knot count of its kind on the vehicle."""
    kinds = ("spring", "damper", "tire_spring", "tire_damper")

    def curve(w, kind):
        if kind == "damper":
            return None if w.damper is None else w.damper.curve
        return getattr(w, kind)

    prepared = [{k: None if curve(w, k) is None else as_prepared(curve(w, k), xp) for k in kinds}
                for w in wheels]
    top = {k: max((len(p[k].knots) for p in prepared if hasattr(p[k], "knots")), default=0)
           for k in kinds}
    out = []
    for w, p in zip(wheels, prepared, strict=True):
        padded = {k: pad_prepared(p[k], top[k]) for k in kinds}
        damper = (None if w.damper is None
                  else dataclasses.replace(w.damper, curve=padded["damper"]))
        out.append(dataclasses.replace(w, spring=padded["spring"], damper=damper,
                                       tire_spring=padded["tire_spring"],
                                       tire_damper=padded["tire_damper"]))
    return out


def vector_field(t, y, args):
    """``dy/dt`` for ``y = concat(q, v)``; diffrax's ``(t, y, args)`` signature.

    Args:
        t: time, s (unused: the road input carries the time dependence).
        y: ``(2 ndof,)`` positions then velocities.
        args: ``(vehicle, road, ref, ops)`` with ``road`` a :class:`RoadInput` at ``t``,
            optionally a fifth entry, the vehicle's :class:`WheelArrays` (as for
            :func:`generalized_forces`: the wheels then read from them).
    """
    vehicle, road, ref, ops, *wheels = args
    arrays = wheels[0] if wheels else None
    nd = y.shape[0] // 2
    q, v = y[:nd], y[nd:]
    a = generalized_forces(q, v, road, vehicle, ref, ops, arrays) / masses(vehicle, arrays)
    return jnp.concatenate([v, a])


def driver_acceleration(q, v, a, vehicle: Vehicle, x=None, y=None):
    """Vertical acceleration (ft/s^2) of a hull point, by default the driver's station.

    The point at ``(x, y)`` from the CG (ft) is at height ``z + x sin(theta) + y cos(theta)``;
    its acceleration includes the pitch-rate (centripetal) terms.  Works on single
    states or on stacked time histories (last axis = dof).
    """
    x = vehicle.driver_x if x is None else x
    y = vehicle.driver_y if y is None else y
    return point_acceleration(q[..., 1], v[..., 1], a[..., 0], a[..., 1], x, y)


def point_acceleration(theta, theta_dot, z_ddot, theta_ddot, x, y):
    """Vertical acceleration (ft/s^2) of the hull point ``(x, y)`` ft from the CG.

    Args:
        theta, theta_dot, theta_ddot: hull pitch (rad), rate (rad/s), acceleration
            (rad/s^2).
        z_ddot: CG vertical acceleration, ft/s^2.
        x, y: the point, ft (forward, up).
    """
    s, c = sincos(theta)
    return point_acceleration_given_trig(s, c, theta_dot, z_ddot, theta_ddot, x, y)


def point_acceleration_given_trig(s, c, theta_dot, z_ddot, theta_ddot, x, y):
    """:func:`point_acceleration` given ``s, c`` = sin, cos of the pitch."""
    return (z_ddot + x * (c * theta_ddot - s * theta_dot**2)
            - y * (s * theta_ddot + c * theta_dot**2))
