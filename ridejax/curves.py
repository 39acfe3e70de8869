"""Piecewise-linear force curves: exact (kinked) and smoothed evaluation.

A curve is held in *breakpoint form*: the knots ``(x[k], y[k])``, the slope left of
the first knot and the slope right of the last one.  That is the form an engineer
gives (BCRET asks for "initial slope, breakpoints, final slope") and the form whose
leaves are the natural design variables.  The 1978 card form (one slope, one
intercept and one segment end per segment, Appendix II cards 8-10) converts to and
from it with :func:`from_card` and :meth:`PiecewiseLinear.to_card`.

Evaluation writes the curve as a sum of ramps,

    f(u) = y[0] + s_lo (u - x[0]) + sum_k (s[k+1] - s[k]) * ramp(u - x[k]),

where ``s`` are the segment slopes.  With ``width == 0`` the ramp is the exact
``max(u, 0)`` (kinks exact, the reference path's curve); with ``width > 0`` it is the
C1 quadratic blend :func:`smooth_ramp`, exact outside ``|u| >= width`` and off by at
most ``width / 4`` times the slope change at a knot.  ``width`` is a half-width in the
curve's own abscissa unit (ft for deflection curves, ft/s for rate curves).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .errors import InputError

__all__ = ["PiecewiseLinear", "from_card", "smooth_ramp", "smooth_step", "ramp"]

_CARD_LAST_END = 100.0
_UNROLL_KNOTS = 16


def smooth_ramp(u: ArrayLike, width: float) -> Array:
    """``max(u, 0)``, or its C1 quadratic blend over ``|u| < width`` when ``width > 0``.

    The blend is ``(u + width)^2 / (4 width)`` on ``[-width, width]``: value and slope
    match the exact ramp at both ends, the largest error is ``width / 4`` at ``u = 0``.
    ``width`` is a Python float (static): 0 selects the exact, kinked ramp.  A traced
    (array) width selects at run time, so that one program serves exact and smoothed
    curves (the static solve, :func:`ridejax.equilibrium.solve_static`): at 0 it gives
    ``max(u, 0)`` itself, above 0 the same blend.
    """
    u = jnp.asarray(u)
    if not is_static_width(width):
        w = jnp.asarray(width, dtype=u.dtype)
        ws = jnp.where(w > 0.0, w, 1.0)  # no 0/0 on the branch not taken
        blend = jnp.where(u <= -ws, 0.0, jnp.where(u >= ws, u, (u + ws) ** 2 / (4.0 * ws)))
        return jnp.where(w > 0.0, blend, jnp.maximum(u, 0.0))
    if width == 0.0:
        return jnp.maximum(u, 0.0)
    w = float(width)
    inner = (u + w) ** 2 / (4.0 * w)
    return jnp.where(u <= -w, 0.0, jnp.where(u >= w, u, inner))


def is_static_width(width) -> bool:
    """Whether a smoothing width is a Python number (chosen when the program is traced)
    rather than an array (chosen at run time)."""
    return isinstance(width, (int, float))


def ramp(u: ArrayLike) -> Array:
    """Exact ``max(u, 0)``."""
    return jnp.maximum(jnp.asarray(u), 0.0)


def smooth_step(u: ArrayLike, width: float) -> Array:
    """Heaviside step ``u > 0``, or the slope of :func:`smooth_ramp` when ``width > 0``."""
    u = jnp.asarray(u)
    if not is_static_width(width):
        w = jnp.asarray(width, dtype=u.dtype)
        ws = jnp.where(w > 0.0, w, 1.0)
        return jnp.where(w > 0.0, jnp.clip((u + ws) / (2.0 * ws), 0.0, 1.0),
                         jnp.where(u > 0.0, 1.0, 0.0))
    if width == 0.0:
        return jnp.where(u > 0.0, 1.0, 0.0)
    w = float(width)
    return jnp.clip((u + w) / (2.0 * w), 0.0, 1.0)


def _float_array(a, ndmin: int):
    """``a`` as a float64 array of at least ``ndmin`` dimensions: made on the host and put
    on the device when concrete (an eager ``jnp`` conversion compiles a program per
    shape in a new process: ~0.2 s of reading a vehicle file), traced otherwise."""
    if isinstance(a, jax.core.Tracer):
        a = jnp.asarray(a, dtype=float)
        return jnp.atleast_1d(a) if ndmin else a
    return jax.device_put(np.array(a, dtype=np.float64, ndmin=ndmin))


class PiecewiseLinear(eqx.Module):
    """A continuous piecewise-linear curve in breakpoint form.

    Attributes:
        x: ``(K,)`` knot abscissae, strictly increasing (ft for springs, ft/s for
            dampers).
        y: ``(K,)`` curve values at the knots (lb).
        slope_lo: slope left of ``x[0]`` (lb/ft or lb-s/ft).
        slope_hi: slope right of ``x[-1]``.
        n_segments: number of card segments: ``K + 1``, or 1 for a single straight
            line, which is stored as one knot with ``slope_hi`` ignored (the line has
            ``slope_lo`` on both sides).  Static.
        last_end: the end printed for the last segment on the card (only kept so a
            file round-trips; the last segment extends to infinity).  Static.
    """

    x: Float[Array, " K"]
    y: Float[Array, " K"]
    slope_lo: Float[Array, ""]
    slope_hi: Float[Array, ""]
    n_segments: int = eqx.field(static=True)
    last_end: float = eqx.field(static=True, default=_CARD_LAST_END)

    def __init__(self, x, y, slope_lo, slope_hi=None, *, n_segments=None, last_end=_CARD_LAST_END):
        self.x = _float_array(x, 1)
        self.y = _float_array(y, 1)
        self.slope_lo = _float_array(slope_lo, 0)
        self.slope_hi = _float_array(slope_lo if slope_hi is None else slope_hi, 0)
        k = self.x.shape[0]
        if n_segments is None:
            n_segments = 1 if slope_hi is None and k == 1 else k + 1
        self.n_segments = int(n_segments)
        self.last_end = float(last_end)

    def __check_init__(self):
        k = self.x.shape[-1]
        if self.y.shape[-1] != k:
            raise InputError(f"as many knot values as knots ({k})", field="curve y")
        if k < 1:
            raise InputError("at least one knot", field="curve x")
        if self.n_segments not in (1, k + 1) or (self.n_segments == 1 and k != 1):
            raise InputError(f"1 or {k + 1} segments for {k} knots", field="curve n_segments")
        try:
            xs = np.asarray(self.x)
        except Exception:  # traced inside jit/vmap: checked where the data entered
            return
        if xs.ndim == 1 and k > 1 and not np.all(np.diff(xs) > 0):
            raise InputError(
                "strictly increasing breakpoints", field="curve breakpoints", value=xs.tolist()
            )

    @property
    def segment_slopes(self) -> Float[Array, " S"]:
        """Slope of every segment, ``(n_segments,)``, left to right."""
        if self.n_segments == 1:
            return self.slope_lo[None]
        inner = jnp.diff(self.y) / jnp.diff(self.x)
        return jnp.concatenate([self.slope_lo[None], inner, self.slope_hi[None]])

    def __call__(self, u: ArrayLike, width: float = 0.0) -> Array:
        """Curve value at ``u`` (any shape); ``width`` as in :func:`smooth_ramp`."""
        u = jnp.asarray(u)
        base = self.y[0] + self.slope_lo * (u - self.x[0])
        if self.n_segments == 1:
            return base
        dslope = jnp.diff(self.segment_slopes)  # (K,)
        k = self.x.shape[-1]
        if k <= _UNROLL_KNOTS and self.x.ndim == 1:
            # A Python sum keeps the evaluation elementwise in u: one fused kernel under
            # vmap, instead of a small reduction over knots per sample.
            for j in range(k):
                base = base + dslope[j] * smooth_ramp(u - self.x[j], width)
            return base
        ramps = smooth_ramp(u[..., None] - self.x, width)
        return base + jnp.sum(dslope * ramps, axis=-1)

    def slope(self, u: ArrayLike, width: float = 0.0) -> Array:
        """Derivative of the curve at ``u`` (exact: the segment's slope)."""
        u = jnp.asarray(u)
        if self.n_segments == 1:
            return jnp.broadcast_to(self.slope_lo, u.shape)
        dslope = jnp.diff(self.segment_slopes)
        return self.slope_lo + jnp.sum(dslope * smooth_step(u[..., None] - self.x, width), axis=-1)

    def inverse(self, force: float) -> float:
        """Abscissa at which a monotone increasing curve reaches ``force`` (NumPy, eager)."""
        xs, ys = np.asarray(self.x, float), np.asarray(self.y, float)
        s = np.asarray(self.segment_slopes, float)
        if self.n_segments == 1:
            return float(xs[0] + (force - ys[0]) / s[0])
        if force < ys[0]:
            return float(xs[0] + (force - ys[0]) / s[0]) if s[0] > 0 else float("-inf")
        if force > ys[-1]:
            return float(xs[-1] + (force - ys[-1]) / s[-1]) if s[-1] > 0 else float("inf")
        return float(np.interp(force, ys, xs))

    def to_card(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The 1978 card form: ``(slopes, intercepts, ends)``, one entry per segment.

        Segment ``j`` is ``force = slopes[j] * u + intercepts[j]`` for ``u`` up to
        ``ends[j]``; the last end is the printed "infinity" (``last_end``).
        """
        xs, ys = np.asarray(self.x, float), np.asarray(self.y, float)
        s = np.asarray(self.segment_slopes, float)
        if self.n_segments == 1:
            return s, np.array([ys[0] - s[0] * xs[0]]), np.array([self.last_end])
        # Segment j (j >= 1) starts at knot j-1; segment 0 ends at knot 0.
        anchors_x = np.concatenate([xs[:1], xs])
        anchors_y = np.concatenate([ys[:1], ys])
        intercepts = anchors_y - s * anchors_x
        ends = np.concatenate([xs, [self.last_end]])
        return s, intercepts, ends


class PreparedCurve(eqx.Module):
    """A curve's ramp-sum constants as separate scalars, computed once (:func:`_prepared`).

    Evaluates exactly as :meth:`PiecewiseLinear.__call__` (same operations, same order),
    from constants a time loop closes over instead of recomputing the segment slopes and
    indexing the knot arrays at every stage: in reverse mode each indexing of a knot
    array became its own zero-padded cotangent per stage and step.
    """

    y0: Array
    slope_lo: Array
    x0: Array
    knots: tuple[Array, ...]
    dslopes: tuple[Array, ...]

    def __call__(self, u: ArrayLike, width: float = 0.0) -> Array:
        u = jnp.asarray(u)
        base = self.y0 + self.slope_lo * (u - self.x0)
        for xj, dj in zip(self.knots, self.dslopes, strict=True):
            base = base + dj * smooth_ramp(u - xj, width)
        return base


def _split(a) -> tuple:
    return tuple(jnp.squeeze(p, 0) for p in jax.lax.split(a, [1] * a.shape[0]))


def _prepared(c: PiecewiseLinear, xp=jnp) -> PiecewiseLinear | PreparedCurve:
    """The curve ready for repeated evaluation (a time loop); itself if not unrolled.

    ``xp=numpy`` prepares a concrete curve on the host (NumPy scalars; the same IEEE
    operations, so the same values): for constants handed to a compiled program as data.
    """
    k = c.x.shape[-1]
    if c.x.ndim != 1 or (c.n_segments > 1 and k > _UNROLL_KNOTS):
        return c
    if xp is np:
        x, y = np.asarray(c.x, float), np.asarray(c.y, float)
        lo, hi = np.asarray(c.slope_lo, float), np.asarray(c.slope_hi, float)
        xs, ys = tuple(x[j] for j in range(k)), tuple(y[j] for j in range(k))
        if c.n_segments == 1:
            return PreparedCurve(ys[0], lo, xs[0], (), ())
        slopes = np.concatenate([lo[None], np.diff(y) / np.diff(x), hi[None]])
        d = np.diff(slopes)
        return PreparedCurve(ys[0], lo, xs[0], xs, tuple(d[j] for j in range(k)))
    xs, ys = _split(c.x), _split(c.y)
    if c.n_segments == 1:
        return PreparedCurve(ys[0], c.slope_lo, xs[0], (), ())
    return PreparedCurve(ys[0], c.slope_lo, xs[0], xs, _split(jnp.diff(c.segment_slopes)))


def as_prepared(c, xp=jnp):
    """``c`` in ramp-sum form (:class:`PreparedCurve`) where it can be (see :func:`_prepared`;
    ``xp`` as there); a curve already prepared, or None, as it is."""
    return c if c is None or isinstance(c, PreparedCurve) else _prepared(c, xp)


def knot_abscissae(c, xp=jnp):
    """The knots ``(K,)`` of a curve, in breakpoint form or prepared (:func:`as_prepared`:
    a single line's one knot is its ``x0``); ``xp``: ``jax.numpy`` or ``numpy``."""
    if isinstance(c, PreparedCurve):
        return xp.stack(c.knots) if c.knots else xp.reshape(xp.asarray(c.x0), (1,))
    return xp.asarray(c.x, dtype=float)


def pad_prepared(c, n_knots: int):
    """A prepared curve with knots added up to ``n_knots``, each with a zero slope change
    at its first knot: it evaluates to the same values (every added term is an exact
    zero), so curves of different knot counts stack into one array of curves.  Anything
    else is returned as it is."""
    if not isinstance(c, PreparedCurve) or len(c.knots) >= n_knots:
        return c
    extra = n_knots - len(c.knots)
    zero = (np.zeros_like if isinstance(c.x0, (np.ndarray, np.generic)) else jnp.zeros_like)(c.x0)
    return PreparedCurve(c.y0, c.slope_lo, c.x0, c.knots + (c.x0,) * extra,
                         c.dslopes + (zero,) * extra)


def from_card(
    slopes,
    intercepts,
    ends,
    *,
    field: str = "curve",
    rel_tol: float = 5e-3,
    abs_tol: float = 2e-3,
) -> PiecewiseLinear:
    """Build a curve from card form, snapping each knot to where adjacent lines meet.

    The 1978 files print segment ends rounded (F10.3: ``.833`` for 10 in), so adjacent
    lines do not quite meet at the printed end.  Each knot is put at the intersection
    of the two adjacent lines when that lies within ``abs_tol + rel_tol * |end|`` of the
    printed end (the rounding of the printed digits); collinear neighbours keep the
    printed end.  Lines that meet far from their printed end, or parallel lines with
    different intercepts, describe a discontinuous curve: :class:`InputError`.

    Args:
        slopes, intercepts, ends: ``(n,)`` card values (lb/ft, lb, ft; or lb-s/ft, lb,
            ft/s for rate curves).
        field: name used in error messages.
    """
    s = np.asarray(slopes, float).ravel()
    c = np.asarray(intercepts, float).ravel()
    e = np.asarray(ends, float).ravel()
    n = s.size
    if n < 1 or c.size != n or e.size != n:
        raise InputError("equal numbers (>= 1) of slopes, intercepts and ends", field=field)
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(c)) and np.all(np.isfinite(e))):
        raise InputError("finite numbers", field=field)
    if n == 1:
        return PiecewiseLinear([0.0], [c[0]], s[0], n_segments=1, last_end=e[0])
    xs = np.empty(n - 1)
    for k in range(n - 1):
        ds = s[k] - s[k + 1]
        tol = abs_tol + rel_tol * abs(e[k])
        gap = (s[k + 1] * e[k] + c[k + 1]) - (s[k] * e[k] + c[k])
        if ds == 0.0 or abs(gap) <= 1e-12 * max(1.0, abs(c[k]), abs(c[k + 1])):
            if abs(gap) > 1e-9 * max(1.0, abs(c[k]) + abs(s[k] * e[k])):
                raise InputError(
                    f"segments {k + 1} and {k + 2} to meet (parallel lines with different "
                    "intercepts make a jump)",
                    field=field,
                    value=(s[k], c[k], s[k + 1], c[k + 1]),
                )
            xs[k] = e[k]
            continue
        xk = (c[k + 1] - c[k]) / ds
        if abs(xk - e[k]) > tol:
            raise InputError(
                f"segments {k + 1} and {k + 2} to meet near their printed end {e[k]:g} "
                f"(they meet at {xk:.6g})",
                field=field,
                value=e[k],
            )
        xs[k] = xk
    if np.any(np.diff(xs) <= 0):
        raise InputError("segment ends that increase", field=field, value=e.tolist())
    ys = s[:-1] * xs + c[:-1]
    return PiecewiseLinear(xs, ys, s[0], s[-1], n_segments=n, last_end=e[-1])


# -- exact curves on the host (NumPy; eager JAX dispatch is slow for scalars) --------------


def host_slopes(c: PiecewiseLinear) -> np.ndarray:
    """:attr:`PiecewiseLinear.segment_slopes` in NumPy."""
    lo = np.asarray(c.slope_lo, float).reshape(1)
    if c.n_segments == 1:
        return lo
    xs, ys = np.asarray(c.x, float), np.asarray(c.y, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        inner = np.diff(ys) / np.diff(xs)
    return np.concatenate([lo, inner, np.asarray(c.slope_hi, float).reshape(1)])


def force_scale(c: PiecewiseLinear) -> float:
    """Force scale of a curve (lb): its largest knot value or its slope over a unit."""
    return max(1.0, float(np.max(np.abs(np.asarray(c.y, float)))),
               float(np.max(np.abs(host_slopes(c)))))


def host_value(c: PiecewiseLinear, u: float) -> float:
    """The exact curve at ``u`` in NumPy (eager JAX dispatch is slow for scalars)."""
    xs, ys, s = np.asarray(c.x, float), np.asarray(c.y, float), host_slopes(c)
    f = ys[0] + s[0] * (u - xs[0])
    if c.n_segments > 1:
        f += float(np.sum(np.diff(s) * np.maximum(u - xs, 0.0)))
    return float(f)


def host_slope_at(c: PiecewiseLinear, u: float) -> float:
    """The exact slope at ``u`` (the segment's; at a knot, the mean of both sides)."""
    xs, s = np.asarray(c.x, float), host_slopes(c)
    if c.n_segments == 1:
        return float(s[0])
    return float(s[0] + np.sum(np.diff(s) * np.where(u > xs, 1.0, np.where(u == xs, 0.5, 0.0))))
