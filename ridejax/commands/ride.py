"""``ridejax ride``: BVRIDE, one vehicle over one terrain at one speed."""

from __future__ import annotations

import json

from ._shared import add_force, guard, terrain_files, vehicle_file

HELP = "simulate one run and print the BVRIDE block (peak, RMS, absorbed power)"


def add_parser(sub):
    p = sub.add_parser("ride", help=HELP, description=HELP + ".")
    p.add_argument("vehicle", nargs="?", default="m151a1",
                   help="vehicle file or built-in name (default: m151a1, the Appendix I jeep)")
    p.add_argument("terrain", nargs="?", default="BUMPS3",
                   help="terrain file or catalog name (default: BUMPS3)")
    p.add_argument("--speed", type=float, default=10.0, help="speed, mph (default 10)")
    p.add_argument("--dt", type=float, default=None,
                   help="step and sample interval, s (default: 0.001, or less if the "
                        "vehicle's fastest mode needs it)")
    p.add_argument("--out", help="write every time history (Table 1 record) to this .npz")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument("--reference", action="store_true",
                   help="use the exact variable-step reference path (CasADi CVODES)")
    add_force(p, "the --out file")
    return p


def _compile_ahead(args, vehicle, speed_mph):
    """:func:`._shared.compile_ahead` for the run of these arguments (a no-op with
    --reference or with the compilation cache off)."""
    from .. import _ahead
    from ..catalog import load_terrain
    from ..run import precompile_ride
    from ._shared import compile_ahead

    if args.reference:
        return _ahead.Ahead(None)

    def read():
        terrain = load_terrain(args.terrain)
        return lambda lowered: precompile_ride(vehicle, terrain, speed_mph, args.dt,
                                               lowered=lowered)

    return compile_ahead(read)

def run(args) -> int:
    from ..run import ride, save_record
    from ._shared import check_vehicle, load_terrain, load_vehicle, number, run_steps

    guard(args, {"--out": args.out},
          [vehicle_file(args.vehicle), *terrain_files(args.terrain)])
    speed = number(args.speed, "--speed", "a speed (mph)")
    number(args.dt, "--dt", "a step (s)")
    vehicle = load_vehicle(args.vehicle, check=False)
    # The run's two programs compile on a second thread while the vehicle is checked
    # (ridejax._ahead: speculative, joined before the run; changes no number).
    ahead = _compile_ahead(args, vehicle, speed)
    check_vehicle(vehicle, vehicle_file(args.vehicle))
    terrain = load_terrain(args.terrain, vehicle)
    ahead.join()
    run_steps(vehicle, terrain, speed, args.dt, "--speed")
    dt = args.dt  # None: ride() picks the step (1 ms unless the vehicle needs less)
    result = ride(vehicle, terrain, args.speed, dt=dt, reference=args.reference)
    if args.out:
        save_record(result, args.out)
    if args.json:
        out = result.summary()
        if args.out:
            out["record_file"] = str(args.out)
        print(json.dumps(out, indent=2))
    else:
        print(result.printout())
        if args.out:
            print(f"\ntime histories written to {args.out}")
    return 0
