"""Runs batched: roads padded and stacked, the vmapped kernel, :func:`batched_metrics`.

How runs of different lengths share a batch (steps, tables, one compile, devices) is
described in :mod:`ridejax.sweep`, which plans a whole sweep on these pieces.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import metrics
from ._aot import kept
from .distributed import put
from .dynamics import EXACT, Smoothing
from .equilibrium import solve_static
from .errors import InputError
from .integrate import (
    DEFAULT_DT,
    Road,
    Trajectory,
    is_concrete,
    make_road,
    simulate_run,
    steps_for,
)
from .streaming import metrics_run
from .terrain import Terrain
from .validate import physics_only
from .vehicle import Vehicle

__all__ = [
    "METRICS",
    "ride_metrics",
    "pad_terrain",
    "prepare_roads",
    "stack_roads",
    "batch_steps",
    "trace_count",
    "kernel",
    "streaming_kernel",
    "static_of",
    "batch_mesh",
    "batched_metrics",
]

METRICS = ("absorbed_power_w", "peak_g", "peak_g_30hz", "rms_g", "length_of_run_s")
"""The metrics :func:`ride_metrics` returns, with their units in the names."""


def ride_metrics(traj: Trajectory) -> dict:
    """The classic outputs of one run as scalars (pure; vmap outside).

    Returns a dict with :data:`METRICS`: ``absorbed_power_w`` (W, time-domain filter),
    ``peak_g`` (g, raw samples), ``peak_g_30hz`` (g, after the 30 Hz 4-pole Butterworth),
    ``rms_g`` (g) and ``length_of_run_s`` (s); and the run's status: ``run_ok`` (1.0 or
    0.0) and ``first_bad_time_s`` (inf when ok), from :func:`ridejax.validate.run_status`.
    """
    from .validate import run_status

    a, ok, dt = traj.driver_accel, traj.valid, traj.dt
    status = run_status(traj)
    return {
        "absorbed_power_w": metrics.absorbed_power_w(a, dt, ok),
        "peak_g": metrics.peak_g(a, ok),
        "peak_g_30hz": metrics.peak_g(a, ok, lowpass_hz=30.0, dt=dt),
        "rms_g": metrics.rms_g(a, ok),
        "length_of_run_s": traj.length_of_run,
        # Per-run status (validate.run_status): 1.0 for a sane run; else the time, s,
        # of its first bad sample, so one diverged run is named, not hidden in a batch.
        "run_ok": status.ok.astype(float),
        "first_bad_time_s": status.first_bad_time_s,
    }


# -- padding and stacking --------------------------------------------------------------


def pad_terrain(terrain: Terrain, n_points: int) -> Terrain:
    """``terrain`` extended to ``n_points`` by repeating its last elevation (level).

    Heights and slopes seen anywhere past the old end are unchanged (the profile is
    extended level there anyway).  Label and name are dropped (see the module notes).
    """
    z = np.asarray(terrain.elevation, float)
    if n_points < z.size:
        raise ValueError(f"cannot pad {z.size} points down to {n_points}")
    z = np.concatenate([z, np.full(n_points - z.size, z[-1])])
    return Terrain(z, float(terrain.spacing))


def prepare_roads(vehicle: Vehicle, terrains: Sequence[Terrain | Road]) -> list[Road]:
    """Bridged roads (eager, NumPy) for a vehicle; Roads are passed through."""
    return [t if isinstance(t, Road) else make_road(vehicle, t) for t in terrains]


def stack_roads(roads: Sequence[Road], *, n_wheels: int | None = None,
                n_ground: int | None = None) -> Road:
    """One Road whose leaves have a leading batch axis: tables padded, lengths kept.

    Args:
        roads: the roads (each from :func:`ridejax.integrate.make_road`).
        n_wheels, n_ground: pad the bridged and raw tables to at least these many points
            (default: the longest in ``roads``); give them to keep shapes fixed across
            calls.

    Returns:
        A :class:`~ridejax.integrate.Road` with ``wheels.elevation`` of shape
        ``(B, n_wheels)``, ``ground.elevation`` ``(B, n_ground)``, spacings and
        ``length`` ``(B,)`` (ft).
    """
    if not roads:
        raise InputError("at least one terrain", field="terrain")
    nw = max([r.wheels.n_points for r in roads] + [n_wheels or 0])
    ng = max([r.ground.n_points for r in roads] + [n_ground or 0])
    wz = np.stack([_padded(r.wheels.elevation, nw) for r in roads])
    gz = np.stack([_padded(r.ground.elevation, ng) for r in roads])
    wdx = np.array([float(r.wheels.spacing) for r in roads])
    gdx = np.array([float(r.ground.spacing) for r in roads])
    length = np.array([float(r.length) for r in roads])
    # Terrain's value checks skip non-scalar spacings, so batched leaves pass through.
    return Road(wheels=Terrain(wz, wdx), ground=Terrain(gz, gdx), length=length)


def _padded(z, n: int) -> np.ndarray:
    z = np.asarray(z, float)
    return np.concatenate([z, np.full(n - z.size, z[-1])])


def batch_steps(vehicle: Vehicle, roads: Sequence[Road | Terrain], speeds_ftps,
                dt: float = DEFAULT_DT) -> int:
    """The static ``n_steps`` that covers every run of the batch (the longest), eager."""
    speeds = np.atleast_1d(np.asarray(speeds_ftps, float))
    if speeds.size == 0 or not np.all(np.isfinite(speeds) & (speeds > 0)):
        raise InputError("positive speeds", field="speeds", value=speeds.tolist())
    longest = max(roads, key=lambda r: float(r.length))
    return steps_for(vehicle, longest, float(speeds.min()), dt)


# -- the compiled kernel ---------------------------------------------------------------

_TRACES = [0]


def trace_count() -> int:
    """How many times the batched kernel has been traced (compiled) in this process."""
    return _TRACES[0]


def _one_run(vehicle, road, speed, dt, n_steps, smoothing, metric_fn, static):
    if metric_fn is ride_metrics:
        # The same numbers, accumulated in the time loop: no stored signal, 1.6x faster
        # batched (ridejax.streaming), and every dof checked.  n_steps may be a runtime
        # value here (one kernel for every run length).
        return metrics_run(vehicle, road, speed, dt, n_steps, smoothing, static=static)
    traj = simulate_run(vehicle, road, speed, dt, n_steps, smoothing, "driver",
                        static=static)
    return metric_fn(traj)


@eqx.filter_jit
def kernel(vehicle, roads, speeds, dt, n_steps, smoothing, metric_fn, static):
    _TRACES[0] += 1  # runs at trace time only
    run = lambda r, v: _one_run(vehicle, r, v, dt, n_steps, smoothing, metric_fn,  # noqa: E731
                                static)
    return jax.vmap(run)(roads, speeds)


@kept
def streaming_kernel(vehicle, roads, speeds, n_steps, dt, smoothing, static, mesh):
    """The default metrics, each group of runs taking its own step count.

    ``roads`` and ``speeds`` have the call's ``B`` runs, laid over ``mesh``'s axis
    ``"batch"`` (``B / D`` a device); ``n_steps`` is ``(D G,)`` int32, laid the same way,
    so each device holds ``G`` step counts: device ``d`` steps its runs as ``G`` groups
    of ``B / (D G)`` consecutive runs, one group after the other, group ``g`` taking
    ``n_steps[d G + g]`` steps, in a time loop of its own (``jax.shard_map``: no device
    waits for another's loop, nothing is exchanged), so a call can hold runs of
    different lengths, and a device can take several short groups while another takes
    one long one.  One trace per shape; the step counts are data.
    """
    _TRACES[0] += 1  # runs at trace time only
    arrays, rest = eqx.partition(vehicle, eqx.is_array)

    def local(arrays, roads, speeds, n, static):
        veh = eqx.combine(arrays, rest)

        def group(r, v, k):
            run = lambda r_, v_: metrics_run(veh, r_, v_, dt, k, smoothing,  # noqa: E731
                                             static=static)
            return jax.vmap(run)(r, v)

        g = n.shape[0]
        if g == 1:
            return group(roads, speeds, n[0])
        split = lambda x: x.reshape((g, x.shape[0] // g) + x.shape[1:])  # noqa: E731
        out = jax.lax.map(lambda a: group(*a), (jax.tree.map(split, roads), split(speeds), n))
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)

    runs, shared = jax.sharding.PartitionSpec("batch"), jax.sharding.PartitionSpec()
    # check_vma off: the loop carry starts replicated and becomes per-device after the
    # first step (every value here is per-device anyway: no collective is implied).
    return jax.shard_map(local, mesh=mesh, in_specs=(shared, runs, runs, runs, shared),
                         out_specs=runs, check_vma=False)(arrays, roads, speeds, n_steps,
                                                          static)


def static_of(vehicle, smoothing, repl):
    """The shared static solve, replicated, for a concrete vehicle; None under a trace
    (the kernel then solves it, and its gradient flows).

    Solved on the vehicle as given, not on its copy replicated over the mesh: a sharded
    input makes another program, while this one is the validation's, already compiled."""
    if not is_concrete(vehicle):
        return None
    static = solve_static(vehicle, smoothing)
    if any(isinstance(x, jax.core.Tracer) for x in static):  # inside a caller's trace
        return jax.device_put(static, repl)
    return put(tuple(np.asarray(x) for x in static), repl)


def batch_mesh(devices=None) -> jax.sharding.Mesh:
    devs = list(jax.devices() if devices is None else devices)
    return jax.sharding.Mesh(np.array(devs), ("batch",))


def batched_metrics(
    vehicle: Vehicle,
    roads: Road,
    speeds_ftps,
    *,
    n_steps: int,
    dt: float = DEFAULT_DT,
    smoothing: Smoothing = EXACT,
    metric_fn: Callable[[Trajectory], dict] = ride_metrics,
    devices=None,
) -> dict:
    """Metrics of a flat batch of runs in one compiled call, sharded over the devices.

    Args:
        vehicle: the vehicle (shared by the batch; its values are traced, so changing
            them does not recompile).
        roads: a stacked Road (:func:`stack_roads`), leading axis ``B``.
        speeds_ftps: ``(B,)`` speeds, ft/s.
        n_steps: steps per run, at least every run's own (:func:`batch_steps`): a Python
            int (static: one compile per value), or, with the default ``metric_fn``, an
            integer array (a runtime trip count: one compiled kernel for every value;
            every run of the batch takes that many steps, masked past its own end).
        dt: step, s (static).
        smoothing: curve smoothing (static).
        metric_fn: ``Trajectory -> dict of scalars`` (static; default
            :func:`ride_metrics`); a module-level function, so that it hashes stably.
        devices: devices to shard over (default ``jax.devices()``).  ``B`` must be a
            multiple of their number.

    Returns:
        ``{name: (B,) jax array}``.
    """
    speeds = jnp.asarray(speeds_ftps, dtype=float)
    b = speeds.shape[0]
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    if b % n_dev:
        raise ValueError(f"batch of {b} is not a multiple of the {n_dev} devices")
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    repl = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    roads = jax.device_put(roads, shard)
    speeds = jax.device_put(speeds, shard)
    # Labels (name, card options) are static fields: stripped, vehicles that differ
    # only in them share the compiled kernel.
    static = static_of(physics_only(vehicle), smoothing, repl)
    vehicle = jax.tree.map(lambda x: jax.device_put(x, repl) if eqx.is_array(x) else x,
                           physics_only(vehicle))
    if metric_fn is ride_metrics and not isinstance(n_steps, int | np.integer):
        steps = jax.device_put(jnp.broadcast_to(jnp.asarray(n_steps, jnp.int32), (n_dev,)),
                               shard)
        return streaming_kernel(vehicle, roads, speeds, steps, float(dt), smoothing, static,
                                mesh)
    return kernel(vehicle, roads, speeds, float(dt), int(n_steps), smoothing, metric_fn,
                   static)
