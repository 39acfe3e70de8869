"""Objectives: scalar figures of one run, as pure functions that compose with ``grad``.

Each function takes a :class:`~ridejax.integrate.Trajectory` (and the vehicle where the
figure needs it) and returns a JAX scalar or a per-wheel ``(N,)`` array.  Only the
run's own samples count (``Trajectory.valid``), so a run padded to a batch's length
gives the same figure, and the gradient of a padded sample is zero.  Batches: vmap
outside, e.g. ``jax.vmap(absorbed_power_w)(batched_trajectory)``.

Smooth maxima.  The exact peak ``max_k |a_k|`` is differentiable almost everywhere, but
its gradient is that of one sample (the subgradient at the argmax): it jumps from one
sample to another as the design moves, which stalls gradient descent.  The smooth peak
is the log-sum-exp

    smooth_max_T(u) = T * log(sum_k exp(u_k / T)),

over the valid samples of both ``+a`` and ``-a`` (so ``|a|`` need not be smoothed).  It
is smooth, its gradient is the softmax-weighted average of the samples' gradients
(weights ``exp((u_k - max u) / T)``: samples within a few ``T`` of the peak), and it
bounds the exact peak:

    max u  <=  smooth_max_T(u)  <=  max u + T log(m),

``m`` the number of terms (2 x valid samples).  The upper bound is reached only when all
``m`` terms are equal; over a ride record, where the peak is one short event, the excess
is ``T`` times the log of the number of samples within about ``T`` of the peak (a few
``T``).  ``T`` is a temperature in the figure's unit (g for the peak, inches for the
suspension travel); ``T -> 0`` recovers the exact maximum.

Which peak to differentiate.  The true peak of the sampled signal, :func:`peak_g`, has
an exact derivative wherever its argmax sample is unique: the derivative of ``|a_k|`` at
that sample (``jnp.max`` differentiates to it; exact ties split it evenly).  That is the
derivative a designer wants, and the one ``ridejax sensitivity`` reports as ``d_peak_g``.
It is one-sided where another local peak of the record is nearly as high: a design
change that lifts the other peak above the first makes the peak *jump* to it, with that
sample's derivative.  :func:`peak_info` finds the competitor: the largest sample outside
the argmax's own hill (the samples reached from the argmax by descending ``|a|`` on
both sides, i.e. its excursion up to the neighbouring local minima, usually the zero
crossings of that half-period), so that the argmax's own neighbours, which are always
close to it, do not count.  A near tie is a competitor within a relative tolerance
(default :data:`DEFAULT_TIE_TOLERANCE`) of the peak.

The smooth peak at the default temperature (0.01 g) is a surrogate for optimisation, not
the peak: over a 20 s random-terrain record at 1 kHz many samples lie within a few
``T`` of the peak and it reads up to ~15 % high, with a derivative that can differ from
the true peak's by tens of percent.  :func:`peak_temperature_g` chooses ``T`` from the
signal instead, so that the smooth peak is within a given fraction (default 1 %,
:data:`DEFAULT_PEAK_EXCESS`) of the true peak: the surrogate ``tune`` offers as
``objective="smooth_peak_1pct"``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import metrics
from .dynamics import suspension_deflections
from .integrate import Trajectory
from .units import INCH, G
from .vehicle import Vehicle

__all__ = [
    "DEFAULT_PEAK_TEMPERATURE_G",
    "DEFAULT_TRAVEL_TEMPERATURE_IN",
    "DEFAULT_LIFTOFF_WIDTH_IN",
    "DEFAULT_PEAK_EXCESS",
    "DEFAULT_TIE_TOLERANCE",
    "LOWPASS_HZ",
    "smooth_max",
    "absorbed_power_w",
    "rms_g",
    "peak_g",
    "peak_g_30hz",
    "smooth_peak_g",
    "smooth_peak_g_30hz",
    "driver_g",
    "peak_temperature_g",
    "PeakInfo",
    "peak_info",
    "jounce_travel_used_in",
    "jounce_margin_in",
    "liftoff_time_s",
]

DEFAULT_PEAK_TEMPERATURE_G = 0.01
"""Temperature of :func:`smooth_peak_g`, g.

Small against the peaks that matter (0.5 to 2.5 g), so the smooth peak reads a few
hundredths of a g above the exact one; large against the sample-to-sample change of the
acceleration at its peak, so several samples share the gradient.
"""

DEFAULT_PEAK_EXCESS = 0.01
"""Default excess of the signal-chosen smooth peak over the true peak: 1 % of it
(:func:`peak_temperature_g`)."""

DEFAULT_TIE_TOLERANCE = 0.02
"""A near tie: the largest sample outside the peak's own hill within 2 % of the peak
(:func:`peak_info`).  2 % is the order of the peak's change for one typical change of
the most effective breakpoint (on the jeep over a 2 in RMS course at 15 mph, 5 % for
the front damper's compression force), so a near tie says a jump is plausible within
the design changes being ranked; each row's linearised ``peak_may_jump`` says it per
parameter."""

LOWPASS_HZ = 30.0
"""Cutoff of the NRMM low-pass before the 30 Hz peak, Hz (4-pole Butterworth)."""

DEFAULT_TRAVEL_TEMPERATURE_IN = 0.01
"""Temperature of the smooth maxima of suspension deflection, inches."""

DEFAULT_LIFTOFF_WIDTH_IN = 0.01
"""Width of the smoothed lift-off indicator of :func:`liftoff_time_s`, inches."""


def smooth_max(u: Float[Array, " m"], temperature, weights=None, axis: int = -1) -> Array:
    """``T log(sum_k w_k exp(u_k / T))``: the log-sum-exp smooth maximum.

    Args:
        u: values, any unit, reduced over ``axis``.
        temperature: ``T`` in the unit of ``u`` (> 0).
        weights: optional 0/1 mask of the terms that count (same shape as ``u``).

    Returns:
        The smooth maximum, between ``max u`` and ``max u + T log(count)``.
    """
    t = jnp.asarray(temperature, dtype=u.dtype)
    if weights is None:
        return t * jax.nn.logsumexp(u / t, axis=axis)
    # Masked terms: -inf would poison the gradient through where; weight them out.
    w = jnp.asarray(weights, dtype=u.dtype)
    return t * jax.nn.logsumexp(jnp.where(w > 0, u / t, 0.0), axis=axis, b=w)


def absorbed_power_w(traj: Trajectory) -> Float[Array, ""]:
    """Driver vertical absorbed power, W (:func:`ridejax.metrics.absorbed_power_w`)."""
    return metrics.absorbed_power_w(traj.driver_accel, traj.dt, traj.valid)


def rms_g(traj: Trajectory) -> Float[Array, ""]:
    """RMS driver vertical acceleration, g (:func:`ridejax.metrics.rms_g`)."""
    return metrics.rms_g(traj.driver_accel, traj.valid)


def driver_g(traj: Trajectory, lowpass_hz: float | None = None) -> Float[Array, " n"]:
    """The driver's vertical acceleration, g, padding zeroed; optionally low-passed first
    (4-pole Butterworth at ``lowpass_hz``, :func:`ridejax.metrics.lowpass`), as the
    peaks see it."""
    a = jnp.where(traj.valid, traj.driver_accel, 0.0)
    if lowpass_hz is not None:
        a = jnp.where(traj.valid, metrics.lowpass(a, traj.dt, lowpass_hz), 0.0)
    return a / G


def peak_g(traj: Trajectory) -> Float[Array, ""]:
    """True peak ``|driver acceleration|`` of the samples, g; its gradient is the argmax
    sample's.

    ``jnp.max`` differentiates to the gradient of the largest sample, exact where that
    sample is unique (split evenly between exact ties): the derivative of ``|a_k|`` at
    the peak sample (see the module notes; :func:`peak_info` says when another local
    peak is close).  Use a smooth peak to optimise.
    """
    return metrics.peak_g(traj.driver_accel, traj.valid)


def peak_g_30hz(traj: Trajectory) -> Float[Array, ""]:
    """True peak after the 30 Hz low-pass (NRMM), g; gradient of its argmax sample."""
    return metrics.peak_g(traj.driver_accel, traj.valid, lowpass_hz=LOWPASS_HZ, dt=traj.dt)


def _smooth_abs_max(a, valid, temperature_g):
    u = jnp.concatenate([a, -a])
    w = jnp.concatenate([valid, valid])
    return smooth_max(u, temperature_g, w)


def smooth_peak_g(
    traj: Trajectory, temperature_g: float = DEFAULT_PEAK_TEMPERATURE_G
) -> Float[Array, ""]:
    """Log-sum-exp smooth peak of ``|driver acceleration|``, g (see the module notes).

    A surrogate of :func:`peak_g` for optimisation: at the default ``T = 0.01`` g it
    can read several percent above the true peak; :func:`peak_temperature_g` gives a
    ``T`` within 1 %.

    Args:
        traj: the run.
        temperature_g: the temperature ``T``, g.  Bounds: ``peak_g <= smooth_peak_g
            <= peak_g + T ln(2 n_valid)``.

    Returns:
        The smooth peak, g, shape ``()``.
    """
    return _smooth_abs_max(driver_g(traj), traj.valid, temperature_g)


def smooth_peak_g_30hz(
    traj: Trajectory, temperature_g: float = DEFAULT_PEAK_TEMPERATURE_G
) -> Float[Array, ""]:
    """:func:`smooth_peak_g` of the 30 Hz low-passed acceleration, g."""
    return _smooth_abs_max(driver_g(traj, LOWPASS_HZ), traj.valid, temperature_g)


def _excess(a: np.ndarray, t: float) -> float:
    """``smooth_max_T(|a|) - max |a|`` over +-a, NumPy (a: valid samples, g)."""
    u = np.concatenate([a, -a])
    m = float(np.max(u))
    return t * math.log(float(np.sum(np.exp((u - m) / t))))


def peak_temperature_g(
    traj: Trajectory,
    excess: float = DEFAULT_PEAK_EXCESS,
    *,
    lowpass_hz: float | None = None,
    rtol: float = 1e-3,
) -> float:
    """The temperature at which the smooth peak exceeds the true peak by ``excess`` of it.

    The smooth peak's excess ``smooth_max_T(u) - max u`` increases with ``T`` (its
    derivative in ``T`` is the entropy of the softmax weights, >= 0), from 0 at
    ``T -> 0`` to ``T ln(2 n)``: bisected in ``log T`` to ``rtol`` from below, so that
    the smooth peak at the returned ``T`` lies within ``excess`` of the true peak.
    Eager (NumPy), for one run: the temperature is chosen from the signal once and then
    held, so that the objective stays one smooth function of the design.

    Args:
        traj: the run (unbatched, concrete).
        excess: the allowed excess, a fraction of the true peak (default 1 %).
        lowpass_hz: choose it for the low-passed signal (e.g. 30.0) instead of the raw.
        rtol: relative accuracy of the bisection in ``T``.

    Returns:
        ``T``, g (0.0 for a record without motion).
    """
    ok = np.asarray(traj.valid, bool)
    a = np.asarray(driver_g(traj, lowpass_hz), float)[ok]
    peak = float(np.max(np.abs(a))) if a.size else 0.0
    if not (peak > 0 and excess > 0):
        return 0.0
    target = excess * peak
    lo = target / math.log(2.0 * a.size) if a.size > 1 else target  # excess(lo) <= target
    hi = target
    while _excess(a, hi) < target:
        hi *= 2.0
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        if _excess(a, mid) <= target:
            lo = mid
        else:
            hi = mid
    return lo


@dataclasses.dataclass(frozen=True)
class PeakInfo:
    """Where the peak of a record is and how close its nearest competitor comes.

    Attributes:
        peak_g: the true peak ``max |a_k|``, g.
        index: its sample (0-based); ``time_s`` its time, s.
        runner_up_g: the largest ``|a_k|`` outside the peak's own hill (the samples
            reached from the peak by descending ``|a|`` both ways), g; 0 if none.
        runner_up_index, runner_up_time_s: its sample and time (None if none).
        gap: ``(peak - runner_up) / peak``.
        tolerance: the relative tolerance of the near-tie test.
        near_tie: ``gap <= tolerance``: the peak may jump to the other sample under a
            small design change, and its derivative is one-sided there.
        unique: the peak sample is the only one at the peak value.
    """

    peak_g: float
    index: int
    time_s: float
    runner_up_g: float
    runner_up_index: int | None
    runner_up_time_s: float | None
    gap: float
    tolerance: float
    near_tie: bool
    unique: bool

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def peak_info(
    traj: Trajectory,
    *,
    lowpass_hz: float | None = None,
    tolerance: float = DEFAULT_TIE_TOLERANCE,
) -> PeakInfo:
    """The peak sample of a run and its nearest distinct competitor (eager).

    Adjacent samples of one smooth peak are always close to it, so the competitor is
    looked for outside the peak's own hill: from the argmax, the samples on each side
    while ``|a|`` keeps falling (to the neighbouring local minima: for an oscillating
    record, the zero crossings either side of that half-period).  The largest sample
    outside is the highest other local peak (or an end of the record).

    Args:
        traj: the run (unbatched, concrete).
        lowpass_hz: look at the low-passed signal (30.0 for the NRMM peak).
        tolerance: relative gap below which it is a near tie.

    Returns:
        A :class:`PeakInfo`.
    """
    ok = np.asarray(traj.valid, bool)
    u = np.abs(np.asarray(driver_g(traj, lowpass_hz), float))
    u = np.where(ok, u, -np.inf)
    k = int(np.argmax(u))
    peak = float(u[k])
    unique = int(np.sum(u == peak)) == 1
    lo = k
    while lo > 0 and u[lo - 1] <= u[lo]:
        lo -= 1
    hi = k
    while hi < u.size - 1 and u[hi + 1] <= u[hi]:
        hi += 1
    outside = u.copy()
    outside[lo:hi + 1] = -np.inf
    j = int(np.argmax(outside))
    if np.isfinite(outside[j]):
        runner, r_idx, r_t = float(outside[j]), j, float(traj.ts[j])
    else:
        runner, r_idx, r_t = 0.0, None, None
    gap = (peak - runner) / peak if peak > 0 else 0.0
    return PeakInfo(peak_g=peak, index=k, time_s=float(traj.ts[k]), runner_up_g=runner,
                    runner_up_index=r_idx, runner_up_time_s=r_t, gap=float(gap),
                    tolerance=float(tolerance), near_tie=bool(gap <= tolerance or not unique),
                    unique=unique)


def _deflections(traj: Trajectory, vehicle: Vehicle) -> Float[Array, "n N"]:
    d, _ = jax.vmap(lambda q, v: suspension_deflections(q, v, vehicle))(traj.q, traj.v)
    return d


def jounce_travel_used_in(
    traj: Trajectory, vehicle: Vehicle, temperature_in: float = DEFAULT_TRAVEL_TEMPERATURE_IN
) -> Float[Array, " N"]:
    """Jounce travel used by each suspension, inches: smooth max of the deflection
    over the run minus the static deflection (the run's first sample).

    Args:
        traj: the run.
        vehicle: the vehicle of the run.
        temperature_in: temperature of the smooth maximum over time, inches.

    Returns:
        ``(N,)`` travel used, in, per wheel (front to rear).
    """
    d = _deflections(traj, vehicle) / INCH  # (n, N), in
    w = jnp.broadcast_to(traj.valid[:, None], d.shape)
    return smooth_max(d, temperature_in, w, axis=0) - d[0]


def jounce_margin_in(
    traj: Trajectory, vehicle: Vehicle, temperature_in: float = DEFAULT_TRAVEL_TEMPERATURE_IN
) -> Float[Array, " N"]:
    """Distance left to the jounce stop at the deepest point of the run, inches.

    The jounce stop is the spring's last knot (the deflection where the stiff final
    slope begins, e.g. the Appendix I jeep's 10 in).  The margin is that knot minus
    the smooth maximum of the deflection over the run: negative when the stop was hit.
    A single-segment spring has no stop: its margin is ``+inf``.

    Returns:
        ``(N,)`` margin, in, per wheel.
    """
    d = _deflections(traj, vehicle) / INCH
    w = jnp.broadcast_to(traj.valid[:, None], d.shape)
    deepest = smooth_max(d, temperature_in, w, axis=0)
    stops = jnp.stack([
        (wh.spring.x[-1] / INCH) if wh.spring.n_segments > 1 else jnp.asarray(jnp.inf)
        for wh in vehicle.wheels
    ])
    return stops - deepest


def liftoff_time_s(
    traj: Trajectory, width_in: float = DEFAULT_LIFTOFF_WIDTH_IN
) -> Float[Array, " N"]:
    """Time each tire spends off the ground, s (smoothed), over the valid samples.

    A tire is off the ground when its wheel is above the (bridged) profile under it:
    tire deflection ``r - w <= 0``.  There its spring force is zero and, since the tire
    damper acts only in contact, so is the whole tire force.  (A tire still touching
    the ground can also carry zero force when its damper would pull; that is not
    counted here.)  The indicator is the logistic ``sigmoid(-(r - w) / width)``,
    integrated over the valid samples (rectangle rule, ``dt`` each).

    Args:
        traj: the run.
        width_in: width of the smoothed indicator, inches (the logistic's scale).

    Returns:
        ``(N,)`` airborne time, s, per wheel.
    """
    nw = traj.road.shape[-1]
    tire = (traj.road - traj.q[:, 2:2 + nw]) / INCH  # (n, N) tire deflection, in
    off = jax.nn.sigmoid(-tire / width_in)
    return jnp.sum(jnp.where(traj.valid[:, None], off, 0.0), axis=0) * traj.dt
