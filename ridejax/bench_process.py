"""What a user waits for: whole ``ridejax`` processes from the shell, cold and warm.

The kernel figures of :mod:`ridejax.bench` say how fast the simulation is; a user waits
for a whole process: Python and JAX start-up, tracing, compiling (or loading from the
persistent cache, :func:`ridejax.xla_options.use_compilation_cache`), the runs and the
output.  This module times whole processes, each a fresh ``python -m ridejax.cli``
(what the ``ridejax`` console script runs), with its own cache folder:

* **unit**: ``python -c "import jax; jax.numpy.zeros(1).block_until_ready()"``, the
  start-up floor every figure is divided by (about 1 s on an idle 2-core box when issue
  12 was filed; 0.4-0.7 s once ml_dtypes 0.7.0's ~0.8 s import was excluded), with the
  time ``import ml_dtypes`` takes in it printed beside;
* ``ridejax ride`` (Appendix I): cold (an empty cache), warm (the same cache again),
  and with the cache off;
* ``ridejax surface m151a1 --terrain terrains/random --speeds 2:1:31`` (10 x 30): empty
  cache, warm, and the pre-0.2 path (every run padded to the longest, a static step
  count: ``RIDEJAX_SWEEP_PADDED=1``, and no cache), with the executed / useful steps;
* in a git checkout, the same surface by the code of the day issue 12 was filed
  (:data:`ISSUE_TIME_COMMIT`, its "today's path": extracted read-only by ``git archive``
  into a temporary folder, run with no cache, as it had none), beside this code's
  empty-cache surface of the same run: the issue's ``<= 1/3``;
* the same 10 courses at 100 speeds (2-31 mph), warm, against the 10 x 30;
* compile time against the wheel count: one ``ridejax.ride`` of the Appendix I jeep and
  of the same jeep with 12 wheels a side (:func:`spread_wheels`), each in a fresh
  process with the cache off, XLA's compile seconds as JAX reports them
  (:func:`ridejax.xla_options.compile_stats`).

Each warm figure is the best of ``repeats`` processes; so are the surface's empty-cache
figure (each process with a fresh folder) and the issue-time path's, run alternately
(single processes put that ratio at 0.32 and at 0.38 thirteen minutes apart on
2026-12-18); the other cold ones are single.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["process_figures", "format_process", "spread_wheels", "issue_time_code",
           "TARGETS", "ISSUE_TIME_COMMIT"]

TARGETS = {"ride_warm_units": 2.0, "surface_warm_units": 3.0, "surface_cold_units": 10.0,
           "surface_vs_issue_time": 1 / 3,
           "surface_100_vs_30": 2.5, "executed_over_useful": 1.10,
           "compile_12_wheels_vs_jeep": 1.5}
"""Issue 12's targets, in start-up units or as ratios."""

ISSUE_TIME_COMMIT = "d3e6546"
"""The last commit before issue 12's first change: the path its targets compare with."""

_REPO = Path(__file__).resolve().parents[1]


def issue_time_code(folder, commit: str = ISSUE_TIME_COMMIT) -> Path | None:
    """The package and terrains of ``commit`` (default :data:`ISSUE_TIME_COMMIT`),
    extracted into ``folder`` (``git archive``: the checkout is only read), or None
    outside a git checkout that holds that commit.  Run it as ``python -m ridejax.cli``
    with the returned folder as the working directory (so that its ``ridejax`` is the one
    imported)."""
    import io
    import tarfile

    try:
        blob = subprocess.run(["git", "-C", str(_REPO), "archive", "--format=tar",
                               commit, "ridejax", "terrains"], capture_output=True,
                              check=True, timeout=120, stdin=subprocess.DEVNULL).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    dest = Path(folder) / "issue-time"
    dest.mkdir()
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        try:
            tar.extractall(dest, filter="data")
        except TypeError:  # a Python without extraction filters (3.11.0-3.11.3)
            tar.extractall(dest)  # noqa: S202 - our own repository's archive
    return dest


def spread_wheels(vehicle, n: int):
    """A two-axle vehicle with ``n`` wheels a side spread evenly over its wheelbase: the
    front half with the front wheel's curves, the rear half with the rear's, each of
    ``2 / n`` of its weight (a stand-in for a many-wheeled vehicle of the same mass)."""
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    front, rear = vehicle.wheels
    xs = np.linspace(float(front.x), float(rear.x), n)
    wheels = tuple(eqx.tree_at(lambda w: (w.x, w.weight), base,
                               (jnp.asarray(x), base.weight * 2 / n))
                   for base, x in ((front if i < n / 2 else rear, x) for i, x in enumerate(xs)))
    return eqx.tree_at(lambda v: v.wheels, vehicle, wheels)


_COMPILE_SCRIPT = """
import json, sys, time
import ridejax
from ridejax.bench_process import spread_wheels
from ridejax.xla_options import compile_stats
veh = ridejax.load_vehicle("m151a1")
n = int(sys.argv[1])
veh = veh if n == 2 else spread_wheels(veh, n)
stats = compile_stats()
t0, c0 = time.perf_counter(), time.process_time()
ridejax.ride(veh, ridejax.load_terrain("BUMPS3"), 10.0)
print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                  "compile_s": stats.compile_s, "trace_s": stats.trace_s,
                  "lower_s": stats.lower_s}))
"""


def _compile_figure(n_wheels: int, env: dict) -> dict:
    _, text = _timed([sys.executable, "-c", _COMPILE_SCRIPT, str(n_wheels)],
                     {**env, "RIDEJAX_CACHE": "0"}, capture=True)
    return json.loads(text.strip().splitlines()[-1])


def _terrains() -> str:
    from .catalog import catalog_dir

    return str(Path(catalog_dir()) / "random")


def _timed(cmd: list[str], env: dict, *, capture: bool = False,
           cwd=None) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, cwd=cwd)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: "
                           f"{proc.stderr.strip()[-400:]}")
    return wall, proc.stdout if capture else ""


def _ml_dtypes_import(py: str, env: dict) -> dict:
    """``{"version", "import_s"}``: ``import ml_dtypes`` (after numpy) in a fresh process.

    Part of every JAX process's start-up, the unit's included: 0.7.0 took 0.7-1.1 s of it
    on the bench box (excluded in pyproject.toml), 0.6.0 15 ms; printed so that the unit
    can be read and a slow release seen."""
    code = ("import time, numpy; t = time.perf_counter(); import ml_dtypes; "
            "print(ml_dtypes.__version__, time.perf_counter() - t)")
    p = subprocess.run([py, "-c", code], env=env, capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, check=True)
    version, secs = p.stdout.split()
    return {"version": version, "import_s": float(secs)}


def _best(cmd, env, repeats: int) -> float:
    return min(_timed(cmd, env)[0] for _ in range(max(1, repeats)))


def process_figures(*, repeats: int = 2, full: bool = True, progress=None) -> dict:
    """Time whole processes (see the module docstring); returns seconds and ratios.

    Args:
        repeats: processes per warm figure (the best is kept).
        full: also the surfaces (about a minute or two more); else ``ride`` only.
        progress: a callable taking one line, or None.
    """
    say = progress or (lambda msg: None)
    py = sys.executable
    cli = [py, "-m", "ridejax.cli"]
    base = {k: v for k, v in os.environ.items() if not k.startswith("RIDEJAX_")}
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="ridejax-bench-cache-") as tmp:
        def env(name: str, **extra) -> dict:
            return {**base, "RIDEJAX_CACHE_DIR": str(Path(tmp) / name), **extra}

        unit = _best([py, "-c", "import jax; jax.numpy.zeros(1).block_until_ready()"],
                     base, repeats + 1)
        out["unit_s"] = unit
        out["ml_dtypes"] = _ml_dtypes_import(py, base)
        say(f"start-up unit {unit:.2f} s (import ml_dtypes {out['ml_dtypes']['import_s']:.2f}"
            f" s)")
        out["ride_cold_s"] = _timed(cli + ["ride"], env("ride"))[0]
        out["ride_warm_s"] = _best(cli + ["ride"], env("ride"), repeats)
        out["ride_no_cache_s"] = _timed(cli + ["ride", "--no-cache"], env("ride"))[0]
        say(f"ride: cold {out['ride_cold_s']:.2f} s, warm {out['ride_warm_s']:.2f} s, "
            f"no cache {out['ride_no_cache_s']:.2f} s")
        if full:
            grid = ["surface", "m151a1", "--terrain", _terrains(), "--no-progress"]
            w, text = _timed(cli + grid + ["--speeds", "2:1:31", "--json"], env("surface"),
                             capture=True)
            out["surface_cold_s"] = w
            rep = json.loads(text)["terrains"]
            out["executed_over_useful"] = rep["executed_steps"] / rep["useful_steps"]
            out["surface_refine_runs"] = rep["refine_runs"]
            out["surface_warm_s"] = _best(cli + grid + ["--speeds", "2:1:31"],
                                          env("surface"), repeats)
            out["surface_padded_s"] = _timed(
                cli + grid + ["--speeds", "2:1:31", "--no-cache"],
                env("padded", RIDEJAX_SWEEP_PADDED="1"))[0]
            old = issue_time_code(tmp)
            if old is not None:
                # Its own code and settings only (it had no cache and no RIDEJAX_ options).
                bare = {k: v for k, v in base.items()
                        if not k.startswith(("JAX_", "XLA_", "PYTHONPATH"))}
                then = cli + ["surface", "m151a1", "--terrain", "terrains/random",
                              "--speeds", "2:1:31"]
                # Alternated, the best of each (as the warm figures): one empty-cache
                # process each side is at the mercy of the box's speed that minute.
                olds = []
                for k in range(max(1, repeats)):
                    olds.append(_timed(then, {**bare, "RIDEJAX_CACHE": "0"}, cwd=old)[0])
                    if k + 1 < max(1, repeats):
                        out["surface_cold_s"] = min(out["surface_cold_s"], _timed(
                            cli + grid + ["--speeds", "2:1:31"], env(f"surface-cold{k}"))[0])
                out["surface_issue_time_s"] = min(olds)
            speeds100 = ",".join(f"{v:.4f}" for v in
                                 [2 + 29 * k / 99 for k in range(100)])
            _timed(cli + grid + ["--speeds", speeds100], env("surface"))  # its own compile
            out["surface_100_warm_s"] = _best(cli + grid + ["--speeds", speeds100],
                                              env("surface"), repeats)
            say(f"surface 10 x 30: empty cache {out['surface_cold_s']:.2f} s, warm "
                f"{out['surface_warm_s']:.2f} s, padded path {out['surface_padded_s']:.2f} s;"
                f" 10 x 100 warm {out['surface_100_warm_s']:.2f} s")
        jeep, many = _compile_figure(2, base), _compile_figure(12, base)
        out["compile_jeep"], out["compile_12_wheels"] = jeep, many
        say(f"compile (cache off): jeep {jeep['compile_s']:.2f} s, 12 wheels a side "
            f"{many['compile_s']:.2f} s")
    u = out["unit_s"]
    out["ratios"] = {"ride_warm_units": out["ride_warm_s"] / u,
                     "compile_12_wheels_vs_jeep": (out["compile_12_wheels"]["compile_s"]
                                                   / out["compile_jeep"]["compile_s"]),
                     "ride_cold_units": out["ride_cold_s"] / u,
                     "ride_cold_vs_no_cache": out["ride_cold_s"] / out["ride_no_cache_s"]}
    if full:
        out["ratios"].update({
            "surface_warm_units": out["surface_warm_s"] / u,
            "surface_cold_units": out["surface_cold_s"] / u,
            "surface_vs_padded": out["surface_cold_s"] / out["surface_padded_s"],
            **({"surface_vs_issue_time": out["surface_cold_s"] / out["surface_issue_time_s"]}
               if "surface_issue_time_s" in out else {}),
            "surface_100_vs_30": out["surface_100_warm_s"] / out["surface_warm_s"],
            "executed_over_useful": out["executed_over_useful"]})
    return out


def format_process(p: dict) -> list[str]:
    """Lines for the bench report."""
    r = p["ratios"]

    def mark(key, value):
        t = TARGETS.get(key)
        return "" if t is None else (f" (target <= {t:.3g}{'' if value <= t else ', NOT MET'})")

    ml = p.get("ml_dtypes")
    of_it = ("" if ml is None else
             f"; of every start-up, import ml_dtypes {ml['version']} {ml['import_s']:.2f} s")
    lines = [f"6. whole processes (python -m ridejax.cli, own cache folder; unit = python -c "
             f"'import jax; jax.numpy.zeros(1)' = {p['unit_s']:.2f} s{of_it}):",
             f"   ride (Appendix I): warm {p['ride_warm_s']:.2f} s = "
             f"{r['ride_warm_units']:.2f} units{mark('ride_warm_units', r['ride_warm_units'])}; "
             f"cold {p['ride_cold_s']:.2f} s; cache off {p['ride_no_cache_s']:.2f} s",
             f"   compile of one ride (cache off), 12 wheels a side / the jeep's 2: "
             f"{p['compile_12_wheels']['compile_s']:.2f} s / {p['compile_jeep']['compile_s']:.2f}"
             f" s = {r['compile_12_wheels_vs_jeep']:.2f}"
             f"{mark('compile_12_wheels_vs_jeep', r['compile_12_wheels_vs_jeep'])}; trace + "
             f"lower {p['compile_12_wheels']['trace_s'] + p['compile_12_wheels']['lower_s']:.2f}"
             f" s / {p['compile_jeep']['trace_s'] + p['compile_jeep']['lower_s']:.2f} s",
             # XLA's compile seconds are wall time and swing with the load; the process's
             # CPU over the whole first ride (trace, compile, run) is the steadier figure.
             f"   CPU of that whole first ride, 12 wheels a side / the jeep's: "
             f"{p['compile_12_wheels']['cpu_s']:.2f} s / {p['compile_jeep']['cpu_s']:.2f} s"
             f" = {p['compile_12_wheels']['cpu_s'] / p['compile_jeep']['cpu_s']:.2f}"]
    if "surface_warm_s" in p:
        lines += [
            f"   surface 10 x 30: warm {p['surface_warm_s']:.2f} s = "
            f"{r['surface_warm_units']:.2f} units"
            f"{mark('surface_warm_units', r['surface_warm_units'])}; "
            f"empty cache {p['surface_cold_s']:.2f} s = {r['surface_cold_units']:.2f} units"
            f"{mark('surface_cold_units', r['surface_cold_units'])}",
            # Not the issue's comparator: today's code with every run padded and no cache
            # keeps every other cut (tracing, the eager programs), so it is the stricter one.
            f"   surface 10 x 30, empty cache / today's code padded, without cache "
            f"({p['surface_padded_s']:.2f} s): {r['surface_vs_padded']:.2f}",
            *([f"   surface 10 x 30, empty cache / the code of the day issue 12 was filed "
               f"({ISSUE_TIME_COMMIT}, no cache: {p['surface_issue_time_s']:.2f} s): "
               f"{r['surface_vs_issue_time']:.2f}"
               f"{mark('surface_vs_issue_time', r['surface_vs_issue_time'])}"]
              if "surface_vs_issue_time" in r else
              ["   (the code of the day issue 12 was filed: not timed, no git checkout "
               f"holding {ISSUE_TIME_COMMIT})"]),
            f"   surface 10 x 100 / 10 x 30, warm: {p['surface_100_warm_s']:.2f} s, "
            f"{r['surface_100_vs_30']:.2f}{mark('surface_100_vs_30', r['surface_100_vs_30'])}",
            f"   executed / useful steps, 10 x 30: {r['executed_over_useful']:.3f}"
            f"{mark('executed_over_useful', r['executed_over_useful'])}; refinement "
            f"{p['surface_refine_runs']} runs, no compile"]
    return lines
