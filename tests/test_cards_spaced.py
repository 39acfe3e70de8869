"""The spaced card writer (``format_vehicle(..., spaced=True)``): fields kept apart.

A number computed in Python (tuned, scaled) rarely has an exact 10-column text, so the
plain writer fills all 10 columns and runs it into the field before it
(``1737.185221716.51022.2233``).  The spaced writer rounds such numbers to 9 columns.
Checked here: every written field starts with a blank; the numbers read back within
the bound the 9 columns give (argued per test); a file's own numbers are written and
read back exactly; a second round trip changes nothing.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from vehicles import truck_tandem_hitch

from ridejax.cards import (
    SPACED_COLUMNS,
    format_vehicle,
    parse_vehicle,
    read_vehicle,
    write_vehicle,
)
from ridejax.catalog import builtin_vehicle_path, builtin_vehicles
from ridejax.design import DesignSpace

# A factor with no short decimal expansion: every scaled number is "computed".
FACTOR = 1.0123457


def _computed(veh):
    """``veh`` with every design variable (masses, positions, curves, tandem, hitch)
    multiplied by FACTOR: the same layout, numbers no 10 columns hold exactly."""
    space = DesignSpace.of(veh, vary=("all",), fix_origin=())
    return space.apply(veh, jnp.asarray(np.asarray(space.vector(veh)) * FACTOR))


def _f10_chunks(text: str, n_wheels: int):
    """``(card, chunk)`` for every F10 field of a vehicle file (cards 4 and 5 are digit
    and I4 cards, card 1 the name; card 2's F10 fields are its first 50 columns)."""
    lines = text.splitlines()
    n_l = math.ceil(n_wheels / 7)
    n_4 = math.ceil(6 * n_wheels / 60)
    skip = {0} | set(range(2 + n_l, 2 + n_l + n_4 + 1))
    for k, line in enumerate(lines):
        if k in skip:
            continue
        body = line[:50] if k == 1 else line
        for a in range(0, len(body), 10):
            yield k + 1, body[a : a + 10]


def _vehicles():
    return {"m151a1": _computed(read_vehicle(builtin_vehicle_path("m151a1"))),
            "truck": _computed(truck_tandem_hitch())}


@pytest.mark.parametrize("name", ["m151a1", "truck"])
def test_every_field_keeps_a_leading_blank(name):
    veh = _vehicles()[name]
    plain = list(_f10_chunks(format_vehicle(veh), veh.n_wheels))
    # The test has teeth: the plain writer runs fields together on this vehicle.
    assert any(chunk[0] != " " for _, chunk in plain)
    spaced = list(_f10_chunks(format_vehicle(veh, spaced=True), veh.n_wheels))
    assert len(spaced) == len(plain)
    bad = [(card, chunk) for card, chunk in spaced if chunk[0] != " "]
    assert bad == []


def _scalars(v):
    """Every number of the vehicle outside its curves, by name."""
    out = {"WS": v.sprung_weight, "J": v.pitch_inertia, "XC": v.driver_x, "YC": v.driver_y}
    for i, w in enumerate(v.wheels):
        out[f"L({i + 1})"], out[f"MW({i + 1})"] = w.x, w.weight
    for k, t in enumerate(v.tandems):
        out.update({f"TNDJ({k + 1})": t.inertia, f"LWB({k + 1})": t.arm,
                    f"LK({k + 1})": t.pivot_x})
    if v.hitch is not None:
        out.update({"CGHT": v.hitch.x, "SRHT": v.hitch.rate, "DRHT": v.hitch.damping})
    return {k: float(x) for k, x in out.items()}


def _curves(v):
    for i, w in enumerate(v.wheels):
        yield f"wheel {i + 1} spring", w.spring
        if w.damper is not None:
            yield f"wheel {i + 1} damper", w.damper.curve
        yield f"wheel {i + 1} tire spring", w.tire_spring
        yield f"wheel {i + 1} tire damper", w.tire_damper


@pytest.mark.parametrize("name", ["m151a1", "truck"])
def test_round_trip_gives_the_same_numbers_to_nine_columns(name, tmp_path):
    veh = _vehicles()[name]
    path = write_vehicle(veh, tmp_path / "v.veh", spaced=True)
    back = read_vehicle(path)
    # A number in 9 columns keeps at least 7 significant digits from 1 to 1e6
    # ("-41595.79", "-123456.7") and 7 decimals below 1 ("-.1234567"): it is within
    # half a unit of its last digit, <= 5e-7 max(|v|, 1).
    a, b = _scalars(veh), _scalars(back)
    for k in a:
        assert abs(b[k] - a[k]) <= 5e-7 * max(abs(a[k]), 1.0), k
    # A curve is written as slopes, intercepts and segment ends, each rounded that way;
    # its force at a deflection u is c + s u: two rounded numbers, plus a knot that moved
    # (rebuilt where two rounded lines meet: four rounded numbers over the slope change,
    # times that slope change).  So |F_back(u) - F(u)| <= 6 x 5e-7 x the curve's scale,
    # the largest |c_j|, |s_j u| over its segments (and 1).
    for (label, c0), (_, c1) in zip(_curves(veh), _curves(back), strict=True):
        s, c, _ = (np.asarray(x, float) for x in c0.to_card())
        xs = np.asarray(c0.x, float)
        u = np.concatenate([xs, 0.5 * (xs[1:] + xs[:-1]), [xs[0] - 0.1, xs[-1] + 0.1]])
        scale = max(1.0, float(np.max(np.abs(c))), float(np.max(np.abs(s)) *
                                                         np.max(np.abs(u))))
        err = np.abs(np.asarray(c1(jnp.asarray(u))) - np.asarray(c0(jnp.asarray(u))))
        assert float(np.max(err)) <= 3e-6 * scale, label
    d0, d1 = 12.0 * float(veh.tire_diameter), 12.0 * float(back.tire_diameter)  # DIAM, in
    assert abs(d1 - d0) <= 5e-7 * max(d0, 1.0)
    # A second round trip changes no number: what the file holds is exact.
    again = parse_vehicle(format_vehicle(back, spaced=True))
    assert eqx.tree_equal(jax.tree.map(np.asarray, again), jax.tree.map(np.asarray, back))


@pytest.mark.parametrize("name", builtin_vehicles())
def test_a_files_own_numbers_read_back_exactly(name):
    veh = read_vehicle(builtin_vehicle_path(name))
    back = parse_vehicle(format_vehicle(veh, spaced=True))
    assert eqx.tree_equal(jax.tree.map(np.asarray, back), jax.tree.map(np.asarray, veh))


def test_nine_columns_where_ten_would_touch():
    # 1737.185222... has no exact 10-column text: the plain writer fills the field
    # ("1737.18522"), the spaced one leaves the blank ("1737.1852").  A number whose
    # exact text needs 10 columns keeps them (a file's 0.83333333 is written as
    # .83333333, the 1978 listings' style, which fits in 9).
    from ridejax._columns import format_f10 as _fmt_f10

    v = 1737.18522 + 2.2e-6
    assert len(_fmt_f10(v)) == 10 and _fmt_f10(v, SPACED_COLUMNS) == "1737.1852"
    assert _fmt_f10(0.83333333, SPACED_COLUMNS) == ".83333333"
    assert _fmt_f10(-1234567.8912, SPACED_COLUMNS) == "-1234568."
    assert _fmt_f10(-40570.0, SPACED_COLUMNS) == "-40570."
    # ulp noise on a round number: the plain writer's "-40570.000" fills the field
    noisy = _fmt_f10(-40569.999999999993, SPACED_COLUMNS)
    assert len(_fmt_f10(-40569.999999999993)) == 10
    assert len(noisy) <= SPACED_COLUMNS and float(noisy) == -40570.0
