"""Fixed-step RK4 integration of a run with ``jax.lax.scan``.

A run (TR 12413 BVRIDE, and the reading notes' run-length convention): the vehicle
starts at rest in static equilibrium on the level ground before the profile, with its
front wheel ``LEAD_FT = 2`` ft before the first profile point, and drives at constant
speed until its rear wheel is 2 ft past the last point:

    T = (profile length + wheelbase + 2 * LEAD_FT) / speed.

Duration across a batch: the step ``dt`` is fixed and the number of steps ``n_steps``
is static; samples after a run's own ``T`` are marked invalid (``Trajectory.valid``)
and every metric ignores them, so a run padded to a longer batch gives the same
metrics as the run alone.  Samples are at ``t_k = k dt``, one per step: the default
``dt = 1 ms`` samples at 1 kHz (peak g of a jounce-stop impact is converged there; a
100 Hz record reads it ~20 % low).

At constant speed the profile under each wheel is a known function of time: each step
looks it up at its midpoint and end (one gather of a ``(z, dz)`` segment-table row per
wheel and time; the end is the next step's start, carried).

Performance (see ``studies/benchmarks.md`` and :mod:`ridejax.bench`; every choice
measured A/B, none changes a value beyond float64 rounding): the state is a tuple of
per-dof scalars, so under ``vmap`` every update is a contiguous (B,) vector; the
forces, the pitch sines and each stage's state are grouped behind fusion barriers
(:meth:`ridejax.dynamics.JaxOps.group`), without which XLA recomputes each spring and
damper once per consumer; the curves' segment slopes and knots are unpacked once,
outside the loop; the road lookups sit inside the loop, which was faster under ``vmap``
than streaming precomputed ``(n, B, N)`` input arrays and keeps memory O(B) per step.
On CPU, most of the remaining time per step is XLA dispatching ~30 kernels; with
``XLA_FLAGS=--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=
1000000000`` XLA compiles the whole time loop into one kernel (1.6x batched, ~10x a
single run).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ._aot import kept
from .curves import PiecewiseLinear, as_prepared
from .dynamics import (
    EXACT,
    JaxOps,
    RoadInput,
    Smoothing,
    StaticReference,
    WheelArrays,
    forces_given_trig,
    masses,
    n_dof,
    pitch_trig,
    point_acceleration_given_trig,
    unstack,
    wheel_arrays,
)
from .equilibrium import solve_static, static_equilibrium
from .errors import InputError
from .terrain import Terrain
from .vehicle import Vehicle, physics_only

__all__ = ["LEAD_FT", "DEFAULT_DT", "Road", "Trajectory", "make_road", "run_length",
           "steps_for", "simulate"]

LEAD_FT = 2.0
"""Level lead-in before the first profile point and run-out past the last, ft."""

VALID_TOL_S = 1e-9
"""A sample at ``t_k <= length_of_run + VALID_TOL_S`` (s) is inside the run."""

DEFAULT_DT = 1.0e-3
"""Default step, s: halving it moves the Appendix I metrics by well under 0.1 %."""


class Road(eqx.Module):
    """The ground a vehicle drives over: the profile under the wheels and the raw one.

    Attributes:
        wheels: the profile after tire bridging with the vehicle's tire diameter
            (what the tires see).
        ground: the raw profile (what a sprocket or bumper point hits).
        length: the profile's own length, ft, which sets the run length.  Kept apart
            from the tables so that a road padded (level) to a batch's longest table
            keeps its own run length.
    """

    wheels: Terrain
    ground: Terrain
    length: Float[Array, ""]

    def __init__(self, wheels: Terrain, ground: Terrain, length=None):
        self.wheels = wheels
        self.ground = ground
        self.length = jnp.asarray(ground.length if length is None else length, dtype=float)


def make_road(vehicle: Vehicle, terrain: Terrain) -> Road:
    """Bridge ``terrain`` with the vehicle's tire diameter (eager; NumPy preprocessing)."""
    from .terrain import bridge

    try:
        diameter = float(vehicle.tire_diameter)
    except Exception:
        raise InputError(
            "a concrete tire diameter (build the Road with make_road outside jit/vmap)",
            field="DIAM",
        ) from None
    return Road(wheels=bridge(terrain, diameter), ground=terrain, length=terrain.length)


class Trajectory(eqx.Module):
    """Time histories of one run (the report's Table 1 record, and more).

    Attributes:
        ts: ``(n,)`` sample times, s.
        q: ``(n, ndof)`` positions: CG height (ft), pitch (rad), wheel heights (ft),
            tandem pitches (rad).  See :mod:`ridejax.dynamics`.  ``q, v, a, road`` are
            None when the run was made with ``save="driver"``.
        v: ``(n, ndof)`` velocities (ft/s, rad/s).
        a: ``(n, ndof)`` accelerations (ft/s^2, rad/s^2).
        road: ``(n, N)`` profile height under each wheel (bridged), ft.
        driver_accel: ``(n,)`` vertical acceleration at the driver's station, ft/s^2.
        valid: ``(n,)`` True for samples inside the run (``ts <= length_of_run``).
        length_of_run: the run's duration ``T``, s.
        speed: speed, ft/s.
        static_residual: largest generalized force left by the static solve, lb.
        dt: sample interval, s.  Static.
    """

    ts: Float[Array, " n"]
    q: Float[Array, "n ndof"] | None
    v: Float[Array, "n ndof"] | None
    a: Float[Array, "n ndof"] | None
    road: Float[Array, "n N"] | None
    driver_accel: Float[Array, " n"]
    valid: Bool[Array, " n"]
    length_of_run: Float[Array, ""]
    speed: Float[Array, ""]
    static_residual: Float[Array, ""]
    dt: float = eqx.field(static=True)


def run_length(vehicle: Vehicle, terrain: Terrain | Road, speed) -> Array:
    """Duration of a run, s: ``(profile length + wheelbase + 4 ft) / speed``."""
    return (terrain.length + vehicle.wheelbase + 2.0 * LEAD_FT) / speed


def _jitted_forces(pveh, ref, ops, arrays):
    """:func:`~ridejax.dynamics.forces_given_trig` of this vehicle as ``f(q, v, road, trig)``,
    behind one ``jax.jit``.

    An RK4 step evaluates the forces four times; a jitted function is traced once for
    the four (and, under ``vmap``, batched once) where the plain one is traced four
    times: the batched kernel's trace 0.47 -> 0.38 s.  XLA inlines the call, so the
    compiled step is the same.
    """
    return jax.jit(lambda q, v, r, trig: forces_given_trig(q, v, r, pveh, ref, ops, trig,
                                                           arrays))


def run_seconds(vehicle: Vehicle, terrain: Terrain | Road, speed) -> float:
    """:func:`run_length` of concrete values as a host float, s (eager checks and step
    counts): the same IEEE operations in the same order, without the eager jax
    operations, which compile a program each in a new process (~25 ms apiece)."""
    num = np.float64(float(terrain.length) + float(vehicle.wheelbase) + 2.0 * LEAD_FT)
    with np.errstate(divide="ignore", invalid="ignore"):  # speed 0: inf, as run_length
        return float(num / np.float64(float(speed)))


def steps_for(vehicle: Vehicle, terrain: Terrain | Road, speed, dt: float = DEFAULT_DT) -> int:
    """Number of samples that cover a run (eager): ``floor(T / dt) + 1``."""
    t = run_seconds(vehicle, terrain, speed)
    return int(math.floor(t / dt + 1e-9)) + 1


class _Profile(eqx.Module):
    """A profile as a segment table for interpolation by one gather per lookup.

    ``table[j] = (z[j], z[j + 1] - z[j])``: looking up a distance reads one row (two
    adjacent numbers) instead of two separate elements.  Gives exactly
    :func:`ridejax.terrain.profile_at`'s heights and slopes (same arithmetic).
    """

    table: Float[Array, "n1 2"]
    spacing: Float[Array, ""]
    n_points: int = eqx.field(static=True)

    def __init__(self, terrain: Terrain):
        z = terrain.elevation
        self.table = jnp.stack([z[:-1], z[1:] - z[:-1]], axis=-1)
        self.spacing = jnp.asarray(terrain.spacing, dtype=float)
        self.n_points = int(z.shape[-1])

    def at(self, s):
        u = s / self.spacing
        i = jnp.clip(jnp.floor(u), 0, self.n_points - 2).astype(jnp.int32)
        frac = jnp.clip(u - i, 0.0, 1.0)
        row = self.table[i]
        inside = (u >= 0.0) & (u <= self.n_points - 1)
        return row[..., 0] + frac * row[..., 1], jnp.where(inside, row[..., 1] / self.spacing, 0.0)


def _road_at(vehicle: Vehicle, wheels: _Profile, ground: _Profile | None, speed, half_steps,
             dt: float, zeros, x=None) -> RoadInput:
    """The ground under each wheel at time ``t = half_steps * dt / 2`` (a scalar).

    Heights ``(N,)`` ft and their rates ft/s, and the sprocket's raw-profile height
    (``zeros`` when there is no sprocket: it is then never read).  ``x``: the wheels'
    positions ``(N,)`` ft when the caller has them stacked (default: the vehicle's).
    """
    x = vehicle.wheel_x if x is None else x
    x_front = jnp.max(x)
    t = half_steps * (0.5 * dt)
    front = -LEAD_FT + speed * t
    h, slope = wheels.at(front - (x_front - x))
    if ground is not None:
        hs, _ = ground.at(front - (x_front - vehicle.sprocket.x))
    else:
        hs = zeros
    return RoadInput(h, slope * speed, hs)


def simulate(
    vehicle: Vehicle,
    road: Road | Terrain,
    speed,
    *,
    dt: float = DEFAULT_DT,
    n_steps: int | None = None,
    smoothing: Smoothing = EXACT,
    checkpoint: bool | int | str = True,
    save: str = "all",
    unroll: int = 1,
) -> Trajectory:
    """Simulate one run at constant speed.  Pure; jit/vmap/grad compose.

    Args:
        vehicle: the vehicle.
        road: a :class:`Road` (from :func:`make_road`), or a raw :class:`Terrain`
            (bridged here, eagerly; pass a Road under jit or vmap).
        speed: speed, ft/s (``speed_mph * ridejax.units.MPH``).
        dt: step and sample interval, s (static).
        n_steps: number of samples (static).  Default: just enough for this run
            (:func:`steps_for`, needs concrete values); give the batch's maximum when
            batching runs of different lengths.
        smoothing: :data:`~ridejax.dynamics.EXACT` (default) or a
            :class:`~ridejax.dynamics.Smoothing` for differentiable curves.
        checkpoint: rematerialise each step in reverse mode, so gradient memory grows
            only with the saved outputs, not with the step's intermediates (True); False
            stores every intermediate; an int ``K`` keeps the carry every ``K`` steps
            (:func:`run_block`); ``"adjoint"`` uses the hand-written discrete adjoint
            of the RK4 step (:mod:`ridejax.adjoint`: the same gradient to rounding,
            with respect to the suspension spring and damper curves and what reaches
            the run through the initial state only; vehicles with tandems, a sprocket
            or a hitch fall back to True).
        save: ``"all"`` keeps every time history; ``"driver"`` keeps only the driver's
            acceleration (what the ride metrics need), leaving ``q, v, a, road`` as
            None: the memory- and bandwidth-lean mode for large batches.  Static.
        unroll: ``lax.scan`` unroll factor (static; a speed knob, no effect on results).

    Returns:
        The :class:`Trajectory`.
    """
    if save not in ("all", "driver"):
        raise ValueError(f"save must be 'all' or 'driver', not {save!r}")
    if is_concrete((vehicle, road, speed)):
        return _simulate_eager(vehicle, road, speed, dt, n_steps, smoothing, save)
    return simulate_run(vehicle, road, speed, dt, n_steps, smoothing, save, checkpoint,
                        unroll)


def simulate_run(vehicle, road, speed, dt, n_steps, smoothing, save="all", checkpoint=False,
                 unroll=1, static=None) -> Trajectory:
    """:func:`simulate` under a trace, with the static solve's ``(q, residual)`` given as
    data when the caller has it (:func:`ridejax.equilibrium.solve_static`; no gradient
    flows through it).  For the package's kernels (sweeps)."""
    run = setup_run(vehicle, road, speed, dt, smoothing, n_steps, static=static)
    if checkpoint == "adjoint":
        from .adjoint import adjoint_samples, supported

        if supported(vehicle):
            return _trajectory(run, adjoint_samples(run, run.n_steps, save), run.n_steps, dt,
                               save)
        checkpoint = True
    _, _, out = run_block(run, run.carry, 0, run.n_steps, save, checkpoint=checkpoint,
                          unroll=unroll)
    return _trajectory(run, out, run.n_steps, dt, save)


def _trajectory(run: _Run, out, n: int, dt: float, save: str) -> Trajectory:
    if save == "driver":
        q = v = acc = road_h = None
        driver = out
    else:
        q, v, acc, driver, road_h = out
    ts = jnp.arange(n) * dt
    return Trajectory(
        ts=ts,
        q=q,
        v=v,
        a=acc,
        road=road_h,
        driver_accel=driver,
        valid=ts <= run.length_of_run + VALID_TOL_S,
        length_of_run=run.length_of_run,
        speed=run.speed,
        static_residual=run.static_residual,
        dt=float(dt),
    )


def _sample_out(sample, save: str):
    q, v, a0, driver, r0 = sample
    if save == "driver":
        return driver
    return (jnp.stack(q), jnp.stack(v), jnp.stack(a0), driver, r0.height)


def run_block(run: _Run, carry, k0, n: int, save: str = "all", *, fold=None, state=None,
              checkpoint: bool | int = False, unroll: int = 1):
    """``n`` steps (static) of ``run`` from step ``k0`` (may be traced), stored.

    The loop every stored-signal path shares (:func:`simulate`, the eager block path,
    :func:`ridejax.run.ride`).  ``fold(state, k, sample) -> state`` accumulates over the
    samples (the ride metrics), starting from ``state``.  ``checkpoint``: False (reverse
    mode stores every step's intermediates), True (each step rematerialised), or an int
    ``K > 1`` (only the carry every ``K`` steps is kept; reverse mode recomputes a
    block of ``K`` steps at a time and keeps its intermediates while it differentiates
    it: memory ~ ``n / K`` carries + ``K`` steps' intermediates).

    Returns:
        ``(carry, state, samples)``: samples as ``save`` keeps them, leading axis ``n``.
    """

    def body(c, j):
        sim, st = c
        k = k0 + j
        sim, sample = run.step(sim, k)
        if fold is not None:
            st = fold(st, k, sample)
        return (sim, st), _sample_out(sample, save)

    # The wheel-arrays step keeps the state as (ndof,) arrays; a carry handed over as
    # per-dof scalars (a run's start, shared with the per-dof kernels) is stacked here,
    # outside the loop, and handed back in the form it came in.
    per_dof_in = run.ops is not None and run.ops.wheel_arrays and isinstance(carry[0], tuple)
    if per_dof_in:
        carry = (jnp.stack(carry[0]), jnp.stack(carry[1]), carry[2])
    carry, state, out = _blocks(body, carry, state, n, checkpoint, unroll)
    if per_dof_in:
        carry = (unstack(carry[0]), unstack(carry[1]), carry[2])
    return carry, state, out


def _blocks(body, carry, state, n: int, checkpoint, unroll: int):
    """:func:`run_block`'s loop: ``n`` steps of ``body``, checkpointed as it says."""
    every = int(checkpoint) if checkpoint is not True and checkpoint is not False else 0
    if every > 1 and n >= 2 * every:
        n_blocks, tail = divmod(n, every)

        @jax.checkpoint
        def block(c, b):
            return jax.lax.scan(body, c, b * every + jnp.arange(every), unroll=unroll)

        c, out = jax.lax.scan(block, (carry, state), jnp.arange(n_blocks))
        out = jax.tree.map(lambda x: x.reshape((n_blocks * every,) + x.shape[2:]), out)
        if tail:
            c, rest = jax.lax.scan(body, c, n_blocks * every + jnp.arange(tail))
            out = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), out, rest)
        carry, state = c
        return carry, state, out
    body = jax.checkpoint(body) if checkpoint else body
    (carry, state), out = jax.lax.scan(body, (carry, state), jnp.arange(n), unroll=unroll)
    return carry, state, out


TABLE_BUCKET = 512
"""Eager runs pad their profile tables to a multiple of this many points (level, so no
height changes), so that courses of similar size share one compiled kernel: the
bridged table's length depends on the profile, not only on its point count."""


def bucketed_road(road: Road) -> Road:
    """``road`` with both tables extended level to a multiple of :data:`TABLE_BUCKET`.

    Past its last point a profile is level anyway (``_Profile.at``: the last height, no
    slope), so every height and slope a run sees is unchanged; ``length`` is kept.
    """

    def pad(t: Terrain) -> Terrain:
        z = np.asarray(t.elevation, float)
        n = -(-z.size // TABLE_BUCKET) * TABLE_BUCKET
        return Terrain(np.concatenate([z, np.full(n - z.size, z[-1])]), float(t.spacing))

    return Road(wheels=pad(road.wheels), ground=pad(road.ground), length=road.length)


def is_concrete(tree) -> bool:
    """True when no leaf is being traced (an eager call, not under jit/vmap/grad)."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(tree))


BLOCK_STEPS = 4096
"""Steps per call of the eager block kernel (:func:`_simulate_eager`)."""


@kept(once=True)
def _start(vehicle: Vehicle, road: Road, speed, dt: float, smoothing: Smoothing, static):
    run = setup_run(vehicle, road, speed, dt, smoothing, None, size=False, static=static)
    return run.carry, run.static


@kept
def _block(vehicle: Vehicle, arrays: WheelArrays, road: Road, speed, static, carry, k0,
           dt: float, smoothing: Smoothing, save: str):
    # ``arrays``: the vehicle's wheels stacked on the host (the program reads no wheel's
    # own leaves: it does not grow with the wheel count).
    run = setup_run(vehicle, road, speed, dt, smoothing, None, size=False, static=static,
                    layout="wheel_arrays", arrays=arrays)
    carry, _, out = run_block(run, carry, k0, BLOCK_STEPS, save)
    return carry, out


def _simulate_eager(vehicle, road, speed, dt, n_steps, smoothing, save) -> Trajectory:
    """:func:`simulate` called eagerly: the same steps, by blocks of :data:`BLOCK_STEPS`.

    The step count is a runtime value of a kernel compiled once per vehicle structure,
    table size, ``dt``, smoothing and ``save``: a second call at another speed, or on
    another profile with as many points, compiles nothing.  The carry passes from block
    to block unchanged, so the samples are those of one scan (to rounding: XLA may fuse
    a block differently from a whole loop).
    """
    if isinstance(road, Terrain):
        road = make_road(vehicle, road)
    veh = physics_only(vehicle)
    speed = jnp.asarray(speed, dtype=float)
    n = steps_for(vehicle, road, speed, dt) if n_steps is None else int(n_steps)
    road = bucketed_road(road)
    carry, static = _start(veh, road, speed, float(dt), smoothing, solve_static(veh, smoothing))
    arrays = wheel_arrays(veh)
    parts = []
    for b in range(math.ceil(n / BLOCK_STEPS)):
        carry, out = _block(veh, arrays, road, speed, static, carry,
                            jnp.asarray(b * BLOCK_STEPS, jnp.int32), float(dt), smoothing,
                            save)
        parts.append(out)
    # Assembled in NumPy and handed over (no program compiled for each length).
    out = jax.tree.map(lambda *xs: jax.device_put(np.concatenate([np.asarray(x) for x in xs])[:n]),
                       *parts)
    ts = np.arange(n) * dt
    length = run_seconds(vehicle, road, speed)
    q = v = acc = road_h = None
    if save == "driver":
        driver = out
    else:
        q, v, acc, driver, road_h = out
    return Trajectory(ts=jax.device_put(ts), q=q, v=v, a=acc, road=road_h,
                      driver_accel=driver, valid=jax.device_put(ts <= length + VALID_TOL_S),
                      length_of_run=jax.device_put(np.float64(length)), speed=speed,
                      static_residual=static[1], dt=float(dt))


class _Run(NamedTuple):
    """A run made ready for the time loop (see :func:`setup_run`)."""

    carry: tuple
    step: Callable
    n_steps: int | None
    length_of_run: Array
    speed: Array
    static_residual: Array
    static: tuple  # (q_static, residual) of the static solve
    pveh: object = None  # the vehicle with its curves prepared (curves._prepared)
    make_step: Callable | None = None  # make_step(pveh, stages=False) -> step
    inv_m: Array | None = None
    ops: JaxOps | None = None
    dt: float | None = None

    @staticmethod
    def stored(sample, save: str):
        """A sample of :attr:`step` as the time loops store it under ``save`` (what
        :func:`run_block` returns per step; :mod:`ridejax.adjoint` stores the same)."""
        return _sample_out(sample, save)


def setup_run(vehicle: Vehicle, road: Road | Terrain, speed, dt: float, smoothing: Smoothing,
              n_steps: int | None, *, size: bool = True, static=None,
              layout: str = "per_dof", arrays: WheelArrays | None = None) -> _Run:
    """The initial carry and the RK4 step of one run, shared by every time loop.

    ``step(carry, k)`` advances from ``t_k = k dt`` to ``t_{k+1}`` and returns the new
    carry and the sample at ``t_k``: ``(q, v, a, driver, road)``, where ``q, v, a`` are
    tuples of per-dof scalars, ``driver`` the driver's vertical acceleration (ft/s^2)
    and ``road`` the :class:`~ridejax.dynamics.RoadInput` at ``t_k``.  ``k`` may be
    traced, so the loop around ``step`` may have a runtime trip count.

    ``n_steps=None`` with ``size=True`` sizes the run (needs concrete values); with
    ``size=False`` the run's ``n_steps`` stays None (the caller loops by its own
    count).  ``static=(q_static, residual)`` gives the static solve's result (from an
    earlier call of :func:`ridejax.equilibrium.static_equilibrium` with the same
    smoothing) instead of solving again.

    ``layout`` picks how the step evaluates the wheels (the same equations, equal
    to rounding): wheel by wheel (``"per_dof"``: per-dof scalars, which vectorize across a
    batch of runs: the sweeps' and gradients' kernels) or over arrays of wheels
    (``"wheel_arrays"``:
    a program that does not grow with the wheel count, for kernels that run one run at
    a time and are compiled once per vehicle, where compiling is what the user waits
    for: a 12-wheel-a-side ride's block compiled in ~2.6x the jeep's time wheel by
    wheel, ~1.1x over arrays).  Over arrays the state is ``(ndof,)`` arrays too (the
    carry and samples' ``q, v, a``; :func:`run_block` takes and returns a per-dof carry
    as it came), so the RK4 arithmetic is not one operation per dof either.  ``arrays``:
    the vehicle's :func:`~ridejax.dynamics.wheel_arrays`, made on the host by an eager
    caller (the program then reads no wheel's own leaves; default: made here).
    """
    if isinstance(road, Terrain):
        road = make_road(vehicle, road)
    speed = jnp.asarray(speed, dtype=float)
    if n_steps is None and size:
        n_steps = steps_for(vehicle, road, speed, dt)
    nd = n_dof(vehicle)
    nw = vehicle.n_wheels

    if static is None:
        static = static_equilibrium(vehicle, JaxOps(smoothing))
    q_static, residual = static
    wheels = _Profile(road.wheels)
    ground = _Profile(road.ground) if vehicle.sprocket is not None else None
    ground0 = road.ground.elevation[0]
    # The static solve is on ground at 0; the run starts on the first (bridged) point.
    start = road.wheels.elevation[0]
    shift = jnp.concatenate([jnp.full(2 + nw, start), jnp.zeros(nd - 2 - nw)]).at[1].set(0.0)
    q0 = q_static + shift
    zeros = jnp.zeros(())
    ref = StaticReference(
        sprocket=(q0[0] + vehicle.sprocket.x * jnp.sin(q0[1])) if vehicle.sprocket else zeros,
        hitch=(q0[0] + vehicle.hitch.x * jnp.sin(q0[1])) if vehicle.hitch else zeros,
        ground=ground0 if vehicle.sprocket else zeros,
    )
    ops = JaxOps(smoothing, wheel_arrays=layout == "wheel_arrays")
    xd, yd = vehicle.driver_x, vehicle.driver_y
    if ops.wheel_arrays and arrays is not None:
        # Every per-wheel constant is in ``arrays``; the wheels' curves are not read.
        pveh = vehicle
    else:
        # Curve constants (segment slopes, knots as scalars) computed once, outside the loop.
        pveh = jax.tree.map(lambda c: as_prepared(c) if isinstance(c, PiecewiseLinear) else c,
                            vehicle, is_leaf=lambda c: isinstance(c, PiecewiseLinear))
        arrays = wheel_arrays(pveh) if ops.wheel_arrays else None
    inv_m = 1.0 / masses(vehicle, arrays)
    wheel_x = None if arrays is None else arrays.x

    def make_arrays_step():
        # The same RK4 step as make_step's, on (ndof,) arrays: every update is one
        # array operation whatever the wheel count (elementwise, the same arithmetic).
        forces = _jitted_forces(pveh, ref, ops, arrays)

        def accel(q, v, r, trig=None):
            trig = pitch_trig(q, pveh, ops) if trig is None else trig
            return forces(q, v, r, trig) * inv_m

        def stage(q, v):
            qv = jax.lax.optimization_barrier(jnp.concatenate([q, v]))  # JaxOps.group
            return qv[:nd], qv[nd:]

        def step(carry, k):
            q, v, r0 = carry
            rm = _road_at(vehicle, wheels, ground, speed, 2 * k + 1, dt, zeros, wheel_x)
            r1 = _road_at(vehicle, wheels, ground, speed, 2 * k + 2, dt, zeros, wheel_x)
            trig0 = pitch_trig(q, pveh, ops)
            a0 = accel(q, v, r0, trig0)
            q2, v2 = stage(q + 0.5 * dt * v, v + 0.5 * dt * a0)
            a2 = accel(q2, v2, rm)
            q3, v3 = stage(q + 0.5 * dt * v2, v + 0.5 * dt * a2)
            a3 = accel(q3, v3, rm)
            q4, v4 = stage(q + dt * v3, v + dt * a3)
            a4 = accel(q4, v4, r1)
            q_next = q + (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v_next = v + (dt / 6.0) * (a0 + 2.0 * a2 + 2.0 * a3 + a4)
            driver = point_acceleration_given_trig(*trig0[0], v[1], a0[0], a0[1], xd, yd)
            return (q_next, v_next, r1), (q, v, a0, driver, r0)

        return step

    def make_step(pveh, stages: bool = False):
        # The RK4 step over the prepared vehicle ``pveh`` (the discrete adjoint of
        # ridejax.adjoint rebuilds it from its own curve inputs).  ``stages=True``
        # also returns the stage states and the roads each stage saw.
        forces = _jitted_forces(pveh, ref, ops, arrays)

        def accel(q, v, r, trig=None):
            trig = pitch_trig(q, pveh, ops) if trig is None else trig
            return unstack(forces(q, v, r, trig) * inv_m)

        def axpy(y, x, h):
            return tuple(yi + h * xi for yi, xi in zip(y, x, strict=True))

        def stage(q, v):
            qv = ops.group(q + v)
            return qv[:nd], qv[nd:]

        def rk4_sum(y, k1, k2, k3, k4):
            return tuple(yi + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d)
                         for yi, a, b, c, d in zip(y, k1, k2, k3, k4, strict=True))

        def step(carry, k):
            # The state is a tuple of per-dof scalars (batched: per-dof (B,) vectors, batch
            # minor, so every update vectorizes across runs); measured faster than (ndof,)
            # arrays once the forces are grouped (see JaxOps.group).  The road at the end
            # of this step is the next step's start, so it rides in the carry; the midpoint
            # and end are looked up here (two gathers per wheel), which measured faster
            # under vmap than precomputed (n, B, N) input sequences, and keeps memory O(B).
            q, v, r0 = carry
            rm = _road_at(vehicle, wheels, ground, speed, 2 * k + 1, dt, zeros)
            r1 = _road_at(vehicle, wheels, ground, speed, 2 * k + 2, dt, zeros)
            trig0 = pitch_trig(q, pveh, ops)  # shared with the driver's acceleration
            a0 = accel(q, v, r0, trig0)
            q2, v2 = stage(axpy(q, v, 0.5 * dt), axpy(v, a0, 0.5 * dt))
            a2 = accel(q2, v2, rm)
            q3, v3 = stage(axpy(q, v2, 0.5 * dt), axpy(v, a2, 0.5 * dt))
            a3 = accel(q3, v3, rm)
            q4, v4 = stage(axpy(q, v3, dt), axpy(v, a3, dt))
            a4 = accel(q4, v4, r1)
            q_next, v_next = rk4_sum(q, v, v2, v3, v4), rk4_sum(v, a0, a2, a3, a4)
            driver = point_acceleration_given_trig(*trig0[0], v[1], a0[0], a0[1], xd, yd)
            if stages:
                return ((q_next, v_next, r1), (q, v, a0, driver, r0),
                        ((q, v, r0), (q2, v2, rm), (q3, v3, rm), (q4, v4, r1)))
            return (q_next, v_next, r1), (q, v, a0, driver, r0)

        return step

    r_first = _road_at(vehicle, wheels, ground, speed, 0, dt, zeros, wheel_x)
    if ops.wheel_arrays:
        step = make_arrays_step()
        carry = (q0, jnp.zeros(nd), r_first)
    else:
        step = make_step(pveh)
        carry = (tuple(q0[i] for i in range(nd)), (zeros,) * nd, r_first)
    return _Run(carry=carry, step=step, n_steps=None if n_steps is None else int(n_steps),
                length_of_run=run_length(vehicle, road, speed), speed=speed,
                static_residual=residual, static=(q_static, residual), pveh=pveh,
                make_step=make_step, inv_m=inv_m, ops=ops, dt=float(dt))
