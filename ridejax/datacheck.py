"""BCRET's data check: 3.8 s at 5 mph on level ground, and a verdict in words.

TR 12413: "the vehicle represented by these data is simulated for 3.8 seconds at 5 mph
over perfectly flat ground.  The pitch and vertical displacement of the sprung mass ...
center of gravity are plotted as a function of time.  These plots should be relatively
flat if the data is reasonable."  The run here is the ordinary :func:`simulate` on a
level profile like the catalog's LEVELRD (132 points over 131 ft, at elevation 0), cut
at 3.8 s.  By default it starts from the exact static equilibrium, so reasonable data
gives flat lines; data whose springs cannot hold the vehicle show it sinking or drifting.

**The 1978 start** (``start="1978"``, ``ridejax check --start 1978``, and BCRET's menu
in ``ridejax create``).  TR 12413, Appendix II (cards 8-10): "This program determines
the average static load required at each wheel to support the vehicle.  The actual
static position is then assumed to be on the same linear segment as the average static
load is ... Once the initial conditions are determined the actual spring curve
representations are used in the simulation."  So :func:`start_1978` replaces each
wheel's spring by the straight line of the segment on which its curve carries the
average load ``WS / (2 N)`` (lb, one side), and each tire spring by the line of its
segment at that load plus the wheel's own weight, and solves the static equilibrium of
that linearised vehicle (our equations, :func:`ridejax.equilibrium.static_equilibrium`,
not the report's printed ones); the run starts there, at rest, with the real curves.
Where a wheel's own static load lies on another segment than the average (a CG far from
the middle, springs with a knee between the loads), the start is off the equilibrium
and the plots show the vehicle settling, as the 1978 data check did.  Where every load
is on the average's segment (the Appendix I jeep: linear from 0 to 10 in) the two
starts coincide.  A load exactly at a breakpoint takes the segment below it (the one
reached first loading from zero deflection); segments of slope <= 0 are passed over.
On level ground the road input is zero at every instant, so the 1978-start run is a
fixed-step RK4 (the run's step) of :func:`ridejax.dynamics.vector_field` with a constant
zero road; the speed does not enter.  The verdict always says how far the 1978 start is
from the exact equilibrium.

Before the run the vehicle is validated (:func:`ridejax.validate.validate_vehicle`): data
the model cannot simulate honestly (no static equilibrium, curves out of order, a damper
that pushes, ...) is refused with an :class:`~ridejax.errors.InputError` naming the
field, not plotted; its warnings (doubtful but simulable data) are repeated in the
verdict.  After the run, a run that diverged raises
:class:`~ridejax.errors.SimulationError` (:func:`ridejax.validate.check_run`).

The verdict says whether the vehicle has settled (its pitch and height move less than
:data:`SETTLE_PITCH_RAD` and :data:`SETTLE_HEIGHT_FT` over the last half second), whether
it sits level (``|pitch| <=`` :data:`LEVEL_PITCH_RAD`) or pitched, by how much, and the
jounce travel left at each wheel (stop = the spring curve's last knot, as in
:mod:`ridejax.leveling`).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import validate as _validate
from .curves import PiecewiseLinear
from .dynamics import (
    EXACT,
    JaxOps,
    RoadInput,
    StaticReference,
    suspension_deflections,
    vector_field,
)
from .equilibrium import solve_static
from .errors import InputError, SimulationError
from .integrate import make_road, simulate
from .leveling import jounce_stop_ft
from .terrain import level
from .units import INCH, MPH
from .vehicle import Vehicle, physics_only

__all__ = ["CheckResult", "StartOffset", "data_check", "start_1978", "START_CHOICES",
           "LEVEL_PITCH_RAD", "SETTLE_PITCH_RAD", "SETTLE_HEIGHT_FT"]

START_CHOICES = ("exact", "1978")
"""Where the data check starts: the exact static equilibrium, or the 1978 start."""

DURATION_S = 3.8
SPEED_MPH = 5.0
LEVEL_PITCH_RAD = 1.0e-4
"""Below this |pitch| the vehicle "sits level" (0.006 deg: 0.01 in over 8 ft)."""
SETTLE_PITCH_RAD = 1.0e-5
"""Largest pitch change over the last 0.5 s of a settled run, rad."""
SETTLE_HEIGHT_FT = 0.001 * INCH
"""Largest CG height change over the last 0.5 s of a settled run (0.001 in)."""



@dataclasses.dataclass(frozen=True)
class StartOffset:
    """How far the 1978 start is from the exact static equilibrium (1978 minus exact).

    Attributes:
        pitch_rad: hull pitch, rad (front up).
        z_ft: CG height, ft.
        wheel_ft: ``(N,)`` wheel heights, ft.
    """

    pitch_rad: float
    z_ft: float
    wheel_ft: np.ndarray

    @property
    def largest_in(self) -> float:
        """The largest height difference (CG or wheel), inches."""
        return float(max(abs(self.z_ft), *np.abs(self.wheel_ft))) / INCH

    def describe(self) -> str:
        if self.largest_in < 1e-6 and abs(self.pitch_rad) < 1e-9:
            return ("the 1978 start (average-load spring segments) coincides with the exact "
                    "static equilibrium: every static load is on its average-load segment")
        return (f"the 1978 start (average-load spring segments) is off the exact static "
                f"equilibrium by {math.degrees(self.pitch_rad):+.4f} deg pitch "
                f"({self.pitch_rad:+.3e} rad), {self.z_ft / INCH:+.3f} in CG height, "
                f"wheels up to {float(np.max(np.abs(self.wheel_ft))) / INCH:.3f} in")


def _segment_line(curve: PiecewiseLinear, load: float, field: str) -> PiecewiseLinear:
    """The straight line of the segment on which ``curve`` carries ``load`` (lb).

    The first segment from the left (lowest deflection) of positive slope whose force
    range holds the load; a load at a breakpoint takes the segment below it.
    """
    if curve.n_segments == 1:
        return curve
    xs, ys = np.asarray(curve.x, float), np.asarray(curve.y, float)
    slopes = np.asarray(curve.segment_slopes, float)
    k = xs.size
    for j in range(k + 1):
        s = float(slopes[j])
        if not s > 0:
            continue
        if j == 0:
            x_ref, f_ref = xs[0], ys[0]
            ok = load <= ys[0]
        elif j == k:
            x_ref, f_ref = xs[-1], ys[-1]
            ok = load >= ys[-1]
        else:
            x_ref, f_ref = xs[j - 1], ys[j - 1]
            ok = ys[j - 1] <= load <= ys[j]
        if ok:
            d = float(x_ref + (load - f_ref) / s)
            return PiecewiseLinear([d], [float(load)], s)
    raise InputError(f"a curve that carries the average static load {load:.1f} lb on a "
                     "rising segment (the 1978 start linearises there)", field=field)


def start_1978(vehicle: Vehicle) -> np.ndarray:
    """The 1978 initial positions ``(ndof,)`` (ft, rad) on level ground at 0.

    Each spring is replaced by the line of its segment at the average static load
    ``WS / (2 N)`` lb, each tire spring by its line at that load plus the wheel weight;
    the static equilibrium of that linearised vehicle is the start (see the module
    docstring).

    Raises:
        InputError: a curve with no rising segment at its average load (field ``wheel i
            spring`` or ``tire spring``), or no equilibrium of the linearised vehicle.
    """
    n = vehicle.n_wheels
    avg = float(vehicle.sprung_weight) / (2.0 * n)
    wheels = []
    for i, w in enumerate(vehicle.wheels):
        spring = _segment_line(w.spring, avg, f"wheel {i + 1} spring")
        tire = _segment_line(w.tire_spring, avg + float(w.weight), f"wheel {i + 1} tire spring")
        wheels.append(dataclasses.replace(w, spring=spring, tire_spring=tire))
    lin = physics_only(dataclasses.replace(vehicle, wheels=tuple(wheels)))
    q, res = solve_static(lin)
    q = np.asarray(q, float)
    weight = float(vehicle.sprung_weight + vehicle.unsprung_weight)
    if not (np.all(np.isfinite(q)) and float(res) <= 1e-6 * weight):
        raise InputError("a linearised vehicle (average-load segments) with a static "
                         f"equilibrium (the solve leaves {float(res):.3g} lb)",
                         field="1978 start")
    return q


@eqx.filter_jit
def _settle(vehicle: Vehicle, y0, ref: StaticReference, dt: float, n_steps: int):
    """RK4 on level ground from ``y0 = (q, v)``: ``(n_steps, 2 ndof)``, row 0 = ``y0``."""
    nw = vehicle.n_wheels
    road = RoadInput(jnp.zeros(nw), jnp.zeros(nw), jnp.zeros(()))
    args = (vehicle, road, ref, JaxOps(EXACT))

    def step(y, _):
        k1 = vector_field(0.0, y, args)
        k2 = vector_field(0.0, y + 0.5 * dt * k1, args)
        k3 = vector_field(0.0, y + 0.5 * dt * k2, args)
        k4 = vector_field(0.0, y + dt * k3, args)
        return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), y

    _, ys = jax.lax.scan(step, y0, None, length=n_steps)
    return ys


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """The data check of one vehicle.

    Attributes:
        vehicle_name: card 1.
        t: ``(n,)`` time, s.
        pitch_rad: ``(n,)`` CG pitch, front up, rad.
        z_ft: ``(n,)`` CG vertical displacement, ft.
        travel_in: ``(N,)`` jounce travel left at each wheel at the end, in (nan: the
            spring has no stop).
        settled: the motion over the last 0.5 s is below the settle thresholds.
        leveled: the file carries the leveled flag.
        static_residual_lb: force left unbalanced by the static solve the run starts
            from, lb (large: the springs cannot carry the vehicle).
        weight_lb: gross weight, lb.
        warnings: the validation warnings (:class:`~ridejax.errors.ModelWarning` texts).
        start: where the run started: ``"exact"`` (the static equilibrium) or
            ``"1978"`` (:func:`start_1978`).
        start_offset: the 1978 start minus the exact equilibrium (:class:`StartOffset`).
    """

    vehicle_name: str
    t: np.ndarray
    pitch_rad: np.ndarray
    z_ft: np.ndarray
    travel_in: np.ndarray
    settled: bool
    leveled: bool
    static_residual_lb: float = 0.0
    weight_lb: float = 1.0
    warnings: tuple[str, ...] = ()
    start: str = "exact"
    start_offset: StartOffset | None = None

    @property
    def final_pitch_rad(self) -> float:
        return float(self.pitch_rad[-1])

    @property
    def level(self) -> bool:
        return abs(self.final_pitch_rad) <= LEVEL_PITCH_RAD

    def verdict(self) -> str:
        """The check in words, a few lines."""
        p = self.final_pitch_rad
        deg = math.degrees(p)
        lines = [f"DATA CHECK: {self.vehicle_name}"
                 f"{' (leveled file)' if self.leveled else ''}, "
                 f"{DURATION_S:.1f} s at {SPEED_MPH:.0f} mph on level ground, from "
                 + ("the 1978 start" if self.start == "1978"
                    else "the exact static equilibrium")]
        if self.start_offset is not None:
            lines.append(self.start_offset.describe())
        if not self.static_residual_lb <= 1e-6 * self.weight_lb:
            lines.append(f"NO STATIC EQUILIBRIUM: the static solve leaves "
                         f"{self.static_residual_lb:.3g} lb unbalanced (can the spring and "
                         "tire curves carry the weight?)")
            return "\n".join(lines)
        if not self.settled:
            dp = float(np.ptp(self._tail(self.pitch_rad)))
            dz = float(np.ptp(self._tail(self.z_ft))) / INCH
            lines.append(f"does NOT settle: over the last 0.5 s the pitch still moves "
                         f"{dp:.3g} rad and the CG {dz:.3g} in (check the spring curves)")
        if self.level:
            lines.append(f"settles level: pitch {deg:+.4f} deg ({p:+.2e} rad)")
        else:
            way = "nose up" if p > 0 else "nose down"
            lines.append(f"settles pitched {way} by {abs(deg):.3f} deg ({abs(p):.3e} rad); "
                         "`ridejax level` can level it")
        lines.append(f"CG vertical displacement at rest {self.z_ft[-1] / INCH:+.3f} in")
        travel = ", ".join(
            f"wheel {i + 1} {'no stop' if not np.isfinite(v) else f'{v:.2f} in'}"
            for i, v in enumerate(self.travel_in))
        lines.append(f"jounce travel left: {travel}")
        low = [i + 1 for i, v in enumerate(self.travel_in) if np.isfinite(v) and v <= 0]
        if low:
            lines.append("WARNING: wheel(s) " + ", ".join(map(str, low)) +
                         " sit on or past the jounce stop at rest")
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _tail(self, x: np.ndarray) -> np.ndarray:
        return x[self.t >= self.t[-1] - 0.5]


def data_check(vehicle: Vehicle, *, dt: float | None = None,
               start: str = "exact") -> CheckResult:
    """Run the data check (3.8 s at 5 mph on level ground).

    Args:
        vehicle: the vehicle.
        dt: step and sample interval, s; None (default) chooses it
            (:func:`~ridejax.validate.choose_time_step`: 1 ms unless the vehicle's
            fastest mode needs less).
        start: ``"exact"`` (default): from the exact static equilibrium, the ordinary
            run (:func:`~ridejax.integrate.simulate`); ``"1978"``: from the 1978 start
            (:func:`start_1978`), at rest.

    Raises:
        InputError: the vehicle fails :func:`~ridejax.validate.validate_vehicle` (the
            message names the field), ``dt`` is too large for its fastest mode (field
            ``dt``), an unknown ``start``, or no 1978 start (field named).
        SimulationError: the run diverged (names the time and the quantity).
    """
    if start not in START_CHOICES:
        raise InputError(f"a start of {' or '.join(START_CHOICES)}", field="start",
                         value=start)
    check = _validate.validate_vehicle(vehicle)
    dt = _validate.choose_time_step(vehicle, dt, check=check)
    n_steps = int(round(DURATION_S / dt)) + 1
    q_exact = np.asarray(check.static_q, float)
    n = vehicle.n_wheels
    try:
        q78 = start_1978(vehicle)
    except InputError:
        if start == "1978":
            raise
        q78 = None  # no 1978 start (a flat segment at the average load): not needed here
    offset = None if q78 is None else StartOffset(
        pitch_rad=float(q78[1] - q_exact[1]), z_ft=float(q78[0] - q_exact[0]),
        wheel_ft=q78[2:2 + n] - q_exact[2:2 + n])
    if start == "exact":
        ground = level(131.0, 132, label="FLAT LEVEL ROAD", name="LEVELRD")
        road = make_road(vehicle, ground)
        # Eager: the package's shared kernels (compiled once per vehicle structure).
        traj = simulate(vehicle, road, SPEED_MPH * MPH, dt=dt, n_steps=n_steps)
        _validate.check_run(traj, label=f"data check of {vehicle.name}")
        q = np.asarray(traj.q, float)
        t = np.asarray(traj.ts, float)
        residual = float(traj.static_residual)
    else:
        # The sprocket and hitch are measured from the exact equilibrium, as in every
        # run: only the starting state differs, not the vehicle.
        zero = jnp.zeros(())
        sp, hi = vehicle.sprocket, vehicle.hitch
        ref = StaticReference(
            sprocket=jnp.asarray(q_exact[0] + float(sp.x) * math.sin(q_exact[1])) if sp
            else zero,
            hitch=jnp.asarray(q_exact[0] + float(hi.x) * math.sin(q_exact[1])) if hi
            else zero,
            ground=zero)
        y0 = jnp.concatenate([jnp.asarray(q78), jnp.zeros(q78.size)])
        ys = np.asarray(_settle(physics_only(vehicle), y0, ref, float(dt), n_steps), float)
        q = ys[:, :q78.size]
        t = np.arange(n_steps) * dt
        bad = ~np.all(np.isfinite(q), axis=1) | np.any(
            np.abs(q[:, [0, *range(2, 2 + n)]]) > _validate.MAX_DISPLACEMENT_FT, axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise SimulationError(f"data check of {vehicle.name} (1978 start) diverged at "
                                  f"t = {t[k]:.3f} s")
        residual = float(check.static_residual_lb)
    d, _ = suspension_deflections(jnp.asarray(q[-1]), jnp.zeros(q.shape[1]), vehicle)
    stops = np.array([jounce_stop_ft(w.spring) for w in vehicle.wheels])
    travel = (stops - np.asarray(d, float)) / INCH
    tail = t >= t[-1] - 0.5
    settled = bool(np.ptp(q[tail, 1]) <= SETTLE_PITCH_RAD
                   and np.ptp(q[tail, 0]) <= SETTLE_HEIGHT_FT
                   and np.all(np.isfinite(q)))
    return CheckResult(vehicle_name=vehicle.name, t=t, pitch_rad=q[:, 1], z_ft=q[:, 0],
                       travel_in=travel, settled=settled, leveled=vehicle.leveled,
                       static_residual_lb=residual,
                       weight_lb=float(vehicle.sprung_weight + vehicle.unsprung_weight),
                       warnings=check.warnings, start=start, start_offset=offset)
