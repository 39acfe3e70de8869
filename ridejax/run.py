"""One BVRIDE run: vehicle + terrain + speed -> metrics, printout and record file.

This is the engine behind ``ridejax ride`` and the Python entry point
:func:`ride`.  It is an eager convenience layer: it bridges the terrain, sizes the run,
calls the jitted :func:`ridejax.integrate.simulate`, and computes the classic outputs
with :mod:`ridejax.metrics`.  Batched and differentiable work goes through ``simulate``
and the metrics directly.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import metrics
from . import validate as _validate
from ._aot import kept
from ._io import atomic_savez, load_npz
from .dynamics import EXACT, Smoothing, n_dof, wheel_arrays
from .equilibrium import solve_static
from .errors import InputError
from .integrate import (
    BLOCK_STEPS,
    DEFAULT_DT,
    VALID_TOL_S,
    Road,
    Trajectory,
    bucketed_road,
    make_road,
    run_block,
    setup_run,
    steps_for,
)
from .streaming import RideAccumulator
from .terrain import Terrain
from .units import MPH, G
from .vehicle import Vehicle, physics_only

__all__ = ["RideResult", "ride", "precompile_ride", "record_items", "save_record", "load_record"]

@kept(once=True)
def _start(vehicle: Vehicle, road: Road, speed, static, dt: float, smoothing: Smoothing):
    run = setup_run(vehicle, road, speed, dt, smoothing, None, size=False, static=static)
    return run.carry, run.static, RideAccumulator.of(run, dt).init()


def precompile_ride(vehicle: Vehicle, terrain: Terrain, speed_mph: float,
                    dt: float | None = None, lowered=None) -> bool:
    """Compile the two programs :func:`ride` will run (its start and its block of steps)
    without running them, for a background thread (:mod:`ridejax._ahead`) while the
    vehicle is checked: they need the vehicle's structure, the road's table size and the
    step, not the static state (data to them: a placeholder stands in, and the start is
    run from it so that the block is compiled for arrays made as the run makes them: a
    spec without a sharding would lower to another program).  Speculative: the
    step is ``dt`` or 1 ms, which the checks may still lower for a stiff vehicle (then
    nothing compiled here is used).  Exact curves, as ``ride``'s default.  False where
    nothing was compiled (the cache folder unset); ``lowered`` as for
    ``kept(...).precompile`` (called once both are traced and lowered)."""
    veh = physics_only(vehicle)
    road = bucketed_road(make_road(vehicle, terrain))
    speed = jnp.asarray(float(speed_mph) * MPH, dtype=float)
    step = DEFAULT_DT if dt is None else float(dt)
    # The start run for real from a placeholder state (milliseconds once compiled), so
    # that the block is compiled for arrays made as the run makes them.
    static = (jnp.zeros(n_dof(veh)), jnp.zeros(()))
    if not _start.precompile(veh, road, speed, static, step, EXACT):
        return False
    carry, static, acc = _start(veh, road, speed, static, step, EXACT)
    return _block.precompile(veh, road, speed, static, carry, acc, jnp.asarray(0, jnp.int32),
                             step, EXACT, wheel_arrays(veh), lowered=lowered)


@kept
def _block(vehicle: Vehicle, road: Road, speed, static, carry, acc, k0, dt: float,
           smoothing: Smoothing, arrays):
    """``BLOCK_STEPS`` RK4 steps from step ``k0`` (a runtime value): the carry, the ride
    metrics accumulated so far (:class:`~ridejax.streaming.RideAccumulator`) and the
    samples.  ``arrays``: the vehicle's wheels stacked on the host (``wheel_arrays``)."""
    run = setup_run(vehicle, road, speed, dt, smoothing, None, size=False, static=static,
                    layout="wheel_arrays", arrays=arrays)
    meter = RideAccumulator.of(run, dt)
    carry, acc, out = run_block(run, carry, k0, BLOCK_STEPS, fold=meter.update, state=acc)
    return carry, acc, out, meter.finish(acc)


def _run_blocks(vehicle: Vehicle, road: Road, speed: float, n: int, dt: float,
                smoothing: Smoothing, static) -> tuple[Trajectory, dict]:
    """One run with every time history and its ride metrics, by blocks of steps.

    The steps of :func:`ridejax.integrate.simulate` (run eagerly, as its block path)
    with the metrics of :func:`ridejax.streaming.simulate_metrics` folded in: the step
    count is a runtime value, so the kernel is compiled once per vehicle structure and
    table size, whatever the speed or the run's length.  ``static`` is the static
    solve's ``(q, residual)`` when the caller has it (the validation's), else None.
    """
    veh = physics_only(vehicle)
    speed = jnp.asarray(speed, dtype=float)
    road = bucketed_road(road)
    if static is not None:
        static = tuple(jnp.asarray(x, dtype=float) for x in static)
    carry, static, acc = _start(veh, road, speed, static, dt, smoothing)
    arrays = wheel_arrays(veh)
    parts = []
    for b in range(math.ceil(n / BLOCK_STEPS)):
        k0 = jnp.asarray(b * BLOCK_STEPS, jnp.int32)
        carry, acc, out, met = _block(veh, road, speed, static, carry, acc, k0, dt,
                                      smoothing, arrays)
        parts.append(out)
    q, v, a, driver, road_h = (np.concatenate([np.asarray(p[i]) for p in parts])[:n]
                               for i in range(5))
    ts = np.arange(n) * dt
    length = float(met["length_of_run_s"])
    traj = Trajectory(ts=ts, q=q, v=v, a=a, road=road_h, driver_accel=driver,
                      valid=ts <= length + VALID_TOL_S, length_of_run=np.float64(length),
                      speed=np.float64(speed), static_residual=np.float64(static[1]),
                      dt=float(dt))
    return traj, {k: float(x) for k, x in met.items()}


class RideResult(eqx.Module):
    """The classic outputs of one run, with its time histories.

    Attributes:
        vehicle, terrain: the inputs (terrain unbridged).
        speed_mph: speed, mph.
        trajectory: the time histories (:class:`~ridejax.integrate.Trajectory`).
        length_of_run_s: duration of the run, s.
        peak_g: peak |vertical acceleration| at the driver, g (raw samples).
        peak_g_30hz: the same after a 30 Hz 4-pole Butterworth low-pass (NRMM), g.
        rms_g: RMS driver vertical acceleration, g.
        psd_area_g: square root of the area under its PSD, g (the report's "PSD AREA").
        absorbed_power_w: driver vertical absorbed power, W (time-domain filter).
        absorbed_power_psd_w: the same through the PSD, as the 1978 program did, W.
        method: ``"rk4"`` or ``"reference"``.
    """

    vehicle: Vehicle
    terrain: Terrain
    speed_mph: float
    trajectory: Trajectory
    length_of_run_s: float
    peak_g: float
    peak_g_30hz: float
    rms_g: float
    psd_area_g: float
    absorbed_power_w: float
    absorbed_power_psd_w: float
    method: str = "rk4"

    def summary(self) -> dict:
        """The metrics as a JSON-ready dict (units in the keys)."""
        return {
            "vehicle": self.vehicle.name,
            "terrain": self.terrain.label,
            "terrain_name": self.terrain.name,
            "terrain_points": self.terrain.n_points,
            "speed_mph": self.speed_mph,
            "length_of_run_s": self.length_of_run_s,
            "peak_g": self.peak_g,
            "peak_g_30hz": self.peak_g_30hz,
            "rms_g": self.rms_g,
            "psd_area_g": self.psd_area_g,
            "absorbed_power_w": self.absorbed_power_w,
            "absorbed_power_psd_w": self.absorbed_power_psd_w,
            "sample_rate_hz": 1.0 / self.trajectory.dt,
            "method": self.method,
        }

    def _repr_html_(self) -> str:
        """Jupyter's view: the classic outputs with units (:func:`ridejax.tables.ride_html`)."""
        from .tables import ride_html

        return ride_html(self)

    def to_pandas(self):
        """A one-row pandas DataFrame of the classic outputs (``ridejax[notebook]``).

        For many runs: ``ridejax.tables.runs_to_pandas(results)``.
        """
        from .tables import runs_to_pandas

        return runs_to_pandas([self])

    def printout(self) -> str:
        """The BVRIDE block of the report's Figure 2."""
        v = self.vehicle
        ws, wu = float(v.sprung_weight), float(v.unsprung_weight)
        date = _dt.date.today().strftime("%m/%d/%y")
        lines = [
            date,
            "",
            f"VEHICLE IDENTIFICATION {v.name}",
            f"GVW {ws + wu:.0f}. LBS",
            f"SPRUNG {ws:.0f}. LBS",
            f"UNSPRUNG {wu:.0f}. LBS",
            f"PITCH MOMENT OF INERTIA {float(v.pitch_inertia):.0f}. SLUG-FT-SQ.",
            "",
            f"{self.terrain.n_points} POINTS FOR {self.terrain.label}",
            "",
            f"VEHICLE VELOCITY = {self.speed_mph:.1f} MPH",
            f"LENGTH OF RUN = {self.length_of_run_s:.1f} SEC.",
            "",
            f"PEAK ACCELERATION = {self.peak_g:.2f} G S      PSD AREA = {self.psd_area_g:.2f} G S",
            f"RMS ACCELERATION = {self.rms_g:.2f} G S",
            f"ABSORBED POWER OF DRIVER = {self.absorbed_power_w:.2f} WATTS",
            "",
            f"(peak after 30 Hz low-pass {self.peak_g_30hz:.2f} g; absorbed power by PSD "
            f"{self.absorbed_power_psd_w:.2f} W; {1.0 / self.trajectory.dt:.0f} Hz samples"
            f"{'; reference path' if self.method == 'reference' else ''})",
        ]
        return "\n".join(lines)


def ride(
    vehicle: Vehicle,
    terrain: Terrain,
    speed_mph: float,
    *,
    dt: float | None = None,
    smoothing: Smoothing = EXACT,
    reference: bool = False,
    validate: bool = True,
) -> RideResult:
    """Run one vehicle over one terrain at one speed (the classic BVRIDE).

    Before the run the inputs are validated (:func:`ridejax.validate.validate_vehicle`,
    :func:`ridejax.validate.validate_terrain`): bad data raises
    :class:`~ridejax.errors.InputError` naming the field, doubtful data warns
    (:class:`~ridejax.errors.ModelWarning`).

    The time step is checked against the fastest mode of the vehicle linearised at its
    static state, on its static curve segments and on the stiffest segment of every
    curve (:func:`ridejax.validate.choose_time_step`): RK4 needs ``|lambda| dt <= 1``
    for accuracy (it is unstable past 2.83).  With ``dt=None`` (default) the step is
    1 ms when that passes (it does for ordinary vehicles: the Appendix I jeep's fastest
    mode is 23 Hz, ``|lambda| dt = 0.15``), otherwise the largest ``1 ms / 2^m`` that
    passes, with a ModelWarning saying so; a step given explicitly that is too large is
    an InputError (field ``dt``) naming the mode's frequency and the largest allowed
    step.  The reference path chooses its own steps; ``dt`` is then only its sample
    interval (default 1 ms).

    After the run the trajectory is checked (:func:`ridejax.validate.check_run`): a run
    that diverged (non-finite values, an acceleration beyond 1000 g, a displacement
    beyond 100 ft from the ground) raises :class:`~ridejax.errors.SimulationError`
    saying when and what, instead of returning NaN metrics.

    Args:
        vehicle: the vehicle (e.g. ``ridejax.load_vehicle("m151a1")``).
        terrain: the raw terrain (bridged here with the vehicle's tire diameter).
        speed_mph: speed, mph (> 0).
        dt: integration step and sample interval, s; None to choose (see above).
        smoothing: curve smoothing for the RK4 path (default exact).
        reference: use the exact variable-step CasADi reference path instead.
        validate: check the inputs and the step before the run (default True; with
            False, ``dt=None`` means 1 ms unchecked).  The divergence check always runs.

    Returns:
        A :class:`RideResult`.

    Raises:
        InputError: bad vehicle, terrain, speed or step.
        SimulationError: the run diverged.

    Examples:
        >>> import ridejax
        >>> veh = ridejax.load_vehicle("m151a1")
        >>> res = ridejax.ride(veh, ridejax.load_terrain("BUMPS3"), speed_mph=10.0)
        >>> round(res.length_of_run_s, 1)
        13.6
    """
    try:
        speed_mph = float(speed_mph)
    except (TypeError, ValueError):
        raise InputError("a speed in mph", field="speed", value=speed_mph) from None
    if not (np.isfinite(speed_mph) and speed_mph > 0):
        raise InputError("a positive speed (mph)", field="speed", value=speed_mph)
    check = _validate.validate_vehicle(vehicle) if validate else None
    if validate:
        _validate.validate_terrain(terrain, vehicle=vehicle)
    road = make_road(vehicle, terrain)
    speed = speed_mph * MPH
    if reference:
        from .reference import simulate_exact

        dt = DEFAULT_DT if dt is None else _validate.as_step(dt)
        _validate.check_run_size(steps_for(vehicle, terrain, speed, dt), vehicle)
        traj = simulate_exact(vehicle, road, speed, dt=dt)
        method = "reference"
    else:
        if validate:
            dt = _validate.choose_time_step(vehicle, dt, check=check)
        else:
            dt = DEFAULT_DT if dt is None else _validate.as_step(dt)
        n = steps_for(vehicle, terrain, speed, dt)
        _validate.check_run_size(n, vehicle)
        static = ((check.static_q, check.static_residual_lb)
                  if check is not None and smoothing == EXACT
                  else solve_static(vehicle, smoothing))
        traj, streamed = _run_blocks(vehicle, road, speed, n, dt, smoothing, static)
        method = "rk4"
    if method == "rk4":
        if streamed["run_ok"] < 0.5:
            _validate.check_run(traj)  # raises, saying when and what
        area_fps2, power_psd = metrics.psd_route_np(traj.driver_accel[traj.valid], traj.dt)
        m = {"peak_g": streamed["peak_g"], "peak_g_30hz": streamed["peak_g_30hz"],
             "rms_g": streamed["rms_g"], "psd_area_g": area_fps2 / G,
             "absorbed_power_w": streamed["absorbed_power_w"],
             "absorbed_power_psd_w": power_psd}
    else:
        m = metrics.record_metrics(traj)
    return RideResult(
        vehicle=vehicle,
        terrain=terrain,
        speed_mph=speed_mph,
        trajectory=traj,
        length_of_run_s=float(traj.length_of_run),
        method=method,
        **m,
    )


# -- the record file (Table 1) ---------------------------------------------------------


def record_items(n_wheels: int) -> list[tuple[str, str]]:
    """Table 1 of the report: ``(description, units)`` of each record item, in order."""
    items = [
        ("CG Vertical Acceleration", "ft/sec^2"),
        ("CG Vertical Velocity", "ft/sec"),
        ("CG Vertical Displacement", "ft"),
        ("CG Pitch Acceleration", "rad/sec^2"),
        ("CG Pitch Velocity", "rad/sec"),
        ("CG Pitch Displacement", "rad"),
    ]
    for i in range(1, n_wheels + 1):
        items += [
            (f"Wheel {i} Vertical Acceleration", "ft/sec^2"),
            (f"Wheel {i} Vertical Velocity", "ft/sec"),
            (f"Wheel {i} Vertical Position", "ft"),
            (f"Profile Height Beneath Wheel {i}", "ft"),
        ]
    return items


def save_record(result: RideResult, path: str | os.PathLike) -> Path:
    """Write the run's time histories to a NumPy ``.npz`` (no pickles), atomically.

    Keys: ``record`` ``(n, 6 + 4 N)`` in Table 1 order (ft, rad, s units), ``t`` (s),
    ``item_names``, ``item_units``, ``vehicle_name``, ``terrain_label``,
    ``sample_rate_hz``, ``speed_mph``, ``length_of_run_s``, ``driver_accel_fps2``,
    ``driver_x_ft``, ``driver_y_ft``, ``wheel_x_ft``, the tandem beams' pitch
    ``tandem_pitch_rad``, pitch rate ``tandem_pitch_rate_radps`` (rad/s) and pitch
    acceleration ``tandem_pitch_accel_radps2`` (rad/s^2), each ``(n, NT)`` (front up, as
    the hull's pitch; ``NT = 0``: ``(n, 0)``), ``tandem_front``, ``tandem_arm_ft``,
    ``tandem_pivot_x_ft``, ``static_q`` (the first sample's positions, ft/rad) and
    ``metrics_json``.  Only valid samples are stored.
    """
    traj = result.trajectory
    veh = result.vehicle
    n = int(np.asarray(traj.valid).sum())
    q, v, a = (np.asarray(x)[:n] for x in (traj.q, traj.v, traj.a))
    nw = veh.n_wheels
    cols = [a[:, 0], v[:, 0], q[:, 0], a[:, 1], v[:, 1], q[:, 1]]
    road = np.asarray(traj.road)[:n]
    for i in range(nw):
        cols += [a[:, 2 + i], v[:, 2 + i], q[:, 2 + i], road[:, i]]
    items = record_items(nw)
    data = {
        "record": np.stack(cols, axis=1),
        "t": np.asarray(traj.ts)[:n],
        "item_names": np.array([d for d, _ in items]),
        "item_units": np.array([u for _, u in items]),
        "vehicle_name": np.array(veh.name),
        "terrain_label": np.array(result.terrain.label),
        "terrain_name": np.array(result.terrain.name),
        "sample_rate_hz": np.array(1.0 / traj.dt),
        "speed_mph": np.array(result.speed_mph),
        "length_of_run_s": np.array(result.length_of_run_s),
        "driver_accel_fps2": np.asarray(traj.driver_accel)[:n],
        "driver_x_ft": np.array(float(veh.driver_x)),
        "driver_y_ft": np.array(float(veh.driver_y)),
        "wheel_x_ft": np.asarray(veh.wheel_x, float),
        "tandem_pitch_rad": q[:, 2 + nw :],
        "tandem_pitch_rate_radps": v[:, 2 + nw :],
        "tandem_pitch_accel_radps2": a[:, 2 + nw :],
        "tandem_front": np.array([t.front for t in veh.tandems], dtype=int),
        "tandem_arm_ft": np.array([float(t.arm) for t in veh.tandems]),
        "tandem_pivot_x_ft": np.array([float(t.pivot_x) for t in veh.tandems]),
        "static_q": q[0],
        "metrics_json": np.array(json.dumps(result.summary())),
    }
    return atomic_savez(path, **data)


def load_record(path: str | os.PathLike) -> dict:
    """Read a record file written by :func:`save_record` (plain NumPy, no pickles).

    Files written before the tandem pitch rate and acceleration were recorded lack the
    keys ``tandem_pitch_rate_radps`` and ``tandem_pitch_accel_radps2``; they are read
    as they are (the keys are absent, not made up).
    """
    rec = load_npz(path, what="ridejax record file (.npz)")
    missing = [k for k in ("record", "t", "item_names", "sample_rate_hz") if k not in rec]
    if missing:
        raise InputError(f"a ridejax record file (.npz) with the keys {', '.join(missing)}",
                         file=str(path), field=missing[0])
    return rec

