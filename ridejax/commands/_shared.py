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

__all__ = ["add_force", "guard", "vehicle_file", "terrain_files"]


def add_force(p, what: str = "output files") -> None:
    """The ``--force`` option every writing command has."""
    p.add_argument("--force", action="store_true",
                   help=f"replace existing {what} (never an input of the command)")


def vehicle_file(spec) -> Path | None:
    """The file a vehicle argument reads: the path given, or the built-in's shipped file."""
    if spec is None:
        return None
    from ..cards import builtin_vehicle_path, builtin_vehicles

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

    from ..terrain import _catalog_files, catalog_dir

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
    f = _catalog_files().get(stem.upper())
    return [f] if f is not None and p.parent == Path(".") else []


def guard(args, outputs: dict, inputs=(), *, append=(), stdin: bool = False) -> None:
    """Apply the output rule (:func:`ridejax._io.check_outputs`) with ``args.force``."""
    from .._io import check_outputs

    check_outputs(outputs, list(inputs), force=bool(getattr(args, "force", False)),
                  append=append, stdin=stdin)


def located(e, file) -> Exception:
    """``e`` (an InputError) with ``file``, and the card where the field has one, filled in."""
    from ..cards import field_location

    if file is None or (e.file is not None and e.file != str(file)):
        return e
    card, cols = (e.card, e.columns) if e.card is not None else field_location(file, e.field)
    return e.located(file=str(file), card=card, columns=cols)


def load_vehicle(spec):
    """The vehicle of a command line, checked physically, every error naming its file.

    The checks (:func:`ridejax.validate.validate_vehicle`) run here, at the boundary where
    the file is read, so that an error names the file and card whichever check raises it;
    their warnings are left to the run, which checks again (in a few ms) and says them once.
    """
    import warnings

    from .. import validate
    from ..errors import InputError
    from ..run import load_vehicle as _load

    file = vehicle_file(spec)
    vehicle = _load(spec)
    label = None if file is None else str(file)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            validate.validate_vehicle(vehicle, file=label)
    except InputError as e:
        raise located(e, label) from None
    return vehicle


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
    from ..run import load_terrain as _load

    files = terrain_files(spec)
    terrain = _load(spec)
    check_terrain(terrain, files[0] if len(files) == 1 else None, vehicle)
    return terrain
