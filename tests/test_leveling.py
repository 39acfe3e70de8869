"""Zero-pitch leveling and the data check.

Independent checks: the leveled vehicle's static state comes from
``ridejax.equilibrium.static_equilibrium`` and ``dynamics.suspension_deflections``
(not from the leveling code); the jeep's static loads, deflections and pitch are worked
out by hand from the reading notes' numbers (a two-wheel vehicle is statically
determinate).
"""

from __future__ import annotations

import dataclasses
import io

import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax import cards, catalog, cli
from ridejax.bcret import CurveData, WheelData, assemble
from ridejax.datacheck import CheckResult, data_check
from ridejax.dynamics import suspension_deflections
from ridejax.equilibrium import solve_static
from ridejax.errors import InputError
from ridejax.leveling import level_vehicle
from ridejax.units import INCH

TRAVEL_IN = (5.0, 4.0)


def static(vehicle):
    # The package's shared compiled static solve (ridejax.equilibrium.solve_static, one
    # program per vehicle layout); it holds none of the leveling logic.
    q, res = solve_static(vehicle)
    d, _ = suspension_deflections(q, jnp.zeros_like(q), vehicle)
    return np.asarray(q), np.asarray(d), float(res)


def travel_in(vehicle, d):
    return np.array([(float(w.spring.x[-1]) - d[i]) / INCH for i, w in enumerate(vehicle.wheels)])


@pytest.fixture(scope="module")
def jeep():
    return ridejax.load_vehicle("m151a1")


@pytest.fixture(scope="module")
def leveled(jeep):
    return level_vehicle(jeep, [t * INCH for t in TRAVEL_IN])


def hand_jeep_static():
    """The jeep at rest, by hand: statics for the spring loads, then each curve."""
    half_ws, x1, x2 = 2710 / 2, 3.667, -3.333  # lb; ft, as the file prints them
    f1 = half_ws * (-x2) / (x1 - x2)
    f2 = half_ws * x1 / (x1 - x2)
    d = np.array([f1, f2]) / 1716.0  # both on the 143 lb/in segment (below the 10 in stop)
    w = -(np.array([f1, f2]) + 102.5) / 8100.0  # wheel heights: tire deflection under F + m g
    att = w - d  # hull heights above the wheels
    pitch = np.arcsin((att[0] - att[1]) / (x1 - x2))
    return np.array([f1, f2]), d, pitch


def test_hand_static_state_of_the_jeep(jeep):
    # Guards the hand model used below against the equilibrium solver.
    f, d_hand, pitch = hand_jeep_static()
    q, d, res = static(jeep)
    assert res < 1e-8
    np.testing.assert_allclose(d, d_hand, rtol=1e-12)
    assert float(q[1]) == pytest.approx(pitch, rel=1e-10)


def test_leveled_static_pitch_is_zero(leveled):
    q, _, res = static(leveled)
    assert res < 1e-8
    assert abs(float(q[1])) < 1e-6
    # Newton converges far below the 1e-6 rad the issue asks for.
    assert abs(float(q[1])) < 1e-12


def test_leveled_travel_is_the_requested_travel(leveled):
    _, d, _ = static(leveled)
    np.testing.assert_allclose(travel_in(leveled, d), TRAVEL_IN, rtol=0, atol=1e-9)


def test_leveling_keeps_the_static_loads_and_slopes(jeep, leveled):
    f_hand, _, _ = hand_jeep_static()
    _, d, _ = static(leveled)
    forces = [float(w.spring(d[i])) for i, w in enumerate(leveled.wheels)]
    np.testing.assert_allclose(forces, f_hand, rtol=1e-12)
    for a, b in zip(jeep.wheels, leveled.wheels, strict=True):
        np.testing.assert_allclose(a.spring.segment_slopes, b.spring.segment_slopes, rtol=1e-12)
    # Deflections at the leveled state: the tires' static deflections differ by
    # (F2 - F1) / 8100 ft, split evenly either side of zero.
    half = (f_hand[1] - f_hand[0]) / 8100.0 / 2.0
    np.testing.assert_allclose(d, [half, -half], rtol=1e-9)
    assert leveled.leveled and not jeep.leveled


def test_leveled_file_has_the_flag_and_reads_back_level(leveled, tmp_path):
    path = cards.write_vehicle(leveled, tmp_path / "lev.veh")
    card2 = path.read_text().splitlines()[1]
    assert card2[59] == "1" and len(card2.rstrip()) == 60
    back = cards.read_vehicle(path)
    assert back.leveled
    q, d, _ = static(back)
    # 10-column fields hold ~8 significant digits: intercepts of ~2e4 lb to 1e-3 lb move
    # the knots by ~1e-3 / 48684 ft ~ 3e-7 in; the pitch follows at ~1e-9 rad.
    assert abs(float(q[1])) < 1e-6
    np.testing.assert_allclose(travel_in(back, d), TRAVEL_IN, atol=1e-6)


def _three_wheeler():
    """Statically indeterminate: three wheels, different springs and tires."""
    def spring(k_lb_in, stop_in):
        return CurveData(k_lb_in * 12, ((0.0, 0.0), (stop_in * INCH, k_lb_in * stop_in)),
                         8000 * 12)

    wheels = [
        WheelData(x=90 * INCH, spring=spring(300, 9), damper="none", tire_rate=1500 * 12,
                  tire_damping=0.0),
        WheelData(x=-20 * INCH, spring=spring(450, 8), damper="none", tire_rate=2000 * 12,
                  tire_damping=0.0),
        WheelData(x=-70 * INCH, spring=spring(500, 10), damper="none", tire_rate=2500 * 12,
                  tire_damping=0.0),
    ]
    return assemble(name="THREE", sprung_weight=9000.0, unsprung_weight=900.0,
                    pitch_inertia=6000.0, driver_x=0.0, driver_y=0.0, wheels=wheels,
                    rolling_radius=0.0)


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_indeterminate_vehicle_levels():
    v = _three_wheeler()
    q0, _, _ = static(v)
    assert abs(q0[1]) > 1e-3  # pitched before
    want = (4.0, 5.0, 6.0)
    lv = level_vehicle(v, [t * INCH for t in want])
    q, d, res = static(lv)
    assert res < 1e-8 and abs(float(q[1])) < 1e-6
    np.testing.assert_allclose(travel_in(lv, d), want, atol=1e-9)


def test_tandem_vehicle_levels():
    spring = CurveData(600 * 12, ((0.0, 0.0), (6 * INCH, 3600.0)), 9000 * 12)
    wheels = [WheelData(x=110 * INCH, spring=spring, damper="none", tire_rate=4000 * 12,
                        tire_damping=0.0)]
    wheels += [WheelData(x=x * INCH, spring=None, damper="none") for x in (-60, -110)]
    v = assemble(name="TANDEM", sprung_weight=30000.0, unsprung_weight=3000.0,
                 pitch_inertia=90000.0, driver_x=0.0, driver_y=0.0, wheels=wheels,
                 tandems=[(1, 500.0)], rolling_radius=0.0)
    lv = level_vehicle(v, 3.0 * INCH)
    q, d, _ = static(lv)
    assert abs(float(q[1])) < 1e-6 and abs(float(q[-1])) < 1e-6  # hull and beam level
    np.testing.assert_allclose(travel_in(lv, d), [3.0, 3.0, 3.0], atol=1e-9)


@pytest.mark.parametrize("travel, field", [([5 * INCH, 0.0], "wheel 2 travel"),
                                           ([1.0, 1.0, 1.0], "travel"),
                                           ([30 * INCH, 4 * INCH], "wheel 1 travel")])
def test_bad_travel_is_refused(jeep, travel, field):
    # 30 in puts the static point at -20 in: the jeep's curve is still rising there (143
    # lb/in below 0), so use a curve flat below zero to see the refusal.
    v = jeep
    if travel[0] == 30 * INCH:
        flat = ridejax.PiecewiseLinear([0.0, 10 / 12], [0.0, 1430.0], 0.0, 50400.0)
        v = dataclasses.replace(jeep, wheels=tuple(dataclasses.replace(w, spring=flat)
                                                   for w in jeep.wheels))
    with pytest.raises(InputError) as e:
        level_vehicle(v, travel)
    assert e.value.field == field


def test_one_segment_spring_cannot_be_leveled(jeep):
    line = ridejax.PiecewiseLinear([0.0], [0.0], 1716.0)
    v = dataclasses.replace(jeep, wheels=tuple(dataclasses.replace(w, spring=line)
                                               for w in jeep.wheels))
    with pytest.raises(InputError, match="jounce stop"):
        level_vehicle(v, 4 * INCH)


# -- the data check -------------------------------------------------------------------


def test_data_check_verdict_for_the_jeep(jeep):
    f, d, pitch = hand_jeep_static()
    res = data_check(jeep)
    assert res.t[-1] == pytest.approx(3.8) and res.settled and not res.level
    assert res.final_pitch_rad == pytest.approx(pitch, rel=1e-9)
    np.testing.assert_allclose(res.travel_in, (10 * INCH - d) / INCH, rtol=1e-9)
    text = res.verdict()
    assert f"nose up by {np.degrees(pitch):.3f} deg ({pitch:.3e} rad)" in text
    assert f"wheel 1 {(10 * INCH - d[0]) / INCH:.2f} in" in text


def _png_ok(path):
    import matplotlib.image as mpimg

    assert path.stat().st_size > 5000
    img = mpimg.imread(path)
    assert img.ndim == 3 and float(np.var(img[..., :3])) > 1e-3


def test_cli_level_then_check(tmp_path, monkeypatch, capsys):
    src = catalog.builtin_vehicle_path("m151a1")
    out = tmp_path / "lev.veh"
    assert cli.main(["level", str(src), "--travel", "5,4", "-o", str(out)]) == 0
    assert "LEVELED VEHICLE WRITTEN" in capsys.readouterr().out
    assert out.read_text().splitlines()[1][59] == "1"
    png = tmp_path / "check.png"
    assert cli.main(["check", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "(leveled file)" in text and "settles level" in text
    assert "wheel 1 5.00 in, wheel 2 4.00 in" in text
    _png_ok(png)


def test_cli_level_asks_for_travel(tmp_path, monkeypatch, capsys):
    out = tmp_path / "lev.veh"
    monkeypatch.setattr("sys.stdin", io.StringIO("5\n4\n"))
    assert cli.main(["level", "m151a1", "-o", str(out)]) == 0
    q, d, _ = static(cards.read_vehicle(out))
    np.testing.assert_allclose(travel_in(cards.read_vehicle(out), d), TRAVEL_IN, atol=1e-6)
    # Written with the spaced writer: every 10-column field starts with a blank (the
    # shifted curves' numbers would otherwise run together).
    for line in out.read_text().splitlines()[5:]:
        assert all(line[k] == " " for k in range(0, len(line), 10)), line


def test_cli_level_piped_wrong_travel_stops(tmp_path, monkeypatch, capsys):
    # Piped: asking again would take wheel 2's answer for wheel 1; it stops instead.
    out = tmp_path / "lev.veh"
    monkeypatch.setattr("sys.stdin", io.StringIO("0\n5\n4\n"))
    assert cli.main(["level", "m151a1", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "standard input line 1" in err and "WHEEL 1" in err and "must be > 0 in" in err
    assert not out.exists()


def test_travel_reasked_at_a_terminal():
    from ridejax.bcret import Asker
    from ridejax.commands.create import ask_travel

    answers = iter(["0", "5", "five", "4"])
    said: list[str] = []
    a = Asker(lambda prompt: next(answers), said.append)
    assert ask_travel(a, 2) == [5.0, 4.0]
    assert sum("must be > 0" in s for s in said) == 1
    assert sum("is not a number" in s for s in said) == 1


def test_springs_that_cannot_carry_the_vehicle():
    # 10 lb/in to 2 in, then flat at 20 lb: far below the ~680 lb each spring must carry.
    weak = CurveData(120.0, ((0.0, 0.0), (2 * INCH, 20.0)), 0.0)
    wheels = [WheelData(x=44 * INCH, spring=weak, damper="none", tire_rate=8100.0,
                        tire_damping=0.0),
              WheelData(x=-40 * INCH, spring=None, damper="none")]
    v = assemble(name="WEAK", sprung_weight=2710.0, unsprung_weight=410.0, pitch_inertia=719.0,
                 driver_x=0.0, driver_y=0.0, wheels=wheels, rolling_radius=0.0)
    with pytest.raises(InputError, match="static equilibrium"):
        level_vehicle(v, 3 * INCH)
    res = CheckResult(vehicle_name="WEAK", t=np.zeros(2), pitch_rad=np.full(2, np.nan),
                      z_ft=np.full(2, np.nan), travel_in=np.full(2, np.nan), settled=False,
                      leveled=False, static_residual_lb=float("nan"), weight_lb=3120.0)
    assert "NO STATIC EQUILIBRIUM" in res.verdict() and "settles" not in res.verdict()


# -- the 1978 start -------------------------------------------------------------------

# The jeep with a knee in its springs at 690 lb, between the average static load
# (2710 / 4 = 677.5 lb) and the rear wheel's (709.8 lb): 143 lb/in below, 286 lb/in
# above.  Everything in ft, lb, s.
KNEE_LB = 690.0
_DAMPER = CurveData(0.0, ((-2.9, -480.0), (0.0, 0.0), (1.2, 200.0)), 0.0)


def knee_vehicle():
    spring = CurveData(1716.0, ((0.0, 0.0), (KNEE_LB / 1716.0, KNEE_LB)), 3432.0)
    wheels = [WheelData(x=44 * INCH, spring=spring, damper=_DAMPER, tire_rate=8100.0,
                        tire_damping=9.0),
              WheelData(x=-40 * INCH, spring=None, damper=None)]
    return assemble(name="KNEE", sprung_weight=2710.0, unsprung_weight=410.0,
                    pitch_inertia=719.0, driver_x=0.0, driver_y=0.0, wheels=wheels,
                    rolling_radius=0.0)


def hand_knee_states():
    """(q_1978, q_exact) by hand: statics gives the spring loads (two wheels), then the
    average-load line (F = 1716 d) or the real curve for each deflection."""
    x1, x2 = 44 / 12, -40 / 12
    f = np.array([1355 * (-x2) / (x1 - x2), 1355 * x1 / (x1 - x2)])  # 645.2, 709.8 lb
    w = -(f + 102.5) / 8100.0  # wheel heights: the tires carry F + the wheel's weight
    d78 = f / 1716.0
    dex = np.where(f <= KNEE_LB, f / 1716.0, KNEE_LB / 1716.0 + (f - KNEE_LB) / 3432.0)
    out = []
    for d in (d78, dex):
        h = w - d
        th = np.arcsin((h[0] - h[1]) / (x1 - x2))
        out.append(np.array([h[0] - x1 * np.sin(th), th, *w]))
    return out


def test_1978_start_is_the_average_load_linearisation_by_hand():
    from ridejax.datacheck import start_1978

    q78, qex = hand_knee_states()
    v = knee_vehicle()
    np.testing.assert_allclose(start_1978(v), q78, rtol=1e-9, atol=1e-12)
    q, _, _ = static(v)
    np.testing.assert_allclose(q, qex, rtol=1e-9, atol=1e-12)
    assert abs(q78[1] - qex[1]) > 5e-4  # the two starts differ by ~0.05 deg


def test_data_check_from_the_1978_start_settles_to_the_equilibrium():
    q78, qex = hand_knee_states()
    res = data_check(knee_vehicle(), start="1978")
    assert res.start == "1978"
    assert res.z_ft[0] == pytest.approx(q78[0], rel=1e-9)
    assert res.pitch_rad[0] == pytest.approx(q78[1], rel=1e-9)
    # Not flat: it moves from the 1978 start to the exact equilibrium, damped by the
    # jeep's shock absorbers, within the 3.8 s.
    assert abs(res.pitch_rad[-1] - qex[1]) < 1e-3 * abs(q78[1] - qex[1])
    assert abs(res.z_ft[-1] - qex[0]) < 1e-3 * abs(q78[0] - qex[0])
    text = res.verdict()
    assert "from the 1978 start" in text
    assert f"{np.degrees(q78[1] - qex[1]):+.4f} deg pitch" in text
    assert f"{(q78[0] - qex[0]) / INCH:+.3f} in CG height" in text
    # The ordinary check starts at the equilibrium (flat) and states the same offset.
    flat = data_check(knee_vehicle())
    assert np.ptp(flat.pitch_rad) < 1e-12 and flat.pitch_rad[0] == pytest.approx(qex[1])
    assert f"{np.degrees(q78[1] - qex[1]):+.4f} deg pitch" in flat.verdict()


def test_jeep_1978_start_coincides(jeep):
    # Both static loads (645 and 710 lb) are on the 143 lb/in segment with the average.
    res = data_check(jeep, start="1978")
    assert "coincides with the exact static equilibrium" in res.verdict()
    f, d, pitch = hand_jeep_static()
    assert np.ptp(res.pitch_rad) < 1e-9 and res.final_pitch_rad == pytest.approx(pitch,
                                                                                 rel=1e-9)


def test_cli_check_start_1978(tmp_path, monkeypatch, capsys):
    import json

    veh = tmp_path / "knee.veh"
    cards.write_vehicle(knee_vehicle(), veh)
    assert cli.main(["check", str(veh), "--start", "1978", "--no-plot", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    q78, qex = hand_knee_states()
    assert out["start"] == "1978"
    assert out["start_1978_offset"]["pitch_rad"] == pytest.approx(q78[1] - qex[1], rel=1e-6)
    assert out["start_1978_offset"]["cg_height_in"] == pytest.approx(
        (q78[0] - qex[0]) * 12, rel=1e-6)
