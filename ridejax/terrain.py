"""Terrain profiles: elevations at a fixed spacing joined by straight lines.

A :class:`Terrain` is one side's ground profile (TR 12413 Appendix III): ``n`` elevations
(ft, up positive) at spacing ``spacing`` (ft), the first at distance 0.  It is extended
level at both ends (at the first and last elevation), so the vehicle starts and
finishes on level ground.

Also here: the report's tire-bridging filter (:func:`bridge`), generators of the
discrete obstacles of the Appendix IV catalog (:func:`level`, :func:`semicircle`,
:func:`trapezoid_bumps`).  The shipped catalog files, by name, are
:mod:`ridejax.catalog`'s (:func:`~ridejax.catalog.load_terrain`).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .errors import InputError

__all__ = [
    "Terrain",
    "profile_at",
    "rms_roughness_in",
    "bridge",
    "level",
    "semicircle",
    "trapezoid_bumps",
]


def _as_device(x, ndmin: int):
    """``x`` as a float array: concrete values are put on the device as they are
    (``jnp.asarray`` of a NumPy array compiles a copy program for every new shape),
    traced ones converted in the trace."""
    if isinstance(x, jax.core.Tracer):
        x = jnp.asarray(x, dtype=float)
        return jnp.atleast_1d(x) if ndmin else x
    return jax.device_put(np.array(x, dtype=np.float64, ndmin=ndmin))


class Terrain(eqx.Module):
    """A ground profile.

    Attributes:
        elevation: ``(n,)`` elevations, ft, up positive, at distances ``k * spacing``.
        spacing: horizontal spacing of the points, ft (> 0).
        label: terrain identification (up to 50 characters on the card).  Static.
        name: catalog or file name (e.g. ``"BUMPS3"``).  Static.
    """

    elevation: Float[Array, " n"]
    spacing: Float[Array, ""]
    label: str = eqx.field(static=True, default="")
    name: str = eqx.field(static=True, default="")

    def __init__(self, elevation, spacing, label: str = "", name: str = ""):
        self.elevation = _as_device(elevation, 1)
        self.spacing = _as_device(spacing, 0)
        self.label = label
        self.name = name

    def __check_init__(self):
        if self.elevation.shape[-1] < 2:
            raise InputError("at least 2 terrain points", field="NTER")
        try:
            dx = float(self.spacing)
            z = np.asarray(self.elevation)
        except Exception:  # traced
            return
        if not (np.isfinite(dx) and dx > 0):
            raise InputError("a positive, finite spacing (ft)", field="DISINC", value=dx)
        if not np.all(np.isfinite(z)):
            k = int(np.flatnonzero(~np.isfinite(z))[0])
            raise InputError("finite elevations", field=f"ATAB({k + 1})", value=float(z[k]))

    @property
    def n_points(self) -> int:
        return self.elevation.shape[-1]

    @property
    def length(self) -> Array:
        """Profile length, ft: ``(n - 1) * spacing``."""
        if isinstance(self.spacing, jax.core.Tracer):
            return (self.n_points - 1) * self.spacing
        # A concrete one on the host: an eager jax product compiles a program per process.
        return jax.device_put((self.n_points - 1) * np.asarray(self.spacing))

    @property
    def distance(self) -> Float[Array, " n"]:
        """Distance of each point from the first, ft."""
        if isinstance(self.spacing, jax.core.Tracer):
            return jnp.arange(self.n_points) * self.spacing
        return jax.device_put(np.arange(self.n_points) * np.asarray(self.spacing))

    def rms_in(self) -> float:
        """RMS roughness in inches (see :func:`rms_roughness_in`)."""
        return rms_roughness_in(self)


def profile_at(terrain: Terrain, s: ArrayLike) -> tuple[Array, Array]:
    """Elevation (ft) and slope (ft/ft) of the profile at distances ``s`` (ft).

    Linear interpolation between points; level (slope 0) before the first and after
    the last point.  Pure and jittable; ``s`` may have any shape.
    """
    return interpolate(jnp, terrain.elevation, terrain.spacing, s, jnp.int32)


def interpolate(xp, z, h, s, index_dtype):
    """:func:`profile_at`'s arithmetic over an array namespace ``xp`` (jnp or numpy).

    Shared with the NumPy baselines (:mod:`ridejax._baselines`), which must give the
    same road to the last bit without JAX.
    """
    n = z.shape[-1]
    u = xp.asarray(s) / h
    i = xp.clip(xp.floor(u), 0, n - 2).astype(index_dtype)
    frac = xp.clip(u - i, 0.0, 1.0)
    z0 = z[i]
    dz = z[i + 1] - z0
    inside = (u >= 0.0) & (u <= n - 1)
    return z0 + frac * dz, xp.where(inside, dz / h, 0.0)


def rms_roughness_in(terrain: Terrain) -> float:
    """RMS roughness, inches, of the profile after removing its least-squares line.

    This is the figure the terrain catalog (Appendix IV) quotes; removing the linear
    trend keeps a constant grade from counting as roughness.
    """
    z = np.asarray(terrain.elevation, float)
    s = np.asarray(terrain.distance, float)
    a = np.vstack([s, np.ones_like(s)]).T
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)
    resid = z - a @ coef
    return float(np.sqrt(np.mean(resid**2)) * 12.0)


# -- tire bridging ---------------------------------------------------------------------

# Work arrays of the envelope are (chunk of output points) x (window of profile points);
# this bounds one chunk's size so that long profiles and big wheels stay in memory.
_BRIDGE_CHUNK_CELLS = 400_000


def _output_grid(dx: float, n: int, target: float) -> tuple[float, int]:
    """Spacing and number of intervals of the bridged grid over ``[0, (n - 1) dx]``.

    At or below the input spacing the grid is ``dx / k`` so that every input point is
    a grid point (the bridged polygon then never dips below a raw vertex between its
    samples); above it, the span is divided evenly.  The 1e-9 keeps a spacing that is
    meant to divide exactly (1 in into 1 ft) from adding an interval by rounding.
    """
    if target <= dx:
        k = max(1, math.ceil(dx / target - 1e-9))
        return dx / k, (n - 1) * k
    span = (n - 1) * dx
    m = max(1, math.ceil(span / target - 1e-9))
    return span / m, m


def _wheel_centre_ft(z: np.ndarray, dx: float, radius: float, s: np.ndarray) -> np.ndarray:
    """Lowest height (ft) of the centre of a rigid wheel of ``radius`` (ft) at ``s`` (ft).

    ``z`` is the polygon profile at ``k * dx``, extended level at both ends.  The
    highest contact decides the centre: a vertex within ``radius`` of ``s`` holds it at
    ``z_k + sqrt(R^2 - d^2)``; a segment holds it at ``line(s) + R sqrt(1 + m^2)`` when
    the foot of the perpendicular from the centre lies on the segment.  Interior points
    of a segment cannot be a higher contact without being the foot, so these two cases
    are the whole maximum.
    """
    pad = int(math.ceil(radius / dx)) + 1
    # Padding with level points enacts the level extension at least R beyond each end,
    # so wheels near the ends see the ground they would stand on.
    ze = np.concatenate([np.full(pad, z[0]), z, np.full(pad, z[-1])])
    ne = ze.size
    ue = (np.arange(ne) - pad) * dx
    m = np.diff(ze) / dx
    sec = np.sqrt(1.0 + m * m)
    lift = radius * sec
    # The contact point sits R m / sec(m) ahead of the centre (uphill side), so the
    # centre positions for which the foot lies on segment i are shifted back by that.
    ahead = radius * m / sec
    s_lo = ue[:-1] - ahead
    s_hi = ue[1:] - ahead

    width = 2 * int(math.ceil(radius / dx)) + 4
    offs = np.arange(-1, width - 1)
    out = np.empty_like(s)
    chunk = max(1, _BRIDGE_CHUNK_CELLS // width)
    for a in range(0, s.size, chunk):
        sc = s[a : a + chunk]
        base = np.floor((sc - radius) / dx).astype(np.int64) + pad
        idx = np.clip(base[:, None] + offs[None, :], 0, ne - 1)
        col = sc[:, None]
        d = ue[idx] - col
        r2 = radius * radius - d * d
        vert = np.where(r2 >= 0.0, ze[idx] + np.sqrt(np.maximum(r2, 0.0)), -np.inf)
        j = np.minimum(idx, ne - 2)
        on = (col >= s_lo[j]) & (col <= s_hi[j])
        seg = np.where(on, ze[j] + m[j] * (col - ue[j]) + lift[j], -np.inf)
        centre = np.maximum(vert.max(axis=1), seg.max(axis=1))
        # The point straight below always touches at least this high; it guards the
        # maximum against boundary cases lost to rounding in the tests above.
        out[a : a + chunk] = np.maximum(centre, np.interp(sc, ue, ze) + radius)
    return out


def bridge(terrain: Terrain, diameter_ft: float, *, spacing: float | None = None) -> Terrain:
    """The profile as a rigid wheel of diameter ``diameter_ft`` (ft) rolled over it sees it.

    TR 12413's tire bridging: the polygon profile (extended level at both ends) is
    replaced by the lowest path a rigid wheel of radius ``R = diameter_ft / 2`` can
    follow, given as the height of the wheel's bottom (centre height minus R, ft).  The
    centre height at ``s`` is the maximum over every profile vertex within R of
    ``z_k + sqrt(R^2 - (u_k - s)^2)`` and over every segment whose contact point (the
    foot of the perpendicular from the centre) lies on it of ``line(s) + R sqrt(1+m^2)``.

    Consequences worth knowing: the result is never below the profile; on a uniform
    grade of slope ``m`` it lies ``R (sqrt(1 + m^2) - 1)`` above the grade (the rigid
    wheel's centre is ``R sec`` above a sloping line), a constant that moves nothing;
    bridging twice with one wheel equals bridging once with a wheel of twice the
    diameter (it is a dilation by a circle, not an idempotent closing).

    Args:
        terrain: the raw profile.
        diameter_ft: rolling diameter, ft (road-wheel diameter plus twice the track
            thickness for tracked vehicles).  0 turns bridging off: ``terrain`` is
            returned as it is, whatever ``spacing`` says.
        spacing: spacing of the output grid, ft.  Default ``min(terrain spacing,
            diameter_ft / 32)``, fine enough to follow the wheel's arcs (a chord of
            D/32 on an arc of radius D/2 sags D/2048).  At or below the input spacing
            the grid actually used is the largest ``terrain spacing / k`` (k integer)
            not above the request, so every input point is an output point; above it,
            the largest even division of the profile length not above the request.

    Returns:
        A :class:`Terrain` with the first point at 0 and the same length, label and name.
    """
    try:
        diameter = float(diameter_ft)
    except (TypeError, ValueError):
        raise InputError("a number (ft)", field="tire diameter", value=diameter_ft) from None
    if not (math.isfinite(diameter) and diameter >= 0.0):
        raise InputError("a finite diameter >= 0 (ft)", field="tire diameter", value=diameter)
    if diameter == 0.0:
        return terrain
    radius = 0.5 * diameter
    z = np.asarray(terrain.elevation, dtype=np.float64)
    dx = float(terrain.spacing)
    n = z.size
    if spacing is None:
        target = min(dx, diameter / 32.0)
    else:
        target = float(spacing)
        if not (math.isfinite(target) and target > 0.0):
            raise InputError("a positive, finite spacing (ft)", field="bridging spacing",
                             value=spacing)
    h, intervals = _output_grid(dx, n, target)
    s = np.arange(intervals + 1) * h
    bottom = _wheel_centre_ft(z, dx, radius, s) - radius
    return Terrain(bottom, h, label=terrain.label, name=terrain.name)


# -- generated obstacles -----------------------------------------------------------------


def _card_exact(z: np.ndarray) -> np.ndarray:
    """Elevations rounded to 1e-6 ft (1.2e-5 in), the nearest doubles of 6-decimal text.

    The Appendix III cards hold at most 10 columns per value; at 6 decimals every
    elevation under 100 ft fits, so a generated terrain written and read back has
    exactly the elevations it was generated with.
    """
    return np.array([float(f"{v:.6f}") + 0.0 for v in np.asarray(z, float)])


def _grid_points(span_ft: float, spacing_ft: float, what: str) -> int:
    if not (math.isfinite(spacing_ft) and spacing_ft > 0):
        raise InputError("a positive, finite spacing (ft)", field="spacing_ft", value=spacing_ft)
    k = span_ft / spacing_ft
    n = round(k)
    if abs(k - n) > 1e-6 * max(1.0, k):
        raise InputError(f"{what} to be a whole number of spacings ({spacing_ft} ft)",
                         field="length", value=span_ft)
    return n + 1


def level(length_ft: float, n_points: int, *, elevation_ft: float = 0.0,
          label: str = "FLAT LEVEL ROAD", name: str = "") -> Terrain:
    """Level ground: ``n_points`` points at ``elevation_ft`` (ft) over ``length_ft`` (ft).

    The spacing is ``length_ft / (n_points - 1)`` ft.
    """
    if int(n_points) < 2:
        raise InputError("at least 2 points", field="n_points", value=n_points)
    if not (math.isfinite(length_ft) and length_ft > 0):
        raise InputError("a positive, finite length (ft)", field="length_ft", value=length_ft)
    z = np.full(int(n_points), float(elevation_ft))
    return Terrain(_card_exact(z), float(length_ft) / (int(n_points) - 1), label=label, name=name)


def semicircle(height_ft: float, *, spacing_ft: float = 1.0 / 12.0, lead_ft: float = 5.0,
               tail_ft: float = 5.0, label: str | None = None, name: str = "") -> Terrain:
    """One semicircular bump (a half-disc of radius ``height_ft``, ft) on level ground.

    The profile is ``lead_ft`` (ft) of level ground, the bump (``2 * height_ft`` wide,
    centred at ``lead_ft + height_ft``), then ``tail_ft`` (ft) of level ground, sampled
    every ``spacing_ft`` (ft; default 1 in).  The total length must be a whole number of
    spacings.  Points lie on the circle (the polygon is inscribed), rounded to 1e-6 ft;
    the bump's feet and top fall on points when ``lead_ft`` and ``height_ft`` are
    multiples of the spacing.  The label defaults to Appendix IV's wording, e.g.
    ``"ONE 6 INCH SEMICIRCULAR BUMP"``.
    """
    h = float(height_ft)
    if not (math.isfinite(h) and h > 0):
        raise InputError("a positive, finite height (ft)", field="height_ft", value=height_ft)
    if lead_ft < 0 or tail_ft < 0:
        raise InputError("lead and tail >= 0 (ft)", field="lead_ft/tail_ft",
                         value=(lead_ft, tail_ft))
    n = _grid_points(lead_ft + 2 * h + tail_ft, spacing_ft, "lead + bump + tail")
    u = np.arange(n) * spacing_ft
    x = u - (lead_ft + h)
    z = np.sqrt(np.maximum(h * h - x * x, 0.0))
    if label is None:
        label = f"ONE {_inches_text(h)} INCH SEMICIRCULAR BUMP"
    return Terrain(_card_exact(z), spacing_ft, label=label, name=name)


def trapezoid_bumps(height_ft: float, *, top_ft: float, ramp_ft: float, pitch_ft: float = 0.0,
                    count: int | None = 1, first_ft: float, n_points: int, spacing_ft: float,
                    label: str | None = None, name: str = "") -> Terrain:
    """Symmetric trapezoidal bumps on level ground.

    Each bump rises linearly over ``ramp_ft`` (ft, horizontal) to ``height_ft`` (ft),
    stays level for ``top_ft`` (ft) and falls over ``ramp_ft``: its base is
    ``2 * ramp_ft + top_ft`` long.  The first bump's base starts ``first_ft`` (ft) from
    the first point; bump ``i`` starts ``i * pitch_ft`` (ft) later.  ``count`` bumps, or
    with ``count=None`` as many as fit whole in the profile.  The profile has
    ``n_points`` points every ``spacing_ft`` (ft); the corners are exact when they fall
    on points (multiples of the spacing), otherwise the polygon cuts them.
    """
    h, top, ramp = float(height_ft), float(top_ft), float(ramp_ft)
    if not (math.isfinite(h) and h > 0):
        raise InputError("a positive, finite height (ft)", field="height_ft", value=height_ft)
    if not (ramp > 0 and top >= 0):
        raise InputError("ramp_ft > 0 and top_ft >= 0 (ft)", field="ramp_ft/top_ft",
                         value=(ramp_ft, top_ft))
    if int(n_points) < 2:
        raise InputError("at least 2 points", field="n_points", value=n_points)
    if not (math.isfinite(spacing_ft) and spacing_ft > 0):
        raise InputError("a positive, finite spacing (ft)", field="spacing_ft", value=spacing_ft)
    n = int(n_points)
    span = (n - 1) * spacing_ft
    base = 2 * ramp + top
    fits = (lambda i: first_ft + i * pitch_ft + base <= span + 1e-9)
    if count is None:
        if pitch_ft <= 0:
            raise InputError("pitch_ft > 0 (ft) to fit several bumps", field="pitch_ft",
                             value=pitch_ft)
        count = 0
        while fits(count):
            count += 1
    count = int(count)
    if count < 1 or first_ft < 0 or not fits(count - 1):
        raise InputError(f"{count} bump(s) of base {base} ft from {first_ft} ft within "
                         f"{span} ft", field="count", value=count)
    if count > 1 and pitch_ft < base:
        raise InputError(f"pitch_ft >= the bump base {base} ft (bumps must not overlap)",
                         field="pitch_ft", value=pitch_ft)
    u = np.arange(n) * spacing_ft
    z = np.zeros(n)
    for i in range(count):
        x = u - (first_ft + i * pitch_ft)
        # Distance from the nearer foot, capped at the ramp: a tent clipped at h.
        up = np.minimum(x, base - x)
        z = np.maximum(z, np.clip(up / ramp, 0.0, 1.0) * h)
    if label is None:
        word = "BUMP" if count == 1 else "BUMPS"
        label = f"{count} {_inches_text(h)} INCH TRAPEZOIDAL {word}"
        if count > 1:
            label += f" SPACED {pitch_ft:g} FT APART"
    return Terrain(_card_exact(z), spacing_ft, label=label[:50], name=name)


def _inches_text(h_ft: float) -> str:
    inches = h_ft * 12.0
    return f"{inches:g}" if abs(inches - round(inches)) > 1e-9 else str(round(inches))

