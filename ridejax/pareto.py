"""The trade-off as a front: cross-country ride against obstacle peak g (issue 18).

Minimising the absorbed power alone softens the dampers and raises the obstacle peak
(notebook 02: -29 % power, the largest peak up from 2.2 to 4.8 g on held-out courses).
:func:`pareto_front` computes the designs between the two objectives

    f_ride(p) = mean absorbed power over the courses x speeds          (W)
    f_obs(p)  = mean peak |acceleration| over the obstacle heights      (g)

(both minimised; ``p`` the design variables, default the damper breakpoints) and
verifies every one on the exact reference path.

What it solves, and why.  A **weighted sum**: for each weight ``w`` of a vector of K
weights in [0, 1] (default ``linspace(1, 0, K)``), projected Adam on

    J_w(p) = w f_ride(p) / f_ride(p0) + (1 - w) f_obs(p) / f_obs(p0)

(each objective relative to the starting design's, so that a weight weighs relative
changes), inside the bounds of :func:`ridejax.tune.default_bounds` (box, ordered knots,
monotone forces, the static ride-height / jounce-travel limits where given).  The K
problems share everything but ``w`` and are each a box-and-chain problem, so one step of
all of them is one compiled, ``vmap``-ed value-and-gradient over (design x run) and one
``vmap``-ed optax update; only the exact projection (:meth:`ridejax.tune.Bounds.project`,
a pool-adjacent-violators solve, NumPy) runs per design.  The end points ``w = 1`` and
``w = 0`` are then exactly the single-objective tunes (``tune(objective=
"absorbed_power")`` and ``tune(objective="smooth_peak_1pct")``, the same steps, the
same projection; they differ only through Adam's ``eps`` acting on a rescaled
gradient), which the tests check.  Inside the kernel every (design, run) pair is one
simulation and one reverse pass (the run's own figure: absorbed power for a course,
smooth peak for an obstacle); the means and the weights are applied outside, so a front
of other weights (same sizes) reuses the compiled kernel.  Cost: tracing and compiling
that kernel takes about a minute of CPU on this 2-core box (a ``tune`` kernel costs the
same); then a step costs K x (runs) simulations and reverse passes.  The
epsilon-constraint form (minimise ``f_ride`` subject to ``f_obs <= eps_k``) reaches
non-convex parts of a front that a weighted sum misses, but its constraint needs
per-design feasibility restoration (as :func:`ridejax.speed_tune.tune_for_speed` does
for one design) with a different active set for every ``eps_k``, which does not batch;
the weighted sum does.  What the
weighted sum cannot give: designs on a non-convex stretch of the front, and evenly
spaced points (the spacing follows the curvature of the front, not the weights).

The obstacle objective, while tuning, is the smooth (log-sum-exp) peak at per-run
temperatures chosen at the start so that each is within 1 % of the true peak
(``"smooth_peak_1pct"`` of :func:`ridejax.tune.tune`): the true peak is the value of one
sample, whose derivative changes discontinuously when the peak moves to another
sample; the surrogate is smooth.  The verification uses the true peak.

Verified on the exact reference path.  Each design is written as a classic vehicle
file's text (:func:`ridejax.cards.format_vehicle`, spaced, as ``ridejax tune`` writes
it) and read back, and that vehicle, what a user gets, is run on the exact reference
path (CVODES, :func:`ridejax.run.ride` with ``reference=True``) on every course x speed
and every obstacle: its mean absorbed power and its mean true peak g.  The
non-dominated set (:func:`non_dominated`) is determined on those reference values, not
on the tune's model: a weighted-sum design after a fixed number of steps is not an
optimum, and two designs close on the front may swap on the exact model.  The starting
design is verified the same way (``start_reference_*``).

Not here: the front in limit speeds (the 6 W speed against the 2.5 g speed).  One design
of that front is a :func:`~ridejax.speed_tune.tune_for_speed` (about 10 minutes for 8
steps on two cores), whose root solves and feasibility restoration per design do not
batch over weights; a front of 10 would take hours on this box.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import objectives
from .bounds import Bounds, start_design
from .design import DesignSpace, check_vehicle
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import DEFAULT_DT, simulate
from .runset import run_temperatures, stack_roads
from .terrain import Terrain
from .tune_result import Progress
from .vehicle import Vehicle

__all__ = ["ParetoFront", "pareto_front", "non_dominated", "DEFAULT_DESIGNS"]

DEFAULT_DESIGNS = 11
"""Designs on a front by default: weights ``linspace(1, 0, 11)``."""


def non_dominated(points) -> np.ndarray:
    """Which points no other point dominates, every column minimised.

    ``a`` dominates ``b`` when ``a <= b`` in every column and ``a < b`` in one.  Equal
    points do not dominate each other (both are kept).  A row with a NaN is dominated
    (it was not determined) and dominates nothing.

    Args:
        points: ``(K, m)`` objective values.

    Returns:
        ``(K,)`` bool.
    """
    x = np.asarray(points, float)
    if x.ndim != 2:
        raise InputError("a (K, m) array of objective values", field="points",
                         value=np.shape(x))
    ok = np.all(np.isfinite(x), axis=1)
    keep = ok.copy()
    for i in np.flatnonzero(ok):
        others = x[ok]
        le = np.all(others <= x[i], axis=1)
        lt = np.any(others < x[i], axis=1)
        keep[i] = not bool(np.any(le & lt))
    return keep


# -- the batched objective -------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Runs:
    """The ride runs and the obstacle runs in one batch (each keeps its own length;
    ``ride`` marks the ride rows).  Quacks like :class:`ridejax.tune.RunSet` for
    :func:`ridejax.runset.run_temperatures`."""

    roads: object
    speeds: np.ndarray
    ride: np.ndarray
    n_steps: int
    dt: float

    @property
    def size(self) -> int:
        return int(self.speeds.size)


def _runs(vehicle, terrains, speeds_mph, obstacles, obstacle_speeds_mph, dt) -> _Runs:
    from .integrate import make_road, steps_for
    from .units import MPH

    pairs = [(t, float(v)) for t in terrains for v in speeds_mph]
    pairs += [(t, float(v)) for t in obstacles for v in obstacle_speeds_mph]
    roads = {id(t): make_road(vehicle, t) for t, _ in pairs}
    n = max(steps_for(vehicle, roads[id(t)], v * MPH, dt) for t, v in pairs)
    n_ride = len(terrains) * len(speeds_mph)
    return _Runs(roads=stack_roads([roads[id(t)] for t, _ in pairs]),
                 speeds=np.array([v * MPH for _, v in pairs]),
                 ride=np.arange(len(pairs)) < n_ride, n_steps=int(n), dt=float(dt))


def _one_run(p, road, speed, temp, is_ride, vehicle, space, n_steps, dt, smoothing):
    """A ride row's absorbed power (W) or an obstacle row's smooth peak (g); and, as aux,
    the run's true peak (g: what the surrogate stands for)."""
    veh = space.apply(vehicle, p)
    tr = simulate(veh, road, speed, dt=dt, n_steps=n_steps, smoothing=smoothing)
    return jnp.where(is_ride, objectives.absorbed_power_w(tr),
                     objectives.smooth_peak_g(tr, temp)), objectives.peak_g(tr)


@functools.partial(jax.jit, static_argnums=(6, 7, 8, 9))
def _front_value_and_grad(P, vehicle, roads, speeds, temps, is_ride, space, n_steps, dt,
                          smoothing):
    """Every run's figure and gradient at every design ``P`` ``(K, n)``: ``(K, B)`` and
    ``(K, B, n)``, one compiled call over (design x run): one simulation and one reverse
    pass per run, as the two objectives' gradients cost.  Module-level, so that fronts
    of one space and sizes share it.  The weights enter outside (``J_w`` and its
    gradient are linear in the runs')."""
    vg = jax.value_and_grad(_one_run, has_aux=True)

    def design(p):
        return jax.vmap(lambda r, v, t, m: vg(p, r, v, t, m, vehicle, space, n_steps, dt,
                                              smoothing))(roads, speeds, temps, is_ride)

    return jax.vmap(design)(P)


# -- the result -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ParetoFront:
    """What :func:`pareto_front` returns: K designs, from ride-first to obstacle-first.

    Attributes:
        vehicle_name: the starting vehicle's name.
        initial: the starting vehicle.
        designs: ``(K,)`` the designs as their classic files hold them (written and read
            back), in the order of ``weights``.
        space: the design variables; ``params`` ``(K, n)`` the designs' vectors (the
            space's units, as tuned, before the file's rounding).
        weights: ``(K,)`` the weight ``w`` of the ride objective in ``J_w``.
        courses, speeds_mph: the ride runs (every course at every speed).
        heights_in, obstacle_speeds_mph: the obstacle runs (every height at every speed).
        temperatures_g: the smooth peak's per-obstacle-run temperatures, g.
        model_power_w, model_peak_g: ``(K,)`` the tune's model (smoothed curves) at each
            design: mean absorbed power, W, and mean smooth peak, g (the surrogate tuned).
        model_true_peak_g: ``(K,)`` the mean true peak on the tune's model, g (the
            surrogate's temperatures are held from the start, so its excess over this
            may grow as the design moves).
        start_model_power_w, start_model_peak_g: the same for the starting design.
        reference_power_w, reference_peak_g: ``(K,)`` each design's file on the exact
            reference path: mean absorbed power, W, and mean true peak g (NaN when not
            verified).
        start_reference_power_w, start_reference_peak_g: the starting design's.
        non_dominated: ``(K,)`` whether no other design of the front dominates it on the
            reference values (on the model values when not verified).
        start_dominated: whether some design of the front dominates the starting design.
        history_objective: ``(S + 1, K)`` ``J_w`` at every step; ``history_power_w``,
            ``history_peak_g`` the two objectives on the model.
        steps, learning_rate: the optimiser's budget and step (typical changes).
        smoothing, dt_s: the tune's model.
        verified: whether the reference values were computed.
        wall_s: ``{"tune": s, "reference": s}``.
    """

    vehicle_name: str
    initial: Vehicle
    designs: tuple[Vehicle, ...]
    space: DesignSpace
    params: np.ndarray
    weights: np.ndarray
    courses: tuple[str, ...]
    speeds_mph: tuple[float, ...]
    heights_in: tuple[float, ...]
    obstacle_speeds_mph: tuple[float, ...]
    temperatures_g: np.ndarray
    model_power_w: np.ndarray
    model_peak_g: np.ndarray
    model_true_peak_g: np.ndarray
    start_model_power_w: float
    start_model_peak_g: float
    reference_power_w: np.ndarray
    reference_peak_g: np.ndarray
    start_reference_power_w: float
    start_reference_peak_g: float
    non_dominated: np.ndarray
    start_dominated: bool
    history_objective: np.ndarray
    history_power_w: np.ndarray
    history_peak_g: np.ndarray
    steps: int
    learning_rate: float
    smoothing: Smoothing
    dt_s: float
    verified: bool
    wall_s: dict

    @property
    def size(self) -> int:
        """The number of designs K."""
        return int(self.weights.size)

    def table(self) -> str:
        """One row per design: weight, model and reference values, non-dominated."""
        ref = "REFERENCE PATH" if self.verified else "REFERENCE (NOT RUN)"
        lines = [
            f"PARETO FRONT  {self.vehicle_name}: mean absorbed power over "
            f"{len(self.courses)} course(s) x {len(self.speeds_mph)} speed(s) against mean "
            f"peak g over {len(self.heights_in)} obstacle(s) x "
            f"{len(self.obstacle_speeds_mph)} speed(s); {self.size} designs, weighted sum, "
            f"{self.steps} steps",
            f"{'':<8} {'WEIGHT':>7}   {'MODEL (SMOOTHED)':^22}   {ref:^22}   {'FRONT':<5}",
            f"{'DESIGN':<8} {'w':>7}   {'POWER W':>10} {'PEAK g':>11}   "
            f"{'POWER W':>10} {'PEAK g':>11}",
            f"{'start':<8} {'':>7}   {self.start_model_power_w:10.4f} "
            f"{self.start_model_peak_g:11.4f}   {_f(self.start_reference_power_w)} "
            f"{_f(self.start_reference_peak_g, 11)}   "
            f"{'dominated' if self.start_dominated else '-'}",
        ]
        for k in range(self.size):
            lines.append(
                f"{k + 1:<8d} {self.weights[k]:7.3f}   {self.model_power_w[k]:10.4f} "
                f"{self.model_peak_g[k]:11.4f}   {_f(self.reference_power_w[k])} "
                f"{_f(self.reference_peak_g[k], 11)}   "
                f"{'yes' if self.non_dominated[k] else 'no'}")
        lines.append("w: the ride objective's weight (1: absorbed power only, 0: obstacle "
                     "peak only); model peak: the smooth surrogate within 1 % of the true "
                     "peak; reference peak: the true peak; FRONT: non-dominated on the "
                     + ("reference path" if self.verified else "model"))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()

    def to_json(self) -> dict:
        """A JSON-able dict (numbers as floats, NaN as None; units in the keys)."""
        return {
            "vehicle": self.vehicle_name,
            "method": "weighted sum, projected Adam vmapped over the weights",
            "objectives": {
                "ride": "mean absorbed power over the courses x speeds, W",
                "obstacle": "mean peak |acceleration| over the obstacles x speeds, g "
                            "(tune: smooth peak within 1 % of the true peak; reference: "
                            "the true peak)"},
            "courses": list(self.courses), "speeds_mph": list(self.speeds_mph),
            "heights_in": list(self.heights_in),
            "obstacle_speeds_mph": list(self.obstacle_speeds_mph),
            "temperatures_g": _nums(self.temperatures_g),
            "steps": self.steps, "learning_rate": self.learning_rate,
            "smoothing": dataclasses.asdict(self.smoothing), "dt_s": self.dt_s,
            "verified": self.verified, "wall_s": dict(self.wall_s),
            "start": {"model_power_w": _num(self.start_model_power_w),
                      "model_peak_g": _num(self.start_model_peak_g),
                      "reference_power_w": _num(self.start_reference_power_w),
                      "reference_peak_g": _num(self.start_reference_peak_g),
                      "dominated": bool(self.start_dominated)},
            "variables": [{"name": v.name, "unit": v.unit} for v in self.space.variables],
            "designs": [
                {"design": k + 1, "weight": float(self.weights[k]),
                 "model_power_w": _num(self.model_power_w[k]),
                 "model_peak_g": _num(self.model_peak_g[k]),
                 "model_true_peak_g": _num(self.model_true_peak_g[k]),
                 "reference_power_w": _num(self.reference_power_w[k]),
                 "reference_peak_g": _num(self.reference_peak_g[k]),
                 "non_dominated": bool(self.non_dominated[k]),
                 "params": _nums(self.params[k])}
                for k in range(self.size)],
        }

    @staticmethod
    def file_names(weights) -> list[str]:
        """The designs' file names, ``design_01_w1.000.veh`` ... (known from the weights
        alone, so that a command can refuse to replace files before it computes)."""
        w = np.atleast_1d(np.asarray(weights, float))
        width = max(2, len(str(w.size)))
        return [f"design_{k + 1:0{width}d}_w{x:.3f}.veh" for k, x in enumerate(w)]

    def write_vehicles(self, folder, *, force: bool = False) -> list[Path]:
        """Write every design as a classic vehicle file in ``folder`` (atomically; an
        existing file is refused, naming it, unless ``force``).  Returns the paths."""
        from ._io import atomic_write_text, check_outputs
        from .vehicle_writer import format_vehicle

        folder = Path(folder)
        paths = [folder / n for n in self.file_names(self.weights)]
        check_outputs({f"design {k + 1}": p for k, p in enumerate(paths)}, force=force)
        return [atomic_write_text(p, format_vehicle(v, spaced=True))
                for p, v in zip(paths, self.designs, strict=True)]

    def plot(self, ax=None):
        """:func:`ridejax.plotting.plot_pareto`."""
        from .plotting import plot_pareto

        return plot_pareto(self, ax)


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _nums(a):
    return [_num(x) for x in np.ravel(a)]


def _f(x, width: int = 10) -> str:
    return f"{float(x):{width}.4f}" if math.isfinite(float(x)) else f"{'-':>{width}}"


# -- the driver ---------------------------------------------------------------------------


def _weights(weights, n_designs) -> np.ndarray:
    if weights is None:
        n = int(n_designs) if n_designs == int(n_designs) else -1
        if n < 2:
            raise InputError("at least two designs (a whole number)", field="n_designs",
                             value=n_designs)
        return np.linspace(1.0, 0.0, n)
    w = np.atleast_1d(np.asarray(weights, float))
    if w.ndim != 1 or w.size < 1 or not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(
            w > 1):
        raise InputError("weights between 0 and 1 (the ride objective's share)",
                         field="weights", value=weights)
    return w


def _reference_means(vehicle, terrains, speeds_mph, heights_in, obstacle_speeds_mph, dt,
                     bar) -> tuple[float, float]:
    """Mean absorbed power (W) over the courses x speeds and mean true peak g over the
    obstacles x speeds, on the exact reference path (CVODES)."""
    from .run import ride
    from .speed_limit import obstacle_terrain

    power = []
    for t in terrains:
        for v in speeds_mph:
            power.append(ride(vehicle, t, float(v), dt=dt, reference=True).absorbed_power_w)
            bar.update()
    peak = []
    for h in heights_in:
        ob = obstacle_terrain(h)
        for v in obstacle_speeds_mph:
            peak.append(ride(vehicle, ob, float(v), dt=dt, reference=True).peak_g)
            bar.update()
    return float(np.mean(power)), float(np.mean(peak))


def pareto_front(
    vehicle: Vehicle,
    terrains: Sequence[Terrain],
    speeds_mph: Sequence[float] = (10.0, 15.0, 20.0),
    obstacle_heights_in: Sequence[float] = (4.0, 6.0, 8.0),
    obstacle_speeds_mph: Sequence[float] = (5.0,),
    *,
    weights=None,
    n_designs: int = DEFAULT_DESIGNS,
    space: DesignSpace | None = None,
    bounds: Bounds | None = None,
    optimizer=None,
    learning_rate: float = 0.1,
    steps: int = 30,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    dt: float = DEFAULT_DT,
    verify: bool = True,
    progress: bool = True,
    callback: Callable | None = None,
) -> ParetoFront:
    """The front between mean absorbed power and mean obstacle peak g (see the module
    notes): a weighted sum over a vector of weights, every design solved in one batch,
    verified on the exact reference path.

    Args:
        vehicle: the starting design.
        terrains: the ride courses (raw terrains).
        speeds_mph: the ride speeds, mph (every course at every speed).
        obstacle_heights_in: semicircular obstacle heights, in
            (:func:`ridejax.speed_limit.obstacle_terrain`).
        obstacle_speeds_mph: the obstacle speeds, mph (every height at every speed).
        weights: ``(K,)`` weights of the ride objective in [0, 1] (default
            ``linspace(1, 0, n_designs)``: both end points, the single-objective tunes).
        n_designs: K when ``weights`` is not given.
        space: the design variables (default: the damper breakpoints).
        bounds: the bounds (default :func:`ridejax.tune.default_bounds`).
        optimizer: an optax transformation on the typical-change variables, applied to
            every design with ``vmap`` (default ``optax.adam(learning_rate)``).
        learning_rate: the default optimizer's step, typical changes.
        steps: optimizer steps (every design the same).
        smoothing, dt: the tune's model (smoothed curves: the gradients need them).
        verify: run every design's file, and the start, on the exact reference path.
        progress: progress lines on stderr (the steps, then the reference runs).
        callback: ``callback(k, P, J)`` after each step: ``P`` ``(K, n)``, ``J`` ``(K,)``.

    Returns:
        A :class:`ParetoFront`.

    Raises:
        InputError: bad settings (naming the argument), a start outside its bounds, a
            vehicle the model refuses, or a design that leaves the physical range
            (``design k: field ...``: tighten the bounds) or goes non-finite (a smaller
            learning rate).
    """
    import optax

    check_vehicle(vehicle, "starting vehicle")
    terrains = list(terrains)
    if not terrains:
        raise InputError("at least one course", field="terrain")
    heights = [float(h) for h in obstacle_heights_in]
    if not heights:
        raise InputError("at least one obstacle height (inches)", field="obstacle_heights_in")
    for h in heights:
        if not (math.isfinite(h) and 0 < h <= 120):
            raise InputError("obstacle heights > 0 and <= 120 (inches)",
                             field="obstacle_heights_in", value=h)
    o_speeds = [float(v) for v in obstacle_speeds_mph]
    if not o_speeds or not all(math.isfinite(v) and v > 0 for v in o_speeds):
        raise InputError("positive obstacle speeds (mph)", field="obstacle_speeds_mph",
                         value=obstacle_speeds_mph)
    if int(steps) != steps or steps < 1:
        raise InputError("at least one step (a whole number)", field="steps", value=steps)
    if not (math.isfinite(float(learning_rate)) and learning_rate > 0):
        raise InputError("a positive learning rate (typical changes)", field="learning_rate",
                         value=learning_rate)
    w = _weights(weights, n_designs)
    from .speed_limit import obstacle_terrain

    speeds_mph = [float(v) for v in speeds_mph]
    if not speeds_mph or not all(math.isfinite(v) and v > 0 for v in speeds_mph):
        raise InputError("positive speeds (mph)", field="speeds_mph", value=speeds_mph)
    runs = _runs(vehicle, terrains, speeds_mph, [obstacle_terrain(h) for h in heights],
                 o_speeds, dt)
    n_ride = int(runs.ride.sum())
    space = space if space is not None else DesignSpace.of(vehicle, vary=("damper",))
    bounds, p0, typ = start_design(vehicle, space, bounds)
    # The obstacle rows' temperatures, chosen at the start (the ride rows' are unused:
    # any positive number keeps the unselected branch finite).
    temps = np.where(runs.ride, objectives.DEFAULT_PEAK_TEMPERATURE_G,
                     run_temperatures(vehicle, runs, smoothing))

    K = w.size
    args = (vehicle, runs.roads, jnp.asarray(runs.speeds), jnp.asarray(temps),
            jnp.asarray(runs.ride))
    static = (space, runs.n_steps, runs.dt, smoothing)
    t0 = time.perf_counter()
    scale = None

    opt = optimizer if optimizer is not None else optax.adam(learning_rate)
    P = np.tile(p0, (K, 1))
    state = jax.vmap(opt.init)(jnp.zeros((K, p0.size)))
    update = jax.jit(jax.vmap(opt.update))
    h_j, h_r, h_o = [], [], []
    bar = Progress(int(steps), progress, "pareto", "step")
    try:
        for k in range(int(steps) + 1):
            (f, true_peak), g = _front_value_and_grad(jnp.asarray(P), *args, *static)
            f, g = np.asarray(f, float), np.asarray(g, float)
            true_peak = np.asarray(true_peak, float)[:, n_ride:].mean(axis=1)
            F_r, F_o = f[:, :n_ride].mean(axis=1), f[:, n_ride:].mean(axis=1)
            G_r, G_o = g[:, :n_ride].mean(axis=1), g[:, n_ride:].mean(axis=1)
            if scale is None:  # every design is the start at step 0: its values
                scale = (float(F_r[0]), float(F_o[0]))
                if not (all(math.isfinite(s) and s > 0 for s in scale)):
                    raise InputError("a starting design with finite, positive absorbed "
                                     "power and peak g", field="vehicle", value=scale)
            J = w * F_r / scale[0] + (1.0 - w) * F_o / scale[1]
            G = w[:, None] * G_r / scale[0] + (1.0 - w)[:, None] * G_o / scale[1]
            if not (np.all(np.isfinite(J)) and np.all(np.isfinite(G))):
                i = int(np.flatnonzero(~(np.isfinite(J) & np.all(np.isfinite(G), axis=1)))[0])
                raise InputError("a finite objective and gradient along the way (try a "
                                 "smaller learning rate)", field=f"design {i + 1}",
                                 value=(k, float(J[i])))
            h_j.append(J)
            h_r.append(F_r)
            h_o.append(F_o)
            if callback is not None:
                callback(k, P.copy(), J.copy())
            if k > 0:
                bar.update(f"power {F_r.min():.4g}-{F_r.max():.4g} W, peak "
                           f"{F_o.min():.4g}-{F_o.max():.4g} g")
            if k == steps:
                break
            Z = jnp.asarray((P - p0) / typ)
            upd, state = update(jnp.asarray(G * typ), state, Z)
            cand = p0 + typ * np.asarray(optax.apply_updates(Z, upd), float)
            for i in range(K):
                c = bounds.project(cand[i])
                P[i] = bounds.restore(P[i], c) if bounds.static.active else c
    finally:
        bar.close()
    t_tune = time.perf_counter() - t0

    from .vehicle_cards import parse_vehicle
    from .vehicle_writer import format_vehicle

    designs = []
    for i in range(K):
        veh = space.designed(vehicle, P[i], role=f"design {i + 1}")
        # What the classic file holds is what a user gets: verify that.
        designs.append(parse_vehicle(format_vehicle(veh, spaced=True),
                                     file=f"design {i + 1}"))
    t1 = time.perf_counter()
    ref_r = np.full(K, np.nan)
    ref_o = np.full(K, np.nan)
    start_r = start_o = math.nan
    if verify:
        n_runs = (K + 1) * runs.size
        rbar = Progress(n_runs, progress, "reference path", "run")
        try:
            start_r, start_o = _reference_means(vehicle, terrains, speeds_mph, heights,
                                                o_speeds, dt, rbar)
            for i, veh in enumerate(designs):
                ref_r[i], ref_o[i] = _reference_means(veh, terrains, speeds_mph, heights,
                                                      o_speeds, dt, rbar)
        finally:
            rbar.close()
        values = np.stack([ref_r, ref_o], axis=1)
        start = np.array([start_r, start_o])
    else:
        values = np.stack([h_r[-1], h_o[-1]], axis=1)
        start = np.array(scale)
    nd = non_dominated(values)
    start_dominated = not bool(non_dominated(np.vstack([values, start]))[-1])
    names = tuple(t.name or t.label or f"course {i + 1}" for i, t in enumerate(terrains))
    return ParetoFront(
        vehicle_name=str(getattr(vehicle, "name", "") or ""), initial=vehicle,
        designs=tuple(designs), space=space, params=P.copy(), weights=w,
        courses=names, speeds_mph=tuple(float(v) for v in speeds_mph),
        heights_in=tuple(heights), obstacle_speeds_mph=tuple(o_speeds),
        temperatures_g=np.asarray(temps, float)[n_ride:],
        model_power_w=h_r[-1].copy(), model_peak_g=h_o[-1].copy(),
        model_true_peak_g=true_peak.copy(),
        start_model_power_w=scale[0], start_model_peak_g=scale[1],
        reference_power_w=ref_r, reference_peak_g=ref_o,
        start_reference_power_w=float(start_r), start_reference_peak_g=float(start_o),
        non_dominated=nd, start_dominated=start_dominated,
        history_objective=np.stack(h_j), history_power_w=np.stack(h_r),
        history_peak_g=np.stack(h_o), steps=int(steps), learning_rate=float(learning_rate),
        smoothing=smoothing, dt_s=float(runs.dt), verified=bool(verify),
        wall_s={"tune": t_tune, "reference": time.perf_counter() - t1})
