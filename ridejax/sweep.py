"""Batched runs: one compiled call over a speed x terrain grid, padded, masked, sharded.

:func:`ridejax.integrate.simulate` is written for one run; here it is vmapped over a
flat batch of ``(road, speed)`` pairs.  How runs of different lengths share a batch:

* **Steps.**  The step ``dt`` is fixed and every run in a batch takes the same static
  ``n_steps``: the longest run's (the slowest speed over the longest terrain).  Samples
  after a run's own length are invalid (``Trajectory.valid``) and every metric ignores
  them, so each element's metrics equal the same run made alone (the tests check this
  to 1e-12 in float64, against runs of their own minimal length).
* **Tables.**  Bridged and raw tables are padded to the batch's longest by repeating
  their last elevation.  The profile is extended level past its end anyway, so the
  padding changes no height the vehicle sees; ``Road.length`` keeps each profile's true
  length, which sets its run length.  Tables may have different spacings (a leaf).
  Labels and names are dropped from the batched roads: they are static fields and would
  key the compile cache on them.
* **One compile.**  The kernel is traced once per (vehicle structure, batch shape,
  ``n_steps``, ``dt``, smoothing, metric function): changing speeds, terrain values or
  vehicle values reuses it (:func:`trace_count` counts traces; the tests use it).  A
  grid too big for memory is cut into chunks of equal size (the last padded by
  repeating its final element), so every chunk reuses the same compiled kernel.
* **Devices.**  The batch axis of each chunk is laid out over every device JAX sees
  (``jax.sharding.NamedSharding`` over a 1-D ``Mesh`` of ``jax.devices()``, axis
  ``"batch"``); the chunk size is a multiple of the device count.  One code path serves
  1 or N devices; the tests check that two forced CPU devices
  (``XLA_FLAGS=--xla_force_host_platform_device_count=2``) give the numbers of one.
  Several processes (one or more hosts): :func:`ridejax.distributed.initialize` in
  every process before anything else touches JAX; ``jax.devices()`` then lists every
  process's devices and the same code shards the batch over all of them: every process
  builds the same full chunk (each must run the same sweep with the same arguments, as
  JAX's multi-controller model requires) and places only its own slice
  (:func:`ridejax.distributed.put`), and each chunk's metrics are gathered back to every
  process (:func:`ridejax.distributed.to_host`).  ``tests/test_distributed.py`` checks that 2
  and 3 processes give the numbers of one.

Metrics per run (:func:`ride_metrics`): time-domain absorbed power (W), raw peak g,
peak g after the 30 Hz low-pass (NRMM), RMS g and the run length (s).  With the default
``metric_fn=ride_metrics`` the kernel is :func:`ridejax.streaming.simulate_metrics`: the
same metrics accumulated inside the time loop (equal to rounding, no stored signal, and
the run check covers every degree of freedom); any other ``metric_fn`` receives the
lean trajectory of ``simulate(..., save="driver")``.  The PSD-route
absorbed power is not batched: its frequency grid depends on each run's length.

The batch itself (roads, the kernel, :func:`batched_metrics`) is :mod:`ridejax.batched`;
this module plans and runs a sweep on it (chunks, groups of similar length, estimates,
progress, the grid) and also holds its public names.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import equinox as eqx
import jax
import numpy as np

from .batched import (
    METRICS,
    batch_mesh,
    batch_steps,
    batched_metrics,
    kernel,
    pad_terrain,
    prepare_roads,
    ride_metrics,
    stack_roads,
    static_of,
    streaming_kernel,
    trace_count,
)
from .distributed import put, to_host
from .dynamics import EXACT, Smoothing, n_dof
from .errors import InputError
from .integrate import (
    DEFAULT_DT,
    LEAD_FT,
    Road,
    Trajectory,
)
from .terrain import Terrain, rms_roughness_in
from .units import MPH
from .validate import physics_only
from .vehicle import Vehicle

__all__ = [
    "METRICS",
    "ride_metrics",
    "pad_terrain",
    "prepare_roads",
    "stack_roads",
    "batch_steps",
    "batched_metrics",
    "trace_count",
    "SweepResult",
    "SweepInterrupted",
    "Plan",
    "chunk_size_for",
    "grouped_chunk_size",
    "run_steps",
    "estimate",
    "Progress",
    "grid_on_plan",
    "sweep",
    "parse_speeds",
]

DEFAULT_MEMORY_MB = 1024.0
"""Default bound on one chunk's working memory, MB (see :func:`chunk_size_for`)."""

MAX_CHUNK_STEPS = 4.0e7
"""System-steps in one streaming chunk (a few seconds of work on a laptop CPU)."""


# -- sweeps over a grid ------------------------------------------------------------------


def _road_bytes(plan_roads: Road) -> int:
    """Bytes of one run's road tables in a stacked Road (both tables, float64)."""
    return 8 * (int(plan_roads.wheels.elevation.shape[-1])
                + int(plan_roads.ground.elevation.shape[-1]))


def chunk_size_for(vehicle: Vehicle, n_steps: int, n_devices: int = 1,
                   memory_mb: float = DEFAULT_MEMORY_MB, *, streaming: bool = False,
                   road_points: int = 0) -> int:
    """The most runs per chunk that keep one chunk's working arrays within ``memory_mb``.

    Stored signals (``streaming=False``: a custom ``metric_fn`` over the lean
    trajectory): per run and step the kernel holds about ``8 (6 N + 16)`` bytes (``N``
    wheels: the driver signal, its filtered copies, the masks and the step's
    temporaries; for the two-wheel jeep, about 200 B measured (the process's peak memory
    over its baseline, chunks of 32 runs of 140 000 steps) against this estimate's
    224 B).  Streaming (the default metrics, :mod:`ridejax.streaming`): nothing is kept
    per step; a run holds its road tables (``road_points`` points of 8 B, both tables,
    gathered per chunk, plus the gather's copy) and its state (a few hundred bytes), so
    ``memory_mb`` binds only for very long tables; the chunk is also cut at
    :data:`MAX_CHUNK_STEPS` system-steps so that progress and an interrupt come every
    few seconds.  The result is rounded down to a multiple of ``n_devices``, and is at
    least ``n_devices``.
    """
    budget = memory_mb * 1e6
    if streaming:
        per_run = 16.0 * road_points + 64.0 * (4 * n_dof(vehicle) + 32)
        k = int(min(MAX_CHUNK_STEPS // max(1, n_steps), budget // per_run))
    else:
        per_run = 8.0 * (6 * vehicle.n_wheels + 16) * n_steps
        k = int(budget // per_run)
    return max(n_devices, (k // n_devices) * n_devices)


SLOTS = 8
"""Groups a device may take one after the other in one call of the streaming kernel
(:class:`Plan`, default chunking): enough that a short grid is one call whose groups the
devices share out by length (the 10 x 30 surface's 15 groups of 20), few enough that a
long sweep still reports progress call by call."""

LENGTH_WASTE = 0.10
"""Executed steps may exceed the runs' own by this fraction when runs share a chunk."""

_HALF_BATCH = 16.0
"""Runs per device at which the batched kernel reaches half its peak rate: the
chunk-size choice weighs executed steps by ``1 + _HALF_BATCH / runs_per_device``.  Fitted
to the jeep's time per run-step on this 2-core AVX2 box, idle (studies/benchmarks.md,
"Lanes per device": 207 ns at 10 runs a device, 127 at 20, 114 at 32; the model gives
197, 137, 114); the older 1.6 was fitted under a load of 6-10, where the small-batch
penalty was hidden."""


def run_steps(vehicle: Vehicle, lengths_ft, speeds_ftps, dt: float) -> np.ndarray:
    """Steps of each run, ``floor(T / dt) + 1`` (:func:`ridejax.integrate.steps_for`),
    vectorized over road lengths (ft) and speeds (ft/s)."""
    t = (np.asarray(lengths_ft, float) + float(vehicle.wheelbase) + 2.0 * LEAD_FT) / \
        np.asarray(speeds_ftps, float)
    return np.floor(t / dt + 1e-9).astype(np.int64) + 1


def _executed(sorted_steps: np.ndarray, g: int) -> int:
    """Steps executed when runs sorted longest first share groups of ``g`` (a device's
    share of a chunk: each group runs its longest; the last is padded to ``g``)."""
    return int(g * sorted_steps[::g].sum())


def grouped_chunk_size(steps, n_devices: int, cap: int, *,
                       waste: float = LENGTH_WASTE) -> int:
    """Runs per chunk for runs of these step counts grouped by length (longest first).

    A chunk of ``b`` runs is ``n_devices`` groups of ``b / n_devices`` consecutive runs,
    one a device, each taking its own longest run's steps (:meth:`Plan.evaluate`).
    Among multiples of ``n_devices`` up to ``cap``, those whose executed steps stay
    within ``1 + waste`` of the useful ones, the one with the least modelled time
    (executed steps weighted by ``1 + _HALF_BATCH / runs_per_device``); ``n_devices``
    when none does.
    """
    s = np.sort(np.asarray(steps, np.int64))[::-1]
    useful = int(s.sum())
    top = max(n_devices, min(int(cap), math.ceil(s.size / n_devices) * n_devices))
    best, best_cost = n_devices, math.inf
    for b in range(n_devices, top + 1, n_devices):
        ex = _executed(s, b // n_devices)
        if ex > (1.0 + waste) * useful:
            continue
        cost = ex * (1.0 + _HALF_BATCH * n_devices / b)
        if cost < best_cost:
            best, best_cost = b, cost
    return best


class Plan:
    """A vehicle and a set of roads made ready for batched runs (eager set-up).

    Holds the bridged roads stacked to common table lengths, the chunk size and the
    kernel's static settings, so that every call of :meth:`evaluate` (a grid, then
    root-refinement iterations at other speeds) reuses one compiled kernel: same
    shapes, same statics, only values change.

    With the default metrics (streaming) the step count is a runtime value, one per
    group: each call sorts its runs by length and cuts them into groups of
    :attr:`group_size` (``chunk_size / n_devices``) runs of near-equal length; a chunk
    (one call of the kernel) holds up to :attr:`slots` groups a device, run one after
    the other, each taking its own longest run's steps in its device's own time loop,
    and the groups are dealt to the devices by length (:meth:`schedule`), so a speed
    sweep executes close to the steps its runs need (:attr:`executed_steps`,
    :attr:`useful_steps`) and no device idles while another steps a long group.  With a
    ``chunk_size`` given, :attr:`slots` is 1 (a chunk is one group a device, as asked).
    With a custom ``metric_fn`` (a stored signal, so a static length) every run takes
    ``n_steps``.

    Args:
        vehicle: the vehicle.
        terrains: raw terrains (bridged here) or Roads.
        min_speed_mph: the slowest speed any call will ask for, mph; it sets
            ``n_steps`` (the longest run) unless ``n_steps`` is given.
        dt, smoothing, metric_fn, devices: as :func:`batched_metrics`.
        n_steps: samples per run with a custom ``metric_fn`` (static); default the
            longest run's.  With the default metrics, an upper bound used for sizing.
        chunk_size: runs stepped side by side in a call (one group a device), rounded
            up to a multiple of the device count, and then the runs per call (slots 1);
            default from the runs' lengths (:func:`grouped_chunk_size`, given
            ``speeds_mph``) within ``memory_mb`` (:func:`chunk_size_for`), with up to
            :data:`SLOTS` groups a device a call (:meth:`_slots_for`).
        memory_mb: bound on one chunk's working memory, MB.
        max_batch: the largest number of runs one call will ask for; the chunk is never
            larger than this (rounded up to the device count).
        speeds_mph: the grid's speeds, mph (every road at every speed): the lengths the
            default chunk size is chosen for.
    """

    def __init__(self, vehicle: Vehicle, terrains: Sequence[Terrain | Road], *,
                 min_speed_mph: float, dt: float = DEFAULT_DT, smoothing: Smoothing = EXACT,
                 metric_fn: Callable[[Trajectory], dict] = ride_metrics,
                 n_steps: int | None = None, chunk_size: int | None = None,
                 memory_mb: float = DEFAULT_MEMORY_MB, max_batch: int | None = None,
                 devices=None, speeds_mph=None):
        self.vehicle = vehicle
        self.roads = prepare_roads(vehicle, terrains)
        self.stacked = stack_roads(self.roads)
        self.lengths_ft = np.array([float(r.length) for r in self.roads])
        self.dt, self.smoothing, self.metric_fn = float(dt), smoothing, metric_fn
        # RIDEJAX_SWEEP_PADDED=1: the pre-0.2 path (every run padded to the longest, a
        # static step count), kept as the benchmark's baseline; same numbers.
        self.runtime_steps = (metric_fn is ride_metrics
                          and os.environ.get("RIDEJAX_SWEEP_PADDED", "0") != "1")
        self.devices = devices
        self.n_devices = len(jax.devices() if devices is None else devices)
        if n_steps is None:
            n_steps = batch_steps(vehicle, self.roads, float(min_speed_mph) * MPH, dt)
        self.n_steps = int(n_steps)
        self.executed_steps = 0
        self.useful_steps = 0
        self.runs_made = 0
        explicit = chunk_size is not None
        if chunk_size is None:
            chunk_size = chunk_size_for(vehicle, self.n_steps, self.n_devices, memory_mb,
                                        streaming=metric_fn is ride_metrics,
                                        road_points=_road_bytes(self.stacked) // 8)
            if self.runtime_steps and speeds_mph is not None:
                v = np.asarray(speeds_mph, float) * MPH
                steps = run_steps(vehicle, np.repeat(self.lengths_ft, v.size),
                                  np.tile(v, len(self.roads)), self.dt)
                chunk_size = grouped_chunk_size(steps, self.n_devices, chunk_size)
            elif max_batch is not None and max_batch > chunk_size:
                # As few chunks as the bound allows, of equal size: 300 runs under a
                # bound of 285 are two chunks of 150, not 285 + 15 padded to 285.
                n_chunks = math.ceil(max_batch / chunk_size)
                chunk_size = math.ceil(max_batch / n_chunks)
        if max_batch is not None:
            chunk_size = min(int(chunk_size), int(max_batch))
        self.chunk_size = int(math.ceil(max(1, int(chunk_size)) / self.n_devices)
                              * self.n_devices)
        self.group_size = self.chunk_size // self.n_devices
        self.slots = (1 if explicit or not self.runtime_steps else
                      self._slots_for(max_batch, memory_mb, speeds_mph))
        # Placed once: the vehicle replicated on every device, the tables on the host
        # (each chunk gathers its rows there and sends them sharded in one transfer).
        mesh = batch_mesh(devices)
        self._shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
        self._repl = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        self._vehicle = jax.tree.map(lambda x: jax.device_put(x, self._repl)
                                     if eqx.is_array(x) else x, physics_only(vehicle))
        self._host = jax.tree.map(np.asarray, self.stacked)

    def _slots_for(self, max_batch, memory_mb: float, speeds_mph) -> int:
        """Groups a device takes per call (:data:`SLOTS` at most): no more than
        ``max_batch`` runs ask for, the call's road tables within ``memory_mb`` (with
        their gathered copy), and the first call of the grid (its longest groups)
        within :data:`MAX_CHUNK_STEPS` system-steps (every run at ``n_steps`` if no
        grid is given)."""
        c = self.chunk_size
        g = SLOTS
        if max_batch is not None:
            g = min(g, math.ceil(int(max_batch) / c))
        g = min(g, int(memory_mb * 1e6 // max(1, 2 * c * _road_bytes(self.stacked))))
        if speeds_mph is not None:
            v = np.asarray(speeds_mph, float) * MPH
            steps = np.sort(run_steps(self.vehicle, np.repeat(self.lengths_ft, v.size),
                                      np.tile(v, len(self.roads)), self.dt))[::-1]
            heads = steps[::self.group_size]  # each group's longest, longest first
            while g > 1 and self.group_size * heads[:g * self.n_devices].sum() > MAX_CHUNK_STEPS:
                g -= 1
        else:
            g = min(g, int(MAX_CHUNK_STEPS // max(1, c * self.n_steps)))
        return max(1, g)

    @property
    def runs_per_call(self) -> int:
        """Runs one call of the kernel holds: ``slots`` groups a device."""
        return self.chunk_size * self.slots

    @functools.cached_property
    def _static(self):
        # Solved when first needed rather than here, so that a plan can be made (and its
        # kernel compiled, :meth:`precompile`) while the vehicle is still being checked.
        return static_of(physics_only(self.vehicle), self.smoothing, self._repl)

    def precompile(self, lowered=None) -> bool:
        """Compile the kernel that :meth:`evaluate` will call, without running it.

        Needs no static solve (its result enters the kernel as data: only its shape is
        used here), so a caller may run this in a background thread while the vehicle
        is checked (:mod:`ridejax._ahead`); the first chunk then finds the kernel
        compiled.  Only for the default metrics with the cache folder set; False where
        nothing was compiled.  ``lowered``: called once the kernel is traced and lowered
        (before XLA compiles it).
        """
        if not self.runtime_steps:
            return False

        def spec(shape, dtype, sharding):
            return jax.ShapeDtypeStruct(shape, np.dtype(dtype), sharding=sharding)

        c = self.runs_per_call
        roads = jax.tree.map(lambda x: spec((c, *x.shape[1:]), x.dtype, self._shard),
                             self._host)
        speeds = spec((c,), np.float64, self._shard)
        steps = spec((self.n_devices * self.slots,), np.int32, self._shard)
        static = (spec((n_dof(self.vehicle),), np.float64, self._repl),
                  spec((), np.float64, self._repl))
        return streaming_kernel.precompile(self._vehicle, roads, speeds, steps, self.dt,
                                           self.smoothing, static, self._shard.mesh,
                                           lowered=lowered)

    def _chunk(self, sel, speeds_ftps, n):
        """One chunk's metrics: rows ``sel`` of the tables at ``speeds_ftps``; ``n``:
        ``(n_devices * slots,)`` steps, one per group, device by device."""
        roads = put(jax.tree.map(lambda x: x[sel], self._host), self._shard)
        speeds = put(np.asarray(speeds_ftps, float), self._shard)
        if self.runtime_steps:
            steps = put(np.asarray(n, np.int32), self._shard)
            return streaming_kernel(self._vehicle, roads, speeds, steps, self.dt,
                                     self.smoothing, self._static, self._shard.mesh)
        return kernel(self._vehicle, roads, speeds, self.dt, int(np.max(n)), self.smoothing,
                       self.metric_fn, self._static)

    def n_chunks(self, n_runs: int) -> int:
        """Calls of the kernel for ``n_runs`` runs."""
        if not self.runtime_steps:
            return math.ceil(n_runs / self.chunk_size)
        groups = math.ceil(n_runs / self.group_size)
        return math.ceil(groups / (self.n_devices * self.slots))

    def schedule(self, terrain_index, speeds_ftps) -> tuple[np.ndarray, np.ndarray]:
        """Where each run is made, and each group's step count.

        With the default metrics the runs, longest first, are cut into groups of
        :attr:`group_size`, each taking its longest run's steps; a call takes the next
        ``n_devices * slots`` groups and deals them longest first to the device with
        the fewest steps so far that has a slot free (so a device may take several
        short groups while another takes one long one).  Otherwise every run takes
        ``n_steps``, in the given order.

        Returns:
            ``(layout, group_steps)``: ``(chunks, n_devices, slots, group_size)`` run
            indices (-1: no run) and ``(chunks, n_devices, slots)`` steps (0 for a
            group with no run).
        """
        ti = np.asarray(terrain_index, dtype=int).ravel()
        v = np.asarray(speeds_ftps, dtype=float).ravel()
        n, d, slots, gs = ti.size, self.n_devices, self.slots, self.group_size
        k = self.n_chunks(n)
        if not self.runtime_steps:
            pos = np.arange(k * self.chunk_size)
            return (np.where(pos < n, pos, -1).reshape(k, d, 1, gs),
                    np.full((k, d, 1), self.n_steps, dtype=np.int64))
        steps = run_steps(self.vehicle, self.lengths_ft[ti], v, self.dt)
        order = np.argsort(-steps, kind="stable")
        n_groups = math.ceil(n / gs)
        groups = np.concatenate([order, np.full(n_groups * gs - n, -1)]).reshape(n_groups, gs)
        heads = steps[order[::gs]]
        layout = np.full((k, d, slots, gs), -1, dtype=np.int64)
        group_steps = np.zeros((k, d, slots), dtype=np.int64)
        per_call = d * slots
        for c in range(k):
            load = np.zeros(d)
            used = np.zeros(d, dtype=int)
            for j in range(c * per_call, min((c + 1) * per_call, n_groups)):
                dev = int(np.argmin(np.where(used < slots, load, np.inf)))
                layout[c, dev, used[dev]] = groups[j]
                group_steps[c, dev, used[dev]] = heads[j]
                load[dev] += heads[j]
                used[dev] += 1
        return layout, group_steps

    @staticmethod
    def _chunk_runs(layout_k: np.ndarray) -> np.ndarray:
        """The run indices one call computes (``layout_k``: one chunk of
        :meth:`schedule`'s layout): its runs, a group's empty places repeating its last
        run, a group with no run repeating the call's last run (it takes 0 steps)."""
        flat = layout_k.reshape(-1, layout_k.shape[-1])
        real = flat >= 0
        last_any = layout_k[layout_k >= 0][-1]
        n_real = real.sum(axis=1)
        last = np.where(n_real > 0, flat[np.arange(flat.shape[0]), np.maximum(n_real - 1, 0)],
                        last_any)
        return np.where(real, flat, last[:, None]).ravel()

    def evaluate(self, terrain_index, speeds_ftps, *, out: dict | None = None,
                 on_chunk: Callable[[int, int], None] | None = None,
                 journal=None) -> dict:
        """Metrics of runs ``(terrain_index[e], speeds_ftps[e])``, chunk by chunk.

        Every chunk (a call of the kernel) has the same shape, :meth:`schedule`'s layout
        with empty places filled by repeating runs, so every call reuses the compiled
        kernel.  ``out`` (``{metric: (E,)}``, created if None) is filled as chunks finish,
        so a caller that catches Ctrl-C keeps what was done; ``on_chunk(runs_done,
        runs_total)`` is called after each.  ``journal`` (a
        :class:`ridejax.journal.GridJournal`, begun) is asked for each chunk of the
        schedule first: a chunk it holds is taken from it (its steps still counted, so
        the accounting equals an uninterrupted run's), any other is run and recorded in
        it.  Across processes, every process takes process 0's journaled chunks
        (:meth:`~ridejax.journal.GridJournal.agree`), so all run the same remaining
        chunks in lockstep.

        Returns:
            ``{metric: (E,) numpy array}`` (``out``).
        """
        ti = np.asarray(terrain_index, dtype=int).ravel()
        v = np.asarray(speeds_ftps, dtype=float).ravel()
        total = ti.size
        out = {} if out is None else out
        layout, group_steps = self.schedule(ti, v)
        if self.runtime_steps:
            self.useful_steps += int(run_steps(self.vehicle, self.lengths_ft[ti], v,
                                               self.dt).sum())
        if journal is not None:  # across processes: process 0's finished chunks, in all
            journal.agree([lay[lay >= 0] for lay in layout])
        made = 0
        for k in range(layout.shape[0]):
            flat = layout[k].ravel()
            keep = flat >= 0
            dest = flat[keep]
            done = None if journal is None else journal.get(k, dest)
            if done is None:
                idx = self._chunk_runs(layout[k])
                # Read back whole: gathered from every process when sharded across them.
                res = to_host(self._chunk(ti[idx], v[idx], group_steps[k].ravel()))
                done = {name: val[keep] for name, val in res.items()}
                if journal is not None:
                    journal.put(k, dest, done)
            for name, val in done.items():
                if name not in out:
                    out[name] = np.full(total, np.nan)
                out[name][dest] = val
            self.executed_steps += self.group_size * int(group_steps[k].sum())
            self.runs_made += dest.size
            made += dest.size
            if on_chunk is not None:
                on_chunk(made, total)
        return out


@dataclass
class SweepResult:
    """Metrics on a terrain x speed grid.

    Attributes:
        speeds_mph: ``(S,)`` speeds, mph.
        names, labels: the terrains' names and labels, ``T`` each.
        rms_in: ``(T,)`` detrended RMS roughness of each terrain, inches.
        values: ``{metric: (T, S) array}`` (units in the metric names); NaN where a run
            was not made (an interrupted sweep).
        n_steps: samples per run (static); dt: step, s.
        chunk_size, chunks_done, chunks_total: how the grid was cut and how far it got.
        n_devices: devices the batch axis was sharded over.
        wall_s: wall time of the sweep, s (compile included).
        first_chunk_s: wall time of the first chunk (tracing and compiling included), s.
        executed_steps, useful_steps: system-steps the kernel executed for the grid, and
            those its runs needed (their ratio is the padding overhead).
        slots: groups of ``chunk_size / n_devices`` runs a device takes per chunk, one
            after the other (:meth:`Plan.schedule`).
    """

    speeds_mph: np.ndarray
    names: list[str]
    labels: list[str]
    rms_in: np.ndarray
    values: dict[str, np.ndarray]
    n_steps: int
    dt: float
    chunk_size: int
    chunks_done: int
    chunks_total: int
    n_devices: int
    wall_s: float = 0.0
    first_chunk_s: float = 0.0
    executed_steps: int = 0
    useful_steps: int = 0
    slots: int = 1

    @property
    def complete(self) -> bool:
        return self.chunks_done == self.chunks_total

    def __getitem__(self, metric: str) -> np.ndarray:
        return self.values[metric]

    def to_xarray(self):
        """An ``xarray.Dataset`` over (course, speed_mph) (:func:`ridejax.tables.grid_to_xarray`;
        needs ``pip install "ridejax[notebook]"``)."""
        from .tables import grid_to_xarray

        return grid_to_xarray(self)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`sweep`; ``partial`` holds the chunks that finished."""

    def __init__(self, partial: SweepResult):
        super().__init__(f"interrupted after {partial.chunks_done} of "
                         f"{partial.chunks_total} chunks")
        self.partial = partial


NOMINAL_RATE = 4.0e7
"""Steps per second per device times degrees of freedom of the batched kernel (2-core
Zen 2 box, float64: the jeep's 4 dof at 1.15e7 steps/s per device, a six-wheel tracked
vehicle's 8 at 4.4e6): the basis of the estimate printed before a long sweep."""


def estimate(plan: Plan, terrain_index, speeds_ftps) -> dict:
    """What a sweep will do before it does it: runs, steps, chunks and a time estimate.

    Returns:
        ``{"runs", "useful_steps", "executed_steps", "chunks", "chunk_size", "slots", "devices",
        "estimated_s"}``; ``estimated_s`` (s) is the simulation alone at
        :data:`NOMINAL_RATE`, not the compile (seconds once cached).
    """
    ti = np.asarray(terrain_index, dtype=int).ravel()
    v = np.asarray(speeds_ftps, dtype=float).ravel()
    _, group_steps = plan.schedule(ti, v)
    executed = int(plan.group_size * np.sum(group_steps))
    useful = (int(run_steps(plan.vehicle, plan.lengths_ft[ti], v, plan.dt).sum())
              if plan.runtime_steps else executed)
    # The devices run side by side, each its groups one after the other: a chunk takes
    # as long as its busiest device.
    rate = NOMINAL_RATE / n_dof(plan.vehicle)
    wall_steps = plan.group_size * float(np.max(group_steps.sum(axis=2), axis=1).sum())
    return {"runs": int(ti.size), "useful_steps": useful, "executed_steps": executed,
            "chunks": int(group_steps.shape[0]), "chunk_size": plan.chunk_size,
            "slots": int(plan.slots), "devices": plan.n_devices,
            "estimated_s": wall_steps / rate}


def _slots_text(slots: int) -> str:
    return "" if slots == 1 else f", up to {slots} groups of them a device a chunk"


def describe_estimate(e: dict, desc: str) -> str:
    """One line for :func:`estimate`'s result."""
    return (f"{desc}: {e['runs']} runs, {e['useful_steps'] / 1e6:.3g} M steps "
            f"({e['executed_steps'] / max(1, e['useful_steps']):.3f} x executed, "
            f"{e['chunks']} chunk(s) of {e['chunk_size']} on {e['devices']} device(s), "
            f"{e['chunk_size'] // e['devices']} runs a device"
            f"{_slots_text(e.get('slots', 1))}); "
            f"about {e['estimated_s']:.2g} s of simulation, plus compiling (up to about a "
            "minute the first time, seconds once the compiled kernel is cached)")


@dataclass(frozen=True)
class Progress:
    """What a sweep shows as it goes (``progress=`` of :func:`sweep` and the surfaces).

    Attributes:
        bar: print the estimate and a progress bar counting steps on stderr.
        callback: called with ``(runs_done, runs_total)`` after each chunk, or None.
    """

    bar: bool = True
    callback: Callable[[int, int], None] | None = None

    @classmethod
    def of(cls, progress) -> Progress:
        """From ``True`` / ``False`` / a callable / a Progress."""
        if isinstance(progress, Progress):
            return progress
        if callable(progress):
            return cls(bar=False, callback=progress)
        return cls(bar=bool(progress))


class _Progress:
    """A progress bar counting system-steps (tqdm.auto: a terminal or Jupyter), or nothing.

    Its total is the sweep's executed steps, so the time left it shows is honest
    whether the long runs come first (they do) or not.
    """

    def __init__(self, total_steps: int, runs: int, enabled: bool, desc: str):
        self.bar = None
        if not enabled:
            return
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total_steps, desc=desc, unit="step", unit_scale=True,
                        file=sys.stderr, dynamic_ncols=True, leave=False)
        self.runs = runs
        self.bar.set_postfix_str(f"0/{runs} runs")

    def to(self, steps: int, runs_done: int):
        if self.bar is not None:
            self.bar.update(steps - self.bar.n)
            self.bar.set_postfix_str(f"{runs_done}/{self.runs} runs", refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def grid_on_plan(plan: Plan, names: Sequence[str], labels: Sequence[str], speeds_mph, *,
                 progress: bool | Callable[[int, int], None] = False,
                 desc: str = "sweep", journal=None) -> SweepResult:
    """Every road of ``plan`` at every speed (mph): the grid behind :func:`sweep`.

    ``journal``: a :class:`ridejax.journal.GridJournal` (or None): the grid is checked
    against it (:func:`ridejax.journal.grid_fingerprint`; InputError naming what
    differs), its finished chunks are taken from it and the others recorded in it.
    """
    t0 = time.perf_counter()
    speeds_mph = check_speeds(speeds_mph)
    n_t, n_s = len(plan.roads), speeds_mph.size
    total = n_t * n_s
    flat: dict[str, np.ndarray] = {}
    values: dict[str, np.ndarray] = {}
    result = SweepResult(
        speeds_mph=speeds_mph, names=list(names), labels=list(labels),
        rms_in=np.array([rms_roughness_in(r.ground) for r in plan.roads]),
        values=values, n_steps=plan.n_steps, dt=plan.dt, chunk_size=plan.chunk_size,
        chunks_done=0, chunks_total=plan.n_chunks(total), n_devices=plan.n_devices,
        slots=plan.slots,
    )
    ti = np.repeat(np.arange(n_t), n_s)
    vi = np.tile(np.arange(n_s), n_t)
    ex0, us0 = plan.executed_steps, plan.useful_steps
    bar = None
    progress = Progress.of(progress)
    if progress.bar:
        est = estimate(plan, ti, speeds_mph[vi] * MPH)
        print(describe_estimate(est, desc), file=sys.stderr, flush=True)
        bar = _Progress(est["executed_steps"], total, True, desc)

    def on_chunk(done, tot):
        result.chunks_done += 1
        if result.chunks_done == 1:
            result.first_chunk_s = time.perf_counter() - t0
        if bar is not None:
            bar.to(plan.executed_steps - ex0, done)
        if progress.callback is not None:
            progress.callback(done, tot)

    def reshape():
        for k, v in flat.items():
            values[k] = v.reshape(n_t, n_s)

    # Flat order is terrain-major: run e is (terrain e // S, speed e % S).

    def finish():
        if bar is not None:
            bar.close()
        reshape()
        result.wall_s = time.perf_counter() - t0
        result.executed_steps = plan.executed_steps - ex0
        result.useful_steps = plan.useful_steps - us0

    if journal is not None:
        from .journal import grid_fingerprint

        journal.begin(grid_fingerprint(plan, speeds_mph, total))
    try:
        plan.evaluate(ti, speeds_mph[vi] * MPH, out=flat, on_chunk=on_chunk,
                      journal=journal)
    except KeyboardInterrupt:
        finish()
        raise SweepInterrupted(result) from None
    finish()
    return result


def check_speeds(speeds_mph) -> np.ndarray:
    v = np.atleast_1d(np.asarray(speeds_mph, float))
    if v.ndim != 1 or v.size == 0:
        raise InputError("a list of speeds (mph)", field="speeds")
    if not np.all(np.isfinite(v) & (v > 0)):
        raise InputError("positive speeds (mph)", field="speeds", value=v.tolist())
    return v


def sweep(
    vehicle: Vehicle,
    terrains: Sequence[Terrain],
    speeds_mph,
    *,
    dt: float = DEFAULT_DT,
    smoothing: Smoothing = EXACT,
    metric_fn: Callable[[Trajectory], dict] = ride_metrics,
    n_steps: int | None = None,
    chunk_size: int | None = None,
    memory_mb: float = DEFAULT_MEMORY_MB,
    progress: bool | Callable[[int, int], None] = False,
    devices=None,
    journal=None,
) -> SweepResult:
    """Every terrain at every speed, in one compiled kernel (chunked, sharded).

    Args:
        vehicle: the vehicle.
        terrains: ``T`` raw terrains (bridged here with the vehicle's tire).
        speeds_mph: ``S`` speeds, mph (> 0).
        dt: step and sample interval, s.
        smoothing: curve smoothing.
        metric_fn: per-run metrics (default :func:`ride_metrics`).
        n_steps: samples per run; default the longest run's (:func:`batch_steps`).
        chunk_size: runs per compiled call (rounded up to a multiple of the device
            count); default from ``memory_mb`` (:func:`chunk_size_for`), at most the
            whole grid.
        memory_mb: bound on one chunk's working memory, MB.
        progress: True for a one-line estimate (runs, steps, time) and a progress bar
            counting steps on stderr (``tqdm.auto``: a terminal or a Jupyter widget), a
            callable ``(runs_done, runs_total)`` called after each chunk, or a
            :class:`Progress` for both.
        devices: devices to shard over (default all).
        journal: a file path (or a :class:`ridejax.journal.Journal`): each finished
            chunk is recorded there as it finishes, and a call with the same arguments
            after a kill or Ctrl-C takes those chunks from it instead of running them
            (the same numbers, bit for bit); a journal from other inputs is refused
            (InputError naming what differs).  The file is kept: delete it once the
            result is saved.  See :mod:`ridejax.journal`.

    Returns:
        A :class:`SweepResult`.

    Raises:
        SweepInterrupted: on Ctrl-C; its ``partial`` has the finished chunks.

    Examples:
        >>> import ridejax
        >>> from ridejax.sweep import sweep
        >>> veh = ridejax.load_vehicle("m151a1")
        >>> res = sweep(veh, [ridejax.load_terrain("ROUND6")], [5.0, 10.0])
        >>> res["peak_g"].shape
        (1, 2)
    """
    terrains = list(terrains)
    speeds_mph = check_speeds(speeds_mph)
    plan = Plan(vehicle, terrains, min_speed_mph=float(speeds_mph.min()), dt=dt,
                smoothing=smoothing, metric_fn=metric_fn, n_steps=n_steps,
                chunk_size=chunk_size, memory_mb=memory_mb,
                max_batch=len(terrains) * speeds_mph.size, devices=devices,
                speeds_mph=speeds_mph)
    from .journal import as_grid_journal

    return grid_on_plan(plan, [t.name for t in terrains], [t.label for t in terrains],
                        speeds_mph, progress=progress,
                        journal=as_grid_journal(journal, "sweep", "ridejax.sweep.sweep"))


def parse_speeds(text: str, field_name: str = "--speeds") -> np.ndarray:
    """Speeds from ``"start:step:stop"`` (inclusive) or ``"a,b,c"``, mph.

    ``"2:1:31"`` is 2, 3, ..., 31 (30 speeds).  Raises InputError on anything else.
    """
    s = str(text).strip()
    try:
        if ":" in s:
            parts = [float(p) for p in s.split(":")]
            if len(parts) != 3:
                raise ValueError
            a, d, b = parts
            if not (d > 0 and b >= a):
                raise InputError("start:step:stop with step > 0 and stop >= start (mph)",
                                 field=field_name, value=s)
            n = int(math.floor((b - a) / d + 1e-9)) + 1
            v = a + d * np.arange(n)
        else:
            v = np.array([float(p) for p in s.split(",") if p.strip()])
    except ValueError:
        raise InputError("speeds as start:step:stop or a,b,c (mph)", field=field_name,
                         value=s) from None
    if v.size == 0 or not np.all(np.isfinite(v) & (v > 0)):
        raise InputError("positive speeds (mph)", field=field_name, value=s)
    return np.round(v, 10)
