"""Design spaces, objectives, bounds and tuning (ridejax.design, .objectives, .tune)."""

from __future__ import annotations

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import jeep
from scipy.optimize import minimize

from ridejax import objectives
from ridejax.bounds import _project_chain
from ridejax.cards import read_vehicle, write_terrain
from ridejax.cli import main
from ridejax.design import DesignSpace, design_mask
from ridejax.dynamics import DEFAULT_SMOOTHING
from ridejax.errors import InputError
from ridejax.integrate import Trajectory
from ridejax.run import ride
from ridejax.terrain import Terrain
from ridejax.tune import (
    Bounds,
    Chain,
    RunSet,
    StaticLimits,
    default_bounds,
    tune,
)
from ridejax.units import INCH, G

# -- design spaces -------------------------------------------------------------------------


def test_damper_space_holds_the_origin_knot_and_names_units():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("damper",))
    # 3 knots x (rate, force) + 2 slopes per wheel, less the (0, 0) knot's two numbers.
    assert space.size == 2 * (3 * 2 + 2 - 2)
    assert space.names[:4] == ("wheel 1 damper rate[1]", "wheel 1 damper rate[3]",
                               "wheel 1 damper force[1]", "wheel 1 damper force[3]")
    assert space.units[:6] == ("ft/s", "ft/s", "lb", "lb", "lb-s/ft", "lb-s/ft")
    p = np.asarray(space.vector(veh))
    np.testing.assert_array_equal(p[:4], [-34.8 / 12, 14.4 / 12, -480.0, 200.0])
    # Single-segment tire curves offer only their force offset and slope.
    tire = DesignSpace.of(veh, vary=("tire_spring",), fix_origin=())
    assert tire.names == ("wheel 1 tire spring force[1]", "wheel 1 tire spring initial slope",
                          "wheel 2 tire spring force[1]", "wheel 2 tire spring initial slope")
    with pytest.raises(InputError):
        design_mask(veh, vary=("dampers",))
    with pytest.raises(InputError):
        design_mask(veh, vary=("damper",), wheels=(2,))


def test_vector_apply_partition_round_trip_and_gradient_routes():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("spring", "damper"), fix_origin=())
    p = space.vector(veh)
    q = p * 1.01 + 0.001
    np.testing.assert_array_equal(np.asarray(space.vector(space.apply(veh, q))), np.asarray(q))
    params, static = space.partition(veh)
    back = space.combine(params, static)
    assert jax.tree_util.tree_structure(back) == jax.tree_util.tree_structure(veh)

    # d(sprung weight share on wheel 1 spring)/d(...) through both views agree.
    def f(v):
        return v.wheels[0].spring(0.4, 0.0) + 2.0 * v.wheels[1].damper.curve(0.5, 0.0)

    g_vec = np.asarray(jax.grad(lambda x: f(space.apply(veh, x)))(p))
    g_tree = eqx.filter_grad(lambda pr: f(space.combine(pr, static)))(params)
    g_back = np.asarray(space.vector(space.combine(g_tree, static)))
    np.testing.assert_allclose(g_vec, g_back, rtol=0, atol=1e-12)
    # Analytic: spring(0.4) on its middle segment (0, 0)-(0.833, 1430) is 0.4 * y2 / x2.
    j = space.names.index("wheel 1 spring force[2]")
    assert g_vec[j] == pytest.approx(0.4 / (10.0 / 12.0), rel=1e-12)


def test_typical_change_rule():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("spring", "damper"), fix_origin=())
    typ = dict(zip(space.names, space.typical_change(veh), strict=True))
    assert typ["wheel 1 spring deflection[2]"] == INCH
    assert typ["wheel 1 damper rate[1]"] == INCH
    assert typ["wheel 1 damper force[2]"] == pytest.approx(48.0)  # 10 % of 480 lb
    assert typ["wheel 1 spring final slope"] == pytest.approx(0.1 * 4200.0 * 12)


# -- objectives (synthetic trajectories, analytic values) -------------------------------------


def _traj(q, road, accel=None, valid=None, dt=1e-3):
    n = q.shape[0]
    return Trajectory(
        ts=jnp.arange(n) * dt, q=jnp.asarray(q), v=jnp.zeros_like(jnp.asarray(q)),
        a=jnp.zeros_like(jnp.asarray(q)), road=jnp.asarray(road),
        driver_accel=jnp.zeros(n) if accel is None else jnp.asarray(accel),
        valid=jnp.ones(n, bool) if valid is None else jnp.asarray(valid),
        length_of_run=jnp.asarray(n * dt), speed=jnp.asarray(10.0),
        static_residual=jnp.asarray(0.0), dt=dt)


def test_smooth_peak_bounds_and_gradients():
    n = 1000
    a = np.zeros(n)
    a[100], a[600] = 1.0 * G, -2.0 * G
    valid = np.arange(n) < 800
    tr = _traj(np.zeros((n, 4)), np.zeros((n, 2)), a, valid)
    t = 0.05
    sp = float(objectives.smooth_peak_g(tr, t))
    # Four of the 1600 terms (+-a of two samples) are off zero; the padding adds none.
    expected = t * np.log(np.exp(2.0 / t) + np.exp(1.0 / t) + np.exp(-1.0 / t)
                          + np.exp(-2.0 / t) + 1596.0)
    assert sp == pytest.approx(expected, rel=1e-13)
    assert 2.0 <= sp <= 2.0 + t * np.log(2 * 800)
    # Exact peak: its gradient is the argmax sample's sign / G; padded samples count 0.
    g = jax.grad(lambda x: objectives.peak_g(_traj(np.zeros((n, 4)), np.zeros((n, 2)), x,
                                                   valid)))(jnp.asarray(a))
    expect = np.zeros(n)
    expect[600] = -1.0 / G
    np.testing.assert_allclose(np.asarray(g), expect, atol=1e-15)
    a2 = a.copy()
    a2[900] = 9.0 * G  # a padded sample: ignored
    assert float(objectives.peak_g(_traj(np.zeros((n, 4)), np.zeros((n, 2)), a2,
                                         valid))) == 2.0


def test_liftoff_time_and_jounce_travel():
    veh = jeep()
    n, dt = 1000, 1e-3
    q = np.zeros((n, 4))
    road = np.zeros((n, 2))
    q[:, 2:] = -1.0 * INCH            # tires compressed 1 in
    q[200:500, 2] = +1.0 * INCH       # wheel 1 a full inch off the ground for 0.3 s
    q[850:, 3] = +1.0 * INCH          # wheel 2 lifts only in the padded part
    valid = np.arange(n) < 800
    tr = _traj(q, road, valid=valid, dt=dt)
    off = np.asarray(objectives.liftoff_time_s(tr))
    # sigmoid(+-100) differs from 0/1 by e^-100: the integral is the count times dt.
    np.testing.assert_allclose(off, [0.3, 0.0], atol=1e-12)

    # Deflection = wheel height - hull point above it; hull at rest at zero.
    q2 = np.zeros((n, 4))
    q2[:, 2:] = 4.0 * INCH            # static deflection 4 in
    q2[300, 2] = 9.0 * INCH           # wheel 1 up to 9 in for one sample
    tr2 = _traj(q2, road, dt=dt)
    used = np.asarray(objectives.jounce_travel_used_in(tr2, veh, temperature_in=0.01))
    margin = np.asarray(objectives.jounce_margin_in(tr2, veh, temperature_in=0.01))
    # One sample at 9 in, 999 at 4 in: log-sum-exp adds T log(1 + 999 e^(-500)) ~ 0.
    np.testing.assert_allclose(used, [5.0, 0.01 * np.log(1000.0)], rtol=1e-12)
    np.testing.assert_allclose(margin, [1.0, 6.0 - 0.01 * np.log(1000.0)], rtol=1e-12)


# -- bounds -------------------------------------------------------------------------------------


def test_chain_projection_is_euclidean_and_exact():
    rng = np.random.default_rng(12413)
    for _ in range(60):
        m = int(rng.integers(2, 7))
        y = rng.normal(size=m) * 3.0
        lo = rng.uniform(-6.0, -1.0, m)
        hi = rng.uniform(1.0, 6.0, m)
        gap = rng.uniform(0.0, 0.4, m - 1)
        v = _project_chain(y, lo, hi, gap)
        assert np.all(v >= lo) and np.all(v <= hi)
        assert all(v[k] >= v[k - 1] + gap[k - 1] for k in range(1, m))
        cons = [{"type": "ineq", "fun": (lambda x, k=k, g=gap: x[k + 1] - x[k] - g[k])}
                for k in range(m - 1)]
        ref = minimize(lambda x, y=y: np.sum((x - y) ** 2), np.clip(y, lo, hi),
                       jac=lambda x, y=y: 2 * (x - y), bounds=list(zip(lo, hi, strict=True)),
                       constraints=cons, method="SLSQP", options={"ftol": 1e-15, "maxiter": 500})
        np.testing.assert_allclose(v, ref.x, atol=1e-6)


def test_default_bounds_keep_knots_ordered_and_forces_monotone():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("damper",))
    names = space.names
    # The fixed (0, 0) knot bounds its neighbours: rebound rate <= -0.1 in/s, force <= 0
    # (a wide box, so that these are the binding bounds).
    wide = default_bounds(space, veh, box=100.0)
    assert wide.upper[names.index("wheel 1 damper rate[1]")] == -0.1 * INCH
    assert wide.lower[names.index("wheel 1 damper rate[3]")] == 0.1 * INCH
    b = default_bounds(space, veh)
    assert b.upper[names.index("wheel 1 damper force[1]")] == 0.0
    assert b.lower[names.index("wheel 1 damper initial slope")] == 0.0
    rng = np.random.default_rng(1)
    p0 = np.asarray(space.vector(veh))
    typ = space.typical_change(veh)
    for _ in range(300):
        p = b.project(p0 + rng.normal(size=p0.size) * 30.0 * typ)
        assert b.satisfied(p)
    np.testing.assert_array_equal(b.project(p0), p0)  # feasible points are kept
    with pytest.raises(InputError):
        Bounds(space, veh, b.lower, b.upper, [Chain((0, 1), (10.0,), "impossible")])


# -- tuning -------------------------------------------------------------------------------------


def _rough(seed=7, length_ft=40.0, rms_in=2.0) -> Terrain:
    """A seeded random profile (sum of sines, 3 to 30 ft), level-started, ``rms_in`` RMS."""
    rng = np.random.default_rng(seed)
    s = np.arange(int(length_ft / 0.5) + 1) * 0.5
    k = 2 * np.pi / np.geomspace(3.0, 30.0, 40)
    z = (np.sin(np.outer(s, k) + rng.uniform(0, 2 * np.pi, k.size)) / k).sum(axis=1)
    z = (z - z[0]) * (rms_in * INCH) / np.std(z)
    return Terrain(np.round(z, 6), 0.5, label="SEEDED ROUGH", name="ROUGH")


@pytest.fixture(scope="module")
def tuned():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    runs = RunSet.of(veh, [_rough()], [15.0])
    limits = StaticLimits(ride_height_change_in=(-0.05, 0.05), min_jounce_travel_in=4.5)
    bounds = default_bounds(space, veh, static=limits)
    res = tune(veh, space, runs, steps=6, bounds=bounds, progress=False)
    return veh, space, runs, bounds, res


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_tuned_objective_decreases_and_history_is_true(tuned):
    veh, space, runs, bounds, res = tuned
    f = res.history.objective
    assert f.shape == (7,) and res.history.params.shape == (7, space.size)
    assert f[-1] < 0.95 * f[0]
    # The history's last value is the tuned vehicle's absorbed power, recomputed by the
    # classic entry point (its own compiled path and metric call).
    check = ride(res.vehicle, _rough(), 15.0, smoothing=DEFAULT_SMOOTHING)
    assert check.absorbed_power_w == pytest.approx(f[-1], rel=1e-10)


@pytest.mark.slow  # the tuned fixture is a 6-step tune (notebook 02 tunes in the default suite)
def test_every_iterate_satisfies_the_bounds_exactly(tuned):
    veh, space, runs, bounds, res = tuned
    active = 0
    for p in res.history.params:
        assert bounds.linear_ok(p) and bounds.static_ok(p)
        active += bool(np.min(bounds.static_residuals(p)) < 1e-9)
    # The ride-height limit binds along the way (else this test would prove nothing).
    assert active >= 1


@pytest.mark.slow  # the tuned fixture is a 6-step tune (notebook 02 tunes in the default suite)
def test_tuned_vehicle_file_reads_back(tuned, tmp_path):
    from ridejax.cards import write_vehicle

    veh, space, runs, bounds, res = tuned
    path = write_vehicle(res.vehicle, tmp_path / "tuned.veh")
    back = np.asarray(space.vector(read_vehicle(path)))
    p = np.asarray(space.vector(res.vehicle))
    # Each 10-column field keeps >= 6 significant digits, and a knot is re-derived as
    # the meeting point of two rounded lines: 1e-5 of a typical change covers both.
    assert np.all(np.abs(back - p) <= 1e-5 * space.typical_change(veh))


@pytest.mark.slow  # the tuned fixture is a 6-step tune (notebook 02 tunes in the default suite)
def test_ipopt_reuses_the_kernel_and_keeps_bounds(tuned):
    veh, space, runs, bounds, res = tuned
    res2 = tune(veh, space, runs, steps=3, bounds=bounds, method="ipopt", progress=False)
    f = res2.history.objective
    assert f[-1] < f[0]
    assert all(bounds.satisfied(p) for p in res2.history.params)


def test_tune_refuses_a_bad_starting_vehicle():
    # Wheel 1's damper knot 1 at (-34.8 in/s, +100 lb): the force has the rate's sign, so
    # the damper adds energy.  Refused before anything is compiled or run.
    veh = jeep()
    space = DesignSpace.of(veh, vary=("damper",))
    p = np.asarray(space.vector(veh), float).copy()
    p[space.names.index("wheel 1 damper force[1]")] = 100.0
    with pytest.raises(InputError) as e:
        tune(space.apply(veh, jnp.asarray(p)), space, [_rough()], [15.0], steps=1,
             progress=False)
    assert e.value.file == "starting vehicle" and e.value.field == "wheel 1 damper"


@pytest.mark.slow  # the tuned fixture is a 6-step tune (notebook 02 tunes in the default suite)
def test_tune_refuses_a_tuned_vehicle_outside_the_physical_range(tuned):
    """Bounds loose enough to let the design leave the physical range: the tuned vehicle
    is refused by name, not returned.  An optimizer that ignores the gradient and moves
    wheel 1's damper knot 1 from -480 lb to +100 lb in one step (a damper that pushes in
    rebound) makes the outcome certain; the compiled kernel is the fixture's."""
    import optax

    veh, space, runs, _, _ = tuned
    j = space.names.index("wheel 1 damper force[1]")
    typ = space.typical_change(veh)
    p0 = np.asarray(space.vector(veh), float)
    assert p0[j] == -480.0
    dz = np.zeros(space.size)
    dz[j] = (100.0 - p0[j]) / typ[j]
    shove = optax.GradientTransformation(
        lambda params: optax.EmptyState(),
        lambda updates, state, params=None: (jnp.asarray(dz), state))
    loose = Bounds(space, veh, p0 - 1e6, p0 + 1e6)
    with pytest.raises(InputError) as e:
        tune(veh, space, runs, steps=1, bounds=loose, optimizer=shove, progress=False)
    assert e.value.file == "tuned vehicle" and e.value.field == "wheel 1 damper"
    assert "would add energy" in str(e.value)


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_cli_tune_writes_a_vehicle(tmp_path, capsys):
    write_terrain(_rough(seed=3, length_ft=20.0), tmp_path / "rough.ter")
    out = tmp_path / "tuned.veh"
    rc = main(["tune", "m151a1", "--terrain", str(tmp_path / "rough.ter"), "--speeds", "15",
               "--vary", "damper", "--steps", "2", "--out", str(out), "--quiet", "--json"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["final"] < rep["initial"]
    written = {v["name"]: v["written"] for v in rep["variables"]}
    back = read_vehicle(out)
    assert float(back.wheels[0].damper.curve.y[2]) == written["wheel 1 damper force[3]"]
    assert main(["tune", "m151a1", "--terrain", str(tmp_path / "rough.ter"), "--speeds",
                 "fast", "--out", str(out), "--force"]) == 2


@pytest.mark.slow
def test_cli_sensitivity_json_matches_a_finite_difference(tmp_path, capsys):
    """``ridejax sensitivity --json``: keyed by wheel, curve, breakpoint; one number
    checked against a central difference of ride() on the same smoothed model."""
    ter = _rough(seed=5, length_ft=15.0)
    write_terrain(ter, tmp_path / "r.ter")
    assert main(["sensitivity", "m151a1", str(tmp_path / "r.ter"), "--speed", "12",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    w1 = rep["wheels"]["wheel 1"]
    assert set(w1) == {"spring", "damper"}
    # The (0 in/s, 0 lb) knot is held (validation pins a damper's force at rest).
    assert set(w1["damper"]) == {"breakpoint 1", "breakpoint 3", "initial slope",
                                 "final slope"}
    assert "wheel 1 damper rate[2]" in {h["name"] for h in rep["held"]}
    entry = w1["damper"]["breakpoint 3"]["force"]
    assert entry["unit"] == "lb" and set(w1["spring"]["breakpoint 2"]) == {"deflection",
                                                                             "force"}
    from ridejax.catalog import load_vehicle

    veh = load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("damper",), wheels=(0,), fix_origin=())
    j = space.names.index("wheel 1 damper force[3]")
    h = 1e-4 * 48.0
    p = np.asarray(space.vector(veh))
    vals = []
    for sgn in (1, -1):
        q = p.copy()
        q[j] += sgn * h
        vals.append(ride(space.apply(veh, jnp.asarray(q)), ter, 12.0,
                         smoothing=DEFAULT_SMOOTHING).absorbed_power_w)
    fd = (vals[0] - vals[1]) / (2 * h)
    assert entry["d_absorbed_power_w"] == pytest.approx(fd, rel=1e-5)


@pytest.mark.slow
def test_speed_6w_hook_raises_the_limiting_speed():
    """One projected step on minus the 6 W speed (ridejax.speed_limit's root and implicit
    gradient) raises the re-solved 6 W speed (a minute: a root solve per step)."""
    from ridejax.speed_limit import solve_limit_speed

    veh = jeep()
    space = DesignSpace.of(veh, vary=("damper",))
    ter = _rough(seed=11, length_ft=60.0, rms_in=3.0)
    res = tune(veh, space, [ter], [6.0, 30.0], objective="speed_6w", steps=1, progress=False)
    v0 = solve_limit_speed(veh, ter, 6.0, 30.0, smoothing=DEFAULT_SMOOTHING)
    v1 = solve_limit_speed(res.vehicle, ter, 6.0, 30.0, smoothing=DEFAULT_SMOOTHING)
    assert res.history.objective[0] == pytest.approx(-v0, rel=1e-9)
    assert v1 > v0


def test_tune_table_is_in_the_cards_units_by_default():
    """``ridejax tune``'s table: the BCRET cards' units unless ``--units ft`` (issue 15).
    Hand-made rows in the model's units: 0.25 ft/s is 3 in/s, 1200 lb-s/ft is 100 lb-s/in,
    forces stay in lb."""
    from ridejax.commands.tune import table_lines

    changes = [{"name": "wheel 1 damper rate[3]", "unit": "ft/s", "before": 0.25},
               {"name": "wheel 1 damper slope[4]", "unit": "lb-s/ft", "before": 1200.0},
               {"name": "wheel 1 damper force[3]", "unit": "lb", "before": 150.0}]
    written = [0.5, 600.0, 120.0]
    rows = [line.split() for line in table_lines(changes, written, "in")[1:4]]
    assert [r[-3:] for r in rows] == [["in/s", "3", "6"], ["lb-s/in", "100", "50"],
                                      ["lb", "150", "120"]]
    rows = [line.split() for line in table_lines(changes, written, "ft")[1:4]]
    assert [r[-3:] for r in rows] == [["ft/s", "0.25", "0.5"], ["lb-s/ft", "1200", "600"],
                                      ["lb", "150", "120"]]
