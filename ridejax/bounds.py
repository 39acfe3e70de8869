"""The bounds of a tuning: boxes, ordered knot chains, static limits; their projection.

:class:`Bounds` (built by :func:`default_bounds`): a box per design variable, knots that
stay ordered with a minimum gap (:class:`Chain`), forces that stay monotone, and
nonlinear limits on the static state (:class:`StaticLimits`).  :meth:`Bounds.project` is
the exact Euclidean projection onto the box-and-chain constraints (pool-adjacent
violators per chain, then a repair sweep); :func:`start_design` is where every tuning
starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .design import DesignSpace
from .dynamics import EXACT, JaxOps, suspension_deflections
from .equilibrium import static_equilibrium
from .errors import InputError
from .units import INCH
from .vehicle import Vehicle

DEFAULT_MIN_GAP_IN = 0.1
"""Default minimum gap between adjacent knots: 0.1 in (deflection) or 0.1 in/s (rate)."""

DEFAULT_BOX = 10.0
"""Default box: each variable within this many typical changes of its initial value."""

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


def start_design(vehicle: Vehicle, space: DesignSpace, bounds: Bounds | None, *,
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
