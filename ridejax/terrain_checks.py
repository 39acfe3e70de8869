"""Physical checks of a terrain profile before a run: spacing, elevations, size, steps a
wheel cannot climb, a profile shorter than the wheelbase (:func:`validate_terrain`)."""

from __future__ import annotations

import math

import numpy as np

from .dynamics import host_float
from .errors import InputError, warn
from .terrain import Terrain
from .units import INCH
from .vehicle import Vehicle

__all__ = [
    "MAX_ELEVATION_FT",
    "MAX_TERRAIN_FT",
    "MAX_ROAD_POINTS",
    "MAX_BRIDGE_PAIRS",
    "MAX_DROP_FT",
    "validate_terrain",
]


MAX_ELEVATION_FT = 1.0e4
"""Terrain elevations beyond +-10 000 ft from the file's datum are refused."""

MAX_TERRAIN_FT = 1.0e6
"""A terrain longer than this (ft, 190 miles) is refused: a DISINC or NTER slip."""

MAX_ROAD_POINTS = 50_000_000
"""A bridged profile of more points than this (400 MB) is refused (spacing vs DIAM)."""

MAX_BRIDGE_PAIRS = 200_000_000
"""Tire bridging compares each point of the bridged profile with every profile point under
the wheel: more pairs than this (a DISINC of 1e-7 ft puts 3e7 points under a 32-in wheel;
minutes, then gigabytes) is refused, naming DISINC."""

MAX_DROP_FT = 10.0
"""A terrain that falls more than this (ft) within a wheel radius is refused: a cliff."""


# -- terrain ---------------------------------------------------------------------------


def validate_terrain(terrain: Terrain, *, vehicle: Vehicle | None = None,
                     file: str | None = None) -> tuple[str, ...]:
    """Check a terrain, and its fit to a vehicle; raise or warn naming the field.

    Errors (:class:`~ridejax.errors.InputError`): fewer than 2 points (``NTER``); a
    spacing that is not positive and finite, or a profile longer than
    :data:`MAX_TERRAIN_FT` (``DISINC``); a non-finite elevation or one beyond
    +-:data:`MAX_ELEVATION_FT` (``ATAB(k)``); with a vehicle, a bridged profile of more
    than :data:`MAX_ROAD_POINTS` points (``DIAM``), a rise of more
    than its wheel radius ``R`` within a horizontal distance ``R`` (``ATAB(k)``: a wall
    a rolling rigid wheel cannot climb, its path would turn vertical and the tire input
    be unbounded; a uniform grade trips it only past 45 degrees; with DIAM = 0, 1 ft
    within 1 ft).  The Appendix IV obstacles pass for the jeep (ROUND12 rises 12 in
    within the jeep's 16 in radius); a drop of more than :data:`MAX_DROP_FT` within
    ``R`` (``ATAB(k)``: a cliff).

    Warnings: with a vehicle, a profile shorter than its wheelbase.  Nothing is
    changed: the profile is extended level at both ends, at its first and last
    elevation, so the front wheel leaves it before the rear wheel reaches it; the run
    still lasts ``(length + wheelbase + 4 ft) / speed``.

    A point count that disagrees with NTER is the card reader's to find
    (:func:`ridejax.cards.parse_terrain`).

    Returns:
        The messages of the warnings issued.
    """
    name = file or terrain.name or "terrain"
    try:
        z = np.asarray(terrain.elevation, dtype=float)
        dx = float(terrain.spacing)
    except Exception:
        raise InputError("a concrete terrain (validate it outside jit and vmap)", file=file,
                         field="terrain") from None
    if z.ndim != 1:
        raise InputError("one terrain profile, not a batch", file=file, field="terrain")
    if z.size < 2:
        raise InputError("at least 2 terrain points", file=file, field="NTER", value=z.size)
    if not (math.isfinite(dx) and dx > 0):
        raise InputError("a positive, finite spacing (ft)", file=file, field="DISINC", value=dx)
    bad = ~np.isfinite(z) | (np.abs(np.where(np.isfinite(z), z, 0.0)) > MAX_ELEVATION_FT)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"a finite elevation within +-{MAX_ELEVATION_FT:g} ft", file=file,
                         field=f"ATAB({k + 1})", value=float(z[k]))
    length = (z.size - 1) * dx
    if length > MAX_TERRAIN_FT:
        raise InputError(f"a profile at most {MAX_TERRAIN_FT:g} ft long: NTER x DISINC gives "
                         f"{length:.3g} ft", file=file, field="DISINC", value=dx)
    notes: list[str] = []
    if vehicle is not None:
        d = host_float(vehicle.tire_diameter)
        if d > 0:
            points = (z.size - 1) * math.ceil(dx / min(dx, d / 32.0) - 1e-9) + 1
            if points > MAX_ROAD_POINTS:
                raise InputError(
                    f"a wheel diameter the bridging can follow on this profile: at DISINC = "
                    f"{dx:g} ft the bridged profile would have {points:.3g} points (limit "
                    f"{MAX_ROAD_POINTS:.3g})", file=file, field="DIAM", value=d * 12.0)
            under = math.ceil(d / dx) + 1
            if under * points > MAX_BRIDGE_PAIRS:
                raise InputError(
                    f"a spacing the tire bridging can follow: at DISINC = {dx:g} ft, "
                    f"{under:.3g} profile points lie under the {d * 12:g}-in wheel, "
                    f"{under * points:.3g} comparisons (limit {MAX_BRIDGE_PAIRS:.3g})",
                    file=file, field="DISINC", value=dx)
        window = 0.5 * d if d > 0 else 1.0
        k, rise = _max_rise(z, dx, window)
        if rise > window:
            what = f"the wheel radius ({window / INCH:g} in)" if d > 0 else "1 ft (DIAM = 0)"
            raise InputError(
                f"no rise of more than {what} within that horizontal distance: the profile "
                f"rises {rise / INCH:.4g} in up to point {k + 1}, a wall the rolling rigid "
                "wheel cannot climb (its path would turn vertical)", file=file,
                field=f"ATAB({k + 1})", value=float(z[k]))
        k, drop = _max_rise(-z, dx, window)
        if drop > MAX_DROP_FT:
            raise InputError(
                f"no drop of more than {MAX_DROP_FT:g} ft within {window / INCH:g} in: the "
                f"profile falls {drop:.4g} ft into point {k + 1}, a cliff (a crash, not a "
                "ride)", file=file, field=f"ATAB({k + 1})", value=float(z[k]))
        wheelbase = float(np.ptp(np.asarray(vehicle.wheel_x, float)))
        if length < wheelbase:
            text = (f"{name}: length {length:g} ft is shorter than the wheelbase "
                    f"{wheelbase:g} ft; the profile is extended level at both ends (at its "
                    "first and last elevation), so the wheels cross it one at a time")
            notes.append(text)
            warn(text)
    return tuple(notes)


def _max_rise(z: np.ndarray, dx: float, window: float) -> tuple[int, float]:
    """The point ``k`` and the largest rise of the profile into it over ``window`` ft.

    ``rise_k = z_k - min z(x)`` over ``x`` in ``[x_k - window, x_k]`` of the polygon
    (extended level before the first point): the knots in the window, by a running
    minimum built by doubling (O(n log w)), and the interpolated window start.
    """
    n = z.size
    x = np.arange(n) * dx
    low = np.interp(x - window, x, z)
    w = min(n, int(math.floor(window / dx + 1e-9)) + 1)
    run = z.copy()
    span = 1
    while span < w:
        step = min(span, w - span)
        run[step:] = np.minimum(run[step:], run[:-step])
        span += step
    rise = z - np.minimum(run, low)
    k = int(np.argmax(rise))
    return k, float(rise[k])
