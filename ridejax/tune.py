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

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import objectives
from .design import DesignSpace, check_vehicle
from .dynamics import DEFAULT_SMOOTHING, EXACT, JaxOps, Smoothing, suspension_deflections
from .equilibrium import static_equilibrium
from .errors import InputError
from .integrate import DEFAULT_DT, Road, make_road, simulate, steps_for
from .terrain import Terrain
from .units import INCH, MPH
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
    "sensitivities",
    "RANKING_RULE",
]

DEFAULT_MIN_GAP_IN = 0.1
"""Default minimum gap between adjacent knots: 0.1 in (deflection) or 0.1 in/s (rate)."""

DEFAULT_BOX = 10.0
"""Default box: each variable within this many typical changes of its initial value."""


# -- the runs ----------------------------------------------------------------------------


def _stack_roads(roads: Sequence[Road]) -> Road:
    """One Road with a leading batch axis; tables padded level with their last point."""
    nw = max(r.wheels.n_points for r in roads)
    ng = max(r.ground.n_points for r in roads)

    def pad(z, n):
        z = np.asarray(z, float)
        return np.concatenate([z, np.full(n - z.size, z[-1])])

    return Road(
        wheels=Terrain(np.stack([pad(r.wheels.elevation, nw) for r in roads]),
                       np.array([float(r.wheels.spacing) for r in roads])),
        ground=Terrain(np.stack([pad(r.ground.elevation, ng) for r in roads]),
                       np.array([float(r.ground.spacing) for r in roads])),
        length=np.array([float(r.length) for r in roads]),
    )


@dataclasses.dataclass(frozen=True)
class RunSet:
    """Every (terrain, speed) pair of a study, batched for one compiled call.

    Attributes:
        roads: the bridged roads stacked on a leading axis ``(B, ...)`` (tables padded
            level; each keeps its own length).
        speeds: ``(B,)`` speeds, ft/s.
        n_steps: samples per run: the longest run's (static).
        terrains: ``(B,)`` terrain names, for reports.
        speeds_mph: ``(B,)`` speeds, mph.
        dt: step, s.
    """

    roads: Road
    speeds: np.ndarray
    n_steps: int
    terrains: tuple[str, ...]
    speeds_mph: tuple[float, ...]
    dt: float
    raw: tuple[Terrain, ...] = ()

    @classmethod
    def of(cls, vehicle: Vehicle, terrains: Sequence[Terrain], speeds_mph: Sequence[float],
           *, dt: float = DEFAULT_DT) -> RunSet:
        """Every terrain at every speed (bridged with ``vehicle``'s tire diameter).

        Args:
            vehicle: the vehicle (its tire diameter sets the bridging).
            terrains: raw terrains.
            speeds_mph: speeds, mph (> 0).
            dt: step, s.
        """
        terrains = list(terrains)
        speeds_mph = [float(v) for v in speeds_mph]
        if not terrains:
            raise InputError("at least one terrain", field="terrain")
        if not speeds_mph or not all(math.isfinite(v) and v > 0 for v in speeds_mph):
            raise InputError("positive speeds (mph)", field="speeds", value=speeds_mph)
        roads = [make_road(vehicle, t) for t in terrains]
        pairs = [(i, v) for i in range(len(terrains)) for v in speeds_mph]
        n = max(steps_for(vehicle, roads[i], v * MPH, dt) for i, v in pairs)
        names = tuple(terrains[i].name or terrains[i].label or f"terrain {i + 1}"
                      for i, _ in pairs)
        return cls(
            roads=_stack_roads([roads[i] for i, _ in pairs]),
            speeds=np.array([v * MPH for _, v in pairs]),
            n_steps=n,
            terrains=names,
            speeds_mph=tuple(v for _, v in pairs),
            dt=float(dt),
            raw=tuple(terrains),
        )

    @property
    def size(self) -> int:
        return int(self.speeds.size)


# -- objectives --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class _Figure:
    """A per-run figure ``fn(trajectory, vehicle)``, or ``fn(trajectory, aux)`` with a
    per-run number (``aux=True``: the signal-chosen temperature).  Hashable by ``fn``,
    so the compiled kernels are reused."""

    fn: Callable
    aux: bool = False

    def __call__(self, tr, veh, a):
        return self.fn(tr, a) if self.aux else self.fn(tr, veh)


_PER_RUN = {
    "absorbed_power": _Figure(lambda tr, veh: objectives.absorbed_power_w(tr)),
    "smooth_peak": _Figure(lambda tr, veh: objectives.smooth_peak_g(tr)),
    "smooth_peak_1pct": _Figure(lambda tr, t: objectives.smooth_peak_g(tr, t), aux=True),
    "rms": _Figure(lambda tr, veh: objectives.rms_g(tr)),
}
_OBJECTIVE_UNITS = {"absorbed_power": "W", "smooth_peak": "g", "smooth_peak_1pct": "g",
                    "rms": "g", "speed_6w": "mph"}
_SPEED_OBJECTIVES = {"limit_speed_mean": "mean 6 W speed",
                     "limit_speed_min": "smooth minimum 6 W speed"}
"""The :mod:`ridejax.speed_tune` objectives (minus a statistic of the 6 W speeds, mph)."""

OBJECTIVES = {
    "absorbed_power": "mean absorbed power over the runs, W",
    "smooth_peak": "mean log-sum-exp smooth peak |acceleration| at the fixed temperature "
                   f"{objectives.DEFAULT_PEAK_TEMPERATURE_G:g} g (reads up to ~15 % above "
                   "the true peak on long records)",
    "smooth_peak_1pct": "mean log-sum-exp smooth peak |acceleration|, each run at its own "
                        "temperature, chosen from the starting design's record so that "
                        "its smooth peak is within 1 % of its true peak, then held "
                        "(objective_info['temperatures_g'])",
    "rms": "mean RMS acceleration, g",
    "speed_6w": "minus the mean 6 W speed over the terrains, mph",
}
"""The named objectives of :func:`tune`, in words."""


def _run_temperatures(vehicle: Vehicle, runs: RunSet, smoothing: Smoothing,
                      excess: float = objectives.DEFAULT_PEAK_EXCESS) -> np.ndarray:
    """Per run, the temperature at which its smooth peak is within ``excess`` of its
    true peak (:func:`ridejax.objectives.peak_temperature_g`), at ``vehicle``."""
    trs = jax.jit(jax.vmap(lambda road, speed: simulate(
        vehicle, road, speed, dt=runs.dt, n_steps=runs.n_steps, smoothing=smoothing)))(
        runs.roads, jnp.asarray(runs.speeds))
    return np.array([objectives.peak_temperature_g(jax.tree.map(lambda x, i=i: x[i], trs),
                                                   excess) for i in range(runs.size)])


def make_objective(
    space: DesignSpace,
    vehicle: Vehicle,
    runs: RunSet,
    objective: str | Callable = "absorbed_power",
    *,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
) -> Callable:
    """``f(p) -> scalar``: the mean over the runs of a per-run figure (pure, jittable).

    Args:
        space: the design variables.
        vehicle: the vehicle the fixed leaves come from.
        runs: the runs.
        objective: ``"absorbed_power"`` (W), ``"smooth_peak"`` (g, the log-sum-exp
            peak of :func:`ridejax.objectives.smooth_peak_g` at 0.01 g),
            ``"smooth_peak_1pct"`` (g, the same at per-run temperatures chosen at
            ``vehicle`` so that each is within 1 % of the true peak), ``"rms"`` (g), or
            a function ``f(trajectory, vehicle) -> scalar`` (to be minimised).
        smoothing: curve smoothing of the runs.

    Returns:
        The function of the design vector ``p`` (``(n,)``, the space's units).
    """
    per_run = _per_run(objective)
    roads, speeds = runs.roads, jnp.asarray(runs.speeds)
    aux = jnp.asarray(_run_temperatures(vehicle, runs, smoothing) if per_run.aux
                      else np.zeros(runs.size))
    return lambda p: _mean_objective(p, vehicle, roads, speeds, aux, space, per_run,
                                     runs.n_steps, runs.dt, smoothing)


def _per_run(objective) -> _Figure:
    if isinstance(objective, str):
        per_run = _PER_RUN.get(objective)
    else:
        per_run = _Figure(objective) if callable(objective) else None
    if per_run is None:
        raise InputError(f"an objective from {', '.join(_PER_RUN)}, 'speed_6w' or a function",
                         field="objective", value=objective)
    return per_run


def _mean_objective(p, vehicle, roads, speeds, aux, space, per_run, n_steps, dt, smoothing):
    veh = space.apply(vehicle, p)

    def one(road, speed, a):
        tr = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing)
        return per_run(tr, veh, a)

    return jnp.mean(jax.vmap(one)(roads, speeds, aux))


# Module-level, so that every tune() call with the same space, vehicle structure, batch
# shape and settings reuses one compiled kernel (the space is hashed by identity).
_value_and_grad = jax.jit(jax.value_and_grad(_mean_objective),
                          static_argnums=(5, 6, 7, 8, 9))


def _speed_6w_value_and_grad(space, vehicle, runs, smoothing):
    """The 6 W speed hook: ``-mean v*`` over the terrains and its gradient."""
    try:
        from . import speed_limit
    except ImportError as exc:  # pragma: no cover - depends on the speed-limit module
        raise InputError("ridejax.speed_limit (the 6 W speed) to be installed",
                         field="objective", value="speed_6w") from exc
    lo, hi = min(runs.speeds_mph), max(runs.speeds_mph)

    def vg(p):
        veh = space.apply(vehicle, jnp.asarray(p))
        vals, grads = [], []
        for ter in runs.raw:
            v = speed_limit.solve_limit_speed(veh, ter, lo, hi, smoothing=smoothing,
                                              dt=runs.dt)
            g = speed_limit.limit_speed_gradient(veh, ter, v, smoothing=smoothing, dt=runs.dt)
            vals.append(v)
            grads.append(np.asarray(space.vector(g.dv_dp)))
        return -float(np.mean(vals)), -np.mean(grads, axis=0)

    return vg


# -- bounds ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Chain:
    """Ordered variables: ``p[index[k + 1]] >= p[index[k]] + gap[k]`` (exactly, in floats).

    Attributes:
        index: ``(m,)`` vector indices, left to right along a curve.
        gap: ``(m - 1,)`` minimum differences, in the variables' unit.
        label: e.g. ``"wheel 1 damper rate"``.
    """

    index: tuple[int, ...]
    gap: tuple[float, ...]
    label: str = ""


@dataclasses.dataclass(frozen=True)
class StaticLimits:
    """Nonlinear limits on the static state (exact curves), checked at every iterate.

    Attributes:
        ride_height_change_in: ``(lo, hi)`` allowed change of the static height of the
            hull at the sprung CG from the initial design, in (None: no limit).
        min_jounce_travel_in: least travel from the static deflection to the spring's
            last knot (the jounce stop), in, every wheel (None: no limit).
    """

    ride_height_change_in: tuple[float, float] | None = None
    min_jounce_travel_in: float | None = None

    @property
    def active(self) -> bool:
        return self.ride_height_change_in is not None or self.min_jounce_travel_in is not None


def _static_state(p, vehicle: Vehicle, space: DesignSpace):
    """``(CG height ft, jounce travel (N,) ft)`` at static with exact curves."""
    veh = space.apply(vehicle, p)
    q0, _ = static_equilibrium(veh, JaxOps(EXACT))
    d, _ = suspension_deflections(q0, jnp.zeros_like(q0), veh)
    stops = jnp.stack([w.spring.x[-1] if w.spring.n_segments > 1 else jnp.asarray(jnp.inf)
                       for w in veh.wheels])
    return q0[0], stops - d


_static_state_jit = jax.jit(_static_state, static_argnums=(2,))


def _static_state_fn(space: DesignSpace, vehicle: Vehicle):
    """``p -> (CG height ft, jounce travel (N,) ft)`` at static (compiled once per space)."""
    return lambda p: _static_state_jit(p, vehicle, space)


class Bounds:
    """Box, chain and static limits on a design vector; exact projection onto them.

    Build with :func:`default_bounds`.  ``lower``/``upper`` are ``(n,)`` in the space's
    units (``-inf``/``inf`` allowed); ``chains`` are :class:`Chain` s; ``static`` is a
    :class:`StaticLimits`.
    """

    def __init__(self, space: DesignSpace, vehicle: Vehicle, lower, upper,
                 chains: Sequence[Chain] = (), static: StaticLimits = StaticLimits()):
        self.space = space
        self.lower = np.asarray(lower, float).copy()
        self.upper = np.asarray(upper, float).copy()
        self.chains = tuple(chains)
        self.static = static
        n = space.size
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise InputError(f"lower and upper bounds of shape ({n},)", field="bounds")
        if np.any(self.lower > self.upper):
            j = int(np.flatnonzero(self.lower > self.upper)[0])
            raise InputError("lower <= upper", field=space.names[j],
                             value=(self.lower[j], self.upper[j]))
        self._static_fn = _static_state_fn(space, vehicle) if static.active else None
        self._z_ref = None
        if static.ride_height_change_in is not None:
            z0, _ = self._static_fn(space.vector(vehicle))
            self._z_ref = float(z0)
        self._check_chains_feasible()

    # -- linear part ---------------------------------------------------------------------

    def _check_chains_feasible(self):
        for ch in self.chains:
            lo = self.lower[list(ch.index)]
            hi = self.upper[list(ch.index)]
            need = lo[0]
            for k in range(1, len(ch.index)):
                need = max(lo[k], need + ch.gap[k - 1])
                if need > hi[k]:
                    raise InputError("bounds that leave room for the ordered knots",
                                     field=ch.label, value=(lo.tolist(), hi.tolist()))

    def linear_ok(self, p) -> bool:
        """Whether ``p`` satisfies the box and every chain, with exact comparisons."""
        p = np.asarray(p, float)
        if not (np.all(p >= self.lower) and np.all(p <= self.upper)):
            return False
        for ch in self.chains:
            v = p[list(ch.index)]
            for k in range(1, v.size):
                if not v[k] >= v[k - 1] + ch.gap[k - 1]:
                    return False
        return True

    def project(self, p) -> np.ndarray:
        """The Euclidean projection of ``p`` onto the box and chains, exact (eager).

        Variables outside chains are clipped.  Each chain is solved as a bounded isotonic
        regression (shift out the gaps, then pool adjacent violators, each pool's value
        the mean clipped to the pool's tightest bounds: exact for this convex problem),
        and a final sweep ``v[k] = max(v[k], v[k-1] + gap)`` removes the last ulps so that
        :meth:`linear_ok` holds exactly.  A feasible ``p`` is returned unchanged.
        """
        p = np.asarray(p, float).copy()
        if self.linear_ok(p):
            return p
        p = np.clip(p, self.lower, self.upper)
        for ch in self.chains:
            idx = list(ch.index)
            p[idx] = _project_chain(p[idx], self.lower[idx], self.upper[idx],
                                    np.asarray(ch.gap, float))
        if not self.linear_ok(p):  # pragma: no cover - guarded by _project_chain
            raise RuntimeError("projection failed to reach the feasible set")
        return p

    # -- static limits ---------------------------------------------------------------------

    def static_values(self, p) -> dict:
        """``{"ride_height_change_in", "jounce_travel_in"}`` of design ``p`` (eager)."""
        if self._static_fn is None:
            return {}
        z0, travel = self._static_fn(jnp.asarray(p))
        out = {"jounce_travel_in": (np.asarray(travel) / INCH).tolist()}
        if self._z_ref is not None:
            out["ride_height_change_in"] = (float(z0) - self._z_ref) / INCH
        return out

    def static_residuals(self, p) -> np.ndarray:
        """Static limits as ``g(p) >= 0`` (in), ``(m,)``; empty without limits."""
        if self._static_fn is None:
            return np.zeros(0)
        z0, travel = self._static_fn(jnp.asarray(p))
        g = []
        s = self.static
        if s.ride_height_change_in is not None:
            dz = (float(z0) - self._z_ref) / INCH
            g += [dz - s.ride_height_change_in[0], s.ride_height_change_in[1] - dz]
        if s.min_jounce_travel_in is not None:
            g += list(np.asarray(travel) / INCH - s.min_jounce_travel_in)
        return np.asarray(g, float)

    def static_ok(self, p) -> bool:
        g = self.static_residuals(p)
        return bool(np.all(np.isfinite(g)) and np.all(g >= 0.0))

    def satisfied(self, p) -> bool:
        """Every bound, exactly: box, chains and static limits."""
        return self.linear_ok(p) and self.static_ok(p)

    def restore(self, p_prev, p_new, iters: int = 40) -> np.ndarray:
        """The feasible point nearest ``p_new`` on the way from ``p_prev`` (feasible).

        ``p_new`` must satisfy the box and chains; if it breaks a static limit, bisect on
        ``t`` in ``project(p_prev + t (p_new - p_prev))`` for the largest feasible ``t``
        (``t = 0`` gives ``p_prev`` itself).
        """
        if self.static_ok(p_new):
            return p_new
        lo, hi = 0.0, 1.0
        best = np.asarray(p_prev, float)
        for _ in range(iters):
            t = 0.5 * (lo + hi)
            cand = self.project(p_prev + t * (p_new - p_prev))
            if self.static_ok(cand):
                lo, best = t, cand
            else:
                hi = t
        return best


def _project_chain(y, lo, hi, gap) -> np.ndarray:
    """Project ``y`` onto ``{lo <= v <= hi, v[k+1] >= v[k] + gap[k]}`` (Euclidean)."""
    m = y.size
    shift = np.concatenate([[0.0], np.cumsum(gap)])
    w, a, b = y - shift, lo - shift, hi - shift
    # Pool adjacent violators with bounds: blocks of (sum, count, max a, min b, value).
    blocks: list[list[float]] = []
    for k in range(m):
        blocks.append([w[k], 1.0, a[k], b[k], min(max(w[k], a[k]), b[k]), k, k])
        while len(blocks) > 1 and blocks[-2][4] > blocks[-1][4]:
            s2, c2, a2, b2, _, _, e2 = blocks.pop()
            s1, c1, a1, b1, _, st, _ = blocks.pop()
            s, c, aa, bb = s1 + s2, c1 + c2, max(a1, a2), min(b1, b2)
            blocks.append([s, c, aa, bb, min(max(s / c, aa), bb), st, e2])
    v = np.empty(m)
    for _, _, _, _, val, st, en in blocks:
        v[st:en + 1] = val
    v = v + shift
    # Repair the last ulps: exact ordering first, then the box, nudging where they meet.
    v = np.clip(v, lo, hi)
    for k in range(1, m):
        v[k] = max(v[k], v[k - 1] + gap[k - 1])
        j = k
        while v[j] > hi[j] and j > 0:
            v[j] = hi[j]
            # Lower the left neighbour just enough (ulps) to keep the gap exact.
            while not v[j] >= v[j - 1] + gap[j - 1]:
                v[j - 1] = np.nextafter(v[j - 1], -np.inf)
            j -= 1
    return v


def default_bounds(
    space: DesignSpace,
    vehicle: Vehicle,
    *,
    box: float = DEFAULT_BOX,
    min_gap_in: float = DEFAULT_MIN_GAP_IN,
    monotone: bool = True,
    lower: dict | None = None,
    upper: dict | None = None,
    static: StaticLimits = StaticLimits(),
) -> Bounds:
    """The usual bounds of a suspension design.

    Args:
        space: the design variables.
        vehicle: the initial design (must satisfy the bounds).
        box: each variable within ``box`` typical changes of its initial value.
        min_gap_in: adjacent knots at least this far apart, in (deflection curves) or
            in/s (rate curves).
        monotone: knot forces non-decreasing along each curve and end slopes >= 0.
        lower, upper: per-variable overrides ``{name: value}`` (the space's units).
        static: limits on the static ride height and jounce travel.

    Returns:
        :class:`Bounds`; knots held fixed by the space (e.g. a damper's ``(0, 0)``)
        bound their free neighbours.
    """
    p0 = np.asarray(space.vector(vehicle), float)
    typ = space.typical_change(vehicle)
    lo, hi = p0 - box * typ, p0 + box * typ
    names = space.names
    for d, arr in ((lower or {}, lo), (upper or {}, hi)):
        for name, val in d.items():
            if name not in names:
                raise InputError("a design variable name", field="bounds", value=name)
            arr[names.index(name)] = float(val)
    if monotone:
        for j, v in enumerate(space.variables):
            if v.part in ("slope_lo", "slope_hi") and v.curve in ("spring", "damper"):
                lo[j] = max(lo[j], 0.0)
    chains = []
    for what in ("x", "y"):
        if what == "y" and not monotone:
            continue
        for curve, wheel, entries in space.chains(vehicle, what):
            axis_gap = min_gap_in * INCH if what == "x" else 0.0
            word = "knots" if what == "x" else "forces"
            label = f"wheel {wheel + 1} {curve.replace('_', ' ')} {word}"
            # Split at fixed knots: they bound their free neighbours.
            run: list[int] = []
            left_fixed = None
            for e in entries + [None]:
                if isinstance(e, int):
                    if not run and left_fixed is not None:
                        lo[e] = max(lo[e], left_fixed + axis_gap)
                    run.append(e)
                    continue
                if run:
                    if e is not None:
                        hi[run[-1]] = min(hi[run[-1]], e[0] - axis_gap)
                    if len(run) > 1:
                        chains.append(Chain(tuple(run), (axis_gap,) * (len(run) - 1), label))
                run = []
                left_fixed = None if e is None else e[0]
    b = Bounds(space, vehicle, lo, hi, chains, static)
    if not b.satisfied(p0):
        raise InputError("an initial design inside its bounds (check the limits against "
                         "the vehicle as it is)", field="bounds", value=b.static_values(p0))
    return b


def _start_design(vehicle: Vehicle, space: DesignSpace, bounds: Bounds | None, *,
                  space_field: str = "space") -> tuple[Bounds, np.ndarray, np.ndarray]:
    """What every design driver starts from (``tune``, ``tune_for_speed``,
    ``pareto_front``): the bounds (default :func:`default_bounds`), the starting vector
    ``p0`` (refused unless inside them) and the typical change of each variable.

    Raises:
        InputError: an empty design space (field ``space_field``), or a start outside
            the bounds (field ``bounds``).
    """
    if space.size == 0:
        raise InputError("at least one design variable", field=space_field)
    bounds = bounds if bounds is not None else default_bounds(space, vehicle)
    p0 = np.asarray(space.vector(vehicle), float)
    if not bounds.satisfied(p0):
        raise InputError("an initial design inside its bounds", field="bounds")
    return bounds, p0, space.typical_change(vehicle)


# -- the result -------------------------------------------------------------------------


class TuneHistory(NamedTuple):
    """One row per iterate (the initial design is row 0, the final the last).

    Attributes:
        objective: ``(K + 1,)`` objective, its unit (W for absorbed power; for
            ``"speed_6w"`` minus the mean 6 W speed, mph, since it is minimised).
        grad_norm: ``(K + 1,)`` norm of the gradient in typical-change units (objective
            unit per typical change of every variable; see
            :meth:`~ridejax.design.DesignSpace.typical_change`).
        params: ``(K + 1, n)`` design vectors, the space's units.
        wall_s: ``(K + 1,)`` seconds since the start.
    """

    objective: np.ndarray
    grad_norm: np.ndarray
    params: np.ndarray
    wall_s: np.ndarray


@dataclasses.dataclass
class TuneResult:
    """What :func:`tune` returns.

    Attributes:
        vehicle: the tuned vehicle (the last iterate).
        initial: the initial vehicle.
        space: the design variables.
        bounds: the bounds (every iterate satisfies them).
        history: the :class:`TuneHistory`.
        objective: the objective's name, and ``unit``.
        method: ``"optax"`` or ``"ipopt"``.
        message: a one-line summary (IPOPT's return status for ``"ipopt"``).
        objective_info: which objective was used, in words (``name``, ``unit``,
            ``description``; for ``"smooth_peak"`` its ``temperature_g``; for
            ``"smooth_peak_1pct"`` the per-run ``temperatures_g``, in the runs' order,
            and the ``excess``).
    """

    vehicle: Vehicle
    initial: Vehicle
    space: DesignSpace
    bounds: Bounds
    history: TuneHistory
    objective: str
    unit: str
    method: str
    message: str = ""
    objective_info: dict = dataclasses.field(default_factory=dict)

    def changes(self) -> list[dict]:
        """``[{name, unit, before, after}]`` for every design variable (eager)."""
        p0 = np.asarray(self.space.vector(self.initial))
        p1 = np.asarray(self.space.vector(self.vehicle))
        return [{"name": v.name, "unit": v.unit, "before": float(a), "after": float(b)}
                for v, a, b in zip(self.space.variables, p0, p1, strict=True)]


# -- progress -----------------------------------------------------------------------------


class _Progress:
    """One progress line per step of a design driver (``tune``, ``pareto_front``): tqdm
    (a dependency) when it imports, else a counter on stderr (``\\r`` updates)."""

    def __init__(self, total: int, enabled: bool, desc: str = "tune", unit: str = "step"):
        self.total, self.enabled, self.desc, self.unit, self.k = total, enabled, desc, unit, 0
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm  # optional

                self.bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self, text: str = ""):
        if not self.enabled:
            return
        self.k += 1
        if self.bar is not None:
            if text:
                self.bar.set_postfix_str(text)
            self.bar.update(1)
        else:
            sys.stderr.write(f"\r{self.desc}: {self.unit} {self.k}/{self.total}  {text}   ")
            sys.stderr.flush()

    def close(self):
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
        else:
            sys.stderr.write("\n")
            sys.stderr.flush()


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
    bounds, p0, typ = _start_design(vehicle, space, bounds, space_field="vary")
    name = objective if isinstance(objective, str) else getattr(objective, "__name__", "custom")
    unit = _OBJECTIVE_UNITS.get(name, "")

    info = {"name": name, "unit": unit,
            "description": OBJECTIVES.get(name, "mean over the runs of a custom figure")}
    if objective == "speed_6w":
        vg_np = _speed_6w_value_and_grad(space, vehicle, runs, smoothing)
    else:
        per_run = _per_run(objective)
        roads, speeds = runs.roads, jnp.asarray(runs.speeds)
        if per_run.aux:
            temps = _run_temperatures(vehicle, runs, smoothing)
            info.update(temperatures_g=temps.tolist(),
                        excess=objectives.DEFAULT_PEAK_EXCESS)
        else:
            temps = np.zeros(runs.size)
        if name == "smooth_peak":
            info["temperature_g"] = objectives.DEFAULT_PEAK_TEMPERATURE_G
        aux = jnp.asarray(temps)

        def vg_np(p):
            val, g = _value_and_grad(jnp.asarray(p), vehicle, roads, speeds, aux, space,
                                     per_run, runs.n_steps, runs.dt, smoothing)
            return float(val), np.asarray(g, float)

    if method == "ipopt":
        res = _tune_ipopt(vehicle, space, bounds, vg_np, typ, p0, steps, name, unit,
                          progress, callback)
        res.objective_info = info
        return res
    if method != "optax":
        raise InputError("'optax' or 'ipopt'", field="method", value=method)

    opt = optimizer if optimizer is not None else optax.adam(learning_rate)
    return _tune_optax(vehicle, space, bounds, vg_np, typ, p0, steps, opt, name, unit,
                       progress, callback, info)


def _tune_optax(vehicle, space, bounds, vg_np, typ, p0, steps, opt, name, unit, progress,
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
    bar = _Progress(steps, progress)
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
    msg = _summary(f"{steps} steps", name, unit, rows_f[0], rows_f[-1])
    tuned = space.designed(vehicle, p, role="tuned vehicle")
    return TuneResult(vehicle=tuned, initial=vehicle,
                      space=space, bounds=bounds, history=hist, objective=name, unit=unit,
                      method="optax", message=msg, objective_info=info)


def _tune_ipopt(vehicle, space, bounds, vg_np, typ, p0, max_iter, name, unit, progress,
                callback, constraints=None) -> TuneResult:
    """IPOPT on the scaled variables ``z = (p - p0) / typ`` (see the module notes).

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

    bar = _Progress(max_iter, progress)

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
    msg = _summary(f"IPOPT {status} after {iters} iterations", name, unit, rows_f[0],
                   rows_f[-1])
    tuned = space.designed(vehicle, p, role="tuned vehicle")
    return TuneResult(vehicle=tuned, initial=vehicle,
                      space=space, bounds=bounds, history=hist, objective=name, unit=unit,
                      method="ipopt", message=msg)


def _summary(head: str, name: str, unit: str, f0: float, f1: float) -> str:
    if name == "speed_6w":  # the objective is minus the speed
        f0, f1, name = -f0, -f1, "mean 6 W speed"
    elif name in _SPEED_OBJECTIVES:  # ridejax.speed_tune: minus a 6 W speed statistic
        f0, f1, name = -f0, -f1, _SPEED_OBJECTIVES[name]
    change = f" ({100.0 * (f1 / f0 - 1.0):+.2f} %)" if f0 else ""
    return f"{head}: {name} {f0:.6g} -> {f1:.6g} {unit}{change}"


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


# -- sensitivity report --------------------------------------------------------------------

RANKING_RULE = (
    "ranked by |d(absorbed power)/d(parameter)| x a typical change of the parameter: "
    "1 in for a spring breakpoint's deflection, 1 in/s for a damper breakpoint's rate "
    "(at most half the gap to the next knot), 10 % of the curve's largest |force| for a "
    "breakpoint's force, 10 % of the curve's largest |slope| for an initial or final slope"
)
"""How :func:`sensitivities` ranks (see :meth:`DesignSpace.typical_change`)."""

_HELD_REASON = {
    "damper": "a damper exerts no force at zero rate (validation pins f(0) = 0)",
    "tire_damper": "a tire damper exerts no force at zero rate (validation pins f(0) = 0)",
    "tire_spring": "a tire exerts no force at zero deflection (validation pins f(0) = 0)",
}


def _peak_summary(info: objectives.PeakInfo, smooth: float, temperature: float,
                  rule: str) -> dict:
    out = info.to_json()
    out.update(smooth_peak_g=smooth, temperature_g=temperature, temperature_rule=rule,
               smooth_excess=(smooth - info.peak_g) / info.peak_g if info.peak_g else 0.0)
    return out


def sensitivities(
    vehicle: Vehicle,
    terrain: Terrain,
    speed_mph: float,
    *,
    space: DesignSpace | None = None,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    temperature_g: float | None = None,
    excess: float = objectives.DEFAULT_PEAK_EXCESS,
    tie_tolerance: float = objectives.DEFAULT_TIE_TOLERANCE,
    dt: float = DEFAULT_DT,
) -> dict:
    """Derivatives of absorbed power, of the true peak g and of its smooth surrogate,
    raw and after the 30 Hz low-pass, for one run (eager).

    One forward run finds the peak samples (:func:`ridejax.objectives.peak_info`) and,
    unless ``temperature_g`` is given, the smooth peaks' temperatures (chosen from the
    signal: smooth peak within ``excess`` of the true peak,
    :func:`ridejax.objectives.peak_temperature_g`); then one reverse-mode Jacobian
    (``jax.jacrev``: the cotangents batched in one pass) through the checkpointed run,
    on the smoothed model (exact curves have no derivative at their kinks), gives every
    derivative.

    * ``d_peak_g``: the derivative of the true peak of the sampled signal, i.e. of
      ``|a_k|`` at its argmax sample (exact where that sample is unique; one-sided
      where another local peak is about as high: see ``peak["near_tie"]`` and each
      row's ``peak_may_jump``);
    * ``d_smooth_peak_g``: of the log-sum-exp surrogate at ``peak["temperature_g"]``;
    * ``d_peak_g_30hz``, ``d_smooth_peak_g_30hz``: the same after the 30 Hz low-pass.

    ``peak_may_jump`` (per row): linearised, one typical change of that parameter closes
    the gap between the peak and its competitor (``|d(peak - competitor)/dp| x typical
    change >= peak - competitor``), so the peak may move to the other sample and the
    derivative is not the one that a change that large sees.

    Args:
        vehicle: the vehicle.
        terrain: the raw terrain.
        speed_mph: speed, mph.
        space: the variables (default: every spring and damper breakpoint's deflection
            or rate and force, and the initial and final slopes, less what validation
            pins: each damper's knot at zero rate).
        smoothing, dt: model settings.
        temperature_g: a fixed temperature for both smooth peaks, g (default: chosen
            from the signal).
        excess: the smooth peaks' allowed excess over the true peaks, a fraction.
        tie_tolerance: relative gap of a near tie (:func:`ridejax.objectives.peak_info`).

    Returns:
        A dict: ``absorbed_power_w``, ``peak_g``, ``smooth_peak_g``, ``temperature_g``
        (raw peak), ``peak`` and ``peak_30hz`` (:class:`~ridejax.objectives.PeakInfo`
        fields plus ``smooth_peak_g``, ``temperature_g``, ``temperature_rule``,
        ``smooth_excess``), ``smoothing``, ``ranking`` (the rule), ``held`` (variables
        left out and why) and ``rows``: one dict per variable (``name``, ``wheel``
        1-based, ``curve``, ``part``, ``breakpoint`` 1-based or None, ``value``,
        ``unit``, ``d_absorbed_power_w`` W per unit, ``d_peak_g``, ``d_smooth_peak_g``,
        ``d_peak_g_30hz``, ``d_smooth_peak_g_30hz`` g per unit, ``typical_change``,
        ``direction`` (``"both"``, ``"increase"``, ``"decrease"``: which ways a
        typical change stays valid), ``effect_w``, ``effect_g`` (true peak),
        ``effect_g_30hz``, ``peak_may_jump``, ``peak_30hz_may_jump``, ``rank`` (1 =
        largest effect on absorbed power)), in the space's order.
    """
    speed_mph = float(speed_mph)
    if not (math.isfinite(speed_mph) and speed_mph > 0):
        raise InputError("a positive speed (mph)", field="speed", value=speed_mph)
    if temperature_g is not None and not temperature_g > 0:
        raise InputError("a positive temperature (g)", field="temperature", value=temperature_g)
    if not 0 < excess < 1:
        raise InputError("an excess between 0 and 1 (a fraction of the peak)",
                         field="excess", value=excess)
    check_vehicle(vehicle, "vehicle")  # derivatives of a run the model cannot make mean nothing
    if space is None:
        space = DesignSpace.of(vehicle, vary=("spring", "damper"))
    held = _held(vehicle, space)
    road = make_road(vehicle, terrain)
    speed = speed_mph * MPH
    n = steps_for(vehicle, road, speed, dt)
    lp = objectives.LOWPASS_HZ

    def run(p):
        return simulate(space.apply(vehicle, p), road, speed, dt=dt, n_steps=n,
                        smoothing=smoothing)

    p0 = space.vector(vehicle)
    tr0 = jax.jit(run)(p0)
    info = objectives.peak_info(tr0, tolerance=tie_tolerance)
    info30 = objectives.peak_info(tr0, lowpass_hz=lp, tolerance=tie_tolerance)
    if temperature_g is None:
        t_raw = objectives.peak_temperature_g(tr0, excess)
        t_30 = objectives.peak_temperature_g(tr0, excess, lowpass_hz=lp)
        rule = (f"chosen from the signal: the smooth peak within {100 * excess:g} % of "
                "the true peak")
    else:
        t_raw = t_30 = float(temperature_g)
        rule = "fixed"
    r_raw = -1 if info.runner_up_index is None else info.runner_up_index
    r_30 = -1 if info30.runner_up_index is None else info30.runner_up_index

    def figures(p, temps, runner):
        tr = run(p)
        a, a30 = objectives.driver_g(tr), objectives.driver_g(tr, lp)
        return jnp.stack([
            objectives.absorbed_power_w(tr),
            objectives.peak_g(tr),
            objectives.smooth_peak_g(tr, temps[0]),
            objectives.peak_g_30hz(tr),
            objectives.smooth_peak_g_30hz(tr, temps[1]),
            jnp.where(runner[0] >= 0, jnp.abs(a[runner[0]]), 0.0),
            jnp.where(runner[1] >= 0, jnp.abs(a30[runner[1]]), 0.0),
        ])

    @jax.jit
    def value_and_jacobian(p, temps, runner):
        # One compiled reverse pass, its seven cotangents batched (jacrev's vmap of the
        # vjp), and the values from the same forward pass.
        y, pull = jax.vjp(lambda q: figures(q, temps, runner), p)
        return y, jax.vmap(pull)(jnp.eye(y.size, dtype=y.dtype))[0]

    vals, jac = value_and_jacobian(p0, jnp.asarray([t_raw, t_30]),
                                   jnp.asarray([r_raw, r_30]))
    vals, jac = np.asarray(vals), np.asarray(jac)
    typ = space.typical_change(vehicle)
    dirs = space.directions(vehicle)
    effect_w = jac[0] * typ
    order = np.argsort(-np.abs(effect_w), kind="stable")
    rank = np.empty(space.size, int)
    rank[order] = np.arange(1, space.size + 1)
    gap = vals[1] - vals[5] if r_raw >= 0 else np.inf
    gap30 = vals[3] - vals[6] if r_30 >= 0 else np.inf
    rows = []
    for j, v in enumerate(space.variables):
        rows.append({
            "name": v.name, "wheel": None if v.wheel is None else v.wheel + 1,
            "curve": v.curve, "part": v.part,
            "breakpoint": None if v.index is None or v.part not in ("x", "y") else v.index + 1,
            "value": float(p0[j]), "unit": v.unit,
            "d_absorbed_power_w": float(jac[0, j]), "d_peak_g": float(jac[1, j]),
            "d_smooth_peak_g": float(jac[2, j]), "d_peak_g_30hz": float(jac[3, j]),
            "d_smooth_peak_g_30hz": float(jac[4, j]),
            "typical_change": float(typ[j]), "direction": dirs[j],
            "effect_w": float(effect_w[j]), "effect_g": float(jac[1, j] * typ[j]),
            "effect_g_30hz": float(jac[3, j] * typ[j]),
            "peak_may_jump": bool(abs(jac[1, j] - jac[5, j]) * typ[j] >= gap),
            "peak_30hz_may_jump": bool(abs(jac[3, j] - jac[6, j]) * typ[j] >= gap30),
            "rank": int(rank[j]),
        })
    peak = _peak_summary(info, float(vals[2]), t_raw, rule)
    peak30 = _peak_summary(info30, float(vals[4]), t_30, rule)
    return {
        "absorbed_power_w": float(vals[0]), "peak_g": float(vals[1]),
        "smooth_peak_g": float(vals[2]), "temperature_g": float(t_raw),
        "peak_g_30hz": float(vals[3]), "smooth_peak_g_30hz": float(vals[4]),
        "peak": peak, "peak_30hz": peak30,
        "smoothing": dataclasses.asdict(smoothing), "ranking": RANKING_RULE,
        "held": held, "rows": rows,
    }


def _held(vehicle: Vehicle, space: DesignSpace) -> list[dict]:
    """The curve elements of the space's curves that it leaves out, with the reason."""
    curves = {(v.wheel, v.curve) for v in space.variables if v.curve is not None}
    kinds = sorted({c for _, c in curves})
    if not kinds:
        return []
    every = DesignSpace.of(vehicle, vary=kinds, fix_origin=())
    mine = set(space.names)
    out = []
    for v in every.variables:
        if (v.wheel, v.curve) in curves and v.name not in mine:
            reason = _HELD_REASON.get(v.curve, "not a design variable of this space")
            out.append({"name": v.name, "unit": v.unit, "reason": reason,
                        "value": float(np.asarray(every.vector(vehicle))[
                            every.names.index(v.name)])})
    return out
