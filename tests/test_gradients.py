"""Gradients of absorbed power and of the smooth peak: finite differences and CasADi.

Two independent checks of ``jax.grad`` through the checkpointed run, w.r.t. every
breakpoint (deflection or rate, and force), the initial and the final slope of the
Appendix I jeep's spring and damper curves, both wheels (28 numbers):

1. **Central differences of the same smoothed model** (DEFAULT_SMOOTHING), to 1e-5
   relative, on the jeep over the 6-in semicircle at 10 mph (1.5 s): the run hits the
   jounce stop, crosses every damper knot and lifts both tires off, so every kink of
   the model is inside the checked derivatives.

   The step.  With ``h`` per variable, the central difference errs by the truncation
   ``h^2 f'''/6`` plus the rounding ``eps_f |f| / h`` (``eps_f`` the relative noise of
   the computed objective).  The objective's curvature in a knot comes from the
   blends of width ``w`` (0.01 in, 0.05 in/s) that the smoothing puts at each kink, so
   ``h`` must be small against ``w``; and the variables span ft/s to 5e4 lb/ft, so ``h``
   is taken per variable from its typical change ``c`` (1 in or 1 in/s for a knot
   position, 10 % of the curve's largest force or slope otherwise): ``h = 1e-4 c``,
   i.e. 1e-4 in for a knot position (1 % of the deflection blend's half-width).
   Measured on this run (h from 1e-2 c down to 1e-6 c): the error falls
   100x per 10x step down to ``h = 1e-4 c`` (pure O(h^2): largest relative error about
   1e-8 there) and rises again below 1e-5 c, where rounding with ``eps_f ~ 2e-16``
   takes over.  The test checks that regime itself: the differences at ``h`` and
   ``2 h`` must agree to the same tolerance (an O(h^2) error changes by 4x).

   Derivatives that are zero (the spring's initial slope: the deflection never goes
   below 0; a damper slope past a knot never reached by that wheel) compare absolutely:
   an error below ``1e-5 * 1e-4 |f| / c``, i.e. a change of the objective of 1e-9 of
   its value per typical change, is zero for any purpose, and lies ~50x above the
   rounding floor ``eps_f |f| / h = 2e-12 |f| / c``.

2. **CasADi forward sensitivities of the exact model** (ridejax.reference_sensitivity:
   CVODES on the exact equations and their variational equations, parameters as
   CasADi symbols), to 1e-3 relative, on a run where the exact model is differentiable:
   a 0.2-in cosine bump at 10 mph.  Every spring stays on its middle segment, every
   tire in contact, every damper between its outer knots; the dampers cross their
   (0, 0) knot transversally, which a continuous vector field survives without a jump
   in the sensitivity.  The damper sits *on* that knot at rest, so the exact model has
   no derivative with respect to the knot's rate (left and right ones differ by the
   slope change: JAX's exact path returns their mean): that one number per wheel is
   left out.  The JAX side is the exact (unsmoothed) model, whose derivative is the one
   that exists here; the smoothed model's gradient differs from it by the smoothing's
   own bias (up to ~1 % for the damper knots on this tiny-amplitude run; see the slow
   test).  The tolerance 1e-3 covers RK4 at 1 ms against CVODES at 1e-10 (measured
   agreement ~1e-4).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import jeep

from ridejax import metrics, objectives
from ridejax.catalog import load_terrain
from ridejax.design import DesignSpace
from ridejax.dynamics import DEFAULT_SMOOTHING, EXACT, suspension_deflections
from ridejax.integrate import make_road, simulate, steps_for
from ridejax.reference_sensitivity import exact_sensitivities
from ridejax.terrain import Terrain
from ridejax.units import INCH, MPH, G

REL = 1e-5


@pytest.fixture(scope="module")
def jeep_space():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("spring", "damper"), fix_origin=())
    return veh, space


def _figures_fn(veh, space, road, speed, n, smoothing):
    def f(p):
        tr = simulate(space.apply(veh, p), road, speed, n_steps=n, smoothing=smoothing)
        return jnp.stack([objectives.absorbed_power_w(tr), objectives.smooth_peak_g(tr)])

    return f


def _compare(g, ref, f0, typ, rel, what):
    """|g - ref| <= rel * max(|ref|, 1e-4 |f0| / typ) elementwise (see module notes)."""
    floor = 1e-4 * abs(f0) / typ
    err = np.abs(g - ref)
    scale = np.maximum(np.abs(ref), floor)
    bad = np.flatnonzero(err > rel * scale)
    assert bad.size == 0, (what, [(int(j), g[j], ref[j], err[j] / scale[j]) for j in bad])


def test_space_is_every_spring_and_damper_breakpoint(jeep_space):
    veh, space = jeep_space
    assert space.size == 2 * (2 * 2 + 2 + 2 * 3 + 2)
    assert space.names[:3] == ("wheel 1 spring deflection[1]", "wheel 1 spring deflection[2]",
                               "wheel 1 spring force[1]")
    assert set(space.units) == {"ft", "lb", "lb/ft", "ft/s", "lb-s/ft"}


def test_grad_matches_central_difference_of_smoothed_model(jeep_space):
    veh, space = jeep_space
    road = make_road(veh, load_terrain("ROUND6"))
    speed = 10.0 * MPH
    n = steps_for(veh, road, speed)
    f = _figures_fn(veh, space, road, speed, n, DEFAULT_SMOOTHING)
    p0 = space.vector(veh)
    jac = np.asarray(jax.jit(jax.jacrev(f))(p0))  # (2, 28): power, smooth peak

    # The finite differences evaluate ``f`` eagerly, perturbed vehicle by perturbed
    # vehicle: the same function (an eager run is the traced run's steps, by blocks of
    # one compiled kernel, from the same static solve), so the differences check the
    # traced gradient, and no second program of the whole run is compiled for them.
    def f_eager(p):
        return np.asarray(f(jnp.asarray(p)))

    # This run exercises every kind of kink (the premise of the check).
    tr = simulate(space.apply(veh, p0), road, speed, n_steps=n, smoothing=DEFAULT_SMOOTHING)
    d, dd = jax.jit(jax.vmap(lambda q, v: suspension_deflections(q, v, veh)))(tr.q, tr.v)
    assert np.max(d) > 10.0 * INCH                       # jounce stop
    assert np.min(dd) < -34.8 * INCH and np.max(dd) > 14.4 * INCH  # outer damper knots
    assert np.min(tr.road - tr.q[:, 2:4]) < 0.0          # tire lift-off

    typ = space.typical_change(veh)
    fds = []
    for mult in (1.0, 2.0):
        h = 1e-4 * mult * typ
        e = np.diag(h)
        fds.append(np.stack([(f_eager(p0 + e[j]) - f_eager(p0 - e[j])) / (2.0 * h[j])
                             for j in range(h.size)], axis=1))  # (2, 28)
    f0 = f_eager(p0)
    for k, what in enumerate(("absorbed power", "smooth peak")):
        _compare(jac[k], fds[0][k], f0[k], typ, REL, f"{what}: grad vs FD(h)")
        _compare(fds[1][k], fds[0][k], f0[k], typ, REL, f"{what}: FD(2h) vs FD(h)")
    # Most derivatives are far from zero: the relative test is not vacuous.
    assert np.sum(np.abs(jac[0]) * typ > 1e-3 * f0[0]) >= 20


def _cosine_bump(height_in=0.2, length_ft=4.0, total_ft=30.0, at_ft=5.0) -> Terrain:
    s = np.arange(int(round(total_ft * 12)) + 1) / 12.0
    inside = (s >= at_ft) & (s <= at_ft + length_ft)
    z = np.where(inside, height_in * INCH * 0.5 * (1 - np.cos(2 * np.pi * (s - at_ft)
                                                             / length_ft)), 0.0)
    return Terrain(np.round(z, 9), 1.0 / 12.0, label="0.2 IN COSINE BUMP")


@pytest.fixture(scope="module")
def small_bump_case(jeep_space):
    veh, space_all = jeep_space
    mask = jax.tree_util.tree_map(np.copy, space_all.mask)
    for w in mask.wheels:
        w.damper.curve.x[1] = False  # the knot the damper sits on at rest (see notes)
    space = DesignSpace(veh, mask)
    road = make_road(veh, _cosine_bump())
    speed, n = 10.0 * MPH, 2500
    assert steps_for(veh, road, speed) > n  # every sample inside the run
    ref = exact_sensitivities(veh, road, speed, space, n_steps=n)
    return veh, space, road, speed, n, ref


def test_small_bump_run_is_differentiable(small_bump_case):
    veh, space, road, speed, n, ref = small_bump_case
    tr = simulate(veh, road, speed, n_steps=n)
    d, dd = jax.vmap(lambda q, v: suspension_deflections(q, v, veh))(tr.q, tr.v)
    sp, dm = veh.wheels[0].spring, veh.wheels[0].damper.curve
    assert float(sp.x[0]) < np.min(d) and np.max(d) < float(sp.x[1])
    assert float(dm.x[0]) < np.min(dd) and np.max(dd) < float(dm.x[2])
    assert np.min(tr.road - tr.q[:, 2:4]) > 0.0
    # The reference's own trajectory is the JAX exact path's to RK4's accuracy.
    assert np.max(np.abs(np.asarray(tr.driver_accel) - ref.driver_accel)) < 1e-3


def _reference_metric_gradients(ref, dt):
    """The reference's d(metric)/dp: the metric's gradient in the acceleration (jax.grad
    of the same metric code, every sample valid) times the exact sensitivities."""
    return (ref.metric_gradient(lambda a: metrics.absorbed_power_w(a, dt)),
            ref.metric_gradient(lambda a: objectives.smooth_max(
                jnp.concatenate([a, -a]) / G, objectives.DEFAULT_PEAK_TEMPERATURE_G)))


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_grad_matches_casadi_forward_sensitivities(small_bump_case):
    veh, space, road, speed, n, ref = small_bump_case
    f = _figures_fn(veh, space, road, speed, n, EXACT)
    p0 = space.vector(veh)
    jac = np.asarray(jax.jit(jax.jacrev(f))(p0))
    g_power, g_peak = _reference_metric_gradients(ref, ref.dt)
    f0 = np.asarray(f(p0))
    typ = space.typical_change(veh)
    _compare(jac[0], g_power, f0[0], typ, 1e-3, "absorbed power vs CasADi")
    _compare(jac[1], g_peak, f0[1], typ, 1e-3, "smooth peak vs CasADi")
    assert np.sum(np.abs(g_power) * typ > 1e-3 * f0[0]) >= 12


@pytest.mark.slow
def test_smoothed_grad_near_exact_sensitivities(small_bump_case):
    """The default (smoothed) gradient against the exact one: the smoothing's bias.

    Not an AD check (that is the test above): the smoothed model is a different model,
    whose damper-knot derivatives differ by ~w / (rate amplitude) where the dampers
    cross their zero-rate knot; 0.05 in/s against ~2 in/s here, so 3e-2 allowed.
    """
    veh, space, road, speed, n, ref = small_bump_case
    f = _figures_fn(veh, space, road, speed, n, DEFAULT_SMOOTHING)
    p0 = space.vector(veh)
    jac = np.asarray(jax.jit(jax.jacrev(f))(p0))
    g_power, g_peak = _reference_metric_gradients(ref, ref.dt)
    f0 = np.asarray(f(p0))
    typ = space.typical_change(veh)
    _compare(jac[0], g_power, f0[0], typ, 3e-2, "smoothed power vs CasADi")
    _compare(jac[1], g_peak, f0[1], typ, 3e-2, "smoothed peak vs CasADi")
