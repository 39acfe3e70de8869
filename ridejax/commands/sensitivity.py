"""``ridejax sensitivity``: d(absorbed power) and d(peak g) per spring and damper breakpoint,
or d(6 W speed) per breakpoint for every course of a surface (``--limit``)."""

from __future__ import annotations

import json

from ._shared import add_distributed, add_units, shown_unit, start_distributed, units_phrase

HELP = ("derivatives of absorbed power and peak g with respect to every spring and damper "
        "breakpoint and end slope, ranked by effect; with --terrain ... --speeds ... "
        "--limit 6W, the derivatives of every course's 6 W speed")

_PART = {"x": None, "y": "force", "slope_lo": "initial slope", "slope_hi": "final slope"}
_X_WORD = {"spring": "deflection", "damper": "rate"}
_ROW_KEYS = ("value", "unit", "d_absorbed_power_w", "d_peak_g", "d_smooth_peak_g",
             "d_peak_g_30hz", "d_smooth_peak_g_30hz", "typical_change", "direction",
             "effect_w", "effect_g", "effect_g_30hz", "peak_may_jump", "peak_30hz_may_jump",
             "rank")

DERIVATIVES = {
    "d_absorbed_power_w": "derivative of the driver's absorbed power (W) of the run",
    "d_peak_g": "derivative of the true peak |acceleration| of the sampled record (g): "
                "of |a| at the sample where the peak occurs (exact where that sample is "
                "unique; one-sided at a near tie)",
    "d_smooth_peak_g": "derivative of the smooth (log-sum-exp) surrogate of the peak at "
                       "peak.temperature_g (g)",
    "d_peak_g_30hz": "derivative of the true peak after the 30 Hz low-pass (g)",
    "d_smooth_peak_g_30hz": "derivative of the smooth surrogate of the 30 Hz peak at "
                            "peak_30hz.temperature_g (g)",
    "units": "per unit of the parameter, units as in the classic file (ft, ft/s, lb, "
             "lb/ft, lb-s/ft)",
    "model": "all on the smoothed model (see smoothing)",
}


def add_parser(sub):
    p = sub.add_parser("sensitivity", help=HELP, description=HELP + ".  Gradients are "
                       "taken on the smoothed model (exact curves have no derivative at "
                       "their kinks).  d_peak_g is the derivative of the true peak of the sampled "
                       "record (|a| at the peak sample); d_smooth_peak_g that of its "
                       "log-sum-exp surrogate.")
    p.add_argument("vehicle", help="vehicle file or built-in name (e.g. m151a1)")
    p.add_argument("terrain", nargs="?", default=None,
                   help="terrain file or catalog name (e.g. BUMPS3); or use --terrain "
                        "(repeatable) with --speeds and --limit for the surface gradient")
    p.add_argument("--speed", type=float, default=15.0, help="speed, mph (default 15)")
    p.add_argument("--temperature", type=float, default=None,
                   help="fixed temperature of the smooth peaks, g (default: chosen from "
                        "the signal so that the smooth peak is within --excess of the "
                        "true peak)")
    p.add_argument("--excess", type=float, default=1.0,
                   help="the smooth peaks' excess over the true peaks, %% (default 1)")
    p.add_argument("--tie-tolerance", type=float, default=2.0,
                   help="the next local peak within this %% of the peak is a near tie "
                        "(default 2)")
    p.add_argument("--terrain", dest="terrains", action="append", default=[],
                   metavar="TERRAIN",
                   help="a course of the surface gradient (repeat for several)")
    p.add_argument("--speeds", default=None,
                   help="the surface's speed grid, mph: start:step:stop (stop included) "
                        "or comma-separated (default 2:1:31)")
    p.add_argument("--limit", default=None,
                   help="the surface gradient: d(limit speed)/d(parameter) for each "
                        "course, e.g. 6W (absorbed power)")
    p.add_argument("--dt", type=float, default=None, metavar="SECONDS",
                   help="step, s (default 0.001; with --limit 0.00025, or the "
                        "vehicle's own step where that is finer: at 1 ms the tires' "
                        "contact events are not resolved and the --limit derivatives "
                        "miss by a few %%; the limit speeds printed are that step's, as "
                        "ridejax surface --dt 0.00025 gives them)")
    add_units(p)
    p.add_argument("--json", action="store_true",
                   help="print one JSON object keyed by wheel, curve and breakpoint")
    add_distributed(p)
    return p


def _keyed(rows) -> dict:
    out: dict = {}
    for r in rows:
        wheel = out.setdefault(f"wheel {r['wheel']}", {})
        curve = wheel.setdefault(r["curve"], {})
        entry = {k: r[k] for k in _ROW_KEYS}
        if r["part"] in ("x", "y"):
            bp = curve.setdefault(f"breakpoint {r['breakpoint']}", {})
            bp[_X_WORD.get(r["curve"], "x") if r["part"] == "x" else "force"] = entry
        else:
            curve[_PART[r["part"]]] = entry
    return out


def _peak_line(name: str, pk: dict) -> str:
    line = (f"{name} {pk['peak_g']:.4f} g at {pk['time_s']:.3f} s (smooth surrogate "
            f"{pk['smooth_peak_g']:.4f} g at T = {pk['temperature_g']:.3g} g, "
            f"{100 * pk['smooth_excess']:+.2f} %)")
    if pk["runner_up_index"] is None:
        return line + "; no other local peak"
    line += (f"; next local peak {pk['runner_up_g']:.4f} g at {pk['runner_up_time_s']:.3f} s, "
             f"{100 * pk['gap']:.2f} % below")
    if pk["near_tie"]:
        line += (f": NEAR TIE (within {100 * pk['tolerance']:g} %): the peak may jump "
                 "there and its derivative is one-sided")
    return line


def run(args) -> int:
    from ..errors import InputError
    from ..integrate import DEFAULT_DT
    from ..tune import sensitivities
    from ._shared import load_terrain, load_vehicle, number, run_steps

    if args.distributed and args.limit is None and not args.terrains:
        raise InputError("--distributed with the surface gradient (--terrain ... --limit): "
                         "one run's sensitivity is not split", field="--distributed")
    number(args.dt, "--dt", "a step (s)")
    start_distributed(args, outputs=())  # before anything computes
    vehicle = load_vehicle(args.vehicle)
    _check_dt(vehicle, args.dt)
    if args.limit is not None or args.terrains:
        return _run_surface(args, vehicle)
    if args.terrain is None:
        raise InputError("a terrain (positional), or --terrain ... --speeds ... --limit 6W "
                         "for the surface gradient", field="terrain")
    number(args.speed, "--speed", "a speed (mph)")
    if args.temperature is not None:
        number(args.temperature, "--temperature", "a temperature of the smooth peak (g)")
    terrain = load_terrain(args.terrain, vehicle)
    dt = DEFAULT_DT if args.dt is None else float(args.dt)  # the run's step as before: 1 ms
    run_steps(vehicle, terrain, args.speed, dt, "--speed")
    rep = sensitivities(vehicle, terrain, args.speed, temperature_g=args.temperature,
                        excess=args.excess / 100.0, tie_tolerance=args.tie_tolerance / 100.0,
                        dt=dt)
    if args.json:
        print(json.dumps({
            "vehicle": vehicle.name, "terrain": terrain.label or terrain.name,
            "speed_mph": float(args.speed), "dt_s": dt, "absorbed_power_w": rep["absorbed_power_w"],
            "peak_g": rep["peak_g"], "smooth_peak_g": rep["smooth_peak_g"],
            "temperature_g": rep["temperature_g"], "peak_g_30hz": rep["peak_g_30hz"],
            "smooth_peak_g_30hz": rep["smooth_peak_g_30hz"],
            "peak": rep["peak"], "peak_30hz": rep["peak_30hz"],
            "smoothing": rep["smoothing"], "derivatives": DERIVATIVES,
            "ranking": rep["ranking"], "held": rep["held"], "wheels": _keyed(rep["rows"]),
        }, indent=2))
        return 0
    sm = rep["smoothing"]
    print(f"SENSITIVITIES  {vehicle.name}  over  {terrain.label or terrain.name}  at "
          f"{args.speed:.1f} MPH  (step {dt * 1e3:g} ms)")
    print(f"absorbed power {rep['absorbed_power_w']:.4f} W")
    print(_peak_line("peak", rep["peak"]))
    print(_peak_line("30 Hz peak", rep["peak_30hz"]))
    print(f"smoothed model: kinks blended over {sm['deflection'] * 12:g} in, "
          f"{sm['rate'] * 12:g} in/s, {sm['force']:g} lb; dPEAK is the true peak's "
          "derivative (of |a| at the peak sample), dSMOOTH the surrogate's")
    print(rep["ranking"] + ".")
    for h in rep["held"]:
        print(f"held: {h['name']} = {h['value']:g} {h['unit']} ({h['reason']})")
    print()
    head = (f"{'RANK':>4}  {'PARAMETER':<30} {'VALUE':>10} {'UNIT':<8} {'dP/dp W/UNIT':>12} "
            f"{'dPEAK g/UNIT':>12} {'dSMOOTH':>11} {'dPEAK30':>11} {'TYPICAL':>9} {'WAY':<4} "
            f"{'EFFECT W':>9} {'EFFECT g':>9}")
    print(head)
    jumps = False
    for r in sorted(rep["rows"], key=lambda r: r["rank"]):
        mark = "*" if r["peak_may_jump"] else " "
        jumps |= r["peak_may_jump"]
        way = {"both": "+-", "increase": "+", "decrease": "-"}[r["direction"]]
        unit, k = shown_unit(r["unit"], args.units)
        print(f"{r['rank']:>4}  {r['name']:<30} {r['value'] * k:>10.5g} {unit:<8} "
              f"{r['d_absorbed_power_w'] / k:>12.4e} {r['d_peak_g'] / k:>12.4e} "
              f"{r['d_smooth_peak_g'] / k:>11.3e} {r['d_peak_g_30hz'] / k:>11.3e} "
              f"{r['typical_change'] * k:>9.4g} {way:<4} {r['effect_w']:>+9.4f} "
              f"{r['effect_g']:>+9.4f}{mark}")
    print(f"\nUNITS: {units_phrase(args.units)}; VALUE, TYPICAL and the derivatives per UNIT "
          "(--units in|ft).")
    print("WAY: the directions a typical change may go and stay a valid vehicle "
          "(+ only: the value sits on a bound).")
    if jumps:
        print("*: one typical change of this parameter closes the gap to the next local "
              "peak (linearised): the peak may jump, and EFFECT g is then not its change.")
    return 0


def _check_dt(vehicle, dt) -> None:
    """A ``--dt`` given (already a finite number > 0) checked against the vehicle's
    fastest mode (:func:`ridejax.validate.choose_time_step`, the check ``ride`` makes)
    before anything runs: a step too large for RK4 is bad input, not a run (its refusal
    names ``dt``, which ``ridejax.cli.main`` reports as ``--dt``, as for every command)."""
    if dt is None:
        return
    import warnings

    from ..validate import choose_time_step

    with warnings.catch_warnings():  # the run itself warns about the vehicle
        warnings.simplefilter("ignore")
        choose_time_step(vehicle, float(dt))


def _parse_limit(text: str) -> float:
    from ..errors import InputError

    t = str(text).strip().upper().removesuffix("W").strip()
    try:
        w = float(t)
    except ValueError:
        raise InputError("an absorbed-power limit in W, e.g. 6W", field="--limit",
                         value=text) from None
    if not (w > 0 and w < float("inf")):
        raise InputError("a positive absorbed-power limit (W)", field="--limit", value=text)
    return w


def _run_surface(args, vehicle) -> int:
    import numpy as np

    from ..errors import InputError
    from ..speed_limit import REACHED
    from ..surface_gradient import gradient_step, limit_speed_gradients
    from ..sweep import parse_speeds
    from ._shared import load_terrain, speeds_fit

    if args.terrain is not None:
        raise InputError("the courses as --terrain (repeatable) with --limit, not a "
                         "positional terrain", field="terrain", value=args.terrain)
    if not args.terrains:
        raise InputError("at least one --terrain for the surface gradient", field="--terrain")
    limit = _parse_limit("6W" if args.limit is None else args.limit)
    speeds = parse_speeds(args.speeds or "2:1:31", "--speeds")
    terrains = [load_terrain(t) for t in args.terrains]
    import warnings

    with warnings.catch_warnings():  # the checks' notes are the surface's to say
        warnings.simplefilter("ignore")
        dt = gradient_step(vehicle, args.dt)
    for t in terrains:  # as ``ridejax surface``: the grid's runs fit, at the step used
        speeds_fit(vehicle, t, speeds, dt, "--speeds", where=t.name or t.label)
    res = limit_speed_gradients(vehicle, terrains, speeds, limit_w=limit, dt=dt)
    if args.json:
        print(json.dumps(res.to_json(), indent=2))
        return 0
    print(f"SURFACE GRADIENT  {vehicle.name}: d({limit:g} W speed)/d(parameter), speeds "
          f"{speeds.min():g} to {speeds.max():g} mph, smoothed model, step "
          f"{res.dt * 1e3:g} ms")
    reached = [i for i, s in enumerate(res.status) if s == REACHED]
    for i, name in enumerate(res.names):
        what = (f"{res.speed_mph[i]:.3f} mph (dP/dv {res.dP_dv[i]:.4g} W/mph)"
                if i in reached else res.status[i] + ": no derivative")
        print(f"  course {i + 1}: {name} ({res.labels[i]}): {what}")
    if not reached:
        return 0
    print()
    cols = "".join(f"{'C' + str(i + 1) + ' mph/UNIT':>15}" for i in reached)
    print(f"{'PARAMETER':<30} {'UNIT':<8}{cols} {'TYPICAL':>9} {'MEAN EFFECT mph':>16}")
    eff = np.mean(np.abs(res.effect_mph[reached]), axis=0)
    for j in np.argsort(-eff, kind="stable"):
        v = res.space.variables[j]
        vals = "".join(f"{res.dv_dp[i, j]:>15.4e}" for i in reached)
        print(f"{v.name:<30} {v.unit:<8}{vals} {res.typical_change[j]:>9.4g} "
              f"{eff[j]:>16.4f}")
    print("\nmph/UNIT: d(limiting speed)/d(parameter) = -(dP/dp)/(dP/dv) at the solved "
          "speed; MEAN EFFECT: |that| x a typical change, averaged over the courses that "
          "reach the limit.")
    return 0
