"""Gradient-based suspension tuning: optax with exact projection, or CasADi/IPOPT.

The user states

* the **design variables**: a :class:`~ridejax.design.DesignSpace` (e.g. the damper
  breakpoints, ``DesignSpace.of(veh, vary=("damper",))``);
* the **bounds** (:class:`Bounds`, built by :func:`default_bounds`): a box per variable,
  knots that stay ordered with a minimum gap, forces that stay monotone (knot forces
  non-decreasing, end slopes non-negative), and nonlinear limits on the static state:
  the static ride height and the jounce travel left at static;
* the **runs**: terrains and speeds (:class:`RunSet`), simulated in one batched,
  compiled call;
* the **objective**: the mean absorbed power over the runs (default), the mean smooth
  peak g (at 0.01 g, or ``"smooth_peak_1pct"``: at temperatures chosen from the
  starting design's records so that each smooth peak is within 1 % of the true peak)
  or RMS g, any ``f(trajectory, vehicle) -> scalar`` averaged over the runs, or
  ``"speed_6w"``: maximise the mean 6 W (ride-limiting) speed over the terrains, with
  the limiting speed's implicit-function gradient from :mod:`ridejax.speed_limit`.

Two methods.

``method="optax"`` (:func:`tune`): projected gradient descent.  Each step is an optax
update of the variables in units of their typical change
(:meth:`DesignSpace.typical_change`: 1 in or 1 in/s for a knot, 10 % of the curve's
scale for a force or slope, so that one learning rate suits every unit), followed by
the exact Euclidean projection onto the box-and-chain constraints
(:meth:`Bounds.project`: a pool-adjacent-violators solve per chain, then a repair sweep
that makes every inequality hold exactly in floating point) and, where nonlinear limits
are given, a bisection back towards the previous (feasible) iterate until they hold.
Every iterate is feasible: the history never contains an infeasible design.

``method="ipopt"`` (:func:`tune` with ``method="ipopt"``): ``casadi.nlpsol("ipopt")``
with ridejax's value and gradient as ``casadi.Callback`` objects (limited-memory BFGS
Hessian), the chains as linear constraints and the static limits as nonlinear
constraints with their JAX Jacobians.

When each is better.  The projected optax path suits many variables, box and ordering
bounds, noisy or non-smooth objectives (peak g, a few rough terrains) and long runs
where every gradient is expensive and a fixed budget of steps is wanted; it keeps
every iterate feasible and needs no line search.  IPOPT suits genuinely nonlinear
constraints (static ride height, jounce travel, when the springs vary), a few tens of
variables and a smooth objective, where its quasi-Newton steps converge in far fewer
evaluations and it reports a KKT point; but its iterates may violate the nonlinear
constraints until it converges (only the box is kept throughout), each iteration may
cost several objective evaluations in its line search, and it stalls on a noisy
objective.  With only damper variables the static state does not change (the damper's
force at zero rate is held at zero), so the optax path is the natural choice.

Gradients use ``smoothing=DEFAULT_SMOOTHING``: with exact curves the objective has
kinks wherever a sample crosses a breakpoint, so its derivative with respect to a
breakpoint is undefined at those designs and, between them, misses the effect of the
breakpoint moving past samples (a knot's abscissa has zero derivative wherever no
sample lies within reach of it).  The smoothing blends each kink over 0.01 in or
0.05 in/s, which makes the objective C1 in every breakpoint and changes the metrics by
a fraction of a percent.

The 6 W speed hook: ``objective="speed_6w"`` solves each terrain's 6 W speed inside the
range of the given speeds (:func:`ridejax.speed_limit.solve_limit_speed`) and takes its
implicit-function gradient (:func:`ridejax.speed_limit.limit_speed_gradient`) at every
step, and minimises minus their mean.  It costs a root solve and a gradient per terrain
and step (tens of seconds each on two cores) and is checked only by a slow test.
TODO(speed-limit): follow that module's API if it changes.  The batched form (one
surface and one vmapped implicit-function gradient over every course per step, the
mean or a smooth minimum, and the 2.5 g obstacle speeds as constraints) is
:func:`ridejax.speed_tune.tune_for_speed`; this hook is kept for its exact
``solve_limit_speed`` semantics (a bracket, 1e-9 mph).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import jax.numpy as jnp
import numpy as np

from . import objectives
from .bounds import Bounds, Chain, StaticLimits, default_bounds, start_design
from .design import DesignSpace, check_vehicle
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import DEFAULT_DT
from .runset import (
    OBJECTIVE_UNITS,
    OBJECTIVES,
    RunSet,
    make_objective,
    mean_value_and_grad,
    per_run_figure,
    run_temperatures,
    speed_6w_value_and_grad,
)
from .sensitivity import RANKING_RULE, sensitivities
from .terrain import Terrain
from .tune_ipopt import tune_ipopt
from .tune_result import Progress, TuneHistory, TuneResult, summary
from .vehicle import Vehicle

__all__ = [
    "RunSet",
    "Chain",
    "StaticLimits",
    "Bounds",
    "default_bounds",
    "TuneHistory",
    "TuneResult",
    "make_objective",
    "tune",
    "tune_optax",
    "sensitivities",
    "RANKING_RULE",
]


# -- the drivers ---------------------------------------------------------------------------


def tune(
    vehicle: Vehicle,
    space: DesignSpace,
    terrains: Sequence[Terrain] | RunSet,
    speeds_mph: Sequence[float] | None = None,
    *,
    objective: str | Callable = "absorbed_power",
    bounds: Bounds | None = None,
    method: str = "optax",
    optimizer=None,
    learning_rate: float = 0.1,
    steps: int = 50,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float = DEFAULT_DT,
    progress: bool = True,
    callback: Callable | None = None,
) -> TuneResult:
    """Tune a suspension by gradient descent on a batch of runs (see the module notes).

    Args:
        vehicle: the initial design.
        space: the design variables (:class:`~ridejax.design.DesignSpace`).
        terrains: raw terrains, or a prepared :class:`RunSet` (then ``speeds_mph`` is
            ignored).
        speeds_mph: speeds, mph; every terrain runs at every speed.
        objective: ``"absorbed_power"`` (mean W, default), ``"smooth_peak"`` (mean g,
            log-sum-exp at 0.01 g), ``"smooth_peak_1pct"`` (mean g, log-sum-exp at
            per-run temperatures chosen at the start so that each run's smooth peak is
            within 1 % of its true peak, then held: one smooth function of the design;
            see :attr:`TuneResult.objective_info`), ``"rms"`` (mean g), ``"speed_6w"``
            (maximise the mean 6 W speed over the terrains, bracketed by the speeds),
            or ``f(trajectory, vehicle) -> scalar`` (mean over runs, minimised).
        bounds: the bounds (default :func:`default_bounds`).
        method: ``"optax"`` (projected gradient) or ``"ipopt"``.
        optimizer: an ``optax.GradientTransformation`` acting on variables in units of
            their typical change (default ``optax.adam(learning_rate)``).
        learning_rate: the default optimizer's step, typical changes per step.
        steps: optimizer steps (``"optax"``) or the iteration limit (``"ipopt"``).
        smoothing: curve smoothing of the runs (default: smoothed; see module notes).
        dt: step, s.
        progress: show a progress line on stderr.
        callback: ``callback(k, p, f)`` after each step (eager), e.g. for a live plot.

    Returns:
        A :class:`TuneResult`; every row of its history satisfies ``bounds`` exactly.

    Raises:
        InputError: the starting vehicle fails
            :func:`~ridejax.validate.validate_vehicle` (``"starting vehicle: field
            ..."``), or the tuned vehicle does (``"tuned vehicle: field ..."``: the bounds
            let the design leave the physical range; tighten them), or bad settings.
    """
    import optax

    check_vehicle(vehicle, "starting vehicle")
    runs = terrains if isinstance(terrains, RunSet) else RunSet.of(
        vehicle, terrains, speeds_mph or (), dt=dt)
    bounds, p0, typ = start_design(vehicle, space, bounds, space_field="vary")
    name = objective if isinstance(objective, str) else getattr(objective, "__name__", "custom")
    unit = OBJECTIVE_UNITS.get(name, "")

    info = {"name": name, "unit": unit,
            "description": OBJECTIVES.get(name, "mean over the runs of a custom figure")}
    if objective == "speed_6w":
        vg_np = speed_6w_value_and_grad(space, vehicle, runs, smoothing)
    else:
        per_run = per_run_figure(objective)
        roads, speeds = runs.roads, jnp.asarray(runs.speeds)
        if per_run.aux:
            temps = run_temperatures(vehicle, runs, smoothing)
            info.update(temperatures_g=temps.tolist(),
                        excess=objectives.DEFAULT_PEAK_EXCESS)
        else:
            temps = np.zeros(runs.size)
        if name == "smooth_peak":
            info["temperature_g"] = objectives.DEFAULT_PEAK_TEMPERATURE_G
        aux = jnp.asarray(temps)

        def vg_np(p):
            val, g = mean_value_and_grad(jnp.asarray(p), vehicle, roads, speeds, aux, space,
                                         per_run, runs.n_steps, runs.dt, smoothing)
            return float(val), np.asarray(g, float)

    if method == "ipopt":
        res = tune_ipopt(vehicle, space, bounds, vg_np, typ, p0, steps, name, unit,
                         progress, callback)
        res.objective_info = info
        return res
    if method != "optax":
        raise InputError("'optax' or 'ipopt'", field="method", value=method)

    opt = optimizer if optimizer is not None else optax.adam(learning_rate)
    return tune_optax(vehicle, space, bounds, vg_np, typ, p0, steps, opt, name, unit,
                      progress, callback, info)


def tune_optax(vehicle, space, bounds, vg_np, typ, p0, steps, opt, name, unit, progress,
               callback, info, accept=None) -> TuneResult:
    """Projected optax steps on ``z = (p - p0) / typ`` (see the module notes).

    ``accept(p_prev, cand) -> p``: the feasible point taken for a candidate that
    satisfies the box and chains (default: :meth:`Bounds.restore` where static limits
    are given, else the candidate itself); it must return a point that satisfies every
    constraint it stands for, ``p_prev`` (feasible) at worst.
    """
    import optax

    if accept is None:
        def accept(p_prev, cand):
            return bounds.restore(p_prev, cand) if bounds.static.active else cand

    state = opt.init(jnp.zeros_like(jnp.asarray(p0)))
    rows_f, rows_g, rows_p, rows_t = [], [], [], []
    t0 = time.perf_counter()
    bar = Progress(steps, progress)
    p = p0
    try:
        for k in range(steps + 1):
            val, g = vg_np(p)
            if not (math.isfinite(val) and np.all(np.isfinite(g))):
                raise InputError("a finite objective and gradient along the way (try a "
                                 "smaller learning rate)", field="objective",
                                 value=(k, val))
            g_z = g * typ
            rows_f.append(val)
            rows_g.append(float(np.linalg.norm(g_z)))
            rows_p.append(p.copy())
            rows_t.append(time.perf_counter() - t0)
            if callback is not None:
                callback(k, p.copy(), val)
            if k > 0:
                bar.update(f"objective {val:.6g} {unit}, |grad| {rows_g[-1]:.3g}")
            if k == steps:
                break
            z = jnp.asarray((p - p0) / typ)
            updates, state = opt.update(jnp.asarray(g_z), state, z)
            cand = p0 + typ * np.asarray(optax.apply_updates(z, updates), float)
            p = accept(p, bounds.project(cand))
    finally:
        bar.close()
    hist = TuneHistory(np.asarray(rows_f), np.asarray(rows_g), np.stack(rows_p),
                       np.asarray(rows_t))
    msg = summary(f"{steps} steps", name, unit, rows_f[0], rows_f[-1])
    tuned = space.designed(vehicle, p, role="tuned vehicle")
    return TuneResult(vehicle=tuned, initial=vehicle,
                      space=space, bounds=bounds, history=hist, objective=name, unit=unit,
                      method="optax", message=msg, objective_info=info)
