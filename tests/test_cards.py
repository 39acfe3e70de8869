"""Vehicle card files (TR 12413 Appendix II): the shipped jeep, round trips, bad files."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import numpy as np
import pytest

from ridejax.cards import (
    format_vehicle,
    parse_terrain,
    parse_vehicle,
    read_vehicle,
    write_vehicle,
)
from ridejax.catalog import builtin_vehicle_path, builtin_vehicles
from ridejax.curves import PiecewiseLinear, from_card
from ridejax.errors import InputError, ModelWarning
from ridejax.vehicle import CardOptions, Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

JEEP_TEXT = builtin_vehicle_path("m151a1").read_text()
JEEP_LINES = JEEP_TEXT.splitlines()


def _f(*vals) -> str:
    return "".join(f"{v:>10}" for v in vals)


def _replace(lines: list[str], k: int, new: str | None) -> str:
    """The jeep file with card ``k`` (1-based) replaced, or removed when ``new`` is None."""
    out = list(lines)
    if new is None:
        del out[k - 1]
    else:
        out[k - 1] = new
    return "\n".join(out) + "\n"


def _set_cols(line: str, first: int, text: str) -> str:
    line = line.ljust(first - 1 + len(text))
    return line[: first - 1] + text + line[first - 1 + len(text) :]


def _same(a, b) -> bool:
    return bool(eqx.tree_equal(a, b))


# -- the shipped Appendix I file ---------------------------------------------------------


def test_builtin_listing():
    assert "m151a1" in builtin_vehicles()
    assert builtin_vehicle_path().name == "m151a1.veh"
    with pytest.raises(InputError, match="built-in"):
        builtin_vehicle_path("no_such_truck")


def test_jeep_matches_reading_notes():
    v = read_vehicle(builtin_vehicle_path("m151a1"))
    assert v.name == "M151A1 1/4 TON TRUCK"
    assert float(v.sprung_weight) == 2710.0
    assert float(v.unsprung_weight) == 410.0
    assert float(v.pitch_inertia) == 719.0
    assert float(v.driver_x) == 0.083 and float(v.driver_y) == 0.0
    np.testing.assert_array_equal(v.wheel_x, [3.667, -3.333])
    assert v.tandems == () and v.sprocket is None and v.hitch is None
    assert not v.leveled
    np.testing.assert_allclose(float(v.tire_diameter), 32.0 / 12.0, rtol=1e-15)
    for w in v.wheels:
        assert float(w.weight) == 102.5
        sp = w.spring
        assert sp.n_segments == 3
        np.testing.assert_allclose(sp.segment_slopes, [1716.0, 1716.0, 50400.0])
        np.testing.assert_allclose(sp.slope(0.05), 143.0 * 12.0)
        # the 10 in / 1430 lb knot, snapped from the printed .833 ft
        np.testing.assert_allclose(sp.x, [0.0, 10.0 / 12.0], atol=1e-4)
        np.testing.assert_allclose(sp.y, [0.0, 1430.0], atol=0.5)
        np.testing.assert_allclose(sp(np.array(0.0)), 0.0, atol=1e-12)
        assert w.damper is not None and w.damper.two_way
        d = w.damper.curve
        assert d.n_segments == 4
        np.testing.assert_allclose(d.x, [-2.9003, 0.0, 1.2], atol=1e-3)
        np.testing.assert_allclose(d.x[0], -480.0 / 165.5, rtol=1e-12)
        np.testing.assert_allclose(d.y, [-480.0, 0.0, 200.0], atol=1e-9)
        np.testing.assert_allclose([d.slope_lo, d.slope_hi], [0.0, 0.0])
        assert w.tire_spring.n_segments == 1
        np.testing.assert_allclose(w.tire_spring.segment_slopes, [8100.0])
        np.testing.assert_allclose(w.tire_spring(np.array(0.0)), 0.0)
        np.testing.assert_allclose(w.tire_damper.segment_slopes, [9.0])
        np.testing.assert_allclose(w.tire_damper(np.array(0.0)), 0.0)
    # wheel 2 reuses wheel 1's spring and tire curves; its damper is read again
    assert v.options.reused("spring", 2) == (False, True)
    assert v.options.reused("damper", 2) == (False, False)
    assert v.options.reused("tire_spring", 2) == (False, True)
    assert (v.options.spopt, v.options.damopt, v.options.srubop, v.options.drubop) == (1, 2, 1, 1)
    assert v.options.even_split


def test_jeep_round_trip_is_exact_and_stable(tmp_path):
    v1 = read_vehicle(builtin_vehicle_path())
    p = write_vehicle(v1, tmp_path / "jeep.veh")
    assert [q.name for q in tmp_path.iterdir()] == ["jeep.veh"]
    text1 = p.read_text()
    v2 = read_vehicle(p)
    assert _same(v1, v2)
    assert format_vehicle(v2) == text1
    lines = text1.splitlines()
    # same card structure as the report's file: 21 cards, the flag in column 60
    assert len(lines) == len(JEEP_LINES) == 21
    assert lines[1][50:60] == " 2 1 0 0 0"
    assert lines[3] == "003044221010"


def test_error_message_format():
    bad = _replace(JEEP_LINES, 2, _set_cols(JEEP_LINES[1], 11, "       abc"))
    with pytest.raises(InputError) as ei:
        parse_vehicle(bad, file="m151a1.veh")
    assert str(ei.value) == "m151a1.veh, card 2, columns 11-20: field WU = 'abc': expected a number"
    assert (ei.value.card, ei.value.columns, ei.value.field) == (2, (11, 20), "WU")


def test_leveled_flag_round_trip():
    text = _replace(JEEP_LINES, 2, JEEP_LINES[1][:59] + "1")
    v = parse_vehicle(text)
    assert v.leveled
    assert format_vehicle(v).splitlines()[1][59] == "1"
    blank = _replace(JEEP_LINES, 2, JEEP_LINES[1][:58])
    assert not parse_vehicle(blank).leveled


def test_date_after_card5_ignored_and_terrain_io_intact():
    assert "09/07/78" in JEEP_LINES[4]
    parse_vehicle(JEEP_TEXT)
    t = parse_terrain("    3        1.TEST\n        0.      0.25        0.\n")
    np.testing.assert_array_equal(t.elevation, [0.0, 0.25, 0.0])


# -- a synthetic vehicle exercising every card ------------------------------------------


def _synthetic(options: CardOptions | None = None, *, wheel_weights=None) -> Vehicle:
    spring3 = from_card([1716.0, 1716.0, 50400.0], [0.0, 0.0, -40570.0], [0.0, 0.833, 100.0])
    s7 = [500.0, 1000.0, 2000.0, 3000.0, 4000.0, 8000.0, 60000.0]
    knots = [-0.5, -0.25, 0.0, 0.25, 0.5, 0.75]
    c7 = [0.0]
    for k, xk in enumerate(knots):
        c7.append(c7[-1] + (s7[k] - s7[k + 1]) * xk)
    spring7 = from_card(s7, c7, knots + [100.0])
    spring2 = from_card([2000.0, 9000.0], [0.0, -2800.0], [0.4, 100.0])
    damper4 = from_card([0.0, 165.5, 166.7, 0.0], [-480.0, 0.0, 0.0, 200.0],
                        [-2.9, 0.0, 1.2, 100.0])
    damper2 = from_card([100.0, 300.0], [0.0, -50.0], [0.25, 100.0])
    tire1 = from_card([8100.0], [0.0], [100.0])
    tire2 = from_card([8100.0, 20000.0], [0.0, -3570.0], [0.3, 100.0])
    tdamp = from_card([9.0], [0.0], [100.0])

    n = 12
    x = [11.0, 9.0, 7.0, 5.0, 3.0, 1.0, -1.0, -3.0, -5.0, -7.0, -9.0, -11.0]
    springs = [spring3, spring3] + [spring7] * 9 + [spring2]
    dampers = [Damper(damper4, True), None, Damper(damper4, False), Damper(damper2, False)]
    dampers += [Damper(damper2, i % 2 == 0) for i in range(4, n)]
    tires = [tire1] * 6 + [tire2] + [tire1] * 5
    weights = wheel_weights or [150.0 + 10.0 * i for i in range(n)]
    wheels = tuple(
        Wheel(x=np.float64(x[i]), weight=np.float64(weights[i]), spring=springs[i],
              damper=dampers[i], tire_spring=tires[i], tire_damper=tdamp)
        for i in range(n)
    )
    if options is None:
        def flags(seq):
            return tuple(i > 0 and seq[i] is not None and seq[i] is seq[i - 1]
                         for i in range(n))

        dcurves = [None if d is None else d.curve for d in dampers]
        carried = [dcurves[0]]
        for d in dcurves[1:]:
            carried.append(d if d is not None else carried[-1])
        dflags = tuple(i > 0 and dcurves[i] is not None and dcurves[i] is carried[i - 1]
                       for i in range(n))
        options = CardOptions(
            spopt=3, damopt=2, srubop=2, drubop=1,
            shared=(("spring", flags(springs)), ("damper", dflags),
                    ("tire_spring", flags(tires)), ("tire_damper", (False,) + (True,) * 11)),
            even_split=False,
        )
    return Vehicle(
        name="SYNTHETIC 12-WHEEL TRACK",
        sprung_weight=np.float64(30000.0), pitch_inertia=np.float64(90000.0),
        driver_x=np.float64(4.5), driver_y=np.float64(2.25), wheels=wheels,
        tandems=(Tandem(front=0, inertia=np.float64(12.5), arm=np.float64(1.0),
                        pivot_x=np.float64(10.0)),
                 Tandem(front=8, inertia=np.float64(11.0), arm=np.float64(1.0),
                        pivot_x=np.float64(-6.0))),
        sprocket=Sprocket(clearance=np.float64(0.75), x=np.float64(12.5),
                          rate=np.float64(120000.0)),
        hitch=Hitch(x=np.float64(-2.5), rate=np.float64(20000.0), damping=np.float64(400.0)),
        tire_diameter=np.float64(34.0 / 12.0),
        options=options,
    )


def test_synthetic_round_trip_exact(tmp_path):
    v = _synthetic()
    text = format_vehicle(v)
    lines = text.splitlines()
    # card 2: N=12, NCG=6, NT=2, NTCG=1; card 3 (7 per card) and card 4 (72 digits) continue
    assert lines[1][50:60] == "12 6 2 1 0"
    assert lines[2].split() == ["11.", "9.", "7.", "5.", "3.", "1.", "1."]
    assert lines[3].split() == ["3.", "5.", "7.", "9.", "11."]
    assert len(lines[4]) == 60 and len(lines[5]) == 12
    digits = lines[4] + lines[5]
    assert digits[:12] == "120000001200"  # TNDARY
    assert digits[12:24] == "307000000002"  # NOSSEG: wheels 1, 3, 12 explicit
    assert digits[36:48] == "201121212121"  # DMPTYP
    assert lines[6].split() == ["1", "1", "3", "2", "2", "1", "1"]  # card 5
    assert len(lines[7].split()) == 7 and len(lines[8].split()) == 5  # MW continues
    v2 = parse_vehicle(text)
    assert _same(v, v2)
    assert format_vehicle(v2) == text
    p = write_vehicle(v2, tmp_path / "synthetic.veh")
    assert _same(read_vehicle(p), v)


def test_synthetic_seven_segment_curve_continues():
    text = format_vehicle(_synthetic())
    v = parse_vehicle(text)
    sp = v.wheels[2].spring
    assert sp.n_segments == 7
    np.testing.assert_array_equal(sp.x, [-0.5, -0.25, 0.0, 0.25, 0.5, 0.75])
    np.testing.assert_array_equal(sp.segment_slopes,
                                  [500.0, 1000.0, 2000.0, 3000.0, 4000.0, 8000.0, 60000.0])
    assert v.wheels[1].damper is None
    assert v.wheels[2].damper.two_way is False and v.wheels[0].damper.two_way is True
    assert v.wheels[2].damper.curve is v.wheels[0].damper.curve
    assert v.tandems[1].front == 8 and float(v.tandems[1].pivot_x) == -6.0
    assert float(v.sprocket.x) == 12.5 and float(v.hitch.x) == -2.5
    assert float(v.wheels[11].weight) == 260.0


def test_default_options_write_every_curve():
    v = _synthetic(CardOptions(), wheel_weights=[200.0] * 12)
    text = format_vehicle(v)
    digits = "".join(text.splitlines()[4:6])
    assert "0" not in digits[12:24] + digits[48:72]  # every spring and tire curve written
    assert digits[24:36][1] == "0" and "0" not in digits[24:36][:1] + digits[24:36][2:]
    assert text.splitlines()[6].split() == ["1", "0", "12", "2", "2", "2", "1"]
    back = parse_vehicle(text)
    assert _same(dataclasses.replace(back, options=CardOptions()), v)
    assert format_vehicle(back) == text
    assert back.options.reused("spring", 12) == (False,) * 12


def test_python_built_curve_reads_back_close():
    spring = PiecewiseLinear([0.0, 10.0 / 12.0], [0.0, 1430.0], 1716.0, 50400.0)
    tire = PiecewiseLinear([0.0], [0.0], 675.0 * 12.0)
    w = Wheel(x=np.float64(44.0 / 12.0), weight=np.float64(410.0 / 6.0), spring=spring,
              damper=None, tire_spring=tire, tire_damper=PiecewiseLinear([0.0], [0.0], 9.0))
    w2 = dataclasses.replace(w, x=np.float64(-40.0 / 12.0))
    w3 = dataclasses.replace(w, x=np.float64(-80.0 / 12.0))
    v = Vehicle(name="PY", sprung_weight=np.float64(2710.0), pitch_inertia=np.float64(719.0),
                driver_x=np.float64(1.0 / 12.0), driver_y=np.float64(0.0), wheels=(w, w2, w3),
                tire_diameter=np.float64(32.0 / 12.0))
    text = format_vehicle(v)
    assert text.splitlines()[1][10:20] == "      410."  # WU for the even split
    back = parse_vehicle(text)
    assert float(back.wheels[0].weight) == 410.0 / 6.0
    assert float(back.tire_diameter) == 32.0 / 12.0
    np.testing.assert_allclose(back.wheel_x, v.wheel_x, rtol=1e-8)
    np.testing.assert_allclose(back.wheels[1].spring.x, spring.x, atol=1e-12)
    np.testing.assert_allclose(back.wheels[1].spring.y, spring.y, atol=1e-9)
    assert all(w.damper is None for w in back.wheels)
    assert format_vehicle(back) == format_vehicle(parse_vehicle(format_vehicle(back)))


def test_tandem_off_its_pivot_warns():
    lines = format_vehicle(_synthetic()).splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.split() == ["12.5", "1.", "10."])
    lines[k] = _f("12.5", "1.", "10.5")
    with pytest.warns(ModelWarning, match="tandem 1"):
        parse_vehicle("\n".join(lines) + "\n")


def test_writer_refuses_unwritable():
    v = read_vehicle(builtin_vehicle_path())
    with pytest.raises(InputError, match="name"):
        format_vehicle(dataclasses.replace(v, name="X" * 61))
    swapped = dataclasses.replace(v, wheels=v.wheels[::-1])
    with pytest.raises(InputError, match="front to rear"):
        format_vehicle(swapped)
    knots = np.arange(10) * 0.1
    ten = PiecewiseLinear(knots, 1000.0 * knots**2, 0.0, 2000.0)
    w0 = dataclasses.replace(v.wheels[0], spring=ten)
    with pytest.raises(InputError, match="wheel 1 spring"):
        format_vehicle(dataclasses.replace(v, wheels=(w0, v.wheels[1])))


# -- malformed files ---------------------------------------------------------------------

L = JEEP_LINES
_BAD = {
    "blank WS": (_replace(L, 2, _set_cols(L[1], 1, " " * 10)), "WS", 2),
    "letters in J": (_replace(L, 2, _set_cols(L[1], 21, "      7l9.")), "J", 2),
    "NCG > N": (_replace(L, 2, _set_cols(L[1], 53, " 3")), "NCG", 2),
    "bad leveled flag": (_replace(L, 2, _set_cols(L[1], 60, "7")), "leveled flag", 2),
    "negative L": (_replace(L, 3, _f("3.667", "-3.333")), "L(2)", 3),
    "short card 4 (OCR)": (_replace(L, 4, "00304221010"), "NORDEG(2)", 4),
    "TNDARY 2 without 1": (_replace(L, 4, "023044221010"), "TNDARY(2)", 4),
    "TNDARY but NT 0": (_replace(L, 4, "123044221010"), "TNDARY", 4),
    "first damper count 0": (_replace(L, 4, "003004221010"), "NODSEG(1)", 4),
    "KTYPE 3": (_replace(L, 5, _set_cols(L[4], 25, "   3")), "KTYPE", 5),
    "SPOPT 1 but two curves": (_replace(L, 4, "003344221010"), "SPOPT", 5),
    "MW not WU/2": (
        "\n".join(L[:4] + [_set_cols(L[4], 5, "   1"), _f("100.", "100.")] + L[5:]) + "\n",
        "MW", 6,
    ),
    "segments do not meet": (_replace(L, 7, _f("0.", "0.", "-40000.")), "wheel 1 spring", 6),
    "fourth slope on a 3-segment card": (
        _replace(L, 6, _f("1716.", "1716.", "50400.", "9.")), "wheel 1 spring", 6,
    ),
    "blank DIAM": (_replace(L, 21, "          "), "DIAM", 21),
    "missing card": (_replace(L, 21, None), "DIAM", 21),
    "missing sprocket card": (_replace(L, 5, _set_cols(L[4], 1, "   1")), "SPRCL", 22),
    "extra card": (JEEP_TEXT + _f("1.0") + "\n", "extra card", 22),
    "tab": (_replace(L, 3, "3.667\t3.333"), "card text", 3),
    "TNDARY 1 not followed by 2": (
        _replace(L, 2, _set_cols(L[1], 55, " 1")).replace("003044", "103044", 1), "TNDARY(2)", 4,
    ),
    "DAMOPT 1 with an undamped wheel": (
        _replace(L, 5, _set_cols(L[4], 13, "   1")).replace("003044221010", "003040201010"),
        "DAMOPT", 5,
    ),
}


@pytest.mark.parametrize("case", sorted(_BAD))
def test_malformed_file_names_field_and_card(case):
    text, field, card = _BAD[case]
    with pytest.raises(InputError) as ei:
        parse_vehicle(text, file="bad.veh")
    msg = str(ei.value)
    assert msg.startswith("bad.veh, ")
    assert field in msg, msg
    assert f"card {card}" in msg, msg
    assert ei.value.card == card


def test_mw_message_names_wu():
    text, _, _ = _BAD["MW not WU/2"]
    with pytest.raises(InputError, match="WU"):
        parse_vehicle(text)
