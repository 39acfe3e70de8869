"""Discrete adjoint of the fixed-step RK4 run: ``simulate(..., checkpoint="adjoint")``.

Reverse mode through :func:`ridejax.integrate.simulate` by JAX's own transposition
(``checkpoint=True``: each step rematerialised, then linearized and transposed) costs
about 6x the forward on CPU: the backward loop body re-runs the step and applies XLA's
transpose of every ``where``, ``integer_pow`` and barrier, ~3.4x the forward's
operations (``ridejax bench`` item 3 prints them).  This module writes the reverse pass
of one step by hand instead -- the exact discrete adjoint of the same arithmetic, not
of the continuous equations:

* the forward stores each step's four RK4 stage states and the roads they saw
  (~50 floats per run and step: 0.5 GB for 64 runs x 20 000 steps), so nothing is
  re-run;
* the reverse scan applies, per stage, the transpose of the forces' Jacobian written out
  term by term (the kinematics, each curve's slope ``slope_lo + sum_j dslope_j
  ramp'(u - x_j)``, the tire's contact ramps), and accumulates the cotangents of the
  suspension spring and damper curves' constants (:class:`ridejax.curves._Prepared`:
  ``y0, slope_lo, x0``, knots, slope changes), which JAX then carries back to the
  breakpoints and through the static equilibrium to the initial state.

What it differentiates: the suspension spring and damper curves of every wheel and the
initial state (hence anything that reaches the run only through them: the breakpoints,
and through the static solve whatever the equilibrium depends on).  Everything else the
run reads (masses, geometry, tire curves, the road, the speed) is closed over: taking a
gradient with respect to it raises JAX's "differentiation of a custom_vjp function with
respect to a closed-over value" error rather than returning a wrong number; use
``checkpoint=True`` for those.  Vehicles with tandems, a sprocket or a hitch are not
covered (:func:`supported`); :func:`ridejax.integrate.simulate` falls back to
``checkpoint=True`` for them.

Exactness: the same operations as JAX's derivative, in a different order; the
gradients agree with ``jax.grad`` through ``checkpoint=True`` to float64 rounding
(``tests/test_adjoint.py``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .curves import _Prepared, smooth_ramp, smooth_step
from .dynamics import sincos

__all__ = ["supported", "adjoint_samples"]


def supported(vehicle) -> bool:
    """True when the hand-written adjoint covers this vehicle's equations."""
    if vehicle.tandems or vehicle.sprocket is not None or vehicle.hitch is not None:
        return False
    return True


def _prepared_ok(pveh) -> bool:
    for w in pveh.wheels:
        curves = [w.spring, w.tire_spring, w.tire_damper]
        if w.damper is not None:
            curves.append(w.damper.curve)
        if not all(isinstance(c, _Prepared) for c in curves):
            return False
    return True


def _ramp_d(u, w: float):
    """The derivative JAX takes of :func:`ridejax.curves.smooth_ramp` at ``u``."""
    if w == 0.0:
        # d max(u, 0): JAX splits a tie evenly.
        return jnp.where(u > 0.0, 1.0, jnp.where(u == 0.0, 0.5, 0.0))
    inner = (2.0 * (u + w)) / (4.0 * w)
    return jnp.where(u <= -w, 0.0, jnp.where(u >= w, 1.0, inner))


def _step_d(u, w: float):
    """The derivative JAX takes of :func:`ridejax.curves.smooth_step` at ``u``."""
    if w == 0.0:
        return jnp.zeros_like(u)
    return jnp.where((u > -w) & (u < w), 1.0 / (2.0 * w), 0.0)


def _curve(c: _Prepared, u, w: float):
    """Value, slope, and the per-knot ramps and ramp slopes of a prepared curve at ``u``."""
    val = c.y0 + c.slope_lo * (u - c.x0)
    slope = c.slope_lo
    rs, rds = [], []
    for xj, dj in zip(c.knots, c.dslopes, strict=True):
        v = u - xj
        r, rd = smooth_ramp(v, w), _ramp_d(v, w)
        val = val + dj * r
        slope = slope + dj * rd
        rs.append(r)
        rds.append(rd)
    return val, slope, rs, rds


def _accumulate(acc: _Prepared, c: _Prepared, u, g, rs, rds) -> _Prepared:
    """``acc`` plus the cotangent of ``c``'s constants for cotangent ``g`` of ``c(u)``."""
    knots = tuple(a - g * dj * rd for a, dj, rd in zip(acc.knots, c.dslopes, rds, strict=True))
    dsl = tuple(a + g * r for a, r in zip(acc.dslopes, rs, strict=True))
    return _Prepared(acc.y0 + g, acc.slope_lo + g * (u - c.x0), acc.x0 - g * c.slope_lo,
                     knots, dsl)


def _susp(pveh):
    """The curves the adjoint differentiates: per wheel (spring, damper curve or None)."""
    return tuple((w.spring, None if w.damper is None else w.damper.curve) for w in pveh.wheels)


def _with_susp(pveh, susp):
    where = lambda v: [w.spring for w in v.wheels] + [
        w.damper.curve for w in v.wheels if w.damper is not None]
    new = [s for s, _ in susp] + [d for _, d in susp if d is not None]
    return eqx.tree_at(where, pveh, new)


def _stage_vjp(pveh, ops, inv_m, q, v, r, g_a, susp, acc):
    """Cotangents of ``(q, v)`` (and of the suspension curves, added to ``acc``) for the
    cotangent ``g_a`` of one stage's accelerations ``forces(q, v, r) / m``."""
    sm = ops.smoothing
    wd, wr, wf = sm.deflection, sm.rate, sm.force
    n = len(pveh.wheels)
    z, th = q[0], q[1]
    zd, thd = v[0], v[1]
    s, c = sincos(th)
    gF = [g * m for g, m in zip(g_a, inv_m, strict=True)]
    # Primal forces (the moment's cotangent needs their sum).
    xs, fs, parts = [], [], []
    for i, w in enumerate(pveh.wheels):
        x = w.x
        d = q[2 + i] - (z + x * s)
        dd = v[2 + i] - (zd + x * c * thd)
        spring, damper = susp[i]
        fv, fsl, frs, frds = _curve(spring, d, wd)
        rate = dd
        dpart = None
        if damper is not None:
            rate = dd if w.damper.two_way else smooth_ramp(dd, wr)
            dv, dsl, drs, drds = _curve(damper, rate, wr)
            fv = fv + dv
            dpart = (dsl, drs, drds)
        xs.append(x)
        fs.append(fv)
        parts.append((d, dd, rate, fsl, frs, frds, dpart))
    moment = 0.0
    for x, f in zip(xs, fs, strict=True):
        moment = moment + x * f
    g_c = moment * gF[1]
    g_s = 0.0
    g_z = g_zd = g_th_v = 0.0  # g_th_v: cotangent of theta-dot
    g_w, g_wd = [], []
    new_acc = []
    for i, w in enumerate(pveh.wheels):
        x = xs[i]
        d, dd, rate, fsl, frs, frds, dpart = parts[i]
        spring, damper = susp[i]
        a_spring, a_damper = acc[i]
        g_f = gF[0] + x * c * gF[1] - gF[2 + i]
        g_t_force = gF[2 + i]
        # Tire.
        td = r.height[i] - q[2 + i]
        tdd = r.rate[i] - v[2 + i]
        contact = smooth_ramp(td, wd)
        tsv, tssl, _, _ = _curve(w.tire_spring, contact, wd)
        tdv, tdsl, _, _ = _curve(w.tire_damper, tdd, wr)
        st = smooth_step(td, wd)
        t = tsv + st * tdv
        g_t = g_t_force * _ramp_d(t, wf)
        g_td = g_t * tssl * _ramp_d(td, wd) + g_t * tdv * _step_d(td, wd)
        g_tdd = g_t * st * tdsl
        # Suspension.
        g_d = g_f * fsl
        a_spring = _accumulate(a_spring, spring, d, g_f, frs, frds)
        g_dd = 0.0
        if dpart is not None:
            dsl, drs, drds = dpart
            g_rate = g_f * dsl
            a_damper = _accumulate(a_damper, damper, rate, g_f, drs, drds)
            g_dd = g_rate if w.damper.two_way else g_rate * _ramp_d(dd, wr)
        new_acc.append((a_spring, a_damper))
        g_w.append(g_d - g_td)
        g_wd.append(g_dd - g_tdd)
        g_z = g_z - g_d
        g_s = g_s - x * g_d
        g_zd = g_zd - g_dd
        g_c = g_c - x * thd * g_dd
        g_th_v = g_th_v - x * c * g_dd
    g_th = g_s * c - g_c * s
    return (g_z, g_th, *g_w), (g_zd, g_th_v, *g_wd), tuple(new_acc)


def _zeros_acc(susp, like):
    def z(cv):
        if cv is None:
            return None
        zero = jnp.zeros_like(like)
        return _Prepared(zero, zero, zero, tuple(zero for _ in cv.knots),
                         tuple(zero for _ in cv.dslopes))
    return tuple((z(s), z(d)) for s, d in susp)


def adjoint_samples(run, n: int, save: str):
    """The samples of ``n`` steps of ``run`` from its initial carry (as
    :func:`ridejax.integrate.run_block` returns them), with the hand-written reverse
    pass.  ``run`` from :func:`ridejax.integrate._setup` of a :func:`supported` vehicle.
    """
    from .integrate import _sample_out

    pveh, ops, dt = run.pveh, run.ops, run.dt
    if not _prepared_ok(pveh):
        raise ValueError("checkpoint='adjoint' needs curves of at most 16 knots")
    nd = 2 + len(pveh.wheels)
    inv_m = tuple(run.inv_m[i] for i in range(nd))
    xd, yd = pveh.driver_x, pveh.driver_y

    def scan(susp, carry0, stages: bool):
        step = run.make_step(_with_susp(pveh, susp), stages=stages)

        def body(c, k):
            res = step(c, k)
            out = _sample_out(res[1], save)
            if not stages:
                return res[0], out
            a0 = res[1][2]
            return res[0], (out, res[2], a0)

        return jax.lax.scan(body, carry0, jnp.arange(n))[1]

    @jax.custom_vjp
    def samples(susp, carry0):
        return scan(susp, carry0, False)

    def fwd(susp, carry0):
        out, st, a0 = scan(susp, carry0, True)
        return out, (susp, carry0, st, a0)

    def bwd(res, g_out):
        susp, carry0, st, a0s = res
        if save == "driver":
            g_drv = g_out
            g_qs = g_vs = g_as = None
        else:
            g_qs, g_vs, g_as, g_drv, _ = g_out
        h = dt
        like = g_drv[0]

        def vjp(stage, g_a, acc):
            q, v, r = stage
            return _stage_vjp(pveh, ops, inv_m, q, v, r, g_a, susp, acc)

        def back(carry, xs):
            Lq, Lv, acc = carry
            (s1, s2, s3, s4), a0, gd, gq_s, gv_s, ga_s = xs
            # Stage 4: a4 = A(q4, v4); q4 = q + h v3, v4 = v + h a3.
            gq4, gv4a, acc = vjp(s4, [h / 6.0 * x for x in Lv], acc)
            g_v4 = [h / 6.0 * lq + x for lq, x in zip(Lq, gv4a, strict=True)]
            # Stage 3: a3 = A(q3, v3); q3 = q + h/2 v2, v3 = v + h/2 a2.
            g_a3 = [h / 3.0 * lv + h * x for lv, x in zip(Lv, g_v4, strict=True)]
            gq3, gv3a, acc = vjp(s3, g_a3, acc)
            g_v3 = [h / 3.0 * lq + h * a + b for lq, a, b in zip(Lq, gq4, gv3a, strict=True)]
            # Stage 2: a2 = A(q2, v2); q2 = q + h/2 v, v2 = v + h/2 a0.
            g_a2 = [h / 3.0 * lv + 0.5 * h * x for lv, x in zip(Lv, g_v3, strict=True)]
            gq2, gv2a, acc = vjp(s2, g_a2, acc)
            g_v2 = [h / 3.0 * lq + 0.5 * h * a + b
                    for lq, a, b in zip(Lq, gq3, gv2a, strict=True)]
            # Stage 1 (the step's start), with the driver's acceleration and samples.
            g_a0 = [h / 6.0 * lv + 0.5 * h * x for lv, x in zip(Lv, g_v2, strict=True)]
            q, v, _ = s1
            sn, cs = sincos(q[1])
            thd = v[1]
            g_a0[0] = g_a0[0] + gd
            g_a0[1] = g_a0[1] + gd * (xd * cs - yd * sn)
            if ga_s is not None:
                g_a0 = [a + b for a, b in zip(g_a0, ga_s, strict=True)]
            g_sn = gd * (-xd * thd * thd - yd * a0[1])
            g_cs = gd * (xd * a0[1] - yd * thd * thd)
            gq1, gv1, acc = vjp(s1, g_a0, acc)
            lq = [a + b + c + d + e for a, b, c, d, e in zip(Lq, gq4, gq3, gq2, gq1, strict=True)]
            lv = [a + h / 6.0 * b + c + d + e + 0.5 * h * f + g for a, b, c, d, e, f, g in
                  zip(Lv, Lq, g_v4, g_v3, g_v2, gq2, gv1, strict=True)]
            lq[1] = lq[1] + (g_sn * cs - g_cs * sn)
            lv[1] = lv[1] - 2.0 * gd * thd * (xd * sn + yd * cs)
            if gq_s is not None:
                lq = [a + b for a, b in zip(lq, gq_s, strict=True)]
                lv = [a + b for a, b in zip(lv, gv_s, strict=True)]
            return (tuple(lq), tuple(lv), acc), None

        zero = jnp.zeros_like(like)
        init = ((zero,) * nd, (zero,) * nd, _zeros_acc(susp, like))
        per = (lambda a: tuple(a[:, i] for i in range(nd))) if g_qs is not None else None
        xs = (st, a0s, g_drv, per(g_qs) if per else None, per(g_vs) if per else None,
              per(g_as) if per else None)
        (lq, lv, acc), _ = jax.lax.scan(back, init, xs, reverse=True)
        g_susp = tuple((a_s, a_d) for a_s, a_d in acc)
        q0, v0, r0 = carry0
        g_carry = (tuple(lq), tuple(lv), jax.tree.map(jnp.zeros_like, r0))
        return g_susp, g_carry

    samples.defvjp(fwd, bwd)
    return samples(_susp(pveh), run.carry)
