"""The output rule of every command (issues 14 and 15).

* An output path that is (after links) one of the command's inputs is refused before
  any work, naming the option, and the input is left byte for byte as it was.
* An existing output is replaced only with ``--force``; analyze's PRINT file is appended
  to, as the 1978 program's was.
* The README's command examples, read with the real parser, never write a file that an
  earlier example wrote (so they run top to bottom), and the BCRET and BANALYZE blocks
  run as written.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import ridejax.analyze
import ridejax.catalog
from ridejax.catalog import builtin_vehicle_path
from ridejax.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
VEH = builtin_vehicle_path("m151a1").read_bytes()
TER = (REPO / "terrains" / "BUMPS3.ter").read_bytes()
SPEC = (REPO / "ridejax" / "data" / "m151a1.toml").read_bytes()


@pytest.fixture
def files(tmp_path, monkeypatch):
    """Copies of a vehicle, a terrain, a terrain folder, a spec and a 'record' in tmp_path.

    Reading any vehicle, terrain or record fails the test: the refusals come first.
    """
    monkeypatch.chdir(tmp_path)
    (tmp_path / "veh.veh").write_bytes(VEH)
    (tmp_path / "t.ter").write_bytes(TER)
    (tmp_path / "ters").mkdir()
    (tmp_path / "ters" / "a.ter").write_bytes(TER)
    (tmp_path / "spec.toml").write_bytes(SPEC)
    (tmp_path / "run.npz").write_bytes(b"not read")
    os.symlink("veh.veh", tmp_path / "link.veh")
    os.symlink("run.npz", tmp_path / "link.npz")
    os.symlink("ters/a.ter", tmp_path / "link.ter")

    def no_work(*a, **k):
        raise AssertionError("the command did work before refusing its output")

    monkeypatch.setattr(ridejax.catalog, "load_vehicle", no_work)
    monkeypatch.setattr(ridejax.catalog, "load_terrain", no_work)
    monkeypatch.setattr(ridejax.analyze.RunRecord, "load", no_work)
    return tmp_path


def _snapshot(folder: Path) -> dict:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


SAME_AS_INPUT = [
    (["ride", "veh.veh", "t.ter", "--out", "veh.veh"], "--out"),
    (["ride", "veh.veh", "t.ter", "--out", "t.ter", "--force"], "--out"),
    (["ride", "veh.veh", "t.ter", "--out", "link.veh", "--force"], "--out"),
    (["ride", "link.veh", "t.ter", "--out", "./veh.veh", "--force"], "--out"),
    (["surface", "veh.veh", "--terrain", "t.ter", "--out", "t.ter"], "--out"),
    (["surface", "veh.veh", "--terrain", "ters", "--out", "ters/a.ter", "--force"], "--out"),
    (["surface", "veh.veh", "--terrain", "ters/*.ter", "--plot", "link.ter", "--force"],
     "--plot"),
    (["surface", "link.veh", "--terrain", "t.ter", "--plot", "veh.veh"], "--plot"),
    (["analyze", "run.npz", "--print", "run.npz"], "--print"),
    (["analyze", "run.npz", "--signal", "item 1", "--csv", "run.npz", "--force"], "--csv"),
    (["analyze", "link.npz", "--signal", "item 1", "--plot", "run.npz"], "--plot"),
    (["analyze", "run.npz", "--signal", "item 1", "--psd-plot", "link.npz"], "--psd-plot"),
    (["analyze", "run.npz", "--signal", "item 1", "--hist-plot", "run.npz"], "--hist-plot"),
    (["obstacle", "veh.veh", "--final", "0", "--out", "link.veh", "--force"], "--out"),
    (["check", "veh.veh", "--plot", "veh.veh", "--force"], "--plot"),
    (["level", "veh.veh", "--travel", "5,4", "-o", "link.veh", "--force"], "--out"),
    (["tune", "veh.veh", "--terrain", "t.ter", "--out", "veh.veh", "--force"], "--out"),
    (["tune", "veh.veh", "--terrain", "ters", "--out", "link.ter", "--force"], "--out"),
    (["create", "--from", "spec.toml", "spec.toml", "--force"], "out"),
]


@pytest.mark.parametrize(("argv", "option"), SAME_AS_INPUT,
                         ids=[" ".join(a) for a, _ in SAME_AS_INPUT])
def test_an_output_that_is_an_input_is_refused_before_any_work(files, capsys, argv, option):
    before = _snapshot(files)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"field {option}" in err and "not one of the command's inputs" in err, err
    assert _snapshot(files) == before
    assert (files / "link.veh").is_symlink() and (files / "link.npz").is_symlink()


def test_built_in_inputs_are_protected_too(files, capsys):
    shipped = builtin_vehicle_path("m151a1")
    assert main(["ride", "m151a1", "BUMPS3", "--out", str(shipped), "--force"]) == 2
    assert "not one of the command's inputs" in capsys.readouterr().err
    assert shipped.read_bytes() == VEH
    bumps = REPO / "terrains" / "BUMPS3.ter"
    assert main(["surface", "m151a1", "--terrain", "BUMPS3", "--out", str(bumps),
                 "--force"]) == 2
    assert bumps.read_bytes() == TER


def test_a_dialogue_answered_from_a_file_does_not_write_over_it(files, capsys, monkeypatch):
    answers = files / "answers.veh"
    answers.write_text("M151A1\n")
    with open(answers) as fh:
        monkeypatch.setattr(sys, "stdin", fh)
        assert main(["create", str(answers), "--force"]) == 2
    assert "not one of the command's inputs" in capsys.readouterr().err
    assert answers.read_text() == "M151A1\n"


def test_two_outputs_that_are_one_file_are_refused(files, capsys):
    assert main(["analyze", "run.npz", "--signal", "item 1", "--plot", "a.png",
                 "--hist-plot", "a.png"]) == 2
    assert "--hist-plot: expected a different file from --plot's" in capsys.readouterr().err
    assert main(["analyze", "run.npz", "--signal", "item 1", "--csv", "PRINT.txt"]) == 2
    assert not (files / "PRINT.txt").exists()


EXISTING = [
    ["ride", "veh.veh", "t.ter", "--out", "old.npz"],
    ["surface", "veh.veh", "--terrain", "t.ter", "--out", "old.npz"],
    ["surface", "veh.veh", "--terrain", "t.ter", "--plot", "old.npz"],
    ["analyze", "run.npz", "--signal", "item 1", "--csv", "old.npz"],
    ["analyze", "run.npz", "--signal", "item 1", "--plot", "old.npz"],
    ["obstacle", "veh.veh", "--final", "0", "--out", "old.npz"],
    ["check", "veh.veh", "--plot", "old.npz"],
    ["level", "veh.veh", "--travel", "5,4", "-o", "old.npz"],
    ["tune", "veh.veh", "--terrain", "t.ter", "--out", "old.npz"],
    ["create", "--from", "spec.toml", "old.npz"],
    ["bench", "--tiny", "--out", "old.npz"],
]


@pytest.mark.parametrize("argv", EXISTING, ids=[" ".join(a) for a in EXISTING])
def test_an_existing_output_needs_force(files, capsys, argv):
    (files / "old.npz").write_bytes(b"keep me")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "old.npz" in err and "--force replaces it" in err, err
    assert (files / "old.npz").read_bytes() == b"keep me"


def test_force_replaces_and_print_appends(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["ride", "m151a1", "BUMPS3", "--out", "run.npz"]) == 0
    first = (tmp_path / "run.npz").read_bytes()
    assert main(["ride", "m151a1", "BUMPS3", "--out", "run.npz"]) == 2
    assert (tmp_path / "run.npz").read_bytes() == first
    assert main(["ride", "m151a1", "BUMPS3", "--speed", "12", "--out", "run.npz",
                 "--force"]) == 0
    assert (tmp_path / "run.npz").read_bytes() != first
    capsys.readouterr()
    assert main(["analyze", "run.npz", "--signal", "cg vertical acceleration",
                 "--psd", "--print", "PRINT.txt"]) == 0
    report = (tmp_path / "PRINT.txt").read_text()
    assert main(["analyze", "run.npz", "--other", "12*item9 - 12*item3", "--label", "W1",
                 "--units", "in", "--print", "PRINT.txt"]) == 0
    both = (tmp_path / "PRINT.txt").read_text()
    assert both.startswith(report) and len(both) > len(report)
    assert both.count("PRINT FILE") == 2 and "W1" in both[len(report):]
    assert main(["analyze", "run.npz", "--signal", "item 1", "--csv", "w.csv"]) == 0
    assert main(["analyze", "run.npz", "--signal", "item 2", "--csv", "w.csv"]) == 2
    assert main(["analyze", "run.npz", "--signal", "item 2", "--csv", "w.csv",
                 "--force"]) == 0


def test_help_says_print_files_are_appended_to():
    text = build_parser()._subparsers._group_actions[0].choices["analyze"].format_help()
    assert "appended to" in " ".join(text.split())


# -- the README's examples --------------------------------------------------------------

OUTPUT_OPTIONS = {"out", "plot", "csv", "psd_plot", "hist_plot"}


def readme_commands() -> list[list[str]]:
    """Every ``ridejax ...`` line of the README's bash blocks, as argument lists."""
    text = (REPO / "README.md").read_text()
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        block = block.replace("\\\n", " ")
        for line in block.splitlines():
            line = line.split("#")[0].strip()
            if line.startswith("ridejax "):
                line = re.sub(r"\s\[[^\]]*\]", "", line.split("<")[0])  # [--json]: optional
                out.append(shlex.split(line)[1:])
    return out


def test_readme_examples_never_replace_an_earlier_output():
    parser = build_parser()
    written: dict[str, str] = {}
    cmds = readme_commands()
    assert len(cmds) > 15
    for argv in cmds:
        args = parser.parse_args(argv)
        outs = {k: getattr(args, k) for k in OUTPUT_OPTIONS if getattr(args, k, None)}
        if args.command == "check" and not args.no_plot and not args.plot:
            outs["plot"] = f"{Path(args.vehicle).stem}_check.png"
        if args.command == "obstacle" and args.final == 0 and not args.out:
            outs["out"] = "obstacle.npz"
        for k, f in outs.items():
            if k == "out" and args.command == "bench":
                continue
            assert f not in written or getattr(args, "force", False), (
                f"README: `ridejax {' '.join(argv)}` replaces {f}, written by "
                f"`ridejax {written[f]}`, without --force")
            written[f] = " ".join(argv)


@pytest.mark.slow
def test_readme_bcret_and_banalyze_blocks_run_top_to_bottom(tmp_path):
    """The create/check/level and ride/analyze blocks, as a user types them (~3 min: eleven
    fresh processes, plots)."""
    text = (REPO / "README.md").read_text()
    blocks = [b for b in re.findall(r"```bash\n(.*?)```", text, re.S)
              if "ridejax create" in b or "ridejax analyze" in b]
    assert len(blocks) == 2
    env = dict(os.environ, PYTHONPATH=f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    env.pop("PYTEST_CURRENT_TEST", None)
    (tmp_path / "ridejax").mkdir()
    os.symlink(REPO / "ridejax" / "data", tmp_path / "ridejax" / "data")
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            cmd = line.split("#")[0].strip()
            if not cmd.startswith("ridejax "):
                continue
            stdin = None
            if "<" not in cmd and ("create my" in cmd and "--from" not in cmd
                                   or cmd.split()[1:2] == ["analyze"] and "--" not in cmd):
                # The interactive dialogues, answered as the report's sessions were.
                stdin = ((REPO / "ridejax/data/m151a1_transcript.txt").read_text()
                         if "create" in cmd else "cg vertical acceleration\n1\n-1\n")
            shell = f"{sys.executable} -m ridejax.cli {cmd[len('ridejax '):]}"
            r = subprocess.run(shell, shell=True, cwd=tmp_path, env=env, input=stdin,
                               capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, f"README: `{cmd}` failed:\n{r.stderr[-2000:]}"
