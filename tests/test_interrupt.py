"""Ctrl-C (issue 14): every interruption exits 130 with the right message and format.

The real signal, in a child process, after the imports and during them (the console
script as pip writes it; only the interpreter's own first ~0.1 s is Python's, see the
README): no segmentation fault at exit, the message, and with ``--json`` a JSON object
on stdout.  The surface's messages by stage are checked in
process, with the engine stubbed to raise where a Ctrl-C would land.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ridejax.cli import main

REPO = Path(__file__).resolve().parents[1]

_CHILD = """
import sys
import ridejax, ridejax.cli, ridejax.run  # the imports first: the test signals after them
sys.argv = ["ridejax", *sys.argv[1:]]
print("ready", file=sys.stderr, flush=True)
ridejax.cli.entry()
"""


def _interrupt(argv: list[str], after_s: float):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTEST_CURRENT_TEST", None)
    p = subprocess.Popen([sys.executable, "-c", _CHILD, *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert p.stderr.readline().strip() == "ready"
    time.sleep(after_s)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=300)
    return p.returncode, out, err


def _uninterrupted_s(argv: list[str]) -> float:
    """Seconds from the child's "ready" to its exit, not interrupted."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTEST_CURRENT_TEST", None)
    p = subprocess.Popen([sys.executable, "-c", _CHILD, *argv], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, env=env)
    assert p.stderr.readline().strip() == "ready"
    t0 = time.perf_counter()
    p.communicate(timeout=300)
    assert p.returncode == 0
    return time.perf_counter() - t0


@pytest.mark.parametrize("after_s", [1.0, 4.0])
def test_ctrl_c_during_a_ride_exits_130_without_a_crash(after_s):
    rc, out, err = _interrupt(["ride", "m151a1", "RAND300", "--speed", "0.1", "--json"],
                              after_s)
    assert rc == 130, (rc, err)  # not -11 (SIGSEGV at exit) nor -2
    assert err.strip().endswith("ridejax ride: interrupted"), err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert json.loads(out)["interrupted"] is True


@pytest.mark.slow
def test_ctrl_c_six_times():
    argv = ["ride", "m151a1", "RAND300", "--speed", "0.1"]
    whole = min(_uninterrupted_s(argv) for _ in range(2))  # the second one warm
    assert whole > 1.0
    for k in range(6):
        # Spread over the ride's own duration, measured first (fixed times missed it once
        # the ride got faster): the last interrupt at 0.7 of it, a margin for the load.
        rc, out, err = _interrupt(argv, 0.5 + (0.7 * whole - 0.5) * k / 5)
        assert rc == 130 and "interrupted" in err and "Traceback" not in err, (k, rc, err)


def _stub(monkeypatch, exc):
    import ridejax.speed_limit as sl

    def raiser(*a, **k):
        raise exc

    monkeypatch.setattr(sl, "speed_limit_surface", raiser)


def test_surface_ctrl_c_before_the_grid_says_so(monkeypatch, capsys):
    _stub(monkeypatch, KeyboardInterrupt())
    assert main(["surface", "m151a1", "--terrain", "ROUND6", "--speeds", "5,6"]) == 130
    err = capsys.readouterr().err
    assert "while setting up the terrain grid" in err and "refining" not in err, err
    assert main(["surface", "m151a1", "--terrain", "ROUND6", "--speeds", "5,6",
                 "--json"]) == 130
    out = json.loads(capsys.readouterr().out)
    assert out["interrupted"] is True and out["stage"] == "setup"


def test_surface_ctrl_c_in_the_grid_keeps_the_requested_format(monkeypatch, capsys):
    from ridejax.sweep import SweepInterrupted, SweepResult

    vals = np.array([[0.5, np.nan]])
    partial = SweepResult(speeds_mph=np.array([5.0, 6.0]), names=["ROUND6"],
                          labels=["x"], rms_in=np.array([0.3]),
                          values={"absorbed_power_w": vals}, n_steps=10, dt=1e-3,
                          chunk_size=1, chunks_done=1, chunks_total=2, n_devices=1)
    _stub(monkeypatch, SweepInterrupted(partial))
    assert main(["surface", "m151a1", "--terrain", "ROUND6", "--speeds", "5,6",
                 "--json"]) == 130
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["interrupted"] is True and out["values"] == [[0.5, None]]
    assert "1 of 2 chunks (1 of 2 runs)" in cap.err and "JSON above" in cap.err
    assert main(["surface", "m151a1", "--terrain", "ROUND6", "--speeds", "5,6"]) == 130
    cap = capsys.readouterr()
    assert "INTERRUPTED: the runs finished so far" in cap.out and "table above" in cap.err


_CONSOLE_SCRIPT = '''\
import re
import sys
from ridejax.cli import entry
if __name__ == "__main__":
    sys.argv[0] = re.sub(r"(-script\\.pyw|\\.exe)?$", "", sys.argv[0])
    sys.exit(entry())
'''


def test_ctrl_c_while_jax_is_imported_exits_130_without_a_traceback(tmp_path):
    """The console script as pip writes it: the signal lands inside ``import ridejax``
    (JAX's import takes seconds; Python itself starts in ~50 ms)."""
    script = tmp_path / "ridejax"
    script.write_text(_CONSOLE_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTEST_CURRENT_TEST", None)
    p = subprocess.Popen([sys.executable, str(script), "ride", "m151a1", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(0.4)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, (p.returncode, err)
    assert err.strip() == "ridejax ride: interrupted", err
    reply = json.loads(out)
    assert (reply["interrupted"], reply["command"]) == (True, "ride"), reply
