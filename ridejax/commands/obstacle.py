"""``ridejax obstacle``: BWHEELS, peak g over a semicircular obstacle at rising speeds."""

from __future__ import annotations

import argparse
import json
import sys

from ._shared import add_force, guard, vehicle_file

HELP = "BWHEELS: the driver's peak g over a semicircular obstacle at increasing speeds"

DESCRIPTION = """\
BWHEELS (TR 12413): one semicircular obstacle of the given height on level ground;
runs at speeds from INITIAL by DELTA, stopping after ten speeds, when the next speed
would pass FINAL, or after the first run whose peak is at least the limit (2.5 g).
Prints the table of speed against peak g.  --final 0 makes the single run at INITIAL
and writes its time-history (record) file, like BWHEELS' binary file."""


def add_parser(sub):
    p = sub.add_parser("obstacle", help=HELP, description=DESCRIPTION)
    p.add_argument("vehicle", nargs="?", default="m151a1",
                   help="vehicle file or built-in name (default: m151a1)")
    p.add_argument("--height", type=float, default=6.0,
                   help="obstacle height, inches (default 6)")
    p.add_argument("--speeds", default="5:2.5:40", metavar="INITIAL:DELTA:FINAL",
                   help="speeds, mph (default 5:2.5:40)")
    p.add_argument("--initial", type=float, help="initial speed, mph (overrides --speeds)")
    p.add_argument("--delta", type=float, help="speed increment, mph (overrides --speeds)")
    p.add_argument("--final", type=float,
                   help="final speed, mph (overrides --speeds); 0 = one run at INITIAL "
                        "and write its record file")
    p.add_argument("--limit-g", type=float, default=2.5,
                   help="stop at the first run with at least this peak, g (default 2.5)")
    p.add_argument("--lowpass", action="store_true",
                   help="apply the limit to the peak after the 30 Hz low-pass (NRMM) "
                        "instead of the raw peak (TR 12413)")
    p.add_argument("--batched", action="store_true",
                   help="run every speed at once in one batch (same table)")
    p.add_argument("--crossing", action="store_true",
                   help="also report the limit speed: bracketed by the runs either side "
                        "of it, then refined by re-simulation to 0.001 mph, as "
                        "`ridejax surface` does (one question, one answer)")
    p.add_argument("--no-refine", action="store_true",
                   help="with --crossing: report the interpolation between the two runs "
                        "instead (no re-simulation)")
    p.add_argument("--refine", action="store_true", help=argparse.SUPPRESS)  # the default now
    p.add_argument("--out", help="record file (.npz) for --final 0 (default obstacle.npz)")
    p.add_argument("--dt", type=float, default=None,
                   help="step, s (default: chosen as for ride, 0.001 for ordinary vehicles)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    add_force(p, "the --out record file")
    return p


def _speeds(args):
    from ..errors import InputError

    parts = str(args.speeds).split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        v0, dv, v1 = (float(x) for x in parts)
    except ValueError:
        raise InputError("INITIAL:DELTA:FINAL (mph)", field="--speeds",
                         value=args.speeds) from None
    v0 = v0 if args.initial is None else args.initial
    dv = dv if args.delta is None else args.delta
    v1 = v1 if args.final is None else args.final
    return v0, dv, v1


def run(args) -> int:
    import numpy as np

    from ..run import ride, save_record
    from ..speed_limit import REACHED, bwheels, obstacle_terrain, refine_crossings
    from ..sweep import Plan

    from ._shared import load_vehicle, number, run_steps

    v0, dv, v1 = _speeds(args)
    number(args.height, "--height", "an obstacle height (inches)", high=120.0)
    number(args.limit_g, "--limit-g", "a peak limit (g)")
    number(args.dt, "--dt", "a step (s)")
    number(v0, "--initial" if args.initial is not None else "--speeds", "a speed (mph)")
    if v1 != 0.0:
        number(dv, "--delta" if args.delta is not None else "--speeds",
               "a speed increment (mph)")
        number(v1, "--final" if args.final is not None else "--speeds", "a speed (mph)",
               low=v0, low_ok=True)
    path = (args.out or "obstacle.npz") if v1 == 0.0 else None
    guard(args, {"--out": path}, [vehicle_file(args.vehicle)])
    vehicle = load_vehicle(args.vehicle)
    top = v0 if v1 == 0.0 else min(v1, v0 + 9 * dv)  # BWHEELS runs at most ten speeds
    for v in (v0, top):
        run_steps(vehicle, obstacle_terrain(args.height), v, args.dt, "--speeds")
    if v1 == 0.0:
        terrain = obstacle_terrain(args.height)
        result = ride(vehicle, terrain, v0, dt=args.dt)  # dt None: ride() chooses
        save_record(result, path)
        if args.json:
            out = result.summary()
            out["record_file"] = str(path)
            out["height_in"] = args.height
            print(json.dumps(out, indent=2))
        else:
            print(result.printout())
            print(f"\ntime histories (Table 1 record) written to {path}")
        return 0

    res = bwheels(vehicle, args.height, v0, dv, v1, limit_g=args.limit_g,
                  lowpass=args.lowpass, batched=args.batched, dt=args.dt)
    bad = ~np.isfinite(res.peak_g)
    if bad.any():
        print(f"ridejax obstacle: error: the run at {res.speeds_mph[bad][0]:g} mph "
              "diverged (non-finite acceleration)", file=sys.stderr)
        return 3
    cr = res.crossing
    if args.crossing and not args.no_refine and cr.status[0] == REACHED:
        plan = Plan(vehicle, [res.terrain], min_speed_mph=float(res.speeds_mph[0]), dt=res.dt,
                    chunk_size=1, max_batch=1)
        k = int(np.searchsorted(res.speeds_mph, cr.bracket_mph[0, 1]))
        f = res.peak_g_30hz if args.lowpass else res.peak_g
        v, it = refine_crossings(plan, [0], [res.speeds_mph[k - 1]], [res.speeds_mph[k]],
                                 [f[k - 1]], [f[k]], metric=res.criterion,
                                 limit=args.limit_g, xtol_mph=1e-3)
        cr.speed_mph[0], cr.refined, cr.iterations = v[0], True, it
    if args.json:
        out = {
            "vehicle": res.vehicle_name,
            "height_in": res.height_in,
            "terrain": res.terrain.label,
            "terrain_points": res.terrain.n_points,
            "criterion": res.criterion,
            "limit_g": res.limit_g,
            "batched": res.batched,
            "stop_reason": res.stop_reason,
            "speeds_mph": [float(x) for x in res.speeds_mph],
            "peak_g": [float(x) for x in res.peak_g],
            "peak_g_30hz": [float(x) for x in res.peak_g_30hz],
            "absorbed_power_w": [float(x) for x in res.absorbed_power_w],
        }
        if args.crossing:
            out["limit_status"] = cr.status[0]
            out["limit_speed_mph"] = (float(cr.speed_mph[0]) if cr.status[0] == REACHED
                                      else None)
            out["limit_speed_refined"] = cr.refined
        print(json.dumps(out, indent=2))
        return 0
    print(res.table())
    if args.crossing:
        line = cr.describe(0, float(res.speeds_mph[0]), float(res.speeds_mph[-1]), "G")
        which = "30 HZ PEAK" if args.lowpass else "PEAK"
        print(f"{args.limit_g:g} G SPEED ({which}): {line.strip()}")
    return 0
