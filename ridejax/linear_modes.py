"""The vehicle linearised at its static state, and its fastest and unstable modes.

:func:`linearised` differentiates the equations of motion at the static state twice: on
the curve segments the vehicle rests on, and with every curve replaced by its stiffest
segment (the jounce stops, dampers two-way).  :func:`fastest_of` names the fastest mode
of such a Jacobian (rate 1/s, the degree of freedom that dominates it by kinetic-energy
share, the largest RK4 step it allows) and :func:`unstable_mode` the fastest growing
one; :mod:`ridejax.validate` turns them into the time-step check and its messages.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._aot import kept
from .curves import PiecewiseLinear, host_slopes
from .dynamics import (
    EXACT,
    JaxOps,
    RoadInput,
    StaticReference,
    WheelArrays,
    host_cached,
    host_float,
    n_dof,
    suspension_deflections,
    vector_field,
    wheel_arrays,
)
from .units import G
from .vehicle import Damper, Vehicle, physics_only

__all__ = [
    "ModeInfo",
    "linearised",
    "precompile_linearised",
    "fastest_of",
    "unstable_mode",
]


# -- the linearised vehicle ------------------------------------------------------------


class ModeInfo(NamedTuple):
    """The fastest mode of the linearised vehicle in one linearisation.

    Attributes:
        rate: ``|lambda|`` of the largest eigenvalue, 1/s.
        freq_hz: ``rate / (2 pi)``, Hz (its natural frequency when lightly damped).
        dof: the degree of freedom that dominates it (``"wheel 1"``, ``"body pitch"``).
        case: ``"static"`` (the segments the vehicle rests on) or ``"stiffest"`` (the
            stiffest segment of every curve, sprocket in contact).
        field: the input field most likely responsible (``"MW(1)"``, ``"J"``, ...).
        dt_max: largest step with ``rate * dt <= STEP_MARGIN``, s (inf if none).
    """

    rate: float
    freq_hz: float
    dof: str
    case: str
    field: str
    dt_max: float


def _masses(vehicle: Vehicle) -> np.ndarray:
    """:func:`ridejax.dynamics.masses` in NumPy."""
    m = [host_float(vehicle.sprung_weight) / (2.0 * G), host_float(vehicle.pitch_inertia) / 2.0]
    m += [host_float(w.weight) / G for w in vehicle.wheels]
    m += [host_float(t.inertia) for t in vehicle.tandems]
    return np.asarray(m)


def _dof_names(vehicle: Vehicle) -> list[tuple[str, str]]:
    names = [("body heave", "WS"), ("body pitch", "J")]
    names += [(f"wheel {i + 1}", f"MW({i + 1})") for i in range(vehicle.n_wheels)]
    names += [(f"tandem {k + 1} beam", f"TNDJ({k + 1})") for k in range(len(vehicle.tandems))]
    return names


def _stiffest(vehicle: Vehicle) -> Vehicle:
    """Every curve replaced by a line at its steepest segment; dampers two-way.

    Eager, in NumPy (:func:`host_slopes`: the same slopes as ``segment_slopes``), so that
    its wheels go to :func:`_linearise` already stacked, as data.
    """

    def line(c: PiecewiseLinear) -> PiecewiseLinear:
        return PiecewiseLinear(np.zeros(1), np.zeros(1), np.max(np.abs(host_slopes(c))))

    wheels = tuple(
        dataclasses.replace(
            w, spring=line(w.spring), tire_spring=line(w.tire_spring),
            tire_damper=line(w.tire_damper),
            damper=None if w.damper is None else Damper(line(w.damper.curve), True))
        for w in vehicle.wheels
    )
    return dataclasses.replace(vehicle, wheels=wheels)


@kept(once=True, results=True)
def _linearise(vehicle: Vehicle, arrays: WheelArrays, stiff: WheelArrays, q0):
    """Deflections at the static state ``q0`` and the Jacobians of the vector field.

    The Jacobian ``d vector_field / d y`` at the static state (ground level at 0) is
    taken twice: with the vehicle's own curves (the segments it rests on) and with every
    curve replaced by its stiffest segment and the sprocket pressed 1e-3 ft into the
    ground, which bounds the fastest mode a run can reach (a wheel on its jounce stop).

    Args:
        vehicle: the vehicle (its wheels' own leaves are not read).
        arrays: its :func:`~ridejax.dynamics.wheel_arrays`; ``stiff``: those of
            :func:`_stiffest` of it.  Made on the host and passed as data, so the
            program is one set of array operations over the wheels, whatever their
            number (issue 12: compile time flat in the wheel count).
        q0: ``(ndof,)`` the static state, ft/rad.

    Returns:
        ``(deflection (N,) ft, jacobian (2 ndof, 2 ndof), stiffest jacobian)``.
    """
    ops = JaxOps(EXACT)
    nd, nw = n_dof(vehicle), vehicle.n_wheels
    zero = jnp.zeros(())
    sp, hi = vehicle.sprocket, vehicle.hitch
    ref = StaticReference(
        sprocket=(q0[0] + sp.x * jnp.sin(q0[1])) if sp is not None else zero,
        hitch=(q0[0] + hi.x * jnp.sin(q0[1])) if hi is not None else zero,
        ground=zero,
    )
    y0 = jnp.concatenate([q0, jnp.zeros(nd)])

    def jac(wheels, road):
        return jax.jacfwd(lambda y: vector_field(0.0, y, (vehicle, road, ref, ops, wheels)))(y0)

    level = RoadInput(jnp.zeros(nw), jnp.zeros(nw), zero)
    hit = RoadInput(jnp.zeros(nw), jnp.zeros(nw),
                    (sp.clearance + 1e-3) if sp is not None else zero)
    deflection, _ = suspension_deflections(q0, jnp.zeros(nd), vehicle, ops, arrays)
    return deflection, jac(arrays, level), jac(stiff, hit)


def _stiffest_arrays(vehicle: Vehicle) -> WheelArrays:
    """``wheel_arrays(_stiffest(vehicle))`` of a concrete vehicle, on the host.

    Kept for the last few vehicles, keyed by their values
    (:func:`ridejax.dynamics.host_cached`): building the stiffest curves costs ~5 ms
    a wheel in Python (module constructions, ~50 ms at 12 wheels a side), and every
    :func:`validate_vehicle` of the same vehicle asks for the same arrays."""
    return host_cached(_STIFF_ARRAYS, vehicle, lambda: wheel_arrays(_stiffest(vehicle)))


# The stiffest wheels last stacked (see _stiffest_arrays): NumPy arrays never written to.
_STIFF_ARRAYS: dict = {}


def linearised(vehicle: Vehicle, q0):
    """:func:`_linearise` of a concrete vehicle at its static state ``q0`` (eager): the
    wheels, its own and the stiffest, stacked here on the host and passed as data."""
    bare = physics_only(vehicle)
    return _linearise(bare, wheel_arrays(bare), _stiffest_arrays(bare),
                      jnp.asarray(q0, dtype=float))


def precompile_linearised(vehicle: Vehicle, lowered=None) -> bool:
    """Compile the program :func:`linearised` will run for ``vehicle`` without running it
    (the static state is data to it: a placeholder stands in), so that it compiles while
    the static state is solved (:func:`ridejax.validate.validate_vehicle` calls it beside
    the solve's compile on a second thread).  False where nothing was compiled (the
    cache folder unset); ``lowered`` as for ``kept(...).precompile``."""
    bare = physics_only(vehicle)
    q0 = jax.ShapeDtypeStruct((n_dof(bare),), np.float64)
    return _linearise.precompile(bare, wheel_arrays(bare), _stiffest_arrays(bare), q0,
                                 lowered=lowered)


def fastest_of(jac: np.ndarray, vehicle: Vehicle, case: str, margin: float) -> ModeInfo:
    lam, vec = np.linalg.eig(jac)
    k = int(np.argmax(np.abs(lam)))
    rate = float(np.abs(lam[k]))
    nd = jac.shape[0] // 2
    # Kinetic-energy share of each dof: unit-consistent across heights and angles.
    share = _masses(vehicle) * np.abs(vec[:nd, k]) ** 2
    dof, field = _dof_names(vehicle)[int(np.argmax(share))]
    dt_max = margin / rate if rate > 0 else math.inf
    return ModeInfo(rate, rate / (2 * math.pi), dof, case, field, dt_max)


def unstable_mode(jac: np.ndarray, vehicle: Vehicle):
    """The fastest growing mode of the static linearisation, or None."""
    lam, vec = np.linalg.eig(jac)
    top = float(np.max(np.abs(lam))) if lam.size else 0.0
    k = int(np.argmax(lam.real))
    if lam.real[k] <= 1e-6 * top + 1e-9:
        return None
    nd = jac.shape[0] // 2
    share = _masses(vehicle) * np.abs(vec[:nd, k]) ** 2
    return float(lam.real[k]), _dof_names(vehicle)[int(np.argmax(share))]
