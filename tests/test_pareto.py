"""The front between ride and obstacle peak (ridejax.pareto, ``ridejax pareto``).

Default suite (cheap, no gradient kernel): the dominance rule on hand-made points, the
command's input errors (refused before any computation), the plot on a hand-made front.
Slow (one small front: its gradient kernel takes about a minute of CPU to trace and
compile on this box): the end points against single-objective tunes, every design
non-dominated on the reference path re-run from its written file, the command's
success path.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import ridejax
from ridejax import cli
from ridejax.pareto import ParetoFront, non_dominated

# -- the dominance rule (hand-made) -------------------------------------------------------


def test_non_dominated_on_hand_made_points():
    pts = np.array([
        [1.0, 5.0],   # front
        [2.0, 3.0],   # front
        [3.0, 3.0],   # dominated by [2, 3] (equal in one, worse in the other)
        [4.0, 1.0],   # front
        [4.0, 4.0],   # dominated by [2, 3]
        [2.0, 3.0],   # equal to a front point: neither dominates the other
        [np.nan, 0.0],  # not determined
    ])
    assert non_dominated(pts).tolist() == [True, True, False, True, False, True, False]
    assert non_dominated(np.array([[1.0, 1.0]])).tolist() == [True]
    with pytest.raises(ridejax.InputError):
        non_dominated(np.ones(3))


# -- a hand-made front for the plot and the outputs ----------------------------------------


def _hand_made_front(verified: bool = True) -> ParetoFront:
    veh = ridejax.load_vehicle("m151a1")
    from ridejax.design import DesignSpace
    from ridejax.dynamics import DEFAULT_SMOOTHING

    space = DesignSpace.of(veh, vary=("damper",))
    p0 = np.asarray(space.vector(veh), float)
    power = np.array([3.0, 3.2, 3.1, 3.8])
    peak = np.array([1.2, 1.0, 1.3, 0.8])  # design 3 is dominated by design 1
    k = power.size
    return ParetoFront(
        vehicle_name="HAND MADE", initial=veh, designs=(veh,) * k, space=space,
        params=np.tile(p0, (k, 1)), weights=np.linspace(1, 0, k), courses=("A", "B"),
        speeds_mph=(10.0,), heights_in=(6.0,), obstacle_speeds_mph=(5.0,),
        temperatures_g=np.array([0.01]), model_power_w=power + 0.01,
        model_peak_g=peak + 0.01, model_true_peak_g=peak, start_model_power_w=4.0, start_model_peak_g=1.4,
        reference_power_w=power if verified else np.full(k, np.nan),
        reference_peak_g=peak if verified else np.full(k, np.nan),
        start_reference_power_w=4.0 if verified else np.nan,
        start_reference_peak_g=1.4 if verified else np.nan,
        non_dominated=non_dominated(np.stack([power, peak], 1)), start_dominated=True,
        history_objective=np.ones((2, k)), history_power_w=np.ones((2, k)),
        history_peak_g=np.ones((2, k)), steps=1, learning_rate=0.1,
        smoothing=DEFAULT_SMOOTHING, dt_s=1e-3, verified=verified, wall_s={})


def test_plot_pareto_marks_start_front_and_dominated(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from ridejax.plotting import plot_pareto

    res = _hand_made_front()
    fig = plot_pareto(res)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    front = next(ln for lab, ln in lines.items() if lab.startswith("non-dominated"))
    # The front joined in order of power: designs 1, 2, 4 (3 is dominated).
    assert np.allclose(front.get_xdata(), [3.0, 3.2, 3.8])
    dom = next(ln for lab, ln in lines.items() if lab.startswith("dominated"))
    assert np.allclose(dom.get_xdata(), [3.1]) and np.allclose(dom.get_ydata(), [1.3])
    assert dom.get_markerfacecolor() == "none"  # open: distinguishable from the front
    start = lines["starting design"]
    assert start.get_marker() == "*" and np.allclose(start.get_xdata(), [4.0])
    assert "W" in ax.get_xlabel() and "g" in ax.get_ylabel()
    # On given axes, and to a file (atomically).
    import matplotlib.pyplot as plt

    f2, a2 = plt.subplots()
    assert plot_pareto(res, a2) is f2
    path = plot_pareto(_hand_made_front(verified=False), path=tmp_path / "front.png")
    assert path.stat().st_size > 1000
    plt.close("all")


def test_table_and_json_of_a_front(tmp_path):
    res = _hand_made_front()
    text = res.table()
    assert "REFERENCE PATH" in text and text.count("\n") >= 6
    out = json.loads(json.dumps(res.to_json()))
    assert [d["non_dominated"] for d in out["designs"]] == [True, True, False, True]
    assert out["start"]["reference_power_w"] == 4.0
    paths = res.write_vehicles(tmp_path)
    assert [p.name for p in paths] == ParetoFront.file_names(res.weights)
    assert ridejax.read_vehicle(paths[0]).name == ridejax.load_vehicle("m151a1").name
    with pytest.raises(ridejax.InputError, match="does not exist yet"):
        res.write_vehicles(tmp_path)  # refused without force
    res.write_vehicles(tmp_path, force=True)


# -- the command's input errors (before any computation) -----------------------------------


@pytest.mark.parametrize("argv, field", [
    (["--weights", "1,0.5,1.5"], "--weights"),
    (["--weights", "1,0", "--designs", "3"], "--weights"),
    (["--designs", "1"], "--designs"),
    (["--obstacle-heights", "6,x"], "--obstacle-heights"),
    (["--obstacle-heights", "0"], "--obstacle-heights"),
    (["--speeds", "10,-5"], "--speeds"),
    (["--steps", "0"], "--steps"),
    (["--vary", "tire"], "--vary"),
])
def test_cli_names_the_bad_option(argv, field, capsys):
    rc = cli.main(["pareto", "m151a1", "--terrain", "BUMPS3", *argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert field in err and "Traceback" not in err
    assert err.count("\n") <= 2


def test_cli_refuses_to_replace_a_design_file_before_any_work(tmp_path, capsys):
    out = tmp_path / "front"
    out.mkdir()
    name = ParetoFront.file_names([1.0, 0.0])[1]
    (out / name).write_text("keep me\n")
    rc = cli.main(["pareto", "m151a1", "--terrain", "BUMPS3", "--weights", "1,0",
                   "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and name in err and "--force" in err
    assert (out / name).read_text() == "keep me\n"
    rc = cli.main(["pareto", "m151a1", "--terrain", "BUMPS3", "--out",
                   str(tmp_path / "no" / "such")])
    assert rc == 2 and "--out" in capsys.readouterr().err


# -- a small front (slow) -----------------------------------------------------------------

STEPS, LR = 12, 0.25
SPEEDS, HEIGHTS, O_SPEEDS = (15.0,), (6.0,), (5.0,)


def _courses():
    from ridejax.roughness import random_profile

    return [random_profile(r, seed=700 + k, n_points=41, spacing_ft=1.0)
            for k, r in enumerate((1.0, 3.0))]


@pytest.fixture(scope="module")
def front():
    veh = ridejax.load_vehicle("m151a1")
    res = ridejax.pareto_front(veh, _courses(), SPEEDS, HEIGHTS, O_SPEEDS, n_designs=4,
                               steps=STEPS, learning_rate=LR, progress=False)
    return veh, res


@pytest.mark.slow  # the front's gradient kernel: about a minute of CPU on 2 cores
def test_end_points_agree_with_single_objective_tunes(front):
    """w = 1 and w = 0 against ridejax.tune.tune on each objective alone, same steps and
    learning rate.  Tolerance: the two solve the same problem by the same projected Adam;
    they differ only by the front's scaling of each objective by its starting value
    (Adam is invariant to it but for its eps = 1e-8, an absolute term beside sqrt(v)) and
    the batch's summation order (1e-15): 1e-5 relative in the objective.  In the design,
    1e-3 typical changes: a variable whose gradient is small (1e-6 per typical change:
    a flat direction) feels eps at the 1e-2 level in its Adam step, and moves by up to
    2e-4 typical changes apart over the 12 steps (measured), with no effect on the
    objective at 1e-5."""
    from ridejax.speed_limit import obstacle_terrain
    from ridejax.tune import tune

    veh, res = front
    typ = res.space.typical_change(veh)
    ride = tune(veh, res.space, _courses(), list(SPEEDS), objective="absorbed_power",
                steps=STEPS, learning_rate=LR, progress=False)
    obs = tune(veh, res.space, [obstacle_terrain(h) for h in HEIGHTS], list(O_SPEEDS),
               objective="smooth_peak_1pct", steps=STEPS, learning_rate=LR, progress=False)
    assert res.weights[0] == 1.0 and res.weights[-1] == 0.0
    np.testing.assert_allclose(res.model_power_w[0], ride.history.objective[-1], rtol=1e-5)
    np.testing.assert_allclose(res.model_peak_g[-1], obs.history.objective[-1], rtol=1e-5)
    assert np.max(np.abs(res.params[0] - ride.history.params[-1]) / typ) < 1e-3
    assert np.max(np.abs(res.params[-1] - obs.history.params[-1]) / typ) < 1e-3
    # And each end point is the best of the front in its own objective (model).
    assert res.model_power_w[0] <= res.model_power_w.min() + 1e-12
    assert res.model_peak_g[-1] <= res.model_peak_g.min() + 1e-12


@pytest.mark.slow  # the front fixture, and 2 x 5 reference runs
def test_every_design_is_non_dominated_on_the_reference_path(front, tmp_path):
    """Each design's file, written and read back here, re-run on the exact reference path
    by this test; dominance checked pairwise by hand (not with non_dominated)."""
    from ridejax.speed_limit import obstacle_terrain

    veh, res = front
    paths = res.write_vehicles(tmp_path)
    vals = []
    for p in paths:
        v = ridejax.read_vehicle(p)
        power = np.mean([ridejax.ride(v, t, s, reference=True).absorbed_power_w
                         for t in _courses() for s in SPEEDS])
        peak = np.mean([ridejax.ride(v, obstacle_terrain(h), s, reference=True).peak_g
                        for h in HEIGHTS for s in O_SPEEDS])
        vals.append((power, peak))
    vals = np.array(vals)
    np.testing.assert_allclose(vals[:, 0], res.reference_power_w, rtol=1e-9)
    np.testing.assert_allclose(vals[:, 1], res.reference_peak_g, rtol=1e-9)
    for i in range(len(vals)):
        for j in range(len(vals)):
            if i != j:
                assert not (np.all(vals[j] <= vals[i]) and np.any(vals[j] < vals[i])), (
                    f"design {j + 1} dominates design {i + 1}: {vals[j]} vs {vals[i]}")
    assert res.non_dominated.all()
    # The ends differ: a trade-off, not one point.
    assert vals[0, 0] < vals[-1, 0] and vals[-1, 1] < vals[0, 1]


@pytest.mark.slow  # a second front (the command builds its own design space: a new kernel)
def test_cli_writes_the_front(tmp_path, capsys):
    from ridejax.roughness import random_profile

    ter = tmp_path / "rough.ter"
    ridejax.write_terrain(random_profile(2.0, seed=9, n_points=41, spacing_ft=1.0), ter)
    out = tmp_path / "front"
    rc = cli.main(["pareto", "m151a1", "--terrain", str(ter), "--speeds", "15",
                   "--obstacle-heights", "6", "--obstacle-speeds", "5", "--weights", "1,0",
                   "--steps", "2", "--out", str(out), "--quiet", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    data = json.loads(cap.out)
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([*ParetoFront.file_names([1.0, 0.0]), "pareto.json",
                            "pareto.png"])
    assert json.loads((out / "pareto.json").read_text())["designs"][0]["file"]
    # The reported reference values are those of the written files (independent re-run).
    v = ridejax.read_vehicle(out / ParetoFront.file_names([1.0, 0.0])[0])
    p = ridejax.ride(v, ridejax.read_terrain(ter), 15.0, reference=True).absorbed_power_w
    assert data["designs"][0]["reference_power_w"] == pytest.approx(p, rel=1e-9)
    # A second run is refused (files exist), then allowed with --force.
    rc = cli.main(["pareto", "m151a1", "--terrain", str(ter), "--weights", "1,0",
                   "--out", str(out)])
    assert rc == 2 and "--force" in capsys.readouterr().err


@pytest.mark.parametrize("as_json", [False, True])
def test_cli_ctrl_c_writes_nothing(monkeypatch, tmp_path, capsys, as_json):
    """A Ctrl-C while the front is computed (the engine stubbed to raise where it would
    land): exit 130, the interrupted message (a JSON object with --json), no file."""
    import ridejax.pareto

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ridejax.pareto, "pareto_front", interrupted)
    out = tmp_path / "front"
    rc = cli.main(["pareto", "m151a1", "--terrain", "BUMPS3", "--weights", "1,0",
                   "--out", str(out), *(["--json"] if as_json else [])])
    cap = capsys.readouterr()
    assert rc == 130 and "interrupted" in cap.err
    if as_json:
        assert json.loads(cap.out)["interrupted"] is True
    assert not out.exists() or not any(out.iterdir())


_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "1e-300", "1e6", "x", "", "5", "0.5",
           "1_0", "1e400", "0x10", "3:1:2", "1,nan", "5,1e6", "1,0.5,0"]
_OPTIONS = ["--speeds", "--obstacle-heights", "--obstacle-speeds", "--designs", "--weights",
            "--steps", "--learning-rate"]


def test_cli_options_never_a_traceback(monkeypatch, capsys):
    """Every value of every numeric option: an InputError naming the option (exit 2), or
    the engine (stubbed) reached with finite numbers."""
    import math

    import ridejax.pareto

    class Ran(Exception):
        pass

    def stub(vehicle, terrains, speeds, heights, o_speeds, **kw):
        for v in [*speeds, *heights, *o_speeds, kw["learning_rate"], kw["steps"],
                  *kw["weights"]]:
            assert math.isfinite(float(v))
        raise Ran

    monkeypatch.setattr(ridejax.pareto, "pareto_front", stub)
    for opt in _OPTIONS:
        for val in _VALUES:
            try:
                rc = cli.main(["pareto", "m151a1", "--terrain", "BUMPS3", f"{opt}={val}"])
            except Ran:
                continue
            err = capsys.readouterr().err
            assert rc == 2 and opt in err and "Traceback" not in err, (opt, val, err)


@pytest.mark.parametrize("kw, field", [
    (dict(weights=[1.0, 1.5]), "weights"),
    (dict(n_designs=1), "n_designs"),
    (dict(obstacle_heights_in=()), "obstacle_heights_in"),
    (dict(obstacle_heights_in=(6.0, -2.0)), "obstacle_heights_in"),
    (dict(obstacle_speeds_mph=(0.0,)), "obstacle_speeds_mph"),
    (dict(speeds_mph=(float("nan"),)), "speeds_mph"),
    (dict(steps=0), "steps"),
    (dict(learning_rate=-1.0), "learning_rate"),
])
def test_python_call_names_the_bad_argument(kw, field):
    veh = ridejax.load_vehicle("m151a1")
    args = dict(terrains=[ridejax.load_terrain("BUMPS3")], progress=False)
    with pytest.raises(ridejax.InputError) as e:
        ridejax.pareto_front(veh, **{**args, **kw})
    assert e.value.field == field
    with pytest.raises(ridejax.InputError):
        ridejax.pareto_front(veh, [], progress=False)
