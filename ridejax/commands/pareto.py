"""``ridejax pareto``: the front between cross-country ride and obstacle peak g."""

from __future__ import annotations

import json

from ._shared import add_force, guard, terrain_files, vehicle_file

HELP = ("the trade-off between ride (mean absorbed power over courses) and obstacles (mean "
        "peak g over semicircles) as a front of tuned designs, each verified on the exact "
        "reference path and written as a classic vehicle file")

JSON_NAME = "pareto.json"
PLOT_NAME = "pareto.png"


def add_parser(sub):
    p = sub.add_parser("pareto", help=HELP, description=HELP + ".  A weighted sum "
                       "w P/P0 + (1 - w) G/G0 per weight, every design's projected Adam "
                       "step in one batched computation (ridejax.pareto_front).  Ctrl-C "
                       "stops it; nothing is written until every design is verified.")
    p.add_argument("vehicle", help="vehicle file or built-in name (e.g. m151a1)")
    p.add_argument("--terrain", action="append", required=True,
                   help="ride course: terrain file or catalog name (repeat for several)")
    p.add_argument("--speeds", default="10,15,20",
                   help="ride speeds, mph, comma-separated (default 10,15,20)")
    p.add_argument("--obstacle-heights", default="4,6,8", metavar="H1,H2,...",
                   help="semicircular obstacle heights, inches (default 4,6,8)")
    p.add_argument("--obstacle-speeds", default="5", metavar="V1,V2,...",
                   help="obstacle speeds, mph, comma-separated (default 5)")
    p.add_argument("--designs", default=None,
                   help="number of designs, weights evenly from 1 to 0 (default 11)")
    p.add_argument("--weights", default=None, metavar="W1,W2,...",
                   help="the ride objective's weights in [0, 1], instead of --designs")
    p.add_argument("--vary", default="damper",
                   help="comma-separated: damper, spring (default damper)")
    p.add_argument("--steps", default="30", help="optimizer steps (default 30)")
    p.add_argument("--learning-rate", default="0.1",
                   help="Adam step, in typical changes (default 0.1)")
    p.add_argument("--no-verify", action="store_true",
                   help="skip the exact reference path (the front then rests on the "
                        "tune's model)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"folder to write one .veh per design, {JSON_NAME} and {PLOT_NAME} "
                        "(created if its parent exists)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_force(p, "files in the --out folder")
    return p


def _floats(text, option: str, expected: str) -> list[float]:
    import math

    from ..errors import InputError

    try:
        out = [float(t) for t in str(text).split(",") if t.strip()]
    except ValueError:
        raise InputError(expected, field=option, value=text) from None
    if not out or not all(math.isfinite(v) for v in out):
        raise InputError(expected, field=option, value=text)
    return out


def _weights(args):
    import numpy as np

    from ..errors import InputError
    from ._shared import number

    if args.weights is not None and args.designs is not None:
        raise InputError("either --designs or --weights, not both", field="--weights",
                         value=args.weights)
    if args.weights is not None:
        w = _floats(args.weights, "--weights", "weights in [0, 1], comma-separated")
        if not all(0.0 <= x <= 1.0 for x in w) or len(w) > 100:
            raise InputError("weights in [0, 1], comma-separated (at most 100)",
                             field="--weights", value=args.weights)
        return np.asarray(w)
    n = number(args.designs or 11, "--designs", "a number of designs", low=2, low_ok=True,
               high=100, integer=True)
    return np.linspace(1.0, 0.0, n)


def run(args) -> int:
    from pathlib import Path

    from ..design import DesignSpace
    from ..errors import InputError
    from ..pareto import ParetoFront, pareto_front
    from ._shared import load_terrain, load_vehicle, number, run_steps

    weights = _weights(args)
    speeds = _floats(args.speeds, "--speeds", "ride speeds in mph, comma-separated, e.g. "
                     "10,15,20")
    o_speeds = _floats(args.obstacle_speeds, "--obstacle-speeds",
                       "obstacle speeds in mph, comma-separated, e.g. 5")
    for flag, vals, text in (("--speeds", speeds, args.speeds),
                             ("--obstacle-speeds", o_speeds, args.obstacle_speeds)):
        if not all(v > 0 for v in vals):
            raise InputError("positive speeds (mph)", field=flag, value=text)
    heights = _floats(args.obstacle_heights, "--obstacle-heights",
                      "heights in inches, comma-separated, e.g. 4,6,8")
    if not all(0 < h <= 120 for h in heights):
        raise InputError("heights > 0 and <= 120 (inches)", field="--obstacle-heights",
                         value=args.obstacle_heights)
    steps = number(args.steps, "--steps", "optimizer steps", low=1, low_ok=True,
                   high=100_000, integer=True)
    lr = number(args.learning_rate, "--learning-rate", "an Adam step (typical changes)")
    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    if not vary or not set(vary) <= {"damper", "spring"}:
        raise InputError("damper and/or spring", field="--vary", value=args.vary)

    outputs = {}
    folder = None
    if args.out is not None:
        folder = Path(args.out)
        if folder.exists() and not folder.is_dir():
            raise InputError("a folder (it is a file)", file=str(folder), field="--out")
        if not folder.exists() and not (folder.parent if str(folder.parent) else
                                        Path(".")).is_dir():
            raise InputError("a folder whose parent exists", file=str(folder),
                             field="--out")
        # The names are known before any work: refuse a replacement now, not after it.
        names = ParetoFront.file_names(weights)
        if folder.is_dir():
            outputs = {f"--out ({n})": folder / n for n in [*names, JSON_NAME, PLOT_NAME]}
    inputs = [vehicle_file(args.vehicle), *(f for t in args.terrain for f in terrain_files(t))]
    guard(args, outputs, inputs)

    vehicle = load_vehicle(args.vehicle)
    terrains = [load_terrain(t, vehicle) for t in args.terrain]
    for spec, t in zip(args.terrain, terrains, strict=True):
        for v in (min(speeds), max(speeds)):
            run_steps(vehicle, t, v, None, "--speeds", where=str(spec))
    space = DesignSpace.of(vehicle, vary=vary)
    res = pareto_front(vehicle, terrains, speeds, heights, o_speeds, weights=weights,
                       space=space, steps=steps, learning_rate=lr,
                       verify=not args.no_verify, progress=not args.quiet)
    written = []
    if folder is not None:
        folder.mkdir(exist_ok=True)
        written = res.write_vehicles(folder, force=args.force)
        from .._io import atomic_write_text

        out = res.to_json()
        for d, path in zip(out["designs"], written, strict=True):
            d["file"] = str(path)
        written.append(atomic_write_text(folder / JSON_NAME, json.dumps(out, indent=2) + "\n"))
        from ..plotting import plot_pareto

        written.append(plot_pareto(res, path=folder / PLOT_NAME))
    if args.json:
        out = res.to_json()
        out["written"] = [str(p) for p in written]
        print(json.dumps(out, indent=2))
        return 0
    print(res.table())
    if written:
        print(f"\n{len(written) - 2} vehicle files, {JSON_NAME} and {PLOT_NAME} written to "
              f"{folder}")
    return 0
