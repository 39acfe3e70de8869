"""Benchmarks on this machine: ``ridejax bench`` (the speed that makes sweeps interactive).

One command measures, on the machine it runs on, in float64 with the full nonlinear
model:

1. **single run**: compile time and latency after compilation of one run, the
   Appendix I jeep over BUMPS3 at 10 mph at the default step (13 637 RK4 steps);
2. **batched throughput** in simulated system-steps per second (one RK4 step of one
   run) and simulated seconds per wall second: 1 000 (speed, terrain) runs of 20 s each
   (ten random terrains of 0.5-5 in RMS x 100 speeds, 2.5-13.5 mph) through
   :func:`ridejax.sweep.batched_metrics` (absorbed power, peak g raw and 30 Hz, RMS
   accumulated inside the time loop, :mod:`ridejax.streaming`), for the jeep and for the six-road-wheel
   ``tracked6`` vehicle, in chunks, sharded over every device;
3. **gradient**: time of value-and-gradient of absorbed power with respect to every
   spring and damper breakpoint (``DEFAULT_SMOOTHING``) over the forward time, for 64
   runs of 20 s, with its memory (XLA's buffer assignment, and the peak resident memory
   of a process that does only that); beside it, timed in the same process in
   interleaved rounds, the same with the hand-written discrete adjoint
   (``checkpoint="adjoint"``, :mod:`ridejax.adjoint`) and today's per-step checkpointing,
   by wall time and by the process's CPU time (steadier on a shared machine);
4. **baselines** on one run (the jeep over BUMPS3 at 10 mph), in the same process:
   ``scipy.integrate.solve_ivp`` (RK45, ``rtol = 1e-6``; and ``1e-7``, the tolerance at
   which its error is ridejax's) on the same equations with exact curves, a plain
   NumPy fixed-step RK4 loop (:mod:`ridejax._baselines`), and ridejax's CasADi reference
   path, with every method's error in absorbed power, RMS and peak against that
   reference;
5. **ratios** of ridejax's figures to the baselines', and the fraction of the machine's
   peak float64 rate the batched kernel reaches (flops counted from XLA's optimized
   loop body, and from the model's own operations; peak = cores x clock x FLOPs per
   cycle of the SIMD units, from ``/proc/cpuinfo``).

How it runs: the measurements run in a child process (``python -m ridejax.bench
--worker``) started with ``XLA_FLAGS`` set for the machine: one XLA CPU device per core
(``--xla_force_host_platform_device_count``), so a batch is sharded over the cores as it
would be over GPUs, and XLA's small-while-loop hoisting lifted to whole runs
(:data:`TUNED_XLA_FLAGS`; on CPU this compiles the time loop into one kernel instead of
dispatching ~30 kernels per step, 1.6x the batched throughput and 10x the single-run
latency; it changes no number).  A second child measures items 1-2 for the jeep with
XLA's defaults, for comparison, and a third the gradient's peak resident memory alone.
``--quick`` runs everything small (under a minute); the full run prints its expected
duration first and its progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .xla_options import FAST_CPU_LOOPS_FLAG

__all__ = ["Sizes", "FULL", "QUICK", "TINY", "TUNED_XLA_FLAGS", "machine", "peak_fp64",
           "run_bench", "format_report", "FIGURE_KEYS"]

TUNED_XLA_FLAGS = (FAST_CPU_LOOPS_FLAG,)
"""XLA options the bench sets (besides one device per core): hoist the time loop whole."""

RANDOM_TERRAINS = ("RAND050", "RAND075", "RAND100", "RAND150", "RAND200", "RAND250",
                   "RAND300", "RAND350", "RAND400", "RAND500")


@dataclass(frozen=True)
class Sizes:
    """How big each measurement is.

    Attributes:
        terrains, speeds: the batched grid (``terrains x speeds`` runs).
        seconds: simulated length of every batched and gradient run, s.
        chunk: runs per compiled call (rounded to a multiple of the device count).
        repeats: timed repetitions (the minimum is reported).
        grad_runs: runs in the gradient batch.
        latency_reps: timed repetitions of the single run.
        baseline_steps: samples of the baselines' run (the jeep over BUMPS3 at 10 mph):
            None for the whole run, else its first ``baseline_steps``.
        tight_solve_ivp: also run solve_ivp at ``rtol = 1e-7``.
        side_passes: also run the XLA-defaults pass and the gradient-memory process.
    """

    terrains: int
    speeds: int
    seconds: float
    chunk: int
    repeats: int
    grad_runs: int
    latency_reps: int
    baseline_steps: int | None
    tight_solve_ivp: bool
    side_passes: bool

    @property
    def runs(self) -> int:
        return self.terrains * self.speeds


FULL = Sizes(10, 100, 20.0, 500, 3, 64, 20, None, True, True)
QUICK = Sizes(4, 16, 4.0, 64, 2, 16, 5, 1500, False, False)
TINY = Sizes(2, 4, 0.5, 8, 1, 4, 2, 200, False, False)
"""Smallest sizes (the test suite's): every figure's code path, numbers not meaningful."""

FIGURE_KEYS = {
    "single_run": ("compile_s", "latency_ms", "steps"),
    "throughput": ("steps_per_s", "simulated_s_per_s", "wall_s", "runs", "compile_s"),
    "gradient": ("forward_s", "value_and_grad_s", "ratio", "peak_memory_bytes"),
    "baselines": ("reference", "solve_ivp_rk45_rtol1e-6", "numpy_rk4", "ridejax_rk4"),
    "ratios": ("per_run_throughput_vs_solve_ivp", "per_run_throughput_vs_numpy_rk4",
               "per_run_throughput_vs_reference", "single_run_vs_solve_ivp"),
    "flops": ("xla_ops_per_step", "model_flops_per_step", "peak_fp64_flops",
              "fraction_of_peak"),
}
"""Every figure's keys in the JSON report (``--json``), by section."""


# -- the machine ---------------------------------------------------------------------------


def _cpuinfo() -> dict:
    info: dict = {}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return info
    for line in text.splitlines():
        if ":" in line:
            k, v = (s.strip() for s in line.split(":", 1))
            info.setdefault(k, v)
    return info


def _lscpu() -> dict:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {k.strip(): v.strip() for k, v in
            (line.split(":", 1) for line in out.splitlines() if ":" in line)}


def _mem_total_bytes() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def peak_fp64(cpu: dict) -> dict:
    """Peak float64 rate: cores x clock x FLOPs per cycle of the SIMD FMA units.

    FLOPs per cycle per core: 2 FMA pipes x vector width in doubles x 2 (an FMA is two
    flops): 32 with AVX-512, 16 with AVX2 + FMA (8 on AMD Zen 1/Zen+, family 23 models
    below 0x30, whose FMA pipes are 128 bits wide), 8 with AVX (one add and one multiply
    pipe, 4 wide), 4 with SSE2.  The clock is the highest the CPU reports (lscpu's max
    MHz, else /proc/cpuinfo's MHz, else half the BogoMIPS): a turbo clock above it makes
    the true peak higher and the fraction lower.
    """
    flags = set(cpu.get("flags", "").split())
    fam = int(cpu.get("family", 0) or 0)
    model = int(cpu.get("model", 0) or 0)
    vendor = cpu.get("vendor", "")
    if "avx512f" in flags:
        per_cycle, simd = 32, "AVX-512 (2 x 8-wide FMA)"
    elif "avx2" in flags and "fma" in flags:
        if vendor == "AuthenticAMD" and fam == 23 and model < 0x30:
            per_cycle, simd = 8, "AVX2+FMA, Zen 1 (2 x 2-wide FMA)"
        else:
            per_cycle, simd = 16, "AVX2+FMA (2 x 4-wide FMA)"
    elif "avx" in flags:
        per_cycle, simd = 8, "AVX (4-wide add + 4-wide mul)"
    else:
        per_cycle, simd = 4, "SSE2 (2-wide add + 2-wide mul)"
    ghz = cpu.get("clock_ghz")
    cores = cpu.get("cores") or 1
    flops = cores * ghz * 1e9 * per_cycle if ghz else None
    return {"flops_per_cycle_per_core": per_cycle, "simd": simd, "cores": cores,
            "clock_ghz": ghz, "peak_fp64_flops": flops,
            "how": f"{cores} cores x {ghz} GHz x {per_cycle} FLOP/cycle ({simd})"}


def machine() -> dict:
    """The machine and software versions (lscpu, nproc, memory, load, date)."""
    import importlib.metadata as md

    ci, ls = _cpuinfo(), _lscpu()
    mhz = None
    for key in ("CPU max MHz", "CPU MHz"):
        if ls.get(key):
            mhz = float(ls[key])
            break
    if mhz is None and ci.get("cpu MHz"):
        mhz = float(ci["cpu MHz"])
    if mhz is None and ci.get("bogomips"):
        mhz = float(ci["bogomips"]) / 2.0
    cores_per_socket = int(ls.get("Core(s) per socket", 0) or 0)
    sockets = int(ls.get("Socket(s)", 1) or 1)
    usable = _usable_cores()
    cores = min(usable, cores_per_socket * sockets) if cores_per_socket else usable
    cpu = {
        "model": ls.get("Model name") or ci.get("model name", platform.processor()),
        "vendor": ls.get("Vendor ID") or ci.get("vendor_id", ""),
        "family": ls.get("CPU family") or ci.get("cpu family", "0"),
        "model_number": ls.get("Model") or ci.get("model", "0"),
        "flags": ls.get("Flags") or ci.get("flags", ""),
        "threads_per_core": ls.get("Thread(s) per core"),
        "cores": cores,
        "nproc": usable,
        "clock_ghz": round(mhz / 1000.0, 3) if mhz else None,
        "clock_source": ("lscpu" if ls.get("CPU max MHz") or ls.get("CPU MHz") else
                         "cpuinfo MHz" if ci.get("cpu MHz") else "BogoMIPS / 2"),
        "l2": ls.get("L2 cache"), "l3": ls.get("L3 cache"),
        "hypervisor": ls.get("Hypervisor vendor"),
    }
    peak = peak_fp64({**cpu, "family": cpu["family"], "model": cpu["model_number"]})

    def ver(pkg):
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return None

    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {p: ver(p) for p in ("ridejax", "jax", "jaxlib", "numpy", "scipy",
                                         "casadi", "equinox")},
        "cpu": {k: v for k, v in cpu.items() if k != "flags"},
        "simd_flags": sorted(set(cpu["flags"].split()) & {"sse2", "avx", "avx2", "fma",
                                                          "avx512f"}),
        "memory_bytes": _mem_total_bytes(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "peak": peak,
    }


# -- measurement helpers (worker side) ---------------------------------------------------


class _Progress:
    def __init__(self, quiet: bool = False):
        self.t0 = time.perf_counter()
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"  [{time.perf_counter() - self.t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)


def _best(fn, reps: int) -> tuple[float, list[float]]:
    import jax

    times = []
    for _ in range(max(1, reps)):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times), times


def _metrics(a, valid=None, dt: float = 1e-3) -> dict:
    import jax.numpy as jnp

    from . import metrics

    a = jnp.asarray(a)
    return {"absorbed_power_w": float(metrics.absorbed_power_w(a, dt, valid)),
            "rms_g": float(metrics.rms_g(a, valid)),
            "peak_g": float(metrics.peak_g(a, valid))}


def _errors(m: dict, ref: dict) -> dict:
    return {k: (m[k] - ref[k]) / abs(ref[k]) if ref[k] else None for k in ref}


def _jit_simulate():
    import jax

    from .integrate import simulate

    return jax.jit(simulate, static_argnames=("dt", "n_steps", "smoothing", "checkpoint",
                                              "save", "unroll"))


def single_run(sizes: Sizes, progress, ctx: dict) -> dict:
    """Item 1: compile time and latency of one run (jeep, BUMPS3, 10 mph, default step)."""
    import jax.numpy as jnp

    from .catalog import load_terrain, load_vehicle
    from .integrate import DEFAULT_DT, make_road, steps_for
    from .units import MPH

    veh = load_vehicle("m151a1")
    road = make_road(veh, load_terrain("BUMPS3"))
    speed = jnp.asarray(10.0 * MPH)
    n = steps_for(veh, road, speed)
    f = _jit_simulate()
    t0 = time.perf_counter()
    lowered = f.lower(veh, road, speed, n_steps=n)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    traj = compiled(veh, road, speed)
    best, times = _best(lambda: compiled(veh, road, speed), sizes.latency_reps)
    progress(f"single run: compile {t2 - t0:.2f} s, latency {best * 1e3:.2f} ms")
    ctx["single_driver"] = traj.driver_accel
    return {"vehicle": "m151a1", "terrain": "BUMPS3", "speed_mph": 10.0, "dt_s": DEFAULT_DT,
            "steps": n, "simulated_s": n * DEFAULT_DT, "trace_s": t1 - t0,
            "compile_s": t2 - t0, "latency_ms": best * 1e3,
            "latency_median_ms": sorted(times)[len(times) // 2] * 1e3, "reps": len(times),
            "simulated_s_per_s": n * DEFAULT_DT / best,
            "check_peak_driver_fps2": float(jnp.max(jnp.abs(traj.driver_accel)))}


def _grid(vehicle, sizes: Sizes):
    """(roads, speeds ft/s) of the batched grid, flat, terrain-major."""
    import numpy as np

    from . import sweep
    from .catalog import load_terrain
    from .units import MPH

    names = [RANDOM_TERRAINS[i % len(RANDOM_TERRAINS)] for i in range(sizes.terrains)]
    roads = sweep.prepare_roads(vehicle, [load_terrain(n) for n in names])
    speeds = np.linspace(2.5, 13.5, sizes.speeds) * MPH
    pairs = [(r, s) for r in roads for s in speeds]
    return names, [p[0] for p in pairs], np.array([p[1] for p in pairs])


def _chunks(n: int, chunk: int):
    return [(i, min(i + chunk, n)) for i in range(0, n, chunk)]


def _kernel(n_steps: int):
    """The batched kernel of :func:`ridejax.sweep.batched_metrics`, jitted here.

    The same computation (vmap of :func:`ridejax.streaming.simulate_metrics` over runs,
    the vehicle traced: the metrics accumulated inside the time loop), compiled through
    ``lower().compile()`` so the compile time, the HLO and the run are measured apart.
    """
    import jax

    from .streaming import simulate_metrics

    def kernel(vehicle, roads, speeds):
        def one(road, speed):
            return simulate_metrics(vehicle, road, speed, n_steps=n_steps)
        return jax.vmap(one)(roads, speeds)

    return jax.jit(kernel)


def throughput(vehicle_name: str, sizes: Sizes, progress, ctx: dict) -> dict:
    """Item 2: batched runs, metrics inside the compiled call, sharded over devices."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from . import sweep
    from .catalog import load_vehicle
    from .integrate import DEFAULT_DT
    from .units import MPH
    from .validate import physics_only

    veh = physics_only(load_vehicle(vehicle_name))
    names, roads, speeds = _grid(veh, sizes)
    devices = jax.devices()
    n_dev = len(devices)
    chunk = max(n_dev, (min(sizes.chunk, sizes.runs) // n_dev) * n_dev)
    n_steps = int(round(sizes.seconds / DEFAULT_DT))
    nw = max(r.wheels.n_points for r in roads)
    ng = max(r.ground.n_points for r in roads)
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    repl = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    veh = jax.device_put(veh, repl)
    batches = []
    for a, b in _chunks(len(roads), chunk):
        rr, ss = roads[a:b], speeds[a:b]
        pad = chunk - (b - a)  # the last chunk repeats its final run: one compiled shape
        rr, ss = rr + [rr[-1]] * pad, np.concatenate([ss, np.repeat(ss[-1:], pad)])
        batches.append((jax.device_put(sweep.stack_roads(rr, n_wheels=nw, n_ground=ng), shard),
                        jax.device_put(jnp.asarray(ss), shard), b - a))
    t0 = time.perf_counter()
    compiled = _kernel(n_steps).lower(veh, batches[0][0], batches[0][1]).compile()
    t_compile = time.perf_counter() - t0
    ctx[f"hlo:{vehicle_name}"] = (compiled.as_text(), chunk // n_dev, n_steps)
    jax.block_until_ready(compiled(veh, batches[0][0], batches[0][1]))  # warm
    walls = []
    power = []
    for rep in range(sizes.repeats):
        power = []
        t0 = time.perf_counter()
        for k, (r, sp, n_real) in enumerate(batches):
            out = compiled(veh, r, sp)
            power.append(np.asarray(out["absorbed_power_w"])[:n_real])
            if rep == 0 and len(batches) > 1 and (k + 1) % max(1, len(batches) // 4) == 0:
                progress(f"{vehicle_name}: chunk {k + 1}/{len(batches)}")
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    power = np.concatenate(power)
    runs = len(roads)
    steps = runs * n_steps
    progress(f"{vehicle_name}: {runs} runs x {n_steps} steps in {wall:.2f} s: "
             f"{steps / wall:.3g} steps/s")
    return {"vehicle": vehicle_name, "runs": runs, "terrains": names,
            "speeds_mph": [float(speeds.min() / MPH), float(speeds.max() / MPH)],
            "n_steps": n_steps, "seconds_per_run": sizes.seconds, "chunk": chunk,
            "chunks": len(batches), "devices": n_dev, "wall_s": wall, "walls_s": walls,
            "steps_per_s": steps / wall, "simulated_s_per_s": runs * sizes.seconds / wall,
            "per_run_ms": wall / runs * 1e3, "compile_s": t_compile,
            "metrics_in_kernel": list(sweep.METRICS),
            "check_absorbed_power_w": {"min": float(power.min()), "max": float(power.max()),
                                       "finite": bool(np.all(np.isfinite(power)))}}


def _breakpoint_filter(vehicle):
    """Boolean tree: True at every spring and damper knot (x and y) of every wheel."""
    import jax

    pat = re.compile(r"\.wheels\[\d+\]\.(spring|damper\.curve)\.(x|y)$")
    return jax.tree_util.tree_map_with_path(
        lambda p, _: bool(pat.search(jax.tree_util.keystr(p))), vehicle)


def _pairs(vehicle, n_runs: int):
    """``n_runs`` (road, speed ft/s) pairs cycling through the random terrains."""
    import numpy as np

    from . import sweep
    from .catalog import load_terrain
    from .units import MPH

    n_ter = min(n_runs, len(RANDOM_TERRAINS))
    roads = sweep.prepare_roads(vehicle, [load_terrain(n) for n in RANDOM_TERRAINS[:n_ter]])
    n_speeds = -(-n_runs // n_ter)
    speeds = np.linspace(2.5, 13.5, n_speeds) * MPH
    return ([roads[k % n_ter] for k in range(n_runs)],
            np.array([speeds[k // n_ter] for k in range(n_runs)]))


def _gradient_setup(sizes: Sizes, checkpoint=True):
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    from . import metrics, sweep
    from .catalog import load_vehicle
    from .dynamics import DEFAULT_SMOOTHING
    from .integrate import DEFAULT_DT, simulate
    from .validate import physics_only

    veh = physics_only(load_vehicle("m151a1"))
    roads, speeds = _pairs(veh, sizes.grad_runs)
    n_steps = int(round(sizes.seconds / DEFAULT_DT))
    params, static = eqx.partition(veh, _breakpoint_filter(veh))
    n_params = sum(int(np.size(x)) for x in jax.tree.leaves(params))

    def loss(p, road, speed):
        traj = simulate(eqx.combine(p, static), road, speed, n_steps=n_steps,
                        smoothing=DEFAULT_SMOOTHING, save="driver", checkpoint=checkpoint)
        return metrics.absorbed_power_w(traj.driver_accel, DEFAULT_DT, traj.valid)

    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    n_dev = len(jax.devices())
    pad = (-len(roads)) % n_dev
    roads, speeds = roads + [roads[-1]] * pad, np.concatenate([speeds, speeds[-1:].repeat(pad)])
    stacked = jax.device_put(sweep.stack_roads(roads), shard)
    speeds = jax.device_put(jnp.asarray(speeds), shard)
    fwd = jax.jit(jax.vmap(loss, in_axes=(None, 0, 0)))
    vg = jax.jit(jax.vmap(jax.value_and_grad(loss), in_axes=(None, 0, 0)))
    return params, stacked, speeds, fwd, vg, n_params, n_steps, len(roads)


def gradient(sizes: Sizes, progress) -> dict:
    """Item 3: value-and-gradient over forward time, and XLA's memory for the gradient."""
    import jax
    import numpy as np

    params, roads, speeds, fwd, vg, n_params, n_steps, runs = _gradient_setup(sizes)
    t0 = time.perf_counter()
    c_fwd = fwd.lower(params, roads, speeds).compile()
    t1 = time.perf_counter()
    c_vg = vg.lower(params, roads, speeds).compile()
    t2 = time.perf_counter()
    value = c_fwd(params, roads, speeds)
    val2, grads = c_vg(params, roads, speeds)
    t_fwd, _ = _best(lambda: c_fwd(params, roads, speeds), sizes.repeats + 1)
    t_vg, _ = _best(lambda: c_vg(params, roads, speeds), sizes.repeats + 1)
    mem = c_vg.memory_analysis()
    mem_fwd = c_fwd.memory_analysis()
    local = runs // len(jax.devices())

    def loop_ops(compiled):
        # Ops per run-step of each time loop (the profile behind the ratio).
        loops = _hlo_loop_ops(compiled.as_text(), n_steps)
        return sorted((round(sum(v.values()) / local, 1) for v in loops.values()),
                      reverse=True)
    def mem_dict(m):
        keys = ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes",
                "generated_code_size_in_bytes", "peak_memory_in_bytes")
        return {k: int(getattr(m, k)) for k in keys if hasattr(m, k)}

    g = np.concatenate([np.ravel(x) for x in jax.tree.leaves(grads)])
    progress(f"gradient: {runs} runs x {n_steps} steps, {n_params} breakpoints: forward "
             f"{t_fwd:.2f} s, value+grad {t_vg:.2f} s (x{t_vg / t_fwd:.2f})")
    # The hand-written discrete adjoint (checkpoint="adjoint"), timed in this process
    # beside today's per-step checkpointing, interleaved so load changes hit both.
    *_, vg_adj, _, _, _ = _gradient_setup(sizes, checkpoint="adjoint")
    c_adj = vg_adj.lower(params, roads, speeds).compile()
    _, grads_adj = c_adj(params, roads, speeds)
    g_adj = np.concatenate([np.ravel(x) for x in jax.tree.leaves(grads_adj)])
    # Wall time (minimum per program) and this process's CPU time (minimum per program):
    # on a shared machine the CPU time of a call moves far less with the load than its
    # wall time (measured at load 5-8 on 2 cores: the minima agreed to 1 ms round after
    # round while the wall minima kept falling), so its ratio is printed beside.
    t_f2 = t_v2 = t_adj = float("inf")
    cpu = {"forward": float("inf"), "checkpoint": float("inf"), "adjoint": float("inf")}

    def timed(key, compiled):
        p0 = time.process_time()
        t = _best(lambda: compiled(params, roads, speeds), 1)[0]
        cpu[key] = min(cpu[key], time.process_time() - p0)
        return t

    for _ in range(sizes.repeats + 1):
        t_f2 = min(t_f2, timed("forward", c_fwd))
        t_v2 = min(t_v2, timed("checkpoint", c_vg))
        t_adj = min(t_adj, timed("adjoint", c_adj))
    md_adj = mem_dict(c_adj.memory_analysis())
    adjoint = {"forward_s": t_f2, "checkpoint_s": t_v2, "adjoint_s": t_adj,
               "ratio_checkpoint": t_v2 / t_f2, "ratio": t_adj / t_f2,
               "cpu_s": cpu, "cpu_ratio_checkpoint": cpu["checkpoint"] / cpu["forward"],
               "cpu_ratio": cpu["adjoint"] / cpu["forward"],
               "memory_analysis": md_adj,
               "peak_memory_bytes": md_adj["temp_size_in_bytes"]
               + md_adj["argument_size_in_bytes"] + md_adj["output_size_in_bytes"],
               "xla_ops_per_step_loops": loop_ops(c_adj),
               "grad_max_rel_diff": float(np.max(np.abs(g_adj - g))
                                          / max(np.max(np.abs(g)), 1e-300))}
    progress(f"gradient, interleaved: forward {t_f2:.2f} s, per-step checkpoint "
             f"x{t_v2 / t_f2:.2f}, discrete adjoint x{t_adj / t_f2:.2f} (CPU time: "
             f"x{adjoint['cpu_ratio_checkpoint']:.2f}, x{adjoint['cpu_ratio']:.2f})")

    md = mem_dict(mem)
    # XLA:CPU's peak_memory_in_bytes leaves out the temporaries; their sum is the bound.
    peak = md["temp_size_in_bytes"] + md["argument_size_in_bytes"] + md["output_size_in_bytes"]
    return {"runs": runs, "n_steps": n_steps, "n_params": n_params,
            "smoothing": "DEFAULT_SMOOTHING", "checkpoint": True,
            "forward_s": t_fwd, "value_and_grad_s": t_vg, "ratio": t_vg / t_fwd,
            "compile_forward_s": t1 - t0, "compile_value_and_grad_s": t2 - t1,
            "memory_analysis": md, "memory_analysis_forward": mem_dict(mem_fwd),
            "xla_ops_per_step_forward_loops": loop_ops(c_fwd),
            "xla_ops_per_step_value_and_grad_loops": loop_ops(c_vg),
            "peak_memory_bytes": peak, "devices": len(jax.devices()),
            "adjoint": adjoint,
            "memory_note": "temp + argument + output of XLA's buffer assignment of the "
                           "compiled value-and-grad, per device (each holds runs / devices)",
            "check": {"value_matches_forward": bool(np.allclose(val2, value, rtol=1e-12)),
                      "grad_finite": bool(np.all(np.isfinite(g))),
                      "grad_abs_max": float(np.max(np.abs(g)))}}


def gradient_rss(sizes: Sizes) -> dict:
    """Peak resident memory of a process that compiles and runs the gradient once."""
    import resource

    import jax

    params, roads, speeds, _, vg, _, n_steps, runs = _gradient_setup(sizes)
    c_vg = vg.lower(params, roads, speeds).compile()
    before = _rss_bytes()
    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    jax.block_until_ready(c_vg(params, roads, speeds))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"runs": runs, "n_steps": n_steps, "rss_before_run_bytes": before,
            "max_rss_before_run_bytes": peak_before, "max_rss_bytes": peak,
            "run_increment_bytes": max(0, peak - max(before or 0, peak_before))}


def _rss_bytes() -> int | None:
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return None


def baselines(sizes: Sizes, progress, ctx: dict) -> dict:
    """Item 4: the single run by every method, timed, with its error against the reference.

    The run is item 1's (the jeep over BUMPS3 at 10 mph), whole or its first
    ``sizes.baseline_steps`` samples; ridejax's figure is item 1's latency.
    """
    import numpy as np

    from . import _baselines
    from .catalog import load_terrain, load_vehicle
    from .equilibrium import solve_static
    from .integrate import DEFAULT_DT, make_road, steps_for
    from .units import MPH

    veh = load_vehicle("m151a1")
    road = make_road(veh, load_terrain("BUMPS3"))
    speed = 10.0 * MPH
    n_full = steps_for(veh, road, speed)
    n = n_full if sizes.baseline_steps is None else min(n_full, sizes.baseline_steps)
    sim_s = n * DEFAULT_DT
    out: dict = {"vehicle": "m151a1", "terrain": "BUMPS3", "speed_mph": 10.0, "steps": n,
                 "simulated_s": sim_s, "whole_run": n == n_full}
    valid = np.ones(n, bool)

    try:
        from .reference import simulate_exact
    except ImportError as e:  # pragma: no cover - the reference path ships with ridejax
        simulate_exact = None
        out["reference"] = {"available": False, "note": f"ridejax.reference: {e}"}
    ref_m = None
    if simulate_exact is not None:
        simulate_exact(veh, road, speed)  # the first call builds the CasADi functions
        t_ref, _ = _best(lambda: simulate_exact(veh, road, speed), 2)
        traj = simulate_exact(veh, road, speed)
        ref_m = _metrics(np.asarray(traj.driver_accel)[:n], valid)
        # The reference always integrates the whole run: its rate is per whole run.
        out["reference"] = {"available": True, "method": "CasADi CVODES, rtol=atol=1e-10",
                            "wall_s": t_ref, "simulated_s_per_s": n_full * DEFAULT_DT / t_ref,
                            "metrics": ref_m}
        progress(f"baselines: reference {t_ref:.2f} s")

    single = ctx["single_run"]
    m = _metrics(np.asarray(ctx["single_driver"])[:n], valid)
    out["ridejax_rk4"] = {"method": "ridejax simulate, RK4 dt = 1 ms, exact curves (item 1)",
                          "wall_s": single["latency_ms"] * 1e-3 * n / single["steps"],
                          "simulated_s_per_s": single["simulated_s_per_s"], "metrics": m,
                          "errors": _errors(m, ref_m) if ref_m else None}

    q_static = np.asarray(solve_static(veh)[0])
    runs = [("solve_ivp_rk45_rtol1e-6", "scipy solve_ivp RK45, rtol 1e-6, atol 1e-6",
             lambda f: _baselines.solve_ivp_run(f, n_steps=n, rtol=1e-6, atol=1e-6))]
    if sizes.tight_solve_ivp:
        runs.append(("solve_ivp_rk45_rtol1e-7", "scipy solve_ivp RK45, rtol 1e-7, atol 1e-7",
                     lambda f: _baselines.solve_ivp_run(f, n_steps=n, rtol=1e-7, atol=1e-7)))
    runs.append(("numpy_rk4", "Python/NumPy RK4 loop, dt = 1 ms, exact curves",
                 lambda f: _baselines.rk4_run(f, n_steps=n)))
    for name, method, fn in runs:
        f = _baselines.Baseline(veh, road, speed, q_static=q_static)
        t0 = time.perf_counter()
        a, info = fn(f)
        wall = time.perf_counter() - t0
        m = _metrics(a, valid)
        out[name] = {"method": method, "wall_s": wall, "simulated_s_per_s": sim_s / wall,
                     "metrics": m, "errors": _errors(m, ref_m) if ref_m else None, **info}
        progress(f"baselines: {name} {wall:.2f} s")
    return out


# -- flop counts -----------------------------------------------------------------------

_HLO_ARITH = {"add", "subtract", "multiply", "divide", "maximum", "minimum", "negate",
              "compare", "select", "floor", "round-nearest-even", "round-nearest-afz",
              "abs", "clamp", "sqrt", "exponential", "log", "sine", "cosine", "power",
              "tanh", "sign"}


def _hlo_loop_ops(hlo: str, trip: int) -> dict:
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


def _jaxpr_step_flops(vehicle, road, n_steps: int) -> dict:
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


def flops(sizes: Sizes, progress, ctx: dict) -> dict:
    """Flops per system-step: XLA's optimized loop bodies (item 2's kernels) and the jaxpr."""
    import jax

    from . import sweep
    from .catalog import load_vehicle

    out = {}
    for key in [k for k in ctx if k.startswith("hlo:")]:
        hlo, local_batch, n_steps = ctx[key]
        name = key[4:]
        loops = _hlo_loop_ops(hlo, n_steps)
        per = {k: {op: c / local_batch for op, c in v.items()} for k, v in loops.items()}
        totals = sorted((sum(v.values()) for v in per.values()), reverse=True)
        veh = load_vehicle(name)
        roads, _ = _pairs(veh, 1)
        model = _jaxpr_step_flops(veh, roads[0], 16)
        out[name] = {"xla_ops_per_step": sum(totals),
                     "xla_ops_per_step_simulate": totals[0] if totals else None,
                     "xla_loops": len(totals), "xla_ops_by_loop": per,
                     "model_flops_per_step": sum(model.values()), "model_flops_by_kind": model}
        progress(f"flops {name}: XLA {sum(totals):.0f} ops per run-step "
                 f"({len(totals)} loops), model {sum(model.values())}")
    del jax, sweep
    return out


# -- the worker and the driver ----------------------------------------------------------

SECTIONS = ("single", "throughput:m151a1", "throughput:tracked6", "gradient", "baselines",
            "flops")
"""The worker's sections, in order (baselines needs single; flops needs throughput)."""


def _worker(args) -> int:
    import jax

    sizes = {"full": FULL, "quick": QUICK, "tiny": TINY}[args.sizes]
    if os.environ.get("RIDEJAX_BENCH_CHUNK"):  # experiments: override the chunk size
        sizes = Sizes(**{**asdict(sizes), "chunk": int(os.environ["RIDEJAX_BENCH_CHUNK"])})
    progress = _Progress(args.quiet)
    res: dict = {"devices": [str(d) for d in jax.devices()],
                 "xla_flags": os.environ.get("XLA_FLAGS", ""), "sizes": asdict(sizes)}
    ctx: dict = {}
    for sec in args.sections.split(","):
        progress(f"{sec} ...")
        if sec == "single":
            res["single_run"] = ctx["single_run"] = single_run(sizes, progress, ctx)
        elif sec.startswith("throughput:"):
            v = sec.split(":", 1)[1]
            res.setdefault("throughput", {})[v] = throughput(v, sizes, progress, ctx)
        elif sec == "gradient":
            res["gradient"] = gradient(sizes, progress)
        elif sec == "gradient-rss":
            res["gradient_rss"] = gradient_rss(sizes)
        elif sec == "baselines":
            res["baselines"] = baselines(sizes, progress, ctx)
        elif sec == "flops":
            res["flops_count"] = flops(sizes, progress, ctx)
        else:
            raise ValueError(f"unknown section {sec!r}")
    res["load_average_after"] = os.getloadavg()
    from ._io import atomic_write_text

    atomic_write_text(args.result, json.dumps(res))
    return 0


def _without_loop_option(flags: str) -> str:
    """Inherited ``XLA_FLAGS`` minus the loop threshold and the CPU device count (each
    child sets its own)."""
    out = []
    for p in flags.split():
        if p.startswith("--xla_force_host_platform_device_count="):
            continue
        if p.startswith("--xla_backend_extra_options="):
            kept = [o for o in p.split("=", 1)[1].split(",")
                    if o and not o.startswith("xla_cpu_small_while_loop_byte_threshold")]
            if not kept:
                continue
            p = "--xla_backend_extra_options=" + ",".join(kept)
        out.append(p)
    return " ".join(out)


def _child(sizes_name: str, sections: str, xla_flags: list[str], quiet: bool) -> dict:
    env = dict(os.environ)
    # The command line adds the loop option and the device count to its own
    # environment; the defaults pass must not inherit them.
    inherited = _without_loop_option(env.get("XLA_FLAGS", ""))
    env["XLA_FLAGS"] = " ".join([inherited] + xla_flags).strip()
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result.json"
        cmd = [sys.executable, "-m", "ridejax.bench", "--worker", "--sizes", sizes_name,
               "--sections", sections, "--result", str(result)] + (["--quiet"] if quiet else [])
        proc = subprocess.run(cmd, env=env)
        if proc.returncode != 0 or not result.exists():
            raise RuntimeError(f"bench worker failed (exit {proc.returncode}): {' '.join(cmd)}")
        return json.loads(result.read_text())


def estimate_s(sizes: Sizes, cores: int) -> float:
    """Rough duration of a bench run, s (compiles plus work at conservative rates)."""
    steps = sizes.runs * sizes.seconds / 1e-3
    work = steps * sizes.repeats * (1 / 4e6 + 1 / 1.5e6) / max(1, cores)  # jeep, tracked6
    work += steps / 4e6 / max(1, cores)  # the default-flags jeep pass
    grad = sizes.grad_runs * sizes.seconds / 1e-3 * 5 * (sizes.repeats + 1) / 4e6 / max(1, cores)
    base = 20.0 * (sizes.baseline_steps or 13637) / 13637 + 2.0
    base += 8.0 if sizes.tight_solve_ivp else 0.0
    compiles = 10 if sizes.side_passes else 5
    processes = 240.0 if sizes.side_passes else 0.0 if sizes.runs <= TINY.runs else 60.0
    return (compiles * 8.0 + work + grad + base + 5.0 * (3 if sizes.side_passes else 1)
            + processes)


def run_bench(sizes_name: str = "full", *, tuned: bool = True, quiet: bool = False,
              defaults_pass: bool = True) -> dict:
    """Every figure, measured in child processes; returns the report dict (see module)."""
    sizes = {"full": FULL, "quick": QUICK, "tiny": TINY}[sizes_name]
    mach = machine()
    cores = mach["cpu"]["cores"]
    flags = [f"--xla_force_host_platform_device_count={cores}"]
    if tuned:
        flags += list(TUNED_XLA_FLAGS)
    t0 = time.perf_counter()
    main = _child(sizes_name, ",".join(SECTIONS), flags, quiet)
    rss = default = None
    if sizes.side_passes:
        rss = _child(sizes_name, "gradient-rss", flags, True)["gradient_rss"]
        if defaults_pass:
            default = _child(sizes_name, "single,throughput:m151a1",
                             [f"--xla_force_host_platform_device_count={cores}"], quiet)
    report = {"machine": mach, "sizes": asdict(sizes), "sizes_name": sizes_name,
              "xla_flags": main["xla_flags"], "devices": main["devices"],
              "single_run": main["single_run"], "throughput": main["throughput"],
              "gradient": {**main["gradient"], "process_rss": rss},
              "baselines": main["baselines"],
              "load_average_after": main["load_average_after"],
              "elapsed_s": None}
    report["xla_defaults"] = None if default is None else {
        "xla_flags": default["xla_flags"], "single_run": default["single_run"],
        "throughput": default["throughput"]}
    report["ratios"] = _ratios(report)
    report["flops"] = _flops_summary(report, main["flops_count"])
    report["process"] = None
    if sizes_name != "tiny":
        from .bench_process import process_figures

        report["process"] = process_figures(
            full=sizes_name == "full", repeats=2 if sizes_name == "full" else 1,
            progress=None if quiet else _Progress())
    report["elapsed_s"] = time.perf_counter() - t0
    return report


def _ratios(r: dict) -> dict:
    b = r["baselines"]
    jeep = r["throughput"]["m151a1"]["simulated_s_per_s"]
    single = b["ridejax_rk4"]["simulated_s_per_s"]  # the baselines' own run
    out = {}
    for key, name in (("solve_ivp", "solve_ivp_rk45_rtol1e-6"),
                      ("solve_ivp_rtol1e-7", "solve_ivp_rk45_rtol1e-7"),
                      ("numpy_rk4", "numpy_rk4"), ("reference", "reference")):
        base = b.get(name, {}).get("simulated_s_per_s")
        out[f"per_run_throughput_vs_{key}"] = jeep / base if base else None
        out[f"single_run_vs_{key}"] = single / base if base else None
    return out


def _flops_summary(r: dict, counts: dict) -> dict:
    peak = r["machine"]["peak"]["peak_fp64_flops"]
    out = {"how": ("xla_ops_per_step: arithmetic instructions of the optimized loop bodies "
                   "(fusions opened), each counted once per element, per run and step, for "
                   "the whole batched kernel (simulation and metric filters); "
                   "model_flops_per_step: arithmetic primitives of one RK4 step's jaxpr, "
                   "before optimization; fraction_of_peak: measured steps/s x "
                   "xla_ops_per_step / peak"),
           "peak_fp64_flops": peak, "peak_how": r["machine"]["peak"]["how"]}
    for name, c in counts.items():
        sps = r["throughput"][name]["steps_per_s"]
        rate = sps * c["xla_ops_per_step"]
        out[name] = {**c, "achieved_flops": rate,
                     "fraction_of_peak": rate / peak if peak else None}
    out["xla_ops_per_step"] = counts["m151a1"]["xla_ops_per_step"]
    out["model_flops_per_step"] = counts["m151a1"]["model_flops_per_step"]
    out["fraction_of_peak"] = out["m151a1"]["fraction_of_peak"]
    return out


def _g(x, fmt=".3g"):
    return "n/a" if x is None else format(x, fmt)


def format_report(r: dict) -> str:
    """The human-readable report."""
    m, s, t, g, b = (r["machine"], r["single_run"], r["throughput"], r["gradient"],
                     r["baselines"])
    cpu = m["cpu"]
    lines = [
        f"ridejax bench ({r['sizes_name']}), {m['date']}",
        f"machine: {cpu['model']}, {cpu['cores']} cores ({cpu['nproc']} usable), "
        f"{_g(cpu['clock_ghz'])} GHz ({cpu['clock_source']}), {' '.join(m['simd_flags'])}, "
        f"{_g((m['memory_bytes'] or 0) / 2**30, '.1f')} GiB; "
        f"load {' '.join(f'{x:.1f}' for x in m['load_average'])} before, "
        f"{' '.join(f'{x:.1f}' for x in r['load_average_after'])} after",
        "versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
        + f", python {m['python']}",
        f"XLA_FLAGS: {r['xla_flags']}   devices: {len(r['devices'])}",
        "",
        f"1. single run ({s['vehicle']}, {s['terrain']}, {s['speed_mph']:g} mph, "
        f"{s['steps']} steps of {s['dt_s'] * 1e3:g} ms): compile {s['compile_s']:.2f} s, "
        f"latency {s['latency_ms']:.2f} ms (median {s['latency_median_ms']:.2f}); "
        f"targets < 5 s, < 5 ms",
    ]
    for name, v in t.items():
        lines.append(
            f"2. batched {name}: {v['runs']} runs x {v['seconds_per_run']:g} s "
            f"({v['n_steps']} steps), chunks of {v['chunk']} on {v['devices']} devices: "
            f"{v['wall_s']:.2f} s, {v['steps_per_s']:.3g} system-steps/s, "
            f"{v['simulated_s_per_s']:.4g} simulated s per s, {v['per_run_ms']:.3g} ms/run "
            f"(compile {v['compile_s']:.1f} s)")
    if r.get("xla_defaults"):
        d = r["xla_defaults"]
        lines.append(
            f"   with XLA's default flags: single run {d['single_run']['latency_ms']:.2f} ms, "
            f"jeep {d['throughput']['m151a1']['steps_per_s']:.3g} system-steps/s")
    mem = g["memory_analysis"]
    lines.append(
        f"3. gradient ({g['runs']} runs x {g['n_steps']} steps, {g['n_params']} spring and "
        f"damper breakpoints, DEFAULT_SMOOTHING): forward {g['forward_s']:.2f} s, "
        f"value+grad {g['value_and_grad_s']:.2f} s, ratio {g['ratio']:.2f} (target <= 3); "
        f"memory (XLA buffers per device, {g['runs'] // g['devices']} runs each) "
        f"{g['peak_memory_bytes'] / 2**20:.0f} MiB (temp "
        f"{mem.get('temp_size_in_bytes', 0) / 2**20:.0f} MiB); process max RSS "
        + (f"{g['process_rss']['max_rss_bytes'] / 2**20:.0f} MiB" if g["process_rss"]
           else "not measured") + " (target 2 GiB)")
    a = g.get("adjoint")
    if a:
        lines.append(
            f"   same process, interleaved: forward {a['forward_s']:.2f} s; value+grad with "
            f"per-step checkpoint (today) {a['checkpoint_s']:.2f} s = x{a['ratio_checkpoint']:.2f}"
            f", with the discrete adjoint (checkpoint='adjoint') {a['adjoint_s']:.2f} s = "
            f"x{a['ratio']:.2f} (target <= 3)"
            + (f"; by this process's CPU time x{a['cpu_ratio_checkpoint']:.2f} and "
               f"x{a['cpu_ratio']:.2f}" if "cpu_ratio" in a else "")
            + f", memory {a['peak_memory_bytes'] / 2**20:.0f} MiB"
            f" per device, gradient max rel. diff {a['grad_max_rel_diff']:.1e}; XLA ops per "
            f"run-step {a['xla_ops_per_step_loops']}")
    lines.append(
        f"   XLA ops per run-step, time loops: forward {g['xla_ops_per_step_forward_loops']}, "
        f"value+grad {g['xla_ops_per_step_value_and_grad_loops']}")
    lines.append(f"4. baselines ({b['vehicle']}, {b['terrain']}, {b['speed_mph']:g} mph, "
                 f"{'the whole run' if b['whole_run'] else 'its first'} {b['simulated_s']:.2f} "
                 "s); error vs the reference (absorbed power / RMS / peak):")
    for key in ("reference", "ridejax_rk4", "solve_ivp_rk45_rtol1e-6",
                "solve_ivp_rk45_rtol1e-7", "numpy_rk4"):
        v = b.get(key)
        if not v:
            continue
        if v.get("available") is False:
            lines.append(f"   {key}: not available ({v.get('note')})")
            continue
        e = v.get("errors")
        err = ("(the reference)" if key == "reference" else
               "n/a" if not e else " / ".join(f"{e[k]:+.1e}" for k in
                                              ("absorbed_power_w", "rms_g", "peak_g")))
        lines.append(f"   {key:<24} {v['wall_s'] * 1e3:10.1f} ms  "
                     f"{v['simulated_s_per_s']:9.3g} sim-s/s   {err}")
    ra = r["ratios"]
    lines.append("5. ratios (ridejax batched per-run throughput, simulated s per wall s, over "
                 "each baseline's; single run in brackets):")
    for key in ("solve_ivp", "solve_ivp_rtol1e-7", "numpy_rk4", "reference"):
        a, c = ra.get(f"per_run_throughput_vs_{key}"), ra.get(f"single_run_vs_{key}")
        if a is not None:
            lines.append(f"   vs {key:<20} {a:10.3g}x   [{_g(c)}x]")
    f = r["flops"]
    for name in t:
        fv = f.get(name)
        if fv:
            lines.append(
                f"   {name}: {fv['xla_ops_per_step']:.0f} XLA ops per system-step "
                f"(model {fv['model_flops_per_step']}), {fv['achieved_flops'] / 1e9:.2f} "
                f"GFLOP/s = {_g(fv['fraction_of_peak'], '.1%')} of peak "
                f"{_g((f['peak_fp64_flops'] or 0) / 1e9, '.1f')} GFLOP/s ({f['peak_how']})")
    if r.get("process"):
        from .bench_process import format_process

        lines += format_process(r["process"])
    lines.append(f"(elapsed {r['elapsed_s']:.0f} s)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m ridejax.bench``: the worker entry point (the CLI is ``ridejax bench``)."""
    p = argparse.ArgumentParser(prog="python -m ridejax.bench")
    p.add_argument("--worker", action="store_true")
    p.add_argument("--sizes", default="full", choices=("full", "quick", "tiny"))
    p.add_argument("--sections", default=",".join(SECTIONS))
    p.add_argument("--result", required=True)
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    return _worker(args)


if __name__ == "__main__":
    sys.exit(main())
