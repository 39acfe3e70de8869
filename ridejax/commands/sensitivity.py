"""``ridejax sensitivity``: d(absorbed power) and d(peak g) per spring and damper breakpoint."""

from __future__ import annotations

import json

HELP = ("derivatives of absorbed power and peak g with respect to every spring and damper "
        "breakpoint and end slope, ranked by effect")

_PART = {"x": None, "y": "force", "slope_lo": "initial slope", "slope_hi": "final slope"}
_X_WORD = {"spring": "deflection", "damper": "rate"}


def add_parser(sub):
    p = sub.add_parser("sensitivity", help=HELP, description=HELP + ".  Gradients are "
                       "taken on the smoothed model (exact curves have no derivative at "
                       "their kinks); the peak is the log-sum-exp smooth peak.")
    p.add_argument("vehicle", help="vehicle file or built-in name (e.g. m151a1)")
    p.add_argument("terrain", help="terrain file or catalog name (e.g. BUMPS3)")
    p.add_argument("--speed", type=float, default=15.0, help="speed, mph (default 15)")
    p.add_argument("--temperature", type=float, default=None,
                   help="temperature of the smooth peak, g (default 0.01)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object keyed by wheel, curve and breakpoint")
    return p


def _keyed(rows) -> dict:
    out: dict = {}
    for r in rows:
        wheel = out.setdefault(f"wheel {r['wheel']}", {})
        curve = wheel.setdefault(r["curve"], {})
        entry = {k: r[k] for k in ("value", "unit", "d_absorbed_power_w", "d_peak_g",
                                   "typical_change", "effect_w", "effect_g", "rank")}
        if r["part"] in ("x", "y"):
            bp = curve.setdefault(f"breakpoint {r['breakpoint']}", {})
            bp[_X_WORD.get(r["curve"], "x") if r["part"] == "x" else "force"] = entry
        else:
            curve[_PART[r["part"]]] = entry
    return out


def run(args) -> int:
    from ..objectives import DEFAULT_PEAK_TEMPERATURE_G
    from ..tune import sensitivities
    from ._shared import load_terrain, load_vehicle, number, run_steps

    number(args.speed, "--speed", "a speed (mph)")
    temp = DEFAULT_PEAK_TEMPERATURE_G if args.temperature is None else args.temperature
    number(temp, "--temperature", "a temperature of the smooth peak (g)")
    vehicle = load_vehicle(args.vehicle)
    terrain = load_terrain(args.terrain, vehicle)
    run_steps(vehicle, terrain, args.speed, None, "--speed")
    rep = sensitivities(vehicle, terrain, args.speed, temperature_g=temp)
    if args.json:
        print(json.dumps({
            "vehicle": vehicle.name, "terrain": terrain.label or terrain.name,
            "speed_mph": float(args.speed), "absorbed_power_w": rep["absorbed_power_w"],
            "peak_g": rep["peak_g"], "smooth_peak_g": rep["smooth_peak_g"],
            "temperature_g": rep["temperature_g"], "smoothing": rep["smoothing"],
            "derivatives": "d_absorbed_power_w in W per unit, d_peak_g (of the smooth "
                           "peak) in g per unit, units as in the classic file",
            "ranking": rep["ranking"], "wheels": _keyed(rep["rows"]),
        }, indent=2))
        return 0
    sm = rep["smoothing"]
    print(f"SENSITIVITIES  {vehicle.name}  over  {terrain.label or terrain.name}  at "
          f"{args.speed:.1f} MPH")
    print(f"absorbed power {rep['absorbed_power_w']:.4f} W; peak {rep['peak_g']:.3f} g "
          f"(smooth peak {rep['smooth_peak_g']:.3f} g: log-sum-exp at T = "
          f"{rep['temperature_g']:g} g, whose derivative is the one shown)")
    print(f"smoothed model: kinks blended over {sm['deflection'] * 12:g} in, "
          f"{sm['rate'] * 12:g} in/s, {sm['force']:g} lb")
    print(rep["ranking"] + ".")
    print()
    head = (f"{'RANK':>4}  {'PARAMETER':<30} {'VALUE':>11} {'UNIT':<8} {'dP/dp W/UNIT':>13} "
            f"{'dPEAK/dp g/UNIT':>15} {'TYPICAL':>9} {'EFFECT W':>10} {'EFFECT g':>10}")
    print(head)
    for r in sorted(rep["rows"], key=lambda r: r["rank"]):
        print(f"{r['rank']:>4}  {r['name']:<30} {r['value']:>11.5g} {r['unit']:<8} "
              f"{r['d_absorbed_power_w']:>13.4e} {r['d_peak_g']:>15.4e} "
              f"{r['typical_change']:>9.4g} {r['effect_w']:>+10.4f} {r['effect_g']:>+10.4f}")
    return 0
