"""Several processes on this machine give the numbers of one (ridejax.distributed).

Each case starts N processes of the same command (``ridejax surface ... --distributed``
through ``ridejax.cli.main``; in the three-process case then also the gradient of the
mean absorbed power of a batch sharded across the processes with respect to its speeds,
through ``ridejax.sweep.batched_metrics``) with a
coordinator on localhost at a free port, and compares process 0's outputs with the same
worker run as one process holding as many CPU devices as the N processes hold together.
Tolerance 1e-12 (relative, float64): each device runs the same per-device program on the
same runs in both cases (the chunk size depends on the global device count only), so the
numbers agree to rounding; the sweep's own tests hold a run in a batch to a run alone at
1e-12 too.  Every child is started in its own process group and killed (group and all)
when the test ends, passes or fails, and every wait has a timeout.

``--resume`` across processes: two processes killed mid-surface and resumed write the
file an uninterrupted two-process run writes (every field but the wall times identical,
the bar of ``tests/test_resume.py``), and process 0's refusal of a journal ends both.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from helpers import journal_chunks

from ridejax.cards import write_terrain
from ridejax.roughness import random_profile

# The worker: the surface command (metrics grid, refined 4 W speeds) and then, with
# RIDEJAX_TEST_GRADIENT=1, in the same joined runtime, the gradient of the mean absorbed
# power of 6 runs sharded across the processes with respect to their speeds (reverse mode
# through the sharded batch).  Process 0 writes grad.json; the command writes surface.json.
_WORKER = textwrap.dedent("""
    import json, os, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import ridejax
    from ridejax.cli import main
    from ridejax.distributed import is_main, to_host
    from ridejax.sweep import batch_steps, batched_metrics, prepare_roads, stack_roads
    from ridejax.units import MPH

    out, terrains, cluster = sys.argv[1], sys.argv[2].split(","), sys.argv[3:]
    rc = main(["surface", "m151a1", "--terrain", *terrains, "--speeds", "10,20,30,40",
               "--power-limit", "4", "--xtol", "0.01", "--no-progress", "--json",
               "--out", f"{out}/surface.json", *cluster])
    if rc:
        sys.exit(rc)
    print("surface done", file=sys.stderr)
    if os.environ.get("RIDEJAX_TEST_GRADIENT") != "1":
        sys.exit(0)
    veh = ridejax.load_vehicle("m151a1")
    roads = prepare_roads(veh, [ridejax.load_terrain(t) for t in terrains])
    stacked = stack_roads(roads + roads)
    v = np.repeat([15.0, 25.0], len(roads)) * MPH
    n = batch_steps(veh, roads, v.min())

    def mean_power(speeds):
        return batched_metrics(veh, stacked, speeds, n_steps=n)["absorbed_power_w"].mean()

    # Jitted, numpy in: every process passes the same value (a process's own jax array
    # would have to be sent to the others' devices).  The gradient is sharded like v.
    p, g = to_host(jax.jit(jax.value_and_grad(mean_power))(v))
    print("gradient done", file=sys.stderr)
    if is_main():
        with open(f"{out}/grad.json", "w") as f:
            json.dump({"power": float(p), "grad": g.tolist(),
                       "devices": len(jax.devices())}, f)
""")

TIMEOUT_S = 240  # per case; a healthy 2-process case takes about a minute on 2 cores


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _env(devices: int, gradient: bool = False) -> dict:
    env = dict(os.environ)
    env["RIDEJAX_TEST_GRADIENT"] = "1" if gradient else "0"
    flags = " ".join(p for p in env.get("XLA_FLAGS", "").split()
                     if not p.startswith("--xla_force_host_platform_device_count"))
    env["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={devices}".strip()
    env["RIDEJAX_FAST_CPU_LOOPS"] = "0"
    env.pop("PYTEST_CURRENT_TEST", None)  # the command's own messages, not tracebacks
    for k in ("RIDEJAX_COORDINATOR", "RIDEJAX_NUM_PROCESSES", "RIDEJAX_PROCESS_ID"):
        env.pop(k, None)
    return env


@contextlib.contextmanager
def _started(cmds, env, cwd):
    """Start every command (own process group); kill every group on the way out."""
    procs = []
    try:
        for cmd in cmds:
            procs.append(subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True,
                                          start_new_session=True))
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
        for p in procs:
            with contextlib.suppress(Exception):
                p.communicate(timeout=10)


def _finish(procs, timeout_s):
    """``[(rc, out, err)]``; a process still running at the deadline fails the test."""
    deadline = time.monotonic() + timeout_s
    res = []
    for i, p in enumerate(procs):
        try:
            out, err = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pytest.fail(f"process {i} still running after {timeout_s} s")
        res.append((p.returncode, out, err))
    return res


def _cluster(n, i, port, timeout=60):
    return ["--distributed", "--coordinator", f"localhost:{port}", "--num-processes",
            str(n), "--process-id", str(i), "--distributed-timeout", str(timeout)]


@pytest.fixture(scope="module")
def courses(tmp_path_factory):
    """Three short random courses (81 ft), as files for the command line."""
    folder = tmp_path_factory.mktemp("courses")
    paths = []
    for k, rms in enumerate((1.5, 2.0, 2.5)):
        paths.append(str(write_terrain(random_profile(rms, seed=k + 1, n_points=81),
                                       folder / f"C{k}.ter")))
    return ",".join(paths)


def _single_and_many(tmp_path, courses, n_proc, dev_each, gradient):
    """The worker as one process (n_proc * dev_each devices), then as n_proc processes
    (one after the other: all at once beside the other test worker held the suite's
    memory peak); returns (single outputs, many outputs, per-process results); the
    gradient's outputs are None unless ``gradient``."""
    one, many = tmp_path / "one", tmp_path / "many"
    one.mkdir()
    many.mkdir()
    port = _free_port()
    py = [sys.executable, "-c", _WORKER]
    with _started([py + [str(one), courses]], _env(n_proc * dev_each, gradient),
                  tmp_path) as ref:
        (rc1, out1, err1), = _finish(ref, TIMEOUT_S)
    assert rc1 == 0, err1[-3000:]
    with _started([py + [str(many), courses, *_cluster(n_proc, i, port)]
                   for i in range(n_proc)], _env(dev_each, gradient), tmp_path) as procs:
        res = _finish(procs, TIMEOUT_S)
    for i, (rc, _, err) in enumerate(res):
        assert rc == 0, f"process {i}: {err[-3000:]}"

    def read(folder):
        return (json.loads((folder / "surface.json").read_text()),
                json.loads((folder / "grad.json").read_text()) if gradient else None)

    return read(one), read(many), res, out1


def _check_equal(single, multi, n_devices):
    (s1, g1), (s2, g2) = single, multi
    r1, r2 = s1["terrains"]["rows"], s2["terrains"]["rows"]
    assert s2["terrains"]["devices"] == n_devices
    for metric in ("absorbed_power_w", "peak_g", "peak_g_30hz", "rms_g"):
        grid1 = np.array([r[metric] for r in r1], float)
        grid2 = np.array([r[metric] for r in r2], float)
        assert grid1.shape == (3, 4) and np.all(np.isfinite(grid1))
        np.testing.assert_allclose(grid2, grid1, rtol=1e-12, atol=0, err_msg=metric)
    v1 = np.array([r["limit_speed_mph"] for r in r1], float)
    v2 = np.array([r["limit_speed_mph"] for r in r2], float)
    assert [r["limit_status"] for r in r1] == ["reached"] * 3  # refined, inside the grid
    np.testing.assert_allclose(v2, v1, rtol=1e-12, atol=0)
    if g1 is None:
        return
    assert g1["devices"] == g2["devices"] == n_devices
    grad1, grad2 = np.asarray(g1["grad"], float), np.asarray(g2["grad"], float)
    assert grad1.shape == (6,) and np.all(grad1 != 0.0)
    np.testing.assert_allclose(g2["power"], g1["power"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(grad2, grad1, rtol=1e-12, atol=0)


def test_two_processes_equal_one(tmp_path, courses):
    """The surface only: the sharded gradient is the three-process case's (slow), which
    it would cost this one ~25 CPU-s of three more compiles to repeat."""
    single, multi, res, out1 = _single_and_many(tmp_path, courses, 2, 1, gradient=False)
    _check_equal(single, multi, 2)
    # Process 0 prints the command's JSON (nothing else on stdout); process 1 nothing.
    (_, out0, _), (_, out_1, err_1) = res
    assert json.loads(out0)["vehicle"] == json.loads(out1)["vehicle"]
    assert out_1 == ""
    assert "process 1: surface done" in err_1  # its stderr lines carry its id


@pytest.mark.slow
def test_three_processes_two_devices_each_equal_one(tmp_path, courses):
    single, multi, _, _ = _single_and_many(tmp_path, courses, 3, 2, gradient=True)
    _check_equal(single, multi, 6)


def _cli(*args):
    return [sys.executable, "-m", "ridejax.cli", *args]


def test_a_cluster_that_never_forms_ends_in_bounded_time(tmp_path):
    """Process 1 of a job whose process 0 never started (nobody listens at its port), and
    process 0 of a job whose process 1 never started: each ends after the timeout, with
    one line naming itself and what it waited for, exit status 4."""
    lonely, nobody = _free_port(), _free_port()
    cmd = _cli("surface", "m151a1", "--terrain", "ROUND6", "--speeds", "10,20", "--no-cache")
    t0 = time.monotonic()
    with _started([cmd + _cluster(2, 1, nobody, timeout=3), cmd + _cluster(2, 0, lonely,
                                                                          timeout=3)],
                  _env(1), tmp_path) as procs:
        (rc1, out1, err1), (rc0, out0, err0) = _finish(procs, 60)
    assert time.monotonic() - t0 < 45
    assert (rc1, out1) == (4, ""), err1[-2000:]
    assert (f"ridejax: error: process 1 of 2: no cluster within 3 s: could not reach the "
            f"coordinator localhost:{nobody}") in err1
    assert (rc0, out0) == (4, ""), err0[-2000:]
    assert (f"ridejax: error: process 0 of 2: no cluster within 3 s: the coordinator "
            f"localhost:{lonely} answers but not all 2 processes joined") in err0


_DEAD_PEER = textwrap.dedent("""
    import pathlib, sys, time
    from ridejax import distributed
    from ridejax.cli import main

    folder, i, port = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    cluster = ["--distributed", "--coordinator", f"localhost:{port}", "--num-processes", "2",
               "--process-id", str(i), "--distributed-timeout", "5"]
    distributed.initialize(f"localhost:{port}", 2, i, timeout_s=5)
    pathlib.Path(folder, f"joined-{i}").touch()
    if i == 1:
        time.sleep(600)  # killed by the test
    sys.exit(main(["surface", "m151a1", "--terrain", "ROUND6", "--speeds", "5:1:40",
                   "--no-progress", *cluster]))
""")


@pytest.mark.slow  # ~15-20 CPU-s of 2 processes; the default suite has none to spare
def test_dead_peer_ends_the_job_in_bounded_time(tmp_path):
    """Process 1 is killed once both have joined; process 0 ends within the timeout with
    a message naming a process, never a hang."""
    port = _free_port()
    t0 = time.monotonic()
    with _started([[sys.executable, "-c", _DEAD_PEER, str(tmp_path), str(i), str(port)]
                   for i in range(2)], _env(1), tmp_path) as procs:
        while not all((tmp_path / f"joined-{i}").exists() for i in range(2)):
            assert time.monotonic() - t0 < 60 and procs[0].poll() is None, \
                procs[0].communicate()[1][-3000:]
            time.sleep(0.2)
        os.killpg(procs[1].pid, signal.SIGKILL)
        t_kill = time.monotonic()
        (rc, out, err), _ = _finish(procs, 60)
    assert time.monotonic() - t_kill < 40
    assert rc != 0
    # Either process 0's next collective failed (our line, naming it), or JAX's heartbeat
    # declared process 1 dead first (its fatal log names the task: the process id).
    ours = "ridejax surface: error: process 0 of 2: the run across processes failed" in err
    jaxs = re.search(r"stopped sending heartbeats\):\s*1\b", err) is not None
    assert ours or jaxs, err[-3000:]
    assert out == ""


@pytest.mark.parametrize("args, env, said", [
    (["--coordinator", "localhost:1"], {}, "field --coordinator = 'localhost:1': expected "
     "--distributed with --coordinator"),
    (["--distributed", "--coordinator", "nohost"], {}, "field --coordinator = 'nohost': "
     "expected the coordinator as HOST:PORT"),
    (["--distributed", "--coordinator", "localhost:1", "--num-processes", "2",
      "--process-id", "2"], {}, "field --process-id = 2: expected a process id from 0 to 1"),
    (["--distributed", "--num-processes", "0"], {}, "field --num-processes = '0': expected "
     "the number of processes: a whole number >= 1"),
    (["--distributed"], {"RIDEJAX_PROCESS_ID": "one"}, "field RIDEJAX_PROCESS_ID = 'one': "
     "expected this process's id: a whole number >= 0"),
    (["--distributed", "--coordinator", "localhost:1", "--distributed-timeout", "0"], {},
     "field --distributed-timeout = '0': expected seconds to wait"),
])
def test_bad_cluster_options_are_refused_naming_the_option(args, env, said, monkeypatch,
                                                           capsys):
    from ridejax.cli import main

    for k, v in env.items():
        monkeypatch.setenv(k, v)
    for cmd in (["surface", "m151a1"], ["tune", "m151a1", "--terrain", "ROUND6", "--out",
                                       "x.veh"]):
        assert main([*cmd, *args]) == 2
        assert said in capsys.readouterr().err


def test_sensitivity_splits_only_its_surface(capsys):
    from ridejax.cli import main

    assert main(["sensitivity", "m151a1", "BUMPS3", "--distributed"]) == 2
    assert ("field --distributed: expected --distributed with the surface gradient "
            "(--terrain ... --limit)") in capsys.readouterr().err


# --resume across processes: the real command line in each process, saying on stderr
# which chunk it recorded (GridJournal.put: process 0 writes it, the others do not);
# with "wait" first it then waits there, to be killed by the test.
_JOURNALING = textwrap.dedent("""
    import sys, time
    import ridejax.cli, ridejax.journal as jr
    wait = sys.argv.pop(1) == "wait"
    put = jr.GridJournal.put
    def put_and_say(self, k, *a, **kw):
        put(self, k, *a, **kw)
        print(f"journaled {k}", file=sys.stderr, flush=True)
        if wait:
            time.sleep(600)
    jr.GridJournal.put = put_and_say
    sys.argv = ["ridejax", *sys.argv[1:]]
    ridejax.cli.entry()
""")

_SURFACE = ["surface", "m151a1", "--terrain", "ROUND6", "BUMP6", "--speeds", "5,10,15,20",
            "--chunk-size", "2", "--no-progress"]  # 8 runs, 4 chunks of 2 (one a device)

_TIMING = {"wall_s", "grid_wall_s", "refine_wall_s"}
"""The only fields of the --out file a resumed run may change (wall times)."""


def _results(path) -> str:
    """The --out file without its timing fields, as canonical text (each float compared
    by its exact repr, NaN equal to NaN)."""
    found = set()

    def strip(x):
        if isinstance(x, dict):
            found.update(k for k in x if k in _TIMING)
            return {k: strip(v) for k, v in x.items() if k not in _TIMING}
        return [strip(v) for v in x] if isinstance(x, list) else x

    text = json.dumps(strip(json.loads(path.read_text())), sort_keys=True)
    assert found == _TIMING, found
    return text


_journal_chunks = journal_chunks


def _two(tmp_path, out, *extra, wait=False, timeout=60):
    port = _free_port()
    return [[sys.executable, "-c", _JOURNALING, "wait" if wait else "go", *_SURFACE,
             "--out", str(out), *extra, *_cluster(2, i, port, timeout=timeout)]
            for i in range(2)]


def _made(err: str, prefix: str = "") -> list[int]:
    return [int(m) for m in re.findall(rf"^{re.escape(prefix)}journaled (\d+)$", err, re.M)]


@pytest.mark.slow
def test_a_killed_two_process_surface_resumes_to_the_uninterrupted_file(tmp_path):
    """Both processes killed (SIGKILL) once process 0's journal holds chunk 0; the same
    two-process command with --resume runs only chunks 1-3, in both processes, and
    writes the file an uninterrupted two-process run writes (every field but the wall
    times identical: the journaled chunk's values are sent from process 0 bit for bit)."""
    from ridejax.journal import journal_path

    ref, out = tmp_path / "ref.json", tmp_path / "surface.json"
    j = journal_path(out)
    with _started(_two(tmp_path, ref), _env(1), tmp_path) as procs:
        res = _finish(procs, TIMEOUT_S)
    for i, (rc, _, err) in enumerate(res):
        assert rc == 0, f"process {i}: {err[-3000:]}"
    assert _made(res[0][2]) == _made(res[1][2], "process 1: ") == [0, 1, 2, 3]
    assert json.loads(ref.read_text())["terrains"]["devices"] == 2

    t0 = time.monotonic()
    with _started(_two(tmp_path, out, wait=True), _env(1), tmp_path) as procs:
        while _journal_chunks(j) != [0]:  # process 0 waits after writing chunk 0
            assert time.monotonic() - t0 < TIMEOUT_S and procs[0].poll() is None, \
                procs[0].communicate()[1][-3000:]
            time.sleep(0.2)
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
        res = _finish(procs, 60)
    assert [rc for rc, _, _ in res] == [-signal.SIGKILL] * 2
    assert not out.exists() and _journal_chunks(j) == [0]
    before = j.read_bytes()

    # Process 0's refusals end both processes alike, the journal left as it was: the
    # unfinished journal without --resume (the output rule), and a resume whose grid is
    # made differently (two devices a process: the chunk size rounds up to 4; the
    # command's own options equal, so this is the grid's check, not the header's).
    for extra, devices, said in (
            ([], 1, "--resume continues it, --force discards it"),
            (["--resume"], 2, "the terrain grid of the run that wrote the journal, to "
                              "resume it; these differ: ")):
        with _started(_two(tmp_path, out, *extra, timeout=20), _env(devices),
                      tmp_path) as procs:
            (rc0, _, err0), (rc1, _, err1) = _finish(procs, 120)
        assert (rc0, rc1) == (2, 2), (err0[-2000:], err1[-2000:])
        line0 = next((x for x in err0.splitlines()
                      if x.startswith("ridejax surface: error: ") and said in x), err0)
        assert f"process 1: {line0}" in err1.splitlines(), (line0, err1[-3000:])
        assert _made(err0) == _made(err1, "process 1: ") == []
        assert j.read_bytes() == before and not out.exists()
    assert ("the number of devices (on CPU, XLA_FLAGS=--xla_force_host_platform_device_count"
            "=N sets it) (journal 2, now 4)") in line0, line0

    with _started(_two(tmp_path, out, "--resume"), _env(1), tmp_path) as procs:
        res = _finish(procs, TIMEOUT_S)
    for i, (rc, _, err) in enumerate(res):
        assert rc == 0, f"process {i}: {err[-3000:]}"
    (_, _, err0), (_, _, err1) = res
    assert f"resuming from {j}: 1 chunk(s) finished earlier are not run again" in err0, err0
    assert "resuming" not in err1  # process 0 says it: the journal is on its host
    assert _made(err0) == _made(err1, "process 1: ") == [1, 2, 3]  # in lockstep
    assert _results(out) == _results(ref)
    assert not j.exists()


@pytest.mark.slow  # ~15-20 CPU-s of 2 processes; the default suite has none to spare
def test_a_resume_refused_by_process_0_ends_every_process_naming_what_differs(tmp_path):
    """Process 0 alone reads the journal; its refusal (another run's journal) is sent to
    the others, so both end with the same message and exit status 2, never a hang at a
    collective process 0 never reaches.  No chunk runs (the check comes first)."""
    from ridejax.journal import Journal, journal_path

    out = tmp_path / "surface.json"
    j = journal_path(out)
    Journal(j, {"command": "surface", "--speeds": [5.0, 10.0]}, resume=False)
    before = j.read_bytes()
    t0 = time.monotonic()
    with _started(_two(tmp_path, out, "--resume", timeout=20), _env(1), tmp_path) as procs:
        (rc0, out0, err0), (rc1, out1, err1) = _finish(procs, 120)
    assert time.monotonic() - t0 < 100
    said = (f"ridejax surface: error: {j}: field --resume: expected the inputs of the run "
            "that wrote the journal, to resume it; these differ: ")
    assert (rc0, out0) == (2, ""), err0[-3000:]
    assert (rc1, out1) == (2, ""), err1[-3000:]
    line0 = next(x for x in err0.splitlines() if x.startswith(said))
    assert "--speeds" in line0 and "Traceback" not in err0 + err1
    assert f"process 1: {line0}" in err1.splitlines(), err1[-3000:]
    assert _made(err0) == _made(err1, "process 1: ") == []
    assert j.read_bytes() == before


@pytest.mark.parametrize("error", [
    dict(expected="the inputs of the run that wrote the journal", file="/x/s.json.partial",
         field="--resume"),
    dict(expected="a whole number", file="v.veh", card=3, columns=(11, 20), field="WS",
         value="1.5e"),
    dict(expected="a number", value=[1.0, float("nan")]),
])
def test_an_error_sent_from_process_0_reads_as_it_was_raised(error):
    """What from_main sends of an InputError (through JSON) makes the same message in the
    other processes, every field named as process 0 named it."""
    from ridejax.distributed import _error_fields, _error_of
    from ridejax.errors import InputError

    e = InputError(**error)
    again = _error_of(json.loads(json.dumps(_error_fields(e))))
    assert isinstance(again, InputError) and str(again) == str(e)
    assert (again.file, again.card, again.columns, again.field) == \
        (e.file, e.card, e.columns, e.field)
