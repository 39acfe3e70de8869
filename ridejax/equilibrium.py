"""Static equilibrium on level ground: the initial condition of every run.

The static state solves ``generalized_forces(q, 0) = 0`` on level ground, with the
actual (piecewise-linear) curves: no linearisation on "the segment of the average
static load" as the 1978 program did, so vehicles whose wheels sit on different spring
segments start exactly at rest.  The sprocket and the hitch carry no load at static
(the sprocket has positive clearance; the hitch is referenced to its static height),
so they are left out of the solve.

Which equilibrium.  A spring with a falling segment can balance one load at up to three
deflections (rising, falling, on the jounce stop).  The solve returns the one reached by
*loading the springs from zero deflection*: it starts from ``q = 0`` (every spring and
tire at zero deflection, hull level) and applies the load in ``_STAGES`` equal steps,
settling each by going down the potential energy ``V`` (the static forces are
``-grad V``: springs, tires and gravity are conservative), never past the first
minimum of ``V`` along a step.  So a spring whose load stays below its peak keeps its
rising-segment deflection, even where a jounce-stop equilibrium also exists, and one
loaded past its peak snaps through to the next rising segment, as a heavily damped
vehicle lowered onto its springs would.  Unstable equilibria (a spring resting on a
falling segment) repel the iteration.  The choice is deterministic: one start, one
rule at every step.

Each step (one ``lax.while_loop``, at most ``_DESCENT_ITERS + _NEWTON_ITERS`` steps:
pure, jittable, vmappable; 19 on the Appendix I jeep and on tracked6) is Newton's on the
mass-scaled stiffness ``A = -M^-1/2 J M^-1/2``, shifted by ``sigma I`` where ``A`` is not
positive definite (``sigma = -2 lambda_min``: the step still goes downhill), each
coordinate's change capped at 0.1 ft (rad), pitch angles kept within +-45 deg.  If the
directional derivative of ``V`` turns positive on the step, the step is cut at its
first zero, bracketed by sampling it at every knot any curve crosses on the way
(between those it is linear on the exact curves).  On rising segments ``sigma = 0`` and
the step is plain Newton (exact in one step on linear segments), so a vehicle whose
curves rise everywhere gets the same, unique, state as the plain Newton solve did.

Only where the loading has not balanced after ``_DESCENT_ITERS`` steps (a spring that
pushes the hull up without bound, a static deflection more than ~10 ft away, no
equilibrium at all) does the loop go on as the classic solve: plain Newton from the
average-load guess.  Its state is returned if it leaves less unbalanced: such a state
(unstable, or far past a stop) is then reported by
:func:`ridejax.validate.validate_vehicle`, which names the spring.

The gradient is the implicit-function one, ``dq/dp = -J^{-1} dR/dp``, obtained by taking
one Newton step from the (gradient-stopped) converged point.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._aot import kept
from .curves import is_static_width
from .dynamics import (
    EXACT,
    JaxOps,
    RoadInput,
    Smoothing,
    StaticReference,
    WheelArrays,
    generalized_forces,
    masses,
    n_dof,
    suspension_deflections,
    wheel_arrays,
)
from .vehicle import Vehicle, physics_only

__all__ = ["static_equilibrium", "solve_static", "precompile_static"]

# Load steps of 1/16 of the static load: a spring's load rises ~6 % a stage, so each
# stage starts with the other springs balanced and only the moving one shapes V.
_STAGES = 16
# 16 stages of 1-3 steps each, and room for ~10 ft of capped (0.1 ft) steps.
_DESCENT_ITERS = 200
_NEWTON_ITERS = 40  # the classic solve, where the loading fails
_STEP_CAP = 0.1  # ft or rad: a far step cannot jump across several curve segments
# The last stage stops when no generalized force exceeds this fraction of the weight
# (2e-9 lb on the jeep); the final Newton step then removes the rest.
_TOL_REL = 1e-12
# An intermediate stage is settled when its residual is this fraction of a load step.
_STAGE_TOL_REL = 1e-6
# Shift floor, relative to the largest diagonal stiffness: keeps a flat segment's step
# finite (the cap then bounds it) and leaves Newton alone on rising segments.
_SHIFT_FLOOR_REL = 1e-9
# Hull and beam pitch stay within +-45 deg: the moments carry a cos factor, so a hull
# standing on end (theta = -90 deg) would balance any loads.
_MAX_ANGLE = jnp.pi / 4


def _solve_curve(curve, target, width, x0=0.0, iters=30):
    """Abscissa where a monotone curve reaches ``target`` (1-D Newton)."""
    f = lambda u: curve(u, width) - target  # noqa: E731
    df = jax.grad(lambda u: curve(u, width))

    def body(_, u):
        slope = df(u)
        slope = jnp.where(jnp.abs(slope) > 1e-9, slope, 1.0)
        return u - f(u) / slope

    return jax.lax.fori_loop(0, iters, body, jnp.asarray(x0, dtype=float))


def _initial_guess(vehicle: Vehicle, ops: JaxOps, arrays: WheelArrays) -> Array:
    """The classic first guess, each spring at the average load (the fallback's start)."""
    w_def = ops.smoothing.deflection
    load = vehicle.sprung_weight / (2.0 * vehicle.n_wheels)  # the classic "average static load"

    def wheel(w):
        d0 = 0.0 if vehicle.leveled else _solve_curve(w.spring, load, w_def)
        t0 = _solve_curve(w.tire_spring, load + w.weight, w_def, x0=1e-3)
        return -t0, jnp.asarray(d0, dtype=float)

    # One loop per group of alike wheels, not two per wheel.
    ws, ds = arrays.over(wheel)
    z = jnp.mean(ws - ds)
    return jnp.concatenate([jnp.stack([z, 0.0 * z]), ws, jnp.zeros(len(vehicle.tandems))])


def _kinks(vehicle: Vehicle, ops: JaxOps, arrays: WheelArrays):
    """Where the static forces bend: each element's deflection and that curve's knots.

    Returns:
        ``(deflections, knots)``: ``deflections(q)`` is ``(2N,)``, the suspension then the
        tire deflections, ft; ``knots`` a ``(2N, K)`` array of the knot abscissae (ft) of
        each one's curve, the tire's contact (0) included, NaN-padded to the longest.
        With smoothed curves each knot becomes the two ends of its blend.
    """
    n = vehicle.n_wheels
    width = ops.smoothing.deflection
    # A traced width (the shared static program) always spreads; at 0 the two ends
    # coincide, which adds repeated samples and changes no bracket.  The knots come
    # stacked (WheelArrays.knots): one array operation, whatever the wheel count.  (Each
    # row's NaN padding now sits between its two spreads: the same set of sample points,
    # so the same sorted steps.)
    offsets = (0.0,) if is_static_width(width) and width == 0.0 else (-width, width)
    knots = jnp.concatenate([jnp.asarray(arrays.knots) + o for o in offsets], axis=1)

    def deflections(q):
        d, _ = suspension_deflections(q, jnp.zeros_like(q), vehicle, ops, arrays)
        return jnp.concatenate([d, -q[2 : 2 + n]])  # level ground at 0

    return deflections, knots


def _value_and_jacobian(fun, x):
    """``(fun(x), d fun / dx)``: ``jax.jacfwd``, keeping the value it computes anyway."""
    pushfwd = lambda v: jax.jvp(fun, (x,), (v,))  # noqa: E731
    return jax.vmap(pushfwd, out_axes=(None, -1))(jnp.eye(x.shape[0], dtype=x.dtype))


def _first_minimum(ts, gs, g0):
    """Where ``g`` first crosses zero upward, from samples between which it is linear.

    Args:
        ts: ``(M,)`` sorted sample points in ``(0, 1]``, ``ts[-1] = 1``: every knot the
            step crosses, so that ``g`` is linear between neighbours (exactly so on the
            exact curves but for the pitch's sine, nearly so on smoothed ones).
        gs: ``(M,)`` ``g(ts)``.
        g0: ``g(0) < 0``.

    Returns:
        The zero, by linear interpolation across the first bracket with ``g <= 0`` at its
        left end and ``g > 0`` at its right; 1 if ``g`` stays negative.
    """
    i = jnp.argmax(gs > 0.0)
    prev = jnp.maximum(i - 1, 0)
    a, ga = jnp.where(i > 0, ts[prev], 0.0), jnp.where(i > 0, gs[prev], g0)
    b, gb = ts[i], gs[i]
    t = a - ga * (b - a) / jnp.where(gb > ga, gb - ga, 1.0)
    return jnp.where(jnp.any(gs > 0.0), t, 1.0)


def _load(residual, q_classic, mass, tol, is_angle, kinks):
    """Load the vehicle from zero deflection in ``_STAGES`` steps, settling each downhill.

    Stage ``j`` solves ``R_j(q) = F(q) - (1 - j / _STAGES) F(0) = 0``: at ``j = 0`` the
    start ``q = 0`` itself, at ``j = _STAGES`` the static problem.  (Without preloads
    ``F(0)`` is gravity alone, so the stages scale the weights.)  Each ``R_j`` is
    ``-grad V_j`` of a potential.

    If the loading has not balanced after ``_DESCENT_ITERS`` steps, the same loop goes on
    as the classic solve (one body, one compilation): up to ``_NEWTON_ITERS`` plain
    Newton steps (no shift, no line search: it may end on an unstable equilibrium) from
    ``q_classic``.

    Args:
        residual: ``q -> F(q)``, the static generalized forces ``(ndof,)`` (lb, lb-ft).
        q_classic: ``(ndof,)`` the classic first guess (ft, rad).
        mass: ``(ndof,)`` diagonal of the mass matrix (slug, slug-ft^2): the metric that
            makes heights and angles commensurable.
        tol: the solve stops when ``max |F| <= tol``, lb.
        is_angle: ``(ndof,)`` bool, the pitch coordinates (kept within +-45 deg).
        kinks: :func:`_kinks` of the vehicle.

    Returns:
        ``(q_loaded, q_classic_end)``, ``(ndof,)`` each: where the loading ended, and
        where the classic solve ended (``q_loaded`` if it did not run).
    """
    nd = q_classic.shape[0]
    s = 1.0 / jnp.sqrt(mass)
    eye = jnp.eye(nd)
    deflections, knots = kinks
    q_start = jnp.zeros(nd)
    load_step = residual(q_start) / _STAGES  # R_{j+1}(q) = R_j(q) + load_step
    stage_tol = jnp.maximum(tol, _STAGE_TOL_REL * jnp.max(jnp.abs(load_step)))

    def cond(carry):
        k, _, _, done, _, _ = carry
        return (k < _DESCENT_ITERS + _NEWTON_ITERS) & ~done

    def body(carry):
        k, j, q, _, plain, q_loaded = carry
        f, jac = _value_and_jacobian(residual, q)
        f = f - (_STAGES - j) * load_step  # R_j(q)
        # A settled stage hands over to the next load.
        settled = (j < _STAGES) & (jnp.max(jnp.abs(f)) <= stage_tol)
        j = j + settled
        f = jnp.where(settled, f + load_step, f)
        done = (j == _STAGES) & (jnp.max(jnp.abs(f)) <= tol)
        offset = (_STAGES - j) * load_step

        a = -(s[:, None] * jac * s[None, :])
        a = 0.5 * (a + a.T)  # symmetric in exact arithmetic (the forces derive from V)
        lam_min = jnp.linalg.eigvalsh(a)[0]
        floor = _SHIFT_FLOOR_REL * jnp.max(jnp.abs(jnp.diag(a)))
        # Positive definite: plain Newton.  Otherwise shift past the most negative
        # curvature, so the step still descends V (-F . dq < 0) and an unstable
        # equilibrium repels instead of attracting.
        shift = jnp.where((lam_min > floor) | plain, 0.0, floor - 2.0 * lam_min)
        dq = s * jnp.linalg.solve(a + shift * eye, s * f)
        dq = dq * jnp.minimum(1.0, _STEP_CAP / (jnp.max(jnp.abs(dq)) + 1e-300))
        # dV/dt along q + t dq is g(t) = -R_j(q + t dq) . dq, negative at t = 0, and
        # linear between the knots the step crosses.  If it turns positive at one of
        # them (or at t = 1) the step passes a minimum of V (an equilibrium on its line):
        # stop at the first one instead of jumping into a farther basin.
        d0, rate = jax.jvp(deflections, (q,), (dq,))
        ts = ((knots - d0[:, None]) / rate[:, None]).ravel()  # NaN where padded
        ts = jnp.where(jnp.isfinite(ts) & (ts > 0.0) & (ts < 1.0), ts, 1.0)
        ts = jnp.sort(jnp.concatenate([ts, jnp.ones(1)]))
        gs = jax.vmap(lambda t: -jnp.dot(residual(q + t * dq) - offset, dq))(ts)
        t = jnp.where(plain, 1.0, _first_minimum(ts, gs, -jnp.dot(f, dq)))
        q_new = q + t * dq
        q_new = jnp.where(is_angle & ~plain, jnp.clip(q_new, -_MAX_ANGLE, _MAX_ANGLE), q_new)
        q_new = jnp.where(done, q, q_new)
        # Out of loading steps: keep where it got, and start the classic solve.
        switch = ~plain & ~done & (k + 1 >= _DESCENT_ITERS)
        q_loaded = jnp.where(plain, q_loaded, q_new)
        return (k + 1, jnp.where(switch, _STAGES, j), jnp.where(switch, q_classic, q_new),
                done, plain | switch, q_loaded)

    k0 = jnp.zeros((), dtype=jnp.int32)
    no = jnp.zeros((), bool)
    _, _, q, _, _, q_loaded = jax.lax.while_loop(
        cond, body, (k0, k0 + 1, q_start, no, no, q_start))
    return q_loaded, q


def static_equilibrium(
    vehicle: Vehicle, ops: JaxOps = JaxOps(), arrays: WheelArrays | None = None
) -> tuple[Float[Array, " ndof"], Float[Array, ""]]:
    """Static state on level ground at height 0.

    Where several exist (a spring with a falling segment), the state returned is the
    one reached by loading the springs from zero deflection (see the module docstring).

    Args:
        vehicle: the vehicle.
        ops: the curve backend (exact or smoothed), the same as the run's.
        arrays: the vehicle's :func:`~ridejax.dynamics.wheel_arrays`, when the caller
            made them (:func:`solve_static`: on the host, so that the program has no
            per-wheel operation and does not read the wheels' own leaves); None makes
            them here, from ``vehicle`` (differentiable).  Every per-wheel quantity of
            the solve is read from them.

    Returns:
        ``(q0, residual)``: positions ``(ndof,)`` (ft, rad) and the largest remaining
        generalized force, lb (check it is small: a vehicle whose springs cannot carry
        its weight has no equilibrium).
    """
    bare = dataclasses.replace(vehicle, sprocket=None, hitch=None)
    nd = n_dof(vehicle)
    nw = vehicle.n_wheels
    zero = jnp.zeros(())
    road = RoadInput(jnp.zeros(nw), jnp.zeros(nw), zero)
    ref = StaticReference(zero, zero, zero)
    v0 = jnp.zeros(nd)

    # Behind a jit: the solve evaluates the forces at eight places (the loading, its
    # line search under vmap, the Newton step, the Jacobian, the checks), and a jitted
    # function is traced once per use rather than inlined each time: the solve's
    # trace 0.6 -> 0.4 s.  XLA inlines the calls (the same program).
    @jax.jit
    def residual(q, veh, wheels):
        return generalized_forces(q, v0, road, veh, ref, ops, wheels)

    # Stacked once, outside the solver's loop (every force evaluation reads them).
    arrays = wheel_arrays(bare) if arrays is None else arrays
    # The search runs on a gradient-stopped vehicle (a while_loop has no reverse mode);
    # the gradient comes from the implicit step below.
    bare_ng, arrays_ng = jax.lax.stop_gradient((bare, arrays))
    res_ng = lambda q: residual(q, bare_ng, arrays_ng)  # noqa: E731

    weight = bare_ng.sprung_weight / 2.0 + jnp.sum(jnp.asarray(arrays_ng.weight))
    tol = _TOL_REL * weight
    dof = jnp.arange(nd)
    is_angle = (dof == 1) | (dof >= 2 + nw)  # hull pitch, then the tandem beams
    q_d, q_n = _load(res_ng, _initial_guess(bare_ng, ops, arrays_ng), masses(bare_ng, arrays_ng),
                     tol, is_angle, _kinks(bare_ng, ops, arrays_ng))
    res_d, res_n = (jnp.max(jnp.abs(res_ng(q))) for q in (q_d, q_n))
    # The loading's state, unless it does not balance and the classic Newton's does better.
    use_n = ~(res_d <= tol) & jnp.isfinite(res_n) & ~(res_n >= res_d)
    q_star = jax.lax.stop_gradient(jnp.where(use_n, q_n, q_d))
    jac = jax.lax.stop_gradient(jax.jacfwd(res_ng)(q_star))
    q0 = q_star - jnp.linalg.solve(jac, residual(q_star, bare, arrays))
    res = jnp.max(jnp.abs(res_ng(jax.lax.stop_gradient(q0))))
    return q0, res


@kept(once=True, results=True)
def _solved(vehicle: Vehicle, arrays: WheelArrays, widths):
    return static_equilibrium(vehicle, JaxOps(Smoothing(*(widths[i] for i in range(3)))),
                              arrays)


def solve_static(vehicle: Vehicle, smoothing: Smoothing = EXACT):
    """:func:`static_equilibrium` of a concrete vehicle, from one shared compiled program.

    The loading search is most of what compiling a run costs (~4 s of XLA time for the
    jeep, growing with the wheel count); inside every kernel that solved it, it was
    compiled again.  Eager callers (the validation, the levelling, eager runs, sweeps)
    take the state from here instead: one program per vehicle structure, exact and
    smoothed alike (the widths are data; labels stripped; kept on disk with the
    compilation cache), and the kernels take
    ``(q, residual)`` as data.  No gradient flows through the result; under a trace
    (a vehicle being differentiated or batched) call :func:`static_equilibrium`.

    Returns:
        ``(q0, residual)`` as :func:`static_equilibrium`: ``(ndof,)`` ft/rad and lb.
    """
    return _solved(*_solve_args(vehicle, smoothing))


def precompile_static(vehicle: Vehicle, smoothing: Smoothing = EXACT, lowered=None) -> bool:
    """Compile the program :func:`solve_static` will run for ``vehicle`` without running
    it, for a background thread (:mod:`ridejax._ahead`): its XLA compile leaves the GIL
    to the caller's thread meanwhile.  False where nothing was compiled (the cache folder
    unset); ``lowered`` as for ``kept(...).precompile``."""
    return _solved.precompile(*_solve_args(vehicle, smoothing), lowered=lowered)


def _solve_args(vehicle: Vehicle, smoothing: Smoothing):
    # The widths are data, so exact and smoothed curves share the program.
    widths = np.array([smoothing.deflection, smoothing.rate, smoothing.force], float)
    vehicle = physics_only(vehicle)
    # The wheels stacked on the host and passed as data: the program sees arrays over
    # the wheels (its per-wheel leaves unread, so pruned), and compiles in nearly the
    # same time whatever the wheel count (issue 12; test_compile_once holds its size).
    return vehicle, wheel_arrays(vehicle), widths
