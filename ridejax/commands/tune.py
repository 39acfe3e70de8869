"""``ridejax tune``: gradient-based tuning of spring or damper curves; writes a vehicle file."""

from __future__ import annotations

import json
import math

from ._shared import (
    add_distributed,
    add_force,
    add_units,
    guard,
    shown_unit,
    start_distributed,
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
    p.add_argument("--speeds", default=None,
                   help="comma-separated speeds, mph (default 10,15,20); with --maximize "
                        "limit-speed, the range searched for each course's 6 W speed, "
                        "START:STEP:STOP or a,b,c (default 4:4:80)")
    p.add_argument("--vary", default="damper",
                   help="comma-separated: damper, spring (default damper)")
    p.add_argument("--objective", default=None,
                   choices=["absorbed_power", "smooth_peak", "smooth_peak_1pct", "rms"],
                   help="mean over the runs to minimise (default absorbed_power); "
                        "smooth_peak: log-sum-exp peak at 0.01 g; smooth_peak_1pct: "
                        "at per-run temperatures chosen so that each smooth peak is "
                        "within 1 %% of the true peak")
    p.add_argument("--maximize", metavar="WHAT",
                   help="limit-speed: instead of --objective, maximise the mean (--statistic "
                        "min: the smooth minimum) 6 W speed over the --terrain courses, "
                        "keeping the 2.5 g speed over each --obstacle-heights semicircle at "
                        "or above its floor (ridejax.tune_for_speed)")
    g = p.add_argument_group("--maximize limit-speed")
    g.add_argument("--obstacle-heights", metavar="H1,H2,...",
                   help="semicircular obstacle heights, inches, whose 2.5 g speeds are "
                        "constrained (required with --maximize limit-speed)")
    g.add_argument("--obstacle-speeds", metavar="START:STEP:STOP",
                   help="the range searched for the 2.5 g speeds, mph (default 2:2:40)")
    g.add_argument("--min-obstacle-mph", metavar="V or V1,V2,...",
                   help="the floors of the 2.5 g speeds, mph: one for all, or one per "
                        "height (default: the starting design's own)")
    g.add_argument("--statistic", metavar="mean|min",
                   help="maximise the mean (default) or the smooth minimum (log-sum-exp at "
                        "--softmin-mph) of the courses' 6 W speeds")
    g.add_argument("--softmin-mph", metavar="T",
                   help="temperature of the smooth minimum, mph (default 0.5)")
    p.add_argument("--method", default="optax", choices=["optax", "ipopt"])
    p.add_argument("--steps", type=int, default=None,
                   help="optimizer steps (default 30; 10 with --maximize limit-speed)")
    p.add_argument("--learning-rate", type=float, default=0.1,
                   help="Adam step, in typical changes (default 0.1)")
    p.add_argument("--out", required=True, help="the tuned vehicle file to write")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_units(p)
    add_force(p, "the --out vehicle file")
    add_distributed(p)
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
    from ..design import DesignSpace
    from ..errors import InputError
    from ..tune import tune
    from ..vehicle_cards import read_vehicle
    from ..vehicle_writer import write_vehicle
    from ._shared import load_terrain, load_vehicle, number, run_steps

    start_distributed(args, outputs=("out",))  # before anything computes
    guard(args, {"--out": args.out},
          [vehicle_file(args.vehicle), *(f for t in args.terrain for f in terrain_files(t))])
    speed_opts = _speed_options(args)
    if speed_opts is not None:
        return _run_limit_speed(args, speed_opts)
    if args.steps is None:
        args.steps = 30
    speeds = _speeds(args.speeds or "10,15,20")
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
    res = tune(vehicle, space, terrains, speeds, objective=args.objective or "absorbed_power",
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


_SPEED_FLAGS = ("obstacle_heights", "obstacle_speeds", "min_obstacle_mph", "statistic",
                "softmin_mph")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _speed_options(args):
    """The --maximize options checked (InputError naming the flag), or None without it."""
    from ..errors import InputError
    from ._shared import number
    from ._shared import speeds as parse_speeds
    from .surface import comma_floats, parse_heights

    if args.maximize is None:
        for name in _SPEED_FLAGS:
            if getattr(args, name) is not None:
                raise InputError("--maximize limit-speed with this option (it sets the "
                                 "tune for speed)", field=_flag(name), value=getattr(args, name))
        return None
    if args.maximize.strip().lower() not in ("limit-speed", "limit_speed"):
        raise InputError("limit-speed (the 6 W speed over the courses, with the 2.5 g "
                         "speed over obstacles constrained)", field="--maximize",
                         value=args.maximize)
    if args.objective is not None:
        raise InputError("either --objective (minimise) or --maximize, not both",
                         field="--objective", value=args.objective)
    if args.obstacle_heights is None:
        raise InputError("obstacle heights for the 2.5 g constraint, e.g. 6,9,12 (inches)",
                         field="--obstacle-heights", value=None)
    heights = parse_heights(args.obstacle_heights)
    floors = None
    if args.min_obstacle_mph is not None:
        floors = comma_floats(args.min_obstacle_mph, "--min-obstacle-mph",
                              "speeds in mph, comma-separated")
        if len(floors) not in (1, len(heights)) or not all(
                f > 0 and f < float("inf") for f in floors):
            raise InputError(f"one positive speed (mph) or one per obstacle height "
                             f"({len(heights)})", field="--min-obstacle-mph",
                             value=args.min_obstacle_mph)
        floors = floors[0] if len(floors) == 1 else floors
    statistic = (args.statistic or "mean").strip().lower()
    if statistic not in ("mean", "min"):
        raise InputError("mean or min", field="--statistic", value=args.statistic)
    softmin = 0.5 if args.softmin_mph is None else number(
        args.softmin_mph, "--softmin-mph", "a temperature (mph)")
    speeds = parse_speeds(args.speeds or "4:4:80")
    o_speeds = parse_speeds(args.obstacle_speeds or "2:2:40", "--obstacle-speeds")
    for flag, v in (("--speeds", speeds), ("--obstacle-speeds", o_speeds)):
        if v.size < 2 or (v.size > 1 and any(b <= a for a, b in zip(v[:-1], v[1:],
                                                                   strict=True))):
            raise InputError("at least two increasing speeds (mph)", field=flag,
                             value=list(map(float, v)))
    steps = 10 if args.steps is None else args.steps
    number(steps, "--steps", "optimizer steps", low=1, low_ok=True, high=100_000,
           integer=True)
    number(args.learning_rate, "--learning-rate", "an Adam step (typical changes)")
    return {"heights": heights, "floors": floors, "statistic": statistic,
            "softmin": softmin, "speeds": speeds, "o_speeds": o_speeds, "steps": int(steps)}


def _run_limit_speed(args, o) -> int:
    """``ridejax tune --maximize limit-speed``: tune, write, re-solve the file's limits."""
    import numpy as np

    from ..design import DesignSpace
    from ..errors import InputError
    from ..speed_limit import obstacle_surface, speed_limit_surface
    from ..speed_tune import speed_table, tune_for_speed
    from ..vehicle_cards import read_vehicle
    from ..vehicle_writer import write_vehicle
    from ._shared import load_terrain, load_vehicle, run_steps

    vehicle = load_vehicle(args.vehicle)
    terrains = [load_terrain(t, vehicle) for t in args.terrain]
    for spec, t in zip(args.terrain, terrains, strict=True):
        for v in (o["speeds"][0], o["speeds"][-1]):
            run_steps(vehicle, t, float(v), None, "--speeds", where=str(spec))
    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    if not vary or not set(vary) <= {"damper", "spring"}:
        raise InputError("damper and/or spring", field="--vary", value=args.vary)
    space = DesignSpace.of(vehicle, vary=vary)
    res = tune_for_speed(vehicle, terrains, o["heights"], o["speeds"],
                         obstacle_speeds_mph=o["o_speeds"], space=space,
                         statistic=o["statistic"], softmin_mph=o["softmin"],
                         min_obstacle_mph=o["floors"], method=args.method, steps=o["steps"],
                         learning_rate=args.learning_rate, progress=not args.quiet)
    path = write_vehicle(res.vehicle, args.out, spaced=True)
    written = read_vehicle(path)
    back = space.vector(written)

    # What the file holds, on the exact curves (the model `ridejax surface` uses).
    def limits(veh):
        c = speed_limit_surface(veh, terrains, o["speeds"], dt=res.dt).crossings
        b = obstacle_surface(veh, o["heights"], o["o_speeds"], dt=res.dt).crossings
        return (np.where([s == "reached" for s in c.status], c.speed_mph, np.nan),
                np.where([s == "reached" for s in b.status], b.speed_mph, np.nan))

    c0, b0 = limits(vehicle)
    c1, b1 = limits(written)
    floor = res.obstacle_floor_mph
    if args.json:
        out = {"vehicle": vehicle.name, "maximize": "limit-speed", "out": str(path),
               "courses": res.courses, "heights_in": o["heights"],
               "exact_curves": {
                   "limit_speed_mph_before": _nums(c0), "limit_speed_mph_after": _nums(c1),
                   "obstacle_speed_mph_before": _nums(b0),
                   "obstacle_speed_mph_after": _nums(b1),
                   "mean_limit_speed_mph_before": _num(np.mean(c0)),
                   "mean_limit_speed_mph_after": _num(np.mean(c1))},
               "tune_model": res.to_json(), "objective_info": res.tune.objective_info,
               "history": res.tune.history.objective.tolist(),
               "variables": [dict(c, written=float(b))
                             for c, b in zip(res.tune.changes(), back.tolist(), strict=True)]}
        print(json.dumps(out, indent=2))
        return 0
    print(f"TUNE FOR SPEED  {vehicle.name}: {res.tune.objective_info['description']}; "
          f"{len(terrains)} course(s), obstacles {', '.join(f'{h:g}' for h in o['heights'])} "
          f"in, {res.tune.method}")
    print(res.tune.message + " (the tune's smoothed model)")
    print()
    print("LIMIT SPEEDS OF THE WRITTEN FILE (exact curves, as ridejax surface):")
    print(speed_table(res.courses, c0, c1, res.heights_in, b0, b1, floor))
    below = [f"{h:g} in" for h, v, f in zip(res.heights_in, b1, floor, strict=True)
             if not v >= f]
    if below:
        print(f"note: on the exact curves the 2.5 g speed over {', '.join(below)} is below "
              "its floor (the tune holds the floors on the smoothed model; raise "
              "--min-obstacle-mph to leave room)")
    print()
    print("\n".join(table_lines(res.tune.changes(), back.tolist(), args.units)))
    print(f"\ntuned vehicle written to {path}")
    return 0


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _nums(a):
    return [_num(x) for x in a]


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
