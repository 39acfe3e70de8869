"""What every subcommand shares: the output rule, and which files its inputs are.

Every command calls :func:`guard` at the top of its ``run(args)``, before it reads or
computes anything, with the files it will read and the files it will write
(:func:`ridejax._io.check_outputs`): an output that is one of the inputs (after links),
two outputs that are one file, or an existing output without ``--force`` is refused
naming the option and the file, so a mistyped path never costs the user data or a
run's time.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["add_force", "guard", "vehicle_file", "terrain_files", "add_distributed",
           "start_distributed"]


def add_force(p, what: str = "output files") -> None:
    """The ``--force`` option every writing command has."""
    p.add_argument("--force", action="store_true",
                   help=f"replace existing {what} (never an input of the command)")


def vehicle_file(spec) -> Path | None:
    """The file a vehicle argument reads: the path given, or the built-in's shipped file."""
    if spec is None:
        return None
    from ..catalog import builtin_vehicle_path, builtin_vehicles

    p = Path(str(spec))
    try:
        if p.exists():
            return p
    except OSError:
        return None
    key = str(spec).lower().removesuffix(".veh")
    return builtin_vehicle_path(key) if key in builtin_vehicles() else None


def terrain_files(spec) -> list[Path]:
    """The files a terrain argument reads: a file, a catalog name, a folder or a glob."""
    import glob

    from ..catalog import catalog_dir, catalog_files

    s = str(spec)
    p = Path(s)
    try:
        if any(c in s for c in "*?["):
            return [Path(f) for f in sorted(glob.glob(s)) if f.lower().endswith(".ter")]
        if p.is_file():
            return [p]
        folder = p if p.is_dir() else catalog_dir() / s
        if folder.is_dir():
            return sorted(f for f in folder.iterdir()
                          if f.is_file() and f.suffix.lower() == ".ter")
    except OSError:
        return []
    stem = p.name[:-4] if p.name.lower().endswith(".ter") else p.name
    f = catalog_files().get(stem.upper())
    return [f] if f is not None and p.parent == Path(".") else []


def guard(args, outputs: dict, inputs=(), *, append=(), stdin: bool = False) -> None:
    """Apply the output rule (:func:`ridejax._io.check_outputs`) with ``args.force``."""
    from .._io import check_outputs

    check_outputs(outputs, list(inputs), force=bool(getattr(args, "force", False)),
                  append=append, stdin=stdin)


def located(e, file) -> Exception:
    """``e`` (an InputError) with ``file``, and the card where the field has one, filled in."""
    from ..vehicle_cards import field_location

    if file is None or (e.file is not None and e.file != str(file)):
        return e
    card, cols = (e.card, e.columns) if e.card is not None else field_location(file, e.field)
    return e.located(file=str(file), card=card, columns=cols)


def load_vehicle(spec, *, check: bool = True):
    """The vehicle of a command line, checked physically, every error naming its file.

    The checks (:func:`ridejax.validate.validate_vehicle`) run here, at the boundary where
    the file is read, so that an error names the file and card whichever check raises it;
    their warnings are left to the run, which checks again (in a few ms) and says them once.
    ``check=False``: read only (the caller runs :func:`check_vehicle` itself, before any
    result is computed from the vehicle).
    """
    from ..catalog import load_vehicle as _load

    file = vehicle_file(spec)
    vehicle = _load(spec)
    if check:
        check_vehicle(vehicle, file)
    return vehicle


def compile_ahead(read):
    """:func:`ridejax._ahead.start` for a command's programs, with the compilation cache
    on (else an ``Ahead`` that does nothing).

    ``read()`` reads what the programs need, unchecked and silent (the checks, with the
    vehicle's, come later and say what is wrong), and returns ``precompile(lowered)``;
    whatever fails there is dropped: only the thread is speculative about the inputs.
    """
    import warnings

    from .. import _ahead, _aot

    if not _aot.enabled():
        return _ahead.Ahead(None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            precompile = read()
    except Exception:
        return _ahead.Ahead(None)
    return _ahead.start(precompile)


def check_vehicle(vehicle, file):
    """:func:`ridejax.validate.validate_vehicle`, silent, every error naming ``file``."""
    import warnings

    from .. import validate
    from ..errors import InputError

    label = None if file is None else str(file)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return validate.validate_vehicle(vehicle, file=label)
    except InputError as e:
        raise located(e, label) from None


def check_terrain(terrain, file, vehicle=None) -> None:
    """:func:`ridejax.validate.validate_terrain` (with the vehicle), naming ``file``."""
    import warnings

    from .. import validate
    from ..errors import InputError

    label = None if file is None else str(file)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            validate.validate_terrain(terrain, vehicle=vehicle, file=label)
    except InputError as e:
        raise located(e, label) from None


def load_terrain(spec, vehicle=None):
    """The terrain of a command line, checked (with the vehicle), errors naming its file."""
    from ..catalog import load_terrain as _load

    files = terrain_files(spec)
    terrain = _load(spec)
    check_terrain(terrain, files[0] if len(files) == 1 else None, vehicle)
    return terrain


# -- numeric options and sizes, checked before anything is allocated -------------------

MIN_RUN_STEPS = 10
"""A run shorter than this many steps is refused: its metrics would mean nothing (a speed
of 1e6 mph crosses the course in less than one step)."""

MAX_RUN_STEPS = 10_000_000
"""A run longer than this many steps (10 000 s at 1 ms, about 2 GB of per-step arrays for
a jeep when signals are kept) is refused, naming the option and the speed."""

MAX_SPEEDS = 10_000
"""At most this many speeds in a speed list (``--speeds 1:1e-9:2`` would be 1e9)."""


def number(value, option: str, what: str, *, low: float = 0.0, low_ok: bool = False,
           high: float = float("inf"), integer: bool = False):
    """``value`` checked finite and in range (``> low``, or ``>= low`` with ``low_ok``;
    ``<= high``), else an InputError naming the option, the value and what was expected."""
    import math

    from ..errors import InputError

    if value is None:
        return None
    above = f">= {low:g}" if low_ok else f"> {low:g}"
    rng = above + ("" if math.isinf(high) else f" and <= {high:g}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: a number {rng}", field=option, value=value) from None
    if not (math.isfinite(v) and (v >= low if low_ok else v > low) and v <= high):
        raise InputError(f"{what}: a finite number {rng}", field=option, value=value)
    if integer and v != int(v):
        raise InputError(f"{what}: a whole number {rng}", field=option, value=value)
    return int(v) if integer else v


def speeds(text: str, option: str = "--speeds"):
    """:func:`ridejax.sweep.parse_speeds` after counting: at most :data:`MAX_SPEEDS`."""
    import math

    from ..errors import InputError
    from ..sweep import parse_speeds

    s = str(text).strip()
    if ":" in s:
        try:
            a, d, b = (float(p) for p in s.split(":"))
        except ValueError:
            a = d = b = None
        if a is not None and all(math.isfinite(x) for x in (a, d, b)) and d > 0 and b >= a:
            n = math.floor((b - a) / d + 1e-9) + 1
            if n > MAX_SPEEDS:
                raise InputError(f"at most {MAX_SPEEDS} speeds (START:STEP:STOP gives {n:.3g})",
                                 field=option, value=s)
    elif s.count(",") >= MAX_SPEEDS:
        raise InputError(f"at most {MAX_SPEEDS} speeds", field=option, value=s)
    return parse_speeds(s, option)


def speeds_fit(vehicle, terrain, speeds_mph, dt, option: str, *, where: str = "") -> None:
    """:func:`run_steps` of the slowest and the fastest run of a speed list over
    ``terrain`` (every run between them is within both bounds)."""
    for v in (min(speeds_mph), max(speeds_mph)):
        run_steps(vehicle, terrain, float(v), dt, option, where=where)


def run_steps(vehicle, terrain, speed_mph: float, dt, option: str, *,
              where: str = "") -> int:
    """Steps of one run, refused outside [:data:`MIN_RUN_STEPS`, :data:`MAX_RUN_STEPS`].

    ``dt`` None: the default 1 ms (the step the run picks is never larger, so the count is
    a lower bound for the long-run check and exact for ordinary vehicles).
    """
    import math

    from ..errors import InputError
    from ..integrate import DEFAULT_DT, run_seconds
    from ..units import MPH

    step = DEFAULT_DT if dt is None else float(dt)
    t = run_seconds(vehicle, terrain, float(speed_mph) * MPH)
    n = math.floor(t / step + 1e-9) + 1 if math.isfinite(t) else math.inf
    on = f" over {where}" if where else ""
    if n < MIN_RUN_STEPS:
        raise InputError(f"a speed at which the run{on} lasts at least {MIN_RUN_STEPS} steps "
                         f"of {step:g} s: at {speed_mph:g} mph it lasts {t:.3g} s "
                         f"({n} step{'s' if n != 1 else ''})", field=option, value=speed_mph)
    if n > MAX_RUN_STEPS:
        raise InputError(f"a speed at which the run{on} fits: at {speed_mph:g} mph it needs "
                         f"{n:.3g} steps of {step:g} s ({t:.3g} s simulated); the limit is "
                         f"{MAX_RUN_STEPS:.3g} steps", field=option, value=speed_mph)
    return n


def dialogue_stopped(prog: str, e, outcome: str) -> int:
    """Say why a dialogue stopped on its input and return the exit status.

    ``e`` is the :class:`~ridejax.bcret.DialogueEnded` (the input ended: status 1) or
    :class:`~ridejax.bcret.AnswerRefused` (a piped answer refused: status 2, naming its
    line, the answer, the question and the reason) that stopped it; ``outcome`` says
    what became of the output ("no file written", ...).
    """
    import sys

    from ..bcret import AnswerRefused

    print()
    if isinstance(e, AnswerRefused):
        print(f"{prog}: standard input line {e.number}: the answer {e.answer!r} to "
              f"{e.question!r} is refused: {e.reason}; {outcome} (piped answers are not "
              "asked again)", file=sys.stderr)
        return 2
    print(f"{prog}: input ended at {e.question!r}; {outcome}", file=sys.stderr)
    return 1


# Model unit -> (card unit, card units per model unit): a value in the model's unit times
# the factor is the value in the card's; a derivative per model unit divided by it.
CARD_UNITS = {"ft": ("in", 12.0), "ft/s": ("in/s", 12.0), "lb/ft": ("lb/in", 1 / 12.0),
              "lb-s/ft": ("lb-s/in", 1 / 12.0), "lb": ("lb", 1.0)}


def add_units(p) -> None:
    """The ``--units in|ft`` option of a table of breakpoints (JSON stays in ft)."""
    p.add_argument("--units", choices=("in", "ft"), default="in",
                   help="units of the table: in (default; those of the BCRET cards and "
                        "questions: in, in/s, lb/in, lb-s/in) or ft (the model's: ft, "
                        "ft/s, lb/ft, lb-s/ft).  --json is always in the model's units")


def shown_unit(unit: str, units: str) -> tuple[str, float]:
    """``(unit, factor)`` to show a value of model unit ``unit`` in: the model's
    (``units="ft"``) or the cards' (``"in"``, :data:`CARD_UNITS`)."""
    if units == "ft":
        return unit, 1.0
    return CARD_UNITS.get(unit, (unit, 1.0))


def units_phrase(units: str) -> str:
    """Which units a table of breakpoints is in, in words (see :func:`shown_unit`)."""
    return ("the BCRET cards' (in, in/s, lb/in, lb-s/in)" if units == "in"
            else "the model's (ft, ft/s, lb/ft, lb-s/ft)")


# -- several processes (ridejax.distributed) ---------------------------------------------

_CLUSTER_OPTIONS = (("--coordinator", "coordinator"), ("--num-processes", "num_processes"),
                    ("--process-id", "process_id"),
                    ("--distributed-timeout", "distributed_timeout"))


def add_distributed(p) -> None:
    """The options of a command that can run across processes (:func:`start_distributed`)."""
    from ..distributed import (
        DEFAULT_TIMEOUT_S,
        ENV_COORDINATOR,
        ENV_NUM_PROCESSES,
        ENV_PROCESS_ID,
        ENV_TIMEOUT,
    )

    g = p.add_argument_group(
        "several processes", "run the same command, with the same arguments and files, in "
        "every process; the runs are split over every process's devices and process 0 "
        "alone prints and writes (README: several processes)")
    g.add_argument("--distributed", action="store_true",
                   help="join the other processes (jax.distributed): the cluster from the "
                        "options below, else their environment variables, else JAX's "
                        "detection (SLURM, Open MPI)")
    g.add_argument("--coordinator", metavar="HOST:PORT",
                   help=f"process 0's host and a free port, the same in every process "
                        f"(else ${ENV_COORDINATOR})")
    g.add_argument("--num-processes", metavar="N",
                   help=f"how many processes (else ${ENV_NUM_PROCESSES})")
    g.add_argument("--process-id", metavar="I",
                   help=f"this process's id, 0 to N-1; 0 prints and writes (else "
                        f"${ENV_PROCESS_ID})")
    g.add_argument("--distributed-timeout", metavar="S",
                   help=f"seconds to wait for the coordinator at start, and after which a "
                        f"silent process is taken for dead (else ${ENV_TIMEOUT}, else "
                        f"{DEFAULT_TIMEOUT_S})")


def start_distributed(args, outputs=("out",)):
    """Join the other processes if ``--distributed``; first thing in ``run(args)``.

    In a process other than 0: standard output goes nowhere (Python's and the C++
    libraries'), error lines are prefixed ``process I:``, warnings are not shown (process
    0 shows them), and the files named by ``outputs`` (attributes of ``args``) are
    written to a private temporary folder, removed at exit, so that the command runs
    unchanged and only process 0 writes the user's files.  In process 0, what the C++
    libraries print on standard output (gloo's connection lines) goes to standard error,
    so that ``--json`` stays JSON.

    Returns:
        The :class:`ridejax.distributed.Cluster`, or None without ``--distributed``.
    """
    from ..errors import InputError

    if not getattr(args, "distributed", False):
        for flag, attr in _CLUSTER_OPTIONS:
            if getattr(args, attr, None) is not None:
                raise InputError(f"--distributed with {flag} ({flag} describes the cluster "
                                 "a --distributed run joins)", field=flag,
                                 value=getattr(args, attr))
        return None
    from ..distributed import initialize

    cluster = initialize(args.coordinator, args.num_processes, args.process_id,
                         timeout_s=args.distributed_timeout)
    if cluster.num_processes > 1:
        _route_output(cluster.process_id, args, outputs)
    return cluster


class _Prefixed:
    """A text stream that starts every line with ``prefix`` (and is never a terminal)."""

    def __init__(self, stream, prefix: str):
        self._stream, self._prefix, self._at_start = stream, prefix, True

    def write(self, text: str) -> int:
        out = []
        for part in text.splitlines(keepends=True):
            if self._at_start:
                out.append(self._prefix)
            out.append(part)
            self._at_start = part.endswith("\n")
        self._stream.write("".join(out))
        return len(text)

    def isatty(self) -> bool:
        return False

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _route_output(process_id: int, args, outputs) -> None:
    import atexit
    import os
    import shutil
    import sys
    import tempfile
    import warnings

    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None  # not a real file (a captured stream): leave the descriptors alone
    if process_id == 0:
        if fd is not None:
            kept = os.dup(fd)
            os.dup2(sys.stderr.fileno(), fd)
            # Streams on descriptors, not files the command writes (those go
            # through ridejax._io).
            sys.stdout = os.fdopen(kept, "w", encoding=sys.stdout.encoding,
                                   errors=sys.stdout.errors, closefd=True)
        return
    devnull = os.fdopen(os.open(os.devnull, os.O_WRONLY), "w")
    if fd is not None:
        os.dup2(devnull.fileno(), fd)
    sys.stdout = devnull
    sys.stderr = _Prefixed(sys.stderr, f"process {process_id}: ")
    warnings.simplefilter("ignore")
    folder = tempfile.mkdtemp(prefix=f"ridejax-process-{process_id}-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    for attr in outputs:
        path = getattr(args, attr, None)
        if path:
            setattr(args, attr, os.path.join(folder, os.path.basename(os.fspath(path))))
