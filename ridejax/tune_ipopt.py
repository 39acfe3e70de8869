"""Suspension tuning with CasADi/IPOPT: ``tune(..., method="ipopt")``.

``casadi.nlpsol("ipopt")`` with ridejax's value and gradient as ``casadi.Callback``
objects (limited-memory BFGS Hessian), the knot chains as linear constraints and the
static limits as nonlinear constraints with their JAX Jacobians.  When to use it rather
than the projected optax path: :mod:`ridejax.tune`.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from .bounds import Bounds
from .tune_result import Progress, TuneHistory, TuneResult, summary
from .units import INCH


def tune_ipopt(vehicle, space, bounds, vg_np, typ, p0, max_iter, name, unit, progress,
               callback, constraints=None) -> TuneResult:
    """IPOPT on the scaled variables ``z = (p - p0) / typ`` (see :mod:`ridejax.tune`).

    The history's first row is the initial design, then one row per IPOPT iteration
    (iteration 0 is IPOPT's start, pushed inside the box): the iterate projected onto
    the box and chains (IPOPT keeps the box; its linear constraints hold to its
    tolerance, ~1e-8), with the objective and gradient evaluated at the iterate itself.

    ``constraints``: more nonlinear constraints ``lower <= c(p)``, as
    ``(m, c, jac, lower, feasible)``: ``c(p) -> (m,)``, ``jac(p) -> (m, n)`` (per unit
    of p), ``lower`` ``(m,)`` and ``feasible(p) -> bool``; a recorded iterate that is not
    feasible is replaced as for the static limits (the feasible point on the way to it
    from the previous row, or the previous row).
    """
    import casadi as ca

    n = space.size
    rows_f, rows_g, rows_p, rows_t = [], [], [], []
    t0 = time.perf_counter()
    evaluated: dict = {}

    def at(z):
        z = np.asarray(z, float).ravel()
        key = z.tobytes()
        if key not in evaluated:
            val, g = vg_np(p0 + typ * z)
            evaluated[key] = (val, g * typ)
        return evaluated[key]

    bar = Progress(max_iter, progress)

    def record(z):
        z = np.asarray(z, float).ravel()
        val, g_z = at(z)
        p = bounds.project(p0 + typ * z)
        rows_f.append(val)
        rows_g.append(float(np.linalg.norm(g_z)))
        rows_p.append(p)
        rows_t.append(time.perf_counter() - t0)
        if callback is not None:
            callback(len(rows_f) - 1, p.copy(), val)
        if len(rows_f) > 1:
            bar.update(f"objective {val:.6g} {unit}, |grad| {rows_g[-1]:.3g}")
        return p

    obj = _FnCallback("ridejax_objective", n, 1, lambda z: np.array([at(z)[0]]),
                      lambda z: at(z)[1][None, :])
    x = ca.MX.sym("z", n)
    g_parts, lbg, ubg = [], [], []
    for ch in bounds.chains:
        for k in range(1, len(ch.index)):
            i, j = ch.index[k - 1], ch.index[k]
            # p_j - p_i >= gap, in scaled variables.
            g_parts.append(typ[j] * x[j] - typ[i] * x[i])
            lbg.append(ch.gap[k - 1] - (p0[j] - p0[i]))
            ubg.append(np.inf)
    static_m = bounds.static_residuals(p0).size
    if static_m:
        static_fn = bounds._static_fn
        jac_fn = jax.jit(jax.jacfwd(lambda p: _static_residual_jax(bounds, static_fn, p)))

        def resid(z):
            return bounds.static_residuals(p0 + typ * np.asarray(z, float).ravel())

        def resid_jac(z):
            p = p0 + typ * np.asarray(z, float).ravel()
            return np.asarray(jac_fn(jnp.asarray(p))) * typ[None, :]

        cons = _FnCallback("ridejax_static", n, static_m, resid, resid_jac)
        g_parts.append(cons(x))
        lbg += [0.0] * static_m
        ubg += [np.inf] * static_m
    if constraints is not None:
        m_c, c_fn, c_jac, c_lower, c_ok = constraints
        cons_c = _FnCallback("ridejax_constraints", n, m_c,
                             lambda z: c_fn(p0 + typ * np.asarray(z, float).ravel()),
                             lambda z: np.asarray(c_jac(p0 + typ * np.asarray(
                                 z, float).ravel())) * typ[None, :])
        g_parts.append(cons_c(x))
        lbg += list(np.asarray(c_lower, float))
        ubg += [np.inf] * m_c
    ng = sum(int(np.prod(ca.MX(gp).shape)) for gp in g_parts)
    iteration = _iteration_callback(n, ng, record)
    nlp = {"x": x, "f": obj(x)}
    if g_parts:
        nlp["g"] = ca.vertcat(*g_parts)
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iter),
            "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes",
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "iteration_callback": iteration}
    solver = ca.nlpsol("ridejax_tune", "ipopt", nlp, opts)
    record(np.zeros(n))
    kw = {"x0": np.zeros(n), "lbx": (bounds.lower - p0) / typ,
          "ubx": (bounds.upper - p0) / typ}
    if g_parts:
        kw["lbg"], kw["ubg"] = np.asarray(lbg), np.asarray(ubg)
    try:
        sol = solver(**kw)
    finally:
        bar.close()
    status = solver.stats().get("return_status", "")
    z_final = np.asarray(sol["x"], float).ravel()
    if not rows_p or not np.array_equal(rows_p[-1], bounds.project(p0 + typ * z_final)):
        record(z_final)
    if constraints is not None:
        ok = constraints[4]
        for k, p in enumerate(rows_p):
            if not (bounds.static_ok(p) and ok(p)):
                rows_p[k] = rows_p[k - 1] if k else p
                rows_f[k], g = vg_np(rows_p[k])
                rows_g[k] = float(np.linalg.norm(g * typ))
    elif bounds.static.active:
        for k, p in enumerate(rows_p):
            if not bounds.static_ok(p):
                # An intermediate IPOPT iterate outside a nonlinear limit: record the
                # feasible point on the way to it from the previous row instead.
                rows_p[k] = bounds.restore(rows_p[k - 1], p) if k else p
                rows_f[k], g = vg_np(rows_p[k])
                rows_g[k] = float(np.linalg.norm(g * typ))
    p = rows_p[-1]
    hist = TuneHistory(np.asarray(rows_f), np.asarray(rows_g), np.stack(rows_p),
                       np.asarray(rows_t))
    iters = solver.stats().get("iter_count", -1)
    msg = summary(f"IPOPT {status} after {iters} iterations", name, unit, rows_f[0],
                  rows_f[-1])
    tuned = space.designed(vehicle, p, role="tuned vehicle")
    return TuneResult(vehicle=tuned, initial=vehicle,
                      space=space, bounds=bounds, history=hist, objective=name, unit=unit,
                      method="ipopt", message=msg)

def _iteration_callback(n: int, ng: int, record):
    """A CasADi ``iteration_callback``: calls ``record(x)`` at every IPOPT iterate."""
    import casadi as ca

    class _Iter(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("ridejax_iteration", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(n, 1)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(ng, 1)
            if name == "f":
                return ca.Sparsity.dense(1, 1)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            record(np.asarray(arg[0], float).ravel())
            return [0]

    return _Iter()


def _static_residual_jax(bounds: Bounds, static_fn, p):
    """The static residuals of :meth:`Bounds.static_residuals` as a JAX function."""
    z0, travel = static_fn(p)
    s = bounds.static
    g = []
    if s.ride_height_change_in is not None:
        dz = (z0 - bounds._z_ref) / INCH
        g += [dz - s.ride_height_change_in[0], s.ride_height_change_in[1] - dz]
    if s.min_jounce_travel_in is not None:
        g += list(travel / INCH - s.min_jounce_travel_in)
    return jnp.stack(g)


def _fn_callback_classes():
    import casadi as ca

    class _Jac(ca.Callback):
        def __init__(self, name, n, m, jac, opts=None):
            ca.Callback.__init__(self)
            self.n, self.m, self.jac = n, m, jac
            self.construct(name, opts or {})

        def get_n_in(self):
            return 2

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity.dense(self.m, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(self.m, self.n)

        def eval(self, arg):
            return [ca.DM(np.asarray(self.jac(np.asarray(arg[0]).ravel()), float))]

    class _Fn(ca.Callback):
        def __init__(self, name, n, m, fun, jac, opts=None):
            ca.Callback.__init__(self)
            self.n, self.m, self.fun, self.jac = n, m, fun, jac
            self._jac_cb = None
            self.construct(name, opts or {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(self.n, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(self.m, 1)

        def eval(self, arg):
            return [ca.DM(np.asarray(self.fun(np.asarray(arg[0]).ravel()), float))]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            self._jac_cb = _Jac(name, self.n, self.m, self.jac, opts)
            return self._jac_cb

    return _Fn


def _FnCallback(name, n, m, fun, jac):  # noqa: N802 - a class factory
    """A CasADi function ``R^n -> R^m`` evaluated by ``fun`` with Jacobian ``jac``."""
    return _fn_callback_classes()(name, n, m, fun, jac)
