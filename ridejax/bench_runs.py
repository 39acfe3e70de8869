"""The measured benchmarks of ``ridejax bench`` (worker side): items 1-3 and 5.

:func:`single_run` (compile time and latency of one run), :func:`throughput` (batched
system-steps per second), :func:`gradient` and :func:`gradient_rss` (value-and-gradient
time and memory, beside the discrete adjoint), :func:`flops` (the counts of
:mod:`ridejax.bench_flops` per system-step), with the measurement helpers the baselines
(:mod:`ridejax.bench_baselines`) share.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

from .bench_flops import hlo_loop_ops, jaxpr_step_flops
from .bench_sizes import RANDOM_TERRAINS, Sizes

# -- measurement helpers (worker side) ---------------------------------------------------


class Progress:
    def __init__(self, quiet: bool = False):
        self.t0 = time.perf_counter()
        self.quiet = quiet

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"  [{time.perf_counter() - self.t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)


def best_of(fn, reps: int) -> tuple[float, list[float]]:
    import jax

    times = []
    for _ in range(max(1, reps)):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times), times


def classic_metrics(a, valid=None, dt: float = 1e-3) -> dict:
    import jax.numpy as jnp

    from . import metrics

    a = jnp.asarray(a)
    return {"absorbed_power_w": float(metrics.absorbed_power_w(a, dt, valid)),
            "rms_g": float(metrics.rms_g(a, valid)),
            "peak_g": float(metrics.peak_g(a, valid))}


def errors_against(m: dict, ref: dict) -> dict:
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
    best, times = best_of(lambda: compiled(veh, road, speed), sizes.latency_reps)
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


def gradient_setup(sizes: Sizes, checkpoint=True):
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

    params, roads, speeds, fwd, vg, n_params, n_steps, runs = gradient_setup(sizes)
    t0 = time.perf_counter()
    c_fwd = fwd.lower(params, roads, speeds).compile()
    t1 = time.perf_counter()
    c_vg = vg.lower(params, roads, speeds).compile()
    t2 = time.perf_counter()
    value = c_fwd(params, roads, speeds)
    val2, grads = c_vg(params, roads, speeds)
    t_fwd, _ = best_of(lambda: c_fwd(params, roads, speeds), sizes.repeats + 1)
    t_vg, _ = best_of(lambda: c_vg(params, roads, speeds), sizes.repeats + 1)
    mem = c_vg.memory_analysis()
    mem_fwd = c_fwd.memory_analysis()
    local = runs // len(jax.devices())

    def loop_ops(compiled):
        # Ops per run-step of each time loop (the profile behind the ratio).
        loops = hlo_loop_ops(compiled.as_text(), n_steps)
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
    *_, vg_adj, _, _, _ = gradient_setup(sizes, checkpoint="adjoint")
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
        t = best_of(lambda: compiled(params, roads, speeds), 1)[0]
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

    params, roads, speeds, _, vg, _, n_steps, runs = gradient_setup(sizes)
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

def flops(sizes: Sizes, progress, ctx: dict) -> dict:
    """Flops per system-step: XLA's optimized loop bodies (item 2's kernels) and the jaxpr."""
    import jax

    from . import sweep
    from .catalog import load_vehicle

    out = {}
    for key in [k for k in ctx if k.startswith("hlo:")]:
        hlo, local_batch, n_steps = ctx[key]
        name = key[4:]
        loops = hlo_loop_ops(hlo, n_steps)
        per = {k: {op: c / local_batch for op, c in v.items()} for k, v in loops.items()}
        totals = sorted((sum(v.values()) for v in per.values()), reverse=True)
        veh = load_vehicle(name)
        roads, _ = _pairs(veh, 1)
        model = jaxpr_step_flops(veh, roads[0], 16)
        out[name] = {"xla_ops_per_step": sum(totals),
                     "xla_ops_per_step_simulate": totals[0] if totals else None,
                     "xla_loops": len(totals), "xla_ops_by_loop": per,
                     "model_flops_per_step": sum(model.values()), "model_flops_by_kind": model}
        progress(f"flops {name}: XLA {sum(totals):.0f} ops per run-step "
                 f"({len(totals)} loops), model {sum(model.values())}")
    del jax, sweep
    return out
