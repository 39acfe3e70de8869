"""The exact reference path (CasADi CVODES) and the validation matrix it buys.

* the CasADi backend evaluates the same model as the JAX one (curves, forces, statics);
* the reference is converged in its tolerance;
* the matrix: 3 vehicles x 4 terrains x 3 speeds, JAX exact-curve path and JAX smoothed
  path (default width) against the reference, on peak g, RMS g and absorbed power;
* the JAX path converges at 4th order on a smooth case, and the smoothed model
  converges to the exact one as the width goes to 0;
* ``ridejax ride --reference`` against ``ridejax ride`` on every shipped terrain;
* the classic-validation study runs.
"""

import json
import time

import casadi as ca
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import jeep as hand_jeep
from vehicles import SPEEDS_MPH, VEHICLES, jeep, matrix_terrains

from ridejax import metrics
from ridejax import reference as R
from ridejax.catalog import catalog, load_terrain
from ridejax.dynamics import (
    DEFAULT_SMOOTHING,
    EXACT,
    JaxOps,
    RoadInput,
    Smoothing,
    StaticReference,
    generalized_forces,
)
from ridejax.equilibrium import static_equilibrium
from ridejax.errors import InputError
from ridejax.integrate import make_road, simulate, steps_for
from ridejax.terrain import Terrain
from ridejax.units import MPH

# Agreement required by the issue (relative): exact-curve path, smoothed path.
EXACT_TOL = {"rms_g": 0.005, "absorbed_power_w": 0.005, "peak_g": 0.01}
SMOOTH_TOL = {"absorbed_power_w": 0.02, "peak_g": 0.03}
# Level ground: the run stays at rest, every figure ~0.
LEVEL_TINY = {"peak_g": 1e-6, "rms_g": 1e-6, "absorbed_power_w": 1e-9}


def _rel(a, b):
    return abs(a - b) / abs(b)


# -- the CasADi model is the JAX model -------------------------------------------------


def _all_curves(veh):
    for w in veh.wheels:
        yield w.spring, "deflection"
        if w.damper is not None:
            yield w.damper.curve, "rate"
        yield w.tire_spring, "deflection"
        yield w.tire_damper, "rate"


@pytest.mark.parametrize("name", list(VEHICLES))
def test_casadi_curves_equal_exact_jax_curves(name):
    veh = VEHICLES[name]()
    u = ca.SX.sym("u")
    for c, _ in _all_curves(veh):
        f = ca.Function("c", [u], [R.CasadiOps.curve(c, u, "deflection")])
        xs = np.asarray(c.x)
        span = max(1.0, float(np.ptp(xs)))
        pts = np.concatenate([np.linspace(xs[0] - span, xs[-1] + span, 101), xs,
                              xs + 1e-9, xs - 1e-9])
        got = np.asarray(f.map(pts.size)(pts[None, :])).ravel()
        want = np.asarray(c(jnp.asarray(pts), 0.0))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", list(VEHICLES))
def test_casadi_forces_equal_exact_jax_forces(name):
    """Random states around static, wheels in and out of contact, both damper signs."""
    veh = VEHICLES[name]()
    cveh = R._concrete(veh)
    nd, nw = 2 + veh.n_wheels + len(veh.tandems), veh.n_wheels
    ref = StaticReference(jnp.asarray(-0.3), jnp.asarray(-0.2), jnp.asarray(0.0))
    q, v = ca.SX.sym("q", nd), ca.SX.sym("v", nd)
    h, hd, hs = ca.SX.sym("h", nw), ca.SX.sym("hd", nw), ca.SX.sym("hs")
    f = ca.Function("f", [q, v, h, hd, hs], [generalized_forces(
        q, v, RoadInput(h, hd, hs), cveh, StaticReference(-0.3, -0.2, 0.0), R.CasadiOps())])
    q0 = np.asarray(R._static_casadi(cveh)[0])
    rng = np.random.default_rng(0)
    k = 300
    qq = q0 + rng.normal(0, 0.15, (k, nd)) * np.r_[1, 0.1, np.ones(nd - 2)]
    vv = rng.normal(0, 2.0, (k, nd))
    hh, hhd, hhs = rng.normal(0, 0.1, (k, nw)), rng.normal(0, 3.0, (k, nw)), rng.normal(0, 0.2, k)
    got = np.asarray(f.map(k)(qq.T, vv.T, hh.T, hhd.T, hhs[None, :])).T
    jf = jax.jit(jax.vmap(lambda q, v, h, hd, hs: generalized_forces(
        q, v, RoadInput(h, hd, hs), veh, ref, JaxOps(EXACT))))
    want = np.asarray(jf(qq, vv, hh, hhd, hhs))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-7)
    # The sample covers lift-off and contact, jounce and rebound.
    td = hh - qq[:, 2:2 + nw]
    assert (td > 0).any() and (td < 0).any()


def test_casadi_static_equilibrium_equals_jax():
    """The reference's own static solve (CasADi Newton) against the JAX one, on the
    truck (tandem beam, unequal static loads); the level runs of the matrix check every
    vehicle's static state indirectly (they stay at rest)."""
    veh = VEHICLES["truck"]()
    q_c, res_c = R._static_casadi(R._concrete(veh))
    q_j, res_j = static_equilibrium(veh)
    assert res_c < 1e-7 and float(res_j) < 1e-6
    np.testing.assert_allclose(q_c, np.asarray(q_j), atol=1e-10)


def test_reference_is_converged_in_its_tolerance():
    """1e-10 (the default) against 1e-12 on the Appendix I run: metrics to 1e-5."""
    veh = jeep()
    road = make_road(veh, load_terrain("BUMPS3"))
    a = R.simulate_exact(veh, road, 10 * MPH)
    b = R.simulate_exact(veh, road, 10 * MPH, rtol=1e-12, atol=1e-12)
    for fn in (metrics.peak_g, metrics.rms_g):
        assert _rel(float(fn(a.driver_accel)), float(fn(b.driver_accel))) < 1e-5
    pa = float(metrics.absorbed_power_w(a.driver_accel, a.dt))
    pb = float(metrics.absorbed_power_w(b.driver_accel, b.dt))
    assert _rel(pa, pb) < 1e-5
    assert np.max(np.abs(np.asarray(a.q) - np.asarray(b.q))) < 1e-6  # ft / rad


def test_reference_trajectory_layout_and_cost():
    veh = jeep()
    road = make_road(veh, load_terrain("BUMPS3"))
    t0 = time.perf_counter()
    tr = R.simulate_exact(veh, road, 10 * MPH)
    wall = time.perf_counter() - t0
    n = steps_for(veh, road, 10 * MPH)
    assert tr.ts.shape == (n,) and tr.q.shape == (n, 4) and tr.a.shape == (n, 4)
    assert tr.road.shape == (n, 2) and bool(jnp.all(tr.valid))
    np.testing.assert_allclose(np.asarray(tr.ts), np.arange(n) * 1e-3, atol=1e-12)
    assert abs(float(tr.length_of_run) - 13.636) < 1e-3
    st = R.last_stats()
    assert st.n_kinks > 20 and st.n_steps > 0
    # Cost: about 0.2 s here; a generous bound for slow CI runners.
    assert wall < 10.0, st


# -- the validation matrix --------------------------------------------------------------


# The whole matrix is in the slow set (its compiles and 36 CVODES runs are ~2.5 minutes
# on 2 cores); the default suite checks the jeep's row, all 4 courses x 3 speeds with the
# same tolerances, in notebook 01 (tests/test_notebooks.py).
@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    terrains = matrix_terrains()
    out = {}
    for name, make in VEHICLES.items():
        out[name] = R.compare_paths(make(), terrains, SPEEDS_MPH[name])
    path = tmp_path_factory.mktemp("matrix") / "matrix.json"
    path.write_text(json.dumps(out))
    return out, path


def _check(rows, key, tol):
    bad = []
    for r in rows:
        for m in R.METRICS:
            ref, got = r["ref"][m], r[key][m]
            if r["terrain"] == "LEVELRD":
                if not (abs(ref) < LEVEL_TINY[m] and abs(got) < LEVEL_TINY[m]):
                    bad.append((r["terrain"], r["speed_mph"], m, ref, got))
            elif m in tol and _rel(got, ref) > tol[m]:
                bad.append((r["terrain"], r["speed_mph"], m, ref, got, _rel(got, ref)))
    return bad


@pytest.mark.slow  # the whole matrix: see the fixture
@pytest.mark.parametrize("name", list(VEHICLES))
def test_matrix_exact_path_agrees_with_reference(matrix, name):
    rows = matrix[0][name]
    assert len(rows) == 12
    assert _check(rows, "exact", EXACT_TOL) == []


@pytest.mark.slow  # the whole matrix: see the fixture
@pytest.mark.parametrize("name", list(VEHICLES))
def test_matrix_smoothed_path_agrees_with_reference(matrix, name):
    assert _check(matrix[0][name], "smooth", SMOOTH_TOL) == []


@pytest.mark.slow  # the whole matrix: see the fixture
def test_matrix_runs_are_not_trivial(matrix):
    """Every non-level run moves the vehicle (the comparisons above are not of zeros)."""
    for rows in matrix[0].values():
        for r in rows:
            if r["terrain"] != "LEVELRD":
                assert r["ref"]["peak_g"] > 0.05 and r["ref"]["absorbed_power_w"] > 1e-3


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_every_shipped_terrain_ride_reference_equals_ride():
    """``ridejax ride --reference`` vs ``ridejax ride``: built-in jeep, 10 mph, catalog."""
    from ridejax.catalog import load_vehicle
    from ridejax.run import ride

    veh = load_vehicle("m151a1")
    terrains = {c["name"]: load_terrain(c["name"]) for c in catalog()}
    rows = R.compare_paths(veh, terrains, [10.0], smoothed=False)
    assert _check(rows, "exact", EXACT_TOL) == []
    # ride() routes --reference to the same reference run and the same metrics code.
    (row,) = [r for r in rows if r["terrain"] == "BUMPS3"]
    ref = ride(veh, terrains["BUMPS3"], 10.0, reference=True)
    assert ref.method == "reference"
    for m in R.METRICS:
        assert abs(getattr(ref, m) - row["ref"][m]) <= 1e-9 * max(1.0, row["ref"][m]), m


def test_cli_ride_reference_prints_the_figures(capsys):
    from ridejax.cli import main

    assert main(["ride", "m151a1", "BUMPS3", "--speed", "10", "--reference", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "reference"
    assert abs(out["length_of_run_s"] - 13.636) < 1e-3
    assert out["peak_g"] > 0 and out["rms_g"] > 0 and out["absorbed_power_w"] > 0


# -- convergence of the JAX path --------------------------------------------------------


def test_jax_path_converges_at_fourth_order():
    """Linear-damper jeep, no tire damping, no bridging, over a smooth sinusoid.

    Kinks of the tabulated profile would spoil RK4's order; here the table spacing,
    speed and lead-in put every table point on a step boundary of every step size, and
    with no tire damper the right-hand side is continuous at those instants, so every
    step sees a smooth problem.  Error against the reference at rtol = atol = 1e-12.
    """
    veh = hand_jeep(linear_damper=150.0, tire_damping=0.0, diameter_in=0.0)
    s = np.arange(0.0, 60.0 + 1e-9, 0.1)
    z = (1.0 / 12.0) * np.sin(2 * np.pi * s / 10.0) * np.minimum(1.0, s / 10.0)
    road = make_road(veh, Terrain(z, 0.1, "SINE", "SINE"))
    speed = 12.5  # ft/s: 0.1 ft every 8 ms; lead-in 2 ft and wheelbase 7 ft in whole 8 ms
    coarse = 0.008
    ref = R.simulate_exact(veh, road, speed, dt=coarse, rtol=1e-12, atol=1e-12)
    qr = np.asarray(ref.q)
    dts, errs = [], []
    for k in (1, 2, 4):
        tr = simulate(veh, road, speed, dt=coarse / k)  # eager: the block kernel per step
        q = np.asarray(tr.q)[::k][: qr.shape[0]]
        errs.append(np.max(np.abs(q - qr[: q.shape[0]])))
        dts.append(coarse / k)
    slopes = np.diff(np.log(errs)) / np.diff(np.log(dts))
    fit = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert np.all((slopes > 3.5) & (slopes < 4.5)), (errs, slopes)
    assert 3.5 < fit < 4.5


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_smoothed_path_converges_to_exact_as_width_goes_to_zero():
    veh = jeep()
    road = make_road(veh, load_terrain("ROUND6"))
    speed = 10 * MPH
    n = steps_for(veh, road, speed)
    sim = eqx.filter_jit(simulate)
    exact = sim(veh, road, speed, n_steps=n, smoothing=EXACT)
    a0 = np.asarray(exact.driver_accel)
    p0 = float(metrics.absorbed_power_w(exact.driver_accel, exact.dt))
    d = DEFAULT_SMOOTHING
    hist, power = [], []
    for f in (8.0, 2.0, 0.5):
        sm = Smoothing(d.deflection * f, d.rate * f, d.force * f)
        tr = sim(veh, road, speed, n_steps=n, smoothing=sm)
        a = np.asarray(tr.driver_accel)
        hist.append(np.sqrt(np.mean((a - a0) ** 2)))
        power.append(abs(float(metrics.absorbed_power_w(tr.driver_accel, tr.dt)) - p0) / p0)
    assert np.all(np.diff(hist) < 0), hist
    assert np.all(np.diff(power) < 0), power
    assert hist[-1] < 0.1 * hist[0]


def test_reference_needs_concrete_inputs():
    veh = jeep()
    road = make_road(veh, load_terrain("ROUND6"))
    with pytest.raises((InputError, jax.errors.JAXTypeError, TypeError)):
        jax.jit(lambda v: R.simulate_exact(veh, road, v).driver_accel)(10.0)
    with pytest.raises(InputError):
        R.simulate_exact(veh, road, -1.0)
