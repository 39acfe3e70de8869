"""Physics of the core model against independent expectations.

* static loads against the moment balance of the weights;
* level road stays at rest;
* the linearised equations (from JAX) equal a hand-derived linear model;
* the simulated frequency response to a small sinusoidal profile equals the
  hand-derived model's transfer function.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import JEEP_CT, JEEP_J, JEEP_K, JEEP_KT, JEEP_WS, JEEP_WU, JEEP_X, jeep
from ridejax.dynamics import EXACT, JaxOps, RoadInput, StaticReference, vector_field
from ridejax.equilibrium import static_equilibrium
from ridejax.integrate import Road, simulate
from ridejax.terrain import Terrain
from ridejax.units import G, MPH


def test_static_loads_equal_moment_balance():
    veh = jeep()
    q, res = static_equilibrium(veh)
    assert float(res) < 1e-8
    xf, xr = JEEP_X
    half = JEEP_WS / 2
    front = half * (-xr) / (xf - xr)
    rear = half * xf / (xf - xr)
    w_wheel = JEEP_WU / 4
    # Tire force = tire rate * deflection (ground at 0, tire deflection = -w).
    np.testing.assert_allclose(-np.asarray(q[2:4]) * JEEP_KT, [front + w_wheel, rear + w_wheel],
                               rtol=1e-10)
    # Spring deflection w - (z + x sin(theta)) carries the sprung share.
    d = np.asarray(q[2:4]) - (q[0] + np.asarray(JEEP_X) * np.sin(q[1]))
    np.testing.assert_allclose(d * JEEP_K, [front, rear], rtol=1e-10)


def test_level_road_stays_at_rest():
    veh = jeep()
    ter = Terrain(np.full(50, 0.37), 1.0, "level")
    traj = simulate(veh, Road(ter, ter), 5 * MPH)
    assert np.max(np.abs(np.asarray(traj.driver_accel))) / G < 1e-6
    assert np.max(np.abs(np.asarray(traj.a))) < 1e-6 * G


def _hand_linear_model(c_s, c_t, speed):
    """M, C, K and road-input matrices of the jeep, written out from the free-body diagrams."""
    m0, j0, mw = JEEP_WS / 2 / G, JEEP_J / 2, JEEP_WU / 4 / G
    x = np.array(JEEP_X)
    M = np.diag([m0, j0, mw, mw])
    K = np.zeros((4, 4))
    C = np.zeros((4, 4))
    for mat, k, kt in ((K, JEEP_K, JEEP_KT), (C, c_s, c_t)):
        for i in range(2):
            # Spring force F_i = k (w_i - z - x_i th): +F_i on z, x_i F_i on th, -F_i on w_i.
            g = np.zeros(4)
            g[0], g[1], g[2 + i] = -1.0, -x[i], 1.0
            mat[0] -= k * g
            mat[1] -= k * x[i] * g
            mat[2 + i] += k * g
            mat[2 + i, 2 + i] += kt  # tire: kt (r_i - w_i) on w_i
    Kr = np.zeros((4, 2))
    Cr = np.zeros((4, 2))
    Kr[2, 0] = Kr[3, 1] = JEEP_KT
    Cr[2, 0] = Cr[3, 1] = c_t
    delay = (x[0] - x) / speed
    return M, C, K, Kr, Cr, delay


def test_jax_linearisation_equals_hand_model():
    c_s = 166.0
    veh = jeep(linear_damper=c_s)
    q0, _ = static_equilibrium(veh)
    zero = jnp.zeros(())
    road = RoadInput(jnp.zeros(2), jnp.zeros(2), zero)
    ref = StaticReference(zero, zero, zero)
    y0 = jnp.concatenate([q0, jnp.zeros(4)])
    jac = np.asarray(jax.jacfwd(vector_field, argnums=1)(0.0, y0, (veh, road, ref, JaxOps(EXACT))))
    M, C, K, *_ = _hand_linear_model(c_s, JEEP_CT, 1.0)
    minv = np.linalg.inv(M)
    expected = np.block([[np.zeros((4, 4)), np.eye(4)], [-minv @ K, -minv @ C]])
    # The static pitch (6.5 mrad) changes moment arms by cos(theta) ~ 1 - 2e-5.
    np.testing.assert_allclose(jac, expected, rtol=1e-4, atol=1e-6 * np.abs(expected).max())


@pytest.mark.parametrize("freq_hz", [1.0, 1.6, 2.5, 9.0])
def test_frequency_response_matches_linear_model(freq_hz):
    c_s = 166.0
    veh = jeep(linear_damper=c_s, diameter_in=0.0)
    speed = 10 * MPH
    amp = 0.05 / 12.0  # 0.05 in keeps every element on its static segment
    dx = 0.02
    length = 40.0 * speed
    s = np.arange(0.0, length, dx)
    omega = 2 * np.pi * freq_hz
    k = omega / speed
    ramp_in = np.clip(s / 20.0, 0, 1)  # ease in to keep the start transient small
    ter = Terrain(amp * ramp_in * np.sin(k * s), dx, "sine")
    traj = simulate(veh, Road(ter, ter), speed)
    t = np.asarray(traj.ts)
    a = np.asarray(traj.driver_accel)
    # Time at which the front wheel is at profile distance s: t = (s + 2 ft) / V.
    sel = (t > 12.0) & (t < 36.0)
    phase = omega * t[sel] - k * 2.0
    basis = np.stack([np.cos(phase), np.sin(phase)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, a[sel], rcond=None)
    sim = complex(coef[1], coef[0])  # a = Im(A e^{j phase}) -> sin coefficient is Re(A)

    M, C, K, Kr, Cr, delay = _hand_linear_model(c_s, JEEP_CT, speed)
    # Front wheel sees amp*sin(phase), rear the same delayed by (x_f - x_r)/V.
    r = amp * np.exp(-1j * omega * delay)
    X = np.linalg.solve(-omega**2 * M + 1j * omega * C + K, (Kr + 1j * omega * Cr) @ r)
    expected = -(omega**2) * (X[0] + veh.driver_x * X[1])
    # Static pitch (cos theta ~ 1 - 2e-5), the linear-interpolated profile ((k dx)^2/8
    # < 1e-4 at 9 Hz) and RK4 at 1 ms (error ~ (omega dt)^4) are all well under 0.5 %.
    assert abs(sim - expected) / abs(expected) < 5e-3


def _layouts_agree(fleet, smoothing):
    from ridejax.dynamics import DEFAULT_SMOOTHING, generalized_forces, n_dof

    ops = JaxOps(EXACT if smoothing == "exact" else DEFAULT_SMOOTHING)
    rng = np.random.default_rng(7)
    ref = StaticReference(jnp.asarray(0.1), jnp.asarray(-0.1), jnp.asarray(0.0))
    for name, veh in fleet.items():
        nd, nw = n_dof(veh), veh.n_wheels

        def value_and_jacobian(y, road, ops, nd=nd, veh=veh):
            def f(y):
                return generalized_forces(y[:nd], y[nd:], road, veh, ref, ops)
            return f(y), jax.jacfwd(f)(y)

        arrays = jax.jit(lambda y, r, veh=veh, vj=value_and_jacobian: vj(y, r, ops))
        by_wheel = jax.jit(lambda y, r, veh=veh, vj=value_and_jacobian: vj(
            y, r, JaxOps(ops.smoothing, wheel_arrays=False)))
        for _ in range(5):
            y = jnp.asarray(np.concatenate([rng.normal(size=nd) * 0.05, rng.normal(size=nd)]))
            road = RoadInput(jnp.asarray(rng.normal(size=nw) * 0.05),
                             jnp.asarray(rng.normal(size=nw)), jnp.asarray(0.2))
            (a, ja), (b, jb) = arrays(y, road), by_wheel(y, road)
            assert float(jnp.max(jnp.abs(a - b))) <= 1e-13 * float(jnp.max(jnp.abs(b))), name
            assert float(jnp.max(jnp.abs(ja - jb))) <= 1e-13 * float(jnp.max(jnp.abs(jb))), name


@pytest.mark.parametrize("smoothing", ["exact", "smoothed"])
def test_wheel_arrays_layout_equals_wheel_by_wheel(smoothing):
    """The JAX layout (every wheel quantity an array, one vmap per wheel structure, curves
    padded with zero slope changes) is the same equations as the wheel-by-wheel one:
    forces and their Jacobian agree to rounding (1e-13 of the largest entry: a sum over
    wheels in another order) on vehicles with tandems, a hitch, a sprocket, one-way and
    missing dampers, curves of different knot counts and six road wheels (tracked6)."""
    import vehicles
    from ridejax.catalog import load_vehicle

    _layouts_agree({"m151a1": load_vehicle("m151a1"), "tracked6": load_vehicle("tracked6"),
                    "truck_tandem_hitch": vehicles.truck_tandem_hitch()}, smoothing)


@pytest.mark.slow  # the wheel-by-wheel Jacobian of 12 wheels compiles for ~20 s
@pytest.mark.parametrize("smoothing", ["exact", "smoothed"])
def test_wheel_arrays_layout_of_the_jeep_spread_to_12_wheels(smoothing):
    """The same on the jeep's wheels spread to 12 (one structure of 12 wheels)."""
    from ridejax.bench_process import spread_wheels
    from ridejax.catalog import load_vehicle

    _layouts_agree({"12 wheels": spread_wheels(load_vehicle("m151a1"), 12)}, smoothing)
