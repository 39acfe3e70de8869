"""``ridejax bench`` item 4: the baselines on one run (the jeep over BUMPS3 at 10 mph).

``scipy.integrate.solve_ivp`` (RK45) on the same equations with exact curves, a plain
NumPy RK4 loop (:mod:`ridejax._baselines`) and the CasADi reference path, each with its
error against the reference, beside ridejax's RK4.
"""

from __future__ import annotations

import time

from .bench_runs import best_of, classic_metrics, errors_against
from .bench_sizes import Sizes


def baselines(sizes: Sizes, progress, ctx: dict) -> dict:
    """Item 4: the single run by every method, timed, with its error against the reference.

    The run is item 1's (the jeep over BUMPS3 at 10 mph), whole or its first
    ``sizes.baseline_steps`` samples; ridejax's figure is item 1's latency.
    """
    import numpy as np

    from . import _baselines
    from .catalog import load_terrain, load_vehicle
    from .equilibrium import solve_static
    from .integrate import DEFAULT_DT, make_road, steps_for
    from .units import MPH

    veh = load_vehicle("m151a1")
    road = make_road(veh, load_terrain("BUMPS3"))
    speed = 10.0 * MPH
    n_full = steps_for(veh, road, speed)
    n = n_full if sizes.baseline_steps is None else min(n_full, sizes.baseline_steps)
    sim_s = n * DEFAULT_DT
    out: dict = {"vehicle": "m151a1", "terrain": "BUMPS3", "speed_mph": 10.0, "steps": n,
                 "simulated_s": sim_s, "whole_run": n == n_full}
    valid = np.ones(n, bool)

    try:
        from .reference import simulate_exact
    except ImportError as e:  # pragma: no cover - the reference path ships with ridejax
        simulate_exact = None
        out["reference"] = {"available": False, "note": f"ridejax.reference: {e}"}
    ref_m = None
    if simulate_exact is not None:
        simulate_exact(veh, road, speed)  # the first call builds the CasADi functions
        t_ref, _ = best_of(lambda: simulate_exact(veh, road, speed), 2)
        traj = simulate_exact(veh, road, speed)
        ref_m = classic_metrics(np.asarray(traj.driver_accel)[:n], valid)
        # The reference always integrates the whole run: its rate is per whole run.
        out["reference"] = {"available": True, "method": "CasADi CVODES, rtol=atol=1e-10",
                            "wall_s": t_ref, "simulated_s_per_s": n_full * DEFAULT_DT / t_ref,
                            "metrics": ref_m}
        progress(f"baselines: reference {t_ref:.2f} s")

    single = ctx["single_run"]
    m = classic_metrics(np.asarray(ctx["single_driver"])[:n], valid)
    out["ridejax_rk4"] = {"method": "ridejax simulate, RK4 dt = 1 ms, exact curves (item 1)",
                          "wall_s": single["latency_ms"] * 1e-3 * n / single["steps"],
                          "simulated_s_per_s": single["simulated_s_per_s"], "metrics": m,
                          "errors": errors_against(m, ref_m) if ref_m else None}

    q_static = np.asarray(solve_static(veh)[0])
    runs = [("solve_ivp_rk45_rtol1e-6", "scipy solve_ivp RK45, rtol 1e-6, atol 1e-6",
             lambda f: _baselines.solve_ivp_run(f, n_steps=n, rtol=1e-6, atol=1e-6))]
    if sizes.tight_solve_ivp:
        runs.append(("solve_ivp_rk45_rtol1e-7", "scipy solve_ivp RK45, rtol 1e-7, atol 1e-7",
                     lambda f: _baselines.solve_ivp_run(f, n_steps=n, rtol=1e-7, atol=1e-7)))
    runs.append(("numpy_rk4", "Python/NumPy RK4 loop, dt = 1 ms, exact curves",
                 lambda f: _baselines.rk4_run(f, n_steps=n)))
    for name, method, fn in runs:
        f = _baselines.Baseline(veh, road, speed, q_static=q_static)
        t0 = time.perf_counter()
        a, info = fn(f)
        wall = time.perf_counter() - t0
        m = classic_metrics(a, valid)
        out[name] = {"method": method, "wall_s": wall, "simulated_s_per_s": sim_s / wall,
                     "metrics": m, "errors": errors_against(m, ref_m) if ref_m else None, **info}
        progress(f"baselines: {name} {wall:.2f} s")
    return out
