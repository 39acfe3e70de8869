"""The true peak's derivative (issue 13, item 1): ``d_peak_g`` of ``ridejax sensitivity``.

``d_peak_g`` is the derivative of the peak of the sampled record, ``|a_k|`` at its argmax
sample ``k``: ``jnp.max`` differentiates to exactly that where the argmax is unique (the
fast tests check that on synthetic records, raw and 30 Hz low-passed).  The slow tests
check the whole chain from outside: the jeep's vehicle file is perturbed in one
parameter, written with ``ridejax.cards.write_vehicle``, read back and run through
``ridejax.ride``, and the central difference of the true peak of those runs is compared
with ``d_peak_g`` (and ``d_peak_g_30hz``).

The same model on both sides.  The gradient is taken on the smoothed model
(``DEFAULT_SMOOTHING``: the exact curves have no derivative at their knots), so the
rides use ``smoothing=DEFAULT_SMOOTHING`` too; the exact model's peak differs from the
smoothed one's by the smoothing's bias, which is not what is checked here.

The step and the tolerance.  The issue asks for 1 %.  Where the peak sample is unique,
a step small enough to keep the argmax on the same sample (asserted: the perturbed
runs' argmax is the base run's) makes the difference quotient that sample's, so it
errs only by the O(h^2) truncation and the rounding of the card file.  The step is
1e-2 of the parameter's typical change (0.48 lb for a damper force, 0.01 in/s for a
damper knot), which moves the peak by ~1e-4 of itself, far less than the gap to the next
local peak (~10 % on these runs).  The card file rounds the written numbers to about
seven significant digits, so the difference of the peaks is compared with the
derivative along the difference of the *read-back* parameter vectors (which is the
step to 1e-4, and nothing else to 1e-4 of the step: asserted).  Measured: the largest
relative difference over the five parameters that move the peak most, raw and 30 Hz,
is 9.6e-7 on the random course and 3.1e-7 over the bump, so 1 % has four orders of
margin for the truncation and rounding it has to absorb.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax import metrics, objectives
from ridejax.cards import read_vehicle, write_vehicle
from ridejax.design import DesignSpace
from ridejax.dynamics import DEFAULT_SMOOTHING
from ridejax.integrate import Trajectory
from ridejax.roughness import random_profile
from ridejax.speed_limit import obstacle_terrain
from ridejax.tune import sensitivities
from ridejax.units import G


def _traj(accel, dt=1e-3, valid=None) -> Trajectory:
    n = accel.shape[0]
    z = jnp.zeros((n, 4))
    return Trajectory(
        ts=jnp.arange(n) * dt, q=z, v=z, a=z, road=jnp.zeros((n, 2)),
        driver_accel=jnp.asarray(accel), valid=jnp.ones(n, bool) if valid is None
        else jnp.asarray(valid), length_of_run=jnp.asarray(n * dt), speed=jnp.asarray(10.0),
        static_residual=jnp.asarray(0.0), dt=dt)


def _record(seed=0, n=4000, dt=1e-3):
    """A smooth random record, ft/s^2: sum of sines of 0.5 to 12 Hz, ~0.3 g RMS."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    f = rng.uniform(0.5, 12.0, 12)
    a = (np.sin(2 * np.pi * np.outer(t, f) + rng.uniform(0, 2 * np.pi, f.size))
         * rng.uniform(0.2, 1.0, f.size)).sum(axis=1)
    return a * 0.3 * G / np.std(a)


# -- the gradient of the true peak is the argmax sample's (jnp.max, verified) ---------------


@pytest.mark.parametrize("lowpass", [False, True])
def test_max_gradient_is_the_argmax_samples(lowpass):
    a = jnp.asarray(_record(seed=3))
    valid = jnp.arange(a.size) < a.size - 300  # padding after the run counts for nothing

    def peak(x):
        tr = _traj(x, valid=valid)
        return objectives.peak_g_30hz(tr) if lowpass else objectives.peak_g(tr)

    g = np.asarray(jax.grad(peak)(a))
    tr = _traj(a, valid=valid)
    info = objectives.peak_info(tr, lowpass_hz=30.0 if lowpass else None)
    assert info.unique
    k = info.index
    if not lowpass:
        # One-hot: d|a_k|/da_k = sign(a_k), in g per ft/s^2.
        expect = np.zeros(a.size)
        expect[k] = np.sign(float(a[k])) / G
    else:
        # The filtered sample's own gradient: the filter's row k, signed.
        def sample(x):
            y = metrics.lowpass(jnp.where(valid, x, 0.0), 1e-3, 30.0)
            return jnp.abs(y[k]) / G

        expect = np.asarray(jax.grad(sample)(a))
    np.testing.assert_allclose(g, expect, rtol=0, atol=1e-15)
    assert float(peak(a)) == pytest.approx(info.peak_g, rel=1e-15)


# -- the competitor: the largest sample outside the peak's own hill -------------------------


def test_peak_info_ignores_the_peaks_own_neighbours():
    t = np.arange(3000) * 1e-3
    # Two humps of one sign (1.00 g at 0.5 s, 0.97 g at 2.0 s) and a rebound lobe of
    # -0.5 g between them; samples next to the top differ from it by ~1e-5 g.
    a = (np.exp(-((t - 0.5) / 0.08) ** 2) + 0.97 * np.exp(-((t - 2.0) / 0.08) ** 2)
         - 0.5 * np.exp(-((t - 1.25) / 0.1) ** 2)) * G
    tr = _traj(jnp.asarray(a))
    info = objectives.peak_info(tr, tolerance=0.02)
    assert info.index == 500 and info.peak_g == pytest.approx(1.0, abs=1e-6)
    assert info.runner_up_index == 2000  # not 499 or 501, the hump's own neighbours
    assert info.gap == pytest.approx(0.03, abs=1e-4)
    assert not info.near_tie
    assert objectives.peak_info(tr, tolerance=0.05).near_tie
    # One hump only: the competitor is the largest sample outside its hill (the
    # rebound lobe), here 0.5 g.
    single = _traj(jnp.asarray(a - 0.97 * np.exp(-((t - 2.0) / 0.08) ** 2) * G))
    info1 = objectives.peak_info(single)
    assert info1.runner_up_g == pytest.approx(0.5, abs=1e-3) and not info1.near_tie
    # An exact tie between two samples: not unique, a near tie whatever the tolerance.
    tied = np.zeros(100)
    tied[[20, 70]] = [G, -G]
    assert objectives.peak_info(_traj(jnp.asarray(tied)), tolerance=0.0).near_tie


# -- the smooth peak for tuning: within 1 % of the true peak --------------------------------


def test_signal_chosen_temperature_puts_the_smooth_peak_within_one_percent():
    a = _record(seed=5, n=20000)  # 20 s at 1 kHz: the long record where 0.01 g reads high
    tr = _traj(jnp.asarray(a))
    peak = float(objectives.peak_g(tr))
    t = objectives.peak_temperature_g(tr)
    excess = (float(objectives.smooth_peak_g(tr, t)) - peak) / peak
    # Bisected from below to 1e-3 in T: the excess is at most 1 %, and within 0.1 % of it.
    assert 0.0099 <= excess <= 0.01
    assert (float(objectives.smooth_peak_g(tr)) - peak) / peak > 0.015  # 0.01 g: 1.8 %
    t30 = objectives.peak_temperature_g(tr, lowpass_hz=30.0)
    p30 = float(objectives.peak_g_30hz(tr))
    assert 0.0099 <= (float(objectives.smooth_peak_g_30hz(tr, t30)) - p30) / p30 <= 0.01


# -- from outside: finite differences of ride() through perturbed card files ----------------


def _peaks_through_file(veh, space, p, terrain, speed_mph, path):
    write_vehicle(space.apply(veh, jnp.asarray(p)), path)
    back = read_vehicle(path)
    r = ridejax.ride(back, terrain, speed_mph, smoothing=DEFAULT_SMOOTHING)
    tr = r.trajectory
    return (np.asarray(space.vector(back), float), r.peak_g, r.peak_g_30hz,
            objectives.peak_info(tr).index, objectives.peak_info(tr, lowpass_hz=30.0).index)


CASES = {
    # The jeep over a 2 in RMS random course (120 ft) at 15 mph: peak gap 9.6 %.
    "random course": (lambda: random_profile(2.0, seed=7, n_points=121), 15.0),
    # Over the 3 in semicircular obstacle at 10.3 mph: peak gap 9.7 %.  Not 10 mph: at
    # 10 mph (44/3 ft/s) with the obstacle's 1 in table, RK4 stages fall exactly on
    # table points, where the profile's slope is discontinuous and one rounding decides
    # which segment's slope a wheel sees; two differently compiled kernels (ride's and
    # the gradient's) then take different branches and part by 5e-4 of the peak, so a
    # difference of ride() is not a difference of the run the gradient is taken on.
    "bump": (lambda: obstacle_terrain(3.0), 10.3),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_true_peak_gradient_matches_finite_differences_through_card_files(case, tmp_path):
    make, speed = CASES[case]
    terrain = make()
    veh = ridejax.load_vehicle("m151a1")
    rep = sensitivities(veh, terrain, speed)
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    assert [r["name"] for r in rep["rows"]] == list(space.names)
    for which in ("peak", "peak_30hz"):
        assert rep[which]["unique"] and not rep[which]["near_tie"], rep[which]
    # The premise: ride() makes the run the gradient was taken on (to 1e-6: the two
    # kernels' rounding differs, measured 6e-9 on the random course; a branch taken
    # differently at a table point, as at 10 mph over the bump, moves it by ~5e-4).
    base = ridejax.ride(veh, terrain, speed, smoothing=DEFAULT_SMOOTHING)
    assert base.peak_g == pytest.approx(rep["peak_g"], rel=1e-6)
    assert base.peak_g_30hz == pytest.approx(rep["peak_g_30hz"], rel=1e-6)
    p0 = np.asarray(space.vector(veh), float)
    typ = space.typical_change(veh)
    d_peak = np.array([r["d_peak_g"] for r in rep["rows"]])
    d_peak30 = np.array([r["d_peak_g_30hz"] for r in rep["rows"]])
    # The five parameters that move the true peak most, that can move both ways.
    both = [j for j, r in enumerate(rep["rows"]) if r["direction"] == "both"]
    chosen = sorted(both, key=lambda j: -abs(d_peak[j] * typ[j]))[:5]
    worst = 0.0
    for j in chosen:
        h = 1e-2 * typ[j]
        runs = []
        for sgn in (1, -1):
            q = p0.copy()
            q[j] += sgn * h
            runs.append(_peaks_through_file(veh, space, q, terrain, speed,
                                            tmp_path / f"p{j}_{sgn}.veh"))
        (pa, ga, g30a, ka, k30a), (pb, gb, g30b, kb, k30b) = runs
        assert ka == kb == rep["peak"]["index"]  # the same sample: a difference of it
        assert k30a == k30b == rep["peak_30hz"]["index"]
        # The files hold the step (to ~7 digits) and, within 1e-4 of it, nothing else:
        # compare with the derivative along the step the files hold.
        dp = pa - pb
        assert dp[j] == pytest.approx(2 * h, rel=1e-4)
        assert np.all(np.delete(np.abs(dp) / typ, j) < 1e-4 * 2e-2), space.names[j]
        for name, diff, d in (("peak", ga - gb, d_peak), ("30 Hz peak", g30a - g30b, d_peak30)):
            along = float(d @ dp)
            assert diff == pytest.approx(along, rel=1e-2), (case, space.names[j], name, diff,
                                                            along)
            worst = max(worst, abs(diff / along - 1))
    print(f"{case}: largest relative difference {worst:.2e}")


# -- the tuning surrogate ----------------------------------------------------------------


def _short_runs():
    from ridejax.tune import RunSet

    veh = ridejax.load_vehicle("m151a1")
    courses = [random_profile(2.0, seed=3, n_points=31), random_profile(3.0, seed=4,
                                                                        n_points=31)]
    return veh, RunSet.of(veh, courses, [15.0])


@pytest.mark.slow  # two compiles of a batched run: ~90 s on a loaded 2-core machine
def test_smooth_peak_1pct_objective_is_within_one_percent_of_the_true_peaks():
    from ridejax.integrate import simulate
    from ridejax.tune import make_objective

    veh, runs = _short_runs()
    space = DesignSpace.of(veh, vary=("damper",))
    f = make_objective(space, veh, runs, "smooth_peak_1pct")
    value = float(jax.jit(f)(space.vector(veh)))
    peaks = jax.jit(jax.vmap(lambda road, speed: objectives.peak_g(simulate(
        veh, road, speed, n_steps=runs.n_steps, smoothing=DEFAULT_SMOOTHING))))(
        runs.roads, jnp.asarray(runs.speeds))
    # Each run's smooth peak is 0.99 % to 1 % above its true peak, so is their mean.
    mean = float(np.mean(np.asarray(peaks)))
    assert 1.0099 * mean <= value <= 1.01 * mean


@pytest.mark.slow
def test_tune_says_which_smooth_peak_it_used():
    from ridejax.tune import tune

    veh, runs = _short_runs()
    space = DesignSpace.of(veh, vary=("damper",))
    res = tune(veh, space, runs, objective="smooth_peak_1pct", steps=1, progress=False)
    info = res.objective_info
    assert res.objective == info["name"] == "smooth_peak_1pct" and res.unit == "g"
    assert "within 1 %" in info["description"] and len(info["temperatures_g"]) == 2
    assert all(t > 0 for t in info["temperatures_g"]) and info["excess"] == 0.01
    res0 = tune(veh, space, runs, objective="smooth_peak", steps=1, progress=False)
    assert res0.objective_info["temperature_g"] == 0.01
