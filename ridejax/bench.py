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
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from .bench_baselines import baselines
from .bench_machine import machine, peak_fp64
from .bench_report import flops_summary, format_report, ratios
from .bench_runs import Progress, flops, gradient, gradient_rss, single_run, throughput
from .bench_sizes import FIGURE_KEYS, FULL, QUICK, TINY, Sizes
from .xla_options import FAST_CPU_LOOPS_FLAG

__all__ = ["Sizes", "FULL", "QUICK", "TINY", "TUNED_XLA_FLAGS", "machine", "peak_fp64",
           "run_bench", "format_report", "FIGURE_KEYS"]

TUNED_XLA_FLAGS = (FAST_CPU_LOOPS_FLAG,)
"""XLA options the bench sets (besides one device per core): hoist the time loop whole."""


# -- the worker and the driver ----------------------------------------------------------

SECTIONS = ("single", "throughput:m151a1", "throughput:tracked6", "gradient", "baselines",
            "flops")
"""The worker's sections, in order (baselines needs single; flops needs throughput)."""


def _worker(args) -> int:
    import jax

    sizes = {"full": FULL, "quick": QUICK, "tiny": TINY}[args.sizes]
    if os.environ.get("RIDEJAX_BENCH_CHUNK"):  # experiments: override the chunk size
        sizes = Sizes(**{**asdict(sizes), "chunk": int(os.environ["RIDEJAX_BENCH_CHUNK"])})
    progress = Progress(args.quiet)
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
    report["ratios"] = ratios(report)
    report["flops"] = flops_summary(report, main["flops_count"])
    report["process"] = None
    if sizes_name != "tiny":
        from .bench_process import process_figures

        report["process"] = process_figures(
            full=sizes_name == "full", repeats=2 if sizes_name == "full" else 1,
            progress=None if quiet else Progress())
    report["elapsed_s"] = time.perf_counter() - t0
    return report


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
