"""Issue 14's holes in input handling, each reproduced from the issue first.

Every InputError names its file (and card where the field has one), whichever check
raises it; sizes are checked before allocation; numeric options are finite and in range;
record files are validated on load; the plain crashes (catalog --json, long names, a
closed pipe) are gone; stale temporaries are cleaned; long values are cut.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ridejax.catalog import builtin_vehicle_path
from ridejax.cli import main
from ridejax.errors import MAX_QUOTED, InputError

REPO = Path(__file__).resolve().parents[1]
VEH = builtin_vehicle_path("m151a1").read_text()
TER = (REPO / "terrains" / "BUMPS3.ter").read_text()


def _replace_field(text: str, card: int, first: int, value: str) -> str:
    """``text`` with the 10-column field at ``card`` (1-based), column ``first``, = value."""
    lines = text.splitlines()
    ln = lines[card - 1].ljust(first + 9)
    lines[card - 1] = ln[: first - 1] + f"{value:>10}" + ln[first + 9:]
    return "\n".join(lines) + "\n"


@pytest.fixture
def bad(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tire.veh").write_text(_replace_field(VEH, 12, 1, "-8100."))
    (tmp_path / "high.ter").write_text(_replace_field(TER, 5, 11, "1e+30"))
    (tmp_path / "wall.ter").write_text(_replace_field(TER, 5, 11, "30."))
    (tmp_path / "ok.ter").write_text(TER)
    return tmp_path


PHYSICAL = [
    (["ride", "tire.veh", "ok.ter"], "tire.veh, card 12: field wheel 1 tire spring"),
    (["check", "tire.veh", "--no-plot"], "tire.veh, card 12: field wheel 1 tire spring"),
    (["level", "tire.veh", "--travel", "5", "-o", "l.veh"],
     "tire.veh, card 12: field wheel 1 tire spring"),
    (["obstacle", "tire.veh"], "tire.veh, card 12: field wheel 1 tire spring"),
    (["surface", "tire.veh", "--terrain", "ok.ter"], "tire.veh, card 12: field wheel 1 tire"),
    (["tune", "tire.veh", "--terrain", "ok.ter", "--out", "t.veh"], "tire.veh, card 12"),
    (["ride", "m151a1", "high.ter"], "high.ter, card 5, columns 11-20: field ATAB(20) = 1e+30"),
    (["ride", "m151a1", "wall.ter"], "wall.ter, card 5, columns 11-20: field ATAB(20) = 30.0"),
    (["surface", "m151a1", "--terrain", "wall.ter"], "wall.ter, card 5, columns 11-20"),
    (["sensitivity", "m151a1", "wall.ter"], "wall.ter, card 5, columns 11-20: field ATAB(20)"),
]


@pytest.mark.parametrize(("argv", "where"), PHYSICAL, ids=[" ".join(a) for a, _ in PHYSICAL])
def test_physical_checks_name_the_file_and_card(bad, capsys, argv, where):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert where in err, err


def test_a_huge_hitch_rate_is_blamed_on_the_hitch_rate(tmp_path, capsys):
    sys.path.insert(0, str(REPO / "tests"))
    import vehicles

    from ridejax.cards import write_vehicle

    f = write_vehicle(vehicles.truck_tandem_hitch(), tmp_path / "truck.veh")
    lines = f.read_text().splitlines()
    lines[-1] = lines[-1][:10] + f"{'9.99e99':>10}" + lines[-1][20:]
    f.write_text("\n".join(lines) + "\n")
    assert main(["ride", str(f), "BUMPS3"]) == 2
    err = capsys.readouterr().err
    assert "columns 11-20: field SRHT = 9.99e+99" in err and "MW(" not in err, err


def test_a_100_kB_line_gives_a_readable_error(tmp_path, capsys):
    lines = VEH.splitlines()
    lines[1] += "x" * 100_000
    (tmp_path / "long.veh").write_text("\n".join(lines) + "\n")
    assert main(["ride", str(tmp_path / "long.veh")]) == 2
    err = capsys.readouterr().err
    assert len(err) < 2 * MAX_QUOTED + 300 and "[100002 characters]" in err, err
    assert "card 2" in err
    assert len(str(InputError("x", value="y" * 10**6))) < 2 * MAX_QUOTED


def test_catalog_json(capsys):
    assert main(["catalog", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert all(isinstance(r["path"], str) for r in out["terrains"])


@pytest.mark.parametrize("where", ["vehicle", "terrain", "out", "record"])
def test_a_300_character_file_name_is_an_input_error(tmp_path, capsys, monkeypatch, where):
    monkeypatch.chdir(tmp_path)
    name = "a" * 300
    argv = {"vehicle": ["ride", name], "terrain": ["ride", "m151a1", name],
            "out": ["ride", "m151a1", "BUMPS3", "--out", name + ".npz"],
            "record": ["analyze", name + ".npz"]}[where]
    monkeypatch.delenv("PYTEST_CURRENT_TEST", raising=False)  # see a bug as a user would
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err and "characters]" in err and len(err) < 400, err


def test_json_into_a_closed_pipe_exits_quietly():
    r, w = os.pipe()
    os.close(r)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run([sys.executable, "-m", "ridejax.cli", "catalog", "--json"], stdout=w,
                       stderr=subprocess.PIPE, text=True, env=env, timeout=300)
    os.close(w)
    assert p.returncode == 141 and p.stderr == ""


# -- sizes and numeric options, refused before anything is allocated ---------------------

OPTIONS = [
    (["ride", "m151a1", "BUMPS3", "--speed", "1e6"], "--speed", "at least 10 steps"),
    (["ride", "m151a1", "BUMPS3", "--speed", "1e-4"], "--speed", "limit is 1e+07 steps"),
    (["ride", "m151a1", "BUMPS3", "--speed", "nan"], "--speed", "finite"),
    (["ride", "m151a1", "BUMPS3", "--dt", "inf"], "--dt", "finite"),
    (["surface", "m151a1", "--speeds", "1:1e-9:2"], "--speeds", "at most 10000 speeds"),
    (["surface", "m151a1", "--speeds", "1e-4,1"], "--speeds", "limit is 1e+07 steps"),
    (["surface", "m151a1", "--speeds", "5,1e6"], "--speeds", "at least 10 steps"),
    (["surface", "m151a1", "--xtol", "nan"], "--xtol", "finite"),
    (["surface", "m151a1", "--xtol", "0"], "--xtol", "> 0"),
    (["surface", "m151a1", "--power-limit", "nan"], "--power-limit", "finite"),
    (["surface", "m151a1", "--power-limit", "-1"], "--power-limit", "> 0"),
    (["surface", "m151a1", "--obstacle-heights", "6", "--limit-g", "nan"], "--limit-g", ""),
    (["surface", "m151a1", "--obstacle-heights", "inf"], "--obstacle-heights", ""),
    (["surface", "m151a1", "--memory-mb", "inf"], "--memory-mb", "finite"),
    (["surface", "m151a1", "--chunk-size", "0"], "--chunk-size", ">= 1"),
    (["obstacle", "--limit-g", "nan"], "--limit-g", "finite"),
    (["obstacle", "--limit-g", "-1"], "--limit-g", "> 0"),
    (["obstacle", "--height", "1e9"], "--height", "<= 120"),
    (["obstacle", "--speeds", "5:nan:40"], "--speeds", ""),
    (["obstacle", "--initial", "1e7", "--final", "0"], "--speeds", "at least 10 steps"),
    (["sensitivity", "m151a1", "BUMPS3", "--temperature", "inf"], "--temperature", "finite"),
    (["sensitivity", "m151a1", "BUMPS3", "--speed", "-3"], "--speed", "> 0"),
    (["tune", "m151a1", "--terrain", "BUMPS3", "--speeds", "inf", "--out", "t.veh"],
     "--speeds", ""),
    (["tune", "m151a1", "--terrain", "BUMPS3", "--learning-rate", "nan", "--out", "t.veh"],
     "--learning-rate", "finite"),
    (["tune", "m151a1", "--terrain", "BUMPS3", "--steps", "1000000000", "--out", "t.veh"],
     "--steps", "<= 100000"),
    (["level", "m151a1", "--travel", "nan", "-o", "l.veh"], "--travel", "finite"),
    (["analyze", "run.npz", "--fmax", "inf"], "--fmax", "finite"),
    (["analyze", "run.npz", "--signal", "item 1", "--bins", "1000000000"], "--bins", ""),
]


@pytest.mark.parametrize(("argv", "option", "says"), OPTIONS,
                         ids=[" ".join(a) for a, _, _ in OPTIONS])
def test_numeric_options_are_checked(tmp_path, monkeypatch, capsys, argv, option, says):
    monkeypatch.chdir(tmp_path)
    import ridejax.run
    import ridejax.speed_limit

    def no_run(*a, **k):
        raise AssertionError("ran with a bad option")

    for name in ("ride", "speed_limit_surface", "obstacle_surface", "bwheels"):
        for mod in (ridejax.run, ridejax.speed_limit):
            if hasattr(mod, name):
                monkeypatch.setattr(mod, name, no_run)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"field {option}" in err and says in err, err


@pytest.mark.parametrize("argv", [["ride", "m151a1", "BUMPS3", "--dt", "0.5"],
                                  ["surface", "m151a1", "--terrain", "RAND100", "--dt", "0.5"]],
                         ids=["ride", "surface"])
def test_a_step_too_large_for_the_vehicle_names_the_option(tmp_path, monkeypatch, capsys,
                                                           argv):
    # 0.5 s is far past the jeep's RK4 limit (its fastest mode, 23 Hz: dt <= 6.8 ms).
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "field --dt = 0.5" in err and "fastest mode" in err, err


def test_a_terrain_spacing_too_fine_to_bridge_is_refused_at_once(tmp_path, capsys):
    import time

    lines = TER.splitlines()
    lines[0] = lines[0][:5] + f"{'1e-9':>10}" + lines[0][15:]
    (tmp_path / "fine.ter").write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    assert main(["ride", "m151a1", str(tmp_path / "fine.ter")]) == 2
    err = capsys.readouterr().err
    assert "fine.ter, card 1, columns 6-15: field DISINC = 1e-09" in err, err
    assert "limit 2e+08" in err and time.perf_counter() - t0 < 30


# -- record files ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.npz"
    assert main(["ride", "m151a1", "BUMPS3", "--out", str(path)]) == 0
    import numpy as np

    return dict(np.load(path))


def _damaged(base, tmp_path, changes=None):
    import numpy as np

    data = dict(base)
    changes = changes or {}
    for k, v in changes.items():
        if v is None:
            data.pop(k)
        else:
            data[k] = v
    path = tmp_path / "bad.npz"
    np.savez(path, **data)
    return path


def _nan_record(r):
    import numpy as np

    a = r["record"].copy()
    a[100, 2] = np.nan
    return a


DAMAGE = {
    "nan sample": (lambda r: {"record": _nan_record(r)}, "record", "non-finite"),
    "rate 0": (lambda r: {"sample_rate_hz": 0.0}, "sample_rate_hz", "> 0"),
    "rate text": (lambda r: {"sample_rate_hz": "fast"}, "sample_rate_hz", "real numbers"),
    "rate inf": (lambda r: {"sample_rate_hz": float("inf")}, "sample_rate_hz", "finite"),
    "short names": (lambda r: {"item_names": r["item_names"][:3]}, "item_names", "14 texts"),
    "short units": (lambda r: {"item_units": r["item_units"][:-1]}, "item_units", "14 texts"),
    "short t": (lambda r: {"t": r["t"][:-5]}, "t", "sample times"),
    "wrong width": (lambda r: {"record": r["record"][:, :-1]}, "record", "shape"),
    "bad tandem": (lambda r: {"tandem_front": [5]}, "tandem_front", "indices"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damaged_record_files_are_input_errors(record, tmp_path, capsys, case):
    change, field, says = DAMAGE[case]
    path = _damaged(record, tmp_path, change(record))
    for argv in (["analyze", str(path), "--signal", "cg vertical acceleration", "--stats",
                  "--hist", "--absorbed-power", "--print", str(tmp_path / "P.txt")],
                 ["analyze", str(path), "--list"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"bad.npz: field {field}" in err and says in err, err


def test_an_other_signal_whose_square_overflows_is_named(record, tmp_path, capsys):
    path = _damaged(record, tmp_path)
    assert main(["analyze", str(path), "--other", "1e200*item1", "--label", "X", "--units",
                 "ft/s^2", "--absorbed-power", "--print", str(tmp_path / "P.txt")]) == 2
    err = capsys.readouterr().err
    assert "field OTHER = '1e+200 x item 1'" in err and "finite" in err, err
    assert "inf" not in err.replace("finite", "")


# -- leftovers -------------------------------------------------------------------------


def test_stale_temporaries_of_an_output_are_cleaned_on_the_next_write(tmp_path):
    import time

    from ridejax import _io

    out = tmp_path / "run.npz"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".run.npz.{dead}.abcd1234.tmp"          # a killed writer's
    old = tmp_path / ".run.npz.k3j4h5g6.tmp"                     # an older version's
    live = tmp_path / f".run.npz.{os.getppid()}.zzzz.tmp"        # a live writer's
    other = tmp_path / f".other.npz.{dead}.abcd1234.tmp"         # another output's
    for f in (stale, old, live, other):
        f.write_bytes(b"x" * 1000)
    t = time.time() - 2 * _io.STALE_TEMP_S
    os.utime(old, (t, t))
    _io.atomic_write_bytes(out, b"new")
    assert out.read_bytes() == b"new"
    assert not stale.exists() and not old.exists()
    assert live.exists() and other.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [out.name, live.name, other.name])


def test_a_sigkilled_write_leaves_nothing_after_the_next(tmp_path):
    code = ("import os, signal, ridejax._io as io\n"
            f"with io.atomic_open({str(tmp_path / 'big.bin')!r}, 'wb') as fh:\n"
            "    fh.write(b'x' * 10_000_000); fh.flush()\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run([sys.executable, "-c", code], env=env, timeout=300)
    assert p.returncode == -9
    left = [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]
    assert len(left) == 1 and not (tmp_path / "big.bin").exists()
    from ridejax import _io

    _io.atomic_write_bytes(tmp_path / "big.bin", b"ok")
    assert [f.name for f in tmp_path.iterdir()] == ["big.bin"]
