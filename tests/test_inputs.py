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

from ridejax.cards import builtin_vehicle_path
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
