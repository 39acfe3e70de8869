"""Design variables that respect the physics (issue 13, item 2).

A design variable that validation forbids is a trap: ``ridejax sensitivity`` used to
rank the damper's (0 rate, 0 force) knot, and any file that moved it was refused ("a
damper cannot push at rest").  A :class:`~ridejax.design.DesignSpace` now leaves out
whatever sets a damper's or a tire's value at 0, and keeps each typical change inside
the range validation's curve rules allow (:meth:`DesignSpace.limits`).  The checks are
from outside: each variable is moved by its typical change, the vehicle is written with
``ridejax.cards.write_vehicle``, read back, and must pass what ``ridejax check`` runs
(``validate_vehicle`` and the 3.8 s data check, settled) and a ride.
"""

from __future__ import annotations

import json
import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax.cards import read_vehicle, write_vehicle
from ridejax.cli import main
from ridejax.curves import PiecewiseLinear
from ridejax.datacheck import data_check
from ridejax.design import DesignSpace, _pinned
from ridejax.errors import InputError
from ridejax.speed_limit import obstacle_terrain
from ridejax.validate import validate_vehicle


def test_what_sets_the_value_at_zero_is_pinned():
    knot_at_zero = PiecewiseLinear([-2.9, 0.0, 1.2], [-480.0, 0.0, 200.0], 0.0, 0.0)
    assert _pinned(knot_at_zero) == {("x", 1), ("y", 1)}
    inside = PiecewiseLinear([-2.9, -0.5, 0.4, 1.2], [-480.0, -80.0, 60.0, 200.0], 0.0, 0.0)
    assert _pinned(inside) == {("x", 1), ("y", 1), ("x", 2), ("y", 2)}
    left = PiecewiseLinear([0.3, 1.2], [50.0, 200.0], 160.0, 0.0)
    assert _pinned(left) == {("x", 0), ("y", 0), ("slope_lo", None)}
    line = PiecewiseLinear([0.0], [0.0], 8100.0)
    assert _pinned(line) == {("y", 0)}


def test_default_space_leaves_out_the_pinned_numbers():
    veh = ridejax.load_vehicle("m151a1")
    names = set(DesignSpace.of(veh, vary=("all",)).names)
    for w in (1, 2):
        assert f"wheel {w} damper rate[2]" not in names  # the (0, 0) knot
        assert f"wheel {w} damper force[2]" not in names
        assert f"wheel {w} tire spring force[1]" not in names  # a tire's force at 0
        assert f"wheel {w} tire spring initial slope" in names  # its rate moves
        assert f"wheel {w} damper force[3]" in names
    # The trap itself: the freed zero knot, moved by its typical change, is refused.
    free = DesignSpace.of(veh, vary=("damper",), fix_origin=())
    j = free.names.index("wheel 1 damper rate[2]")
    p = np.array(free.vector(veh), float)
    p[j] += free.typical_change(veh)[j]
    with pytest.raises(InputError, match="cannot push at rest"):
        validate_vehicle(free.apply(veh, jnp.asarray(p)))


def test_limits_and_directions():
    veh = ridejax.load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    lo, hi = space.limits(veh)
    lim = {n: (a, b) for n, a, b in zip(space.names, lo, hi, strict=True)}
    assert lim["wheel 1 damper rate[1]"] == (-np.inf, 0.0)  # below the held zero knot
    assert lim["wheel 1 damper force[3]"] == (0.0, np.inf)  # resists compression
    assert lim["wheel 1 damper force[1]"] == (-np.inf, 0.0)  # resists rebound
    assert lim["wheel 1 spring deflection[2]"][0] == 0.0  # past the first knot
    ways = dict(zip(space.names, space.directions(veh), strict=True))
    assert ways["wheel 1 damper final slope"] == "increase"  # 0: on its bound
    assert ways["wheel 1 damper force[3]"] == "both"
    step = dict(zip(space.names, space.typical_step(veh), strict=True))
    assert step["wheel 1 damper final slope"] > 0


def _moved_file_checks(veh, space, j, step, path):
    """Move variable ``j``, write, read back: what ``ridejax check`` runs must pass."""
    p = np.array(space.vector(veh), float)
    p[j] += step
    write_vehicle(space.apply(veh, jnp.asarray(p)), path)
    back = read_vehicle(path)
    validate_vehicle(back, file=str(path))
    res = data_check(back)
    assert res.settled, (space.names[j], step)
    return np.asarray(space.vector(back), float)[j]


def test_every_variable_moves_by_its_typical_change_into_a_file_that_validates(tmp_path):
    """Every variable of the default sensitivity space, moved by its typical step, written
    and read back, passes ``validate_vehicle`` (the check's refusal rules); the slow test
    below runs the data check on each as well."""
    veh = ridejax.load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    steps = space.typical_step(veh)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a model warning
        for j in range(space.size):
            p = np.array(space.vector(veh), float)
            p[j] += steps[j]
            path = write_vehicle(space.apply(veh, jnp.asarray(p)), tmp_path / f"m{j}.veh")
            validate_vehicle(read_vehicle(path), file=str(path))


@pytest.mark.slow  # 24 data checks: ~3 min on a loaded 2-core machine
def test_every_variable_moves_by_its_typical_change_into_a_valid_file(tmp_path):
    """Every variable of the default sensitivity space (so every one it can rank), moved
    by its typical change the way :meth:`DesignSpace.typical_step` gives, written, read
    back, validated and data-checked (settled), as ``ridejax check`` does; the slow test
    below rides the top-ranked ones too, both ways."""
    veh = ridejax.load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    steps = space.typical_step(veh)
    p0 = np.asarray(space.vector(veh), float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a model warning
        for j in range(space.size):
            got = _moved_file_checks(veh, space, j, steps[j], tmp_path / f"m{j}.veh")
            # The file holds the move (to the card's ~7 significant digits).
            assert got == pytest.approx(p0[j] + steps[j], rel=1e-6, abs=1e-9)


@pytest.mark.slow
def test_top_ranked_parameters_of_the_sensitivity_command_move_both_ways(tmp_path, capsys):
    """The ranking as the command prints it (``--json``): its ten top parameters, moved by
    their typical change in every direction it lists, each file passing ``ridejax check``
    (exit 0) and a ride."""
    assert main(["sensitivity", "m151a1", "BUMPS3", "--speed", "15", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert {"wheel 1 damper rate[2]", "wheel 1 damper force[2]"} <= {
        h["name"] for h in rep["held"]}
    veh = ridejax.load_vehicle("m151a1")
    space = DesignSpace.of(veh, vary=("spring", "damper"))
    entries = _rows_in_space_order(space, rep)  # every ranked parameter is in the space
    assert sorted(e["rank"] for e in entries) == list(range(1, space.size + 1))
    typ = space.typical_change(veh)
    terrain = obstacle_terrain(3.0)
    for j in sorted(range(space.size), key=lambda j: entries[j]["rank"])[:10]:
        e = entries[j]
        assert e["typical_change"] == pytest.approx(typ[j])
        signs = {"both": (1, -1), "increase": (1,), "decrease": (-1,)}[e["direction"]]
        for s in signs:
            p = np.array(space.vector(veh), float)
            p[j] += s * typ[j]
            path = write_vehicle(space.apply(veh, jnp.asarray(p)), tmp_path / f"v{j}{s}.veh")
            assert main(["check", str(path), "--no-plot"]) == 0, (space.names[j], s)
            capsys.readouterr()
            r = ridejax.ride(read_vehicle(path), terrain, 10.0)
            assert np.isfinite(r.absorbed_power_w)


def _rows_in_space_order(space, rep):
    """The command's JSON entries in the space's vector order (by name)."""
    flat = {}
    for wheel, curves in rep["wheels"].items():
        for curve, parts in curves.items():
            for part, entry in parts.items():
                if part.startswith("breakpoint"):
                    k = part.split()[1]
                    for what, e in entry.items():
                        word = "force" if what == "force" else what
                        flat[f"{wheel} {curve} {word}[{k}]"] = e
                else:
                    flat[f"{wheel} {curve} {part}"] = entry
    return [flat[n] for n in space.names]


def test_sensitivity_table_is_in_the_cards_units(monkeypatch, capsys):
    """The table shows what BCRET asked for (in, in/s, lb/in, lb-s/in) unless --units ft.

    The report is hand-made (the model's units: ft, ft/s, lb/ft, lb-s/ft), so the shown
    numbers follow from 1 ft = 12 in alone: a deflection of 0.25 ft is 3 in, and a
    derivative of 12 W/ft is 1 W/in; a slope of 1200 lb/ft is 100 lb/in and its
    derivative 1e-3 W/(lb/ft) is 1.2e-2 W/(lb/in).  Effects (W, g) do not change.
    """
    import ridejax.tune as tune_mod
    from ridejax.cli import main

    pk = {"peak_g": 0.5, "time_s": 1.0, "smooth_peak_g": 0.505, "temperature_g": 0.01,
          "smooth_excess": 0.01, "runner_up_index": None}

    def row(name, unit, value, d, typ, rank):
        return {"name": name, "unit": unit, "value": value, "d_absorbed_power_w": d,
                "d_peak_g": d, "d_smooth_peak_g": d, "d_peak_g_30hz": d,
                "typical_change": typ, "direction": "both", "effect_w": d * typ,
                "effect_g": d * typ, "peak_may_jump": False, "rank": rank}

    rep = {"absorbed_power_w": 1.0, "peak": pk, "peak_30hz": pk,
           "smoothing": {"deflection": 0.01, "rate": 0.01, "force": 1.0},
           "ranking": "ranked by effect", "held": [],
           "rows": [row("wheel 1 spring deflection[2]", "ft", 0.25, 12.0, 0.01, 1),
                    row("wheel 1 spring final slope", "lb/ft", 1200.0, 1e-3, 10.0, 2)]}
    monkeypatch.setattr(tune_mod, "sensitivities", lambda *a, **k: rep)
    monkeypatch.setattr("ridejax.commands._shared.run_steps", lambda *a, **k: None)

    def table(*extra):
        """Rank -> the fields after the 30-column parameter name."""
        assert main(["sensitivity", "m151a1", "BUMPS3", *extra]) == 0
        out = capsys.readouterr().out
        rows = {ln[:4].strip(): ln[37:].split() for ln in out.splitlines()
                if ln[:4].strip() in ("1", "2")}
        return rows, out

    rows, out = table()
    assert rows["1"][:4] == ["3", "in", "1.0000e+00", "1.0000e+00"], rows
    assert rows["2"][:3] == ["100", "lb/in", "1.2000e-02"], rows
    assert "UNITS: the BCRET cards'" in out
    rows, out = table("--units", "ft")
    assert rows["1"][:3] == ["0.25", "ft", "1.2000e+01"], rows
    assert rows["2"][:3] == ["1200", "lb/ft", "1.0000e-03"], rows
