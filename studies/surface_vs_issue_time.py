"""The 10 x 30 surface as a whole process: this checkout against the code of another commit.

Issue 12 asks for an empty-cache ``ridejax surface m151a1 --terrain terrains/random
--speeds 2:1:31`` at <= 1/3 of "today's path", the code of the day it was filed.  ``ridejax
bench`` section 6 times that code once in its run
(:func:`ridejax.bench_process.issue_time_code`); this script runs it in several rounds:
``--old`` extracted by ``git archive`` (default ``d3e6546``, the last commit before issue
12's first change), its surface with no cache (it had none), beside this checkout's
surface with an empty cache and again warm, in alternated rounds, each a
fresh process.  It also checks that both print the same 6 W speeds.

    python studies/surface_vs_issue_time.py [--old REV] [--rounds N]

Prints each process's wall and CPU seconds and the ratios per round; the start-up unit
(``python -c "import jax; jax.numpy.zeros(1).block_until_ready()"``) is timed in each
round too.  Compare only within one run (the box's load moves every figure).
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ridejax.bench_process import ISSUE_TIME_COMMIT, issue_time_code

REPO = Path(__file__).resolve().parents[1]
ARGS = ["surface", "m151a1", "--terrain", "terrains/random", "--speeds", "2:1:31"]


def _timed(cmd, cwd, env) -> tuple[float, float, str]:
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                       stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode:
        sys.exit(f"{' '.join(cmd)} (in {cwd}) exited {p.returncode}:\n{p.stderr[-2000:]}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p.stdout


def _limits(text: str) -> list[str]:
    """The 6 W lines of a surface printout (speeds to 0.01 mph)."""
    block = text.split("6 W SPEED PER TERRAIN", 1)[-1]
    return [re.sub(r"\s+", " ", x.strip()) for x in block.splitlines()
            if re.match(r"\s+RAND\d+", x)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", default=ISSUE_TIME_COMMIT)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    base = {k: v for k, v in os.environ.items()
            if not k.startswith(("RIDEJAX_", "JAX_", "PYTHONPATH", "XLA_"))}
    py = sys.executable
    with tempfile.TemporaryDirectory(prefix="ridejax-ab-") as tmp:
        old = issue_time_code(tmp, a.old)
        if old is None:
            sys.exit(f"no git checkout holding {a.old}")
        for r in range(1, a.rounds + 1):
            unit = _timed([py, "-c", "import jax; jax.numpy.zeros(1).block_until_ready()"],
                          REPO, base)[0]
            cache = Path(tmp) / f"cache{r}"
            ow, oc, otext = _timed([py, "-m", "ridejax.cli", *ARGS], old,
                                   {**base, "PYTHONPATH": str(old), "RIDEJAX_CACHE": "0"})
            cw, cc, ctext = _timed([py, "-m", "ridejax.cli", *ARGS, "--no-progress"], REPO,
                                   {**base, "PYTHONPATH": str(REPO),
                                    "RIDEJAX_CACHE_DIR": str(cache)})
            ww, wc, _ = _timed([py, "-m", "ridejax.cli", *ARGS, "--no-progress"], REPO,
                               {**base, "PYTHONPATH": str(REPO),
                                "RIDEJAX_CACHE_DIR": str(cache)})
            same = _limits(otext) == _limits(ctext)
            print(f"round {r}: unit {unit:.2f} s | {a.old} (no cache) {ow:.2f} s wall, "
                  f"{oc:.1f} CPU-s | this, empty cache {cw:.2f} s, {cc:.1f} CPU-s "
                  f"(/old {cw / ow:.2f} wall, {cc / oc:.2f} CPU) | warm {ww:.2f} s = "
                  f"{ww / unit:.2f} units, {wc:.1f} CPU-s (/old {ww / ow:.2f}) | "
                  f"6 W speeds {'the same' if same else 'DIFFER'}", flush=True)
            if not same:
                print("\n".join(_limits(otext)), "\n--\n", "\n".join(_limits(ctext)))


if __name__ == "__main__":
    main()
