"""What every study notebook shares (a tool, not a study): mode, output folder, checks.

* ``QUICK``: ``RIDEJAX_QUICK=1`` in the environment picks the quick mode (fewer speeds,
  shorter courses, fewer designs), which CI runs (``tests/test_notebooks.py``); unset or
  ``0``, the full mode, which the committed outputs show.  :func:`pick` chooses a size.
* ``OUT``: the folder the notebooks write to, one per mode (``$RIDEJAX_STUDY_OUT/quick``
  or ``.../full``; default ``studies/out/``, ignored by git); nothing tracked is written.
* :func:`setup`: the process settings a study needs before its first computation (one XLA
  CPU device per core, XLA's whole-loop option, a persistent compilation cache in
  ``studies/out/jax_cache`` so that the notebooks compile a kernel once between them; set
  ``RIDEJAX_JAX_CACHE=0`` to switch the cache off).
* :func:`check`: an assertion that says what it compares with and where the expected
  number comes from, and prints the comparison, so a reader sees every check pass.
* :func:`tune_jeep_dampers`: the damper-tuning study's run (notebook 02 and
  ``tests/test_study_damper_tuning.py`` use it; notebook 03 tunes with it when it does not
  find notebook 02's tuned vehicle).

Notebooks import it from their own folder (``from nbtools import ...``); it uses the
public API only.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK = os.environ.get("RIDEJAX_QUICK", "").strip() not in ("", "0")
MODE = "quick" if QUICK else "full"
OUT_ROOT = Path(os.environ.get("RIDEJAX_STUDY_OUT") or HERE / "out")
OUT = OUT_ROOT / MODE
CHECKS: list[dict] = []
_T0 = time.perf_counter()


def pick(quick, full):
    """``quick`` in the quick mode, ``full`` otherwise."""
    return quick if QUICK else full


def setup(name: str) -> Path:
    """Process settings for a study; returns its output folder ``OUT/name``.

    Call it first, before anything computes: the XLA options are process-wide.
    """
    import ridejax

    ridejax.use_fast_cpu_loops()
    ridejax.use_cpu_devices()
    import jax

    if os.environ.get("RIDEJAX_JAX_CACHE", "1") != "0":
        # Compiled (and traced) kernels kept for the next notebook and the next run.
        cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(OUT_ROOT / "jax_cache")
        ridejax.use_compilation_cache(cache)
    out = OUT / name
    out.mkdir(parents=True, exist_ok=True)
    print(f"mode: {MODE} (RIDEJAX_QUICK={os.environ.get('RIDEJAX_QUICK', '')!r}); "
          f"ridejax {ridejax.__version__}, jax {jax.__version__}, "
          f"{len(jax.devices())} CPU device(s); output folder {out}")
    return out


def check(what: str, value, expected, *, rtol: float | None = None,
          atol: float | None = None, source: str, why: str = "") -> float:
    """Assert ``|value - expected| <= atol + rtol |expected|`` and print the comparison.

    Args:
        what: the quantity, with its unit.
        value: ridejax's number.
        expected: the number it must match.
        rtol, atol: the tolerance (at least one).
        source: where ``expected`` comes from (the report's page, the reference path, a
            finite difference, ...).
        why: why this tolerance (printed).

    Returns:
        ``value`` (as a float).
    """
    if rtol is None and atol is None:
        raise ValueError("give rtol and/or atol")
    v, e = float(value), float(expected)
    tol = (atol or 0.0) + (rtol or 0.0) * abs(e)
    diff = v - e
    ok = math.isfinite(v) and abs(diff) <= tol
    rel = f" ({100 * diff / e:+.3g} %)" if e != 0 else ""
    tol_text = " + ".join(t for t in ((f"{100 * rtol:g} %" if rtol else ""),
                                      (f"{atol:g}" if atol else "")) if t)
    line = (f"{'ok  ' if ok else 'FAIL'} {what}: {v:.6g} vs {e:.6g} from {source}{rel}; "
            f"tolerance {tol_text}" + (f" ({why})" if why else ""))
    print(line)
    CHECKS.append({"what": what, "value": v, "expected": e, "source": source, "ok": ok})
    assert ok, line
    return v


def check_true(what: str, condition: bool, *, source: str) -> None:
    """Assert a condition (a bound, an ordering) and print it."""
    line = f"{'ok  ' if condition else 'FAIL'} {what} ({source})"
    print(line)
    CHECKS.append({"what": what, "value": bool(condition), "expected": True, "source": source,
                   "ok": bool(condition)})
    assert condition, line


def summary() -> None:
    """Print how many checks passed and the notebook's wall time."""
    n = sum(c["ok"] for c in CHECKS)
    print(f"{n} of {len(CHECKS)} checks passed ({MODE} mode, "
          f"{time.perf_counter() - _T0:.0f} s since nbtools was imported)")


# -- the damper-tuning study's run (notebooks 02 and 03, tests/test_study_damper_tuning.py) --


DAMPER_STUDY = {
    # quick: what CI runs; full: what the committed notebook shows.
    "quick": {"rms_in": (1.0, 3.0), "speeds_mph": (10.0, 25.0), "n_points": 61, "steps": 6},
    "full": {"rms_in": (1.0, 2.0, 3.0), "speeds_mph": (10.0, 15.0, 20.0, 25.0),
             "n_points": 121, "steps": 16},
}


def study_terrains(rms_in, n_points: int, seed0: int):
    """Seeded random terrains (ISO 8608 shape) of the given RMS (in), ``n_points`` at 1 ft."""
    from ridejax.roughness import random_profile

    return [random_profile(r, seed=seed0 + k, n_points=n_points, spacing_ft=1.0)
            for k, r in enumerate(rms_in)]


def tune_jeep_dampers(size: str | dict = MODE, *, learning_rate: float = 0.25,
                      out: Path | None = None, progress: bool = False) -> dict:
    """Tune the Appendix I jeep's damper breakpoints for minimum mean absorbed power.

    The design variables are both dampers' rebound and compression breakpoints (rate and
    force) and slopes, the ``(0, 0)`` knot held; bounds from
    :func:`ridejax.tune.default_bounds`; the objective is the mean absorbed power over
    every (terrain, speed) run of the smoothed model; projected Adam.  The tuned vehicle
    is written as a classic file (``out/damper_tuned.veh``) and read back: what the file
    holds is what a caller verifies.

    Args:
        size: ``"quick"``, ``"full"`` (:data:`DAMPER_STUDY`) or a dict of the same keys.

    Returns:
        ``{"vehicle", "tuned", "result", "space", "bounds", "terrains", "speeds_mph",
        "size", "path"}``.
    """
    import tempfile

    import ridejax
    from ridejax.design import DesignSpace
    from ridejax.tune import RunSet, default_bounds, tune

    cfg = DAMPER_STUDY[size] if isinstance(size, str) else dict(size)
    veh = ridejax.load_vehicle("m151a1")
    ters = study_terrains(cfg["rms_in"], cfg["n_points"], seed0=400)
    space = DesignSpace.of(veh, vary=("damper",))
    bounds = default_bounds(space, veh)
    runs = RunSet.of(veh, ters, cfg["speeds_mph"])
    res = tune(veh, space, runs, steps=cfg["steps"], learning_rate=learning_rate,
               bounds=bounds, progress=progress)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="ridejax-tune-"))
    folder.mkdir(parents=True, exist_ok=True)
    path = ridejax.write_vehicle(res.vehicle, folder / "damper_tuned.veh")
    return {"vehicle": veh, "tuned": ridejax.read_vehicle(path), "result": res,
            "space": space, "bounds": bounds, "terrains": ters,
            "speeds_mph": tuple(cfg["speeds_mph"]), "size": cfg, "path": Path(path)}


def reference_powers(vehicle, terrains, speeds_mph) -> dict:
    """Absorbed power (W) and peak g of every run on the exact reference path (CVODES).

    Returns ``{"power": (T, S) array, "peak": (T, S) array}``.
    """
    import numpy as np

    import ridejax

    p = np.zeros((len(terrains), len(speeds_mph)))
    g = np.zeros_like(p)
    for i, t in enumerate(terrains):
        for j, v in enumerate(speeds_mph):
            r = ridejax.ride(vehicle, t, float(v), reference=True)
            p[i, j], g[i, j] = r.absorbed_power_w, r.peak_g
    return {"power": p, "peak": g}
