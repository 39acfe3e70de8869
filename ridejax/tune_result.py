"""What a tuning returns (:class:`TuneHistory`, :class:`TuneResult`) and its progress.

Shared by the drivers: projected optax (:func:`ridejax.tune.tune_optax`), IPOPT
(:func:`ridejax.tune_ipopt.tune_ipopt`) and :mod:`ridejax.speed_tune`.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import NamedTuple

import numpy as np

from .bounds import Bounds
from .design import DesignSpace
from .runset import SPEED_OBJECTIVES
from .vehicle import Vehicle

# -- the result -------------------------------------------------------------------------


class TuneHistory(NamedTuple):
    """One row per iterate (the initial design is row 0, the final the last).

    Attributes:
        objective: ``(K + 1,)`` objective, its unit (W for absorbed power; for
            ``"speed_6w"`` minus the mean 6 W speed, mph, since it is minimised).
        grad_norm: ``(K + 1,)`` norm of the gradient in typical-change units (objective
            unit per typical change of every variable; see
            :meth:`~ridejax.design.DesignSpace.typical_change`).
        params: ``(K + 1, n)`` design vectors, the space's units.
        wall_s: ``(K + 1,)`` seconds since the start.
    """

    objective: np.ndarray
    grad_norm: np.ndarray
    params: np.ndarray
    wall_s: np.ndarray


@dataclasses.dataclass
class TuneResult:
    """What :func:`tune` returns.

    Attributes:
        vehicle: the tuned vehicle (the last iterate).
        initial: the initial vehicle.
        space: the design variables.
        bounds: the bounds (every iterate satisfies them).
        history: the :class:`TuneHistory`.
        objective: the objective's name, and ``unit``.
        method: ``"optax"`` or ``"ipopt"``.
        message: a one-line summary (IPOPT's return status for ``"ipopt"``).
        objective_info: which objective was used, in words (``name``, ``unit``,
            ``description``; for ``"smooth_peak"`` its ``temperature_g``; for
            ``"smooth_peak_1pct"`` the per-run ``temperatures_g``, in the runs' order,
            and the ``excess``).
    """

    vehicle: Vehicle
    initial: Vehicle
    space: DesignSpace
    bounds: Bounds
    history: TuneHistory
    objective: str
    unit: str
    method: str
    message: str = ""
    objective_info: dict = dataclasses.field(default_factory=dict)

    def changes(self) -> list[dict]:
        """``[{name, unit, before, after}]`` for every design variable (eager)."""
        p0 = np.asarray(self.space.vector(self.initial))
        p1 = np.asarray(self.space.vector(self.vehicle))
        return [{"name": v.name, "unit": v.unit, "before": float(a), "after": float(b)}
                for v, a, b in zip(self.space.variables, p0, p1, strict=True)]


# -- progress -----------------------------------------------------------------------------


class Progress:
    """One progress line per step of a design driver (``tune``, ``pareto_front``): tqdm
    (a dependency) when it imports, else a counter on stderr (``\\r`` updates)."""

    def __init__(self, total: int, enabled: bool, desc: str = "tune", unit: str = "step"):
        self.total, self.enabled, self.desc, self.unit, self.k = total, enabled, desc, unit, 0
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm  # optional

                self.bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self, text: str = ""):
        if not self.enabled:
            return
        self.k += 1
        if self.bar is not None:
            if text:
                self.bar.set_postfix_str(text)
            self.bar.update(1)
        else:
            sys.stderr.write(f"\r{self.desc}: {self.unit} {self.k}/{self.total}  {text}   ")
            sys.stderr.flush()

    def close(self):
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
        else:
            sys.stderr.write("\n")
            sys.stderr.flush()

def summary(head: str, name: str, unit: str, f0: float, f1: float) -> str:
    if name == "speed_6w":  # the objective is minus the speed
        f0, f1, name = -f0, -f1, "mean 6 W speed"
    elif name in SPEED_OBJECTIVES:  # ridejax.speed_tune: minus a 6 W speed statistic
        f0, f1, name = -f0, -f1, SPEED_OBJECTIVES[name]
    change = f" ({100.0 * (f1 / f0 - 1.0):+.2f} %)" if f0 else ""
    return f"{head}: {name} {f0:.6g} -> {f1:.6g} {unit}{change}"
