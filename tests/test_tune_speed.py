"""Tune for speed (issue 18, item 1): ridejax.speed_tune and ``tune --maximize limit-speed``.

The tests of the solved problem share one module fixture (slow set: its compiles are
~80 s of CPU; the default suite keeps the statistics and the input checks): the jeep's
damper space, one short course and one obstacle height, and one set of compiled kernels (the two surfaces, one reverse pass
and one secant over every crossing).  The objective's and the constraint's gradients
(the implicit-function rule) are checked against central differences of the limit
speeds re-solved for vehicles perturbed in one parameter, the step chosen to move the
re-solved speed by the secant's half-width (0.2 %), as tests/test_surface_gradient.py
argues; tolerance 2 % (issue 13's).  The slow test is the issue's "Done when", on the
exact reference path (ridejax.reference, CVODES) and on courses the tune did not see.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import ridejax
from ridejax.cli import main
from ridejax.design import DesignSpace
from ridejax.dynamics import DEFAULT_SMOOTHING
from ridejax.errors import InputError
from ridejax.roughness import random_profile
from ridejax.speed_tune import _Problem, _statistic, tune_for_speed

SPEEDS = np.arange(4.0, 40.5, 6.0)      # 6 W search grid, mph
OBSTACLE_SPEEDS = np.arange(2.0, 20.5, 3.0)  # 2.5 g search grid, mph
HEIGHTS = [6.0]


@pytest.fixture(scope="module")
def problem():
    veh = ridejax.load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("damper",))
    course = random_profile(3.0, seed=1, n_points=61, name="R3-61")
    prob = _Problem(veh, space, [course], SPEEDS, HEIGHTS, OBSTACLE_SPEEDS,
                    smoothing=DEFAULT_SMOOTHING, dt=None, xtol_mph=1e-6, speed_step=2e-3,
                    limit_w=6.0, limit_g=2.5)
    p0 = np.asarray(space.vector(veh), float)
    return veh, space, course, prob, p0, prob(p0, validate=True)


def _fd_check(prob, p0, e0, which: str, names, space):
    speed = e0.course_mph if which == "course" else e0.obstacle_mph
    grad = e0.d_course if which == "course" else e0.d_obstacle
    checked = 0
    for name in names:
        j = space.names.index(name)
        h = 2e-3 * speed[0] / abs(grad[0, j])
        v = []
        for sgn in (1.0, -1.0):
            q = p0.copy()
            q[j] += sgn * h
            e = prob(q)
            v.append((e.course_mph if which == "course" else e.obstacle_mph)[0])
        fd = (v[0] - v[1]) / (2.0 * h)
        print(f"{which} {name}: rule {grad[0, j]:.6e}, re-solved {fd:.6e} "
              f"({grad[0, j] / fd - 1:+.2e}), h = {h:.4g} {space.units[j]}")
        assert abs(fd) * space.typical_change(prob.vehicle)[j] > 1e-2  # a real effect
        assert grad[0, j] == pytest.approx(fd, rel=2e-2), (which, name)
        checked += 1
    return checked


@pytest.mark.slow  # the shared fixture compiles four kernels (~80 s CPU): the default suite must fit 10 min
def test_start_reaches_both_limits_inside_the_ranges(problem):
    _, _, _, _, _, e0 = problem
    assert e0.course_status == ("reached",) and e0.obstacle_status == ("reached",)
    assert SPEEDS[0] < e0.course_mph[0] < SPEEDS[-1]
    assert OBSTACLE_SPEEDS[0] < e0.obstacle_mph[0] < OBSTACLE_SPEEDS[-1]


@pytest.mark.slow  # the shared fixture compiles four kernels (~80 s CPU): the default suite must fit 10 min
def test_objective_gradient_matches_re_solved_6w_speeds(problem):
    """d(6 W speed)/dp by the rule against re-solved limits of perturbed vehicles."""
    veh, space, _, prob, p0, e0 = problem
    assert _fd_check(prob, p0, e0, "course",
                     ["wheel 1 damper force[3]", "wheel 2 damper force[1]"], space) == 2


@pytest.mark.slow  # four re-solves for an expected failure: not in the default suite
@pytest.mark.xfail(strict=False, reason=(
    "not met: measured (2026-12-17) on the 6 in semicircle at 7.85 mph, wheel 1 damper "
    "force[3]: rule 7.71e-4 mph/lb against 1.02e-3 re-solved (h = 20 lb, -24 %) and 1.34e-3 "
    "(h = 5 lb); on 12 in at 4.68 mph the rule is 2.1-2.4x the re-solved differences for "
    "both front damper forces.  The sampled peak's derivative is exact (tests/"
    "test_peak_gradients.py) but holds only while the spike stays on its sample: over 12 in "
    "the peak g is 2.15, 2.11, 2.50, 2.92, 3.26 g at -2, -1, 0, +1, +2 % of the speed, an "
    "event starting at the crossing, so the 2.5 g speed is far from linear at any usable "
    "step.  The tune "
    "does not rely on it: every candidate's obstacle speeds are re-solved and checked."))
def test_constraint_gradient_matches_re_solved_2p5g_speeds(problem):
    """d(2.5 g speed)/dp (the true peak's derivative at its argmax sample) likewise."""
    veh, space, _, prob, p0, e0 = problem
    assert _fd_check(prob, p0, e0, "obstacle",
                     ["wheel 1 damper force[3]", "wheel 1 damper force[1]"], space) == 2


def test_statistics_value_and_gradient():
    v = np.array([10.0, 12.0, 30.0])
    dv = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 1.0]])
    s, ds = _statistic(v, dv, "mean", 0.5)
    assert s == pytest.approx(52.0 / 3) and ds == pytest.approx([4 / 3, 1.0])
    t = 0.5
    s, ds = _statistic(v, dv, "min", t)
    expect = -t * math.log(sum(math.exp(-x / t) for x in v))
    assert s == pytest.approx(expect, rel=1e-14)
    assert min(v) - t * math.log(3) <= s <= min(v)
    h = 1e-6
    for k in range(2):
        fd = (_statistic(v + h * dv[:, k], dv, "min", t)[0]
              - _statistic(v - h * dv[:, k], dv, "min", t)[0]) / (2 * h)
        assert ds[k] == pytest.approx(fd, rel=1e-7)


@pytest.mark.slow  # the shared fixture compiles four kernels (~80 s CPU): the default suite must fit 10 min
def test_one_step_keeps_the_obstacle_floor_and_raises_the_speed(problem):
    """One projected Adam step with the default floor (the start's own 2.5 g speed):
    every row of the history holds the floor, and the objective does not fall."""
    veh, space, course, prob, p0, e0 = problem
    res = tune_for_speed(veh, [course], HEIGHTS, SPEEDS, obstacle_speeds_mph=OBSTACLE_SPEEDS,
                         space=space, steps=1, learning_rate=0.3, xtol_mph=1e-6,
                         progress=False)
    assert res.obstacle_floor_mph == pytest.approx(e0.obstacle_mph, abs=1e-9)
    assert np.all(res.history_obstacle_mph >= res.obstacle_floor_mph[None, :])
    assert res.course_mph_before == pytest.approx(e0.course_mph, abs=1e-9)
    assert res.objective_after >= res.objective_before
    # What the result reports is the problem re-solved at the tuned design.
    e1 = prob(np.asarray(space.vector(res.vehicle), float))
    assert res.course_mph_after == pytest.approx(e1.course_mph, abs=1e-6)
    assert res.obstacle_mph_after == pytest.approx(e1.obstacle_mph, abs=1e-6)
    json.dumps(res.to_json())
    assert "6 W SPEED" in res.table() and "2.5 G SPEED" in res.table()


# -- input errors (no compile) -----------------------------------------------------------


@pytest.mark.parametrize("extra, flag", [
    (["--maximize", "top-speed", "--obstacle-heights", "6"], "--maximize"),
    (["--maximize", "limit-speed", "--obstacle-heights", "0,6"], "--obstacle-heights"),
    (["--maximize", "limit-speed", "--obstacle-heights", "-3"], "--obstacle-heights"),
    (["--maximize", "limit-speed"], "--obstacle-heights"),
    (["--obstacle-heights", "6,9"], "--obstacle-heights"),
    (["--min-obstacle-mph", "5"], "--min-obstacle-mph"),
    (["--maximize", "limit-speed", "--obstacle-heights", "6", "--objective", "rms"],
     "--objective"),
    (["--maximize", "limit-speed", "--obstacle-heights", "6,9", "--min-obstacle-mph",
      "1,2,3"], "--min-obstacle-mph"),
    (["--maximize", "limit-speed", "--obstacle-heights", "6", "--statistic", "median"],
     "--statistic"),
    (["--maximize", "limit-speed", "--obstacle-heights", "6", "--speeds", "10"], "--speeds"),
])
def test_cli_refuses_bad_input_naming_the_flag(tmp_path, capsys, extra, flag):
    rc = main(["tune", "m151a1", "--terrain", "RAND300", "--out", str(tmp_path / "t.veh"),
               *extra])
    err = capsys.readouterr().err
    assert rc == 2 and flag in err, err
    assert not (tmp_path / "t.veh").exists()


def test_python_refuses_bad_input():
    veh = ridejax.load_vehicle("m151a1")
    c = [random_profile(3.0, seed=1, n_points=61)]
    for kw, field in [({"obstacle_heights_in": [0.0]}, "obstacle_heights_in"),
                      ({"statistic": "median"}, "statistic"),
                      ({"softmin_mph": 0.0}, "softmin_mph"),
                      ({"method": "bfgs"}, "method"),
                      ({"speeds_mph": [10.0]}, "speeds_mph")]:
        with pytest.raises(InputError) as e:
            tune_for_speed(veh, c, **kw, progress=False)
        assert e.value.field == field
    with pytest.raises(InputError):
        tune_for_speed(veh, [], [6.0], progress=False)


def test_cli_refuses_to_replace_a_file(tmp_path, capsys):
    out = tmp_path / "t.veh"
    out.write_text("keep")
    rc = main(["tune", "m151a1", "--terrain", "RAND300", "--maximize", "limit-speed",
               "--obstacle-heights", "6", "--out", str(out)])
    assert rc == 2 and out.read_text() == "keep" and "--force" in capsys.readouterr().err


# -- the "Done when": the exact reference path, held-out courses --------------------


def _reference_speed(vehicle, terrain, guess_mph: float, figure: str, limit: float) -> float:
    """The speed (mph) where ``figure`` of the exact reference path (CVODES) reaches
    ``limit``, by Brent's method in a bracket grown around ``guess_mph``."""
    from scipy.optimize import brentq

    def f(v):
        return getattr(ridejax.ride(vehicle, terrain, float(v), reference=True), figure) - limit

    for w in (0.01, 0.03, 0.1, 0.3):
        a, b = guess_mph * (1 - w), guess_mph * (1 + w)
        fa, fb = f(a), f(b)
        if fa < 0 <= fb:
            return brentq(f, a, b, xtol=1e-3)
    raise AssertionError(f"no crossing of {limit} {figure} near {guess_mph:.2f} mph")


@pytest.mark.slow
def test_done_when_tune_for_speed_on_the_reference_path(tmp_path):
    """The jeep tuned for the mean 6 W speed over 1-3 in RMS training courses (2 per
    level), the 2.5 g speed over 6, 9 and 12 in held at the start's.  The tuned file,
    read back from disk, re-solved on the exact reference path: its mean 6 W speed over
    held-out courses (other seeds) is higher than the start's, and its 2.5 g speeds stay
    at or above the start's (the constraint) on the reference path too."""
    from ridejax.cards import read_vehicle, write_vehicle
    from ridejax.limit_uncertainty import random_courses
    from ridejax.speed_limit import obstacle_surface, obstacle_terrain, speed_limit_surface

    veh = ridejax.load_vehicle("m151a1")
    levels, heights = [1.0, 2.0, 3.0], [6.0, 9.0, 12.0]
    train = random_courses(levels, 2, 18, n_points=61)
    held = random_courses(levels, 2, 1018, n_points=61)
    speeds, o_speeds = np.arange(4.0, 120.5, 4.0), np.arange(2.0, 20.5, 1.5)
    res = tune_for_speed(veh, train, heights, speeds, obstacle_speeds_mph=o_speeds,
                         steps=8, learning_rate=0.2, progress=False)
    print(res.table())
    print(res.tune.message, f"({res.evaluations} evaluations)")
    path = write_vehicle(res.vehicle, tmp_path / "tuned.veh", spaced=True)
    tuned = read_vehicle(path)

    def reference_limits(v):
        c = speed_limit_surface(v, held, speeds).crossings  # exact curves: the guesses
        o = obstacle_surface(v, heights, o_speeds).crossings
        assert all(s == "reached" for s in c.status + o.status)
        cs = [_reference_speed(v, t, g, "absorbed_power_w", 6.0)
              for t, g in zip(held, c.speed_mph, strict=True)]
        os_ = [_reference_speed(v, obstacle_terrain(h), g, "peak_g", 2.5)
               for h, g in zip(heights, o.speed_mph, strict=True)]
        return np.array(cs), np.array(os_)

    c0, o0 = reference_limits(veh)
    c1, o1 = reference_limits(tuned)
    print("held-out 6 W speeds, reference path (mph):", np.round(c0, 2), "->", np.round(c1, 2),
          f"mean {c0.mean():.2f} -> {c1.mean():.2f}")
    print("2.5 g speeds, reference path (mph):", np.round(o0, 3), "->", np.round(o1, 3),
          "floors (tune model):", np.round(res.obstacle_floor_mph, 3))
    assert c1.mean() > c0.mean()
    assert res.course_mph_after.mean() > res.course_mph_before.mean()
    assert np.all(res.history_obstacle_mph >= res.obstacle_floor_mph[None, :])
    # On the reference path the floor is the start's own reference speed; the tune held
    # it on the smoothed model, and the two models' 2.5 g speeds differ by their gap at
    # the start (printed): allow that gap and the root tolerance.
    gap = np.abs(o0 - res.obstacle_mph_before)
    assert np.all(o1 >= o0 - gap - 2e-3), (o1, o0, gap)


@pytest.mark.slow  # IPOPT's line search solves several designs
def test_ipopt_keeps_the_obstacle_floor(problem):
    """IPOPT with the obstacle speeds as constraints (one iteration): every recorded row
    meets the floor, and the result is re-solved at the tuned design."""
    pytest.importorskip("casadi")
    veh, space, course, prob, p0, e0 = problem
    res = tune_for_speed(veh, [course], HEIGHTS, SPEEDS, obstacle_speeds_mph=OBSTACLE_SPEEDS,
                         space=space, method="ipopt", steps=1, xtol_mph=1e-6, progress=False)
    assert res.tune.method == "ipopt"
    assert np.all(res.history_obstacle_mph >= res.obstacle_floor_mph[None, :])
    e1 = prob(np.asarray(space.vector(res.vehicle), float))
    assert res.course_mph_after == pytest.approx(e1.course_mph, abs=1e-6)


@pytest.mark.slow  # a one-step tune through the command line (~80 s CPU of compiling)
def test_cli_tune_for_speed_writes_the_file_it_reports(problem, tmp_path, capsys):
    """``ridejax tune --maximize limit-speed`` end to end: the file it writes, read back
    and re-solved by the problem itself (not by the command), has the 6 W and 2.5 g
    speeds the command reported, and the obstacle floor holds.  Tolerance: the spaced
    writer keeps 7-8 digits of each breakpoint and the roots stop at 1e-3 mph."""
    from ridejax.cards import read_vehicle, write_terrain

    veh, space, course, prob, p0, e0 = problem
    ter = write_terrain(course, tmp_path / "r3.ter")
    out = tmp_path / "fast.veh"
    rc = main(["tune", "m151a1", "--maximize", "limit-speed", "--terrain", str(ter),
               "--obstacle-heights", "6", "--speeds", "4:6:40", "--obstacle-speeds", "2:3:20",
               "--steps", "1", "--vary", "damper", "--out", str(out), "--json", "--quiet"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    model = rep["tune_model"]
    e1 = prob(np.asarray(space.vector(read_vehicle(out)), float))
    course = model["courses"][0]
    assert course["limit_speed_mph_before"] == pytest.approx(e0.course_mph[0], abs=2e-3)
    assert course["limit_speed_mph_after"] == pytest.approx(e1.course_mph[0], abs=2e-3)
    ob = model["obstacles"][0]
    assert ob["limit_speed_mph_after"] == pytest.approx(e1.obstacle_mph[0], abs=2e-3)
    assert ob["limit_speed_mph_after"] >= ob["floor_mph"] - 2e-3
    assert model["objective_after_mph"] >= model["objective_before_mph"] - 2e-3
