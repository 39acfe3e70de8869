"""Ride metrics accumulated inside the time loop: a run without its time histories.

A sweep needs five numbers per run, not the run's 20 000 samples.
:func:`simulate_metrics` integrates exactly as :func:`ridejax.integrate.simulate` does
(the same step) and feeds each sample of the driver's vertical acceleration, as it is
made, to running accumulators: the absorbed-power filter (first-order-hold
discretisation of H(s), :func:`ridejax.metrics.absorbed_power_w`), the 30 Hz 4-pole
Butterworth (:func:`ridejax.metrics.lowpass`), the running peaks and the sum of
squares.  The accumulators call the very per-sample functions that the offline metrics
scan over, so the results equal ``sweep.ride_metrics(simulate(...))`` up to the order
of the final sums (float64: ~1e-13 relative; the tests check 1e-11).

Why: under ``vmap`` over a batch, storing the driver signal (one sample per run and
step) and then scanning three filters over it costs a store, three extra loops and
their loads; in the loop, the metrics are ~70 flops on the step's ~1 000
(``studies/benchmarks.md``).  The carry holds no per-step array, so memory is O(B)
whatever the run length, and the run's sanity check covers every degree of freedom
(as ``save="all"`` does), not just the driver's signal.

Differentiable (``jax.grad`` through the scan, with ``checkpoint=True``): the gradient
of absorbed power needs no stored signal either.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._aot import kept
from .dynamics import EXACT, Smoothing, wheel_arrays
from .equilibrium import solve_static
from .filters import foh_constants, foh_output, foh_step, sos_sections, sos_step
from .integrate import (
    DEFAULT_DT,
    VALID_TOL_S,
    Road,
    bucketed_road,
    is_concrete,
    make_road,
    setup_run,
    steps_for,
)
from .metrics import ABSORBED_POWER_DEN, ABSORBED_POWER_NUM
from .terrain import Terrain
from .units import G
from .validate import OK, sample_code
from .vehicle import Vehicle, physics_only

__all__ = ["simulate_metrics", "RideAccumulator"]

_LOWPASS_ORDER = 4


class _Accumulators(NamedTuple):
    power_state: tuple  # absorbed-power filter state
    u_prev: Array  # previous (masked) driver sample, ft/s^2
    lowpass_state: tuple  # ((s0, s1),) per second-order section
    peak: Array  # max |a|, ft/s^2
    peak_lowpass: Array
    sum_sq: Array  # sum of a^2, (ft/s^2)^2
    sum_power: Array  # sum of the power filter's squared output, W
    count: Array  # valid samples
    first_bad: Array  # index of the first bad sample, -1 while none
    reason: Array  # its reason code (ridejax.validate)


jax.export.register_namedtuple_serialization(_Accumulators,
                                             serialized_name="ridejax.RideAccumulators")


class RideAccumulator(NamedTuple):
    """The per-sample metric updates of one run, as a pair of pure functions' constants.

    Shared by :func:`simulate_metrics` and the stored-signal run behind
    :func:`ridejax.run.ride`, so that both give the same numbers from the same updates.
    ``update(acc, k, sample)`` folds sample ``k`` (the step's ``(q, v, a, driver, road)``)
    into the accumulators; ``finish(acc)`` gives the metrics.
    """

    power: tuple
    sections: tuple
    dt: float
    t_end: Array
    length_of_run: Array

    @classmethod
    def of(cls, run, dt: float, lowpass_hz: float = 30.0) -> RideAccumulator:
        power = foh_constants(((ABSORBED_POWER_NUM, ABSORBED_POWER_DEN),), dt)
        sections = sos_sections(_LOWPASS_ORDER, float(lowpass_hz), dt)
        return cls(power, sections, float(dt), run.length_of_run + VALID_TOL_S,
                   run.length_of_run)

    def init(self) -> _Accumulators:
        zero = jnp.zeros(())
        return _Accumulators(
            power_state=tuple(zero for _ in self.power[0]),
            u_prev=zero,
            lowpass_state=tuple((zero, zero) for _ in self.sections),
            peak=zero,
            peak_lowpass=zero,
            sum_sq=zero,
            sum_power=zero,
            count=zero,
            first_bad=jnp.asarray(-1, dtype=jnp.result_type(int)),
            reason=jnp.asarray(OK, dtype=jnp.result_type(int)),
        )

    def update(self, acc: _Accumulators, k, sample) -> _Accumulators:
        q, v, a, driver, r = sample
        valid = k * self.dt <= self.t_end
        # Masked as the offline metrics mask their input (padding only after the run).
        u = jnp.where(valid, driver, 0.0)
        first = k == 0
        x = foh_step(self.power, acc.power_state, acc.u_prev, u)
        x = tuple(jnp.where(first, 0.0, xi) for xi in x)  # the filter starts from rest
        y = foh_output(self.power, x, u)
        lp_state, y_lp = sos_step(self.sections, acc.lowpass_state, u)
        code = jnp.where(valid, sample_code(jnp.stack(q), jnp.stack(v), jnp.stack(a),
                                            r.height, driver), OK)
        new_bad = (acc.first_bad < 0) & (code != OK)
        return _Accumulators(
            power_state=x,
            u_prev=u,
            lowpass_state=lp_state,
            peak=jnp.maximum(acc.peak, jnp.where(valid, jnp.abs(u), 0.0)),
            peak_lowpass=jnp.maximum(acc.peak_lowpass, jnp.where(valid, jnp.abs(y_lp), 0.0)),
            sum_sq=acc.sum_sq + jnp.where(valid, u * u, 0.0),
            sum_power=acc.sum_power + jnp.where(valid, y * y, 0.0),
            count=acc.count + valid.astype(acc.count.dtype),
            first_bad=jnp.where(new_bad, k, acc.first_bad),
            reason=jnp.where(new_bad, code, acc.reason),
        )

    def finish(self, acc: _Accumulators) -> dict:
        bad = acc.first_bad >= 0
        return {
            "absorbed_power_w": acc.sum_power / acc.count,
            "peak_g": acc.peak / G,
            "peak_g_30hz": acc.peak_lowpass / G,
            "rms_g": jnp.sqrt(acc.sum_sq / acc.count) / G,
            "length_of_run_s": self.length_of_run,
            "run_ok": (~bad).astype(float),
            "first_bad_time_s": jnp.where(bad, acc.first_bad * self.dt, jnp.inf),
        }


def simulate_metrics(
    vehicle: Vehicle,
    road: Road | Terrain,
    speed,
    *,
    dt: float = DEFAULT_DT,
    n_steps=None,
    smoothing: Smoothing = EXACT,
    checkpoint: bool = False,
    lowpass_hz: float = 30.0,
) -> dict:
    """One run's ride metrics, accumulated in the time loop.  Pure; jit/vmap/grad compose.

    Args:
        vehicle, road, speed (ft/s), dt (s, static), smoothing: as
            :func:`ridejax.integrate.simulate`.
        n_steps: steps to take: None (just enough for this run, needs concrete values),
            a Python int (static: a ``scan``, reverse-differentiable), or an integer
            array (a runtime value: a ``while`` loop whose trip count is data, so one
            compiled kernel serves every run length; forward mode and values only, as
            JAX has no reverse mode through a loop of unknown length).  Steps past the
            run's own length are masked, so any ``n_steps`` that covers the run gives
            the same metrics.  Under ``vmap`` give a runtime ``n_steps`` unbatched
            (``in_axes=None``): a batched trip count makes every run take the longest.
        checkpoint: rematerialise each step in reverse mode (set it when
            differentiating: memory then stays O(1) per step beyond the carry).
        lowpass_hz: cutoff of the low-pass applied before ``peak_g_30hz``, Hz (static).

    Returns:
        ``{name: scalar}`` with :data:`ridejax.sweep.METRICS` (``absorbed_power_w`` W,
        ``peak_g`` g, ``peak_g_30hz`` g, ``rms_g`` g, ``length_of_run_s`` s) and the
        run's status: ``run_ok`` (1.0 / 0.0) and ``first_bad_time_s`` (s, inf when ok),
        checked on every degree of freedom as :func:`ridejax.validate.run_status` does.
    """
    dt = float(dt)
    if is_concrete((vehicle, road, speed, n_steps)):
        # An eager call: one compiled kernel per vehicle structure and table size, the
        # step count a runtime value (a second call at another speed compiles nothing).
        if isinstance(road, Terrain):
            road = make_road(vehicle, road)
        n = steps_for(vehicle, road, speed, dt) if n_steps is None else int(n_steps)
        veh = physics_only(vehicle)
        # The wheels stacked on the host and passed as data (as ridejax.run's blocks
        # take them): the program has no per-wheel operation, so it does not grow with
        # the wheel count (issue 12).
        return _eager(veh, bucketed_road(road), jnp.asarray(speed, dtype=float),
                      jnp.asarray(n, jnp.int32), dt, smoothing, float(lowpass_hz),
                      solve_static(veh, smoothing), wheel_arrays(veh))
    return metrics_run(vehicle, road, speed, dt, n_steps, smoothing, checkpoint, lowpass_hz)


def metrics_run(vehicle, road, speed, dt, n_steps, smoothing, checkpoint=False,
                lowpass_hz=30.0, static=None, layout="per_dof", arrays=None) -> dict:
    """:func:`simulate_metrics` under a trace, with the static solve's ``(q, residual)``
    given as data when the caller has it (:func:`ridejax.equilibrium.solve_static`: the
    compiled kernel then holds no static search; no gradient flows through it).  For the
    package's eager kernels and sweeps (``layout`` and ``arrays``, the vehicle's
    :func:`~ridejax.dynamics.wheel_arrays` made on the host, as in
    :func:`ridejax.integrate.setup_run`)."""
    dynamic = n_steps is not None and not isinstance(n_steps, int | np.integer)
    run = setup_run(vehicle, road, speed, dt, smoothing, None if dynamic else n_steps,
                    size=not dynamic, static=static, layout=layout, arrays=arrays)
    meter = RideAccumulator.of(run, dt, lowpass_hz)

    def body(k, carry):
        sim, acc = carry
        sim, sample = run.step(sim, k)
        return sim, meter.update(acc, k, sample)

    init = (run.carry, meter.init())
    if dynamic:
        _, acc = jax.lax.fori_loop(0, jnp.asarray(n_steps, jnp.int32), body,
                                   _varying_like(init, speed))
    else:
        step = jax.checkpoint(body) if checkpoint else body
        (_, acc), _ = jax.lax.scan(lambda c, k: (step(k, c), None), init,
                                   jnp.arange(run.n_steps))
    return meter.finish(acc)


def _varying_like(tree, x):
    """``tree``, every leaf made to depend on ``x`` (the same values, bit for bit).

    Under ``vmap`` (the batched kernels) a ``while`` loop's body is batched once per pass
    until the set of batched carry entries stops growing: the zeros a run starts from
    (velocities, filter states) are batched only after the first step, which costs a
    second pass over the body's ~1 000 operations (0.13 s of the kernel's 0.6 s trace).
    A carry that depends on the run's speed from the start settles in one pass.
    """
    same = jnp.asarray(x) == jnp.asarray(x)  # True, and batched when x is
    return jax.tree.map(lambda a: jnp.where(same, a, a), tree)


@kept
def _eager(vehicle, road, speed, n_steps, dt, smoothing, lowpass_hz, static, arrays):
    """The eager :func:`simulate_metrics`: ``n_steps`` a runtime value, ``static`` the
    shared static solve's ``(q, residual)`` and ``arrays`` the vehicle's wheels stacked
    on the host (:func:`~ridejax.dynamics.wheel_arrays`), all data: one program per
    vehicle structure and table size, with no per-wheel operation."""
    return metrics_run(vehicle, road, speed, dt, n_steps, smoothing, False, lowpass_hz,
                       static, layout="wheel_arrays", arrays=arrays)
