"""After a run: did it diverge, which run of a batch, when, and in what quantity.

:func:`run_status` is pure JAX and vmaps over a batch of trajectories (a non-finite
value, an acceleration beyond ``MAX_ACCEL_G``, a displacement beyond
``MAX_DISPLACEMENT_FT``, a pitch past 90 degrees); :func:`check_run` raises
:class:`~ridejax.errors.SimulationError` naming the first bad sample; :func:`failures`
lists the runs of a batch that failed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .errors import SimulationError
from .integrate import Trajectory
from .units import G

__all__ = [
    "OK",
    "NONFINITE",
    "ACCELERATION",
    "DISPLACEMENT",
    "ANGLE",
    "MAX_ACCEL_G",
    "MAX_DISPLACEMENT_FT",
    "RunStatus",
    "sample_code",
    "run_status",
    "describe_failure",
    "check_run",
    "failures",
]

MAX_ACCEL_G = 1000.0
"""A run whose hull, wheel or driver acceleration exceeds this (g) has diverged."""

MAX_DISPLACEMENT_FT = 100.0
"""A run whose hull or wheel moves this far (ft) from the ground under it has diverged."""

_Flag = Bool[Array, ""]
_Index = Int[Array, ""]
_Time = Float[Array, ""]

_ANGLE_LIMIT = 0.5 * math.pi  # a pitch-plane model past 90 degrees means nothing


# -- after the run ---------------------------------------------------------------------

OK, NONFINITE, ACCELERATION, DISPLACEMENT, ANGLE = range(5)
_REASONS = {
    NONFINITE: "a non-finite value",
    ACCELERATION: f"an acceleration beyond {MAX_ACCEL_G:g} g",
    DISPLACEMENT: f"a displacement beyond {MAX_DISPLACEMENT_FT:g} ft from the ground",
    ANGLE: "a pitch angle beyond 90 degrees",
}


class RunStatus(NamedTuple):
    """Whether a run stayed sane, and where it first did not (vmap adds a batch axis).

    Attributes:
        ok: True when every valid sample is finite and within the limits.
        first_bad_index: index of the first bad valid sample, -1 when ok.
        first_bad_time_s: its time, s; ``inf`` when ok.
        reason: 0 ok, 1 non-finite, 2 acceleration beyond :data:`MAX_ACCEL_G`,
            3 displacement beyond :data:`MAX_DISPLACEMENT_FT`, 4 pitch beyond 90 deg.
    """

    ok: _Flag
    first_bad_index: _Index
    first_bad_time_s: _Time
    reason: _Index


def _bad_samples(traj: Trajectory):
    """Per-sample reason code (0 = fine), ``(n,)``, for the checks of :class:`RunStatus`.

    A lean trajectory (``simulate(..., save="driver")``) has only the driver's
    acceleration: it is checked for finiteness and :data:`MAX_ACCEL_G`.
    """
    drv = traj.driver_accel
    if traj.q is None:
        code = jnp.where(~jnp.isfinite(drv), NONFINITE,
                         jnp.where(jnp.abs(drv) > MAX_ACCEL_G * G, ACCELERATION, OK))
        return jnp.where(traj.valid, code, OK)
    code = jax.vmap(sample_code)(traj.q, traj.v, traj.a, traj.road, drv)
    return jnp.where(traj.valid, code, OK)


def sample_code(q, v, a, road, driver):
    """The reason code of one sample (0 = fine): ``q, v, a`` ``(ndof,)``, ``road`` ``(N,)``.

    Shared by the offline check and the in-loop one (:mod:`ridejax.streaming`).
    """
    nw = road.shape[-1]
    heights = jnp.concatenate([q[:1], q[2 : 2 + nw]])
    ground = jnp.concatenate([jnp.mean(road, keepdims=True), road])
    angles = jnp.concatenate([q[1:2], q[2 + nw :]])
    lin_acc = jnp.concatenate([a[:1], a[2 : 2 + nw], jnp.reshape(driver, (1,))])
    finite = (jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(v)) & jnp.all(jnp.isfinite(a))
              & jnp.isfinite(driver))
    acc_bad = jnp.any(jnp.abs(lin_acc) > MAX_ACCEL_G * G)
    disp_bad = jnp.any(jnp.abs(heights - ground) > MAX_DISPLACEMENT_FT)
    ang_bad = jnp.any(jnp.abs(angles) > _ANGLE_LIMIT)
    return jnp.where(~finite, NONFINITE,
                     jnp.where(acc_bad, ACCELERATION,
                               jnp.where(disp_bad, DISPLACEMENT,
                                         jnp.where(ang_bad, ANGLE, OK))))


def run_status(traj: Trajectory) -> RunStatus:
    """The :class:`RunStatus` of one trajectory.  Pure: jit and vmap compose.

    Only valid samples count (a padded batch's tail is ignored).  For a batch,
    ``jax.vmap(run_status)(trajectories)`` (or ``eqx.filter_vmap``) gives one status
    per run; :func:`failures` lists the bad ones.
    """
    code = _bad_samples(traj)
    bad = code != OK
    any_bad = jnp.any(bad)
    i = jnp.argmax(bad)
    return RunStatus(
        ok=~any_bad,
        first_bad_index=jnp.where(any_bad, i, -1),
        first_bad_time_s=jnp.where(any_bad, traj.ts[i], jnp.inf),
        reason=jnp.where(any_bad, code[i], OK),
    )


def _quantity(traj: Trajectory, i: int, reason: int) -> tuple[str, float]:
    """Name and value of the first quantity that made sample ``i`` bad (eager)."""
    drv = float(np.asarray(traj.driver_accel[i]))
    if traj.q is None:
        return ("driver vertical acceleration" + (" (g)" if reason == ACCELERATION else ""),
                drv / G if reason == ACCELERATION else drv)
    q, a = np.asarray(traj.q[i]), np.asarray(traj.a[i])
    v = np.asarray(traj.v[i])
    road = np.asarray(traj.road[i])
    nw = road.size
    nd = q.size
    names = ["CG height", "body pitch"] + [f"wheel {k + 1} height" for k in range(nw)]
    names += [f"tandem {k + 1} pitch" for k in range(nd - 2 - nw)]
    if reason == NONFINITE:
        for label, arr in (("position", q), ("velocity", v), ("acceleration", a)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                return f"{names[bad[0]]} {label}".replace("height ", ""), float(arr[bad[0]])
        return "driver acceleration", drv
    if reason == ACCELERATION:
        idx = [0] + list(range(2, 2 + nw))
        vals = [(names[j].replace(" height", "") + " vertical acceleration", a[j] / G)
                for j in idx] + [("driver vertical acceleration", drv / G)]
        label, val = max(vals, key=lambda t: abs(t[1]))
        return label + " (g)", float(val)
    if reason == DISPLACEMENT:
        rel = [("CG height above the ground", q[0] - road.mean())]
        rel += [(f"wheel {k + 1} height above the ground", q[2 + k] - road[k])
                for k in range(nw)]
        label, val = max(rel, key=lambda t: abs(t[1]))
        return label + " (ft)", float(val)
    ang = [(names[1], q[1])] + [(names[j], q[j]) for j in range(2 + nw, nd)]
    label, val = max(ang, key=lambda t: abs(t[1]))
    return label + " (rad)", float(val)


def describe_failure(traj: Trajectory, status: RunStatus, *, run: int | None = None,
                     label: str | None = None) -> str:
    """One line saying which run went bad, when, and what (unbatched traj and status)."""
    i, t = int(status.first_bad_index), float(status.first_bad_time_s)
    reason = int(status.reason)
    quantity, value = _quantity(traj, i, reason)
    who = "the run" if run is None else f"run {run}"
    if label:
        who += f" ({label})"
    return (f"{who} diverged at t = {t:.4g} s (sample {i}): {_REASONS[reason]}, "
            f"{quantity} = {value:.4g}; its metrics would be meaningless (dt = {traj.dt:g} s: "
            "try a smaller step, or check the vehicle and terrain)")


def check_run(traj: Trajectory, *, run: int | None = None, label: str | None = None,
              status: RunStatus | None = None) -> RunStatus:
    """The status of one (unbatched) trajectory; raise if it diverged.

    Raises:
        SimulationError: naming the run, the time, the quantity and its value.
    """
    status = run_status(traj) if status is None else status
    if not bool(status.ok):
        i = int(status.first_bad_index)
        quantity, value = _quantity(traj, i, int(status.reason))
        raise SimulationError(describe_failure(traj, status, run=run, label=label), run=run,
                              time_s=float(status.first_bad_time_s), quantity=quantity,
                              value=value)
    return status


def failures(status: RunStatus, labels=None) -> list[tuple[int, float, str]]:
    """The bad runs of a batched status: ``[(run index, time s, reason text), ...]``.

    Args:
        status: a :class:`RunStatus` with a leading batch axis (from ``vmap``); any
            number of batch axes, flattened in C order.
        labels: optional per-run labels (same flattened order) used in the reason text.
    """
    ok = np.asarray(status.ok).ravel()
    times = np.asarray(status.first_bad_time_s).ravel()
    reasons = np.asarray(status.reason).ravel()
    out = []
    for k in np.flatnonzero(~ok):
        text = _REASONS.get(int(reasons[k]), "an unknown fault")
        if labels is not None:
            text = f"{labels[k]}: {text}"
        out.append((int(k), float(times[k]), text))
    return out
