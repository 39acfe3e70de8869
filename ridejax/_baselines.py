"""The baselines a user would otherwise write: the same equations in NumPy (private).

Used by :mod:`ridejax.bench` only.  Nothing here copies the physics: the equations of
motion are :func:`ridejax.dynamics.generalized_forces`, evaluated over a NumPy backend
(:class:`NumpyOps`) on a vehicle whose leaves were turned into plain numbers
(:func:`numpy_vehicle`), with the exact (kinked) curves evaluated from their knots by
segment selection.  The road input is :func:`ridejax.terrain.profile_at`'s arithmetic
in NumPy (:func:`profile_np`).  The right-hand side works on Python floats, the fastest
way to write a scalar ODE in Python (NumPy 0-d arrays made it ten times slower): the
baselines are what a careful user would write, not straw men.

Two integrators over that right-hand side:

* :func:`solve_ivp_run`: ``scipy.integrate.solve_ivp`` (RK45, ``rtol = 1e-6``, SciPy's
  default ``atol = 1e-6``), sampled at ``k dt`` by its dense output;
* :func:`rk4_run`: a plain fixed-step RK4 loop in Python/NumPy, the same scheme and step
  as :func:`ridejax.integrate.simulate`.

Both start from the same static equilibrium as :func:`~ridejax.integrate.simulate` and
return the driver's vertical acceleration at ``t_k = k dt`` (ft/s^2).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import types

import equinox as eqx
import numpy as np

from .dynamics import (
    RoadInput,
    StaticReference,
    generalized_forces,
    masses,
    n_dof,
)
from .equilibrium import solve_static
from .terrain import interpolate
from .integrate import LEAD_FT, Road, run_length
from .vehicle import Vehicle

__all__ = ["NumpyOps", "numpy_vehicle", "profile_np", "Baseline", "solve_ivp_run", "rk4_run"]


def _curve_np(c, u: float) -> float:
    """Exact piecewise-linear curve from its knots: the segment containing ``u``, its line."""
    x, y = c.x, c.y
    if c.n_segments == 1 or u < x[0]:
        return y[0] + c.slope_lo * (u - x[0])
    if u >= x[-1]:
        return y[-1] + c.slope_hi * (u - x[-1])
    j = bisect.bisect_right(x, u)  # x[j - 1] <= u < x[j]
    return y[j - 1] + (y[j] - y[j - 1]) / (x[j] - x[j - 1]) * (u - x[j - 1])


class NumpyOps:
    """Plain-Python/NumPy backend of :func:`ridejax.dynamics.generalized_forces`.

    Works on Python floats (one run: the fast way to write a scalar right-hand side in
    Python); exact curves (segment selection, no smoothing).
    """

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)

    @staticmethod
    def ramp(u, kind: str = "deflection"):
        return u if u > 0.0 else 0.0

    @staticmethod
    def step(u, kind: str = "deflection"):
        return 1.0 if u > 0.0 else 0.0

    @staticmethod
    def curve(c, u, kind: str):
        return _curve_np(c, u)

    @staticmethod
    def stack(xs):
        return np.array(xs)


class _Plain:
    """Plain-Python mirror of an equinox Module: its fields as instance attributes.

    Attribute access on an equinox Module goes through its ``__getattribute__`` (and a
    bound method is a new Module each time): fine under ``jit``, where it is paid once
    at trace time, but it was 80 % of an eager right-hand side.  Properties and methods
    of the mirrored class (``n_wheels``, ``tandem_of``) still work.
    """

    def __init__(self, module):
        self._cls = type(module)
        for f in dataclasses.fields(module):
            setattr(self, f.name, _plain(getattr(module, f.name)))

    def __getattr__(self, name):  # only for names that are not fields
        attr = getattr(self._cls, name)
        if isinstance(attr, property):
            return attr.fget(self)
        if callable(attr):
            return types.MethodType(attr, self)
        return attr


def _plain(value):
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _Plain(value)
    if eqx.is_array(value) or isinstance(value, np.ndarray):
        a = np.asarray(value, float)
        return float(a) if a.ndim == 0 else tuple(float(v) for v in a.ravel())
    return value


def numpy_vehicle(vehicle: Vehicle):
    """The vehicle as plain Python: floats, tuples of floats for knots, plain objects."""
    return _Plain(vehicle)


def profile_np(elevation: np.ndarray, spacing: float, s):
    """:func:`ridejax.terrain.profile_at` in NumPy: height (ft) and slope at ``s`` (ft)."""
    return interpolate(np, elevation, spacing, s, np.int64)


class Baseline:
    """One run's right-hand side in NumPy: ``f(t, y)`` for ``y = (q, v)``, and its start.

    Args:
        vehicle: the vehicle (concrete).
        road: its :class:`~ridejax.integrate.Road`.
        speed: ft/s.
        q_static: the static equilibrium ``(ndof,)`` on level ground (default: solved
            here by :func:`ridejax.equilibrium.static_equilibrium`, eagerly; pass it to
            keep JAX's compile time out of a timed baseline).
    """

    def __init__(self, vehicle: Vehicle, road: Road, speed: float, q_static=None):
        self.speed = float(speed)
        self.veh = numpy_vehicle(vehicle)
        self.nd = n_dof(vehicle)
        nw = vehicle.n_wheels
        self.wz = np.asarray(road.wheels.elevation, float)
        self.wdx = float(road.wheels.spacing)
        self.gz = np.asarray(road.ground.elevation, float)
        self.gdx = float(road.ground.spacing)
        x = np.asarray(vehicle.wheel_x, float)
        self.offsets = x.max() - x
        self.sprocket_offset = (x.max() - float(vehicle.sprocket.x)
                                if vehicle.sprocket is not None else None)
        self.inv_m = 1.0 / np.asarray(masses(vehicle), float)
        self.t_run = float(run_length(vehicle, road, speed))
        # The same start as ridejax.integrate.simulate: static equilibrium on level
        # ground, shifted onto the first bridged point; sprocket and hitch referenced
        # to their static heights.
        if q_static is None:
            q_static, _ = solve_static(vehicle)
        q0 = np.asarray(q_static, float).copy()
        q0[: 2 + nw] += self.wz[0]
        q0[1] = float(np.asarray(q_static)[1])
        z, th = q0[0], q0[1]
        self.ref = StaticReference(
            sprocket=(z + float(vehicle.sprocket.x) * math.sin(th)) if vehicle.sprocket else 0.0,
            hitch=(z + float(vehicle.hitch.x) * math.sin(th)) if vehicle.hitch else 0.0,
            ground=float(self.gz[0]) if vehicle.sprocket else 0.0,
        )
        self.y0 = np.concatenate([q0, np.zeros(self.nd)])
        self.calls = 0

    def road(self, t: float) -> RoadInput:
        front = -LEAD_FT + self.speed * t
        h, slope = profile_np(self.wz, self.wdx, front - self.offsets)
        hs = 0.0
        if self.sprocket_offset is not None:
            hs = profile_np(self.gz, self.gdx, front - self.sprocket_offset)[0]
        return RoadInput(h.tolist(), (slope * self.speed).tolist(), float(hs))

    def accel(self, t: float, y: np.ndarray) -> np.ndarray:
        nd = self.nd
        y = y.tolist()  # Python floats: the fast way to do scalar arithmetic in Python
        f = generalized_forces(y[:nd], y[nd:], self.road(t), self.veh, self.ref, NumpyOps)
        return f * self.inv_m

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.concatenate([y[self.nd:], self.accel(t, y)])

    def driver(self, ts: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Driver vertical acceleration, ft/s^2, at states ``ys`` ``(n, 2 nd)``."""
        nd = self.nd
        xd, yd = self.veh.driver_x, self.veh.driver_y
        out = np.empty(len(ts))
        for k, (t, y) in enumerate(zip(ts, ys, strict=True)):
            a = self.accel(t, y)
            th, thd = y[1], y[nd + 1]
            s, c = math.sin(th), math.cos(th)
            out[k] = a[0] + xd * (c * a[1] - s * thd**2) - yd * (s * a[1] + c * thd**2)
        return out


def _samples(t_run: float, dt: float, n_steps: int | None) -> np.ndarray:
    n = int(math.floor(t_run / dt + 1e-9)) + 1 if n_steps is None else int(n_steps)
    return np.arange(n) * dt


def solve_ivp_run(f: Baseline, *, dt: float = 1e-3, n_steps: int | None = None,
                  rtol: float = 1e-6, atol: float = 1e-6) -> tuple[np.ndarray, dict]:
    """One run with ``scipy.integrate.solve_ivp`` (RK45); driver acceleration at ``k dt``.

    Args:
        f: the run (:class:`Baseline`).
        dt: sample interval, s.
        n_steps: number of samples (default: the whole run).
        rtol, atol: solve_ivp's tolerances.

    Returns:
        ``(driver_accel (n,) ft/s^2, info)``; ``info["nfev"]`` counts right-hand-side
        evaluations, including the ones that compute the sampled accelerations.
    """
    from scipy.integrate import solve_ivp

    f.calls = 0
    ts = _samples(f.t_run, dt, n_steps)
    sol = solve_ivp(f, (0.0, float(ts[-1])), f.y0, method="RK45", t_eval=ts,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return f.driver(ts, sol.y.T), {"nfev": f.calls + len(ts), "solver_nfev": int(sol.nfev)}


def rk4_run(f: Baseline, *, dt: float = 1e-3,
            n_steps: int | None = None) -> tuple[np.ndarray, dict]:
    """One run with a plain fixed-step RK4 loop in NumPy (the scheme of ``simulate``)."""
    f.calls = 0
    ts = _samples(f.t_run, dt, n_steps)
    y = f.y0.copy()
    ys = np.empty((len(ts), y.size))
    for k, t in enumerate(ts):
        ys[k] = y
        k1 = f(t, y)
        k2 = f(t + 0.5 * dt, y + 0.5 * dt * k1)
        k3 = f(t + 0.5 * dt, y + 0.5 * dt * k2)
        k4 = f(t + dt, y + dt * k3)
        y = y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return f.driver(ts, ys), {"nfev": f.calls + len(ts)}
