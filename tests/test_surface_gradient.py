"""The gradient of a speed-limit surface (issue 13, item 3): d(6 W speed)/d(breakpoint).

:func:`ridejax.surface_gradient.limit_speed_gradients` gives every course's 6 W speed
and its derivative with respect to every design variable in one batched call (the
implicit-function rule ``dv*/dp = -(dP/dp)/(dP/dv)``, ``dP/dp`` by one vmapped reverse
pass over the courses at their solved speeds).  Checked from outside against limits
re-solved (:func:`ridejax.speed_limit.solve_limit_speed`, regula falsi to 1e-9 mph)
for vehicles perturbed in one parameter, central differences.

Tolerance 2 % (the issue's), and the step.  ``P(v)`` is not smooth at every scale: as
the speed moves, wheels cross road-table points at the sample times, which puts a fine
staircase of small jumps into ``P(v)`` (see
:func:`ridejax.speed_limit.limit_speed_gradient`), so its slope between jumps is not its
slope over a range of speeds (on a 60 ft course of 4 in RMS: 1.9 W/mph over 1e-3 mph, 2.5 W/mph
over 0.035 mph).  The rule's ``dP/dv`` is a secant over ``v* (1 +/- 0.2 %)``; the check must
measure the same thing, so its step in each parameter is chosen to move the re-solved
speed by about that half-width (``h = 0.002 v* / |dv*/dp|``), and the re-solved speeds
then span the same stretch of ``P(v)``.  What remains between the two: the O(h^2)
curvature of ``v*(p)`` over that step, the secant's own curvature error (~1e-4), and
the staircase itself: the rule's band is centred on the surface's root of the plain
mean (3.5e-3 and 1.4e-3 mph from the continuous form's on these two courses), the
re-solved speeds on the continuous form's, and each side samples the staircase at its
own speeds.  On the 60 ft course that sampling spreads the rule by about 2 % (sliding
its band's centre over ``v* (1 +/- 4e-4)``) and the differences by up to 2.6 % (steps
of h/2 to 2h); on the 80 ft course by 2.8-4.7 % and up to 7.5 % (measured 2026-12-18,
see :mod:`ridejax.surface_gradient`), more than the 2 % asked, hence its xfail at 1 ms.
That spread is the 1 ms step's: at 0.25 ms (``GRADIENT_DT``, the default step of the
surface gradient since 2026-12-18) both courses meet 2 %.
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax.cards import write_terrain
from ridejax.cli import main
from ridejax.commands.sensitivity import _parse_limit
from ridejax.design import DesignSpace
from ridejax.dynamics import DEFAULT_SMOOTHING
from ridejax.errors import InputError
from ridejax.integrate import DEFAULT_DT, make_road, steps_for
from ridejax.roughness import random_profile
from ridejax.speed_limit import NOT_REACHED, REACHED, solve_limit_speed
from ridejax.surface_gradient import GRADIENT_DT, limit_speed_gradients
from ridejax.units import MPH


def test_limit_option():
    assert _parse_limit("6W") == 6.0 and _parse_limit("4.5 w") == 4.5 and _parse_limit("6") == 6.0
    for bad in ("2.5g", "-1W", "W"):
        with pytest.raises(InputError):
            _parse_limit(bad)


def _courses():
    """Two short courses that reach 6 W between 6 and 30 mph (60 ft of 4 in RMS at
    11.4 mph, 80 ft of 3 in RMS at 18.4 mph), and a smooth one that does not.

    Not the 60 ft course of 4 in RMS, seed 4 (crossing at 8.70 mph): its P(v) has a
    kink 0.04 mph below the crossing (slope 1.5 W/mph below, 2.5 above: an event that
    starts there and moves with the damper), so v*(p) is not differentiable at the scale
    of any usable step: re-solved differences for the front damper's compression force
    gave 1.5e-3, then 0.74e-3 mph/lb for h = 0.5 and 15 lb, against the rule's 1.13e-3."""
    return [random_profile(4.0, seed=1, n_points=61, name="R4A"),
            random_profile(3.0, seed=3, n_points=81, name="R3C"),
            random_profile(0.5, seed=5, n_points=61, name="SMOOTH")]


FINE_DT = 2.5e-4
"""A step, s, that resolves the contact events these runs cross within a 1 ms step (the
rear tire leaving and meeting the ground, the rear jounce stop: see
:data:`ridejax.dynamics.DEFAULT_SMOOTHING`): at 1 ms they make the power rough in the
parameters below the check's scale; halving the step cut that roughness about 4x."""


def _surface(dt=None):
    veh = ridejax.load_vehicle("m151a1")
    courses = _courses()
    return veh, courses, limit_speed_gradients(veh, courses, np.arange(6.0, 31.0, 4.0), dt=dt)


@pytest.fixture(scope="module")
def surface():
    return _surface()  # the default step: GRADIENT_DT


@pytest.fixture(scope="module")
def coarse_surface():
    return _surface(DEFAULT_DT)


@pytest.mark.slow
def test_surface_gradient_statuses(surface):
    veh, courses, g = surface
    assert g.status[:2] == [REACHED, REACHED] and g.status[2] == NOT_REACHED
    assert np.all(np.isnan(g.dv_dp[2])) and np.isnan(g.speed_mph[2])
    assert g.space.names == DesignSpace.of(veh, vary=("spring", "damper")).names


@pytest.mark.slow
@pytest.mark.parametrize("i", [0, 1])
def test_surface_gradient_matches_re_solved_limits_of_perturbed_vehicles(surface, i):
    """At the default step (``GRADIENT_DT``, 0.25 ms: it resolves the contact events these
    runs cross) the rule meets 2 % on both courses (measured 2026-12-18: course 1 +2.1e-3
    and -4.8e-5, course 2 -3.2e-3 and -7.3e-3; at 0.5 ms course 2 passes and course 1's
    damper gives -2.6e-2)."""
    assert surface[2].dt == GRADIENT_DT == FINE_DT
    _check_against_re_solved(surface, i, dt=GRADIENT_DT)


@pytest.mark.slow
@pytest.mark.parametrize("i", [0, pytest.param(1, marks=pytest.mark.xfail(
    strict=False, reason="not met at 1 ms, why the default step is 0.25 ms: on the 80 ft "
    "course P(v) and dP/dp are rough below the secant's scale, so rule and re-solved "
    "differences each spread by several % (the differences by up to 7.5 % between h/2, h "
    "and 2h); measured -1.9e-2 (front damper compression force) and -4.0e-2 (rear spring "
    "force) against the 2 % asked; dP/dp averaged over the secant's ends gives -1.6e-2 and "
    "-5.6e-2"))])
def test_surface_gradient_at_1_ms(coarse_surface, i):
    """The same check with both sides at 1 ms (``dt=1e-3``, the ride's step): measured
    (2026-12-18) course 1 -3.5e-4 and +9.1e-3; course 2 -1.9e-2, -4.0e-2."""
    assert coarse_surface[2].dt == DEFAULT_DT
    _check_against_re_solved(coarse_surface, i, dt=DEFAULT_DT)


def _check_against_re_solved(surface, i, dt):
    veh, courses, g = surface
    space = g.space
    p0 = np.asarray(space.vector(veh), float)
    typ = g.typical_change
    # One kernel for the course's re-solves: the same n_steps throughout.
    step = dt
    n = steps_for(veh, make_road(veh, courses[i]), (g.speed_mph[i] - 1.0) * MPH, step)
    for name in ("wheel 1 damper force[3]", "wheel 2 spring force[2]"):
        j = space.names.index(name)
        h = 2e-3 * g.speed_mph[i] / abs(g.dv_dp[i, j])
        v = []
        for sgn in (1, -1):
            q = p0.copy()
            q[j] += sgn * h
            v.append(solve_limit_speed(space.apply(veh, jnp.asarray(q)), courses[i],
                                       g.speed_mph[i] - 1.0, g.speed_mph[i] + 1.0,
                                       smoothing=DEFAULT_SMOOTHING, dt=step, n_steps=n))
        fd = (v[0] - v[1]) / (2 * h)
        print(f"{name}, course {i + 1}: {g.dv_dp[i, j]:.6e} vs {fd:.6e} mph/{space.units[j]}"
              f" ({g.dv_dp[i, j] / fd - 1:+.2e}), h = {h:.4g}")
        assert abs(fd) * typ[j] > 1e-2  # a real effect: > 0.01 mph per typical change
        assert g.dv_dp[i, j] == pytest.approx(fd, rel=2e-2), (name, i, g.dv_dp[i, j], fd)


@pytest.mark.slow
def test_cli_surface_gradient_json(tmp_path, capsys):
    paths = []
    for c in _courses():
        paths += ["--terrain", str(write_terrain(c, tmp_path / f"{c.name}.ter"))]
    assert main(["sensitivity", "m151a1", *paths, "--speeds", "6:4:30", "--limit", "6W",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    c = rep["courses"]
    assert [x["status"] for x in c] == [REACHED, REACHED, NOT_REACHED]
    assert c[2]["d_limit_speed_mph"] is None and c[2]["limit_speed_mph"] is None
    d = c[0]["d_limit_speed_mph"]["wheel 1 damper force[3]"]
    assert d["unit"] == "lb" and d["d_limit_speed_mph"] != 0.0
    assert "wheel 1 damper rate[2]" not in c[0]["d_limit_speed_mph"]  # held: f(0) = 0


def _steps_handed_on(monkeypatch, owner, name, argv, dt):
    """The ``dt`` the command hands to ``owner.name`` (stubbed: no run is made), with
    ``--dt dt`` and without it."""

    class Reached(Exception):
        pass

    steps = []

    def stub(*a, **k):
        steps.append(k["dt"])
        raise Reached

    monkeypatch.setattr(owner, name, stub)
    for extra in (["--dt", dt], []):
        with pytest.raises(Reached):
            main([*argv, *extra])
    return steps


def test_cli_dt_is_passed_to_the_surface_gradient(monkeypatch):
    """``sensitivity --limit --dt`` hands the step to ``limit_speed_gradients``, and
    without ``--dt`` the gradient's default, 0.25 ms.  The numbers at a given step are
    checked in the slow tests."""
    import ridejax.surface_gradient as sg

    steps = _steps_handed_on(monkeypatch, sg, "limit_speed_gradients",
                             ["sensitivity", "m151a1", "--terrain", "RAND500", "--speeds",
                              "16:2:20", "--limit", "6W"], "0.002")
    assert steps == [0.002, GRADIENT_DT] and GRADIENT_DT == 2.5e-4


def test_gradient_step_is_the_finer_of_its_default_and_the_vehicles():
    """``gradient_step``: a step given is kept (the surface checks it); None gives 0.25 ms
    for the jeep (its own step, 1 ms, is coarser), and a vehicle whose fastest mode asks
    for less keeps its own: the jeep with 1 lb wheels (a wheel hop at 889 Hz, 0.125 ms)."""
    import warnings

    import equinox as eqx

    from ridejax.surface_gradient import gradient_step
    from ridejax.validate import choose_time_step

    veh = ridejax.load_vehicle("m151a1")
    assert gradient_step(veh, 2e-3) == 2e-3
    assert gradient_step(veh) == GRADIENT_DT
    light = eqx.tree_at(lambda v: [w.weight for w in v.wheels], veh,
                        [jnp.asarray(1.0)] * veh.n_wheels)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the step's reduction is announced
        own = choose_time_step(light)
        assert own < GRADIENT_DT and gradient_step(light) == own


@pytest.mark.slow
def test_cli_dt_reaches_the_surface_gradient(tmp_path, capsys, monkeypatch):
    """``sensitivity --limit --dt``: the CLI's limit speed and derivatives are those of
    ``limit_speed_gradients(..., dt=...)`` called directly, and not the default step's.

    Cheap on purpose: one 60 ft course (6 W at 11.4 mph), a three-speed grid around its
    crossing, a 2 ms step (half the default's runs), and one compiled gradient: the
    direct call is given the design space the CLI built (caught on its way through), so
    it reuses the CLI's compiled kernels (keyed by the space); the default step is told
    apart by its limit speed alone (the surface: forward runs, no second gradient to
    compile).  Tolerance 1e-9 relative: the CLI and the direct call run the same
    programs on the same inputs (the same terrain file read back, the same grid), so
    they agree to rounding (XLA:CPU is deterministic).  The
    step moves this course's 6 W speed by 8e-3 mph (7e-4 relative, 2 ms against 1 ms;
    its derivatives by percents: the front spring's by 4 %; the module's docstring says
    why short courses are step-sensitive), far above that tolerance and 80x the speed
    solves' own tolerance (xtol 1e-4 mph): a CLI that ignored ``--dt`` would give the
    default step's speed and fail the comparison.
    """
    import ridejax.surface_gradient as sg
    from ridejax.speed_limit import speed_limit_surface

    seen = []
    real = sg.limit_speed_gradients

    def spy(*a, **k):
        seen.append(real(*a, **k))
        return seen[-1]

    monkeypatch.setattr(sg, "limit_speed_gradients", spy)
    course = _courses()[0]
    path = write_terrain(course, tmp_path / f"{course.name}.ter")
    assert main(["sensitivity", "m151a1", "--terrain", str(path), "--speeds", "10:2:14",
                 "--limit", "6W", "--dt", "0.002", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["dt_s"] == 0.002
    (c,) = rep["courses"]
    veh = ridejax.load_vehicle("m151a1")
    ter = ridejax.load_terrain(str(path))
    speeds = np.array([10.0, 12.0, 14.0])
    coarse = real(veh, [ter], speeds, dt=2e-3, space=seen[0].space)
    assert coarse.status == [REACHED] and coarse.space.names == seen[0].space.names
    cli = np.array([c["d_limit_speed_mph"][n]["d_limit_speed_mph"] for n in coarse.space.names])
    np.testing.assert_allclose(cli, coarse.dv_dp[0], rtol=1e-9, atol=0)
    assert c["limit_speed_mph"] == pytest.approx(coarse.speed_mph[0], rel=1e-9, abs=0)
    default = speed_limit_surface(veh, [ter], speeds, smoothing=DEFAULT_SMOOTHING,
                                  xtol_mph=1e-4)  # limit_speed_gradients' own surface
    assert float(default.grid.dt) == DEFAULT_DT and default.crossings.status[0] == REACHED
    gap = abs(float(default.crossings.speed_mph[0]) - coarse.speed_mph[0])
    assert gap > 1e-3, gap  # 10x the solves' xtol and 1e5x the tolerance; measured 8e-3


BAD_DT = [("0", "a step (s): a finite number > 0"), ("-1e-3", "a finite number > 0"),
          ("nan", "a finite number > 0"), ("inf", "a finite number > 0"),
          ("0.5", "a step dt <= 0.00684 s")]  # the jeep's fastest mode (23 Hz, stiffest)


@pytest.mark.parametrize("mode", [["BUMPS3"], ["--terrain", "BUMPS3", "--limit", "6W"]],
                         ids=["one run", "surface gradient"])
@pytest.mark.parametrize(("dt", "says"), BAD_DT, ids=[d for d, _ in BAD_DT])
def test_cli_bad_dt_is_refused_naming_it(monkeypatch, capsys, mode, dt, says):
    """A bad ``--dt`` is an InputError naming ``--dt`` and what it expects, before any
    run (the computations are stubbed to fail if reached)."""
    import ridejax.surface_gradient
    import ridejax.tune

    def no_run(*a, **k):
        raise AssertionError("ran with a bad --dt")

    monkeypatch.setattr(ridejax.surface_gradient, "limit_speed_gradients", no_run)
    monkeypatch.setattr(ridejax.tune, "sensitivities", no_run)
    assert main(["sensitivity", "m151a1", *mode, f"--dt={dt}"]) == 2
    err = capsys.readouterr().err
    assert "field --dt = " in err and says in err, err


def test_cli_dt_reaches_the_one_run_sensitivities(monkeypatch):
    """The one-run form passes ``--dt`` on too (and 1 ms without it, as before)."""
    import ridejax.tune

    steps = _steps_handed_on(monkeypatch, ridejax.tune, "sensitivities",
                             ["sensitivity", "m151a1", "BUMPS3"], "0.0005")
    assert steps == [5e-4, DEFAULT_DT]
