"""``ridejax check``: BCRET's data check, 3.8 s at 5 mph on level ground."""

from __future__ import annotations

import json
from pathlib import Path

from ._shared import add_force, guard, vehicle_file

HELP = "data check: 3.8 s at 5 mph on level ground; pitch and heave plot, verdict in words"


def add_parser(sub):
    p = sub.add_parser("check", help=HELP, description=HELP + ".  Exit status 1 when the "
                       "vehicle does not settle; 2 when validation refuses it (e.g. a "
                       "spring too weak to carry its load, named); 3 when the run "
                       "diverges.")
    p.add_argument("vehicle", help="vehicle file or built-in name (e.g. m151a1)")
    p.add_argument("--plot", metavar="PNG",
                   help="plot file (default: <vehicle name>_check.png in this folder)")
    p.add_argument("--no-plot", action="store_true", help="write no plot")
    p.add_argument("--start", choices=("exact", "1978"), default="exact",
                   help="where the run starts: the exact static equilibrium (default: flat "
                   "lines for good data), or the 1978 start (each spring linearised on the "
                   "segment of the average static load, as BVRIDE initialised: shows the "
                   "settling the 1978 data check showed); the verdict says how far apart "
                   "the two are")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    add_force(p, "the plot file")
    return p


def run(args) -> int:
    from .. import plotting
    from ..datacheck import data_check
    from ._shared import load_vehicle

    plot = None if args.no_plot else Path(args.plot or f"{Path(str(args.vehicle)).stem}_check.png")
    guard(args, {"--plot": plot}, [vehicle_file(args.vehicle)])
    vehicle = load_vehicle(args.vehicle)
    res = data_check(vehicle, start=args.start)
    verdict = res.verdict()
    if plot is not None:
        plotting.plot_data_check(res.t, res.pitch_rad, res.z_ft, title=vehicle.name,
                                 verdict=verdict, path=plot)
    if args.json:
        print(json.dumps({
            "vehicle": vehicle.name, "settled": res.settled, "level": res.level,
            "pitch_rad": res.final_pitch_rad, "cg_displacement_in": float(res.z_ft[-1] * 12),
            "jounce_travel_in": [None if v != v else float(v) for v in res.travel_in],
            "static_residual_lb": res.static_residual_lb,
            "leveled_file": res.leveled, "plot": None if plot is None else str(plot),
            "start": res.start,
            "start_1978_offset": None if res.start_offset is None else {
                "pitch_rad": res.start_offset.pitch_rad,
                "cg_height_in": res.start_offset.z_ft * 12,
                "wheel_height_in": [float(v) * 12 for v in res.start_offset.wheel_ft]},
        }, indent=2))
    else:
        print(verdict)
        if plot is not None:
            print(f"plot: {plot}")
    return 0 if res.settled and res.static_residual_lb <= 1e-6 * res.weight_lb else 1
