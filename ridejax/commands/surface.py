"""``ridejax surface``: absorbed power on a speed x terrain grid and the 6 W speeds."""

from __future__ import annotations

import json
import sys

from ._shared import add_force, guard, terrain_files, vehicle_file

HELP = "ride-limiting speeds: absorbed power on a speed x terrain grid (6 W), peak g " \
       "over obstacles (2.5 g)"

DESCRIPTION = """\
Runs the vehicle over every terrain at every speed in one compiled, batched call
(chunked to bound memory, sharded over every device JAX sees), prints the absorbed
power grid and, per terrain, the speed at which the driver reaches 6 W (bracketed on
the grid, then refined by re-simulation).  With --obstacle-heights, the same for the
peak g over semicircular obstacles of each height and the 2.5 g limit.  A run that
diverged is marked "diverged" in the grid, named on stderr and not used: the other
terrains' limiting speeds are still printed (a terrain with a diverged run below its
crossing is "not determined"), and the exit status is 3.  Ctrl-C stops after the
running chunk and prints what was finished.

With --out FILE, each chunk's results are also kept, as it finishes, in a journal
beside the output, FILE.partial (each record written whole and fsynced; a record cut
short by a kill is detected and dropped); the journal is removed once FILE is written.
A job that was killed (time limit, preemption) or stopped with Ctrl-C is continued by
the same command with --resume: the finished chunks are not run again, the others run
(the same chunks as an uninterrupted run), the limiting speeds are refined again, and
FILE is the one an uninterrupted run writes (every value identical; only the wall
times differ).  The journal records what the results are made from (the vehicle and
terrain files' contents, speeds, limits, obstacle and --rms options, --dt, --chunk-size,
--memory-mb, refinement options, the device count and the ridejax/JAX versions);
--resume with other inputs is refused, naming what differs.  With --distributed the
journal is process 0's (on its host, beside its --out file): it alone reads and writes
it, and tells the other processes which chunks are finished.

With --rms R1,R2,... (instead of --terrain), the terrains are --realizations seeded random
courses per RMS level (ridejax.random_profile; each course's seed derived from --seed,
so a run is reproducible and no two courses share one), all run in one batched call;
per level it prints how many courses reach the limit, the mean limiting speed and its
90 % interval (Student t with n-1 degrees of freedom, or --interval bootstrap), the
spread of one course's speed, and, for a level where some course has no speed in the
range, no mean but the count of such courses (widen --speeds)."""


def add_parser(sub):
    p = sub.add_parser("surface", help=HELP, description=DESCRIPTION)
    p.add_argument("vehicle", nargs="?", default="m151a1",
                   help="vehicle file or built-in name (default: m151a1)")
    p.add_argument("--terrain", action="extend", nargs="+", default=None, metavar="T",
                   help="terrain files, catalog names, folders or globs (repeatable; "
                        "default: the shipped random set, 'random')")
    p.add_argument("--rms", metavar="R1,R2,...",
                   help="instead of --terrain: random courses of these RMS roughness levels, "
                        "inches (mean limiting speed and its interval per level)")
    p.add_argument("--realizations", metavar="N",
                   help="random courses per --rms level (default 10; at least 2)")
    p.add_argument("--seed", metavar="S",
                   help="seed of the --rms courses, a whole number >= 0 (default 1)")
    p.add_argument("--interval", choices=("t", "bootstrap"), default=None,
                   help="the --rms levels' 90 %% interval of the mean: t (Student t, n-1 "
                        "degrees of freedom; default) or bootstrap (percentile, 10000 "
                        "resamples)")
    p.add_argument("--course-points", metavar="N",
                   help="points of each --rms course at 1 ft (default 401, as the shipped "
                        "random terrains)")
    p.add_argument("--speeds", default="2:1:40", metavar="START:STEP:STOP",
                   help="speeds, mph, inclusive, or a,b,c (default 2:1:40)")
    p.add_argument("--power-limit", type=float, default=6.0,
                   help="absorbed-power limit, W (default 6)")
    p.add_argument("--obstacle-heights", metavar="H1,H2,...",
                   help="also semicircular obstacles of these heights, inches")
    p.add_argument("--obstacle-speeds", metavar="START:STEP:STOP",
                   help="speeds for the obstacles, mph (default: --speeds)")
    p.add_argument("--limit-g", type=float, default=2.5,
                   help="obstacle peak limit, g (default 2.5)")
    p.add_argument("--lowpass", action="store_true",
                   help="obstacle limit on the 30 Hz low-passed peak (NRMM), not the raw")
    p.add_argument("--no-terrains", action="store_true",
                   help="obstacles only (needs --obstacle-heights)")
    p.add_argument("--no-refine", action="store_true",
                   help="report the grid interpolation, without re-simulation")
    p.add_argument("--xtol", type=float, default=1e-3,
                   help="refinement tolerance, mph (default 0.001)")
    p.add_argument("--chunk-size", type=int, help="runs per compiled call, one group of "
                   "runs a device (default: chosen from the runs' lengths so that runs of "
                   "similar length share a group, within --memory-mb, with up to 8 groups "
                   "a device a call, shared out by length)")
    p.add_argument("--memory-mb", type=float, default=1024.0,
                   help="bound on one chunk's working memory, MB (default 1024): a run "
                        "keeps no time history, so what a chunk holds is its runs' road "
                        "tables (16 bytes per profile point) and their states; it binds "
                        "only for very long or finely spaced profiles")
    p.add_argument("--dt", type=float, default=None,
                   help="step, s (default: chosen as for ride, 0.001 for ordinary vehicles)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (every grid value and limit, with units)")
    p.add_argument("--out", help="also write that JSON to this file")
    p.add_argument("--plot", help="write the figure (.png or .pdf): limit speed vs RMS, "
                   "the power heat map with the limit contour (--rms: the mean and its "
                   "band over the courses), peak g vs speed")
    p.add_argument("--no-progress", action="store_true",
                   help="no estimate or progress bar on stderr (they are shown only when "
                        "stderr is a terminal)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run whose journal (the --out file + '.partial') is "
                        "there: its finished chunks are not run again; refused if its "
                        "inputs differ.  Without a journal it starts from the beginning "
                        "(with a note), so a job script can always pass it.  Without "
                        "--resume, an existing journal that holds finished chunks "
                        "is refused unless --force (which discards it)")
    add_force(p, "the --out and --plot files (and, without --resume, the --out file's "
              "journal)")
    from ._shared import add_distributed

    add_distributed(p)
    return p


def _fingerprint(args, specs, speeds, heights, ospeeds, rms) -> tuple[dict, dict]:
    """What a surface's results are made from, for its journal, and the words naming
    each key: ``(fingerprint, words)``."""
    from .. import __version__
    from ..journal import file_digest

    vf = vehicle_file(args.vehicle)
    fp = {"command": "surface",
          "vehicle": file_digest(vf) if vf is not None else str(args.vehicle)}
    words = {"vehicle": f"the vehicle ({vf if vf is not None else args.vehicle}: its "
                        "contents)"}
    files = [f for sp in specs for f in terrain_files(sp)]
    fp["terrain files"] = len(files)
    words["terrain files"] = "the number of terrain files"
    for i, f in enumerate(files):
        key = f"terrain {i + 1}"
        fp[key] = file_digest(f)
        words[key] = f"terrain file {i + 1}, {f} (its contents)"
    fp.update({
        "--speeds": [float(v) for v in speeds],
        "--power-limit": float(args.power_limit),
        "--rms": None if rms is None else [float(x) for x in rms[0]],
        "--realizations": None if rms is None else int(rms[1]),
        "--seed": None if rms is None else int(rms[2]),
        "--interval": None if rms is None else rms[3],
        "--course-points": None if rms is None else int(rms[4]),
        "--obstacle-heights": heights,
        "--obstacle-speeds": None if heights is None else [float(v) for v in ospeeds],
        "--limit-g": float(args.limit_g),
        "--lowpass": bool(args.lowpass),
        "--no-terrains": bool(args.no_terrains),
        "--no-refine": bool(args.no_refine),
        "--xtol": float(args.xtol),
        "--dt": args.dt,
        "--chunk-size": args.chunk_size,
        "--memory-mb": float(args.memory_mb),
        "ridejax version": __version__,
    })
    for k in fp:
        words.setdefault(k, k)
    return fp, words


def _kept_note(journal) -> str:
    """The interrupted message's words on the journal, or "nothing was written" (then a
    journal that holds no finished chunk is removed)."""
    if journal is not None and journal.chunks() == 0:
        journal.remove()
        journal = None
    if journal is None:
        return "nothing was written"
    return (f"the finished chunks are kept in {journal.path}: the same command with "
            "--resume continues from there")


def resolve_terrains(specs, vehicle=None) -> list:
    """Terrains from names, files, folders (every .ter in it) or globs, in order.

    A catalog subfolder name (``random``) stands for that folder of the shipped set.
    Each is checked (with ``vehicle`` if given), errors naming its file.
    Raises InputError naming the argument that matched nothing.
    """
    from ..errors import InputError
    from ._shared import load_terrain

    def read_terrain(f):
        return load_terrain(f, vehicle)

    out = []
    for spec in specs:
        s = str(spec)
        files = terrain_files(s)
        if any(c in s for c in "*?["):
            if not files:
                raise InputError("a glob matching terrain files (.ter)", field="--terrain",
                                 value=s)
            out += [read_terrain(f) for f in files]
        elif _is_folder(s):
            if not files:
                raise InputError("a folder holding terrain files (.ter)", field="--terrain",
                                 value=s)
            out += [read_terrain(f) for f in files]
        else:
            out.append(load_terrain(s, vehicle))
    return out


def _is_folder(s: str) -> bool:
    from pathlib import Path

    from ..catalog import catalog_dir

    p = Path(s)
    return p.is_dir() or (not p.exists() and (catalog_dir() / s).is_dir())


def comma_floats(text, option: str, expected: str) -> list[float]:
    """``"a,b,c"`` as floats, else an InputError naming ``option`` (``expected``)."""
    from ..errors import InputError

    try:
        return [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise InputError(expected, field=option, value=text) from None


def parse_heights(text):
    from ..errors import InputError

    h = comma_floats(text, "--obstacle-heights", "heights in inches, comma-separated")
    if not h or any(not (0 < x <= 120) for x in h):
        raise InputError("finite heights > 0 and <= 120 (inches)", field="--obstacle-heights",
                         value=text)
    return h


def _levels(args):
    """The --rms options checked: ``(levels_in, realizations, seed, method, points)``, or
    None without --rms (then none of its options may be given)."""
    from ..errors import InputError
    from ..limit_uncertainty import check_levels, check_seed
    from ._shared import number

    if args.rms is None:
        for flag, v in (("--realizations", args.realizations), ("--seed", args.seed),
                        ("--interval", args.interval), ("--course-points", args.course_points)):
            if v is not None:
                raise InputError(f"--rms with {flag} ({flag} sets the random courses)",
                                 field=flag, value=v)
        return None
    for flag, given in (("--terrain", args.terrain), ("--no-terrains", args.no_terrains)):
        if given:
            raise InputError("either --rms (random courses) or --terrain / --no-terrains, "
                             "not both", field=f"--rms and {flag}", value=args.rms)
    levels = check_levels(comma_floats(args.rms, "--rms", "RMS roughness levels in "
                                       "inches, comma-separated"), field="--rms")
    n = number(10 if args.realizations is None else args.realizations, "--realizations",
               "courses per level", low=2, low_ok=True, high=MAX_REALIZATIONS, integer=True)
    seed = check_seed(1 if args.seed is None else args.seed, field="--seed")
    points = number(401 if args.course_points is None else args.course_points,
                    "--course-points", "points per course", low=8, low_ok=True,
                    high=1_000_000, integer=True)
    return levels, n, seed, args.interval or "t", points


MAX_REALIZATIONS = 10_000
"""At most this many --rms courses per level."""


def _fmt(x, width=8, digits=2):
    import math

    return f"{'-':>{width}}" if not math.isfinite(x) else f"{x:{width}.{digits}f}"


def _grid_table(grid, metric, title, col_names, col_sub, bad=None) -> str:
    """The grid, speeds down and terrains across; ``bad`` cells read ``diverged``."""
    import numpy as np

    vals = np.asarray(grid.values.get(metric, np.full((len(col_names),
                                                        grid.speeds_mph.size), np.nan)))
    bad = np.zeros(vals.shape, bool) if bad is None else bad
    lines = [title,
             "  SPEED " + "".join(f"{n[:8]:>9}" for n in col_names),
             "  (MPH) " + "".join(f"{c[:8]:>9}" for c in col_sub)]
    for j, v in enumerate(grid.speeds_mph):
        lines.append(f"{v:7.1f} " + "".join(" " + ("diverged" if b else _fmt(x))
                                           for x, b in zip(vals[:, j], bad[:, j],
                                                           strict=True)))
    if bad.any():
        lines.append("  (diverged: the run went bad (named on stderr); its value is not used)")
    return "\n".join(lines)


def _failures(surface) -> list[str]:
    """One line per diverged run of a surface: the grid's, then the refinement's."""
    import numpy as np

    from ..speed_limit import bad_runs

    g, c = surface.grid, surface.crossings
    t_bad = g.values.get("first_bad_time_s")
    out = []
    for i, j in np.argwhere(bad_runs(g, surface.metric)):
        when = (f" at t = {t_bad[i, j]:.3f} s" if t_bad is not None
                and np.isfinite(t_bad[i, j]) else "")
        out.append(f"the run over {g.names[i]} at {g.speeds_mph[j]:g} mph diverged{when}")
    for i, x in enumerate(c.refine_failed_mph):
        if np.isfinite(x):
            out.append(f"the refinement run over {g.names[i]} at {x:.6g} mph diverged")
    return out


def _limit_table(surface, unit: str, what: str) -> str:
    g, c = surface.grid, surface.crossings
    lo, hi = float(g.speeds_mph.min()), float(g.speeds_mph.max())
    head = f"{c.limit:g} {unit} SPEED PER {what}"
    lines = [head]
    for i, name in enumerate(g.names):
        tag = (f"{surface.heights_in[i]:g} IN" if surface.heights_in is not None
               else f"{g.rms_in[i]:.2f} IN RMS")
        lines.append(f"  {name:<10} {tag:>12}   {c.describe(i, lo, hi, unit)}")
    pairs = surface.non_monotone_heights()
    if pairs:
        env = surface.envelope_mph()
        said = ", ".join(f"{h1:g} IN at {v1:.2f} MPH is above {h0:g} IN at {v0:.2f} MPH"
                         for h0, v0, h1, v1 in pairs)
        lines.append(f"  note: not monotone in height ({said}): each row is the first "
                     f"speed at which the peak over that obstacle reaches {c.limit:g} {unit}; "
                     "a taller semicircle is also longer (its radius is its height), so at "
                     "one speed it rises more slowly and its peak need not be higher.")
        lines.append("  lowest speed over every obstacle up to each height (MPH): "
                     + ", ".join(f"{h:g} IN {_envelope_word(e)}" for h, e in
                                 sorted(zip(surface.heights_in, env, strict=True))))
    return "\n".join(lines)


def _envelope_word(e: float) -> str:
    import math

    return "not reached" if e == math.inf else "unknown" if math.isnan(e) else f"{e:.2f}"


def _batch_note(surface) -> str:
    g = surface.grid
    runs = len(g.names) * g.speeds_mph.size
    c = surface.crossings
    ratio = g.executed_steps / g.useful_steps if g.useful_steps else float("nan")
    refine = (f", refinement {surface.refine_s:.1f} s ({c.refine_runs} runs)"
              if c.refined else "")
    per = g.chunk_size // g.n_devices
    where = (f"{g.chunks_total} chunk(s) of {g.chunk_size}, {g.n_devices} device(s) "
             f"({per} runs a device" if g.slots == 1 else
             f"{g.chunks_total} chunk(s) of up to {g.chunk_size * g.slots} runs, "
             f"{g.n_devices} device(s) (each up to {g.slots} groups of {per} runs in turn")
    return (f"({runs} runs in one compiled kernel: {where}, each group its own step "
            f"count), {g.useful_steps:,} steps of {g.dt * 1e3:g} ms needed, {ratio:.3f} x "
            f"executed; grid {g.wall_s:.1f} s{refine})")


def _compile_ahead(args, vehicle, specs):
    """:func:`._shared.compile_ahead` for the terrain grid of these arguments (a no-op
    without a terrain grid, with --distributed, or with the compilation cache off)."""
    from .. import _ahead
    from ..catalog import load_terrain
    from ..crossings import checked_step
    from ..speed_limit import surface_plan
    from ..sweep import parse_speeds
    from ._shared import compile_ahead

    if not specs or getattr(args, "distributed", None):
        return _ahead.Ahead(None)

    def read():
        terrains = [load_terrain(f) for s in specs for f in (terrain_files(s) or [s])]
        speeds = parse_speeds(args.speeds, "--speeds")
        dt = checked_step(vehicle, terrains, args.dt, validate=False)
        return lambda lowered: surface_plan(
            vehicle, terrains, speeds, dt=dt, chunk_size=args.chunk_size,
            memory_mb=args.memory_mb).precompile(lowered=lowered)

    return compile_ahead(read)

def run(args) -> int:
    from ._shared import start_distributed

    start_distributed(args, outputs=("out", "plot"))  # before anything computes
    import time

    import numpy as np

    from .._io import atomic_write_text
    from ..errors import InputError
    from ..speed_limit import bad_runs, obstacle_surface, speed_limit_surface
    from ..sweep import SweepInterrupted
    from ._shared import check_vehicle, load_vehicle, number, speeds_fit
    from ._shared import speeds as parse_speeds

    t0 = time.perf_counter()
    number(args.power_limit, "--power-limit", "an absorbed-power limit (W)")
    number(args.limit_g, "--limit-g", "an obstacle peak limit (g)")
    number(args.xtol, "--xtol", "a refinement tolerance (mph)", high=10.0)
    number(args.memory_mb, "--memory-mb", "a memory bound (MB)")
    number(args.chunk_size, "--chunk-size", "runs per compiled call", low=1, low_ok=True,
           integer=True)
    number(args.dt, "--dt", "a step (s)")
    rms = _levels(args)
    specs = [] if args.no_terrains or rms is not None else (args.terrain or ["random"])
    from ..journal import Journal, journal_path

    if args.resume and not args.out:
        raise InputError("--out FILE with --resume (the journal it continues is "
                         "FILE.partial)", field="--resume")
    jpath = journal_path(args.out) if args.out else None
    inputs = [vehicle_file(args.vehicle), *(f for s in specs for f in terrain_files(s))]

    def check_outputs():
        held = jpath is not None and (jpath.exists() or jpath.is_symlink())
        if held and not args.resume and not args.force:
            from .._io import refuse_overwrite
            from ..journal import chunks_in

            refuse_overwrite(jpath, *inputs, field="--out's journal")
            n = chunks_in(jpath)
            if n is None:
                raise InputError("no file there: it is the --out file's journal, and this "
                                 "is no ridejax journal (--force replaces it)",
                                 file=str(jpath), field="--out")
            if n:  # a journal with no finished chunk holds nothing to lose
                raise InputError("no journal of an unfinished run (this one holds the "
                                 f"{n} finished chunk(s) of a surface that did not finish: "
                                 "--resume continues it, --force discards it and starts "
                                 "again)", file=str(jpath), field="--out")
        # The journal is always allowed to exist here (the rule above); resuming one, the
        # --out file may be replaced: the run that wrote the journal was allowed to.
        guard(args, {"--out": args.out, "--out's journal": jpath, "--plot": args.plot},
              inputs, append=("--out's journal", *(("--out",) if args.resume and held
                                                   else ())))
        return None, []

    # Across processes the user's files are process 0's (the others write to a private
    # folder): it applies the rules, and a refusal ends every process alike.
    from ..distributed import from_main

    from_main(check_outputs)
    vehicle = load_vehicle(args.vehicle, check=False)
    # The terrain grid's kernel compiles on the second core while the vehicle is checked
    # (ridejax._ahead: speculative, joined before the grid; changes no number).
    ahead = _compile_ahead(args, vehicle, specs)
    ahead.wait_traced()  # its trace first: its XLA compile is the longest stretch
    check_vehicle(vehicle, vehicle_file(args.vehicle))
    dt = args.dt
    speeds = parse_speeds(args.speeds, "--speeds")
    heights = parse_heights(args.obstacle_heights) if args.obstacle_heights else None
    ospeeds = (parse_speeds(args.obstacle_speeds, "--obstacle-speeds")
               if args.obstacle_speeds else speeds)
    if args.no_terrains and heights is None:
        raise InputError("--obstacle-heights with --no-terrains", field="--no-terrains")
    terrains = (None if args.no_terrains or rms is not None
                else resolve_terrains(args.terrain or ["random"], vehicle))
    for t in terrains or []:
        speeds_fit(vehicle, t, speeds, dt, "--speeds", where=t.name or t.label)
    if rms is not None:
        from ..roughness import random_profile

        course = random_profile(float(rms[0][0]), seed=0, n_points=rms[4])  # all this long
        speeds_fit(vehicle, course, speeds, dt, "--speeds", where="the random courses")
    if heights is not None:
        from ..speed_limit import obstacle_terrain

        for h in heights:
            speeds_fit(vehicle, obstacle_terrain(h), ospeeds, dt, "--obstacle-speeds"
                       if args.obstacle_speeds else "--speeds", where=f"the {h:g}-in obstacle")
    # Where the run is, for an honest message on Ctrl-C: setting up a grid (bridging,
    # validation, before its first chunk), running it, or refining its crossings.
    phase = {"what": "terrain", "stage": "setup"}

    def on_chunk(done, total):
        phase["stage"] = "refine" if done >= total else "grid"

    from ..sweep import Progress

    progress = Progress(bar=not args.no_progress and sys.stderr.isatty(), callback=on_chunk)
    common = dict(refine=not args.no_refine, xtol_mph=args.xtol, dt=dt,
                  chunk_size=args.chunk_size, memory_mb=args.memory_mb, progress=progress)

    journal = None
    if jpath is not None:
        fp, words = _fingerprint(args, specs, speeds, heights, ospeeds, rms)
        journal = Journal(jpath, fp, resume=args.resume, words=words)
        said = journal.main  # process 0 says it: the journal is on its host
        if said and args.resume and not journal.resumed:
            print(f"ridejax surface: no journal {jpath} to resume: starting from the "
                  "beginning", file=sys.stderr)
        elif said and journal.resumed:
            dropped = ("; a damaged or incomplete last record was dropped (its chunk "
                       "runs again)"
                       if journal.dropped else "")
            print(f"ridejax surface: resuming from {jpath}: {journal.chunks_held()} "
                  f"chunk(s) finished earlier are not run again{dropped}", file=sys.stderr)
    section = (lambda name: None) if journal is None else journal.section

    ter = obs = lev = None
    try:
        if terrains is not None:
            ahead.join()
            ter = speed_limit_surface(vehicle, terrains, speeds, limit_w=args.power_limit,
                                      journal=section("terrain"), **common)
        if rms is not None:
            from ..limit_uncertainty import limit_speed_by_roughness

            phase.update(what="random course", stage="setup")
            levels, n, seed, method, points = rms
            lev = limit_speed_by_roughness(vehicle, levels, speeds, realizations=n, seed=seed,
                                           limit_w=args.power_limit, method=method,
                                           n_points=points,
                                           journal=section("random course"), **common)
        if heights is not None:
            phase.update(what="obstacle", stage="setup")
            obs = obstacle_surface(vehicle, heights, ospeeds, limit_g=args.limit_g,
                                   lowpass=args.lowpass, journal=section("obstacle"),
                                   **common)
    except SweepInterrupted as e:
        g = e.partial
        metric = ("absorbed_power_w" if phase["what"] != "obstacle"
                  else ("peak_g_30hz" if args.lowpass else "peak_g"))
        vals = np.asarray(g.values.get(metric, np.full((len(g.names), g.speeds_mph.size),
                                                       np.nan)))
        done = int(np.isfinite(vals).sum())
        runs = len(g.names) * g.speeds_mph.size
        note = (f"interrupted after {g.chunks_done} of {g.chunks_total} chunks ({done} of "
                f"{runs} runs) of the {phase['what']} grid")
        kept = _kept_note(journal)
        if args.json:
            print(json.dumps({
                "interrupted": True, "message": f"{note}; {kept}",
                "vehicle": vehicle.name, "grid": phase["what"], "metric": metric,
                "chunks_done": g.chunks_done, "chunks_total": g.chunks_total,
                "speeds_mph": [float(v) for v in g.speeds_mph], "names": list(g.names),
                "values": [[float(x) if np.isfinite(x) else None for x in row]
                           for row in vals],
            }, indent=2))
        else:
            col_sub = ([f"{x:.2f}IN" for x in g.rms_in] if phase["what"] != "obstacle"
                       else ["" for _ in g.names])
            print(_grid_table(g, metric, "INTERRUPTED: the runs finished so far", g.names,
                              col_sub))
        print(f"ridejax surface: {note}; the {'JSON' if args.json else 'table'} above is "
              f"all that was printed; {kept}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        if phase["stage"] == "refine":
            note = (f"interrupted while refining the {phase['what']} limiting speeds (the "
                    "grid was finished but is not printed)")
        else:
            note = (f"interrupted while setting up the {phase['what']} grid (before its "
                    "first chunk finished)")
        kept = _kept_note(journal)
        if args.json:
            print(json.dumps({"interrupted": True, "message": f"{note}; {kept}",
                              "vehicle": vehicle.name, "grid": phase["what"],
                              "stage": phase["stage"]}, indent=2))
        print(f"ridejax surface: {note}; {kept}", file=sys.stderr)
        return 130

    # Diverged runs were left out of the limiting speeds (speed_limit marks the rows
    # they make uncertain); everything is printed and written, then they are named and
    # the status is 3, so a script cannot mistake the result for a clean one.
    failed = [f for s in (ter, None if lev is None else lev.surface, obs) if s is not None
              for f in _failures(s)]

    out = {
        "vehicle": vehicle.name,
        "units": {"speed": "mph", "absorbed_power": "W", "peak": "g", "rms": "g",
                  "roughness": "in RMS (detrended)", "height": "in", "time": "s"},
        "terrains": ter.to_json() if ter is not None else None,
        "roughness_levels": lev.to_json() if lev is not None else None,
        "obstacles": obs.to_json() if obs is not None else None,
        "wall_s": time.perf_counter() - t0,
    }
    if args.out:
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
        journal.remove()  # only now: the results it held are in the --out file
    if args.plot:
        from ..plotting import plot_speed_limit_summary

        plot_speed_limit_summary(ter, obs, args.plot, levels=lev)
    if args.json:
        print(json.dumps(out, indent=2))
        return _report_failures(failed)

    print(f"VEHICLE IDENTIFICATION {vehicle.name}")
    if ter is not None:
        g = ter.grid
        print()
        print(_grid_table(g, "absorbed_power_w",
                          f"ABSORBED POWER OF DRIVER (WATTS), {len(g.names)} TERRAINS x "
                          f"{g.speeds_mph.size} SPEEDS", g.names,
                          [f"{x:.2f}IN" for x in g.rms_in],
                          bad=bad_runs(g, "absorbed_power_w")))
        print()
        print(_limit_table(ter, "W", "TERRAIN"))
        print(_batch_note(ter))
    if lev is not None:
        print()
        print(lev.table())
        print("  (every course's seed, speed and grid values: --json or --out)")
        print(_batch_note(lev.surface))
    if obs is not None:
        g = obs.grid
        which = "30 HZ LOW-PASSED PEAK" if args.lowpass else "PEAK"
        print()
        print(_grid_table(g, obs.metric, f"{which} ACCELERATION (G S) OVER SEMICIRCULAR "
                          "OBSTACLES", [f"{h:g} IN" for h in heights],
                          ["" for _ in heights], bad=bad_runs(g, obs.metric)))
        print()
        print(_limit_table(obs, "G", "OBSTACLE"))
        print(_batch_note(obs))
    if args.out:
        print(f"\nJSON written to {args.out}")
    if args.plot:
        print(f"figure written to {args.plot}")
    print(f"total wall time {time.perf_counter() - t0:.1f} s")
    return _report_failures(failed)


def _report_failures(failed: list[str]) -> int:
    """Name every diverged run on stderr; the exit status (3 if any, else 0)."""
    for f in failed:
        print(f"ridejax surface: error: {f}", file=sys.stderr)
    if failed:
        print(f"ridejax surface: {len(failed)} run(s) diverged and were not used; the "
              "limiting speeds above are from the good runs", file=sys.stderr)
    return 3 if failed else 0
