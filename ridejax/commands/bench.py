"""``ridejax bench``: how fast ridejax runs on this machine, against the usual baselines."""

from __future__ import annotations

import json
import sys

from ._shared import add_force, guard

HELP = "benchmarks on this machine: single-run latency, batched throughput, gradient " \
       "cost, and solve_ivp / NumPy RK4 / CasADi baselines"

DESCRIPTION = """\
Measures, on this machine, in float64 with the full nonlinear model: (1) compile time
and latency of one run (the Appendix I jeep over BUMPS3 at 10 mph); (2) batched
throughput, system-steps/s and simulated s per s, of 1000 runs of 20 s (10 random
terrains x 100 speeds) for the jeep and the six-wheel tracked6; (3) value-and-gradient
of absorbed power w.r.t. every spring and damper breakpoint over the forward time, with
its memory, for 64 runs; (4) the same run by scipy solve_ivp (RK45), a NumPy RK4 loop
and the CasADi reference path, each with its error against the reference; (5) the
ratios, and the fraction of the CPU's peak float64 rate reached.  Measurements run in
child processes with one XLA device per core and XLA's small-while-loop hoisting on
(see ridejax.bench).  The full run prints its expected duration and its progress."""


def add_parser(sub):
    p = sub.add_parser("bench", help=HELP, description=DESCRIPTION)
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true",
                      help="small sizes: every figure, in under a minute")
    size.add_argument("--tiny", action="store_true", help="smallest sizes (a smoke test)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--out", help="also write the JSON report to this file")
    p.add_argument("--xla-defaults", action="store_true",
                   help="measure with XLA's default flags only (no loop hoisting)")
    p.add_argument("--no-defaults-pass", action="store_true",
                   help="skip the comparison pass with XLA's default flags")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_force(p, "the --out file")
    return p


def run(args) -> int:
    from .. import bench
    from .._io import atomic_write_text

    guard(args, {"--out": args.out})
    name = "tiny" if args.tiny else "quick" if args.quick else "full"
    sizes = {"full": bench.FULL, "quick": bench.QUICK, "tiny": bench.TINY}[name]
    mach = bench.machine()
    est = bench.estimate_s(sizes, mach["cpu"]["cores"])
    if not args.quiet:
        print(f"ridejax bench ({name}): {sizes.runs} batched runs of {sizes.seconds:g} s per "
              f"vehicle, {sizes.grad_runs} gradient runs; expected about "
              f"{est / 60:.1f} min on this {mach['cpu']['cores']}-core machine "
              f"(load {mach['load_average'][0]:.1f})", file=sys.stderr, flush=True)
    try:
        report = bench.run_bench(name, tuned=not args.xla_defaults, quiet=args.quiet,
                                 defaults_pass=not (args.no_defaults_pass or args.xla_defaults))
    except RuntimeError as e:
        print(f"ridejax bench: error: {e}", file=sys.stderr)
        return 1
    text = json.dumps(report, indent=2, default=str)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    print(text if args.json else bench.format_report(report))
    return 0
