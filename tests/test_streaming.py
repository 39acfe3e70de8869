"""In-loop metrics (ridejax.streaming) against the offline metrics of the stored run.

The reference is the other code path: ``simulate(..., save="all")`` stores every
sample, then ``sweep.ride_metrics`` filters and reduces the stored signal, and
``validate.run_status`` checks every stored sample.  Both paths integrate with the same
step; they differ in where the filters run and in the order of the final sums, so
they agree to float64 rounding: a sum of <= 2e4 terms in another order moves by
~n * eps ~ 4e-12 relative at worst, hence ``RTOL = 1e-11``.
"""

import jax
import numpy as np
import pytest
import vehicles

import ridejax
from ridejax import metrics, sweep, validate
from ridejax.dynamics import DEFAULT_SMOOTHING
from ridejax.integrate import make_road, simulate
from ridejax.streaming import simulate_metrics
from ridejax.terrain import Terrain
from ridejax.units import INCH, MPH

RTOL = 1e-11


@pytest.mark.parametrize("make, terrain, mph", [
    (lambda: ridejax.load_vehicle("m151a1"), "BUMPS3", 10.0),
    # sprocket, six wheels; tandems and the hitch: 44 s and 29 s, so in the slow set
    pytest.param(vehicles.tracked6, "ROUND6", 8.3, marks=pytest.mark.slow),
    pytest.param(vehicles.truck_tandem_hitch, None, 12.7, marks=pytest.mark.slow),
])
def test_streaming_equals_the_stored_run(make, terrain, mph):
    veh = make()
    ter = ridejax.load_terrain(terrain) if terrain else vehicles.random_terrain(2.0)
    road = make_road(veh, ter)
    tr = simulate(veh, road, mph * MPH)
    offline = sweep.ride_metrics(tr)
    status = validate.run_status(tr)
    online = jax.jit(lambda s: simulate_metrics(veh, road, s, n_steps=tr.ts.shape[0]))(
        mph * MPH)
    for k in sweep.METRICS:
        np.testing.assert_allclose(float(online[k]), float(offline[k]), rtol=RTOL, atol=0,
                                   err_msg=k)
    assert float(online["run_ok"]) == 1.0 == float(status.ok)
    assert np.isinf(float(online["first_bad_time_s"]))


def test_every_dof_is_checked_not_only_the_driver():
    # A 27 ft spike flings a wheel past 1000 g while the driver's acceleration stays
    # below the limit: the lean (driver-only) check misses it, the streaming run names
    # the same first bad sample as the full stored check.
    veh = ridejax.load_vehicle("m151a1")
    z = np.zeros(120)
    z[60] = 20 * 16.0 * INCH
    road = make_road(veh, Terrain(z, INCH))
    full = simulate(veh, road, 10 * MPH, n_steps=900)
    lean = simulate(veh, road, 10 * MPH, n_steps=900, save="driver")
    want = validate.run_status(full)
    assert not bool(want.ok) and bool(validate.run_status(lean).ok)
    got = simulate_metrics(veh, road, 10 * MPH, n_steps=900)
    assert float(got["run_ok"]) == 0.0
    assert float(got["first_bad_time_s"]) == float(want.first_bad_time_s)


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_gradient_equals_the_stored_runs_gradient():
    # Reverse mode through the in-loop filter against reverse mode through the stored
    # signal and the offline filter, both with respect to every spring and damper knot.
    import equinox as eqx

    veh = ridejax.load_vehicle("m151a1")
    road = make_road(veh, ridejax.load_terrain("BUMPS3"))
    n, speed = 3000, 10 * MPH
    flt = jax.tree.map(lambda _: False, veh)
    flt = eqx.tree_at(lambda v: [w.spring.y for w in v.wheels] + [w.damper.curve.x for w in
                                                                  v.wheels],
                      flt, replace=[True] * 4)
    params, static = eqx.partition(veh, flt)

    def stored(p):
        tr = simulate(eqx.combine(p, static), road, speed, n_steps=n,
                      smoothing=DEFAULT_SMOOTHING, save="driver")
        return metrics.absorbed_power_w(tr.driver_accel, tr.dt, tr.valid)

    def streamed(p):
        return simulate_metrics(eqx.combine(p, static), road, speed, n_steps=n,
                                smoothing=DEFAULT_SMOOTHING,
                                checkpoint=True)["absorbed_power_w"]

    ga = jax.jit(jax.grad(stored))(params)
    gb = jax.jit(jax.grad(streamed))(params)
    a = np.concatenate([np.ravel(x) for x in jax.tree.leaves(ga)])
    b = np.concatenate([np.ravel(x) for x in jax.tree.leaves(gb)])
    assert np.max(np.abs(a)) > 0
    # Rounding of a 3000-step adjoint; the scale is the largest component.
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.max(np.abs(a)))
