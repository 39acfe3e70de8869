"""1 -> 2 process scaling of a distributed surface on this machine, in one run.

Runs the same speed-limit surface (:func:`ridejax.speed_limit.speed_limit_surface`) as
one process with one CPU device, as two processes with one device each (localhost
coordinator, a free port, :func:`ridejax.distributed.initialize`), and, for comparison,
as one process with two devices.  Each process solves
the surface twice and times the second solve (same shapes: no tracing or compiling, so
what is timed is the grid and its refinement, with the per-chunk gather across
processes); the first solve compiles.  Prints both times, their ratio (the speed-up), and
the load average, because on a shared box the other processes' load is part of what was
measured.  Checks that the layouts give the same limit speeds within the refinement's
tolerance (1e-3 mph: the chunks are cut differently for 1 and 2 devices, and a run whose
RK4 stage lands on a table point can differ by ~1e-5 between batches, which can move
the refinement's path).

    python studies/distributed_scaling.py [--speeds 2:1:31] [--terrain terrains/random]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_WORKER = """
import json, sys, time
from ridejax import distributed, xla_options
out, terrain, speeds, cluster = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
xla_options.use_fast_cpu_loops()  # as the command line does
if cluster:
    distributed.initialize(cluster[0], int(cluster[1]), int(cluster[2]), timeout_s=120)
import jax
jax.config.update("jax_enable_x64", True)
from ridejax.commands._shared import terrain_files
from ridejax.catalog import load_terrain, load_vehicle
from ridejax.speed_limit import speed_limit_surface
from ridejax.sweep import parse_speeds
veh = load_vehicle("m151a1")
ters = [load_terrain(str(f)) for f in terrain_files(terrain)]
v = parse_speeds(speeds)
speed_limit_surface(veh, ters, v)  # compiles
t0 = time.perf_counter()
s = speed_limit_surface(veh, ters, v)
wall = time.perf_counter() - t0
if distributed.is_main():
    with open(out, "w") as f:
        json.dump({"wall_s": wall, "devices": len(jax.devices()), "runs": len(ters) * v.size,
                   "chunks": s.grid.chunks_total, "chunk_size": s.grid.chunk_size,
                   "refine_runs": s.crossings.refine_runs,
                   "limits": [float(x) for x in s.crossings.speed_mph]}, f)
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _run(n_proc: int, args, out: Path, devices: int = 1) -> dict:
    flags = [p for p in os.environ.get("XLA_FLAGS", "").split() if "device_count" not in p]
    env = dict(os.environ, XLA_FLAGS=" ".join(
        [*flags, f"--xla_force_host_platform_device_count={devices}"]))
    port = _port()
    procs = []
    try:
        for i in range(n_proc):
            cluster = [] if n_proc == 1 else [f"localhost:{port}", str(n_proc), str(i)]
            procs.append(subprocess.Popen(
                [sys.executable, "-c", _WORKER, str(out), args.terrain, args.speeds,
                 *cluster], env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, text=True, start_new_session=True))
        for i, p in enumerate(procs):
            _, err = p.communicate(timeout=1800)
            if p.returncode != 0:
                raise SystemExit(f"process {i} of {n_proc}: exit {p.returncode}\n{err[-2000:]}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="m151a1")
    ap.add_argument("--terrain", default="terrains/random")
    ap.add_argument("--speeds", default="2:1:31")
    args = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, n, d in (("1x1", 1, 1), ("2x1", 2, 1), ("1x2", 1, 2)):
            res[key] = r = _run(n, args, Path(tmp, f"out{key}.json"), d)
            print(f"{n} process(es) x {d} device(s): {r['runs']} runs in {r['chunks']} "
                  f"chunk(s) of {r['chunk_size']}, {r['refine_runs']} refinement runs; "
                  f"surface (grid and refinement, compiled) {r['wall_s']:.2f} s", flush=True)
    diff = max(abs(x - y) if math.isfinite(x) or math.isfinite(y) else 0.0
               for k in ("2x1", "1x2")
               for x, y in zip(res["1x1"]["limits"], res[k]["limits"], strict=True))
    print(f"speed-up 1 -> 2 processes: {res['1x1']['wall_s'] / res['2x1']['wall_s']:.2f} x "
          f"(1 -> 2 devices in one process, for comparison: "
          f"{res['1x1']['wall_s'] / res['1x2']['wall_s']:.2f} x); limit speeds agree to "
          f"{diff:.1e} mph (refinement tolerance 1e-3); load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    if not diff <= 1e-3:
        raise SystemExit("the layouts gave different limit speeds")


if __name__ == "__main__":
    main()
