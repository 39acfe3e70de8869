"""``surface --out``'s journal and ``--resume`` (issue 19): a killed job picks up where it was.

Against an uninterrupted run of the same command (in this process): a real
``ridejax surface`` child killed with SIGKILL after its first chunk, then resumed; a
journal whose last record was cut short or damaged; a resume with changed inputs; and
the output rule (an output, or its journal, that is an input).  Tiny grids (two short
catalog courses, four speeds, chunks of two runs: four chunks), so the file stays cheap.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import journal_chunks

import ridejax.journal as jr
from ridejax.catalog import catalog_dir
from ridejax.cli import main

REPO = Path(__file__).resolve().parents[1]

ARGS = ["surface", "m151a1", "--terrain", "ROUND6", "BUMP6", "--speeds", "5,10,15,20",
        "--chunk-size", "2", "--no-progress"]
CHUNKS = 4  # 8 runs in chunks of 2

TIMING = {"wall_s", "grid_wall_s", "refine_wall_s"}
"""The only fields of the --out file that may differ between a resumed and an
uninterrupted run (wall times); every other field must be identical."""


def _results(path) -> str:
    """The file without its timing fields, as canonical text (so NaN equals NaN and every
    float is compared by its exact repr)."""
    found = set()

    def strip(x):
        if isinstance(x, dict):
            found.update(k for k in x if k in TIMING)
            return {k: strip(v) for k, v in x.items() if k not in TIMING}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    text = json.dumps(strip(json.loads(Path(path).read_text())), sort_keys=True)
    assert found == TIMING, found  # the list above is the file's timing fields
    return text


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run's --out file."""
    out = tmp_path_factory.mktemp("ref") / "surface.json"
    assert main([*ARGS, "--out", str(out)]) == 0
    assert not jr.journal_path(out).exists()  # removed once the output is written
    d = json.loads(out.read_text())
    assert d["terrains"]["chunks"] == CHUNKS and d["terrains"]["refined"]
    return out


_chunks = journal_chunks


@pytest.fixture
def journaled(monkeypatch):
    """The chunk indices the process computes and records (``GridJournal.put``)."""
    made = []
    put = jr.GridJournal.put

    def recording(self, k, runs, values):
        put(self, k, runs, values)
        made.append(k)

    monkeypatch.setattr(jr.GridJournal, "put", recording)
    return made


def _interrupted_after(monkeypatch, n: int):
    """Ctrl-C in the next run, once it has journaled ``n`` chunks."""
    put = jr.GridJournal.put
    count = [0]

    def put_then_stop(self, *a, **k):
        put(self, *a, **k)
        count[0] += 1
        if count[0] == n:
            raise KeyboardInterrupt

    monkeypatch.setattr(jr.GridJournal, "put", put_then_stop)
    return lambda: monkeypatch.setattr(jr.GridJournal, "put", put)


# The real command line in a child process; after its first chunk is journaled it says
# so and waits, and the test kills it there (SIGKILL: no handler runs, nothing is
# cleaned up, as on a cluster's time limit or a preemption).
_CHILD = """
import sys, time
import ridejax.cli, ridejax.journal as jr
put = jr.GridJournal.put
def put_and_wait(self, *a, **k):
    put(self, *a, **k)
    print("journaled", file=sys.stderr, flush=True)
    time.sleep(120)
jr.GridJournal.put = put_and_wait
sys.argv = ["ridejax", *sys.argv[1:]]
ridejax.cli.entry()
"""


def test_a_killed_surface_resumes_to_the_uninterrupted_file(reference, tmp_path,
                                                            _session_compilation_cache,
                                                            capsys, journaled):
    out = tmp_path / "surface.json"
    # The child runs as this process does (its XLA flags, one device: the command line
    # would add its own, RIDEJAX_FAST_CPU_LOOPS=0 keeps them out) and loads the kernel
    # the reference compiled from the session's cache.
    env = dict(os.environ, PYTHONPATH=str(REPO), RIDEJAX_FAST_CPU_LOOPS="0",
               RIDEJAX_CACHE="0", JAX_COMPILATION_CACHE_DIR=str(_session_compilation_cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.05", JAX_ENABLE_X64="1",
               JAX_NUMPY_RANK_PROMOTION="raise")
    env.pop("PYTEST_CURRENT_TEST", None)
    p = subprocess.Popen([sys.executable, "-c", _CHILD, *ARGS, "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    try:
        for line in p.stderr:  # until the first chunk is on disk
            if line.strip() == "journaled":
                break
        assert _chunks(jr.journal_path(out)) == [0]  # the journal holds it
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()
    assert p.returncode == -signal.SIGKILL
    assert not out.exists() and _chunks(jr.journal_path(out)) == [0]

    assert main([*ARGS, "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "1 chunk(s) finished earlier are not run again" in err, err
    assert journaled == [1, 2, 3]  # the journaled chunk was not run again
    assert _results(out) == _results(reference)
    assert not jr.journal_path(out).exists()


def _damage_cut(text: str) -> str:
    return text[:-25]  # the last record cut short (no newline): a kill mid-write


def _damage_flip(text: str) -> str:
    head, last = text[:-1].rsplit("\n", 1)
    i = last.index('"values"') + 20  # a digit of a value: the checksum no longer matches
    return f"{head}\n{last[:i]}{'7' if last[i] != '7' else '3'}{last[i + 1:]}\n"


@pytest.mark.parametrize("damage", [_damage_cut, _damage_flip])
def test_a_damaged_last_record_is_dropped_and_its_chunk_run_again(reference, tmp_path,
                                                                  monkeypatch, capsys,
                                                                  damage):
    out = tmp_path / "surface.json"
    restore = _interrupted_after(monkeypatch, 2)
    # --resume with no journal yet starts from the beginning; Ctrl-C after two chunks.
    assert main([*ARGS, "--out", str(out), "--resume"]) == 130
    err = capsys.readouterr().err
    assert f"no journal {jr.journal_path(out)} to resume: starting from the beginning" in err
    assert f"the finished chunks are kept in {jr.journal_path(out)}" in err, err
    assert "--resume" in err and not out.exists()
    restore()
    j = jr.journal_path(out)
    assert _chunks(j) == [0, 1]
    j.write_text(damage(j.read_text()))
    assert _chunks(j) == [0]

    # An older --out file (the run that wrote the journal had --force) is replaced by
    # the resumed run without --force: that run was allowed to.
    out.write_text("older\n")
    made = []
    put = jr.GridJournal.put
    monkeypatch.setattr(jr.GridJournal, "put",
                        lambda self, k, *a: (put(self, k, *a), made.append(k)))
    assert main([*ARGS, "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "incomplete last record was dropped" in err, err
    assert made == [1, 2, 3]
    assert _results(out) == _results(reference)
    assert not j.exists()


def _journal_of_a_stopped_run(monkeypatch, argv, out):
    restore = _interrupted_after(monkeypatch, 1)
    assert main([*argv, "--out", str(out)]) == 130
    restore()
    assert _chunks(jr.journal_path(out)) == [0]


def test_resume_with_other_inputs_is_refused_naming_what_differs(reference, tmp_path,
                                                                 monkeypatch, capsys):
    ter = shutil.copy(catalog_dir() / "ROUND6.ter", tmp_path / "R6.ter")
    argv = [*ARGS[:3], str(ter), *ARGS[4:]]
    out = tmp_path / "surface.json"
    _journal_of_a_stopped_run(monkeypatch, argv, out)
    j = jr.journal_path(out)
    before = j.read_bytes()
    capsys.readouterr()

    def refused(argv2):
        assert main([*argv2, "--out", str(out), "--resume"]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and str(j) in err, err
        assert j.read_bytes() == before  # the journal is left as it was
        assert not out.exists()
        return err

    err = refused([*argv[:6], "5,10,15", *argv[7:]])
    assert "these differ: --speeds" in err, err
    err = refused([*argv[:8], "4", *argv[9:]])
    assert "--chunk-size (journal 2, now 4)" in err, err
    lines = Path(ter).read_text().splitlines(keepends=True)
    lines[1] = "     0.001" + lines[1][10:]  # one elevation changed, by 0.001 ft
    Path(ter).write_text("".join(lines))
    err = refused(argv)
    assert f"terrain file 1, {ter} (its contents)" in err, err
    assert "--speeds" not in err

    # Without --resume, the unfinished run's journal is not thrown away unless --force.
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--resume continues it, --force discards it" in err, err
    assert j.read_bytes() == before


def test_resume_refuses_an_output_or_journal_that_is_an_input(tmp_path, capsys):
    ter = shutil.copy(catalog_dir() / "ROUND6.ter", tmp_path / "R6.ter")
    text = Path(ter).read_bytes()
    argv = [*ARGS[:3], str(ter), *ARGS[4:]]
    assert main([*argv, "--out", str(ter), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "not one of the command's inputs" in err and "--out" in err, err
    # The journal of --out x.json is x.json.partial: a link to an input is refused too.
    out = tmp_path / "x.json"
    jr.journal_path(out).symlink_to(ter)
    for extra in (["--resume"], ["--resume", "--force"], ["--force"], []):
        assert main([*argv, "--out", str(out), *extra]) == 2, extra
        err = capsys.readouterr().err
        assert "not one of the command's inputs" in err, (extra, err)
    assert Path(ter).read_bytes() == text and not out.exists()
    assert main([*argv, "--resume"]) == 2
    assert "--out FILE with --resume" in capsys.readouterr().err


def test_python_sweep_resumes_from_its_journal(tmp_path, monkeypatch):
    import numpy as np

    import ridejax
    from ridejax.sweep import SweepInterrupted, sweep

    veh = ridejax.load_vehicle("m151a1")
    ters = [ridejax.load_terrain("ROUND6"), ridejax.load_terrain("BUMP6")]
    speeds = [5.0, 10.0, 15.0, 20.0]
    whole = sweep(veh, ters, speeds, chunk_size=2)
    j = tmp_path / "sweep.partial"
    restore = _interrupted_after(monkeypatch, 3)
    with pytest.raises(SweepInterrupted):
        sweep(veh, ters, speeds, chunk_size=2, journal=j)
    restore()
    assert _chunks(j) == [0, 1, 2]
    made = []
    put = jr.GridJournal.put
    monkeypatch.setattr(jr.GridJournal, "put",
                        lambda self, k, *a: (put(self, k, *a), made.append(k)))
    again = sweep(veh, ters, speeds, chunk_size=2, journal=j)
    assert made == [3] and again.complete and j.exists()  # the API keeps the file
    assert again.values.keys() == whole.values.keys()
    for k, v in whole.values.items():
        assert np.array_equal(again[k], v, equal_nan=True), k
    with pytest.raises(ridejax.InputError, match="these differ: the speeds"):
        sweep(veh, ters, [5.0, 10.0, 15.0, 25.0], chunk_size=2, journal=j)


def test_a_file_that_is_no_journal_is_never_replaced_without_force(tmp_path, capsys):
    out = tmp_path / "x.json"
    j = jr.journal_path(out)
    j.write_text("my notes\n")
    for extra, says in (([], "is no ridejax journal (--force replaces it)"),
                        (["--resume"], "no valid header")):
        assert main([*ARGS, "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert says in err and str(j) in err and "Traceback" not in err, err
    assert j.read_text() == "my notes\n" and not out.exists()


@pytest.mark.slow
def test_random_courses_and_obstacles_resume_grid_by_grid(tmp_path, monkeypatch, capsys):
    """Two grids in one journal (--rms courses, then obstacles): Ctrl-C in the second,
    then --resume runs only the second's remaining chunks (slow: two more kernels)."""
    argv = ["surface", "m151a1", "--rms", "3,4", "--realizations", "2", "--course-points",
            "101", "--speeds", "6:4:18", "--obstacle-heights", "4,8", "--obstacle-speeds",
            "5,10,15", "--chunk-size", "2", "--no-progress"]
    ref = tmp_path / "ref.json"
    assert main([*argv, "--out", str(ref)]) == 0
    d = json.loads(ref.read_text())
    assert d["roughness_levels"] and d["obstacles"]["chunks"] == 3
    out = tmp_path / "surface.json"
    restore = _interrupted_after(monkeypatch, 8 + 1)  # 8 chunks of courses, 1 of obstacles
    assert main([*argv, "--out", str(out)]) == 130
    assert "of the obstacle grid" in capsys.readouterr().err
    restore()
    made = []
    put = jr.GridJournal.put
    monkeypatch.setattr(jr.GridJournal, "put",
                        lambda self, k, *a: (put(self, k, *a), made.append((self.name, k))))
    assert main([*argv, "--out", str(out), "--resume"]) == 0
    assert made == [("obstacle", 1), ("obstacle", 2)]
    assert _results(out) == _results(ref)
