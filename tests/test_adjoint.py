"""``simulate(checkpoint="adjoint")``: the hand-written discrete adjoint equals ``jax.grad``.

The reverse pass of :mod:`ridejax.adjoint` is the transpose of the same RK4 arithmetic
that ``jax.grad`` through ``checkpoint=True`` transposes, written out term by term: it
must give the same numbers to float64 rounding, not merely to a discretisation
tolerance.  Checked w.r.t. every spring and damper breakpoint of the Appendix I jeep
(and, through the static equilibrium, the initial state) on the first 0.8 s of the run
that ``test_gradients`` checks against central differences (the jeep over the 6-in
semicircle ROUND6 at 10 mph: both wheels cross the bump in that time), with the
smoothed curves and with the exact ones.

The tolerance, 1e-10 of the largest gradient entry.  The two computations differ only
in the order of operations (a ramp's blend as ``w p^2`` instead of ``(u + w)^2 / 4w``,
sums regrouped), i.e. by a few ulp (~1e-16 relative) per operation; summed over
~800 steps x 4 stages and amplified by the run's sensitivity to its state, the
difference measured on 1 500-step random-terrain runs is 4e-14 to 4e-13 of the largest
entry.  1e-10 leaves a factor ~300 for other machines and XLA versions, and is far
below what a wrong or missing term gives (it changes an entry at the relative size of
its contribution, not at the level of rounding).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest
from helpers import jeep
from vehicles import tracked6

from ridejax import objectives
from ridejax.adjoint import supported
from ridejax.catalog import load_terrain
from ridejax.design import DesignSpace
from ridejax.dynamics import DEFAULT_SMOOTHING, EXACT
from ridejax.integrate import make_road, simulate
from ridejax.units import MPH

REL = 1e-10
N_STEPS = 800


def _grads(veh, space, road, speed, smoothing, checkpoint, save="driver"):
    def f(p):
        tr = simulate(space.apply(veh, p), road, speed, n_steps=N_STEPS, smoothing=smoothing,
                      checkpoint=checkpoint, save=save)
        return objectives.absorbed_power_w(tr)

    value, grad = jax.jit(jax.value_and_grad(f))(space.vector(veh))
    return float(value), np.asarray(grad)


@pytest.fixture(scope="module")
def semicircle_run():
    veh = jeep()
    space = DesignSpace.of(veh, vary=("spring", "damper"), fix_origin=())
    road = make_road(veh, load_terrain("ROUND6"))
    return veh, space, road, 10.0 * MPH


@pytest.mark.parametrize("smoothing", [DEFAULT_SMOOTHING, pytest.param(EXACT, marks=pytest.mark.slow)],
                         ids=["smoothed", "exact"])  # exact: the same check again, slow set
def test_adjoint_equals_jax_grad(semicircle_run, smoothing):
    veh, space, road, speed = semicircle_run
    v_ref, g_ref = _grads(veh, space, road, speed, smoothing, True)
    v_adj, g_adj = _grads(veh, space, road, speed, smoothing, "adjoint")
    assert v_ref > 0 and np.max(np.abs(g_ref)) > 0
    assert abs(v_adj - v_ref) <= 1e-12 * abs(v_ref)
    assert np.max(np.abs(g_adj - g_ref)) <= REL * np.max(np.abs(g_ref))


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_adjoint_all_outputs(semicircle_run):
    """With ``save="all"`` (q, v, a sampled too) the same gradient."""
    veh, space, road, speed = semicircle_run
    _, g_ref = _grads(veh, space, road, speed, DEFAULT_SMOOTHING, True, save="all")
    _, g_adj = _grads(veh, space, road, speed, DEFAULT_SMOOTHING, "adjoint", save="all")
    assert np.max(np.abs(g_adj - g_ref)) <= REL * np.max(np.abs(g_ref))


def test_unsupported_vehicle_falls_back():
    """A vehicle the adjoint does not cover traces to exactly ``checkpoint=True``'s program.

    Under a trace, where ``checkpoint`` takes effect (an eager call runs the block kernels
    whatever ``checkpoint`` says, so comparing eager runs would not reach the fallback).
    The forward's jaxpr already holds the choice (``checkpoint=True`` wraps each step in
    JAX's ``checkpoint``; the adjoint is a ``custom_vjp``): equal jaxprs are the same
    program, hence the same numbers and gradients, without compiling either.
    """
    veh = tracked6()
    assert not supported(veh)
    road = make_road(veh, load_terrain("ROUND6"))

    def program(checkpoint):
        def f(v):
            return objectives.absorbed_power_w(
                simulate(v, road, 10.0 * MPH, n_steps=50, checkpoint=checkpoint))
        return str(jax.make_jaxpr(f)(veh))

    assert program("adjoint") == program(True)
    assert program("adjoint") != program(False)  # the comparison can tell programs apart
