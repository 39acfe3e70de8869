"""The exact, non-smooth reference path: CasADi CVODES (Adams-Moulton) with error control.

This is the second, independent computation of the 1978 model that the fast JAX path
(:func:`ridejax.integrate.simulate`, fixed-step RK4, optionally smoothed curves) is
validated against.  What it shares with the JAX path and what it does not:

* **Shared**: the equations of motion, written once in
  :func:`ridejax.dynamics.generalized_forces` over a small backend ``ops``; the run
  geometry (front wheel ``LEAD_FT`` before the first profile point at ``t = 0``, run
  length ``T = (length + wheelbase + 4 ft) / V``); the bridged profile table
  (:func:`ridejax.integrate.make_road`); the :class:`~ridejax.integrate.Trajectory`
  result and the metrics code (:mod:`ridejax.metrics`).
* **Independent**: the curve evaluation (:class:`CasadiOps` evaluates every
  piecewise-linear curve from its knots by explicit segment selection with
  ``casadi.if_else``; ``ramp`` is ``casadi.fmax(u, 0)``, ``step`` is ``u > 0``: all
  kinks, one-way dampers, tire lift-off and sprocket contact exact, no smoothing); the
  profile lookup (NumPy, from the table's points); the integrator (SUNDIALS CVODES, the
  variable-order variable-step Adams-Moulton method, the modern descendant of the
  report's 4th-order Adams-Moulton predictor-corrector, with relative and absolute
  tolerances ``1e-10`` by default); the engine (CasADi's SX virtual machine, no JAX).

Kinks in time.  At constant speed the road height under a wheel is piecewise linear in
time: its rate jumps whenever the wheel passes a point of its (bridged) profile table.
A tabulated terrain has thousands of such points, and an integrator that is not told
where they are trips over every one (a naive CVODES run of a half-car over a
tabulated terrain took 33 s).  Here the run is cut at every such instant, for every
wheel (and the sprocket on the raw profile): points where the profile's slope does not
change (level ground, uniform ramps) are dropped first, and the instants are merged
into the output grid.
Between two instants the road input is an explicit linear function of time,
``r_i(t) = a_i + b_i t``, whose coefficients are CasADi's piecewise-constant
integrator input ``u``; CVODES is given each instant as a stop time (``CVodeSetStopTime``),
so no step straddles a road kink.  The state-dependent kinks (jounce stop, damper knots,
tire lift-off, sprocket contact) remain inside the steps and are handled by CVODES'
error control; with ``rtol = atol = 1e-10`` that costs a few rejected steps each.

Outputs are sampled at ``t_k = k dt`` (CVODES' own interpolation, no restarts), with
accelerations from the exact CasADi right-hand side at each sample, the road input at
a sample taken from the right (the segment that starts there), as the JAX path does.

Initial condition: the static equilibrium on level ground, solved here on the exact
CasADi model (Newton's method with CasADi's exact Jacobian, :func:`_static_casadi`;
independent of :func:`ridejax.equilibrium.static_equilibrium`, and milliseconds instead
of a JAX compile), shifted onto the first profile point exactly as
:func:`ridejax.integrate.simulate` does; its residual (lb) is reported in
``Trajectory.static_residual``.

Cost (``python -m ridejax.reference``, 2-core machine): 0.17-0.2 s for the Appendix I
run (jeep, BUMPS3, 10 mph, 13.6 s of run: 95 road kinks, about 10 000 CVODES steps,
0.09 s of it inside CVODES); 0.03-1.5 s for each of the 36 runs of the validation
matrix (8 s inside CVODES for all 36), the longest being the six-wheel tracked vehicle
over the 200 ft random profile at 5 mph.  No code generation is needed: CVODES' whole
cost, CasADi's SX virtual machine included, is about 4 us per right-hand side here.

Corrector iteration: ``"functional"`` (fixed point, the default) against ``"newton"``
over the 36 matrix runs: functional 8.2 s in CVODES and no failure; Newton 11.3 s for
the 34 runs it finished, and two ``CV_ERR_FAILURE`` ("error test failed repeatedly or
with |h| = hmin") just after a road-rate jump.  CasADi does not re-initialise CVODES at
a stop time (it only stops there), so the history polynomial spans the jump; the
fixed-point corrector recovers by cutting order and step, Newton sometimes does not.
The model is not stiff at these tolerances.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import time

import casadi as ca
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .curves import PiecewiseLinear
from .dynamics import (
    EXACT,
    RoadInput,
    StaticReference,
    generalized_forces,
    n_dof,
)
from .errors import InputError
from .integrate import DEFAULT_DT, LEAD_FT, Road, Trajectory, make_road
from .terrain import Terrain
from .units import G
from .vehicle import Vehicle

__all__ = ["simulate_exact", "ReferenceStats", "last_stats", "road_kink_times", "compare_paths",
           "METRICS"]

_MERGE_S = 1e-9
"""Instants closer than this (s) are one grid point (CasADi's own time tolerance)."""


# -- the CasADi backend of the equations of motion -----------------------------------


def _knots(a) -> list:
    """A curve leaf as a list of entries: floats from an array, or the entries of a list
    (CasADi expressions, for the symbolic vehicle of :mod:`ridejax.reference_sensitivity`)."""
    if isinstance(a, (list, tuple)):
        return list(a)
    return [float(v) for v in np.asarray(a, dtype=float).ravel()]


def _number(a):
    """A scalar leaf as a float, or a CasADi expression as it is."""
    return a if isinstance(a, (ca.SX, ca.MX)) else float(np.asarray(a))


class CasadiOps:
    """CasADi SX backend of :func:`ridejax.dynamics.generalized_forces`: exact curves.

    The curve evaluation is written here from the knots, independently of
    :meth:`ridejax.curves.PiecewiseLinear.__call__` (which sums ramps): the segment
    containing ``u`` is selected with ``if_else`` and its line is evaluated.  Knots may
    be numbers (graph constants) or CasADi symbols (the sensitivity reference).
    """

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)

    @staticmethod
    def ramp(u, kind: str = "deflection"):
        return ca.fmax(u, 0.0)

    @staticmethod
    def step(u, kind: str = "deflection"):
        return ca.if_else(u > 0.0, 1.0, 0.0)

    @staticmethod
    def curve(c: PiecewiseLinear, u, kind: str):
        xs, ys = _knots(c.x), _knots(c.y)
        s_lo, s_hi = _number(c.slope_lo), _number(c.slope_hi)
        if c.n_segments == 1:
            return ys[0] + s_lo * (u - xs[0])
        k = len(xs)
        # Last segment: right of the last knot.
        value = ys[-1] + s_hi * (u - xs[-1])
        # Inner segments, right to left: [x[j-1], x[j]) has the chord slope.
        for j in range(k - 1, 0, -1):
            slope = (ys[j] - ys[j - 1]) / (xs[j] - xs[j - 1])
            line = ys[j - 1] + slope * (u - xs[j - 1])
            value = ca.if_else(u < xs[j], line, value)
        # First segment: left of the first knot.
        first = ys[0] + s_lo * (u - xs[0])
        return ca.if_else(u < xs[0], first, value)

    @staticmethod
    def stack(xs):
        return ca.vertcat(*xs)


def _concrete(vehicle: Vehicle) -> Vehicle:
    """The vehicle with its array leaves as plain floats / NumPy arrays (graph constants)."""

    def leaf(x):
        a = np.asarray(x, dtype=float)
        return float(a) if a.ndim == 0 else a

    try:
        return jax.tree_util.tree_map(leaf, vehicle)
    except jax.errors.ConcretizationTypeError:
        raise InputError(
            "a concrete vehicle (the reference path runs eagerly, outside jit/vmap)",
            field="vehicle",
        ) from None


# -- the road input as a function of time ---------------------------------------------


def _profile(terrain: Terrain):
    z = np.asarray(terrain.elevation, dtype=float)
    return z, float(terrain.spacing)


def _kink_distances(z: np.ndarray, h: float, tol: float = 1e-12) -> np.ndarray:
    """Distances (ft) of the profile points where the slope changes (level outside).

    Points on a straight stretch are dropped; the straight-line representation between
    the kept points is checked to reproduce every table point to 1e-9 ft, otherwise
    every point is kept.
    """
    n = z.size
    zz = np.concatenate([z[:1], z, z[-1:]])  # level extensions
    d2 = np.abs(zz[2:] - 2.0 * zz[1:-1] + zz[:-2])
    keep = d2 > tol * max(1.0, float(np.max(np.abs(z))))
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return np.zeros(0)
    s = np.arange(n) * h
    # Verify the simplified polyline (kept points, level outside) against the table.
    simple = np.interp(s, s[idx], z[idx])
    if np.max(np.abs(simple - z)) > 1e-9:
        idx = np.arange(n)
    return s[idx]


def _heights(z: np.ndarray, h: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height (ft) and right-hand slope (ft/ft) of the table at distances ``s`` (ft)."""
    n = z.size
    u = s / h
    i = np.clip(np.floor(u), 0, n - 2).astype(int)
    frac = np.clip(u - i, 0.0, 1.0)
    dz = z[i + 1] - z[i]
    inside = (u >= 0.0) & (u < n - 1)
    return z[i] + frac * dz, np.where(inside, dz / h, 0.0)


def _offsets(vehicle: Vehicle) -> tuple[np.ndarray, float | None]:
    """Distance behind the front wheel of each wheel, and of the sprocket (ft)."""
    x = np.array([float(w.x) for w in vehicle.wheels])
    x_front = float(np.max(x))
    sp = None if vehicle.sprocket is None else x_front - float(vehicle.sprocket.x)
    return x_front - x, sp


def road_kink_times(vehicle: Vehicle, road: Road, speed: float, t_end: float) -> np.ndarray:
    """Sorted instants in ``(0, t_end)`` (s) at which a wheel or the sprocket crosses a
    point where its profile's slope changes."""
    back, sp_back = _offsets(vehicle)
    zw, hw = _profile(road.wheels)
    sw = _kink_distances(zw, hw)
    times = [((sw[None, :] + LEAD_FT + back[:, None]) / speed).ravel()]
    if sp_back is not None:
        zg, hg = _profile(road.ground)
        times.append((_kink_distances(zg, hg) + LEAD_FT + sp_back) / speed)
    t = np.concatenate(times)
    t = np.unique(t[(t > _MERGE_S) & (t < t_end - _MERGE_S)])
    return t


def road_inputs_at(vehicle: Vehicle, road: Road, speed: float, t: np.ndarray):
    """Heights ``(n, N)`` and rates ``(n, N)`` under the wheels, sprocket height and rate."""
    back, sp_back = _offsets(vehicle)
    zw, hw = _profile(road.wheels)
    front = -LEAD_FT + speed * t
    hgt, slope = _heights(zw, hw, front[:, None] - back[None, :])
    if sp_back is not None:
        zg, hg = _profile(road.ground)
        hs, ss = _heights(zg, hg, front - sp_back)
    else:
        hs, ss = np.zeros_like(t), np.zeros_like(t)
    return hgt, slope * speed, hs, ss * speed


# -- the CasADi functions --------------------------------------------------------------


@dataclasses.dataclass
class _Model:
    accel: ca.Function  # (q, v, h, hd, hs) -> generalized accelerations
    dae: dict
    nd: int
    nw: int


def casadi_masses(veh: Vehicle) -> list:
    """The generalized masses, one per degree of freedom (slug, slug-ft^2; one side)."""
    m = [veh.sprung_weight / (2.0 * G), veh.pitch_inertia / 2.0]
    m += [w.weight / G for w in veh.wheels]
    m += [t.inertia for t in veh.tandems]
    return m


def _build_model(veh: Vehicle, ref: StaticReference) -> _Model:
    nd = n_dof(veh)
    nw = veh.n_wheels
    q = ca.SX.sym("q", nd)
    v = ca.SX.sym("v", nd)
    h = ca.SX.sym("h", nw)
    hd = ca.SX.sym("hd", nw)
    hs = ca.SX.sym("hs")
    ops = CasadiOps()
    road = RoadInput(h, hd, hs)
    f = generalized_forces(q, v, road, veh, ref, ops)
    inv_m = ca.DM(1.0 / np.asarray(casadi_masses(veh), dtype=float))
    acc = f * inv_m
    accel = ca.Function("accel", [q, v, h, hd, hs], [acc])

    # ODE with the road input linear in time inside a segment: u = [a, b, a_s, b_s].
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * nd)
    u = ca.SX.sym("u", 2 * nw + 2)
    a_w, b_w = u[:nw], u[nw : 2 * nw]
    a_s, b_s = u[2 * nw], u[2 * nw + 1]
    acc_t = accel(x[:nd], x[nd:], a_w + b_w * t, b_w, a_s + b_s * t)
    dae = {"x": x, "u": u, "t": t, "ode": ca.vertcat(x[nd:], acc_t)}
    return _Model(accel, dae, nd, nw)


# -- the run ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ReferenceStats:
    """Cost of the last :func:`simulate_exact` call.

    Attributes:
        wall_s: wall time of the whole call, s.
        integrate_s: wall time inside CVODES, s.
        n_kinks: road kink instants the run was cut at.
        n_grid: grid points (samples and kinks) handed to the integrator.
        n_steps: CVODES steps taken (after the last re-initialisation).
        n_rhs: right-hand side evaluations.
        n_error_fails: rejected steps (error test failures).
    """

    wall_s: float
    integrate_s: float
    n_kinks: int
    n_grid: int
    n_steps: int
    n_rhs: int
    n_error_fails: int


_LAST: list[ReferenceStats] = []


def last_stats() -> ReferenceStats | None:
    """The :class:`ReferenceStats` of the last :func:`simulate_exact` call, or None."""
    return _LAST[-1] if _LAST else None


def _static_casadi(veh: Vehicle) -> tuple[np.ndarray, float]:
    """Static equilibrium on level ground at 0, solved on the exact CasADi model.

    Newton's method on ``generalized_forces(q, 0) = 0`` with the exact (piecewise
    constant) Jacobian from CasADi, steps limited to 0.1 ft / 0.1 rad so that a far
    guess cannot jump across several curve segments; sprocket and hitch carry no static
    load and are left out (as in :func:`ridejax.equilibrium.static_equilibrium`).  The
    first guess is the classic one: every wheel carries the average static load.

    Returns ``(q0, residual)`` with the largest generalized force left, lb.
    """
    bare = dataclasses.replace(veh, sprocket=None, hitch=None)
    nd, nw = n_dof(bare), bare.n_wheels
    q = ca.SX.sym("q", nd)
    road = RoadInput(ca.SX.zeros(nw), ca.SX.zeros(nw), ca.SX(0.0))
    f = generalized_forces(q, ca.SX.zeros(nd), road, bare, StaticReference(0.0, 0.0, 0.0),
                           CasadiOps())
    fj = ca.Function("static", [q], [f, ca.jacobian(f, q)])

    load = bare.sprung_weight / (2.0 * nw)
    ws, ds = [], []
    for w in bare.wheels:
        t0 = _invert(w.tire_spring, load + w.weight, 1e-3)
        d0 = 0.0 if bare.leveled else _invert(w.spring, load, 0.0)
        ws.append(-t0)
        ds.append(d0)
    ws = np.asarray(ws)
    q0 = np.concatenate([[np.mean(ws - np.asarray(ds)), 0.0], ws, np.zeros(nd - 2 - nw)])
    scale = max(1.0, float(bare.sprung_weight))
    r = np.inf
    for _ in range(100):
        fv, jv = fj(q0)
        fv = np.asarray(fv, dtype=float).ravel()
        r = float(np.max(np.abs(fv)))
        if r < 1e-12 * scale:
            break
        dq = np.linalg.solve(np.asarray(jv, dtype=float), fv)
        q0 = q0 - dq * min(1.0, 0.1 / (np.max(np.abs(dq)) + 1e-300))
    return q0, r


def _invert(c: PiecewiseLinear, force: float, x0: float) -> float:
    """Abscissa where the exact curve reaches ``force`` (a first guess; NumPy)."""
    xs = np.asarray(c.x, dtype=float).ravel()
    ys = np.asarray(c.y, dtype=float).ravel()
    lo, hi = float(np.asarray(c.slope_lo)), float(np.asarray(c.slope_hi))
    if c.n_segments == 1:
        return float(xs[0] + (force - ys[0]) / lo) if lo != 0 else x0
    if force < ys[0]:
        return float(xs[0] + (force - ys[0]) / lo) if lo > 0 else float(xs[0])
    if force > ys[-1]:
        return float(xs[-1] + (force - ys[-1]) / hi) if hi > 0 else float(xs[-1])
    return float(np.interp(force, ys, xs))


def _initial_state(veh: Vehicle, road: Road):
    """Static equilibrium (exact curves), shifted onto the first profile point."""
    q_static, residual = _static_casadi(veh)
    nw = veh.n_wheels
    start = float(np.asarray(road.wheels.elevation)[0])
    q0 = np.asarray(q_static, dtype=float).copy()
    q0[0] += start
    q0[2 : 2 + nw] += start
    s0 = math.sin(q0[1])
    ref = StaticReference(
        sprocket=(q0[0] + float(veh.sprocket.x) * s0) if veh.sprocket else 0.0,
        hitch=(q0[0] + float(veh.hitch.x) * s0) if veh.hitch else 0.0,
        ground=float(np.asarray(road.ground.elevation)[0]) if veh.sprocket else 0.0,
    )
    return q0, ref, float(residual)


def cut_grid(ts: np.ndarray, kinks: np.ndarray, t_end: float):
    """The integrator's output grid: the samples and the road kinks, merged.

    Args:
        ts: ``(n,)`` sample times from 0, s.
        kinks: sorted road kink instants in ``(0, t_end)``, s
            (:func:`road_kink_times`).
        t_end: the last sample time, s.

    Returns:
        ``(grid, is_sample, seg, seg_mid)``: the grid times after 0 (a kink within
        :data:`_MERGE_S` of a sample or of another kink is merged into it), which of
        them are samples, the road segment (between kinks) of each grid interval
        ``(t_{j-1}, t_j]``, and the mid-time of each segment, where its linear road
        input is taken.  The input is constant per segment, so that CasADi stops (and
        only stops) at the kinks.
    """
    grid = np.concatenate([ts[1:], kinks])
    is_sample = np.concatenate([np.ones(ts.size - 1, bool), np.zeros(kinks.size, bool)])
    order = np.argsort(grid, kind="stable")
    grid, is_sample = grid[order], is_sample[order]
    keep = np.ones(grid.size, bool)
    for j in np.flatnonzero(np.diff(grid) < _MERGE_S):
        # Drop the kink of the pair; if both are kinks drop the second.
        if is_sample[j + 1] and not is_sample[j]:
            keep[j] = False
            is_sample[j] = False
        else:
            keep[j + 1] = False
            is_sample[j] |= is_sample[j + 1]
    grid, is_sample = grid[keep], is_sample[keep]
    edges = np.concatenate([[0.0], kinks, [np.inf]])
    prev = np.concatenate([[0.0], grid[:-1]])
    seg = np.searchsorted(edges, 0.5 * (prev + grid), side="right") - 1
    seg_mid = 0.5 * (edges[:-1] + np.minimum(edges[1:], t_end + 1.0))
    return grid, is_sample, seg, seg_mid


def simulate_exact(
    vehicle: Vehicle,
    road: Road | Terrain,
    speed,
    *,
    dt: float = DEFAULT_DT,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    iteration: str = "functional",
    max_step: float = 0.0,
) -> Trajectory:
    """Simulate one run with the exact curves and CVODES (Adams-Moulton).  Eager.

    Args:
        vehicle: the vehicle (concrete values).
        road: a :class:`~ridejax.integrate.Road` (from
            :func:`~ridejax.integrate.make_road`), or a raw terrain (bridged here).
        speed: speed, ft/s.
        dt: sample interval of the output, s (the integrator's own steps are variable).
        rtol, atol: CVODES relative and absolute tolerances (absolute in the state's
            units: ft, rad, ft/s, rad/s).
        iteration: CVODES' corrector iteration, ``"functional"`` (fixed point; faster
            and more robust here, see the module docstring) or ``"newton"``.
        max_step: largest step, s (0: no limit).

    Returns:
        A :class:`~ridejax.integrate.Trajectory` with samples at ``t_k = k dt``,
        ``k = 0 .. floor(T / dt)``, all valid; the same fields as the JAX path's.

    Cost: about 0.2 s for the Appendix I jeep over BUMPS3 at 10 mph (see the module
    docstring; :func:`last_stats` reports the last call's).
    """
    t_wall = time.perf_counter()
    if isinstance(road, Terrain):
        road = make_road(vehicle, road)
    speed = float(np.asarray(speed))
    if not (math.isfinite(speed) and speed > 0):
        raise InputError("a positive speed (ft/s)", field="speed", value=speed)
    if iteration not in ("functional", "newton"):
        raise InputError('"functional" or "newton"', field="iteration", value=iteration)
    veh = _concrete(vehicle)
    length = float(np.asarray(getattr(road, "length", road.ground.length)))
    t_run = (length + float(np.ptp([w.x for w in veh.wheels])) + 2 * LEAD_FT) / speed
    n = int(math.floor(t_run / dt + 1e-9)) + 1
    ts = np.arange(n) * dt
    t_end = float(ts[-1])

    q0, ref, residual = _initial_state(veh, road)
    model = _build_model(veh, ref)
    nd = model.nd

    kinks = road_kink_times(veh, road, speed, t_end)
    grid, is_sample, seg, seg_mid = cut_grid(ts, kinks, t_end)
    hm, bm, hsm, bsm = road_inputs_at(veh, road, speed, seg_mid)
    coef = np.concatenate(
        [hm - bm * seg_mid[:, None], bm, (hsm - bsm * seg_mid)[:, None], bsm[:, None]], axis=1
    )
    u_grid = coef[seg].T  # (2N+2, n_grid)

    opts = {
        "abstol": float(atol),
        "reltol": float(rtol),
        "linear_multistep_method": "adams",
        "nonlinear_solver_iteration": iteration,
        "max_num_steps": 100000,
        "disable_internal_warnings": True,
    }
    if max_step > 0:
        opts["max_step_size"] = float(max_step)
    intg = ca.integrator("reference", "cvodes", model.dae, 0.0, grid.tolist(), opts)
    x0 = np.concatenate([q0, np.zeros(nd)])
    t_int = time.perf_counter()
    sol = intg(x0=x0, u=u_grid)
    t_int = time.perf_counter() - t_int
    stats = intg.stats()
    xs = np.asarray(sol["xf"]).T[is_sample]  # (n - 1, 2 nd)
    xs = np.concatenate([x0[None, :], xs], axis=0)
    q, v = xs[:, :nd], xs[:, nd:]

    # Accelerations from the exact right-hand side at the samples.
    h, hd, hs, _ = road_inputs_at(veh, road, speed, ts)
    acc = np.asarray(model.accel.map(n)(q.T, v.T, h.T, hd.T, hs[None, :])).T

    th, thd, thdd = q[:, 1], v[:, 1], acc[:, 1]
    x_d, y_d = float(veh.driver_x), float(veh.driver_y)
    s, c = np.sin(th), np.cos(th)
    driver = acc[:, 0] + x_d * (c * thdd - s * thd**2) - y_d * (s * thdd + c * thd**2)

    _LAST.append(
        ReferenceStats(
            wall_s=time.perf_counter() - t_wall,
            integrate_s=t_int,
            n_kinks=int(kinks.size),
            n_grid=int(grid.size),
            n_steps=int(stats.get("nsteps", -1)),
            n_rhs=int(stats.get("nfevals", -1)),
            n_error_fails=int(stats.get("netfails", -1)),
        )
    )
    del _LAST[:-1]
    return Trajectory(
        ts=jnp.asarray(ts),
        q=jnp.asarray(q),
        v=jnp.asarray(v),
        a=jnp.asarray(acc),
        road=jnp.asarray(h),
        driver_accel=jnp.asarray(driver),
        valid=jnp.ones(n, dtype=bool),
        length_of_run=jnp.asarray(t_run),
        speed=jnp.asarray(speed),
        static_residual=jnp.asarray(residual),
        dt=float(dt),
    )


# -- agreement of the paths -------------------------------------------------------------

METRICS = ("peak_g", "rms_g", "absorbed_power_w")
"""The three classic figures compared between the paths (BVRIDE's printout)."""


def _pad_terrain(t: Terrain, n: int) -> Terrain:
    """``t`` extended to ``n`` points with its last elevation (the same profile: level
    beyond the last point either way); label and name cleared so tables stack."""
    z = np.asarray(t.elevation, dtype=float)
    return Terrain(np.concatenate([z, np.full(n - z.size, z[-1])]), float(t.spacing))


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


@functools.partial(jax.jit, static_argnames=("dt",))
def _metrics_batch(acc, valid, dt):
    from . import metrics

    def one(a, m):
        return jnp.stack(
            [metrics.peak_g(a, m), metrics.rms_g(a, m), metrics.absorbed_power_w(a, dt, m)]
        )

    return jax.vmap(one)(acc, valid)


def _batched_metrics(acc, valid, dt):
    """:data:`METRICS` of every run of a batch ``(runs, n)`` with its mask, ``(runs, 3)``."""
    return np.asarray(_metrics_batch(jnp.asarray(acc), jnp.asarray(valid), float(dt)))


def compare_paths(
    vehicle: Vehicle,
    terrains,
    speeds_mph=None,
    *,
    smoothing=None,
    smoothed: bool = True,
    dt: float = DEFAULT_DT,
    keep_trajectories: bool = False,
) -> list[dict]:
    """Run every terrain x speed on the reference and on both JAX paths; compare.

    The JAX runs of one vehicle are batched (one compiled, vmapped
    :func:`~ridejax.integrate.simulate` per smoothing, the bridged tables padded
    with their last elevation to a common length, ``n_steps`` the longest run's); every
    metric is computed by :mod:`ridejax.metrics` over each run's own samples (the
    validity mask), as for a run alone.

    Args:
        vehicle: the vehicle (concrete).
        terrains: raw terrains (a list, or a dict name -> terrain); with
            ``speeds_mph=None``, a list of ``(name, terrain, speed_mph)`` runs instead.
        speeds_mph: speeds, mph: every terrain is run at every speed.
        smoothing: the smoothed path's :class:`~ridejax.dynamics.Smoothing` (default
            :data:`~ridejax.dynamics.DEFAULT_SMOOTHING`).
        smoothed: also run the smoothed path (``smooth`` in the rows).
        dt: sample interval of all paths and RK4 step of the JAX paths, s.
        keep_trajectories: also return the trajectories of every run.

    Returns:
        One dict per run: ``terrain`` (name), ``speed_mph``, ``ref``, ``exact``,
        ``smooth`` (each ``{metric: value}`` over :data:`METRICS`), ``ref_wall_s``
        (cost of the reference run, s) and, if asked, ``trajectories``.
    """
    from .dynamics import DEFAULT_SMOOTHING
    from .integrate import simulate, steps_for
    from .units import MPH

    smoothing = DEFAULT_SMOOTHING if smoothing is None else smoothing
    if speeds_mph is None:
        runs = [(str(n), t, float(v)) for n, t, v in terrains]
        items = list({n: t for n, t, _ in runs}.items())
    else:
        if isinstance(terrains, dict):
            items = list(terrains.items())
        else:
            items = [(t.name or t.label or f"terrain{i}", t) for i, t in enumerate(terrains)]
        runs = [(name, t, float(v)) for name, t in items for v in speeds_mph]
    roads = {name: make_road(vehicle, t) for name, t in items}
    n_run = [steps_for(vehicle, roads[name], v * MPH, dt) for name, _, v in runs]
    n_max = max(n_run)
    pw = max(roads[n].wheels.n_points for n, _ in items)
    pg = max(roads[n].ground.n_points for n, _ in items)
    padded = _stack(
        [
            Road(_pad_terrain(roads[n].wheels, pw), _pad_terrain(roads[n].ground, pg),
                 length=roads[n].length)
            for n, _, _ in runs
        ]
    )
    speeds = jnp.asarray([v * MPH for _, _, v in runs])
    valid = np.arange(n_max)[None, :] < np.asarray(n_run)[:, None]

    rows: list[dict] = []
    trajs: dict[str, list] = {"ref": [], "exact": [], "smooth": []}
    acc_ref = np.zeros((len(runs), n_max))
    for k, (name, _, v) in enumerate(runs):
        tr = simulate_exact(vehicle, roads[name], v * MPH, dt=dt)
        acc_ref[k, : n_run[k]] = np.asarray(tr.driver_accel)
        rows.append({"terrain": name, "speed_mph": v, "ref_wall_s": last_stats().wall_s})
        trajs["ref"].append(tr)
    m_ref = _batched_metrics(acc_ref, valid, dt)

    extra = {}
    if not keep_trajectories and "save" in inspect.signature(simulate).parameters:
        extra["save"] = "driver"  # the lean mode, where the integrator offers it

    @eqx.filter_jit
    def batch(veh, rd, sp, sm):
        return jax.vmap(
            lambda r, s: simulate(veh, r, s, dt=dt, n_steps=n_max, smoothing=sm, **extra)
        )(rd, sp)

    paths = [("exact", EXACT)] + ([("smooth", smoothing)] if smoothed else [])
    m_jax = {}
    for key, sm in paths:
        out = batch(vehicle, padded, speeds, sm)
        m_jax[key] = _batched_metrics(out.driver_accel, valid, dt)
        if keep_trajectories:
            for k in range(len(runs)):
                n = n_run[k]
                trajs[key].append(
                    Trajectory(
                        ts=out.ts[k, :n], q=out.q[k, :n], v=out.v[k, :n], a=out.a[k, :n],
                        road=out.road[k, :n], driver_accel=out.driver_accel[k, :n],
                        valid=jnp.ones(n, dtype=bool), length_of_run=trajs["ref"][k].length_of_run,
                        speed=out.speed[k], static_residual=out.static_residual[k], dt=float(dt),
                    )
                )
    for k, row in enumerate(rows):
        row["ref"] = dict(zip(METRICS, map(float, m_ref[k]), strict=True))
        for key, _ in paths:
            row[key] = dict(zip(METRICS, map(float, m_jax[key][k]), strict=True))
        if keep_trajectories:
            row["trajectories"] = {key: trajs[key][k] for key in trajs if trajs[key]}
    return rows


def _main() -> None:  # pragma: no cover - a timing harness
    """``python -m ridejax.reference``: cost of the Appendix I run (jeep, BUMPS3, 10 mph)."""
    from .catalog import load_terrain, load_vehicle
    from .metrics import record_metrics
    from .units import MPH

    veh = load_vehicle("m151a1")
    road = make_road(veh, load_terrain("BUMPS3"))
    for it in ("functional", "newton"):
        for _ in range(3):
            try:
                traj = simulate_exact(veh, road, 10 * MPH, iteration=it)
            except RuntimeError as e:
                print(f"{it}: CVODES failed ({str(e).splitlines()[-1].strip()})")
                break
            print(f"{it}: {last_stats()}")
        else:
            print({k: round(v, 4) for k, v in record_metrics(traj).items()})


if __name__ == "__main__":  # pragma: no cover
    _main()
