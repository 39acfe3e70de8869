"""Static equilibrium on springs with a falling segment.

Independent checks:

* the two-wheel jeep is statically determinate: its spring loads are the moment balance
  of WS/2 about the wheels, whatever the curves, and each deflection is read off the
  curve by hand (first segment, or the jounce stop past the knot at 6 in);
* "loaded from zero deflection" is defined physically, as the end of a slow loading:
  for the six-wheel (indeterminate) vehicle the reference is an explicit overdamped
  flow ``M q' = F(q) - (1 - lambda(t)) F(0)`` with the load ``lambda`` ramped from 0 to 1
  (a ``lax.scan`` of Euler steps over ``generalized_forces``, nothing of
  ``ridejax.equilibrium``);
* the gradient on the stop branch against the hand derivative of the stop's deflection.

The reproduction (Appendix I jeep, both springs x = [0, 4.9, 6] in, y = [0, y1, 500] lb):
with y1 = 700.7 lb the front (645.2 lb) stays at 4.512 in and the rear (709.8 lb, past
the peak) snaps to 6.050 in on the stop; with y1 = 600 lb both are on the stop.  Before
the globalized solve the rear stalled at 4.963 in with ~69 lb unbalanced.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax import validate
from ridejax.curves import PiecewiseLinear
from ridejax.dynamics import (
    JaxOps,
    RoadInput,
    StaticReference,
    generalized_forces,
    masses,
    suspension_deflections,
)
from ridejax.equilibrium import static_equilibrium
from ridejax.errors import InputError, ModelWarning
from ridejax.units import INCH

STOP = 50400.0  # lb/ft, the Appendix I jounce stop (the last slope)
RATE = 1716.0  # lb/ft, the Appendix I spring (143 lb/in)
# The solve is exact to round-off on linear segments: 1e-9 lb unbalanced at most, so a
# deflection within 1e-9 lb / 1716 lb/ft ~ 6e-13 ft; 1e-10 ft leaves room for the pitch's
# sine and the tire's share in the round-off.
DEFL_TOL_FT = 1e-10

_solve = eqx.filter_jit(static_equilibrium)


@pytest.fixture(scope="module")
def jeep():
    return ridejax.load_vehicle("m151a1")


def _with_springs(vehicle, springs):
    wheels = tuple(dataclasses.replace(w, spring=s) for w, s in zip(vehicle.wheels, springs,
                                                                    strict=True))
    return dataclasses.replace(vehicle, wheels=wheels)


def _falling(y1: float) -> PiecewiseLinear:
    """The reproduction's spring: 0 -> y1 lb at 4.9 in, down to 500 lb at 6 in, then the stop."""
    return PiecewiseLinear(jnp.array([0.0, 4.9, 6.0]) * INCH, jnp.array([0.0, y1, 500.0]),
                           RATE, STOP)


def _hand_loads(v) -> tuple[float, float]:
    """Front and rear spring loads, lb: WS/2 balanced about the two wheels."""
    xf, xr = (float(w.x) for w in v.wheels)
    half = float(v.sprung_weight) / 2.0
    return half * (-xr) / (xf - xr), half * xf / (xf - xr)


def _deflections(v):
    q, res = _solve(v)
    d, _ = suspension_deflections(q, jnp.zeros_like(q), v)
    return np.asarray(d), float(res), np.asarray(q)


def test_rear_past_the_peak_snaps_to_the_stop_front_keeps_its_first_segment(jeep):
    veh = _with_springs(jeep, [_falling(700.7)] * 2)
    front, rear = _hand_loads(jeep)
    assert front < 700.7 < rear  # the case: one wheel under the peak, one past it
    d, res, _ = _deflections(veh)
    # Front: on the first segment.  (The load also balances on the falling segment and on
    # the stop, 0.5 ft + (645.2 - 500) / 50400: the reachable state is the first one.)
    d_front = front / RATE
    d_rear = 0.5 + (rear - 500.0) / STOP
    np.testing.assert_allclose(d, [d_front, d_rear], rtol=0, atol=DEFL_TOL_FT)
    assert res < 1e-9
    np.testing.assert_allclose(d / INCH, [4.512, 6.050], atol=5e-4)  # the numbers


def test_both_loads_past_the_peak_put_both_wheels_on_the_stop(jeep):
    veh = _with_springs(jeep, [_falling(600.0)] * 2)
    front, rear = _hand_loads(jeep)
    assert 600.0 < front < rear
    d, res, _ = _deflections(veh)
    np.testing.assert_allclose(d, [0.5 + (front - 500.0) / STOP, 0.5 + (rear - 500.0) / STOP],
                               rtol=0, atol=DEFL_TOL_FT)
    assert res < 1e-9


def test_rising_springs_keep_the_hand_static_state(jeep):
    # The shipped jeep: 1716 lb/ft to the 10 in stop, 8100 lb/ft tires; both static loads
    # on the first segment, so deflection = load / rate, tire = (load + wheel) / rate.
    front, rear = _hand_loads(jeep)
    d, res, q = _deflections(jeep)
    np.testing.assert_allclose(d, [front / RATE, rear / RATE], rtol=0, atol=DEFL_TOL_FT)
    kt = float(jeep.wheels[0].tire_spring.slope_lo)
    wheel = [float(w.weight) for w in jeep.wheels]
    np.testing.assert_allclose(-q[2:4], [(front + wheel[0]) / kt, (rear + wheel[1]) / kt],
                               rtol=0, atol=DEFL_TOL_FT)
    assert res < 1e-9


def _slow_loading(vehicle, n_ramp=400_000, n_settle=100_000, dt=2e-5):
    """End of the overdamped flow ``M q' = F(q) - (1 - lambda) F(0)``, lambda 0 -> 1.

    Explicit Euler from zero deflection; ``dt`` is inside the stability limit
    ``2 / (72000 lb/ft / 10.9 slug) = 3e-4`` of the stiffest element (a stop-loaded
    road wheel), and the ramp is ~1000 relaxation times of the slowest mode, so the
    state follows the quasi-static loading path and snaps through as a damped vehicle
    would.
    """
    bare = dataclasses.replace(vehicle, sprocket=None, hitch=None)
    nw, nd = bare.n_wheels, 2 + bare.n_wheels + len(bare.tandems)
    zero = jnp.zeros(())
    road = RoadInput(jnp.zeros(nw), jnp.zeros(nw), zero)
    ref = StaticReference(zero, zero, zero)

    def force(q):
        return generalized_forces(q, jnp.zeros(nd), road, bare, ref, JaxOps())

    inv_m = 1.0 / masses(bare)
    f_start = force(jnp.zeros(nd))

    def step(q, k):
        lam = jnp.minimum(k / n_ramp, 1.0)
        return q + dt * inv_m * (force(q) - (1.0 - lam) * f_start), None

    q, _ = jax.lax.scan(step, jnp.zeros(nd), jnp.arange(n_ramp + n_settle, dtype=float))
    return q, float(jnp.max(jnp.abs(force(q))))


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_indeterminate_vehicle_ends_where_slow_loading_does():
    # Six road wheels, loads not fixed by statics.  Front three: falling past 4050 lb at
    # 9 in; rear three: past 3375 lb at 7.5 in.  Loading, the rear three pass their peak,
    # shed load to the front ones, and end on or at their stops; the front ones stay on
    # the first segment (other equilibria exist, e.g. with fronts on their stops).
    tr = ridejax.load_vehicle("tracked6")
    k, stop = 5400.0, 72000.0
    front = PiecewiseLinear(jnp.array([0.0, 9.0, 10.0]) * INCH, jnp.array([0.0, 4050.0, 3500.0]),
                            k, stop)
    rear = PiecewiseLinear(jnp.array([0.0, 7.5, 8.5]) * INCH, jnp.array([0.0, 3375.0, 3000.0]),
                           k, stop)
    veh = _with_springs(tr, [front] * 3 + [rear] * 3)
    q_ref, res_ref = _slow_loading(veh)
    d_ref, _ = suspension_deflections(q_ref, jnp.zeros_like(q_ref), veh)
    d, res, _ = _deflections(veh)
    assert res < 1e-9 and res_ref < 1e-6
    assert np.all(d[:3] < 9.0 * INCH) and np.all(d[4:] > 8.5 * INCH)  # the case is mixed
    # The flow's own residual (< 1e-6 lb) over the softest rate (5400 lb/ft) bounds its
    # distance from its equilibrium: ~2e-10 ft.
    np.testing.assert_allclose(d, np.asarray(d_ref), rtol=0, atol=1e-9)


def test_gradient_on_the_stop_branch_is_the_hand_derivative(jeep):
    # Rear deflection on the stop: 0.5 + (WS/2 * xf/(xf - xr) - 500) / 50400, so
    # d/dWS = xf / (2 (xf - xr) 50400); the front's, on the first segment, -xr / (...) / 1716.
    veh = _with_springs(jeep, [_falling(700.7)] * 2)
    xf, xr = (float(w.x) for w in jeep.wheels)

    def deflections(ws):
        v = dataclasses.replace(veh, sprung_weight=ws)
        q, _ = static_equilibrium(v)
        return suspension_deflections(q, jnp.zeros_like(q), v)[0]

    jac = jax.jit(jax.jacrev(deflections))(jnp.asarray(float(jeep.sprung_weight)))
    expected = [-xr / (2 * (xf - xr)) / RATE, xf / (2 * (xf - xr)) / STOP]
    # Exact on linear segments up to round-off: 1e-9 relative.
    np.testing.assert_allclose(np.asarray(jac), expected, rtol=1e-9)


def test_vmap_over_vehicles_equals_each_alone(jeep):
    # One lane snaps one wheel, the other both: different step counts in one loop.
    vehs = [_with_springs(jeep, [_falling(y1)] * 2) for y1 in (700.7, 600.0)]
    batch = jax.tree.map(lambda *a: jnp.stack(a), *vehs)
    q_b, res_b = jax.jit(jax.vmap(static_equilibrium))(batch)
    for i, v in enumerate(vehs):
        q, res = _solve(v)
        # The batched loop runs the finished lane idle (its state frozen): the same steps.
        np.testing.assert_allclose(np.asarray(q_b[i]), np.asarray(q), rtol=0, atol=1e-13)
        assert float(res_b[i]) < 1e-9


def test_no_equilibrium_still_names_the_spring(jeep):
    # Falls from 600 lb to 500 lb and then stays flat: the 645 lb front share is never
    # reached, so there is no static state at all.
    flat = PiecewiseLinear(jnp.array([0.0, 4.9, 6.0]) * INCH, jnp.array([0.0, 600.0, 500.0]),
                           RATE, 0.0)
    with pytest.raises(InputError) as ei, pytest.warns(ModelWarning, match="negative slope"):
        validate.validate_vehicle(_with_springs(jeep, [flat] * 2), file="v.veh")
    assert ei.value.field == "wheel 1 spring" and "never exceeds 600 lb" in str(ei.value)
