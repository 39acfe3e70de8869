"""``ridejax level``: BCRET's zero-pitch leveling."""

from __future__ import annotations

import math
from pathlib import Path

from ._shared import dialogue_stopped, guard, vehicle_file

HELP = ("zero-pitch leveling: shift the spring curves so the vehicle sits level with the "
        "travel asked")


def add_parser(sub):
    p = sub.add_parser("level", help=HELP, description=HELP + " (writes the leveled flag, "
                       "card 2 column 60).")
    p.add_argument("vehicle", help="vehicle file or built-in name")
    p.add_argument("--travel", metavar="IN[,IN...]",
                   help="static-to-jounce-stop travel, inches: one value for every wheel or "
                   "one per wheel, front to rear (asked for when omitted)")
    p.add_argument("-o", "--out", default="VEHLEV.veh",
                   help="leveled vehicle file (default VEHLEV.veh, the report's name)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing file (never the input vehicle)")
    return p


def _parse_travel(text: str, n: int):
    from ..errors import InputError

    parts = [s for s in text.replace(",", " ").split() if s]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise InputError("numbers in inches, e.g. 5,4", field="--travel", value=text) from None
    if not all(math.isfinite(v) and v > 0 for v in vals):
        raise InputError("finite travels > 0 (inches)", field="--travel", value=text)
    if len(vals) not in (1, n):
        raise InputError(f"1 or {n} travels (inches)", field="--travel", value=text)
    return vals


def run(args) -> int:
    from ..bcret import AnswerRefused, Asker, DialogueEnded
    from ..leveling import level_vehicle, static_state
    from ..units import INCH
    from ..vehicle_writer import write_vehicle
    from ._shared import load_vehicle
    from .create import ask_travel, input_echoing, stdin_is_terminal

    out = Path(args.out)
    guard(args, {"--out": out}, [vehicle_file(args.vehicle)], stdin=args.travel is None)
    vehicle = load_vehicle(args.vehicle)
    before = static_state(vehicle)
    n = vehicle.n_wheels
    print(f"{vehicle.name}: static pitch {before.pitch_rad:+.3e} rad; jounce travel now "
          + ", ".join(f"wheel {i + 1} {v / INCH:.3f} in"
                      for i, v in enumerate(before.jounce_travel_ft)))
    if args.travel is not None:
        travel = _parse_travel(args.travel, n)
    else:
        # Piped answers are not asked again (the next line is the next wheel's).
        a = Asker(input_echoing, print, strict=not stdin_is_terminal())
        try:
            travel = ask_travel(a, n)
        except (DialogueEnded, AnswerRefused) as e:
            return dialogue_stopped("ridejax level", e, "no file written")
    leveled = level_vehicle(vehicle, [t * INCH for t in travel])
    after = static_state(leveled)
    # Spaced: the shifted curves' computed numbers would fill the 10 columns and run
    # together (3.666666673.33333333); a blank before each field keeps them readable.
    write_vehicle(leveled, out, spaced=True)
    print(f"LEVELED VEHICLE WRITTEN: {out} (leveled flag 1 in card 2 column 60)")
    print(f"static pitch {after.pitch_rad:+.3e} rad; jounce travel "
          + ", ".join(f"wheel {i + 1} {v / INCH:.3f} in"
                      for i, v in enumerate(after.jounce_travel_ft)))
    return 0
