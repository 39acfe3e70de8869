"""Sensitivity report: how each design variable moves each figure of one run.

:func:`sensitivities` ranks the variables of a :class:`~ridejax.design.DesignSpace` by
their effect (:data:`RANKING_RULE`) on absorbed power, peak and RMS g of one
(terrain, speed) run, with the variables a physical rule holds fixed listed as such.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import objectives
from .design import DesignSpace, check_vehicle
from .dynamics import DEFAULT_SMOOTHING, Smoothing
from .errors import InputError
from .integrate import DEFAULT_DT, make_road, simulate, steps_for
from .terrain import Terrain
from .units import MPH
from .vehicle import Vehicle

# -- sensitivity report --------------------------------------------------------------------

RANKING_RULE = (
    "ranked by |d(absorbed power)/d(parameter)| x a typical change of the parameter: "
    "1 in for a spring breakpoint's deflection, 1 in/s for a damper breakpoint's rate "
    "(at most half the gap to the next knot), 10 % of the curve's largest |force| for a "
    "breakpoint's force, 10 % of the curve's largest |slope| for an initial or final slope"
)
"""How :func:`sensitivities` ranks (see :meth:`DesignSpace.typical_change`)."""

_HELD_REASON = {
    "damper": "a damper exerts no force at zero rate (validation pins f(0) = 0)",
    "tire_damper": "a tire damper exerts no force at zero rate (validation pins f(0) = 0)",
    "tire_spring": "a tire exerts no force at zero deflection (validation pins f(0) = 0)",
}


def _peak_summary(info: objectives.PeakInfo, smooth: float, temperature: float,
                  rule: str) -> dict:
    out = info.to_json()
    out.update(smooth_peak_g=smooth, temperature_g=temperature, temperature_rule=rule,
               smooth_excess=(smooth - info.peak_g) / info.peak_g if info.peak_g else 0.0)
    return out


def sensitivities(
    vehicle: Vehicle,
    terrain: Terrain,
    speed_mph: float,
    *,
    space: DesignSpace | None = None,
    smoothing: Smoothing = DEFAULT_SMOOTHING,
    temperature_g: float | None = None,
    excess: float = objectives.DEFAULT_PEAK_EXCESS,
    tie_tolerance: float = objectives.DEFAULT_TIE_TOLERANCE,
    dt: float = DEFAULT_DT,
) -> dict:
    """Derivatives of absorbed power, of the true peak g and of its smooth surrogate,
    raw and after the 30 Hz low-pass, for one run (eager).

    One forward run finds the peak samples (:func:`ridejax.objectives.peak_info`) and,
    unless ``temperature_g`` is given, the smooth peaks' temperatures (chosen from the
    signal: smooth peak within ``excess`` of the true peak,
    :func:`ridejax.objectives.peak_temperature_g`); then one reverse-mode Jacobian
    (``jax.jacrev``: the cotangents batched in one pass) through the checkpointed run,
    on the smoothed model (exact curves have no derivative at their kinks), gives every
    derivative.

    * ``d_peak_g``: the derivative of the true peak of the sampled signal, i.e. of
      ``|a_k|`` at its argmax sample (exact where that sample is unique; one-sided
      where another local peak is about as high: see ``peak["near_tie"]`` and each
      row's ``peak_may_jump``);
    * ``d_smooth_peak_g``: of the log-sum-exp surrogate at ``peak["temperature_g"]``;
    * ``d_peak_g_30hz``, ``d_smooth_peak_g_30hz``: the same after the 30 Hz low-pass.

    ``peak_may_jump`` (per row): linearised, one typical change of that parameter closes
    the gap between the peak and its competitor (``|d(peak - competitor)/dp| x typical
    change >= peak - competitor``), so the peak may move to the other sample and the
    derivative is not the one that a change that large sees.

    Args:
        vehicle: the vehicle.
        terrain: the raw terrain.
        speed_mph: speed, mph.
        space: the variables (default: every spring and damper breakpoint's deflection
            or rate and force, and the initial and final slopes, less what validation
            pins: each damper's knot at zero rate).
        smoothing, dt: model settings.
        temperature_g: a fixed temperature for both smooth peaks, g (default: chosen
            from the signal).
        excess: the smooth peaks' allowed excess over the true peaks, a fraction.
        tie_tolerance: relative gap of a near tie (:func:`ridejax.objectives.peak_info`).

    Returns:
        A dict: ``absorbed_power_w``, ``peak_g``, ``smooth_peak_g``, ``temperature_g``
        (raw peak), ``peak`` and ``peak_30hz`` (:class:`~ridejax.objectives.PeakInfo`
        fields plus ``smooth_peak_g``, ``temperature_g``, ``temperature_rule``,
        ``smooth_excess``), ``smoothing``, ``ranking`` (the rule), ``held`` (variables
        left out and why) and ``rows``: one dict per variable (``name``, ``wheel``
        1-based, ``curve``, ``part``, ``breakpoint`` 1-based or None, ``value``,
        ``unit``, ``d_absorbed_power_w`` W per unit, ``d_peak_g``, ``d_smooth_peak_g``,
        ``d_peak_g_30hz``, ``d_smooth_peak_g_30hz`` g per unit, ``typical_change``,
        ``direction`` (``"both"``, ``"increase"``, ``"decrease"``: which ways a
        typical change stays valid), ``effect_w``, ``effect_g`` (true peak),
        ``effect_g_30hz``, ``peak_may_jump``, ``peak_30hz_may_jump``, ``rank`` (1 =
        largest effect on absorbed power)), in the space's order.
    """
    speed_mph = float(speed_mph)
    if not (math.isfinite(speed_mph) and speed_mph > 0):
        raise InputError("a positive speed (mph)", field="speed", value=speed_mph)
    if temperature_g is not None and not temperature_g > 0:
        raise InputError("a positive temperature (g)", field="temperature", value=temperature_g)
    if not 0 < excess < 1:
        raise InputError("an excess between 0 and 1 (a fraction of the peak)",
                         field="excess", value=excess)
    check_vehicle(vehicle, "vehicle")  # derivatives of a run the model cannot make mean nothing
    if space is None:
        space = DesignSpace.of(vehicle, vary=("spring", "damper"))
    held = _held(vehicle, space)
    road = make_road(vehicle, terrain)
    speed = speed_mph * MPH
    n = steps_for(vehicle, road, speed, dt)
    lp = objectives.LOWPASS_HZ

    def run(p):
        return simulate(space.apply(vehicle, p), road, speed, dt=dt, n_steps=n,
                        smoothing=smoothing)

    p0 = space.vector(vehicle)
    tr0 = jax.jit(run)(p0)
    info = objectives.peak_info(tr0, tolerance=tie_tolerance)
    info30 = objectives.peak_info(tr0, lowpass_hz=lp, tolerance=tie_tolerance)
    if temperature_g is None:
        t_raw = objectives.peak_temperature_g(tr0, excess)
        t_30 = objectives.peak_temperature_g(tr0, excess, lowpass_hz=lp)
        rule = (f"chosen from the signal: the smooth peak within {100 * excess:g} % of "
                "the true peak")
    else:
        t_raw = t_30 = float(temperature_g)
        rule = "fixed"
    r_raw = -1 if info.runner_up_index is None else info.runner_up_index
    r_30 = -1 if info30.runner_up_index is None else info30.runner_up_index

    def figures(p, temps, runner):
        tr = run(p)
        a, a30 = objectives.driver_g(tr), objectives.driver_g(tr, lp)
        return jnp.stack([
            objectives.absorbed_power_w(tr),
            objectives.peak_g(tr),
            objectives.smooth_peak_g(tr, temps[0]),
            objectives.peak_g_30hz(tr),
            objectives.smooth_peak_g_30hz(tr, temps[1]),
            jnp.where(runner[0] >= 0, jnp.abs(a[runner[0]]), 0.0),
            jnp.where(runner[1] >= 0, jnp.abs(a30[runner[1]]), 0.0),
        ])

    @jax.jit
    def value_and_jacobian(p, temps, runner):
        # One compiled reverse pass, its seven cotangents batched (jacrev's vmap of the
        # vjp), and the values from the same forward pass.
        y, pull = jax.vjp(lambda q: figures(q, temps, runner), p)
        return y, jax.vmap(pull)(jnp.eye(y.size, dtype=y.dtype))[0]

    vals, jac = value_and_jacobian(p0, jnp.asarray([t_raw, t_30]),
                                   jnp.asarray([r_raw, r_30]))
    vals, jac = np.asarray(vals), np.asarray(jac)
    typ = space.typical_change(vehicle)
    dirs = space.directions(vehicle)
    effect_w = jac[0] * typ
    order = np.argsort(-np.abs(effect_w), kind="stable")
    rank = np.empty(space.size, int)
    rank[order] = np.arange(1, space.size + 1)
    gap = vals[1] - vals[5] if r_raw >= 0 else np.inf
    gap30 = vals[3] - vals[6] if r_30 >= 0 else np.inf
    rows = []
    for j, v in enumerate(space.variables):
        rows.append({
            "name": v.name, "wheel": None if v.wheel is None else v.wheel + 1,
            "curve": v.curve, "part": v.part,
            "breakpoint": None if v.index is None or v.part not in ("x", "y") else v.index + 1,
            "value": float(p0[j]), "unit": v.unit,
            "d_absorbed_power_w": float(jac[0, j]), "d_peak_g": float(jac[1, j]),
            "d_smooth_peak_g": float(jac[2, j]), "d_peak_g_30hz": float(jac[3, j]),
            "d_smooth_peak_g_30hz": float(jac[4, j]),
            "typical_change": float(typ[j]), "direction": dirs[j],
            "effect_w": float(effect_w[j]), "effect_g": float(jac[1, j] * typ[j]),
            "effect_g_30hz": float(jac[3, j] * typ[j]),
            "peak_may_jump": bool(abs(jac[1, j] - jac[5, j]) * typ[j] >= gap),
            "peak_30hz_may_jump": bool(abs(jac[3, j] - jac[6, j]) * typ[j] >= gap30),
            "rank": int(rank[j]),
        })
    peak = _peak_summary(info, float(vals[2]), t_raw, rule)
    peak30 = _peak_summary(info30, float(vals[4]), t_30, rule)
    return {
        "absorbed_power_w": float(vals[0]), "peak_g": float(vals[1]),
        "smooth_peak_g": float(vals[2]), "temperature_g": float(t_raw),
        "peak_g_30hz": float(vals[3]), "smooth_peak_g_30hz": float(vals[4]),
        "peak": peak, "peak_30hz": peak30,
        "smoothing": dataclasses.asdict(smoothing), "ranking": RANKING_RULE,
        "held": held, "rows": rows,
    }


def _held(vehicle: Vehicle, space: DesignSpace) -> list[dict]:
    """The curve elements of the space's curves that it leaves out, with the reason."""
    curves = {(v.wheel, v.curve) for v in space.variables if v.curve is not None}
    kinds = sorted({c for _, c in curves})
    if not kinds:
        return []
    every = DesignSpace.of(vehicle, vary=kinds, fix_origin=())
    mine = set(space.names)
    out = []
    for v in every.variables:
        if (v.wheel, v.curve) in curves and v.name not in mine:
            reason = _HELD_REASON.get(v.curve, "not a design variable of this space")
            out.append({"name": v.name, "unit": v.unit, "reason": reason,
                        "value": float(np.asarray(every.vector(vehicle))[
                            every.names.index(v.name)])})
    return out
