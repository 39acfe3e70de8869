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
