"""Issue 13, the cost item: forward vs value+gradient candidates, timed in one process.

Bench item 3's setup (:func:`ridejax.bench_runs.gradient_setup`: m151a1, 20 breakpoints,
``DEFAULT_SMOOTHING``, ``save="driver"``, absorbed power, vmap over the runs, 2 CPU
devices, the loop flag), every program compiled once, then interleaved rounds; the
minimum per program of wall time and of this process's CPU time (``time.process_time``:
stable under a shared machine's load, see ``studies/benchmarks.md``, "Issue 13").

    PYTHONPATH=. python studies/issue13_harness.py RUNS SECONDS ROUNDS CANDIDATES

``CANDIDATES``: comma-separated ``checkpoint`` values (``True``, ``False``, an int,
``adjoint``).  The variants of the second issue-13 session (``adjoint@old``,
``adjoint@fused:barrier=fine``, ``adjoint@old+dot``, ...) select code that exists only in
commit 05316a3 of branch ``adjoint`` (reverted after it; check that commit out to rerun
them); elsewhere the suffixes are ignored.  Extra XLA flags: ``EXTRA_XLA``.
"""

import os
import sys
import time

NDEV = 2
os.environ["XLA_FLAGS"] = (
    os.environ.get("EXTRA_XLA", "") + f" --xla_force_host_platform_device_count={NDEV} "
    "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000")

import jax  # noqa: E402
import numpy as np  # noqa: E402

from ridejax.bench_flops import hlo_loop_ops  # noqa: E402
from ridejax.bench_runs import gradient_setup  # noqa: E402
from ridejax.bench_sizes import Sizes  # noqa: E402

jax.config.update("jax_enable_x64", True)


def _checkpoint(name: str):
    base = name.split("@")[0]
    if base in ("True", "False"):
        return base == "True"
    return int(base) if base.isdigit() else base


def _flat(g):
    return np.concatenate([np.ravel(x) for x in jax.tree.leaves(g)])


def main(runs: int, seconds: float, rounds: int, cands: list[str]) -> None:
    sizes = Sizes(1, 1, seconds, 64, 2, runs, 1, None, False, False)
    params, roads, speeds, fwd, _, _, n_steps, n_runs = gradient_setup(sizes)
    progs = {"fwd": fwd}
    for c in cands:
        progs[c] = gradient_setup(sizes, checkpoint=_checkpoint(c))[4]
    comp = {}
    for k, f in progs.items():
        # The variant is read when the program is traced (at lower).
        if "@" in k:
            os.environ["RIDEJAX_ADJ_VARIANT"] = k.split("@")[1].split("+")[0]
        os.environ["RIDEJAX_ADJ_DOT"] = "1" if k.endswith("+dot") else "0"
        t = time.perf_counter()
        comp[k] = f.lower(params, roads, speeds).compile()
        print(f"compile {k}: {time.perf_counter() - t:.1f} s", flush=True)
    outs = {k: jax.block_until_ready(c(params, roads, speeds)) for k, c in comp.items()}
    ref = _flat(outs[cands[0]][1])
    for k in cands:
        v, g = outs[k]
        print(f"{k}: value diff {np.max(np.abs(np.asarray(v) - np.asarray(outs['fwd']))):.2e}"
              f", grad max rel. diff vs {cands[0]} "
              f"{np.max(np.abs(_flat(g) - ref)) / np.max(np.abs(ref)):.2e}")
    wall = dict.fromkeys(comp, float("inf"))
    cpu = dict.fromkeys(comp, float("inf"))
    for r in range(rounds):
        for k, c in comp.items():
            t, p = time.perf_counter(), time.process_time()
            jax.block_until_ready(c(params, roads, speeds))
            wall[k] = min(wall[k], time.perf_counter() - t)
            cpu[k] = min(cpu[k], time.process_time() - p)
        for name, best in (("wall", wall), ("cpu", cpu)):
            print(f"round {r} load {os.getloadavg()[0]:.1f} {name}: " + "  ".join(
                f"{k} {best[k]:.3f}" + ("" if k == "fwd" else f" (x{best[k] / best['fwd']:.2f})")
                for k in comp), flush=True)
    for k, c in comp.items():
        loops = hlo_loop_ops(c.as_text(), n_steps)
        per = sorted((round(sum(v.values()) / (n_runs // NDEV)) for v in loops.values()),
                     reverse=True)
        temp = c.memory_analysis().temp_size_in_bytes / 2**20
        print(f"{k}: loop ops per run-step {per}, XLA temp {temp:.1f} MiB")


if __name__ == "__main__":
    main(int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(","))
