"""``ridejax create`` and ``ridejax analyze`` on a real pseudo-terminal (pexpect).

What a person at a terminal sees: each prompt is on the screen before they type (no
output held back in a buffer), what they type is echoed once (by the terminal; the
program echoes answers only when stdin is *not* a terminal), a wrong answer gets a
one-line reason and the same prompt again, and Ctrl-D ends the dialogue with a message
instead of a traceback.
"""

from __future__ import annotations

import io
import sys

import pytest

from ridejax import cards

pexpect = pytest.importorskip("pexpect")

# pexpect forks the (JAX-importing) test process and execs the CLI at once; JAX's
# at-fork warning is about threads continuing in the child, which exec replaces.
pytestmark = pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")

from test_analyze import make_record  # noqa: E402  (tests/ is on sys.path under pytest)
from test_bcret import ANSWERS, REPORT_FILE, assert_same_numbers  # noqa: E402

TIMEOUT_S = 180  # the first prompt waits for the JAX import on a loaded 2-core machine


def spawn(args, cwd):
    log = io.StringIO()
    child = pexpect.spawn(sys.executable, ["-m", "ridejax.cli", *args], cwd=str(cwd),
                          encoding="utf-8", timeout=TIMEOUT_S, dimensions=(40, 160))
    child.logfile_read = log
    return child, log


def finish(child):
    child.expect(pexpect.EOF)
    child.close()
    return child.exitstatus


def test_create_on_a_terminal(tmp_path):
    out = tmp_path / "jeep.veh"
    child, log = spawn(["create", str(out)], tmp_path)
    # The OPTIONS menu first; a wrong option is asked again with the choices.
    child.expect_exact("OPTION ? ")
    child.sendline("5")
    child.expect_exact("** answer -1 (stop), 0 (data entry)")
    child.expect_exact("OPTION ? ")
    child.sendline("0")
    child.expect_exact("ENTER VEHICLE IDENTIFICATION: ")
    child.sendline(ANSWERS[0])
    # A typo at the weights: reason, then the same prompt again.
    child.expect_exact("SPRUNG & UNSPRUNG WEIGHT (LBS) ? ")
    child.sendline("2710 410 5")
    child.expect_exact("** expected 2 numbers (sprung, unsprung weight in lb), got 3; "
                       "please answer again")
    child.expect_exact("SPRUNG & UNSPRUNG WEIGHT (LBS) ? ")
    child.sendline(ANSWERS[1])
    for answer in ANSWERS[2:]:
        child.expect(r"\? $|\?\s*$")
        child.sendline(answer)
    # At a terminal the file is written when data entry ends.
    child.expect_exact("VEHICLE FILE WRITTEN")
    child.expect_exact("OPTION ? ")
    child.sendline("-1")
    assert finish(child) == 0
    screen = log.getvalue().replace("\r", "")
    # Echoed once, by the terminal, right after its prompt.
    assert screen.count("SPRUNG & UNSPRUNG WEIGHT (LBS) ? 2710,410\n") == 1
    assert screen.count("2710,410") == 1
    assert "Traceback" not in screen
    assert_same_numbers(cards.read_vehicle(out), cards.read_vehicle(REPORT_FILE))


def test_create_ctrl_d_on_a_terminal(tmp_path):
    out = tmp_path / "jeep.veh"
    child, log = spawn(["create", str(out)], tmp_path)
    child.expect_exact("OPTION ? ")
    child.sendline("0")
    child.expect_exact("ENTER VEHICLE IDENTIFICATION: ")
    child.sendline(ANSWERS[0])
    child.expect_exact("SPRUNG & UNSPRUNG WEIGHT (LBS) ? ")
    child.sendeof()
    child.expect_exact("no file written")
    assert finish(child) == 1
    assert "Traceback" not in log.getvalue() and not out.exists()


def test_analyze_menu_on_a_terminal(tmp_path):
    path, _ = make_record(tmp_path / "run.npz")
    child, log = spawn(["analyze", str(path), "--print", "PRINT.txt"], tmp_path)
    child.expect_exact("SIGNAL ? ")
    child.sendline("wheel 5 spring deflection")
    child.expect_exact("** a wheel number 1 to 3; please answer again")
    child.expect_exact("SIGNAL ? ")
    child.sendline("cg vertical acceleration")
    child.expect_exact("OPTION ? ")
    child.sendline("9")
    child.expect_exact("** 9 is not one of the options: answer -1 (stop)")
    child.expect_exact("OPTION ? ")
    child.sendline("1")
    child.expect(r"RMS +\S+")
    child.expect_exact("OPTION ? ")
    child.sendline("5")
    child.expect_exact("ABSORBED POWER = ")
    child.expect_exact("OPTION ? ")
    child.sendline("-1")
    child.expect_exact("PRINT FILE: PRINT.txt")
    assert finish(child) == 0
    screen = log.getvalue().replace("\r", "")
    assert screen.count("SIGNAL ? cg vertical acceleration\n") == 1
    assert "Traceback" not in screen
    text = (tmp_path / "PRINT.txt").read_text()
    assert "STATISTICS OF CG VERTICAL ACCELERATION (ft/s^2)" in text
    assert "ABSORBED POWER OF CG VERTICAL ACCELERATION" in text
