"""Ride-limiting speeds (ridejax.speed_limit), BWHEELS and the surface / obstacle CLI.

Speeds are generic numbers (not round) for the reason given in tests/test_sweep.py.
"""

import json

import equinox as eqx
import numpy as np
import pytest

from ridejax import speed_limit as sl
from ridejax import sweep as sw
from ridejax.cards import write_terrain
from ridejax.catalog import load_terrain, load_vehicle
from ridejax.cli import main
from ridejax.errors import InputError
from ridejax.integrate import make_road, steps_for
from ridejax.roughness import random_profile
from ridejax.run import load_record, ride
from ridejax.units import MPH

VEH = load_vehicle("m151a1")


# -- brackets on the grid (no simulation) ------------------------------------------------


def test_crossings_on_a_grid_are_the_first_upward_ones():
    v = np.array([2.0, 4.0, 6.0, 8.0])
    f = np.array([
        [1.0, 2.0, 3.0, 4.0],  # never reaches 6
        [1.0, 5.0, 7.0, 9.0],  # 6 between 4 and 6 mph: 4 + (6 - 5) / (7 - 5) * 2 = 5
        [6.0, 7.0, 8.0, 9.0],  # already at the lowest speed
        [1.0, 8.0, 2.0, 9.0],  # the first crossing counts: 2 + 5/7 * 2
        [1.0, np.nan, 7.0, 1.0],  # a missing run is not a crossing
    ])
    c = sl.crossings_on_grid(v, f, 6.0, "absorbed_power_w")
    assert c.status == [sl.NOT_REACHED, sl.REACHED, sl.BELOW_LOWEST, sl.REACHED, sl.REACHED]
    np.testing.assert_allclose(c.interpolated_mph[[1, 3]], [5.0, 2.0 + 10.0 / 7.0])
    np.testing.assert_array_equal(c.bracket_mph[4], [4.0, 6.0])
    assert np.isnan(c.speed_mph[[0, 2]]).all()
    assert "not reached" in c.describe(0, 2.0, 8.0, "W")
    assert "below the lowest speed" in c.describe(2, 2.0, 8.0, "W")
    with pytest.raises(InputError):
        sl.crossings_on_grid([4.0, 2.0], [[1.0, 2.0]], 6.0)


# -- BWHEELS --------------------------------------------------------------------------------

V0, DV = 5.0123457, 2.4691358


@pytest.fixture(scope="module")
def six_inch():
    return sl.bwheels(VEH, 6.0, V0, DV, 40.0)


def test_bwheels_stops_at_the_first_run_at_the_limit(six_inch):
    r = six_inch
    n = r.speeds_mph.size
    np.testing.assert_allclose(r.speeds_mph, V0 + DV * np.arange(n))
    assert r.stop_reason == "limit" and r.peak_g[-1] >= 2.5 and np.all(r.peak_g[:-1] < 2.5)
    assert r.crossing.status == [sl.REACHED]
    lo, hi = r.crossing.bracket_mph[0]
    assert lo == r.speeds_mph[-2] and hi == r.speeds_mph[-1]
    table = r.table()
    assert "ONE 6 INCH SEMICIRCULAR BUMP" in table and "STOPPED: a run reached 2.5 G" in table


def test_bwheels_stops_after_ten_speeds_or_past_the_final_one():
    low = sl.bwheels(VEH, 2.0, V0, DV, 40.0, validate=False)  # 2 in: far below 2.5 g
    assert low.stop_reason == "ten speeds" and low.speeds_mph.size == 10
    assert np.all(low.peak_g < 2.5)
    short = sl.bwheels(VEH, 2.0, V0, 5.0, 12.0, validate=False)
    assert short.stop_reason == "final speed"
    np.testing.assert_allclose(short.speeds_mph, [V0, V0 + 5.0])
    np.testing.assert_allclose(sl.bwheels_speeds(5, 2.5, 40), 5 + 2.5 * np.arange(10))
    np.testing.assert_allclose(sl.bwheels_speeds(5, 2.5, 0), [5.0])
    with pytest.raises(InputError):
        sl.bwheels_speeds(5, 2.5, 4)


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_bwheels_batched_gives_the_same_table(six_inch):
    b = sl.bwheels(VEH, 6.0, V0, DV, 40.0, batched=True, validate=False)
    assert b.stop_reason == six_inch.stop_reason
    np.testing.assert_array_equal(b.speeds_mph, six_inch.speeds_mph)
    np.testing.assert_allclose(b.peak_g, six_inch.peak_g, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.peak_g_30hz, six_inch.peak_g_30hz, rtol=1e-12, atol=0)


def test_bad_input_is_refused_before_any_run(tmp_path, capsys):
    from ridejax.terrain import Terrain

    wall = Terrain(np.r_[np.zeros(20), np.full(20, 3.0)], 0.5, label="A 3 FT WALL")
    with pytest.raises(InputError, match="ATAB"):
        sl.speed_limit_surface(VEH, [wall], SPEEDS)
    with pytest.raises(InputError, match="speeds"):
        sl.speed_limit_surface(VEH, TERRAINS, [5.0, -1.0], validate=False)
    write_terrain(wall, tmp_path / "WALL.ter")
    assert main(["surface", "m151a1", "--terrain", str(tmp_path / "WALL.ter")]) == 2
    assert main(["obstacle", "m151a1", "--speeds", "5:2.5"]) == 2
    assert main(["surface", "m151a1", "--speeds", "10:1:5"]) == 2
    err = capsys.readouterr().err
    assert "ATAB" in err and "--speeds" in err


def test_obstacle_profile_is_the_catalogs_semicircle():
    for h in (8, 12):
        a = sl.obstacle_terrain(h)
        b = load_terrain(f"ROUND{h}")
        np.testing.assert_array_equal(np.asarray(a.elevation), np.asarray(b.elevation))
        # The file holds 1 in as 0.08333333 ft (10 columns): 4e-9 relative.
        assert float(a.spacing) == pytest.approx(float(b.spacing), rel=1e-7)
        assert a.label == b.label
    tall = sl.obstacle_terrain(30)
    assert float(np.max(tall.elevation)) == 2.5
    with pytest.raises(InputError):
        sl.obstacle_terrain(-1)


# -- the 6 W surface and its refinement -----------------------------------------------------

TERRAINS = [random_profile(0.5, seed=1, n_points=61), random_profile(4.0, seed=7, n_points=61),
            random_profile(9.0, seed=3, n_points=61)]
SPEEDS = [5.5, 7.25, 9.5]


@pytest.fixture(scope="module")
def surface():
    return sl.speed_limit_surface(VEH, TERRAINS, SPEEDS, xtol_mph=1e-4, validate=False)


def test_surface_statuses_and_refined_speed(surface):
    c, p = surface.crossings, surface.grid["absorbed_power_w"]
    assert c.status == [sl.NOT_REACHED, sl.REACHED, sl.BELOW_LOWEST]
    assert np.all(p[0] < 6.0) and p[2, 0] >= 6.0 and p[1, 0] < 6.0 <= p[1, 1]
    v = c.speed_mph[1]
    assert c.refined and 5.5 < v < 7.25
    # Independent check: a single eager run (ride(), not the batched kernel) at the
    # refined speed absorbs the limit.  Allowed: the bracket tolerance times the local
    # slope (< 5 W/mph on this grid) plus the mean's sample-count steps (~P/n ~ 1e-3 W).
    res = ride(VEH, TERRAINS[1], v)
    assert res.absorbed_power_w == pytest.approx(6.0, abs=5.0 * 1e-4 + 2e-3)


def test_obstacle_surface_matches_bwheels(six_inch):
    s = sl.obstacle_surface(VEH, [6.0], six_inch.speeds_mph, xtol_mph=1e-4, validate=False)
    np.testing.assert_allclose(s.grid["peak_g"][0], six_inch.peak_g, rtol=1e-12)
    assert s.crossings.status == [sl.REACHED]
    v = s.crossings.speed_mph[0]
    lo, hi = six_inch.crossing.bracket_mph[0]
    assert lo < v < hi and s.crossings.refined
    # The refined speed is a root: the kernel at v reads the limit.  (The independent
    # single-run check of a refined speed is the 6 W test above.)
    plan = sw.Plan(VEH, [sl.obstacle_terrain(6.0)], min_speed_mph=V0, chunk_size=1,
                   max_batch=1)
    assert plan.evaluate([0], [v * MPH])["peak_g"][0] == pytest.approx(2.5, abs=1e-3)


def test_obstacle_crossing_is_the_surfaces_refined_speed(six_inch, capsys):
    """``obstacle --crossing`` and ``surface --obstacle-heights`` answer one question once.

    Both refine the same bracket with the same kernel to ``xtol`` = 0.001 mph (the
    command's default), so they agree to that; the interpolated estimate (``--no-refine``)
    is a different number, the secant between the two runs.
    """
    from ridejax.cli import main

    speeds = f"{V0}:{DV}:40"
    assert main(["obstacle", "m151a1", "--height", "6", "--speeds", speeds, "--crossing",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["limit_speed_refined"] is True
    s = sl.obstacle_surface(VEH, [6.0], six_inch.speeds_mph, xtol_mph=1e-3, validate=False)
    assert out["limit_speed_mph"] == pytest.approx(s.crossings.speed_mph[0], abs=1e-3)
    assert main(["obstacle", "m151a1", "--height", "6", "--speeds", speeds, "--crossing",
                 "--no-refine", "--json"]) == 0
    interp = json.loads(capsys.readouterr().out)
    assert interp["limit_speed_refined"] is False
    assert interp["limit_speed_mph"] == pytest.approx(six_inch.crossing.speed_mph[0], rel=1e-12)


def test_obstacle_envelope_is_the_running_minimum_over_heights(capsys):
    """Hand-made limits, heights out of order: 12 in above 10 in (the issue's case)."""
    from ridejax.commands.surface import _limit_table

    heights = np.array([12.0, 2.0, 10.0, 6.0])
    st = [sl.REACHED, sl.NOT_REACHED, sl.REACHED, sl.REACHED]
    v = np.array([4.68, np.nan, 4.11, 6.0])
    nan2 = np.full((4, 2), np.nan)
    cr = sl.Crossings("peak_g", 2.5, st, nan2, v.copy(), v.copy(), refined=True)

    class _Grid:  # what the table reads of a grid
        names = ["H12", "H2", "H10", "H6"]
        speeds_mph = np.array([2.0, 20.0])

    surf = sl.LimitSurface("JEEP", "obstacle", _Grid(), cr, heights_in=heights)
    # Sorted by height: 2 (none), 6 (6.0), 10 (4.11), 12 (4.68 -> 4.11 over 10 in).
    np.testing.assert_array_equal(surf.envelope_mph(), [4.11, np.inf, 4.11, 6.0])
    assert surf.non_monotone_heights() == [(10.0, 4.11, 12.0, 4.68)]
    text = _limit_table(surf, "G", "OBSTACLE")
    assert "not monotone in height (12 IN at 4.68 MPH is above 10 IN at 4.11 MPH)" in text
    assert "2 IN not reached, 6 IN 6.00, 10 IN 4.11, 12 IN 4.11" in text
    # A lower obstacle whose limit is unknown makes every taller one's envelope unknown.
    cr.status[3] = sl.BELOW_LOWEST
    assert np.isnan(surf.envelope_mph()[[0, 2, 3]]).all()
    assert sl.LimitSurface("JEEP", "terrain", _Grid(), cr).envelope_mph() is None


# -- implicit-function-theorem gradient of the limiting speed -------------------------------


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_limit_speed_gradient_matches_finite_differences_of_the_resolved_speed():
    """dv*/dp by the IFT against central differences of v* re-solved at p +/- h.

    Error budget, each part measured on this terrain: the re-solved root of the sampled
    model jitters by ~1e-4 mph (the metric is rough below ~0.002 mph: see
    ridejax.speed_limit), ~0.3 % of the +/-0.04 mph that these steps move it (the FD
    estimates at h, h/2, h/4 spread by 1 %); the central difference's truncation error,
    ~0.5 % at these steps (h -> h/2 moves it that much); the speed secant in the IFT,
    0.5 % (0.769 to 0.776 W/mph for steps of 0.1 % to 0.5 %).  2 % covers their sum.
    """
    ter = random_profile(3.0, seed=2, n_points=101)
    lo, hi = 9.0, 12.0
    n = steps_for(VEH, make_road(VEH, ter), lo * MPH)  # one kernel for every solve

    def resolved(veh):
        return sl.solve_limit_speed(veh, ter, lo, hi, xtol_mph=1e-8, n_steps=n)

    v0 = resolved(VEH)
    g = sl.limit_speed_gradient(VEH, ter, v0, n_steps=n)

    h_ws = 6.775  # 0.25 % of the sprung weight
    fd_ws = (resolved(eqx.tree_at(lambda v: v.sprung_weight, VEH, VEH.sprung_weight + h_ws))
             - resolved(eqx.tree_at(lambda v: v.sprung_weight, VEH,
                                    VEH.sprung_weight - h_ws))) / (2 * h_ws)

    def damper_y2(d):  # both shock absorbers' compression breakpoint force (200 lb)
        return eqx.tree_at(lambda v: [w.damper.curve.y for w in v.wheels], VEH,
                           [w.damper.curve.y.at[2].add(d) for w in VEH.wheels])

    h_y = 2.5  # lb
    fd_y = (resolved(damper_y2(h_y)) - resolved(damper_y2(-h_y))) / (2 * h_y)
    ift_ws = float(g.dv_dp.sprung_weight)
    ift_y = sum(float(w.damper.curve.y[2]) for w in g.dv_dp.wheels)
    assert ift_ws == pytest.approx(fd_ws, rel=0.02)
    assert ift_y == pytest.approx(fd_y, rel=0.02)
    assert abs(fd_ws) > 1e-3 and abs(fd_y) > 1e-3  # both matter: not a 0 == 0 check
    assert float(g.dv_dp.tire_diameter) == 0.0


# -- the command line -------------------------------------------------------------------------


def test_surface_cli_json_plot_and_no_recompilation(tmp_path, capsys, surface):
    files = []
    for k, t in enumerate(TERRAINS):
        files.append(str(write_terrain(t, tmp_path / f"T{k}.ter")))
    before = sw.trace_count()
    rc = main(["surface", "m151a1", "--terrain", *files, "--speeds", "5.5,7.25,9.5",
               "--xtol", "1e-4", "--json", "--no-progress", "--plot",
               str(tmp_path / "s.png"), "--out", str(tmp_path / "s.json")])
    assert rc == 0
    assert sw.trace_count() == before  # the API test's kernel served the CLI
    out = json.loads(capsys.readouterr().out)
    assert out == json.loads((tmp_path / "s.json").read_text()) | {"wall_s": out["wall_s"]}
    t = out["terrains"]
    assert t["limit"] == 6.0 and t["limit_units"] == "W" and t["speeds_mph"] == SPEEDS
    rows = t["rows"]
    assert [r["limit_status"] for r in rows] == surface.crossings.status
    np.testing.assert_allclose(rows[1]["absorbed_power_w"],
                               surface.grid["absorbed_power_w"][1], rtol=1e-12)
    assert rows[1]["limit_speed_mph"] == pytest.approx(surface.crossings.speed_mph[1],
                                                       abs=1e-9)
    assert rows[0]["limit_speed_mph"] is None
    assert out["units"]["absorbed_power"] == "W"
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rc = main(["surface", "m151a1", "--terrain", *files, "--speeds", "5.5,7.25,9.5",
               "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0 and "6 W SPEED PER TERRAIN" in text
    assert "not reached" in text and "reached below the lowest speed" in text
    assert main(["surface", "m151a1", "--terrain", str(tmp_path / "*.nothing")]) == 2


def test_obstacle_cli_table_batched_crossing_and_record(tmp_path, capsys, six_inch):
    speeds = f"{V0}:{DV}:40"
    assert main(["obstacle", "m151a1", "--height", "6", "--speeds", speeds,
                 "--crossing"]) == 0
    text = capsys.readouterr().out
    assert "PEAK ACCELERATION" in text and "2.5 G SPEED (PEAK):" in text
    assert f"{six_inch.peak_g[-1]:.2f}" in text
    assert main(["obstacle", "m151a1", "--height", "6", "--speeds", speeds, "--batched",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["peak_g"], six_inch.peak_g, rtol=1e-12)
    assert out["stop_reason"] == "limit" and out["batched"] is True
    rec = tmp_path / "one.npz"
    assert main(["obstacle", "m151a1", "--height", "6", "--initial", str(V0), "--final",
                 "0", "--out", str(rec)]) == 0
    assert str(rec) in capsys.readouterr().out
    r = load_record(rec)
    assert float(r["speed_mph"]) == pytest.approx(V0)
    assert str(r["terrain_label"]) == "ONE 6 INCH SEMICIRCULAR BUMP"
    assert json.loads(str(r["metrics_json"]))["peak_g"] == pytest.approx(six_inch.peak_g[0],
                                                                          rel=1e-12)


def test_surface_cli_ctrl_c_prints_what_was_finished(tmp_path, capsys, monkeypatch):
    # The kernel is replaced by a stand-in (no simulation): the first chunk "finishes",
    # Ctrl-C arrives during the second.  What is under test is the command's handling.
    calls = []

    def fake(self, sel, speeds, n_steps):
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        b = np.asarray(speeds).size
        return {k: np.full(b, 1.25) for k in sw.METRICS}

    monkeypatch.setattr(sw.Plan, "_chunk", fake)
    f = write_terrain(TERRAINS[0], tmp_path / "T0.ter")
    rc = main(["surface", "m151a1", "--terrain", str(f), "--speeds", "5,6,7,8",
               "--chunk-size", "2", "--no-progress", "--out", str(tmp_path / "x.json")])
    captured = capsys.readouterr()
    assert rc == 130
    assert "interrupted after 1 of 2 chunks (2 of 4 runs)" in captured.err
    # The --out file is not written; the finished chunk is kept in its journal.
    assert not (tmp_path / "x.json").exists() and (tmp_path / "x.json.partial").exists()
    assert "--resume continues from there" in captured.err, captured.err
    assert captured.out.count("1.25") == 2  # the finished runs are printed


def test_the_plan_made_ahead_is_the_one_the_grid_takes():
    """``surface_plan`` hands out its last plan again for the same vehicle and equal
    terrains (read twice: other objects, the same bytes), speeds and settings, as the
    surface command's compile-ahead thread and its grid ask; anything else differing
    makes a new plan."""
    from ridejax.speed_limit import surface_plan

    veh = load_vehicle("m151a1")
    a = [load_terrain("RAND100"), load_terrain("RAND200")]
    b = [load_terrain("RAND100"), load_terrain("RAND200")]
    p = surface_plan(veh, a, [5.0, 10.0], dt=1e-3)
    assert surface_plan(veh, b, [5.0, 10.0], dt=1e-3) is p
    assert surface_plan(veh, b, [5.0, 11.0], dt=1e-3) is not p
    c = [load_terrain("RAND100"), load_terrain("RAND250")]
    q = surface_plan(veh, b, [5.0, 10.0], dt=1e-3)
    assert surface_plan(veh, c, [5.0, 10.0], dt=1e-3) is not q
    assert surface_plan(load_vehicle("m151a1"), c, [5.0, 10.0], dt=1e-3) is not q
