"""Ride metrics of a sampled signal: peak g, RMS g, PSD, absorbed power, ISO Wk RMS.

These are the classic outputs of BVRIDE and BANALYZE (TR 12413): peak and RMS driver
vertical acceleration in g, the "PSD AREA", and the driver's absorbed power in watts.

Conventions shared by every function here:

* A signal is a 1-D array of shape ``(n,)`` sampled at an equal step ``dt`` (seconds,
  a Python float, static).  Batches are the caller's business: every function is pure
  ``jax.numpy`` and can be wrapped in :func:`jax.vmap` over a leading axis, jitted
  (pass ``dt`` and filter parameters as static arguments or close over them) and
  differentiated with :func:`jax.grad` with respect to the signal.
* ``valid`` is an optional boolean mask of shape ``(n,)``, True for samples inside the
  run.  Padded samples (False) may only follow the valid ones, as when runs of
  different lengths are stacked into one batch.  Padded samples never change a
  metric: they are replaced by zero before anything else is done (so NaN or inf
  padding is harmless, gradients included), filters are causal and start from rest,
  and averages divide by the number of valid samples.
* Accelerations are in ft/s^2 (model units, ``ridejax.units.G = 32.16`` ft/s^2);
  results in g divide by ``G``.

Filters are discretised from their continuous-time transfer functions here, with
numpy in float64 at trace time, and run with :func:`jax.lax.scan` from rest.

Also here, for a whole run's record: :func:`record_metrics` (the run check and the six
classic outputs of an eager :class:`~ridejax.integrate.Trajectory`).

The filters themselves (the FOH discretisation, the Butterworth sections) are designed in
:mod:`ridejax.filters`.
"""

from __future__ import annotations

import functools
import math
import operator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from . import validate as _validate
from .filters import abs2_at_jw, foh_filter, sos_filter, trim_coeffs
from .units import G

__all__ = [
    "ABSORBED_POWER_DEN",
    "ABSORBED_POWER_NUM",
    "absorbed_power_psd_w",
    "absorbed_power_w",
    "absorbed_power_weighting",
    "iso2631_wk_weighted_rms",
    "lowpass",
    "peak_g",
    "psd",
    "psd_area",
    "psd_route_np",
    "record_metrics",
    "rms_g",
]

ABSORBED_POWER_NUM: tuple[float, ...] = (14.5, 638.0, 0.0)
"""Numerator of the absorbed-power filter H(s), descending powers of s.

``14.5 s (s + 44) = 14.5 s^2 + 638 s``; see :func:`absorbed_power_weighting`.
"""

ABSORBED_POWER_DEN: tuple[float, ...] = (1.0, 87.0, 2262.0, 47250.0)
"""Denominator of the absorbed-power filter H(s), descending powers of s.

``(s + 63)(s^2 + 24 s + 750) = s^3 + 87 s^2 + 2262 s + 47250``.
"""

# ISO 2631-1:1997 Annex A, weighting Wk (vertical, seated): band limits f1, f2 with
# Butterworth Q = 1/sqrt(2); acceleration-velocity transition f3, f4, Q4; upward step
# f5, Q5, f6, Q6.  Chrono's ChISO2631_1_Wk uses the same parameters.
_WK_F1, _WK_F2 = 0.4, 100.0
_WK_F3, _WK_F4, _WK_Q4 = 12.5, 12.5, 0.63
_WK_F5, _WK_Q5, _WK_F6, _WK_Q6 = 2.37, 0.91, 3.35, 0.91


# --------------------------------------------------------------------------- helpers


def _static_float(name: str, value: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, jax.errors.ConcretizationTypeError) as exc:
        raise TypeError(
            f"{name} must be a Python float (static), got {type(value).__name__}; "
            "under jax.jit pass it as a static argument or close over it"
        ) from exc
    if not math.isfinite(out) or out <= 0.0:
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return out


def _as_float_signal(x: ArrayLike) -> Array:
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    if x.ndim != 1:
        raise ValueError(
            f"expected a 1-D signal of shape (n,), got shape {x.shape}; use jax.vmap for batches"
        )
    if x.shape[0] == 0:
        raise ValueError("expected a signal with at least one sample")
    return x


def _masked(x: Array, valid: ArrayLike | None) -> tuple[Array, Array | None, Array | int]:
    """Signal with padding zeroed, the mask (or None) and the number of valid samples."""
    if valid is None:
        return x, None, x.shape[0]
    valid = jnp.asarray(valid)
    if valid.shape != x.shape:
        raise ValueError(f"valid must have the signal's shape {x.shape}, got {valid.shape}")
    valid = valid.astype(bool)
    # where() rather than multiplication: NaN/inf padding must not leak (0 * inf = NaN),
    # neither forward nor into the gradient.
    return jnp.where(valid, x, 0.0), valid, jnp.sum(valid)


def _mean_over_valid(v: Array, valid: Array | None, count: Array | int) -> Array:
    if valid is None:
        return jnp.mean(v)
    return jnp.sum(jnp.where(valid, v, 0.0)) / count


# --------------------------------------------------------------------------- filters


def lowpass(
    signal: Float[ArrayLike, " n"],
    dt: float,
    cutoff_hz: float = 30.0,
    order: int = 4,
) -> Float[Array, " n"]:
    """Causal Butterworth low-pass filter, starting from rest.

    A digital Butterworth of ``order`` poles, built from the continuous prototype
    ``|H(j 2 pi f)| = 1 / sqrt(1 + (f / fc)^(2 order))`` by the bilinear transform with
    the cutoff prewarped: DC gain 1 and exactly -3.01 dB at ``cutoff_hz``; the
    bilinear frequency warping makes the stop band fall faster than the prototype's
    (at 1 kHz sampling and fc = 30 Hz, ``|H|`` matches the prototype within 1e-4 up
    to fc and within 3e-3 above).  Run as cascaded second-order sections
    (transposed direct form II) in a :func:`jax.lax.scan`.

    The default (4 poles, 30 Hz) is the NRMM 2.5 g convention, also used by Project
    Chrono's legacy peak (``ChISO2631_Shock_SeatCushionLogger::GetLegacyAz`` in
    ``src/chrono/utils/ChFilters.cpp``; Chrono does not prewarp its cutoff).

    Args:
        signal: samples, shape ``(n,)``, any unit (the output has the same unit).
        dt: sample step, s (Python float, static).
        cutoff_hz: -3 dB frequency, Hz (static); must be below the Nyquist frequency.
        order: number of poles (Python int >= 1, static).

    Returns:
        The filtered signal, shape ``(n,)``.
    """
    dt = _static_float("dt", dt)
    cutoff_hz = _static_float("cutoff_hz", cutoff_hz)
    order = operator.index(order)
    if order < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    if cutoff_hz >= 0.5 / dt:
        raise ValueError(
            f"cutoff_hz = {cutoff_hz} must be below the Nyquist frequency {0.5 / dt} Hz"
        )
    return sos_filter(_as_float_signal(signal), order, cutoff_hz, dt)


# --------------------------------------------------------------------------- peak, RMS


def peak_g(
    accel_fps2: Float[ArrayLike, " n"],
    valid: Bool[ArrayLike, " n"] | None = None,
    *,
    lowpass_hz: float | None = None,
    dt: float | None = None,
) -> Float[Array, ""]:
    """Peak absolute acceleration over the valid samples, in g.

    The raw peak depends on the sample rate once a jounce stop is hit; NRMM's 2.5 g
    obstacle criterion is defined on the acceleration after a 30 Hz low-pass filter,
    which ``lowpass_hz=30.0`` applies (4-pole Butterworth, :func:`lowpass`) first.

    Args:
        accel_fps2: vertical acceleration, ft/s^2, shape ``(n,)``.
        valid: optional boolean mask, shape ``(n,)``; padding only after the run.
        lowpass_hz: if given, low-pass cutoff in Hz (static) applied before the peak.
        dt: sample step, s (static); required with ``lowpass_hz``.

    Returns:
        ``max |a| / G`` over the valid samples, g, shape ``()`` (0 if none is valid).
    """
    if lowpass_hz is not None:
        if dt is None:
            raise ValueError("peak_g with lowpass_hz needs the sample step dt")
        dt = _static_float("dt", dt)
        lowpass_hz = _static_float("lowpass_hz", lowpass_hz)
        if lowpass_hz >= 0.5 / dt:
            raise ValueError(
                f"lowpass_hz = {lowpass_hz} must be below the Nyquist frequency {0.5 / dt} Hz"
            )
    else:
        dt = None  # unused without the filter; keeps the jit cache key small
    return _peak_impl(_as_float_signal(accel_fps2), valid, lowpass_hz, dt)


@functools.partial(jax.jit, static_argnames=("lowpass_hz", "dt"))
def _peak_impl(x: Array, valid: ArrayLike | None, lowpass_hz: float | None, dt: float | None):
    x, valid, _ = _masked(x, valid)
    if lowpass_hz is not None:
        x = sos_filter(x, 4, lowpass_hz, dt)
    a = jnp.abs(x)
    if valid is not None:
        a = jnp.where(valid, a, 0.0)
    return jnp.max(a) / G


def rms_g(
    accel_fps2: Float[ArrayLike, " n"],
    valid: Bool[ArrayLike, " n"] | None = None,
) -> Float[Array, ""]:
    """Root mean square acceleration over the valid samples, in g.

    No mean is removed: a ride record starts and ends at rest, so the RMS about zero
    is the report's number (the PSD area, :func:`psd_area`, is the RMS about the mean).

    Args:
        accel_fps2: vertical acceleration, ft/s^2, shape ``(n,)``.
        valid: optional boolean mask, shape ``(n,)``; padding only after the run.

    Returns:
        ``sqrt(mean(a^2)) / G`` over the valid samples, g, shape ``()``.
    """
    return _rms_impl(_as_float_signal(accel_fps2), valid)


@jax.jit
def _rms_impl(x: Array, valid: ArrayLike | None) -> Array:
    x, valid, count = _masked(x, valid)
    return jnp.sqrt(_mean_over_valid(x * x, valid, count)) / G


# --------------------------------------------------------------------------- PSD


def _valid_prefix(x: Array, valid_count: int | None) -> Array:
    if valid_count is None:
        return x
    try:
        m = operator.index(valid_count)
    except TypeError as exc:
        raise TypeError(
            "valid_count must be a Python int (the PSD's frequency grid depends on it)"
        ) from exc
    if not 1 <= m <= x.shape[0]:
        raise ValueError(f"valid_count must be in 1..{x.shape[0]}, got {m}")
    return x[:m]


def psd(
    signal: Float[ArrayLike, " n"],
    dt: float,
    valid_count: int | None = None,
) -> tuple[Float[Array, " m"], Float[Array, " m"]]:
    """One-sided periodogram: rectangular window, mean removed, no averaging.

    ``S[k] = c_k dt |X[k]|^2 / N`` with ``X`` the DFT of the mean-removed signal, ``N``
    its length, ``c_k = 1`` at DC and (N even) at Nyquist and ``c_k = 2`` elsewhere,
    at ``f[k] = k / (N dt)``, ``k = 0..N//2``.  Parseval holds exactly:
    ``sum(S) * df`` is the (population) variance of the signal, ``df = 1 / (N dt)``.
    TR 12413 does not state its PSD method; this is the plainest reading.

    The frequency grid depends on the record length, so the length must be concrete:
    ``valid_count`` (the number of valid leading samples) is a Python int, not a
    traced value, and a batch of different lengths cannot share one vmapped call.

    Args:
        signal: samples, shape ``(n,)``, any unit ``u``.
        dt: sample step, s (Python float, static).
        valid_count: optional Python int; only ``signal[:valid_count]`` is used.

    Returns:
        ``(f_hz, S)``: frequencies in Hz and the PSD in ``u^2/Hz``, each of shape
        ``(N // 2 + 1,)`` with ``N = valid_count or n``.
    """
    f, s, _ = _psd_with_df(signal, dt, valid_count)
    return f, s


def _psd_with_df(
    signal: ArrayLike, dt: float, valid_count: int | None
) -> tuple[Array, Array, float]:
    dt = _static_float("dt", dt)
    x = _valid_prefix(_as_float_signal(signal), valid_count)
    f, s = _periodogram(x, dt)
    return f, s, 1.0 / (x.shape[0] * dt)


@functools.partial(jax.jit, static_argnames=("dt",))
def _periodogram(x: Array, dt: float) -> tuple[Array, Array]:
    n = x.shape[0]
    x = x - jnp.mean(x)
    spec = jnp.fft.rfft(x)
    power = spec.real**2 + spec.imag**2
    n_f = n // 2 + 1
    weight = np.full(n_f, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    s = power * jnp.asarray(weight * dt / n, dtype=power.dtype)
    f = jnp.asarray(np.arange(n_f) / (n * dt), dtype=power.dtype)
    return f, s


def psd_area(
    signal: Float[ArrayLike, " n"],
    dt: float,
    valid_count: int | None = None,
) -> Float[Array, ""]:
    """The report's "PSD AREA": ``sqrt(sum(S) * df)`` of :func:`psd`.

    By Parseval this is the standard deviation of the signal about its mean; BVRIDE
    prints it in g when the signal is in g.  ``valid_count`` must be a Python int (see
    :func:`psd`).

    Args:
        signal: samples, shape ``(n,)``, any unit ``u``.
        dt: sample step, s (Python float, static).
        valid_count: optional Python int; only ``signal[:valid_count]`` is used.

    Returns:
        The PSD area in ``u``, shape ``()``.
    """
    _, s, df = _psd_with_df(signal, dt, valid_count)
    return jnp.sqrt(jnp.sum(s) * df)


# --------------------------------------------------------------------------- absorbed power


def absorbed_power_weighting(f_hz: Float[ArrayLike, " *shape"]) -> Float[Array, " *shape"]:
    """Absorbed-power weighting ``|H(j 2 pi f)|^2``, W/(ft/s^2)^2.

    ``H(s) = 14.5 s (s + 44) / ((s + 63)(s^2 + 24 s + 750))`` (:data:`ABSORBED_POWER_NUM`,
    :data:`ABSORBED_POWER_DEN`) is the absorbed-power filter of Pradko & Lee (Lins,
    TACOM TR 11551, 1972) cited by TR 12413: input vertical acceleration in ft/s^2,
    output ``y`` whose time average of ``y^2`` is the absorbed power in watts.  Numbers
    from Chrono, filter re-derived in continuous time: Project Chrono's
    ``ChAbsorbed_Power_Vertical::Config`` (``src/chrono/utils/ChFilters.cpp``) holds
    the bilinear transform of this H(s) at its step T; inverting that transform gives
    the H(s) above (the test suite re-applies the transform and recovers Chrono's
    coefficients).  ``H(0) = 0``: a constant acceleration absorbs no power.  The
    weighting peaks at about 0.2 W/(ft/s^2)^2 near 4-5 Hz.

    Args:
        f_hz: frequency, Hz, any shape.

    Returns:
        The weighting, W/(ft/s^2)^2, same shape as ``f_hz``.
    """
    f = jnp.asarray(f_hz)
    if not jnp.issubdtype(f.dtype, jnp.floating):
        f = f.astype(jnp.result_type(float))
    w = 2.0 * math.pi * f
    num = abs2_at_jw(trim_coeffs(ABSORBED_POWER_NUM), w)
    den = abs2_at_jw(trim_coeffs(ABSORBED_POWER_DEN), w)
    return num / den


def absorbed_power_w(
    accel_fps2: Float[ArrayLike, " n"],
    dt: float,
    valid: Bool[ArrayLike, " n"] | None = None,
) -> Float[Array, ""]:
    """Average absorbed power over the valid samples, W (time-domain route).

    The acceleration, taken as linear between samples, is passed through the
    absorbed-power filter H(s) (:func:`absorbed_power_weighting`) from rest, and the
    squared output is averaged over the valid samples.  H is discretised exactly for
    that piecewise-linear input (first-order / triangle hold: the matrix exponential
    of the state-space realisation augmented with the input and its slope, computed
    once per ``dt`` in float64), so the only approximation is the interpolation
    itself: a sampled sine at frequency f reads ``sinc^2(f dt)`` low in amplitude
    (-0.26 % in power at 20 Hz for dt = 1 ms).  The start transient is included, as
    in a ride run that starts at rest.

    Args:
        accel_fps2: driver vertical acceleration, ft/s^2, shape ``(n,)``.
        dt: sample step, s (Python float, static).
        valid: optional boolean mask, shape ``(n,)``; padding only after the run.

    Returns:
        Absorbed power, W, shape ``()``.
    """
    dt = _static_float("dt", dt)
    factors = ((ABSORBED_POWER_NUM, ABSORBED_POWER_DEN),)
    return _filtered_mean_square(_as_float_signal(accel_fps2), valid, factors, dt)


@functools.partial(jax.jit, static_argnames=("factors", "dt"))
def _filtered_mean_square(
    x: Array,
    valid: ArrayLike | None,
    factors: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...],
    dt: float,
) -> Array:
    x, valid, count = _masked(x, valid)
    y = foh_filter(x, factors, dt)
    return _mean_over_valid(y * y, valid, count)


def absorbed_power_psd_w(
    accel_fps2: Float[ArrayLike, " n"],
    dt: float,
    valid_count: int | None = None,
) -> Float[Array, ""]:
    """Average absorbed power from the PSD, W (the report's route).

    ``sum_k W(f_k) S(f_k) df`` with ``S`` the one-sided periodogram of :func:`psd` and
    ``W`` :func:`absorbed_power_weighting`.  The periodogram removes the mean, which is
    exact here because ``W(0) = 0``.  For a record that starts and ends at rest and is
    long against the filter's memory (~0.1 s) it agrees with :func:`absorbed_power_w`
    to well under 1 %.  ``valid_count`` must be a Python int (see :func:`psd`).

    Args:
        accel_fps2: driver vertical acceleration, ft/s^2, shape ``(n,)``.
        dt: sample step, s (Python float, static).
        valid_count: optional Python int; only ``accel_fps2[:valid_count]`` is used.

    Returns:
        Absorbed power, W, shape ``()``.
    """
    f, s, df = _psd_with_df(accel_fps2, dt, valid_count)
    return jnp.sum(absorbed_power_weighting(f) * s) * df


def psd_route_np(accel_fps2: np.ndarray, dt: float) -> tuple[float, float]:
    """:func:`psd_area` and :func:`absorbed_power_psd_w` of one whole record, in NumPy.

    The same periodogram (:func:`psd`) and weighting, for eager callers that see a
    record of a new length on every call (:func:`ridejax.run.ride`,
    :func:`record_metrics`): a jitted FFT would compile once per length.

    Returns:
        ``(psd_area_fps2, absorbed_power_psd_w)``: the PSD area in ft/s^2 and the
        absorbed power through the PSD, W.
    """
    x = np.asarray(accel_fps2, np.float64)
    n = x.size
    spec = np.fft.rfft(x - x.mean())
    power = spec.real**2 + spec.imag**2
    weight = np.full(power.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    s = power * (weight * dt / n)
    df = 1.0 / (n * dt)
    w = 2.0 * math.pi * np.arange(power.size) * df
    h2 = (abs2_at_jw(trim_coeffs(ABSORBED_POWER_NUM), w) / abs2_at_jw(trim_coeffs(ABSORBED_POWER_DEN), w))
    return float(np.sqrt(s.sum() * df)), float((h2 * s).sum() * df)


# --------------------------------------------------------------------------- ISO 2631-1


def _wk_factors() -> tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]:
    """ISO 2631-1 Annex A Wk as a cascade of (num, den) factors in s."""
    w1, w2 = 2 * math.pi * _WK_F1, 2 * math.pi * _WK_F2
    w3, w4 = 2 * math.pi * _WK_F3, 2 * math.pi * _WK_F4
    w5, w6 = 2 * math.pi * _WK_F5, 2 * math.pi * _WK_F6
    q1 = 1.0 / math.sqrt(2.0)
    return (
        ((1.0, 0.0, 0.0), (1.0, w1 / q1, w1 * w1)),  # band limit, high-pass
        ((w2 * w2,), (1.0, w2 / q1, w2 * w2)),  # band limit, low-pass
        ((1.0 / w3, 1.0), (1.0 / (w4 * w4), 1.0 / (w4 * _WK_Q4), 1.0)),  # a-v transition
        ((1.0, w5 / _WK_Q5, w5 * w5), (1.0, w6 / _WK_Q6, w6 * w6)),  # upward step
    )


def _wk_weighting(f_hz: ArrayLike) -> Array:
    """|Wk(j 2 pi f)| (dimensionless); the tests compare it with ISO 2631-1 Table 3."""
    w = 2.0 * math.pi * jnp.asarray(f_hz, dtype=jnp.result_type(float))
    out = jnp.ones_like(w)
    for num, den in _wk_factors():
        out = out * abs2_at_jw(trim_coeffs(num), w) / abs2_at_jw(trim_coeffs(den), w)
    return jnp.sqrt(out)


def iso2631_wk_weighted_rms(
    accel: Float[ArrayLike, " n"],
    dt: float,
    valid: Bool[ArrayLike, " n"] | None = None,
) -> Float[Array, ""]:
    """ISO 2631-1 frequency-weighted RMS acceleration with weighting Wk (vertical).

    Wk is the product of the standard's band limiting (2-pole Butterworth high-pass at
    0.4 Hz and low-pass at 100 Hz), acceleration-velocity transition (f3 = f4 = 12.5 Hz,
    Q4 = 0.63) and upward step (f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91), run
    in continuous time with the same exact piecewise-linear-input discretisation as
    :func:`absorbed_power_w`, from rest; the squared output is averaged over the valid
    samples.  The weighting is dimensionless, so the result has the input's unit
    (ISO limits are in m/s^2: pass m/s^2, or divide a ft/s^2 result by ``METRE``).
    Sampling should be well above 100 Hz for the band limit to mean anything.

    Args:
        accel: vertical acceleration, any unit ``u``, shape ``(n,)``.
        dt: sample step, s (Python float, static).
        valid: optional boolean mask, shape ``(n,)``; padding only after the run.

    Returns:
        Weighted RMS acceleration ``a_w`` in ``u``, shape ``()``.
    """
    dt = _static_float("dt", dt)
    return jnp.sqrt(_filtered_mean_square(_as_float_signal(accel), valid, _wk_factors(), dt))


# --------------------------------------------------------------------------- a run's record


def _padded_record(traj):
    """``traj`` (a :class:`~ridejax.integrate.Trajectory`) with its time axis padded to
    the next power of two (at least 1024 samples): the tail repeats the last sample and
    is marked invalid, which :func:`ridejax.validate.run_status` and the masked metrics
    ignore.  An eager record of a new length would compile each of their programs again
    (~50 programs, ~5 s a run); padded, runs of similar length share them."""
    n = int(np.asarray(traj.ts).shape[0])
    size = max(1024, 1 << (n - 1).bit_length())

    def pad(x):
        x = np.asarray(x)
        return jnp.asarray(np.concatenate([x, np.repeat(x[-1:], size - n, axis=0)]))

    ts = np.asarray(traj.ts)
    tail = ts[-1] + traj.dt * np.arange(1, size - n + 1)
    return eqx.tree_at(
        lambda t: (t.ts, t.q, t.v, t.a, t.road, t.driver_accel, t.valid), traj,
        (jnp.asarray(np.concatenate([ts, tail])), *(None if x is None else pad(x) for x in (
            traj.q, traj.v, traj.a, traj.road, traj.driver_accel)),
         jnp.asarray(np.concatenate([np.asarray(traj.valid), np.zeros(size - n, bool)]))),
        is_leaf=lambda x: x is None)


def record_metrics(traj) -> dict:
    """Run check and the six classic outputs of an eager record (a
    :class:`~ridejax.integrate.Trajectory`; the reference path's), compiled once per
    padded size: :func:`ridejax.validate.check_run` and the masked metrics here on the
    padded record, the PSD route in NumPy (:func:`psd_route_np`, the same periodogram)
    on its valid samples.  Keys: ``peak_g``, ``peak_g_30hz``, ``rms_g``, ``psd_area_g``,
    ``absorbed_power_w``, ``absorbed_power_psd_w``."""
    padded = _padded_record(traj)
    _validate.check_run(padded)
    acc, valid, dt = padded.driver_accel, padded.valid, traj.dt
    area_fps2, power_psd = psd_route_np(
        np.asarray(traj.driver_accel)[np.asarray(traj.valid)], dt)
    return {
        "peak_g": float(peak_g(acc, valid)),
        "peak_g_30hz": float(peak_g(acc, valid, lowpass_hz=30.0, dt=dt)),
        "rms_g": float(rms_g(acc, valid)),
        "psd_area_g": area_fps2 / G,
        "absorbed_power_w": float(absorbed_power_w(acc, dt, valid)),
        "absorbed_power_psd_w": power_psd,
    }
