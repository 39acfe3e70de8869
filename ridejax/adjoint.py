"""Discrete adjoint of the fixed-step RK4 run: ``simulate(..., checkpoint="adjoint")``.

Reverse mode through :func:`ridejax.integrate.simulate` by JAX's own transposition
(``checkpoint=True``: each step rematerialised, then linearized and transposed) costs
about 6x the forward on CPU: the backward loop body re-runs the step and applies XLA's
transpose of every ``where``, ``integer_pow`` and barrier, ~3.4x the forward's
operations (``ridejax bench`` item 3 prints them).  This module writes the reverse pass
of one step by hand instead -- the exact discrete adjoint of the same arithmetic, not
of the continuous equations:

* the forward stores each step's start (as ``checkpoint=True`` does); the reverse scan
  re-runs that step's stage chain for the four stage states (forward values only: no
  linearization, no transpose of it);
* the reverse scan applies, per stage, the transpose of the forces' Jacobian written out
  term by term (the kinematics, each curve's slope ``slope_lo + sum_j dslope_j
  ramp'(u - x_j)``, the tire's contact ramps), and accumulates the cotangents of the
  suspension spring and damper curves' constants (:class:`ridejax.curves.PreparedCurve`:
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

Exactness: the same operations as JAX's derivative, in a different order (a ramp and
its slope share one clamp); the gradients agree with ``jax.grad`` through
``checkpoint=True`` to float64 rounding (``tests/test_adjoint.py``).

Speed (``ridejax bench`` item 3, measured beside ``checkpoint=True`` in one process): the
reverse loop body is ~3 600 XLA operations per run-step (2 600 of them the adjoint, the
rest the stage re-run) against ~4 200, and value+gradient took 5.95x the forward against
6.84x at 64 runs x 20 s (3.8x against 4.75x at 16 x 4 s; ``studies/benchmarks.md``):
faster, but not the ``<= 3x`` that issue 13 asks for.  An option, not the default.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .curves import PreparedCurve, smooth_ramp, smooth_step
from .dynamics import sincos, unstack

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
        if not all(isinstance(c, PreparedCurve) for c in curves):
            return False
    return True


def _ramp_d(u, w: float):
    """The derivative JAX takes of :func:`ridejax.curves.smooth_ramp` at ``u``."""
    if w == 0.0:
        # d max(u, 0): JAX splits a tie evenly.
        return jnp.where(u > 0.0, 1.0, jnp.where(u == 0.0, 0.5, 0.0))
    inner = (2.0 * (u + w)) / (4.0 * w)
    return jnp.where(u <= -w, 0.0, jnp.where(u >= w, 1.0, inner))


def _ramp_and_slope(u, w: float):
    """:func:`ridejax.curves.smooth_ramp` and its slope at ``u``, sharing one clamp.

    ``p = clip((u + w) / 2w, 0, 1)`` is the slope and ``w p^2`` the blend
    ``(u + w)^2 / 4w``; equal to JAX's value and derivative up to rounding.
    """
    if w == 0.0:
        return smooth_ramp(u, w), _ramp_d(u, w)
    p = jnp.clip((u + w) * (0.5 / w), 0.0, 1.0)
    return jnp.where(u >= w, u, w * p * p), p


def _step_d(u, w: float):
    """The derivative JAX takes of :func:`ridejax.curves.smooth_step` at ``u``."""
    if w == 0.0:
        return jnp.zeros_like(u)
    return jnp.where((u > -w) & (u < w), 1.0 / (2.0 * w), 0.0)


def _susp(pveh):
    """The curves the adjoint differentiates: per wheel (spring, damper curve or None)."""
    return tuple((w.spring, None if w.damper is None else w.damper.curve) for w in pveh.wheels)


def _with_susp(pveh, susp):
    def where(v):
        return [w.spring for w in v.wheels] + [
            w.damper.curve for w in v.wheels if w.damper is not None]

    new = [s for s, _ in susp] + [d for _, d in susp if d is not None]
    return eqx.tree_at(where, pveh, new)


def _pack(arrays):
    """``arrays`` evaluated together once, behind one fusion barrier (one buffer).

    Without it XLA fuses each intermediate into every consumer and recomputes it (the
    reverse pass's cotangents each feed several others: 35 000 operations per step
    instead of ~2 500); with one barrier per scalar, each scalar became its own kernel
    (~380 per step).  So the stage is written over per-wheel arrays, and each layer's
    arrays are raveled into one vector for the barrier.
    """
    arrays = [jnp.asarray(x, dtype=float) for x in arrays]
    flat = jax.lax.optimization_barrier(jnp.concatenate([x.ravel() for x in arrays]))
    out, i = [], 0
    for x in arrays:
        out.append(flat[i:i + x.size].reshape(x.shape))
        i += x.size
    return out


class _Curves(eqx.Module):
    """One kind of curve (spring, damper, tire spring, tire damper) of every wheel, as
    arrays: ``(N,)`` constants and ``(N, K)`` knots and slope changes, padded with knots
    whose slope change is 0 (they add nothing to a value or a slope)."""

    y0: jax.Array
    slope_lo: jax.Array
    x0: jax.Array
    knots: jax.Array
    dslopes: jax.Array
    counts: tuple = eqx.field(static=True)  # real knots per wheel; -1: no curve

    @staticmethod
    def of(curves):
        k = max([0] + [len(c.knots) for c in curves if c is not None])
        zero = jnp.zeros(())

        def row(c, field):
            if c is None:
                return [zero] * k
            vals = list(getattr(c, field))
            return vals + [zero] * (k - len(vals))

        def scal(c, field):
            return zero if c is None else jnp.asarray(getattr(c, field), dtype=float)

        def mat(field):
            if k == 0:
                return jnp.zeros((len(curves), 0))
            return jnp.stack([jnp.stack(jnp.broadcast_arrays(*row(c, field)))
                              for c in curves])

        return _Curves(jnp.stack([scal(c, "y0") for c in curves]),
                       jnp.stack([scal(c, "slope_lo") for c in curves]),
                       jnp.stack([scal(c, "x0") for c in curves]),
                       mat("knots"), mat("dslopes"),
                       tuple(-1 if c is None else len(c.knots) for c in curves))

    def eval(self, u, w: float):
        """Values and slopes ``(N,)``, ramps and ramp slopes ``(N, K)``, at ``u`` ``(N,)``."""
        v = u[:, None] - self.knots
        r, rd = _ramp_and_slope(v, w)
        val = self.y0 + self.slope_lo * (u - self.x0)
        slope = self.slope_lo
        for j in range(self.knots.shape[1]):
            val = val + self.dslopes[:, j] * r[:, j]
            slope = slope + self.dslopes[:, j] * rd[:, j]
        return val, slope, r, rd

    def cotangent(self, u, g, r, rd) -> _Curves:
        """The cotangent of the constants for the cotangent ``g`` ``(N,)`` of the values,
        less the constant factors applied once at the end (:meth:`finish`): ``x0``'s is
        ``-slope_lo`` times ``y0``'s, a knot's is ``-dslope`` times the sum of ``g *
        ramp'``."""
        gc = g[:, None]
        return _Curves(g, g * (u - self.x0), jnp.zeros_like(g), gc * rd, gc * r, self.counts)

    def finish(self, acc: _Curves) -> _Curves:
        """``acc`` (sums of :meth:`cotangent`) with the deferred constant factors."""
        return _Curves(acc.y0, acc.slope_lo, -self.slope_lo * acc.y0,
                       -self.dslopes * acc.knots, acc.dslopes, self.counts)

    def __add__(self, other: _Curves) -> _Curves:
        return jax.tree.map(jnp.add, self, other)

    def prepared(self, i: int) -> PreparedCurve | None:
        """Wheel ``i``'s entry as a :class:`ridejax.curves.PreparedCurve` (None: no curve)."""
        k = self.counts[i]
        if k < 0:
            return None
        return PreparedCurve(self.y0[i], self.slope_lo[i], self.x0[i],
                             tuple(self.knots[i, j] for j in range(k)),
                             tuple(self.dslopes[i, j] for j in range(k)))


def _stage_vjp(geo, ops, inv_m, q, v, r, g_a, cur, acc):
    """Cotangents of ``(q, v)`` for the cotangent ``g_a`` of one stage's accelerations
    ``forces(q, v, r) / m``, and ``acc`` plus those of the spring and damper curves.

    ``geo = (x, one_way)``: the wheels' x ``(N,)`` and their one-way-damper mask;
    ``cur = (spring, damper, tire spring, tire damper)`` as :class:`_Curves`.  Evaluated
    in layers, each behind one fusion barrier (:func:`_pack`).
    """
    sm = ops.smoothing
    wd, wr, wf = sm.deflection, sm.rate, sm.force
    x, one_way = geo
    spring, damper, tspring, tdamper = cur
    z, th = q[0], q[1]
    zd, thd = v[0], v[1]
    s, c = _pack(sincos(th))
    wpos, wvel = jnp.stack(q[2:]), jnp.stack(v[2:])
    d, dd, td, tdd = _pack([wpos - (z + x * s), wvel - (zd + x * c * thd),
                            r.height - wpos, r.rate - wvel])
    rate = jnp.where(one_way, smooth_ramp(dd, wr), dd) if one_way.any() else dd
    sp = spring.eval(d, wd)
    dm = damper.eval(rate, wr)
    contact = smooth_ramp(td, wd)
    tsv, tssl, _, _ = tspring.eval(contact, wd)
    tdv, tdsl, _, _ = tdamper.eval(tdd, wr)
    st = smooth_step(td, wd)
    t = tsv + st * tdv
    layer = [sp[0] + dm[0], sp[1], dm[1], *sp[2:], *dm[2:], tssl, tdv, tdsl, st,
             _ramp_d(t, wf), _ramp_d(td, wd), _step_d(td, wd), rate]
    if one_way.any():
        layer.append(_ramp_d(dd, wr))
    layer = _pack(layer)
    f, sp_sl, dm_sl, sp_r, sp_rd, dm_r, dm_rd, tssl, tdv, tdsl, st, rd_t, rd_td, sd_td, rate = \
        layer[:15]
    gF = [g * m for g, m in zip(g_a, inv_m, strict=True)]
    g_w_force = jnp.stack(gF[2:])
    g_f, g_t = _pack([gF[0] + x * c * gF[1] - g_w_force, g_w_force * rd_t])
    g_td = g_t * tssl * rd_td + g_t * tdv * sd_td
    g_tdd = g_t * st * tdsl
    g_d = g_f * sp_sl
    g_rate = g_f * dm_sl
    g_dd = jnp.where(one_way, g_rate * layer[15], g_rate) if one_way.any() else g_rate
    acc = (acc[0] + spring.cotangent(d, g_f, sp_r, sp_rd),
           acc[1] + damper.cotangent(rate, g_f, dm_r, dm_rd))
    g_w = g_d - g_td
    g_wd = g_dd - g_tdd
    g_z = -jnp.sum(g_d)
    g_s = -jnp.sum(x * g_d)
    g_zd = -jnp.sum(g_dd)
    g_c = jnp.sum(x * f) * gF[1] - jnp.sum(x * g_dd) * thd
    g_thv = -jnp.sum(x * g_dd) * c
    g_th = g_s * c - g_c * s
    out = _pack([jnp.stack([g_z, g_th, g_zd, g_thv]), g_w, g_wd])
    head, g_w, g_wd = out
    return ((head[0], head[1], *unstack(g_w)), (head[2], head[3], *unstack(g_wd)), acc)


def adjoint_samples(run, n: int, save: str):
    """The samples of ``n`` steps of ``run`` from its initial carry (as
    :func:`ridejax.integrate.run_block` returns them), with the hand-written reverse
    pass.  ``run`` from :func:`ridejax.integrate.setup_run` of a :func:`supported` vehicle.
    """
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
            out = run.stored(res[1], save)
            if not stages:
                return res[0], out
            # The step's start, one row per step.  Storing the four stages instead (~50
            # floats per step) measured slower: the stores cost the forward more than
            # the reverse pass saves by not re-running the stage chain.
            flat, tdef[0] = ravel_pytree(c)
            return res[0], (out, flat)

        return jax.lax.scan(body, carry0, jnp.arange(n))[1]

    tdef = [None]

    @jax.custom_vjp
    def samples(susp, carry0):
        return scan(susp, carry0, False)

    def fwd(susp, carry0):
        out, rows = scan(susp, carry0, True)
        return out, (susp, carry0, rows)

    def bwd(res, g_out):
        susp, carry0, rows = res
        if save == "driver":
            g_drv = g_out
            g_qs = g_vs = g_as = None
        else:
            g_qs, g_vs, g_as, g_drv, _ = g_out
        h = dt
        like = g_drv[0]

        wheels = pveh.wheels
        cur = (_Curves.of([sp for sp, _ in susp]), _Curves.of([dm for _, dm in susp]),
               _Curves.of([w.tire_spring for w in wheels]),
               _Curves.of([w.tire_damper for w in wheels]))
        geo = (jnp.stack([jnp.asarray(w.x, dtype=float) for w in wheels]),
               np.array([w.damper is not None and not w.damper.two_way for w in wheels]))

        def vjp(stage, g_a, acc):
            q, v, r = stage
            return _stage_vjp(geo, ops, inv_m, q, v, r, g_a, cur, acc)

        def back(carry, xs):
            Lq, Lv, acc = carry
            row, gd, gq_s, gv_s, ga_s, k = xs
            # Re-run the step's stage chain from its start (forward values only).
            _, smp, (s1, s2, s3, s4) = step_st(tdef[0](row), k)
            a0 = smp[2]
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
        init = ((zero,) * nd, (zero,) * nd,
                (jax.tree.map(lambda a: jnp.zeros_like(a, shape=a.shape), cur[0]),
                 jax.tree.map(lambda a: jnp.zeros_like(a, shape=a.shape), cur[1])))
        per = (lambda a: tuple(a[:, i] for i in range(nd))) if g_qs is not None else None
        step_st = run.make_step(_with_susp(pveh, susp), stages=True)
        xs = (rows, g_drv, per(g_qs) if per else None, per(g_vs) if per else None,
              per(g_as) if per else None, jnp.arange(n))
        (lq, lv, acc), _ = jax.lax.scan(back, init, xs, reverse=True)
        acc = (cur[0].finish(acc[0]), cur[1].finish(acc[1]))
        g_susp = tuple((acc[0].prepared(i), acc[1].prepared(i)) for i in range(len(wheels)))
        q0, v0, r0 = carry0
        g_carry = (tuple(lq), tuple(lv), jax.tree.map(jnp.zeros_like, r0))
        return g_susp, g_carry

    samples.defvjp(fwd, bwd)
    return samples(_susp(pveh), run.carry)
