"""How often the 90 % interval of a level's mean 6 W speed holds the mean (issue 18).

    python studies/limit_interval_coverage.py            # full: 200 courses x 3 levels
    python studies/limit_interval_coverage.py --quick    # 30 courses x 2 levels, 201 ft

The Appendix I jeep over ``M`` seeded random courses (401 points at 1 ft, as the shipped
random terrains) at each of 3, 4 and 5 in RMS, every 6 W speed from one
:func:`ridejax.limit_speed_by_roughness` call (the same computation as ``ridejax surface
m151a1 --rms 3,4,5 --realizations 200 --seed 18 --speeds 8:2:100``).  The mean of a
level's ``M`` speeds is taken as its truth; samples of ``n`` courses are drawn from the
``M`` and the interval computed from each (:func:`ridejax.limit_uncertainty.
interval_coverage`); the fraction that holds the truth is the coverage.  What this
checks: the interval procedure (Student t with ``n - 1`` dof, or the percentile
bootstrap) on the real, skewed distribution of limiting speeds across courses, given
those courses; it does not check the model or the course generator.  Draws are with
replacement (i.i.d. from the ``M`` courses' empirical distribution, whose mean is exactly
the truth); without replacement is also given (conservative by the finite-population
factor, about 2.5 % narrower spread for 10 of 200).

Writes ``studies/figures/limit_interval_coverage.json`` (every course's speed, every
coverage; the README quotes it and ``tests/test_limit_uncertainty.py`` holds the README
to it) and ``docs/img/limit_interval_coverage.png``.  Quick mode writes to
``studies/out/`` instead.  Defines no physics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

import ridejax  # noqa: E402
from ridejax._io import atomic_write_text  # noqa: E402
from ridejax.limit_uncertainty import interval_coverage, mean_interval  # noqa: E402
from ridejax.plotting import _pyplot, plot_limit_by_roughness  # noqa: E402

FULL = dict(rms_in=(3.0, 4.0, 5.0), realizations=200, n_points=401,
            speeds=np.arange(8.0, 100.0 + 1e-9, 2.0))
QUICK = dict(rms_in=(4.0, 5.0), realizations=30, n_points=201,
             speeds=np.arange(8.0, 60.0 + 1e-9, 4.0))
SEED = 18
SAMPLE = 10  # courses per interval: the "the 90 % interval from 10"
SIZES = (3, 5, 10, 20, 40)
DRAWS = 4000
BOOT_DRAWS, BOOT_RESAMPLES = 1000, 2000


def run(quick: bool) -> dict:
    cfg = QUICK if quick else FULL
    jeep = ridejax.load_vehicle("m151a1")
    t0 = time.perf_counter()
    res = ridejax.limit_speed_by_roughness(
        jeep, cfg["rms_in"], cfg["speeds"], realizations=cfg["realizations"], seed=SEED,
        n_points=cfg["n_points"], progress=sys.stderr.isatty())
    wall = time.perf_counter() - t0
    print(res.table())
    print(f"({len(res.surface.grid.names)} courses x {cfg['speeds'].size} speeds in "
          f"{wall:.0f} s)")
    rng = np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=(1,)))
    levels = []
    for i, x in enumerate(res.rms_in):
        pop = res.speeds_mph[i]
        row = {"rms_in": float(x), **res.counts(i),
               "speeds_mph": [None if not np.isfinite(v) else float(v) for v in pop]}
        if np.all(np.isfinite(pop)):
            row["truth_mph"] = float(pop.mean())
            row["t"] = {str(n): interval_coverage(pop, n, draws=DRAWS, rng=rng)
                        for n in SIZES}
            row["t_without_replacement"] = interval_coverage(
                pop, SAMPLE, draws=DRAWS, replace=False, rng=rng)
            row["bootstrap"] = interval_coverage(
                pop, SAMPLE, draws=BOOT_DRAWS, method="bootstrap",
                resamples=BOOT_RESAMPLES, rng=rng)
            c = row["t"][str(SAMPLE)]
            print(f"{x:.2f} in: truth {c['truth_mph']:.2f} mph; 90 % t interval from "
                  f"{SAMPLE}: covers {100 * c['covered']:.1f} % (+/- {100 * c['stderr']:.1f})"
                  f", without replacement {100 * row['t_without_replacement']['covered']:.1f}"
                  f" %, bootstrap {100 * row['bootstrap']['covered']:.1f} % (+/- "
                  f"{100 * row['bootstrap']['stderr']:.1f})")
        else:
            print(f"{x:.2f} in: some course has no 6 W speed in the grid; no coverage")
        levels.append(row)
    return {"command": "python studies/limit_interval_coverage.py" + (" --quick" * quick),
            "equivalent_cli": (f"ridejax surface m151a1 --rms "
                               f"{','.join(f'{x:g}' for x in cfg['rms_in'])} --realizations "
                               f"{cfg['realizations']} --seed {SEED} --course-points "
                               f"{cfg['n_points']} --speeds {cfg['speeds'][0]:g}:"
                               f"{cfg['speeds'][1] - cfg['speeds'][0]:g}:"
                               f"{cfg['speeds'][-1]:g}"),
            "vehicle": res.vehicle_name, "seed": SEED, "realizations": res.realizations,
            "course_points": res.n_points, "sample": SAMPLE, "draws": DRAWS,
            "bootstrap_draws": BOOT_DRAWS, "bootstrap_resamples": BOOT_RESAMPLES,
            "grid_speeds_mph": [float(v) for v in cfg["speeds"]], "wall_s": wall,
            "levels": levels}, res


def figure(data: dict, res, path: Path) -> None:
    plt = _pyplot()
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 3, figsize=(16.5, 4.6))
    plot_limit_by_roughness(res, axes[0])
    axes[0].set_title(f"{res.realizations} courses per level: mean and 90 % t interval",
                      fontsize=10)

    # Fifty 10-course intervals at one level against its truth.
    ok = [lv for lv in data["levels"] if "truth_mph" in lv]
    lv = ok[len(ok) // 2]
    pop = np.array(lv["speeds_mph"], float)
    rng = np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=(2,)))
    sample = pop[rng.integers(0, pop.size, size=(50, SAMPLE))]
    m, lo, hi = mean_interval(sample)
    hit = (lo <= lv["truth_mph"]) & (lv["truth_mph"] <= hi)
    ax = axes[1]
    for k in range(50):
        ax.plot([k, k], [lo[k], hi[k]], color="C0" if hit[k] else "C3", lw=1.5)
        ax.plot([k], [m[k]], ".", color="C0" if hit[k] else "C3", ms=4)
    ax.axhline(lv["truth_mph"], color="k", lw=1,
               label=f"mean of all {pop.size} courses ({lv['truth_mph']:.2f} mph)")
    ax.set_xlabel(f"sample of {SAMPLE} courses (drawn from the {pop.size})")
    ax.set_ylabel("6 W speed (mph)")
    ax.set_title(f"{lv['rms_in']:g} in RMS: 50 intervals from {SAMPLE} courses; "
                 f"{int((~hit).sum())} miss (red)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.4)

    ax = axes[2]
    for j, lv in enumerate(ok):
        n = [int(k) for k in lv["t"]]
        f = np.array([lv["t"][str(k)]["covered"] for k in n])
        se = np.array([lv["t"][str(k)]["stderr"] for k in n])
        ax.errorbar(np.array(n) * (1 + 0.03 * (j - 1)), 100 * f, yerr=200 * se, fmt="o-",
                    color=f"C{j}", ms=4, capsize=3, label=f"{lv['rms_in']:g} in: Student t")
        b = lv["bootstrap"]
        ax.errorbar([SAMPLE * (1 + 0.03 * (j - 1))], [100 * b["covered"]],
                    yerr=[200 * b["stderr"]], fmt="s", mfc="none", color=f"C{j}", capsize=3,
                    label=f"{lv['rms_in']:g} in: bootstrap")
    ax.axhline(90, color="k", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_xticks(SIZES, [str(k) for k in SIZES])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("courses per interval n")
    ax.set_ylabel("intervals holding the mean (%), +/- 2 SE")
    ax.set_title(f"Coverage of the 90 % interval ({data['draws']} draws; bootstrap "
                 f"{data['bootstrap_draws']})", fontsize=10)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=7)
    fig.suptitle(f"{res.vehicle_name}: 6 W speed over random courses (seed {SEED}; "
                 f"{data['command']})", fontsize=10)
    fig.tight_layout()
    from ridejax._io import atomic_savefig

    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small run (seconds), to studies/out")
    a = ap.parse_args()
    ridejax.use_fast_cpu_loops()  # as the command line does (speed only)
    ridejax.use_cpu_devices()
    data, res = run(a.quick)
    if a.quick:
        out = HERE / "out"
        out.mkdir(exist_ok=True)
        js, png = out / "limit_interval_coverage.json", out / "limit_interval_coverage.png"
    else:
        js = HERE / "figures" / "limit_interval_coverage.json"
        png = REPO / "docs" / "img" / "limit_interval_coverage.png"
    atomic_write_text(js, json.dumps(data, indent=1) + "\n")
    figure(data, res, png)
    print(f"wrote {js.relative_to(REPO)} and {png.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
