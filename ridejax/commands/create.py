"""``ridejax create``: BCRET data entry, as a dialogue or from a TOML spec."""

from __future__ import annotations

import sys
from pathlib import Path

from ._shared import guard

HELP = "enter a vehicle (BCRET): a dialogue in engineering units, or --from SPEC.toml"


def add_parser(sub):
    p = sub.add_parser(
        "create", help=HELP,
        description=HELP + ".  Asks the Appendix I questions (lb, slug-ft^2, inches, lb/in, "
        "lb-s/in), checks every answer at once and writes the classic vehicle file.  "
        "Answer ? for help on a question; end of input (Ctrl-D) stops without writing.")
    p.add_argument("out", nargs="?", default="VEHIN.veh",
                   help="vehicle file to write (default VEHIN.veh, the report's name)")
    p.add_argument("--from", dest="spec", metavar="SPEC.toml",
                   help="read the data from a TOML spec (units in the keys) instead of asking; "
                   "see ridejax/data/m151a1.toml")
    p.add_argument("--force", action="store_true", help="replace an existing file (never an input)")
    p.add_argument("--full-precision", action="store_true",
                   help="write every digit the 10-column fields hold, instead of rounding "
                   "what was converted (in to ft, ...) to the digits BCRET printed")
    return p


def _input_echoing(prompt: str) -> str:
    """:func:`input`, echoing the answer when stdin is not a terminal (a readable log)."""
    line = input(prompt)
    if not sys.stdin.isatty():
        print(line)
    return line


def run(args) -> int:
    from ..bcret import DialogueEnded, classic_round, read_spec, run_dialogue
    from ..cards import write_vehicle

    out = Path(args.out)
    # Refuse before asking anything, so no one types a vehicle in for nothing.
    guard(args, {"out": out}, [args.spec], stdin=not args.spec)
    if args.spec:
        vehicle = read_spec(args.spec)
    else:
        print("BCRET VEHICLE DATA ENTRY (TR 12413 APPENDIX I).  ANSWER ? FOR HELP.")
        try:
            vehicle = run_dialogue(_input_echoing, print)
        except DialogueEnded as e:
            print()
            print(f"ridejax create: input ended at {e.question!r}; no file written",
                  file=sys.stderr)
            return 1
    if not args.full_precision:
        vehicle = classic_round(vehicle)
    write_vehicle(vehicle, out)
    s = vehicle.summary()
    print(f"VEHICLE FILE WRITTEN: {out}  ({s['name']}: {s['wheels_per_side']} wheels per side, "
          f"{s['sprung_weight_lb']:g} + {s['unsprung_weight_lb']:g} lb)")
    print(f"next: ridejax check {out}    ridejax level {out} --travel IN[,IN...] -o LEVELED.veh")
    return 0
