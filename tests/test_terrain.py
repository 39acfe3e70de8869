"""Tire bridging, the obstacle generators and the shipped catalog (TR 12413 App. III/IV)."""

import importlib.util
import math
import time
from pathlib import Path

import numpy as np
import pytest

from ridejax.cards import format_terrain, parse_terrain, read_terrain, write_terrain
from ridejax.catalog import catalog, catalog_dir, load_terrain
from ridejax.errors import InputError
from ridejax.terrain import (
    Terrain,
    bridge,
    level,
    profile_at,
    semicircle,
    trapezoid_bumps,
)

# Not from helpers: that module builds vehicles, which these tests do not need.
TERRAINS = Path(__file__).resolve().parents[1] / "terrains"
IN = 1.0 / 12.0
D_JEEP = 32 * IN  # the Appendix I jeep's rolling diameter
R_JEEP = D_JEEP / 2


def _z(t):
    return np.asarray(t.elevation, float)


def _s(t):
    return np.asarray(t.distance, float)


def _brute_bottom(z, dx, radius, s, per_segment=400):
    """Wheel bottom by brute force: the polygon (level beyond its ends) sampled densely.

    Sampling only finds contacts that exist, so this is a lower bound of the exact
    envelope, short of it by at most the slope of the circle times half a sample step.
    """
    pad = int(math.ceil(radius / dx)) + 1
    u = np.arange(-pad, len(z) + pad) * dx
    ze = np.interp(u, np.arange(len(z)) * dx, z)
    uu = np.linspace(u[0], u[-1], (len(u) - 1) * per_segment + 1)
    zz = np.interp(uu, u, ze)
    d = uu[None, :] - s[:, None]
    c = np.where(np.abs(d) <= radius, zz[None, :] + np.sqrt(np.maximum(radius**2 - d**2, 0)),
                 -np.inf)
    return c.max(axis=1) - radius


# -- bridging ---------------------------------------------------------------------------


@pytest.mark.parametrize("elev", [0.0, 3.7])
def test_level_ground_unchanged(elev):
    t = level(20.0, 21, elevation_ft=elev, label="L", name="FLAT")
    b = bridge(t, D_JEEP)
    assert b.label == "L" and b.name == "FLAT"
    assert float(b.spacing) == pytest.approx(IN, rel=1e-15)  # min(1 ft, D/32 = 1 in)
    assert b.n_points == 20 * 12 + 1
    assert float(b.length) == pytest.approx(20.0, abs=1e-12)
    np.testing.assert_allclose(_z(b), elev, atol=1e-12, rtol=0)


def test_semicircle_matches_the_circle_envelope():
    # A half-disc of radius h under a wheel of radius R: the centre rides on the circle
    # of radius R + h about the disc's centre until it is back on the ground, so the
    # wheel bottom is max(sqrt((R + h)^2 - s^2) - R, 0).
    h = 6 * IN
    lead = 3.0
    t = semicircle(h, spacing_ft=IN, lead_ft=lead, tail_ft=3.0)
    b = bridge(t, D_JEEP)
    s = _s(b) - (lead + h)
    exact = np.maximum(np.sqrt(np.maximum((R_JEEP + h) ** 2 - s**2, 0.0)) - R_JEEP, 0.0)
    got = _z(b)

    # Tolerance: the input is the inscribed 1-in polygon, so it lies inside the circle
    # and the bridged profile can only be lower, by the sagitta h - sqrt(h^2 - c^2/4) of
    # a chord c the wheel touches, amplified by at most (R + h) / R (the rate at which
    # the centre height sqrt((R + rho)^2 - s^2) grows with the disc radius rho while the
    # centre is at least R up).  The wheel touches the disc only within
    # acos(R / (R + h)) of the top; take every chord reaching into that arc.
    u = _s(t) - (lead + h)
    on = np.abs(u) <= h
    ang = np.arcsin(np.clip(u[on] / h, -1, 1))
    xs, ys = u[on], _z(t)[on]
    chord = np.hypot(np.diff(xs), np.diff(ys))
    reach = math.acos(R_JEEP / (R_JEEP + h))
    touched = np.minimum(np.abs(ang[:-1]), np.abs(ang[1:])) <= reach
    sag = h - np.sqrt(h**2 - (chord[touched] / 2) ** 2)
    tol = sag.max() * (R_JEEP + h) / R_JEEP
    assert 0.003 < tol < 0.006  # ft: about 0.05 in for 1-in points on a 6-in bump
    quant = 1e-6  # the generator's rounding of elevations
    err = exact - got
    assert err.max() <= tol
    assert err.min() >= -quant
    assert got.max() == pytest.approx(h, abs=quant)
    # Width on the ground: sqrt((R + h)^2 - R^2) either side of the bump's centre.
    half = math.sqrt((R_JEEP + h) ** 2 - R_JEEP**2)
    assert np.all(got[np.abs(s) > half + IN] == pytest.approx(0.0, abs=1e-12))


def test_single_spike_vertex():
    # One raised vertex (2 in) among level 1-in points: the wheel rolls over the vertex
    # on a circle of radius R about it.  Its flanks (slope 2) are too steep to hold the
    # wheel up: a contact on them sits 0.89 R ahead of the centre, where the circle
    # about the vertex is already below the ground.
    H = 2 * IN
    z = np.zeros(121)
    z[60] = H
    t = Terrain(z, IN)
    b = bridge(t, D_JEEP)
    s = _s(b) - 60 * IN
    expect = np.maximum(H + np.sqrt(np.maximum(R_JEEP**2 - s**2, 0.0)) - R_JEEP, 0.0)
    np.testing.assert_allclose(_z(b), expect, atol=1e-12, rtol=0)
    assert np.count_nonzero(_z(b) > 1e-12) == 2 * 7 + 1  # |s| < sqrt(R^2 - (R-H)^2) = 7.75 in


def test_uniform_grade_is_shifted_by_the_rigid_wheel_offset_only():
    # On a line of slope m the rigid wheel's centre is R sqrt(1 + m^2) above the line:
    # the bottom runs R (sqrt(1 + m^2) - 1) above it (0.02 in at 5 %), a constant.
    m = 0.05
    t = Terrain(m * np.arange(101) * 1.0, 1.0)
    b = bridge(t, D_JEEP)
    s = _s(b)
    away = (s > 2 * R_JEEP) & (s < 100.0 - 2 * R_JEEP)
    offset = R_JEEP * (math.sqrt(1 + m * m) - 1)
    np.testing.assert_allclose(_z(b)[away] - m * s[away], offset, atol=1e-12, rtol=0)


def test_diameter_zero_is_identity_and_bad_diameters_raise():
    t = semicircle(3 * IN)
    assert bridge(t, 0.0) is t
    assert bridge(t, 0, spacing=0.01) is t
    for bad in (-1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(InputError):
            bridge(t, bad)
    with pytest.raises(InputError):
        bridge(t, D_JEEP, spacing=0.0)


def _rough(n=60, dx=0.5, seed=1):
    rng = np.random.default_rng(seed)
    return Terrain(np.cumsum(rng.normal(0, 0.08, n)), dx, label="ROUGH", name="R")


def test_rough_profile_against_brute_force():
    t = _rough()
    b = bridge(t, D_JEEP)
    s = _s(b)
    brute = _brute_bottom(_z(t), 0.5, R_JEEP, s)
    # Dense sampling can only miss the exact contact: brute <= ours, and the miss is
    # at most (slope of the steepest segment + 1) * sample step.
    step = 0.5 / 400
    slope = np.abs(np.diff(_z(t))).max() / 0.5
    assert np.all(_z(b) >= brute - 1e-12)
    assert np.all(_z(b) - brute <= (slope + 1) * step)


def test_bridging_never_lowers_the_profile():
    t = _rough(n=200, dx=1.0, seed=7)
    b = bridge(t, D_JEEP)
    k = round(float(t.spacing) / float(b.spacing))
    assert k == 12  # the raw points are output points
    assert np.all(_z(b)[::k] >= _z(t) - 1e-12)
    # Between them too: the bridged polygon is above the raw polygon everywhere.
    zr, _ = profile_at(t, b.distance)
    assert np.all(_z(b) >= np.asarray(zr) - 1e-12)


def test_bridging_twice_is_bridging_with_twice_the_diameter():
    # Rolling a wheel of radius R over the path of a wheel of radius R is rolling one of
    # radius 2R (circles add), so bridging is not idempotent; it changes a profile that
    # is already bridged by the difference between the two wheels, no more.
    t = _rough(n=80, dx=1.0, seed=3)
    h = IN
    once = bridge(t, D_JEEP, spacing=h)
    twice = bridge(once, D_JEEP, spacing=h)
    double = bridge(t, 2 * D_JEEP, spacing=h)
    assert np.all(_z(twice) >= _z(once) - 1e-12)
    # ``double`` samples the exact envelope; ``twice`` rolls over the 1-in polygon of
    # the first pass's samples, which differs from that pass's exact curve in two ways,
    # and moving a profile by at most e moves its envelope by at most e:
    # - on an arc (radius R) the chord is below it by at most h^2 |y''| / 8, with
    #   |y''| = (1 + m^2)^1.5 / R on an arc of slope m;
    # - where two arcs meet in a valley corner, slopes m1 < m2, the chord cuts above
    #   the corner by at most (m2 - m1) h / 4.
    slope = np.diff(_z(once)) / h
    m = np.abs(slope).max()
    sag = h**2 / (8 * R_JEEP) * (1 + m * m) ** 1.5
    corner = np.max(slope[2:] - slope[:-2]) * h / 4
    diff = _z(double) - _z(twice)
    assert diff.max() <= sag
    assert diff.min() >= -corner
    assert np.abs(diff).max() < 0.001  # ft, while the two wheels differ by 0.046 ft here:
    assert np.abs(_z(double) - _z(once)).max() > 0.04


def test_ends_are_extended_level():
    # Bridging the profile equals bridging it with explicit level extensions, cropped.
    z = np.array([0.3, 0.0, 0.1, -0.2, 0.05, 0.0, 0.25, 0.4])
    t = Terrain(z, 0.5)
    b = bridge(t, D_JEEP, spacing=IN)
    pad = 10
    zp = np.concatenate([np.full(pad, z[0]), z, np.full(pad, z[-1])])
    bp = bridge(Terrain(zp, 0.5), D_JEEP, spacing=IN)
    k = 6
    np.testing.assert_allclose(_z(b), _z(bp)[pad * k : pad * k + b.n_points], atol=1e-12)
    assert _z(b)[0] == pytest.approx(0.3, abs=1e-12)  # on the corner of the start level
    assert _z(b)[-1] == pytest.approx(0.4, abs=1e-12)


def test_output_grid_and_metadata():
    t = _rough(n=11, dx=1.0)
    b = bridge(t, D_JEEP, spacing=0.3)  # largest 1/k ft <= 0.3 ft: 1/4 ft
    assert float(b.spacing) == 0.25 and b.n_points == 41
    c = bridge(t, D_JEEP, spacing=3.0)  # coarser than the input: 10 ft in 4 intervals
    assert float(c.spacing) == 2.5 and c.n_points == 5
    assert (b.label, b.name) == ("ROUGH", "R")


def test_bridging_is_fast():
    t = _rough(n=500, dx=1.0, seed=5)
    bridge(t, D_JEEP)
    t0 = time.perf_counter()
    b = bridge(t, D_JEEP)
    assert time.perf_counter() - t0 < 0.5
    assert b.n_points == 499 * 12 + 1


# -- generators --------------------------------------------------------------------------


def test_semicircle_generator():
    h = 6 * IN
    t = semicircle(h, spacing_ft=IN, lead_ft=2.0, tail_ft=3.0, name="X")
    z, s = _z(t), _s(t)
    assert t.n_points == round((2.0 + 1.0 + 3.0) * 12) + 1
    assert z.max() == h and s[np.argmax(z)] == pytest.approx(2.5)
    raised = s[z > 0]
    # Points at the feet are on the ground, so the raised ones span width - 2 points.
    assert raised[0] == pytest.approx(2.0 + IN) and raised[-1] == pytest.approx(3.0 - IN)
    np.testing.assert_allclose(z[z > 0] ** 2 + (s[z > 0] - 2.5) ** 2, h**2, atol=2e-6)
    assert t.label == "ONE 6 INCH SEMICIRCULAR BUMP" and t.name == "X"
    with pytest.raises(InputError):
        semicircle(0.25, spacing_ft=IN, lead_ft=1.0, tail_ft=0.01)  # not whole spacings


def test_trapezoid_generator():
    t = trapezoid_bumps(0.25, top_ft=1.0, ramp_ft=2.0, pitch_ft=10.0, count=None,
                        first_ft=3.0, n_points=61, spacing_ft=0.5)
    z, s = _z(t), _s(t)
    # Bases [3, 8], [13, 18], [23, 28] ft; a fourth would end at 38 ft, past 30 ft.
    expect = np.zeros_like(s)
    for a in (3.0, 13.0, 23.0):
        expect = np.maximum(expect, np.clip(np.minimum(s - a, a + 5.0 - s) / 2.0, 0, 1) * 0.25)
    np.testing.assert_array_equal(z, expect)
    assert t.label == "3 3 INCH TRAPEZOIDAL BUMPS SPACED 10 FT APART"
    with pytest.raises(InputError):  # overlapping
        trapezoid_bumps(0.25, top_ft=1.0, ramp_ft=2.0, pitch_ft=4.0, count=2, first_ft=0.0,
                        n_points=31, spacing_ft=1.0)
    with pytest.raises(InputError):  # does not fit
        trapezoid_bumps(0.25, top_ft=1.0, ramp_ft=2.0, count=1, first_ft=28.0,
                        n_points=31, spacing_ft=1.0)


def test_level_generator():
    t = level(131.0, 132)
    assert t.n_points == 132 and float(t.spacing) == 1.0 and np.all(_z(t) == 0)


def test_write_read_round_trip_is_exact(tmp_path):
    for t in (semicircle(8 * IN, lead_ft=5.0, tail_ft=24.0, name="S"),
              trapezoid_bumps(0.25, top_ft=1.0, ramp_ft=1.0, count=1, first_ft=5.0,
                              n_points=40, spacing_ft=0.5, label="T")):
        back = read_terrain(write_terrain(t, tmp_path / "x.ter"))
        np.testing.assert_array_equal(_z(back), _z(t))
        assert back.label == t.label
        # A 1-in spacing has no exact 10-column text: 0.08333333 ft.
        assert float(back.spacing) == pytest.approx(float(t.spacing), rel=1e-7)
        assert format_terrain(back) == format_terrain(t)


# -- the shipped catalog ------------------------------------------------------------------

APPENDIX_IV = {  # name: (points, spacing ft)
    "LEVELRD": (132, 1.0),
    "BUMP6": (190, 0.5),
    "BUMPS3": (190, 1.0),
    "ROUND3": (220, IN),
    "ROUND6": (132, IN),
    "ROUND8": (370, IN),
    "ROUND12": (370, IN),
}


def test_catalog_files_parse_with_appendix_iv_counts():
    assert catalog_dir().resolve() == TERRAINS.resolve()
    for name, (n, dx) in APPENDIX_IV.items():
        path = TERRAINS / f"{name}.ter"
        text = path.read_text()
        t = parse_terrain(text, file=str(path))
        assert t.n_points == n, name
        assert float(t.spacing) == pytest.approx(dx, rel=1e-7), name
        assert 0 < len(t.label) <= 50
        assert text.splitlines()[0][15:].strip() == t.label
        # The vehicle starts on level ground and meets the obstacle a few feet in.
        z = _z(t)
        assert np.all(z[_s(t) < 5.0] == 0.0), name
    entries = {e["name"]: e for e in catalog()}
    assert set(APPENDIX_IV) <= set(entries)
    assert entries["LEVELRD"]["rms_in"] == 0.0
    assert entries["ROUND6"]["points"] == 132
    assert entries["BUMPS3"]["description"] == "THREE INCH TRAPEZOIDAL BUMPS SPACED 31 FT APART"
    assert entries["BUMPS3"]["length_ft"] == 189.0


def test_catalog_shapes():
    r = load_terrain("ROUND12")
    assert _z(r).max() == 1.0
    b = load_terrain("bumps3")
    raised = _s(b)[_z(b) > 0]
    assert _z(b).max() == 0.25
    # 2-ft ramps, 1-ft top, 31 ft of level ground between bumps (36-ft pitch) from
    # 10 ft: four bumps; raised points are the 4 interior points of each 5-ft base, and
    # the top (base + 2, base + 3) is at the full 3 in.
    starts = 10.0 + 36.0 * np.arange(4)
    expected = np.sort(np.concatenate([starts + k for k in range(1, 5)]))
    np.testing.assert_allclose(raised, expected)
    assert np.all(_z(b)[np.isin(_s(b), np.concatenate([starts + k for k in (2, 3)]))]
                  == 0.25)
    np.testing.assert_allclose(_z(b)[np.isin(_s(b), np.concatenate([starts + k for k in (1, 4)]))],
                               0.125)


def test_load_terrain_by_name_and_path():
    a = load_terrain("round6")
    assert a.name == "ROUND6" and a.n_points == 132
    for spelled in ("ROUND6", "Round6.TER", "round6.ter", TERRAINS / "ROUND6.ter",
                    str(TERRAINS / "ROUND6.ter")):
        np.testing.assert_array_equal(_z(load_terrain(spelled)), _z(a))
    with pytest.raises(InputError, match="ROUND6") as e:
        load_terrain("apg31")
    assert "LEVELRD" in str(e.value)
    with pytest.raises(InputError):
        load_terrain("/no/such/dir/round6.ter")


def test_shipped_files_are_what_make_catalog_writes():
    spec = importlib.util.spec_from_file_location("make_catalog", TERRAINS / "make_catalog.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    built = mod.build()
    assert set(built) == set(APPENDIX_IV)
    for name, t in built.items():
        assert format_terrain(t) == (TERRAINS / f"{name}.ter").read_text(), name
    assert mod.main(["--check"]) == 0
