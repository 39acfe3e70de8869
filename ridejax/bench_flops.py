"""Flop counting for ``ridejax bench`` item 5: operations in XLA's optimized loop bodies
(:func:`hlo_loop_ops`) and in the model's own step (:func:`jaxpr_step_flops`, its jaxpr).
"""

from __future__ import annotations

import math
import re

# -- flop counts -----------------------------------------------------------------------

_HLO_ARITH = {"add", "subtract", "multiply", "divide", "maximum", "minimum", "negate",
              "compare", "select", "floor", "round-nearest-even", "round-nearest-afz",
              "abs", "clamp", "sqrt", "exponential", "log", "sine", "cosine", "power",
              "tanh", "sign"}


def hlo_loop_ops(hlo: str, trip: int) -> dict:
    """Arithmetic ops per iteration of every while loop of ``trip`` (+-1) iterations.

    Each arithmetic instruction of the loop body (fusions opened) counts once per element
    of its result shape: what XLA executes per iteration after CSE, constant folding and
    the recomputation its fusion does.
    """
    comps = re.split(r"\n(?=\S)", hlo)
    byname = {}
    for c in comps:
        m = re.match(r"(?:ENTRY )?%(\S+) ", c.split("\n", 1)[0])
        if m:
            byname[m.group(1)] = c
    bodies = []
    for c in comps:
        for m in re.finditer(r'while\(.*?body=%(\S+?),.*?"known_trip_count":\{"n":"(\d+)"', c):
            if abs(int(m.group(2)) - trip) <= 1:
                bodies.append(m.group(1))

    def elems(shape: str) -> int:
        m = re.match(r"\s*\w+\[([\d,]*)\]", shape)
        dims = [int(d) for d in m.group(1).split(",") if d] if m else []
        return math.prod(dims) if dims else 1

    def walk(name, cnt):
        shapes = {}
        for line in byname.get(name, "").split("\n")[1:]:
            m = re.search(r"%(\S+) = (\S+) ([a-z][\w-]*)\(([^)]*)\)", line)
            if not m:
                continue
            shapes[m.group(1)] = m.group(2)
            op = m.group(3)
            for sub in re.findall(r"calls=%([\w.-]+)", line):
                walk(sub, cnt)
            if op in _HLO_ARITH:
                cnt[op] = cnt.get(op, 0) + elems(m.group(2))
            elif op == "dot":
                # A dot is 2 K flops per output element (K: the contracted size).
                lhs = m.group(4).split(",")[0].strip().lstrip("%")
                dims = re.search(r"lhs_contracting_dims=\{([\d,]*)\}", line)
                lm = re.match(r"\s*\w+\[([\d,]*)\]", shapes.get(lhs, ""))
                if dims and lm:
                    ld = [int(d) for d in lm.group(1).split(",") if d]
                    k = math.prod(ld[int(i)] for i in dims.group(1).split(",") if i)
                    cnt["dot"] = cnt.get("dot", 0) + 2 * k * elems(m.group(2))
        return cnt

    return {b: walk(b, {}) for b in dict.fromkeys(bodies)}


_JAXPR_FLOPS = {"add", "sub", "mul", "div", "max", "min", "neg", "abs", "select_n", "gt",
                "lt", "ge", "le", "eq", "ne", "floor", "round", "integer_pow", "sqrt",
                "exp", "log", "sin", "cos", "clamp", "sign"}


def jaxpr_step_flops(vehicle, road, n_steps: int) -> dict:
    """Float operations of one RK4 step of one run, from the scan body's jaxpr.

    Counts every arithmetic primitive (add, multiply, max, select, compare, ...) once per
    element, before any compiler optimization: what the equations ask for, including
    the per-stage evaluation of each curve's segment slopes from its knots (which XLA
    hoists or folds).
    """
    import jax
    import jax.numpy as jnp

    from .integrate import simulate

    jx = jax.make_jaxpr(lambda v, r, s: simulate(v, r, s, n_steps=n_steps, save="driver",
                                                  checkpoint=False).driver_accel)(
        vehicle, road, jnp.asarray(10.0))
    scans = [e for e in jx.jaxpr.eqns if e.primitive.name == "scan"
             and e.params["length"] == n_steps]
    cnt: dict = {}

    def walk(j):
        for e in j.eqns:
            subs = [v for v in e.params.values() if hasattr(v, "eqns") or hasattr(v, "jaxpr")]
            if subs:
                for s in subs:
                    walk(s.jaxpr if hasattr(s, "jaxpr") and not hasattr(s, "eqns") else s)
                continue
            if e.primitive.name in _JAXPR_FLOPS:
                size = max([math.prod(v.aval.shape) for v in e.outvars] + [1])
                cnt[e.primitive.name] = cnt.get(e.primitive.name, 0) + size
    if scans:
        walk(scans[0].params["jaxpr"].jaxpr)
    return cnt
