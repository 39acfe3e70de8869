"""Random terrain profiles of a stated RMS roughness (seeded, reproducible).

The surveyed cross-country courses of TR 12413 Appendix IV (APG, Ft. Knox, Ft. Hood,
Perryman) are not available; these generated profiles stand in for them, and are named
as what they are (``RAND200`` is a random profile of 2.00 in RMS), never by a course's
name.

The spectrum (our choice; the report gives only each course's RMS): a one-sided
displacement power spectral density of the ISO 8608 shape with waviness ``w = 2``,

    S(n) = S0 (n / n0)^-w        for  1/wavelength_max_ft <= n <= 1/wavelength_min_ft,

zero outside (``n`` spatial frequency, cycles/ft).  A profile is the sum of harmonics on
the grid ``n_k = k / (N dx)`` (``N`` points at spacing ``dx``) inside the band, with
amplitudes ``sqrt(2 S(n_k) dn)`` and independent phases uniform on ``[0, 2 pi)`` drawn
from ``numpy.random.default_rng(seed)``.  The level ``S0`` is not a free choice: the
profile's least-squares line is removed (the same detrending as
:func:`ridejax.terrain.rms_roughness_in`, which the catalog's RMS figures quote) and the
result is scaled so that its RMS is exactly the requested one; it is then shifted to
start at elevation 0 (a constant, which changes no RMS) and rounded to 1e-6 ft so that
a file written with :func:`ridejax.cards.write_terrain` reads back the same numbers.
The rounding moves the RMS by at most the rounding itself, 5e-7 ft = 6e-6 in.

Default band: every harmonic the table holds, from the fundamental (wavelength
``N dx``, 401 ft for the shipped 401-point profiles at 1 ft) down to 2 ft (twice the
1 ft spacing of the surveyed courses, the shortest a 1 ft table can hold), so no
wavelength limit is picked by hand.  With ``w = 2`` each octave of wavelength carries
variance in proportion to the wavelength, so the RMS figure is set mostly by the longest
waves while the ride is set by those near the vehicle's body and wheel modes (roughly
5-30 ft at ride speeds): the upper limit decides how rough a given RMS rides.  As a
sanity check against the one surveyed run the report prints (Figure 2: the M151A1 over
APG31, 401 points at 1 ft, 3.88 in RMS, 15 mph: 5.02 W), the Appendix I jeep over
3.88 in profiles of this spectrum at 15 mph absorbs 2.97-4.76 W (seeds 1-4; the README
states it and ``tests/test_readme.py`` recomputes it).  One number from one vehicle: a
plausibility check, not a validation (terrains/README.md).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputError
from .terrain import Terrain

__all__ = [
    "WAVINESS",
    "WAVELENGTH_MIN_FT",
    "WAVELENGTH_MAX_FT",
    "random_profile",
    "random_name",
]

WAVINESS = 2.0
"""ISO 8608 waviness ``w``: displacement PSD ~ n^-w (cycles/ft)."""

WAVELENGTH_MIN_FT = 2.0
"""Default shortest wavelength, ft."""

WAVELENGTH_MAX_FT = None
"""Default longest wavelength: None, the profile's own period ``n_points * spacing_ft``."""


def random_name(rms_in: float) -> str:
    """The shipped name of a random profile of ``rms_in`` inches: ``RAND`` + hundredths.

    ``random_name(2.0) == "RAND200"``, ``random_name(0.5) == "RAND050"``.
    """
    return f"RAND{round(rms_in * 100):03d}"


def _positive(value, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError("a number", field=field, value=value) from None
    if not (math.isfinite(v) and v > 0):
        raise InputError("a positive, finite number", field=field, value=value)
    return v


def random_profile(
    rms_in: float,
    *,
    seed: int,
    n_points: int = 401,
    spacing_ft: float = 1.0,
    wavelength_min_ft: float | None = None,
    wavelength_max_ft: float | None = WAVELENGTH_MAX_FT,
    waviness: float = WAVINESS,
    label: str | None = None,
    name: str | None = None,
) -> Terrain:
    """A seeded random profile whose detrended RMS roughness is ``rms_in`` inches.

    Spectrum, detrending, scaling and rounding as in the module docstring.

    Args:
        rms_in: RMS roughness after removing the least-squares line, inches (> 0).
        seed: seed of ``numpy.random.default_rng`` for the phases; the same arguments
            give the same profile on every machine.
        n_points: number of elevations (>= 8).
        spacing_ft: spacing of the elevations, ft.
        wavelength_min_ft: shortest wavelength, ft; default ``max(2 ft, 2 spacing)``
            (never below the table's Nyquist wavelength ``2 * spacing_ft``).
        wavelength_max_ft: longest wavelength, ft; default (None) the profile's period
            ``n_points * spacing_ft``, so the fundamental is the longest harmonic.
        waviness: the spectrum's exponent ``w`` (ISO 8608: 2).
        label: the card label; default e.g. ``"RANDOM 2.00 IN RMS PSD N^-2 2-401 FT SEED 200"``.
        name: the terrain name; default :func:`random_name`.

    Returns:
        A :class:`~ridejax.terrain.Terrain`, first elevation 0, RMS within 6e-6 in of
        ``rms_in`` (the rounding to 1e-6 ft).

    Raises:
        InputError: a non-positive RMS, spacing or wavelength, a band that holds no
            harmonic of the profile, or too few points.

    Examples:
        >>> t = random_profile(2.0, seed=1)
        >>> round(t.rms_in(), 4)
        2.0
    """
    rms_in = _positive(rms_in, "rms_in")
    dx = _positive(spacing_ft, "spacing_ft")
    if int(n_points) != n_points or n_points < 8:
        raise InputError("at least 8 points (an integer)", field="n_points", value=n_points)
    n = int(n_points)
    lam_min = max(2.0, 2.0 * dx) if wavelength_min_ft is None else _positive(
        wavelength_min_ft, "wavelength_min_ft")
    lam_max = n * dx if wavelength_max_ft is None else _positive(
        wavelength_max_ft, "wavelength_max_ft")
    w = float(waviness)
    if not math.isfinite(w):
        raise InputError("a finite number", field="waviness", value=waviness)
    if lam_min < 2.0 * dx * (1 - 1e-12):
        raise InputError(f"a shortest wavelength >= twice the spacing ({2 * dx} ft)",
                         field="wavelength_min_ft", value=lam_min)
    if lam_max <= lam_min:
        raise InputError(f"a longest wavelength above the shortest ({lam_min} ft)",
                         field="wavelength_max_ft", value=lam_max)

    dn = 1.0 / (n * dx)  # cycles/ft between harmonics
    k = np.arange(1, n // 2 + 1)
    nk = k * dn
    band = (nk >= 1.0 / lam_max * (1 - 1e-12)) & (nk <= 1.0 / lam_min * (1 + 1e-12))
    if not band.any():
        raise InputError(f"a band {lam_min:g}-{lam_max:g} ft holding a harmonic of the "
                         f"{n * dx:g} ft profile", field="wavelength_max_ft", value=lam_max)
    nk = nk[band]
    amp = np.sqrt(2.0 * (nk / nk[0]) ** (-w) * dn)
    rng = np.random.default_rng(int(seed))
    phase = rng.uniform(0.0, 2.0 * np.pi, nk.size)
    s = np.arange(n) * dx
    z = np.cos(2.0 * np.pi * np.outer(s, nk) + phase) @ amp

    a = np.vstack([s, np.ones_like(s)]).T
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)
    z = z - a @ coef
    z *= (rms_in / 12.0) / np.sqrt(np.mean(z * z))
    z -= z[0]
    z = np.round(z, 6) + 0.0  # 1e-6 ft; + 0.0 turns -0.0 into 0.0 for the card text

    if name is None:
        name = random_name(rms_in)
    if label is None:
        label = (f"RANDOM {rms_in:.2f} IN RMS PSD N^-{w:g} {lam_min:g}-{lam_max:g} FT "
                 f"SEED {int(seed)}")
    return Terrain(z, dx, label=label[:50], name=name)
