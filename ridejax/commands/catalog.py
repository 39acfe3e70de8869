"""``ridejax catalog``: the shipped terrains and vehicles, like Appendix IV."""

from __future__ import annotations

import json

HELP = "list the built-in terrains (Appendix IV style) and vehicles"


def add_parser(sub):
    p = sub.add_parser("catalog", help=HELP, description=HELP + ".")
    p.add_argument("--json", action="store_true", help="print JSON")
    return p


def run(args) -> int:
    from ..catalog import builtin_vehicles, catalog

    rows = catalog()
    if args.json:
        rows = [{k: str(v) if k == "path" else v for k, v in r.items()} for r in rows]
        print(json.dumps({"terrains": rows, "vehicles": builtin_vehicles()}, indent=2))
        return 0
    print("TERRAIN CATALOG")
    print(f"{'FILE NAME':<10} {'RMS (IN.)':>9}  {'LENGTH (PTS.)':<18} DESCRIPTION")
    for r in rows:
        rms = "X.XX" if r.get("rms_in") is None else f"{r['rms_in']:.2f}"
        length = f"{r['length_ft']:.1f} FT. ({r['points']})"
        print(f"{r['name']:<10} {rms:>5} RMS  {length:<18} {r['description']}")
    print()
    print("BUILT-IN VEHICLES: " + ", ".join(builtin_vehicles()))
    return 0
