"""The built-in catalog: names -> the shipped vehicle and terrain files, and loading by name.

The vehicle files ship in ``ridejax/data`` (``"m151a1"``: the Appendix I test jeep); the
terrain files are the Appendix IV catalog (``terrains/`` in a checkout,
``ridejax/data/terrains`` in a wheel).  This module sits above both card readers
(:mod:`ridejax.cards`) and :mod:`ridejax.terrain`, which know nothing of names: a
name is looked up here and the file read there.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

from .errors import InputError
from .terrain import Terrain, rms_roughness_in
from .terrain_cards import read_terrain
from .vehicle import Vehicle
from .vehicle_cards import read_vehicle

__all__ = [
    "builtin_vehicles",
    "builtin_vehicle_path",
    "load_vehicle",
    "catalog_dir",
    "catalog_files",
    "catalog",
    "load_terrain",
]


# -- built-in vehicles -----------------------------------------------------------------


def _data_dir():
    return importlib.resources.files("ridejax") / "data"


def builtin_vehicles() -> list[str]:
    """Names of the vehicle files shipped in ``ridejax/data`` (e.g. ``["m151a1"]``)."""
    return sorted(
        p.name[: -len(".veh")] for p in _data_dir().iterdir()
        if p.is_file() and p.name.endswith(".veh")
    )


def builtin_vehicle_path(name: str = "m151a1") -> Path:
    """Path of a shipped vehicle file, e.g. the Appendix I test jeep ``"m151a1"``.

    Raises:
        InputError: no such built-in vehicle.
    """
    p = _data_dir() / f"{name}.veh"
    if not p.is_file():
        raise InputError(f"one of the built-in vehicles ({', '.join(builtin_vehicles())})",
                         field="vehicle name", value=name)
    return Path(str(p))


def load_vehicle(name_or_path: str | os.PathLike) -> Vehicle:
    """A vehicle from a classic file path, or a built-in name (e.g. ``"m151a1"``)."""
    p = Path(name_or_path)
    if p.exists():
        return read_vehicle(p)
    names = builtin_vehicles()
    key = str(name_or_path).lower().removesuffix(".veh")
    if key in names:
        return read_vehicle(builtin_vehicle_path(key))
    raise InputError(
        f"an existing vehicle file or a built-in vehicle ({', '.join(names)})",
        file=str(name_or_path),
    )


# -- the shipped terrain catalog -------------------------------------------------------


def catalog_dir() -> Path:
    """The folder of the shipped terrain files (``*.ter``).

    In a wheel they are package data at ``ridejax/data/terrains`` (pyproject's
    force-include of ``terrains/``); in a source checkout or editable install they are
    the repository's ``terrains/`` folder, two levels above this module.
    """
    try:
        packaged = importlib.resources.files("ridejax") / "data" / "terrains"
        if packaged.is_dir():
            return Path(str(packaged))
    except (ModuleNotFoundError, OSError):
        pass
    return Path(__file__).resolve().parents[1] / "terrains"


def catalog_files() -> dict[str, Path]:
    """Shipped files by upper-case stem: the catalog folder, then its subfolders.

    Subfolders (``random/``: the generated profiles of stated RMS roughness) are
    searched one level deep; a name in the top folder wins over one below it.
    """
    folder = catalog_dir()
    if not folder.is_dir():
        return {}
    found: dict[str, Path] = {}
    entries = sorted(folder.iterdir())
    subfolders = [p for p in entries if p.is_dir() and not p.name.startswith((".", "_"))]
    for where in [entries] + [sorted(d.iterdir()) for d in subfolders]:
        for p in where:
            if p.is_file() and p.suffix.lower() == ".ter":
                found.setdefault(p.stem.upper(), p)
    return found


def catalog() -> list[dict]:
    """The shipped terrains, Appendix IV style, sorted by name.

    Each entry: ``name`` (file stem, upper case), ``rms_in`` (detrended RMS roughness,
    inches, :func:`~ridejax.terrain.rms_roughness_in`; for a discrete obstacle this
    only measures its size), ``length_ft`` (``(points - 1) * spacing``; Appendix IV
    prints ``points * spacing``), ``spacing_ft``, ``points``, ``description`` (the
    file's label) and ``path``.
    """
    out = []
    for name, path in catalog_files().items():
        t = read_terrain(path)
        out.append({
            "name": name,
            "rms_in": rms_roughness_in(t),
            "length_ft": float(t.length),
            "spacing_ft": float(t.spacing),
            "points": t.n_points,
            "description": t.label,
            "path": path,
        })
    return out


def load_terrain(name_or_path: str | os.PathLike) -> Terrain:
    """A terrain from a file path or a catalog name (``"round6"``, ``"ROUND6.ter"``).

    An existing file is read as given; otherwise the name (case-insensitive, with or
    without ``.ter``) is looked up in :func:`catalog_dir`.  Raises
    :class:`~ridejax.errors.InputError` listing the catalog's names when neither works.
    """
    p = Path(name_or_path)
    if p.is_file():
        return read_terrain(p)
    stem = p.name[:-4] if p.name.lower().endswith(".ter") else p.name
    files = catalog_files()
    if p.parent == Path(".") and stem.upper() in files:
        return read_terrain(files[stem.upper()])
    known = ", ".join(files) or "none found in " + str(catalog_dir())
    raise InputError(f"an existing terrain file or a catalog name ({known})",
                     field="terrain", value=str(name_or_path))
