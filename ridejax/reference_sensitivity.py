"""Forward sensitivities of the exact (kinked) model with CasADi CVODES.

An independent check of ridejax's gradients.  The JAX path differentiates a fixed-step
RK4 of (by default) smoothed curves by reverse-mode AD; this module integrates the
*exact* equations of motion and their forward sensitivity (variational) equations,

    x' = f(x, u(t), p),            x(0) = x0(p),
    S' = f_x S + f_p,              S(0) = dx0/dp,        S = dx/dp,

with CVODES (Adams-Moulton, error control on ``x`` and ``S`` together), where

* ``f`` is :func:`ridejax.dynamics.generalized_forces` over a CasADi SX backend whose
  curve knots, slopes, masses and rates are **symbols** (the design vector ``p`` of a
  :class:`~ridejax.design.DesignSpace`); ``f_x`` and ``f_p`` are CasADi's symbolic
  Jacobians of that expression.  Curves are evaluated by explicit segment selection
  (``if_else`` on the symbolic knots), so the Jacobians are those of the segment each
  element is on: the exact model's derivative wherever it has one.
* ``x0(p)`` is the static equilibrium, and ``dx0/dp = -R_q^{-1} R_p`` is the implicit
  function theorem on its residual ``R(q, p) = 0``, with CasADi's Jacobians (the value
  of ``q0`` comes from :func:`ridejax.equilibrium.static_equilibrium` with exact
  curves, as on the reference path).
* the road input is the reference path's: the run is cut at every instant a wheel
  crosses a profile point where the slope changes
  (:func:`ridejax.reference.road_kink_times`), with a road linear in time between cuts.

The result is exact only where the exact model is differentiable along the run: every
state-dependent kink (a curve knot, tire lift-off) crossed transversally.  Because the
curves are continuous, such a crossing adds no jump to ``S`` (the saltation matrix of a
continuous vector field is the identity), so the variational equations above hold
through it.  A run that grazes a knot, or sits on one, has no derivative there.

Scope: vehicles without a sprocket or hitch, and design spaces without wheel positions
(a wheel's position moves the road input under it, which this path tabulates
numerically).

Cost: ``2 ndof (1 + n_p)`` states; a few seconds for the Appendix I jeep with its 28
spring and damper breakpoints over a 2.5 s run.
"""

from __future__ import annotations

import math

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np

from .design import DesignSpace
from .dynamics import RoadInput, StaticReference, generalized_forces, n_dof
from .equilibrium import solve_static
from .errors import InputError
from .integrate import DEFAULT_DT, Road, make_road, run_length
from .reference import CasadiOps, casadi_masses, cut_grid, road_inputs_at, road_kink_times
from .terrain import Terrain
from .vehicle import Vehicle

__all__ = ["ExactSensitivity", "exact_sensitivities"]

def _symbolic_vehicle(vehicle: Vehicle, space: DesignSpace, p: ca.SX) -> Vehicle:
    """The vehicle with design elements replaced by entries of ``p`` (SX), others floats."""
    leaves, treedef = jax.tree_util.tree_flatten(vehicle)
    out, k = [], 0
    for leaf, idx in zip(leaves, space._index, strict=True):
        a = np.asarray(leaf, dtype=float)
        entries: list = [float(v) for v in a.ravel()]
        for j in idx:
            entries[int(j)] = p[k]
            k += 1
        out.append(entries[0] if a.ndim == 0 else entries)
    return jax.tree_util.tree_unflatten(treedef, out)


class ExactSensitivity:
    """Result of :func:`exact_sensitivities`.

    Attributes:
        ts: ``(n,)`` sample times, s.
        driver_accel: ``(n,)`` driver vertical acceleration of the exact model, ft/s^2.
        driver_accel_sens: ``(n, n_p)`` its derivative with respect to each design
            variable, ft/s^2 per unit of the variable.
        q0_sens: ``(ndof, n_p)`` derivative of the static state.
        dt: sample interval, s.
    """

    def __init__(self, ts, driver_accel, driver_accel_sens, q0_sens, dt):
        self.ts = ts
        self.driver_accel = driver_accel
        self.driver_accel_sens = driver_accel_sens
        self.q0_sens = q0_sens
        self.dt = dt

    def metric_gradient(self, metric) -> np.ndarray:
        """``d metric(a) / dp`` for a JAX function ``metric(a)`` of the ``(n,)`` driver
        acceleration: its gradient at ``a`` (by ``jax.grad``) times the sensitivity."""
        g = np.asarray(jax.grad(metric)(jnp.asarray(self.driver_accel)))
        return g @ self.driver_accel_sens


def exact_sensitivities(
    vehicle: Vehicle,
    road: Road | Terrain,
    speed: float,
    space: DesignSpace,
    *,
    dt: float = DEFAULT_DT,
    n_steps: int | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> ExactSensitivity:
    """Driver acceleration of the exact model and its forward sensitivity to ``space``.

    Args:
        vehicle: the vehicle (concrete), without sprocket or hitch.
        road: a :class:`~ridejax.integrate.Road` or a raw terrain (bridged here).
        speed: speed, ft/s.
        space: the design variables (no wheel positions).
        dt: sample interval, s.
        n_steps: number of samples (default: the whole run, as on the reference path).
        rtol, atol: CVODES tolerances; the sensitivities are integrated per *typical
            change* of each variable (:meth:`DesignSpace.typical_change`), so that they
            are of the size of the states and one absolute tolerance suits both.

    Returns:
        An :class:`ExactSensitivity`.
    """
    if isinstance(road, Terrain):
        road = make_road(vehicle, road)
    if vehicle.sprocket is not None or vehicle.hitch is not None:
        raise InputError("a vehicle without sprocket and hitch (not covered by the "
                         "sensitivity reference)", field="vehicle")
    if any(v.kind in ("wheel_position",) for v in space.variables):
        raise InputError("design variables other than wheel positions", field="space")
    speed = float(speed)
    nd, nw, n_p = n_dof(vehicle), vehicle.n_wheels, space.size
    if n_steps is None:
        t_run = float(run_length(vehicle, road, speed))
        n_steps = int(math.floor(t_run / dt + 1e-9)) + 1
    ts = np.arange(n_steps) * dt
    t_end = float(ts[-1])
    p0 = np.asarray(space.vector(vehicle), float)
    scale = space.typical_change(vehicle)

    # Symbols: scaled design variables (p = p0 + scale * ps), states, road input.
    ps = ca.SX.sym("ps", n_p)
    veh_s = _symbolic_vehicle(vehicle, space, ca.DM(p0) + ca.DM(scale) * ps)
    ops = CasadiOps()
    zero = ca.SX(0.0)

    # Static equilibrium: value from the JAX exact solve, derivative by the IFT here.
    q_static = np.asarray(solve_static(vehicle)[0], float)
    q = ca.SX.sym("q", nd)
    v0 = ca.SX.zeros(nd)
    level = RoadInput(ca.SX.zeros(nw), ca.SX.zeros(nw), zero)
    res = generalized_forces(q, v0, level, veh_s, StaticReference(zero, zero, zero), ops)
    jac = ca.Function("static_jac", [q, ps], [ca.jacobian(res, q), ca.jacobian(res, ps)])
    r_q, r_p = (np.asarray(m, float) for m in jac(q_static, np.zeros(n_p)))
    dq0 = -np.linalg.solve(r_q, r_p)  # (nd, n_p) per typical change
    start = float(np.asarray(road.wheels.elevation)[0])
    q0 = q_static.copy()
    q0[0] += start
    q0[2:2 + nw] += start

    # Equations of motion and driver acceleration, with their Jacobians.
    x = ca.SX.sym("x", 2 * nd)
    hgt = ca.SX.sym("h", nw)
    rate = ca.SX.sym("hd", nw)
    road_in = RoadInput(hgt, rate, zero)
    f = generalized_forces(x[:nd], x[nd:], road_in, veh_s, StaticReference(zero, zero, zero),
                           ops)
    acc = ca.vertcat(*[f[i] / m for i, m in enumerate(casadi_masses(veh_s))])
    th, thd, thdd = x[1], x[nd + 1], acc[1]
    drv = (acc[0] + veh_s.driver_x * (ca.cos(th) * thdd - ca.sin(th) * thd**2)
           - veh_s.driver_y * (ca.sin(th) * thdd + ca.cos(th) * thd**2))
    rhs = ca.vertcat(x[nd:], acc)
    sens = ca.SX.sym("S", 2 * nd, n_p)
    rhs_s = ca.mtimes(ca.jacobian(rhs, x), sens) + ca.jacobian(rhs, ps)
    drv_s = ca.mtimes(ca.jacobian(drv, x), sens) + ca.jacobian(drv, ps)
    out_fn = ca.Function("driver", [x, sens, hgt, rate, ps], [drv, drv_s])

    # Road linear in time between kinks: u = [a (N), b (N)], height a + b t.
    t = ca.SX.sym("t")
    u = ca.SX.sym("u", 2 * nw)
    ode = ca.substitute(ca.vertcat(rhs, ca.vec(rhs_s)), ca.vertcat(hgt, rate),
                        ca.vertcat(u[:nw] + u[nw:] * t, u[nw:]))
    ode = ca.substitute(ode, ps, ca.DM.zeros(n_p))  # Jacobians taken: evaluate at p0
    state = ca.vertcat(x, ca.vec(sens))
    dae = {"x": state, "u": u, "t": t, "ode": ode}

    def road_at(tt):
        # The reference path's road input (no sprocket here): heights and rates.
        return road_inputs_at(vehicle, road, speed, np.asarray(tt))[:2]

    kinks = road_kink_times(vehicle, road, speed, t_end)
    grid, is_sample, seg, seg_mid = cut_grid(ts, kinks, t_end)
    hm, bm = road_at(seg_mid)
    coef = np.concatenate([hm - bm * seg_mid[:, None], bm], axis=1)
    u_grid = coef[seg].T

    opts = {"abstol": float(atol), "reltol": float(rtol), "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional", "max_num_steps": 200000}
    intg = ca.integrator("sensitivity", "cvodes", dae, 0.0, grid.tolist(), opts)
    s0 = np.zeros((2 * nd, n_p))
    s0[:nd] = dq0
    x0 = np.concatenate([q0, np.zeros(nd), s0.ravel(order="F")])
    sol = np.asarray(intg(x0=x0, u=u_grid)["xf"]).T[is_sample]
    sol = np.concatenate([x0[None, :], sol], axis=0)  # (n, 2nd + 2nd n_p)

    # Per sample, the state is [x; vec(S)] (vec: column-major).  The mapped output
    # function takes the samples side by side: x as (2nd, n), S as (2nd, n n_p).
    h_s, r_s = road_at(ts)
    xs = sol[:, :2 * nd].T
    s_all = sol[:, 2 * nd:].reshape(n_steps, n_p, 2 * nd)  # [k, j, i] = S_k[i, j]
    s_side = s_all.transpose(2, 0, 1).reshape(2 * nd, n_steps * n_p)
    out_d, out_s = out_fn.map(n_steps)(xs, s_side, h_s.T, r_s.T, np.zeros((n_p, n_steps)))
    a_vals = np.asarray(out_d, float).ravel()
    a_sens = np.asarray(out_s, float).reshape(n_steps, n_p)
    return ExactSensitivity(ts=ts, driver_accel=a_vals, driver_accel_sens=a_sens / scale,
                            q0_sens=dq0 / scale, dt=float(dt))
