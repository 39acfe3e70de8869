"""``ridejax tune``: gradient-based tuning of spring or damper curves; writes a vehicle file."""

from __future__ import annotations

import json
import math

from ._shared import (
    add_force,
    add_units,
    guard,
    shown_unit,
    terrain_files,
    units_phrase,
    vehicle_file,
)

HELP = ("tune spring and/or damper curves for minimum mean absorbed power over terrains "
        "and speeds; write the tuned classic vehicle file")


def add_parser(sub):
    p = sub.add_parser("tune", help=HELP, description=HELP + ".  Projected Adam (optax) on "
                       "the smoothed model; knots stay ordered (0.1 in or 0.1 in/s apart), "
                       "forces monotone, each value within 10 typical changes of the start.")
    p.add_argument("vehicle", help="vehicle file or built-in name (e.g. m151a1)")
    p.add_argument("--terrain", action="append", required=True,
                   help="terrain file or catalog name (repeat for several)")
    p.add_argument("--speeds", default="10,15,20", help="comma-separated speeds, mph")
    p.add_argument("--vary", default="damper",
                   help="comma-separated: damper, spring (default damper)")
    p.add_argument("--objective", default="absorbed_power",
                   choices=["absorbed_power", "smooth_peak", "smooth_peak_1pct", "rms"],
                   help="mean over the runs to minimise (default absorbed_power); "
                        "smooth_peak: log-sum-exp peak at 0.01 g; smooth_peak_1pct: "
                        "at per-run temperatures chosen so that each smooth peak is "
                        "within 1 %% of the true peak")
    p.add_argument("--method", default="optax", choices=["optax", "ipopt"])
    p.add_argument("--steps", type=int, default=30, help="optimizer steps (default 30)")
    p.add_argument("--learning-rate", type=float, default=0.1,
                   help="Adam step, in typical changes (default 0.1)")
    p.add_argument("--out", required=True, help="the tuned vehicle file to write")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_units(p)
    add_force(p, "the --out vehicle file")
    return p


def _speeds(text: str) -> list[float]:
    from ..errors import InputError

    try:
        out = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError("comma-separated speeds in mph, e.g. 10,15,20", field="--speeds",
                         value=text) from None
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise InputError("positive speeds (mph)", field="--speeds", value=text)
    return out


def run(args) -> int:
    from ..cards import read_vehicle, write_vehicle
    from ..design import DesignSpace
    from ..errors import InputError
    from ..tune import tune
    from ._shared import load_terrain, load_vehicle, number, run_steps

    guard(args, {"--out": args.out},
          [vehicle_file(args.vehicle), *(f for t in args.terrain for f in terrain_files(t))])
    speeds = _speeds(args.speeds)
    number(args.steps, "--steps", "optimizer steps", low=1, low_ok=True, high=100_000,
           integer=True)
    number(args.learning_rate, "--learning-rate", "an Adam step (typical changes)")
    vehicle = load_vehicle(args.vehicle)
    terrains = [load_terrain(t, vehicle) for t in args.terrain]
    for spec, t in zip(args.terrain, terrains, strict=True):
        for v in (min(speeds), max(speeds)):
            run_steps(vehicle, t, v, None, "--speeds", where=str(spec))
    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    if not vary or not set(vary) <= {"damper", "spring"}:
        raise InputError("damper and/or spring", field="--vary", value=args.vary)
    if args.steps < 1:
        raise InputError("at least one step", field="--steps", value=args.steps)
    space = DesignSpace.of(vehicle, vary=vary)
    res = tune(vehicle, space, terrains, speeds, objective=args.objective,
               method=args.method, steps=args.steps, learning_rate=args.learning_rate,
               progress=not args.quiet)
    path = write_vehicle(res.vehicle, args.out, spaced=True)
    # What the file holds is what the user gets: report the values read back.
    back = space.vector(read_vehicle(path))
    h = res.history
    if args.json:
        out = {"vehicle": vehicle.name, "terrains": [t.label or t.name for t in terrains],
               "speeds_mph": speeds, "objective": res.objective, "unit": res.unit,
               "objective_info": res.objective_info,
               "method": res.method, "initial": float(h.objective[0]),
               "final": float(h.objective[-1]), "history": h.objective.tolist(),
               "grad_norm": h.grad_norm.tolist(), "out": str(path),
               "variables": [dict(c, written=float(b))
                             for c, b in zip(res.changes(), back.tolist(), strict=True)]}
        print(json.dumps(out, indent=2))
        return 0
    print(f"TUNE  {vehicle.name}: {res.objective} over {len(terrains)} terrain(s) x "
          f"{len(speeds)} speed(s), {res.method}")
    print(f"objective: {res.objective_info.get('description', res.objective)}")
    if "temperatures_g" in res.objective_info:
        print("temperatures (g, per run): " + ", ".join(
            f"{t:.3g}" for t in res.objective_info["temperatures_g"]))
    print(res.message)
    print()
    print("\n".join(table_lines(res.changes(), back.tolist(), args.units)))
    print(f"\ntuned vehicle written to {path}")
    return 0


def table_lines(changes: list[dict], written: list[float], units: str) -> list[str]:
    """The BEFORE / AFTER table of the design variables, in the cards' units
    (``units="in"``: in, in/s, lb/in, lb-s/in) or the model's (``"ft"``).

    ``changes`` as :meth:`ridejax.tune.TuneResult.changes` (model units); ``written``
    the values as the tuned file holds them (model units)."""
    lines = [f"{'PARAMETER':<30} {'UNIT':<8} {'BEFORE':>12} {'AFTER':>12}"]
    for c, b in zip(changes, written, strict=True):
        unit, k = shown_unit(c["unit"], units)
        lines.append(f"{c['name']:<30} {unit:<8} {c['before'] * k:>12.5g} {b * k:>12.5g}")
    lines.append(f"UNITS: {units_phrase(units)} (--units in|ft; --json is in the model's)")
    return lines
