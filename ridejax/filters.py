"""The linear filters the metrics run over a sampled signal, designed here.

* The absorbed-power filter and ISO 2631's weightings, given as transfer functions in
  ``s``, discretised by first-order hold (the input piecewise linear between samples,
  exact for it): :func:`foh_constants` once, then :func:`foh_step` per sample, or
  :func:`foh_filter` over a whole signal.
* The Butterworth low-pass (NRMM's 30 Hz), as second-order sections by the bilinear
  transform: :func:`sos_sections`, :func:`sos_step`, :func:`sos_filter`.

The per-sample steps are what :mod:`ridejax.streaming` runs inside its time loop, so a
metric accumulated there equals the same metric of the stored signal.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

__all__ = [
    "trim_coeffs",
    "abs2_at_jw",
    "foh_constants",
    "foh_step",
    "foh_output",
    "foh_filter",
    "sos_sections",
    "sos_step",
    "sos_filter",
]


def trim_coeffs(coeffs: tuple[float, ...] | np.ndarray) -> np.ndarray:
    c = np.asarray(coeffs, dtype=np.float64)
    nz = np.flatnonzero(c)
    if nz.size == 0:
        raise ValueError("polynomial is identically zero")
    return c[nz[0] :]


def abs2_at_jw(coeffs: np.ndarray, w: Array) -> Array:
    """|P(j w)|^2 for a real polynomial P (descending powers), in real arithmetic."""
    deg = len(coeffs) - 1
    re = 0.0 * w  # NumPy or JAX, as w is
    im = 0.0 * w
    for k, c in enumerate(coeffs):
        p = deg - k
        if c == 0.0:
            continue
        # (j w)^p = j^p w^p with j^p cycling 1, j, -1, -j.
        term = float(c) * w**p
        r = p % 4
        if r == 0:
            re = re + term
        elif r == 1:
            im = im + term
        elif r == 2:
            re = re - term
        else:
            im = im - term
    return re * re + im * im


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential in float64 by scaling and squaring of a Taylor series.

    Written here because numpy has none and jax.scipy.linalg.expm would follow the
    caller's x64 setting; the matrices are small (filter order + 2).
    """
    m = np.asarray(m, dtype=np.float64)
    norm = np.linalg.norm(m, 1)
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    a = m / 2.0**squarings
    # ||a|| <= 1/4: 20 terms leave a remainder below 1e-30 relative.
    out = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for k in range(1, 21):
        term = term @ a / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def _tf_to_ss(
    num: tuple[float, ...], den: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A state-space realisation (A, B, C, D) of the proper rational H(s) = num/den."""
    b = trim_coeffs(num)
    a = trim_coeffs(den)
    n = len(a) - 1
    if len(b) - 1 > n:
        raise ValueError("transfer function must be proper (deg num <= deg den)")
    b = b / a[0]
    a = a / a[0]
    b = np.concatenate([np.zeros(n + 1 - len(b)), b])
    d = float(b[0])
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), d
    b = b[1:] - d * a[1:]
    # Controllable companion form of H(w0 p), time-scaled back by w0 = |a_n|^(1/n):
    # the scaled coefficients are O(1), which keeps the realisation well conditioned
    # (the absorbed-power denominator's constant term is 47250).
    w0 = abs(a[-1]) ** (1.0 / n) if a[-1] != 0.0 else 1.0
    scale = w0 ** np.arange(1, n + 1)
    a_mat = np.zeros((n, n))
    a_mat[0, :] = -a[1:] / scale
    a_mat[1:, :-1] = np.eye(n - 1)
    b_vec = np.zeros(n)
    b_vec[0] = 1.0
    return w0 * a_mat, w0 * b_vec, b / scale, d


def _series(
    first: tuple[np.ndarray, np.ndarray, np.ndarray, float],
    second: tuple[np.ndarray, np.ndarray, np.ndarray, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State space of ``second(first(u))``."""
    a1, b1, c1, d1 = first
    a2, b2, c2, d2 = second
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.zeros((n1 + n2, n1 + n2))
    a[:n1, :n1] = a1
    a[n1:, :n1] = np.outer(b2, c1)
    a[n1:, n1:] = a2
    b = np.concatenate([b1, b2 * d1])
    c = np.concatenate([d2 * c1, c2])
    return a, b, c, d1 * d2


@functools.lru_cache(maxsize=64)
def _foh_system(
    factors: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...], dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Exact first-order-hold discretisation of a cascade of rational factors num/den.

    Returns ``(Phi, g_prev, g_next, C, D)`` such that, for an input linear between
    samples, ``x[k+1] = Phi x[k] + g_prev u[k] + g_next u[k+1]`` and
    ``y[k] = C x[k] + D u[k]`` reproduce the continuous filter at the sample instants.
    """
    ss = _tf_to_ss(*factors[0])
    for factor in factors[1:]:
        ss = _series(ss, _tf_to_ss(*factor))
    a_mat, b_vec, c_vec, d = ss
    n = a_mat.shape[0]
    # Augmented state (x, u, du) with u' = du/dt over one step: exp() of it holds the
    # exact response to a ramp input.
    m = np.zeros((n + 2, n + 2))
    m[:n, :n] = a_mat * dt
    m[:n, n] = b_vec * dt
    m[n, n + 1] = 1.0
    e = _expm(m)
    phi = e[:n, :n]
    gam1 = e[:n, n]
    gam2 = e[:n, n + 1]
    return phi, gam1 - gam2, gam2, c_vec, d


@functools.lru_cache(maxsize=64)
def foh_constants(
    factors: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...], dt: float
) -> tuple:
    """:func:`_foh_system` as nested tuples of Python floats (trace-time constants)."""
    phi, g_prev, g_next, c, d = _foh_system(factors, dt)
    return (tuple(tuple(float(v) for v in row) for row in phi),
            tuple(float(v) for v in g_prev), tuple(float(v) for v in g_next),
            tuple(float(v) for v in c), float(d))


def foh_step(system: tuple, x: tuple, u_prev, u_next) -> tuple:
    """One step of the FOH filter: ``x[k+1] = Phi x[k] + g_prev u[k] + g_next u[k+1]``.

    The state is a tuple of scalars and ``Phi`` is written out as multiply-adds: under
    ``vmap`` every term is then one contiguous vector operation, where a ``(3, 3)``
    ``dot`` per sample became a small, slow matrix kernel (26 % of a batched run's
    metrics, measured).  The offline filter and the in-loop accumulator
    (:mod:`ridejax.streaming`) share this arithmetic.
    """
    phi, g_prev, g_next, _, _ = system
    return tuple(sum((p * xj for p, xj in zip(row, x, strict=True)), gp * u_prev + gn * u_next)
                 for row, gp, gn in zip(phi, g_prev, g_next, strict=True))


def foh_output(system: tuple, x: tuple, u):
    """The filter's output ``y[k] = C x[k] + D u[k]``."""
    _, _, _, c, d = system
    y = sum((ci * xi for ci, xi in zip(c, x, strict=True)), 0.0 * u)
    return y + d * u if d != 0.0 else y


# jit with the filter as a static argument: eager callers then reuse one compiled scan
# per (filter, dt, length) instead of re-tracing and re-compiling it on every call.
@functools.partial(jax.jit, static_argnames=("factors", "dt"))
def foh_filter(
    u: Array,
    factors: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...],
    dt: float,
) -> Array:
    """Filter u (shape (n,)) through the cascade, exact for piecewise-linear input, from rest."""
    system = foh_constants(factors, dt)
    dtype = u.dtype
    if not system[0]:
        return system[4] * u

    def step(carry, u_next):
        x, u_prev = carry
        x = foh_step(system, x, u_prev, u_next)
        return (x, u_next), foh_output(system, x, u_next)

    x0 = tuple(jnp.zeros((), dtype=dtype) for _ in system[0])
    _, ys = jax.lax.scan(step, (x0, u[0]), u[1:])
    return jnp.concatenate([system[4] * u[:1], ys])


@functools.lru_cache(maxsize=64)
def _butterworth_sos(order: int, cutoff_hz: float, dt: float) -> np.ndarray:
    """Second-order sections ``[b0, b1, b2, a1, a2]`` (a0 = 1) of a digital Butterworth.

    Analog prototype poles ``wc exp(j pi (2k + n + 1) / (2n))``, k = 0..n-1, mapped by
    the bilinear transform with the cutoff prewarped, ``wc = (2/dt) tan(pi fc dt)``, so
    that the digital filter is exactly -3.01 dB at ``fc`` and has unit DC gain.
    """
    wc = 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)
    k = np.arange(order)
    poles = wc * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
    zp = (1.0 + poles * dt / 2.0) / (1.0 - poles * dt / 2.0)
    sections = []
    for z in zp[: order // 2]:
        a1 = -2.0 * z.real
        a2 = abs(z) ** 2
        g = (1.0 + a1 + a2) / 4.0  # zeros at z = -1; unit gain at z = 1
        sections.append([g, 2.0 * g, g, a1, a2])
    if order % 2:
        z = zp[order // 2].real  # the real pole, -wc
        g = (1.0 - z) / 2.0
        sections.append([g, g, 0.0, -z, 0.0])
    return np.asarray(sections, dtype=np.float64)


def sos_sections(order: int, cutoff_hz: float, dt: float) -> tuple:
    """:func:`_butterworth_sos` as tuples of Python floats (trace-time constants)."""
    return tuple(tuple(float(v) for v in row) for row in _butterworth_sos(order, cutoff_hz, dt))


def sos_step(sections: tuple, state: tuple, u) -> tuple[tuple, Array]:
    """One sample through cascaded second-order sections (transposed direct form II).

    ``state`` holds two scalars per section, zero at rest; returns the new state and
    the output.  Shared by :func:`lowpass` and the in-loop accumulator.
    """
    new = []
    for (b0, b1, b2, a1, a2), (s0, s1) in zip(sections, state, strict=True):
        y = b0 * u + s0
        new.append((b1 * u - a1 * y + s1, b2 * u - a2 * y))
        u = y
    return tuple(new), u


@functools.partial(jax.jit, static_argnames=("order", "cutoff_hz", "dt"))
def sos_filter(x: Array, order: int, cutoff_hz: float, dt: float) -> Array:
    sections = sos_sections(order, cutoff_hz, dt)
    zero = jnp.zeros((), dtype=x.dtype)
    state0 = tuple((zero, zero) for _ in sections)
    _, y = jax.lax.scan(lambda st, u: sos_step(sections, st, u), state0, x)
    return y
