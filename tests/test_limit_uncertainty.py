"""The limiting speed with its uncertainty over random courses (issue 18).

What comes from elsewhere: the t quantiles are the textbook table's (and scipy's when it
is installed); each course's speed is :func:`ridejax.speed_limit_surface` run here on
courses built here from the seed rule the module documents; the mean and interval are
recomputed by hand from those speeds with the table's quantile.  One small computation
(3 levels x 3 courses of 101 ft, 3 speeds) is shared by the module, so the file compiles
one kernel; the coverage check on real courses is slow (``-m slow``), and the README's
coverage figures are held to the study's committed output.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from helpers import REPO

import ridejax
from ridejax.errors import InputError
from ridejax.limit_uncertainty import (
    course_seed,
    interval_coverage,
    limit_speed_by_roughness,
    mean_interval,
    random_courses,
    student_t_quantile,
)
from ridejax.speed_limit import NOT_REACHED, REACHED

RMS = (0.5, 3.0, 4.0)  # 0.5 in: no 6 W speed by 25 mph on these courses (a level without)
N = 3
SEED = 7
SPEEDS = np.array([5.0, 15.0, 25.0])
POINTS = 101
CLI = ["surface", "m151a1", "--rms", "0.5,3,4", "--realizations", str(N), "--seed",
       str(SEED), "--speeds", "5,15,25", "--course-points", str(POINTS)]

# Student t quantiles from a printed table (two-sided 90 % and 95 % columns).
T_TABLE = [(0.95, 1, 6.314), (0.95, 2, 2.920), (0.95, 9, 1.833), (0.95, 30, 1.697),
           (0.975, 10, 2.228), (0.975, 4, 2.776), (0.95, math.inf, 1.645)]


def documented_seed(seed: int, rms_in: float, r: int) -> int:
    """The module docstring's rule, written out here."""
    ss = np.random.SeedSequence(seed, spawn_key=(round(rms_in * 1e6), r))
    return int(ss.generate_state(1, np.uint64)[0]) >> 11


@pytest.fixture(scope="module")
def jeep():
    return ridejax.load_vehicle("m151a1")


@pytest.fixture(scope="module")
def result(jeep):
    return limit_speed_by_roughness(jeep, RMS, SPEEDS, realizations=N, seed=SEED,
                                    n_points=POINTS)


# -- the t quantile ------------------------------------------------------------------------


@pytest.mark.parametrize("p, dof, table", T_TABLE)
def test_t_quantile_matches_the_printed_table(p, dof, table):
    assert abs(float(student_t_quantile(p, dof)) - table) < 5e-4
    assert abs(float(student_t_quantile(1 - p, dof)) + table) < 5e-4  # symmetric


def test_t_quantile_tends_to_the_normal_and_is_zero_at_the_median():
    assert abs(float(student_t_quantile(0.95, 1e5)) - 1.6448536) < 1e-4
    assert float(student_t_quantile(0.5, 7)) == 0.0
    got = student_t_quantile([0.95, 0.975], [9, 10])  # broadcast
    assert got.shape == (2,) and np.allclose(got, [1.833, 2.228], atol=5e-4)


def test_t_quantile_against_scipy_where_installed():
    stats = pytest.importorskip("scipy.stats")
    p = np.array([0.6, 0.9, 0.95, 0.975, 0.995, 0.05])
    for dof in (1, 2.5, 9, 30, 1000):
        assert np.allclose(student_t_quantile(p, dof), stats.t.ppf(p, dof), rtol=1e-10,
                           atol=1e-12)


@pytest.mark.parametrize("p, dof, field", [(1.0, 5, "prob"), (0.0, 5, "prob"),
                                           (0.95, 0, "dof"), (0.95, math.nan, "dof")])
def test_t_quantile_refuses_bad_arguments(p, dof, field):
    with pytest.raises(InputError) as e:
        student_t_quantile(p, dof)
    assert e.value.field == field


# -- the interval of a mean, by hand --------------------------------------------------------

SPEEDS_10 = np.array([21.3, 18.7, 25.0, 19.9, 22.4, 17.6, 24.1, 20.8, 23.5, 19.0])


def test_t_interval_is_mean_plus_minus_table_t_times_standard_error():
    m, lo, hi = mean_interval(SPEEDS_10)
    mean = sum(SPEEDS_10) / 10
    s = math.sqrt(sum((v - mean) ** 2 for v in SPEEDS_10) / 9)
    half = 1.833 * s / math.sqrt(10)
    assert abs(m - mean) < 1e-12
    assert abs(lo - (mean - half)) < 5e-4 * s and abs(hi - (mean + half)) < 5e-4 * s
    m80, lo80, _ = mean_interval(SPEEDS_10, confidence=0.95)  # 95 %: t_{0.975, 9} = 2.262
    assert abs((m80 - lo80) - 2.262 * s / math.sqrt(10)) < 5e-4 * s


def test_bootstrap_interval_is_reproducible_and_near_t_for_a_large_normal_sample():
    x = np.random.default_rng(3).normal(20.0, 3.0, 400)
    _, lo_t, hi_t = mean_interval(x)
    _, lo, hi = mean_interval(x, method="bootstrap", rng=np.random.default_rng(5))
    _, lo2, hi2 = mean_interval(x, method="bootstrap", rng=np.random.default_rng(5))
    assert (lo, hi) == (lo2, hi2)
    assert abs((hi - lo) / (hi_t - lo_t) - 1) < 0.1 and lo < x.mean() < hi


def test_t_interval_covers_a_normal_mean_ninety_percent_of_the_time():
    """For normal data the t interval is exact: the coverage check must find 90 %."""
    pop = np.random.default_rng(11).normal(25.0, 4.0, 5000)
    c = interval_coverage(pop, 10, draws=4000, rng=np.random.default_rng(12))
    assert abs(c["covered"] - 0.90) < 3 * math.sqrt(0.09 / 4000) + 0.005, c
    assert c["truth_mph"] == pytest.approx(pop.mean(), abs=0)


@pytest.mark.parametrize("kw, field", [
    (dict(speeds_mph=[20.0]), "speeds_mph"),
    (dict(speeds_mph=[20.0, math.nan]), "speeds_mph"),
    (dict(speeds_mph=[20.0, 21.0], confidence=1.0), "confidence"),
    (dict(speeds_mph=[20.0, 21.0], method="normal"), "method"),
])
def test_mean_interval_refuses_bad_arguments(kw, field):
    with pytest.raises(InputError) as e:
        mean_interval(**kw)
    assert e.value.field == field


# -- seeds -----------------------------------------------------------------------------------


def test_course_seeds_follow_the_documented_rule_and_all_differ():
    seeds = [course_seed(SEED, x, r) for x in (1.0, 2.0, 3.0) for r in range(50)]
    assert seeds == [documented_seed(SEED, x, r) for x in (1.0, 2.0, 3.0) for r in range(50)]
    assert len(set(seeds)) == len(seeds) and all(0 <= s < 2**53 for s in seeds)
    assert course_seed(SEED + 1, 1.0, 0) != course_seed(SEED, 1.0, 0)


def test_courses_are_reproducible_and_a_level_does_not_depend_on_the_others():
    a = random_courses((2.0, 4.0), 5, SEED, n_points=64)
    b = random_courses((4.0,), 2, SEED, n_points=64)  # 4 in alone, first 2 courses
    assert [t.name for t in a[5:7]] == ["RAND400-001", "RAND400-002"]
    for t, u in zip(a[5:7], b, strict=True):
        assert np.array_equal(np.asarray(t.elevation), np.asarray(u.elevation))
    again = random_courses((2.0, 4.0), 5, SEED, n_points=64)
    assert all(np.array_equal(np.asarray(t.elevation), np.asarray(u.elevation))
               for t, u in zip(a, again, strict=True))
    ref = ridejax.random_profile(2.0, seed=documented_seed(SEED, 2.0, 3), n_points=64)
    assert np.array_equal(np.asarray(a[3].elevation), np.asarray(ref.elevation))
    # No two courses of a run are one shape (scaled): every pair's correlation is < 1.
    z = np.array([np.asarray(t.elevation) for t in a])
    z = z - z.mean(axis=1, keepdims=True)
    corr = (z @ z.T) / np.outer(np.linalg.norm(z, axis=1), np.linalg.norm(z, axis=1))
    assert np.max(np.abs(corr - np.eye(len(a)))) < 0.99
    assert all(abs(t.rms_in() - x) < 1e-5 for t, x in zip(a, [2.0] * 5 + [4.0] * 5,
                                                           strict=True))


# -- one computation, checked against speed_limit_surface run here ---------------------------


def test_each_course_speed_is_speed_limit_surface_on_the_same_courses(jeep, result):
    courses = [ridejax.random_profile(x, seed=documented_seed(SEED, x, r), n_points=POINTS)
               for x in RMS for r in range(N)]
    surf = ridejax.speed_limit_surface(jeep, courses, SPEEDS)
    status = np.array(surf.crossings.status).reshape(len(RMS), N)
    assert [list(row) for row in result.status] == status.tolist()
    want = np.where(status == REACHED, np.asarray(surf.crossings.speed_mph).reshape(
        len(RMS), N), np.nan)
    assert np.allclose(result.speeds_mph, want, rtol=1e-12, atol=0, equal_nan=True)
    assert np.array_equal(result.course_seeds, [[documented_seed(SEED, x, r) for r in range(N)]
                                                for x in RMS])
    assert (len(result.surface.grid.names) == len(RMS) * N  # one surface: every course
            and result.surface.crossings.refined)


def test_level_mean_and_interval_by_hand_with_the_table_quantile(result):
    t_2 = 2.920  # t_{0.95, 2}: 90 % two-sided, n - 1 = 2
    complete = [i for i in range(len(RMS)) if all(s == REACHED for s in result.status[i])]
    assert complete, "no level with every course reaching 6 W: the test needs one"
    for i in complete:
        v = [float(x) for x in result.speeds_mph[i]]
        mean = sum(v) / N
        s = math.sqrt(sum((x - mean) ** 2 for x in v) / (N - 1))
        half = t_2 * s / math.sqrt(N)
        assert abs(result.mean_mph[i] - mean) < 1e-12
        assert abs(result.std_mph[i] - s) < 1e-12
        assert abs(result.low_mph[i] - (mean - half)) < 5e-4 * s
        assert abs(result.high_mph[i] - (mean + half)) < 5e-4 * s
    assert result.method_description() == "Student t, 90 %, n-1 = 2 dof"


def test_a_level_with_courses_that_never_reach_the_limit_says_so(result):
    i = 0  # 0.5 in
    c = result.counts(i)
    assert c["reached"] + c["not_reached"] + c["below_lowest"] + c["not_determined"] == N
    assert c["not_reached"] >= 1, "the 0.5 in courses reach 6 W by 25 mph: pick a lower level"
    assert math.isnan(result.mean_mph[i]) and math.isnan(result.low_mph[i])
    row = result.to_json(grid=False)["levels"][i]
    assert row["mean_speed_mph"] is None and row["interval_low_mph"] is None
    assert row["not_reached"] == c["not_reached"]
    assert f"{c['not_reached']} not reached by 25 MPH (of {N})" in row["note"]
    if c["not_reached"] + c["reached"] == N:  # the bound: missing courses at 25 mph
        got = [float(x) if s == REACHED else 25.0 for x, s in
               zip(result.speeds_mph[i], result.status[i], strict=True)]
        assert result.mean_at_least_mph[i] == pytest.approx(sum(got) / N, abs=1e-12)
        assert row["mean_at_least_mph"] == pytest.approx(sum(got) / N, abs=1e-12)
    line = [ln for ln in result.table().splitlines() if ln.startswith("   0.50")][0]
    assert "no mean or interval" in line and f"{c['reached']}/{N}" in line
    assert [s for s in result.status[i] if s != REACHED] == [NOT_REACHED] * (N - c["reached"])


def test_json_is_strict_and_holds_every_course(result):
    d = result.to_json()
    text = json.dumps(d, allow_nan=False)  # NaN is None: a strict reader can read it
    back = json.loads(text)
    assert back["method"] == "t" and back["confidence"] == 0.9 and back["seed"] == SEED
    assert [lv["rms_in"] for lv in back["levels"]] == list(RMS)
    for i, lv in enumerate(back["levels"]):
        assert [c["seed"] for c in lv["courses"]] == [documented_seed(SEED, RMS[i], r)
                                                      for r in range(N)]
        assert [c["limit_status"] for c in lv["courses"]] == list(result.status[i])
    assert len(back["surface"]["rows"]) == len(RMS) * N


def test_result_is_immutable(result):
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.seed = 3
    with pytest.raises(ValueError):
        result.speeds_mph[0, 0] = 1.0


def test_table_states_the_method_and_each_level(result):
    t = result.table()
    assert "Student t, 90 %, n-1 = 2 dof, of the level's mean speed" in t
    for i, x in enumerate(RMS):
        if math.isfinite(result.mean_mph[i]):
            assert (f"{x:7.2f}   {N:4d}/{N:<4d} {result.mean_mph[i]:7.2f}  "
                    f"{result.low_mph[i]:7.2f} - {result.high_mph[i]:7.2f}") in t


def test_plot_draws_the_band_on_given_axes(result, tmp_path):
    from ridejax.plotting import _pyplot, plot_speed_limit_summary

    plt = _pyplot()
    fig, ax = plt.subplots()
    assert result.plot(ax) is fig
    band = [c for c in ax.collections if type(c).__name__ in ("PolyCollection",
                                                               "FillBetweenPolyCollection")]
    assert band, "no band"
    ys = np.concatenate([p.vertices[:, 1] for c in band for p in c.get_paths()])
    ok = np.isfinite(result.low_mph)
    assert np.isclose(ys.min(), result.low_mph[ok].min()) and np.isclose(
        ys.max(), result.high_mph[ok].max())
    plt.close(fig)
    p = plot_speed_limit_summary(None, None, tmp_path / "lev.png", levels=result)
    assert p.stat().st_size > 1000


@pytest.mark.parametrize("kw, field", [
    (dict(realizations=1), "realizations"),
    (dict(realizations=2.5), "realizations"),
    (dict(rms=(1.0, -1.0)), "rms_in"),
    (dict(rms=(1.0, math.nan)), "rms_in"),
    (dict(rms=(1.0, 1.0)), "rms_in"),
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(method="jackknife"), "method"),
    (dict(confidence=90), "confidence"),
])
def test_bad_arguments_are_input_errors_naming_the_field(jeep, kw, field):
    args = dict(rms=(1.0, 2.0), realizations=3, seed=1) | kw
    with pytest.raises(InputError) as e:
        limit_speed_by_roughness(jeep, args.pop("rms"), SPEEDS, **args)
    assert e.value.field == field


# -- the command line -------------------------------------------------------------------------


def test_cli_json_and_out_are_the_python_result_with_the_bootstrap(result, tmp_path, capsys):
    """The command's courses and speeds are the Python result's; its --interval bootstrap
    is mean_interval's bootstrap drawing from the generator the module documents."""
    from ridejax.cli import main

    out, png = tmp_path / "lev.json", tmp_path / "lev.png"
    assert main(CLI + ["--interval", "bootstrap", "--json", "--out", str(out), "--plot",
                       str(png)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed and png.stat().st_size > 1000
    lev = printed["roughness_levels"]
    assert printed["terrains"] is None and lev["method"] == "bootstrap"
    assert lev["method_description"] == "percentile bootstrap, 90 %, 10000 resamples"
    rng = np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=(0,)))
    for i, (a, b) in enumerate(zip(lev["levels"], result.to_json(grid=False)["levels"],
                                   strict=True)):
        assert [c["seed"] for c in a["courses"]] == [c["seed"] for c in b["courses"]]
        va, vb = ([math.nan if c["limit_speed_mph"] is None else c["limit_speed_mph"]
                   for c in x["courses"]] for x in (a, b))
        assert np.allclose(va, vb, rtol=1e-12, atol=0, equal_nan=True)
        if b["mean_speed_mph"] is None:
            assert a["mean_speed_mph"] is None and a["interval_low_mph"] is None
            continue
        m, lo, hi = mean_interval(result.speeds_mph[i], method="bootstrap", rng=rng)
        assert a["mean_speed_mph"] == pytest.approx(b["mean_speed_mph"], rel=1e-12)
        assert (a["interval_low_mph"], a["interval_high_mph"]) == pytest.approx(
            (float(lo), float(hi)), rel=1e-12)
    # The output rule: an existing --out is refused (before any run) without --force.
    assert main(CLI + ["--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.parametrize("extra, flag, words", [
    (["--terrain", "RAND200"], "--rms and --terrain", "not both"),
    (["--no-terrains", "--obstacle-heights", "4"], "--rms and --no-terrains", "not both"),
    (["--realizations", "1"], "--realizations", ">= 2"),
    (["--realizations", "2.5"], "--realizations", "whole number"),
    (["--seed", "1.5"], "--seed", "whole number >= 0"),
    (["--seed", "-2"], "--seed", "whole number >= 0"),
])
def test_cli_bad_options_are_named(extra, flag, words, capsys):
    from ridejax.cli import main

    assert main(CLI + extra) == 2
    err = capsys.readouterr().err
    assert f"field {flag}" in err and words in err and "Traceback" not in err, err


@pytest.mark.parametrize("rms, words", [("1,0", "> 0"), ("1,nan", "> 0"), ("1,x", "comma"),
                                        ("2,2", "distinct")])
def test_cli_bad_rms_is_named(rms, words, capsys):
    from ridejax.cli import main

    assert main(["surface", "m151a1", "--rms", rms]) == 2
    err = capsys.readouterr().err
    assert "field --rms" in err and words in err, err


def test_cli_course_options_need_rms(capsys):
    from ridejax.cli import main

    assert main(["surface", "m151a1", "--terrain", "RAND200", "--seed", "3"]) == 2
    assert "expected --rms with --seed" in capsys.readouterr().err


def test_cli_ctrl_c_says_where_and_writes_nothing(monkeypatch, capsys, tmp_path):
    import ridejax.speed_limit as sl
    from ridejax.cli import main
    from ridejax.sweep import SweepInterrupted, SweepResult

    def raiser(exc):
        def f(*a, **k):
            raise exc
        return f

    out = tmp_path / "x.json"
    monkeypatch.setattr(sl, "speed_limit_surface", raiser(KeyboardInterrupt()))
    assert main(CLI + ["--out", str(out)]) == 130
    assert "setting up the random course grid" in capsys.readouterr().err
    partial = SweepResult(speeds_mph=SPEEDS, names=["RAND050-001"], labels=["x"],
                          rms_in=np.array([0.5]),
                          values={"absorbed_power_w": np.array([[0.1, np.nan, np.nan]])},
                          n_steps=10, dt=1e-3, chunk_size=1, chunks_done=1, chunks_total=3,
                          n_devices=1)
    monkeypatch.setattr(sl, "speed_limit_surface", raiser(SweepInterrupted(partial)))
    assert main(CLI + ["--json", "--out", str(out)]) == 130
    cap = capsys.readouterr()
    assert json.loads(cap.out)["interrupted"] is True and "1 of 3 chunks" in cap.err
    assert not out.exists()


# -- coverage ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_t_interval_coverage_on_real_courses(jeep):
    """40 courses of 4 in RMS (201 ft) as the truth: the 90 % t interval from 10 of them
    holds their mean about 90 % of the time (the study does 200 courses x 3 levels)."""
    res = limit_speed_by_roughness(jeep, (4.0,), np.arange(6.0, 40.1, 2.0), realizations=40,
                                   seed=21, n_points=201)
    assert res.counts(0)["reached"] == 40
    c = interval_coverage(res.speeds_mph[0], 10, draws=4000, rng=np.random.default_rng(4))
    assert 0.85 <= c["covered"] <= 0.95, c


def test_readme_quotes_the_committed_coverage_study():
    data = json.loads((REPO / "studies/figures/limit_interval_coverage.json").read_text())
    readme = " ".join((REPO / "README.md").read_text().split())
    m = re.search(r"the 90 % t interval from 10 courses holds it ([\d.]+) %, ([\d.]+) % and "
                  r"([\d.]+) % of the time at ([\d.]+), ([\d.]+) and ([\d.]+) in", readme)
    assert m, "the README's coverage sentence changed: update this test"
    levels = {lv["rms_in"]: lv for lv in data["levels"]}
    for pct, x in zip(m.groups()[:3], m.groups()[3:], strict=True):
        assert pct == f"{100 * levels[float(x)]['t']['10']['covered']:.1f}", (pct, x)
    assert data["command"] in readme
