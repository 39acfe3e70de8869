"""Hardening: bad input, numerical faults, and never losing a result (issue 7).

Every message is checked for the field it must name.  Numbers come from independent
sources: the hand-derived linear jeep of ``tests/test_dynamics.py`` for the fastest
mode, RK4's stability polynomial for the divergence test, arithmetic on the inputs for
run lengths and positions.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import JEEP_CT, JEEP_J, JEEP_KT, JEEP_WS, JEEP_WU, JEEP_X, TERRAINS, jeep

import ridejax
from ridejax import _io, cli, linear_modes, validate
from ridejax.cards import (
    parse_terrain,
    parse_vehicle,
    read_terrain,
    read_vehicle,
    write_vehicle,
)
from ridejax.catalog import builtin_vehicle_path
from ridejax.curves import PiecewiseLinear
from ridejax.errors import InputError, ModelWarning, RidejaxError, SimulationError
from ridejax.integrate import DEFAULT_DT, Trajectory, make_road, simulate
from ridejax.terrain import Terrain
from ridejax.units import INCH, MPH, G
from ridejax.vehicle import Tandem

REPO = Path(__file__).resolve().parents[1]
JEEP_TEXT = builtin_vehicle_path("m151a1").read_text()
JEEP_LINES = JEEP_TEXT.splitlines()


def _f(*vals) -> str:
    return "".join(f"{v:>10}" for v in vals)


def _card(k: int, new: str) -> str:
    lines = list(JEEP_LINES)
    lines[k - 1] = new
    return "\n".join(lines) + "\n"


def _wheel(veh, i, **kw):
    wheels = list(veh.wheels)
    wheels[i] = dataclasses.replace(wheels[i], **kw)
    return dataclasses.replace(veh, wheels=tuple(wheels))


def _fails(veh, field: str, *, match: str | None = None) -> InputError:
    with pytest.raises(InputError) as ei:
        validate.validate_vehicle(veh, file="v.veh")
    e = ei.value
    assert e.field == field, str(e)
    assert field in str(e) and str(e).startswith("v.veh: "), str(e)
    if match:
        assert match in str(e), str(e)
    return e


def _warns(veh, field: str, match: str) -> validate.VehicleCheck:
    with pytest.warns(ModelWarning) as rec:
        check = validate.validate_vehicle(veh)
    texts = [str(w.message) for w in rec]
    assert any(t.startswith(f"{field}: ") and match in t for t in texts), texts
    return check


@pytest.fixture(scope="module")
def veh():
    return jeep()


# -- the error family ------------------------------------------------------------------


def test_error_family():
    assert issubclass(InputError, RidejaxError) and issubclass(InputError, ValueError)
    assert issubclass(SimulationError, RidejaxError)
    assert not issubclass(SimulationError, InputError)
    e = SimulationError("boom", run=3, time_s=1.5, quantity="wheel 1", value=2.0)
    assert (e.run, e.time_s, e.quantity, e.value, str(e)) == (3, 1.5, "wheel 1", 2.0, "boom")


# -- every reader raises InputError, naming the field ----------------------------------

_READER_CASES = {
    # card 2, WS: Python's float() takes these; a card does not
    "underscore": (_card(2, "     2_710" + JEEP_LINES[1][10:]), "WS", "a number"),
    "nan": (_card(2, "       NaN" + JEEP_LINES[1][10:]), "WS", "a finite number"),
    "inf": (_card(2, "      -inf" + JEEP_LINES[1][10:]), "WS", "a finite number"),
    "overflow": (_card(2, "    1e9999" + JEEP_LINES[1][10:]), "WS", "a finite number"),
    "integer underscore": (_card(2, JEEP_LINES[1][:50] + "_2" + JEEP_LINES[1][52:]), "N",
                           "an integer"),
    "first spring count 0 (too few segments)": (_card(4, "000044221010"), "NOSSEG(1)",
                                                "positive segment count"),
    "TNDARY 1 not followed by 2 (tandem wheels not adjacent)": (
        _card(2, JEEP_LINES[1][:54] + " 1" + JEEP_LINES[1][56:]).replace(
            "003044221010", "103044221010", 1), "TNDARY(2)", "2 for the wheel after"),
    "wheels out of order": (_card(3, _f("3.667", "3.333")[:10] + _f("-1.0")), "L(2)", ">= 0"),
}


@pytest.mark.parametrize("case", sorted(_READER_CASES))
def test_vehicle_reader_names_field(case):
    text, field, expected = _READER_CASES[case]
    with pytest.raises(InputError) as ei:
        parse_vehicle(text, file="bad.veh")
    assert ei.value.field == field and field in str(ei.value), str(ei.value)
    assert expected in str(ei.value)


def _terrain_text(n_decl: int, z, dx="1.") -> str:
    lines = [f"{n_decl:5d}{dx:>10}TEST"]
    lines += ["".join(f"{v:>10}" for v in z[i : i + 6]) for i in range(0, len(z), 6)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text, field, expected",
    [
        (_terrain_text(9, ["0."] * 7), "NTER", "NTER = 9 elevations, found about 7"),
        (_terrain_text(7, ["0."] * 9), "NTER", "NTER may be too small"),
        (_terrain_text(3, ["0.", "nan", "0."]), "ATAB(2)", "a finite number"),
        (_terrain_text(3, ["0.", "1_0", "0."]), "ATAB(2)", "a number"),
        (_terrain_text(3, ["0.", "0.", "0."], dx="0."), "DISINC", "positive"),
        (_terrain_text(3, ["0.", "0.", "0."], dx="-1."), "DISINC", "positive"),
        (_terrain_text(1, ["0."]), "NTER", "at least 2"),
    ],
)
def test_terrain_reader_names_field(text, field, expected):
    with pytest.raises(InputError) as ei:
        parse_terrain(text, file="bad.ter")
    assert ei.value.field == field and field in str(ei.value), str(ei.value)
    assert expected in str(ei.value)
    assert str(ei.value).startswith("bad.ter")


def test_terrain_constructor_refuses_non_finite_and_bad_spacing():
    with pytest.raises(InputError, match=r"ATAB\(2\)"):
        Terrain(np.array([0.0, np.nan, 0.0]), 1.0)
    with pytest.raises(InputError, match="DISINC"):
        Terrain(np.zeros(3), 0.0)


def test_file_readers_raise_input_error(tmp_path):
    (tmp_path / "folder.veh").mkdir()
    binary = tmp_path / "binary.ter"
    binary.write_bytes(b"\x00\xff\xfe\x81garbage")
    cases = [
        (lambda: ridejax.load_vehicle(tmp_path / "missing.veh"), "missing.veh"),
        (lambda: read_vehicle(tmp_path / "folder.veh"), "a file, not a folder"),
        (lambda: read_terrain(binary), "plain ASCII"),
        (lambda: ridejax.load_terrain(tmp_path / "nowhere.ter"), "terrain"),
        (lambda: ridejax.load_terrain("NOSUCHNAME"), "catalog name"),
        (lambda: ridejax.load_record(binary), "record file"),
        (lambda: ridejax.load_record(tmp_path / "missing.npz"), "missing.npz"),
    ]
    for call, text in cases:
        with pytest.raises(InputError) as ei:
            call()
        assert text in str(ei.value), str(ei.value)


def test_record_reader_refuses_pickles_and_foreign_archives(tmp_path):
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, record=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="pickled.npz"):
        ridejax.load_record(pickled)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(InputError) as ei:
        ridejax.load_record(foreign)
    assert ei.value.field == "record"
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(InputError, match="single .npy"):
        _io.load_npz(single)


# -- vehicle validation: errors --------------------------------------------------------


def test_shipped_and_validation_vehicles_pass():
    import vehicles

    for make in vehicles.VEHICLES.values():
        with warnings.catch_warnings():
            warnings.simplefilter("error", ModelWarning)
            check = validate.validate_vehicle(make())
        assert check.static_residual_lb < 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        validate.validate_vehicle(ridejax.load_vehicle("m151a1"))


@pytest.mark.parametrize(
    "edit, field, match",
    [
        (lambda v: dataclasses.replace(v, sprung_weight=jnp.asarray(-2710.0)), "WS", "positive"),
        (lambda v: dataclasses.replace(v, sprung_weight=jnp.asarray(np.nan)), "WS", "finite"),
        (lambda v: dataclasses.replace(v, pitch_inertia=jnp.asarray(0.0)), "J", "positive"),
        (lambda v: _wheel(v, 1, weight=jnp.asarray(0.0)), "MW(2)", "positive"),
        (lambda v: dataclasses.replace(v, tire_diameter=jnp.asarray(-1.0)), "DIAM", ">= 0"),
        (lambda v: dataclasses.replace(v, driver_x=jnp.asarray(np.inf)), "XC", "finite"),
        (lambda v: dataclasses.replace(v, driver_x=jnp.asarray(1e308 / 12)), "XC", "100 ft"),
        (lambda v: dataclasses.replace(v, tire_diameter=jnp.asarray(150.0)), "DIAM", "100 ft"),
        (lambda v: _wheel(v, 0, x=jnp.asarray(300.0)), "L(1)", "within 100 ft"),
    ],
)
def test_masses_and_scalars(veh, edit, field, match):
    _fails(edit(veh), field, match=match)


def test_wheel_order_and_sides_of_the_cg(veh):
    _fails(dataclasses.replace(veh, wheels=veh.wheels[::-1]), "L(2)", match="front to rear")
    behind = tuple(dataclasses.replace(w, x=w.x - 4.0) for w in veh.wheels)
    _fails(dataclasses.replace(veh, wheels=behind), "NCG", match="all 2 wheels are behind")
    ahead = tuple(dataclasses.replace(w, x=w.x + 4.0) for w in veh.wheels)
    _fails(dataclasses.replace(veh, wheels=ahead), "NCG", match="all 2 wheels are ahead")
    _fails(dataclasses.replace(veh, wheels=veh.wheels[:1]), "N", match="at least 2 wheels")


def test_tandem_checks():
    import vehicles

    truck = vehicles.truck_tandem_hitch()
    t = truck.tandems[0]
    # pivot outside its wheels (-45 and -99 in): at -40 in
    bad = dataclasses.replace(truck, tandems=(dataclasses.replace(t, pivot_x=jnp.asarray(
        -40.0 * INCH)),))
    _fails(bad, "LK(1)", match="between its wheels 2 and 3")
    _fails(dataclasses.replace(truck, tandems=(dataclasses.replace(
        t, inertia=jnp.asarray(-1.0)),)), "TNDJ(1)")
    _fails(dataclasses.replace(truck, tandems=(dataclasses.replace(
        t, arm=jnp.asarray(0.0)),)), "LWB(1)")
    # wheels of a tandem that are not adjacent cannot be built at all
    with pytest.raises(InputError, match="TNDARY"):
        dataclasses.replace(truck, tandems=(Tandem(2, t.inertia, t.arm, t.pivot_x),))


def test_curve_breakpoints_and_segments(veh):
    spring = veh.wheels[0].spring
    # eqx.tree_at builds without __check_init__ (as a traced construction would)
    swapped = eqx.tree_at(lambda c: c.x, spring, jnp.asarray([0.5, 0.2]))
    _fails(_wheel(veh, 0, spring=swapped), "wheel 1 spring", match="strictly increasing")
    with pytest.raises(InputError, match="strictly increasing"):
        PiecewiseLinear([0.5, 0.2], [0.0, 1.0], 1.0, 1.0)
    few = copy.copy(spring)
    object.__setattr__(few, "n_segments", 1)  # 2 breakpoints need 3 segments
    _fails(_wheel(veh, 0, spring=few), "wheel 1 spring", match="segments for 2 breakpoints")
    nan = eqx.tree_at(lambda c: c.y, spring, jnp.asarray([0.0, np.nan]))
    _fails(_wheel(veh, 0, spring=nan), "wheel 1 spring", match="finite")


def test_tire_curves(veh):
    kt = JEEP_KT
    _fails(_wheel(veh, 0, tire_spring=PiecewiseLinear([0.0], [25.0], kt)),
           "wheel 1 tire spring", match="zero force at zero tire deflection")
    # negative between 0 and the knot: starts at 0, dips to -10 lb at 0.1 ft
    dip = PiecewiseLinear([0.0, 0.1], [0.0, -10.0], kt, kt)
    _fails(_wheel(veh, 1, tire_spring=dip), "wheel 2 tire spring", match=">= 0 at every")
    falling = PiecewiseLinear([0.0, 0.5], [0.0, 4000.0], kt, -100.0)
    _fails(_wheel(veh, 0, tire_spring=falling), "wheel 1 tire spring", match="last slope")
    weak = PiecewiseLinear([0.0, 0.01], [0.0, 81.0], kt, 0.0)  # tops out at 81 lb
    _fails(_wheel(veh, 0, tire_spring=weak), "wheel 1 tire spring",
           match="can carry its static load")


def test_dampers_must_dissipate(veh):
    d = veh.wheels[0].damper
    offset = dataclasses.replace(d, curve=PiecewiseLinear([0.0], [30.0], 166.0))
    _fails(_wheel(veh, 0, damper=offset), "wheel 1 damper", match="zero force at zero rate")
    backwards = dataclasses.replace(d, curve=PiecewiseLinear([0.0, 1.0], [0.0, -50.0],
                                                             166.0, -50.0))
    _fails(_wheel(veh, 0, damper=backwards), "wheel 1 damper", match="would add energy")
    flips = dataclasses.replace(d, curve=PiecewiseLinear([0.0, 1.0], [0.0, 100.0], 100.0, -5.0))
    _fails(_wheel(veh, 0, damper=flips), "wheel 1 damper", match="last slope")
    rebound = dataclasses.replace(d, curve=PiecewiseLinear([-1.0, 0.0], [-100.0, 0.0], -5.0,
                                                           100.0))
    _fails(_wheel(veh, 0, damper=rebound), "wheel 1 damper", match="first slope")
    _fails(_wheel(veh, 1, tire_damper=PiecewiseLinear([0.0], [0.0], -JEEP_CT)),
           "wheel 2 tire damper", match="turns it over")


def test_springs_that_cannot_carry_the_load(veh):
    # force falls in jounce
    falling = PiecewiseLinear([0.0, 0.8], [0.0, 1400.0], 1716.0, -10.0)
    _fails(_wheel(veh, 0, spring=falling), "wheel 1 spring", match="does not fall")
    # saturates at 400 lb; wheel 1 carries WS/2 * 40/84 = 645 lb by the moment balance
    weak = PiecewiseLinear([0.0, 0.25], [0.0, 400.0], 1600.0, 0.0)
    e = _fails(_wheel(veh, 0, spring=weak), "wheel 1 spring", match="never exceeds 400 lb")
    half = JEEP_WS / 2
    share = half * (-JEEP_X[1]) / (JEEP_X[0] - JEEP_X[1])
    assert f"about {share:.0f} lb" in str(e)
    # static deflection far past the jounce stop (100 x the weight)
    _fails(dataclasses.replace(veh, sprung_weight=jnp.asarray(100 * JEEP_WS)), "wheel 1 spring",
           match="far past its jounce stop")
    # the static point on a falling segment: 1000 lb preload falling at 1000 lb/ft, so
    # 645 lb is reached at 0.355 ft on the way down (an unstable equilibrium)
    preload = PiecewiseLinear([0.0, 1.0], [1000.0, 0.0], -1000.0, 50000.0)
    _fails(_wheel(_wheel(veh, 0, spring=preload), 1, spring=preload), "wheel 1 spring",
           match="no stable static position")


def test_static_state_must_be_one_a_run_can_start_from(veh):
    # 1e308 lb unsprung: the tires deflect ~3e303 ft under their static load
    _fails(dataclasses.replace(veh, wheels=tuple(dataclasses.replace(w, weight=jnp.asarray(
        2.5e307)) for w in veh.wheels)), "wheel 1 tire spring", match="beyond 100 ft")
    # a 1 lb/ft spring under ~645 lb deflects ~645 ft
    soft = PiecewiseLinear([0.0], [0.0], 1.0)
    _fails(_wheel(_wheel(veh, 0, spring=soft), 1, spring=soft), "wheel 1 spring",
           match="static suspension deflection")


def test_unstable_and_unexplained_static_messages(veh):
    # White-box: the two safety nets behind the named checks above.  A state matrix
    # with q'' = diag(4, -1, -1, -1) q: the heave mode grows at sqrt(4) = 2 /s.
    jac = np.block([[np.zeros((4, 4)), np.eye(4)], [np.diag([4.0, -1.0, -1.0, -1.0]),
                                                     np.zeros((4, 4))]])
    rate, (dof, field) = linear_modes.unstable_mode(jac, veh)
    assert rate == pytest.approx(2.0) and (dof, field) == ("body heave", "WS")
    assert linear_modes.unstable_mode(_hand_jacobian(1716.0, 166.0, JEEP_KT, JEEP_CT), veh) is None

    def err(expected, field, value=None):
        return InputError(expected, field=field)

    e = validate._no_static(veh, np.asarray(JEEP_X), 3.5, err)
    assert e.field == "static equilibrium" and "3.5 lb unbalanced" in str(e)


def test_sprocket_and_hitch():
    import vehicles

    tr = vehicles.tracked6()
    sp = tr.sprocket
    _fails(dataclasses.replace(tr, sprocket=dataclasses.replace(sp, clearance=jnp.asarray(0.0))),
           "SPRCL", match="clearance > 0")
    _fails(dataclasses.replace(tr, sprocket=dataclasses.replace(sp, rate=jnp.asarray(-1.0))),
           "SPRK")
    truck = vehicles.truck_tandem_hitch()
    h = truck.hitch
    _fails(dataclasses.replace(truck, hitch=dataclasses.replace(h, rate=jnp.asarray(-5.0))),
           "SRHT")
    _fails(dataclasses.replace(truck, hitch=dataclasses.replace(h, damping=jnp.asarray(-5.0))),
           "DRHT")


def test_validation_needs_a_concrete_single_vehicle(veh):
    with pytest.raises(InputError, match="concrete vehicle"):
        jax.jit(lambda v: validate.validate_vehicle(v).static_residual_lb)(veh)
    batch = jax.tree.map(lambda a: jnp.stack([a, a]), veh)
    with pytest.raises(InputError, match="not a batch"):
        validate.validate_vehicle(batch)


# -- vehicle validation: warnings ------------------------------------------------------


def test_warnings_name_the_field(veh):
    _warns(dataclasses.replace(veh, driver_x=jnp.asarray(9.0)), "XC", "half a wheelbase")
    _warns(dataclasses.replace(veh, driver_y=jnp.asarray(-8.0)), "YC", "above the CG")
    # 10 x the weight: 6770 lb per wheel needs 0.94 ft, past the 10 in (0.833 ft) stop
    _warns(dataclasses.replace(veh, sprung_weight=jnp.asarray(10 * JEEP_WS)), "wheel 1 spring",
           "rests on its jounce stop")
    sag = PiecewiseLinear([0.0, 0.5, 0.6], [0.0, 2500.0, 2400.0], 5000.0, 50000.0)
    _warns(_wheel(veh, 1, spring=sag), "wheel 2 spring", "negative slope")
    tr = __import__("vehicles").tracked6()
    far = dataclasses.replace(tr.sprocket, x=jnp.asarray(20.0))
    _warns(dataclasses.replace(tr, sprocket=far), "SPROC", "half a wheelbase")
    _warns(dataclasses.replace(tr, sprocket=dataclasses.replace(tr.sprocket, rate=jnp.asarray(
        0.0))), "SPRK", "never pushes")
    truck = __import__("vehicles").truck_tandem_hitch()
    _warns(dataclasses.replace(truck, hitch=dataclasses.replace(truck.hitch, x=jnp.asarray(
        -30.0))), "CGHT", "half a wheelbase")


# -- the time step ---------------------------------------------------------------------


def _hand_jacobian(k_s, c_s, k_t, c_t):
    """The jeep's state matrix from its free-body diagrams (tests/test_dynamics.py)."""
    m0, j0, mw = JEEP_WS / 2 / G, JEEP_J / 2, JEEP_WU / 4 / G
    x = np.array(JEEP_X)
    M = np.diag([m0, j0, mw, mw])
    K, C = np.zeros((4, 4)), np.zeros((4, 4))
    for mat, k, kt in ((K, k_s, k_t), (C, c_s, c_t)):
        for i in range(2):
            g = np.zeros(4)
            g[0], g[1], g[2 + i] = -1.0, -x[i], 1.0
            mat[0] -= k * g
            mat[1] -= k * x[i] * g
            mat[2 + i] += k * g
            mat[2 + i, 2 + i] += kt
    minv = np.linalg.inv(M)
    return np.block([[np.zeros((4, 4)), np.eye(4)], [-minv @ K, -minv @ C]])


def test_fastest_mode_equals_hand_linear_model():
    c_s = 166.0
    v = jeep(linear_damper=c_s)
    check = validate.validate_vehicle(v)
    static, stiff = check.modes
    # static: the 143 lb/in spring; stiffest: the 4200 lb/in jounce stop
    for mode, k_s in ((static, 143.0 * 12), (stiff, 4200.0 * 12)):
        lam = np.linalg.eigvals(_hand_jacobian(k_s, c_s, JEEP_KT, JEEP_CT))
        # static pitch (6.5 mrad) changes the moment arms by cos ~ 1 - 2e-5
        assert mode.rate == pytest.approx(np.abs(lam).max(), rel=1e-4)
        assert mode.freq_hz == pytest.approx(mode.rate / (2 * math.pi))
        assert mode.dof.startswith("wheel")
    assert check.fastest is stiff and stiff.rate > static.rate


def test_explicit_step_too_large_is_refused_with_the_numbers(veh):
    check = validate.validate_vehicle(veh)
    rate = check.fastest.rate
    with pytest.raises(InputError) as ei:
        validate.choose_time_step(veh, 2.0 / rate, check=check)
    msg = str(ei.value)
    assert ei.value.field == "dt"
    assert f"{rate / (2 * math.pi):.4g} Hz" in msg
    assert f"dt <= {1.0 / rate:.3g} s" in msg and "wheel 1" in msg
    assert validate.choose_time_step(veh, 0.99 / rate, check=check) == 0.99 / rate
    for bad in (0.0, -1e-3, float("nan"), "fast"):
        with pytest.raises(InputError, match="dt"):
            validate.choose_time_step(veh, bad, check=check)


def test_automatic_step_halves_until_accurate(veh):
    assert validate.choose_time_step(veh) == DEFAULT_DT  # 146 /s x 1 ms = 0.15
    # tires 1000 x stiffer: wheel hop sqrt((8.1e6 + 5e4) lb/ft / 3.19 slug) ~ 1.6e3 /s
    stiff = veh
    for i in range(2):
        stiff = _wheel(stiff, i, tire_spring=PiecewiseLinear([0.0], [0.0], 1000 * JEEP_KT))
    check = validate.validate_vehicle(stiff)
    with pytest.warns(ModelWarning, match="dt: step reduced"):
        dt = validate.choose_time_step(stiff, check=check)
    rate = check.fastest.rate
    m = round(math.log2(DEFAULT_DT / dt))
    assert dt == DEFAULT_DT / 2**m
    assert rate * dt <= 1.0 < rate * 2 * dt
    # and a mode beyond the floor is a data error naming the dominant dof's field
    light = _wheel(stiff, 0, weight=jnp.asarray(1e-4))
    with pytest.raises(InputError) as ei:
        validate.choose_time_step(light)
    assert ei.value.field == "MW(1)" and "floor" in str(ei.value)


def test_ride_uses_the_checked_step(veh):
    stiff = _wheel(_wheel(veh, 0, tire_spring=PiecewiseLinear([0.0], [0.0], 1000 * JEEP_KT)),
                   1, tire_spring=PiecewiseLinear([0.0], [0.0], 1000 * JEEP_KT))
    ter = Terrain(np.zeros(3), 1.0)
    with pytest.warns(ModelWarning, match="step reduced"):
        res = ridejax.ride(stiff, ter, 30.0)
    assert res.trajectory.dt < DEFAULT_DT
    with pytest.raises(InputError, match="dt"):
        ridejax.ride(stiff, ter, 30.0, dt=DEFAULT_DT)


# -- terrain validation ----------------------------------------------------------------


def test_terrain_shorter_than_wheelbase_warns_and_runs(veh):
    short = Terrain(np.zeros(3), 1.0, name="SHORT")  # 2 ft, wheelbase 7 ft
    with pytest.warns(ModelWarning, match="shorter than the wheelbase") as rec:
        validate.validate_terrain(short, vehicle=veh)
    assert "extended level" in str(rec[0].message)
    with pytest.warns(ModelWarning, match="shorter than the wheelbase"):
        res = ridejax.ride(veh, short, 10.0)
    wheelbase = (44.0 + 40.0) / 12.0
    assert res.length_of_run_s == pytest.approx((2.0 + wheelbase + 4.0) / (10 * MPH))


def test_terrain_errors_name_the_point(veh):
    z = np.zeros(120)
    z[60] = 17.0 * INCH  # taller than the 16 in wheel radius
    with pytest.raises(InputError) as ei:
        validate.validate_terrain(Terrain(z, INCH), vehicle=veh, file="t.ter")
    assert ei.value.field == "ATAB(61)" and "16 in" in str(ei.value)
    z[60] = 15.9 * INCH
    validate.validate_terrain(Terrain(z, INCH), vehicle=veh)
    # a uniform 40-degree grade passes; a 50-degree one trips the same check
    s = np.arange(200) * 0.1
    validate.validate_terrain(Terrain(np.tan(np.radians(40)) * s, 0.1), vehicle=veh)
    with pytest.raises(InputError, match="ATAB"):
        validate.validate_terrain(Terrain(np.tan(np.radians(50)) * s, 0.1), vehicle=veh)
    cliff = np.concatenate([np.full(50, 20.0), np.zeros(50)])
    with pytest.raises(InputError) as ei:
        validate.validate_terrain(Terrain(cliff, INCH), vehicle=veh)
    assert ei.value.field == "ATAB(51)" and "cliff" in str(ei.value)
    with pytest.raises(InputError) as ei:
        validate.validate_terrain(Terrain(np.array([0.0, 2e4, 0.0]), 1.0))
    assert ei.value.field == "ATAB(2)"


def test_terrain_size_limits(veh):
    with pytest.raises(InputError) as ei:
        validate.validate_terrain(Terrain(np.zeros(3), 6e5))  # 1.2e6 ft
    assert ei.value.field == "DISINC" and "NTER x DISINC" in str(ei.value)
    # a 1e-4 in wheel on a 1e5 ft, 1 ft profile: 1e5 x ceil(1 / (1e-4 in / 32)) points
    tiny = dataclasses.replace(veh, tire_diameter=jnp.asarray(1e-4 * INCH))
    with pytest.raises(InputError) as ei:
        validate.validate_terrain(Terrain(np.zeros(100_001), 1.0), vehicle=tiny)
    assert ei.value.field == "DIAM" and "bridged profile" in str(ei.value)


def test_catalog_terrains_pass_for_the_jeep(veh):
    for name in ("BUMP6", "BUMPS3", "LEVELRD", "ROUND12", "ROUND3", "ROUND6", "ROUND8"):
        assert validate.validate_terrain(ridejax.load_terrain(name), vehicle=veh) == ()


def test_run_too_long_and_bad_speed(veh):
    ter = ridejax.load_terrain("LEVELRD")
    with pytest.raises(InputError) as ei:
        ridejax.ride(veh, ter, 1e-6)
    assert ei.value.field == "run length"
    for bad in (0.0, -5.0, float("nan"), "fast"):
        with pytest.raises(InputError, match="speed"):
            ridejax.ride(veh, ter, bad)


# -- divergence ------------------------------------------------------------------------


def _traj(n=20, nw=2, **bad) -> Trajectory:
    ts = jnp.arange(n) * 0.01
    q = np.zeros((n, 2 + nw))
    a = np.zeros((n, 2 + nw))
    drv = np.zeros(n)
    for key, (i, j, val) in bad.items():
        {"q": q, "a": a}[key][i, j] = val
    return Trajectory(ts=ts, q=jnp.asarray(q), v=jnp.zeros((n, 2 + nw)), a=jnp.asarray(a),
                      road=jnp.zeros((n, nw)), driver_accel=jnp.asarray(drv),
                      valid=jnp.arange(n) < n - 3, length_of_run=jnp.asarray(0.16),
                      speed=jnp.asarray(1.0), static_residual=jnp.asarray(0.0), dt=0.01)


def test_run_status_finds_the_first_bad_sample():
    s = validate.run_status(_traj())
    assert bool(s.ok) and int(s.first_bad_index) == -1 and math.isinf(s.first_bad_time_s)
    cases = [
        (dict(a=(7, 2, np.nan)), validate.NONFINITE, "wheel 1 acceleration"),
        (dict(a=(7, 0, 1001 * G)), validate.ACCELERATION, "CG vertical acceleration (g)"),
        (dict(q=(7, 3, 101.0)), validate.DISPLACEMENT, "wheel 2 height above the ground"),
        (dict(q=(7, 1, 1.6)), validate.ANGLE, "body pitch"),
    ]
    for bad, reason, quantity in cases:
        tr = _traj(**bad)
        s = validate.run_status(tr)
        assert not bool(s.ok) and int(s.first_bad_index) == 7 and int(s.reason) == reason
        assert float(s.first_bad_time_s) == pytest.approx(0.07)
        with pytest.raises(SimulationError) as ei:
            validate.check_run(tr, run=4, label="20 mph")
        assert ei.value.run == 4 and ei.value.time_s == pytest.approx(0.07)
        assert quantity in str(ei.value) and "run 4 (20 mph) diverged at t = 0.07 s" in str(
            ei.value)
    # a bad sample in the invalid (padded) tail does not count
    assert bool(validate.run_status(_traj(a=(18, 0, np.inf))).ok)
    # just below every limit is fine
    edge = _traj(a=(5, 0, 999 * G), q=(6, 2, 99.0))
    assert bool(validate.run_status(edge).ok)


def test_run_status_vmaps_and_failures_name_the_run():
    trajs = [_traj(), _traj(a=(9, 3, np.nan)), _traj(), _traj(q=(4, 0, -500.0))]
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *trajs)
    status = jax.jit(jax.vmap(validate.run_status))(batch)
    assert np.asarray(status.ok).tolist() == [True, False, True, False]
    got = validate.failures(status, labels=["5 mph", "10 mph", "15 mph", "20 mph"])
    assert [(k, round(t, 6)) for k, t, _ in got] == [(1, 0.09), (3, 0.04)]
    assert got[0][2].startswith("10 mph: a non-finite")


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_real_divergence_is_caught_with_its_time(veh):
    # The jeep's fastest mode at static is 52.8 /s (the hand model above): at dt = 0.1 s,
    # |lambda| dt = 5.3 and RK4's amplification |R(5.3 i)| = |1 + z + ... + z^4/24| ~ 28
    # per step (the stability region ends near 2.8): the mode grows from round-off.
    road = make_road(veh, ridejax.load_terrain("BUMPS3"))
    lam = np.linalg.eigvals(_hand_jacobian(143.0 * 12, 166.0, JEEP_KT, JEEP_CT))
    z = 0.1 * lam[np.argmax(np.abs(lam))]
    assert abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) > 10
    tr = simulate(veh, road, 10 * MPH, dt=0.1, n_steps=100)
    status = validate.run_status(tr)
    assert not bool(status.ok)
    with pytest.raises(SimulationError, match=r"diverged at t = .* s \(sample"):
        validate.check_run(tr)
    # a lean trajectory (save="driver", what sweeps keep) is checked on the driver's
    # acceleration alone
    lean = dataclasses.replace(tr, q=None, v=None, a=None, road=None)
    s = validate.run_status(lean)
    assert not bool(s.ok) and int(s.reason) in (validate.NONFINITE, validate.ACCELERATION)
    with pytest.raises(SimulationError, match="driver vertical acceleration"):
        validate.check_run(lean)


def test_ride_raises_instead_of_returning_nan(veh):
    z = np.zeros(120)
    z[60] = 20 * 16.0 * INCH  # a 27 ft spike: refused by validation...
    ter = Terrain(z, INCH)
    with pytest.raises(InputError, match="ATAB"):
        ridejax.ride(veh, ter, 10.0)
    # ...and, unvalidated, the run is caught diverging (the wheel is flung at > 1000 g)
    with pytest.raises(SimulationError) as ei:
        ridejax.ride(veh, ter, 10.0, validate=False)
    assert "diverged at t =" in str(ei.value) and ei.value.time_s > 0


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_batch_keeps_good_runs_and_flags_the_bad_one(veh):
    good = Terrain(np.zeros(120), INCH)
    z = np.zeros(120)
    z[60] = 20 * 16.0 * INCH
    bad = Terrain(z, INCH)
    roads = [make_road(veh, t) for t in (good, bad, good)]
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *roads)
    sim = jax.vmap(lambda r: simulate(veh, r, 10 * MPH, n_steps=900))
    trajs = sim(batch)
    status = jax.vmap(validate.run_status)(trajs)
    assert np.asarray(status.ok).tolist() == [True, False, True]
    drv = np.asarray(trajs.driver_accel)
    assert np.all(np.isfinite(drv[[0, 2]])) and np.max(np.abs(drv[[0, 2]])) < 1e-6 * G
    assert [k for k, _, _ in validate.failures(status)] == [1]


# -- files -----------------------------------------------------------------------------


def test_atomic_write_leaves_old_file_on_interrupt(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old")
    for exc in (RuntimeError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with _io.atomic_open(p) as fh:
                fh.write("partial new conte")
                raise exc
        assert p.read_text() == "old"
        assert sorted(x.name for x in tmp_path.iterdir()) == ["out.txt"]
    _io.atomic_write_text(p, "new\n")
    assert p.read_text() == "new\n"
    _io.atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE((tmp_path / "b.bin").stat().st_mode) == 0o666 & ~umask


def test_atomic_writers_refuse_read_only_and_missing_folders(tmp_path):
    p = tmp_path / "input.veh"
    p.write_text("keep")
    p.chmod(0o444)
    with pytest.raises(InputError, match="read-only"):
        _io.atomic_write_text(p, "x")
    assert p.read_text() == "keep"
    with pytest.raises(InputError, match="output folder"):
        _io.atomic_write_text(tmp_path / "no" / "such.txt", "x")
    with pytest.raises(InputError, match="not one of the command's inputs"):
        _io.refuse_overwrite(p, tmp_path / "other", p)
    _io.refuse_overwrite(tmp_path / "new.npz", p)


def test_atomic_savefig_and_savez(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = _io.atomic_savefig(fig, tmp_path / "plot.png", dpi=50)
    plt.close(fig)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _io.atomic_savez(tmp_path / "a.npz", x=np.arange(3))
    assert _io.load_npz(tmp_path / "a.npz")["x"].tolist() == [0, 1, 2]
    with pytest.raises(InputError, match="pickles"):
        _io.atomic_savez(tmp_path / "o.npz", x=np.array([None], dtype=object))


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_inputs_are_never_written(tmp_path, capsys):
    veh = tmp_path / "jeep.veh"
    ter = tmp_path / "bumps.ter"
    shutil.copy(builtin_vehicle_path("m151a1"), veh)
    shutil.copy(TERRAINS / "BUMPS3.ter", ter)
    for p in (veh, ter):
        p.chmod(0o444)
    before = {p: (_sha(p), p.stat().st_mtime_ns) for p in (veh, ter)}
    out = tmp_path / "run.npz"
    assert cli.main(["ride", str(veh), str(ter), "--speed", "10", "--out", str(out),
                     "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["record_file"] == str(out)
    rec = ridejax.load_record(out)
    assert rec["record"].shape[1] == 6 + 4 * 2
    read_vehicle(veh)
    read_terrain(ter)
    # an output named after an input is refused, and the input survives
    assert cli.main(["ride", str(veh), str(ter), "--out", str(veh)]) == 2
    assert "not one of the command's inputs" in capsys.readouterr().err
    with pytest.raises(InputError):
        write_vehicle(read_vehicle(veh), veh)
    after = {p: (_sha(p), p.stat().st_mtime_ns) for p in (veh, ter)}
    assert after == before


_WRITERS = {"savefig", "write_text", "write_bytes", "to_csv", "savez", "savez_compressed",
            "save", "fdopen", "tofile"}


def _write_calls(tree):
    """``(call node, what)`` for every call that writes a file, and every ``np.load``."""
    import ast

    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name == "load" and isinstance(f, ast.Attribute) and getattr(f.value, "id", "") in (
                "np", "numpy"):
            yield node, "np.load"
        elif name in _WRITERS:
            yield node, name
        elif name == "open":
            modes = [a for a in node.args[1:2]] + [k.value for k in node.keywords
                                                   if k.arg == "mode"]
            if isinstance(f, ast.Attribute):  # Path.open("w")
                modes = [a for a in node.args[:1]] + modes
            for m in modes:
                if isinstance(m, ast.Constant) and isinstance(m.value, str) and set(
                        m.value) & set("wax+"):
                    yield node, "open for writing"


# Functions that re-point the standard streams at descriptors (a duplicate of standard
# output, /dev/null): they open streams, not files a command writes.
_STREAM_ROUTING = {("ridejax/commands/_shared.py", "_route_output")}


def _to_memory(call, owner, ast) -> bool:
    """The call writes into a name bound to ``io.BytesIO()`` / ``io.StringIO()`` (a
    buffer that is then written with ridejax._io)."""
    if owner is None or not call.args or not isinstance(call.args[0], ast.Name):
        return False
    target = call.args[0].id
    for n in ast.walk(owner):
        if isinstance(n, ast.Assign) and any(getattr(t, "id", None) == target
                                             for t in n.targets):
            v = n.value
            if isinstance(v, ast.Call) and getattr(v.func, "attr", "") in ("BytesIO",
                                                                             "StringIO"):
                return True
    return False


def test_write_audit_sees_bare_writes():
    import ast

    src = ("def f(p, fig, df):\n    open(p, 'w').write('x')\n    Path(p).open('wb')\n"
           "    fig.savefig(p)\n    df.to_csv(p)\n    np.load(p)\n    open(p).read()\n")
    found = sorted(_write_calls(ast.parse(src)), key=lambda cw: cw[0].lineno)
    assert [w for _, w in found] == [
        "open for writing", "open for writing", "savefig", "to_csv", "np.load"]


def test_no_pickles_and_no_bare_writes_in_the_package():
    """Every np.load passes allow_pickle=False; every write is temp-file-and-rename.

    A static audit of the package source (``ast``): a call that writes a file
    (``savefig``, ``write_text``, ``np.savez``, ``open(..., "w")``, ...) must sit in a
    function that also calls ``os.replace`` (the temporary-file-then-rename pattern,
    as :mod:`ridejax._io` does), and every ``np.load`` must say ``allow_pickle=False``.
    The failure lists file, line and function, so a new writer is caught in review.
    """
    import ast

    offenders = []
    for path in sorted((REPO / "ridejax").rglob("*.py")):
        tree = ast.parse(path.read_text())
        funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef,
                                                               ast.AsyncFunctionDef))]
        for call, what in _write_calls(tree):
            owner = None
            for fn in funcs:
                if fn.lineno <= call.lineno <= (fn.end_lineno or fn.lineno):
                    if owner is None or fn.lineno > owner.lineno:
                        owner = fn
            where = f"{path.relative_to(REPO)}:{call.lineno} ({owner.name if owner else '-'})"
            if what == "np.load":
                ok = any(k.arg == "allow_pickle" and isinstance(k.value, ast.Constant)
                         and k.value.value is False for k in call.keywords)
                if not ok:
                    offenders.append(f"{where}: np.load without allow_pickle=False")
                continue
            renames = owner is not None and any(
                isinstance(n, ast.Attribute) and n.attr == "replace"
                and getattr(n.value, "id", "") == "os" for n in ast.walk(owner))
            streams = owner is not None and (
                str(path.relative_to(REPO)), owner.name) in _STREAM_ROUTING
            if not renames and not streams and not _to_memory(call, owner, ast):
                offenders.append(f"{where}: {what} not through ridejax._io")
    assert not offenders, "write atomically with ridejax._io:\n" + "\n".join(offenders)


# -- the command line ------------------------------------------------------------------


def test_cli_input_error_is_one_or_two_lines(tmp_path, capsys):
    bad = tmp_path / "bad.veh"
    bad.write_text(_card(2, "      -inf" + JEEP_LINES[1][10:]))
    assert cli.main(["ride", str(bad)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) <= 2 and "Traceback" not in err
    assert "WS" in err and "card 2" in err and str(bad) in err
    with pytest.raises(InputError):
        cli.main(["--debug", "ride", str(bad)])


def test_cli_other_failures(monkeypatch, capsys):
    from ridejax.commands import ride as ride_cmd

    def boom(args):
        raise ZeroDivisionError("a bug\nover two lines")

    monkeypatch.setattr(ride_cmd, "run", boom)
    with pytest.raises(ZeroDivisionError):  # under pytest the bug is not hidden
        cli.main(["ride"])
    monkeypatch.delenv("PYTEST_CURRENT_TEST", raising=False)
    monkeypatch.delenv("RIDEJAX_DEBUG", raising=False)
    assert cli.main(["ride"]) == 1
    err = capsys.readouterr().err
    assert err == ("ridejax ride: internal error: ZeroDivisionError: a bug over two lines "
                   "(run with --debug for details)\n")

    def diverged(args):
        raise SimulationError("the run diverged at t = 1 s", time_s=1.0)

    monkeypatch.setattr(ride_cmd, "run", diverged)
    assert cli.main(["ride"]) == 3
    assert capsys.readouterr().err == "ridejax ride: error: the run diverged at t = 1 s\n"

    def warns(args):
        warnings.warn("XC: the driver\nis far", ModelWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(ride_cmd, "run", warns)
    assert cli.main(["ride"]) == 0
    assert capsys.readouterr().err == "ridejax ride: warning: XC: the driver is far\n"


def test_cli_ctrl_c_exits_130():
    code = (
        "import sys, time, ridejax.run as r\n"
        "def slow(*a, **k):\n"
        "    print('ready', flush=True); time.sleep(60)\n"
        "r.ride = slow\n"
        "from ridejax.cli import main\n"
        "sys.exit(main(['ride']))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_CURRENT_TEST"}
    # A child inherits an ignored SIGINT (pytest-xdist workers ignore it), and Python
    # then keeps ignoring it: give the child a terminal's default, as a user's shell does.
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=REPO,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == "ridejax ride: interrupted"
    assert "Traceback" not in err


def test_cli_end_to_end_bad_file(tmp_path):
    bad = tmp_path / "bad.ter"
    bad.write_text(_terrain_text(9, ["0."] * 7))
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_CURRENT_TEST"}
    proc = subprocess.run([sys.executable, "-m", "ridejax.cli", "ride", "m151a1", str(bad)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) <= 2 and "NTER" in lines[0] and "Traceback" not in proc.stderr

