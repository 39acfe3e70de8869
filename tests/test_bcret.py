"""BCRET data entry: the Appendix I dialogue, re-asked wrong answers, end of input, TOML.

The expectation of the Appendix I transcript is the report's own vehicle file (the
shipped ``ridejax/data/m151a1.veh``, the Appendix I listing with the reading notes' OCR
corrections): the numbers written by ``ridejax create`` from the scripted answers must
equal the numbers of that file, both read with the card reader.
"""

from __future__ import annotations

import io
import math
import re
from importlib.resources import files

import jax
import numpy as np
import pytest

from ridejax import cards, catalog, cli
from ridejax.bcret import DialogueEnded, classic_round, parse_spec, read_spec, run_dialogue
from ridejax.errors import InputError

DATA = files("ridejax") / "data"
TRANSCRIPT = (DATA / "m151a1_transcript.txt").read_text().splitlines()
"""The whole session: OPTIONS answer 0, the data-entry answers, OPTIONS answer -1."""
ANSWERS = TRANSCRIPT[1:-1]
"""The data-entry answers alone (what :func:`run_dialogue` asks)."""
REPORT_FILE = catalog.builtin_vehicle_path("m151a1")

# TR 12413 Appendix I, the BCRET session as printed, with the reading notes' OCR
# corrections (2710,410; 719,1,0; 40; 10,1430; 4200; -480; "JOUNCE", "TANDEMS",
# "SLUG-FT^2", "8 OR 9", "STOP=-1") and the two OPTIONS answers, which the OCR lost,
# put back: 0 (DATA ENTRY) and -1 (STOP; the program then prints STOP).
REPORT_SESSION = """\
BCRET, VEHIN
OPTIONS: STOP=-1; DATA ENTRY=0; ZERO PITCH=4; DATA CHECK=8 OR 9
0
ENTER VEHICLE IDENTIFICATION:
M151A1 1/4 TON TRUCK
SPRING & UNSPRING WEIGHT ? 2710,410
UNSPRING WEIGHT EVENLY DISTRIBUTED (YES=1) ? 1
PITCH MOMENT (SLUG-FT^2) AND DRIVER (X,Y) (INCHES) ? 719,1,0
NO. OF WHEELS, NO. OF WHEELS FORE OF CG, & NO. OF TANDEMS ? 2,1,0
HORIZONTAL WHEEL POSITION FROM CG (IN INCHES) ?
WHEEL NO.
1 44
2 40
NO. OF SEGMENTS IN SPRING CURVE 1 (OR 0 FOR PREVIOUS CURVE) = 3
INITIAL SLOPE (LBS/IN) ? 143
BREAKPOINT 1 (INCHES,LBS) = 0,0
BREAKPOINT 2 (INCHES,LBS) = 10,1430
JOUNCE STOP SLOPE (LBS/IN) = 4200
NO. OF SEGMENTS IN DAMPING CURVE 1 (OR 0=PREVIOUS CURVE; -1=NO DAMPING) 4
INITIAL SLOPE (LBS/IN/SEC) = 0
BREAKPOINT 1 (IN/SEC,LBS) = -34.8,-480
BREAKPOINT 2 (IN/SEC,LBS) = 0,0
BREAKPOINT 3 (IN/SEC,LBS) = 14.4,200
FINAL SLOPE (LBS/IN/SEC) = 0
SAVE CHARACTERISTICS FOR EACH WHEEL (YES=1) ? 1
TIRE 1 SPRING & DAMPING RATES (LBS/IN & LBS/IN/SEC) ? 675,0.75
NO. OF SEGMENTS IN SPRING CURVE 2 (OR 0 FOR PREVIOUS CURVE) = 0
NO. OF SEGMENTS IN DAMPING CURVE 2 (OR 0=PREVIOUS CURVE; -1=NO DAMPING) 0
ROLLING RADIUS (INCHES) = 16
IS A BUMPER OR SPROCKET TO BE INCLUDED (YES=1) ? 0
OPTIONS: STOP=-1; DATA ENTRY=0; ZERO PITCH=4; DATA CHECK=8 OR 9
-1
STOP
"""

# TR 12413 Appendix I, the vehicle file BCRET wrote, as printed, with the reading
# notes' corrections (M151A1; card 4 003044221010; -480.0 twice; 0.0 for "0.9").
REPORT_LISTING = """\
M151A1 1/4 TON TRUCK
     2710.      410.      719.      .083     0.000 2 1 0 0 0
     3.667     3.333
003044221010
   0   0   1   2   1   1   0    09/07/78
     1716.     1716.    50400.
        0.        0.   -40570.
     0.000      .833   100.000
       0.0     165.5     166.7       0.0
    -480.0       0.0        0.     200.0
    -2.900     0.000     1.200   100.000
     8100.
        0.
      100.
       9.0
       0.0
      100.
       0.0     165.5     166.7       0.0
    -480.0       0.0        0.     200.0
    -2.900     0.000     1.200   100.000
      32.0
"""


def session_answers(text: str) -> list[str]:
    """What the engineer typed in a printed BCRET session, in order.

    The answer to an OPTIONS line or to ENTER VEHICLE IDENTIFICATION is the next line;
    under "WHEEL NO." each line is the wheel number and its answer; elsewhere the
    answer follows the question's last '?', '=' or ')' outside parentheses.
    """
    lines = text.splitlines()
    out: list[str] = []
    k = 1  # line 0 is the command that started the program
    while k < len(lines):
        line = lines[k]
        if line.startswith("OPTIONS:") or line.startswith("ENTER VEHICLE IDENTIFICATION"):
            out.append(lines[k + 1].strip())
            k += 2
            continue
        if line.strip() == "STOP":
            break
        wheel = re.fullmatch(r"\s*\d+\s+(\S+)\s*", line)
        if wheel:
            out.append(wheel.group(1))
        else:
            depth, cut = 0, 0
            for j, ch in enumerate(line):
                depth += ch == "("
                depth -= ch == ")"
                if depth == 0 and ch in "?=)":
                    cut = j + 1
            if cut and line[cut:].strip():  # no separator: a heading ("WHEEL NO.")
                out.append(line[cut:].strip())
        k += 1
    return out


def card_fields(text: str) -> list[tuple[int, object]]:
    """The fields of an Appendix II file: (card, value), numbers as floats.

    Card 1 is one field (the name); card 4 one field per digit (60I1); card 5 seven
    (7I4: the date the listing prints after them is not a field); every other card its
    blank-separated numbers.
    """
    fields: list[tuple[int, object]] = []
    for c, line in enumerate(text.splitlines(), start=1):
        if c == 1:
            fields.append((c, line.strip()))
        elif c == 4:
            fields += [(c, int(d)) for d in line.strip()]
        elif c == 5:
            fields += [(c, int(line[i:i + 4])) for i in range(0, 28, 4)]
        else:
            fields += [(c, float(t)) for t in line.split()]
    return fields


def _leaves(v):
    return [np.asarray(x, float) for x in jax.tree_util.tree_leaves(v)]


def assert_same_numbers(a, b, rel=1e-9):
    """Same tree shape and every leaf equal to ``rel`` (absolute ``rel`` at zero)."""
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(_leaves(a), _leaves(b), strict=True):
        np.testing.assert_allclose(x, y, rtol=rel, atol=rel)


def scripted(answers):
    """An input function answering from a list, and the transcript it produces."""
    it = iter(answers)
    log: list[str] = []

    def ask(prompt):
        try:
            a = next(it)
        except StopIteration:
            raise EOFError from None
        log.append(prompt + a)
        return a

    return ask, log


def run_cli(monkeypatch, capsys, argv, stdin_text):
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin_text))
    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


# -- the Appendix I transcript ------------------------------------------------------------


def test_report_session_typed_as_printed_writes_the_report_file(tmp_path, monkeypatch,
                                                               capsys):
    # The answers are read off the report's printed session, menu answers included.
    answers = session_answers(REPORT_SESSION)
    assert answers[0] == "0" and answers[-1] == "-1" and len(answers) == 26
    assert answers == TRANSCRIPT  # the shipped answer file is the report's session
    out = tmp_path / "VEHIN.veh"
    rc, stdout, err = run_cli(monkeypatch, capsys, ["create", str(out)],
                              "\n".join(answers) + "\n")
    assert rc == 0, err
    assert "VEHICLE FILE WRITTEN" in stdout and stdout.rstrip().endswith("STOP")
    # The piped answers are echoed after their prompts, so the log reads like Appendix I.
    assert "SPRUNG & UNSPRUNG WEIGHT (LBS) ? 2710,410" in stdout
    got, want = card_fields(out.read_text()), card_fields(REPORT_LISTING)
    assert len(want) == 72
    assert got == want  # all 72 fields, card by card, to the printed digits
    assert_same_numbers(cards.read_vehicle(out), cards.read_vehicle(REPORT_FILE))


def test_answer_file_without_the_menu_is_refused_with_the_fix(tmp_path, monkeypatch, capsys):
    # An answer file made for ridejax create before the menu: its first line, the
    # vehicle name, answers OPTIONS.  Refused at line 1 with the fix, nothing written.
    out = tmp_path / "VEHIN.veh"
    rc, _, err = run_cli(monkeypatch, capsys, ["create", str(out)],
                         "\n".join(ANSWERS) + "\n")
    assert rc == 2 and "Traceback" not in err
    assert "standard input line 1" in err and "'M151A1 1/4 TON TRUCK'" in err
    assert "OPTION ?" in err and "a line 0 before the name" in err
    assert "nothing written" in err and not out.exists()


def test_piped_refused_answer_stops_and_writes_nothing(tmp_path, monkeypatch, capsys):
    # One bad answer (one weight for two) among piped answers: re-asking would read the
    # next line, the unsprung-weight answer, as the weights; it stops instead.
    out = tmp_path / "VEHIN.veh"
    answers = [*TRANSCRIPT[:2], "2710", *TRANSCRIPT[2:]]
    rc, _, err = run_cli(monkeypatch, capsys, ["create", str(out)], "\n".join(answers) + "\n")
    assert rc == 2
    assert "standard input line 3" in err and "'2710'" in err
    assert "SPRUNG & UNSPRUNG WEIGHT (LBS) ?" in err and "expected 2 numbers" in err
    assert "nothing written" in err and not out.exists()


def test_piped_session_writes_nothing_when_a_later_phase_fails(tmp_path, monkeypatch, capsys):
    # Data entry succeeded, then ZERO PITCH got a travel of 0 in: nothing is written,
    # not even TAPE8 (a piped session's files are written at STOP).
    out, lev = tmp_path / "VEHIN.veh", tmp_path / "VEHLEV.veh"
    answers = [*TRANSCRIPT[:-1], "4", "5", "0", "-1"]
    rc, _, err = run_cli(monkeypatch, capsys, ["create", str(out), str(lev)],
                         "\n".join(answers) + "\n")
    assert rc == 2 and "must be > 0 in" in err and "AT WHEEL 2" in err
    assert not out.exists() and not lev.exists()


def test_implausible_weight_is_refused_before_writing_naming_the_question(
        tmp_path, monkeypatch, capsys):
    # 1e9 lb: 2.5e8 lb on each tire of 675 lb/in = 8100 lb/ft, a static tire deflection
    # of ~3e4 ft (the springs would pass their 10 in stops too).  The physical
    # validation runs before the file is written; a load failure names the weights.
    out = tmp_path / "VEHIN.veh"
    answers = [*TRANSCRIPT]
    answers[2] = "1e9,410"
    rc, _, err = run_cli(monkeypatch, capsys, ["create", str(out)], "\n".join(answers) + "\n")
    assert rc == 2 and "Traceback" not in err
    assert "fails the physical check" in err and re.search(r"wheel \d (tire )?spring", err)
    assert "'SPRUNG & UNSPRUNG WEIGHT (LBS) ?'" in err
    assert "nothing written" in err and not out.exists()


def test_terminal_correction_after_the_physical_check():
    # At a terminal the dialogue is taken up again at the weights question, earlier
    # answers kept and later ones offered (an empty answer keeps them).
    from ridejax.commands.create import _validator

    answers = list(ANSWERS)
    answers[1] = "1e9,410"
    later = len(ANSWERS) - 2
    ask, log = scripted([*answers, "2710,410", *[""] * later])
    said: list[str] = []
    v = run_dialogue(ask, said.append, validate=_validator(False))
    assert any("fail the physical check" in s and re.search(r"wheel \d (tire )?spring", s)
               for s in said)
    assert any("SPRUNG & UNSPRUNG WEIGHT (LBS) ?" in s for s in said)
    # The name was replayed (shown, not asked), the weights asked again, the rest offered.
    assert log[len(answers)] == "SPRUNG & UNSPRUNG WEIGHT (LBS) ? 2710,410"
    assert log[len(answers) + 1] == "UNSPRUNG WEIGHT EVENLY DISTRIBUTED (YES=1) ? [1] "
    ask2, _ = scripted(ANSWERS)
    assert_same_numbers(v, run_dialogue(ask2, lambda s: None))


def test_spec_file_gives_the_report_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "jeep.veh"
    rc, _, err = run_cli(monkeypatch, capsys,
                         ["create", "--from", str(DATA / "m151a1.toml"), str(out)], "")
    assert rc == 0, err
    assert_same_numbers(cards.read_vehicle(out), cards.read_vehicle(REPORT_FILE))


def test_dialogue_values_before_rounding():
    # The unrounded entry is the engineering data converted exactly (reading notes):
    # 44 in = 3.6667 ft, 143 lb/in = 1716 lb/ft, knot (10 in, 1430 lb), (-34.8 in/s, -480 lb).
    ask, _ = scripted(ANSWERS)
    v = run_dialogue(ask, lambda s: None)
    w1, w2 = v.wheels
    assert float(w1.x) == pytest.approx(44 / 12, rel=1e-15)
    assert float(w2.x) == pytest.approx(-40 / 12, rel=1e-15)
    np.testing.assert_allclose(w1.spring.segment_slopes, [1716.0, 1716.0, 50400.0], rtol=1e-15)
    np.testing.assert_allclose(w1.spring.x, [0.0, 10 / 12], rtol=1e-15)
    np.testing.assert_allclose(w1.damper.curve.x, [-34.8 / 12, 0.0, 14.4 / 12], rtol=1e-15)
    np.testing.assert_allclose(w1.damper.curve.y, [-480.0, 0.0, 200.0])
    assert float(w1.weight) == 410 / 4
    assert float(v.tire_diameter) == pytest.approx(32 / 12, rel=1e-15)
    assert float(w1.tire_spring.slope_lo) == 8100.0 and float(w1.tire_damper.slope_lo) == 9.0
    assert w2.spring is w1.spring and w1.damper.two_way


# -- wrong answers are re-asked -----------------------------------------------------------

# (bad answer, the one-line reason it must get) inserted before the right one.
WRONG = {
    1: [("2710", "expected 2 numbers"), ("2710,4l0", "is not a number"),
        ("-2710,410", "must be > 0")],
    2: [("maybe", "answer 1 (yes) or 0 (no)")],
    4: [("2,3,0", "fore of the CG must be 0 to 2"), ("2.5,1,0", "whole numbers")],
    5: [("-44", "must be >= 0")],
    7: [("0", "no previous curve"), ("12", "1 to 9")],
    10: [("-5,-500", "must be more than the previous 0 in"),
         ("10,-1", "must not fall")],
    12: [("-2", "-1 to 9")],
    19: [("675", "expected 2 numbers"), ("0,0.75", "must be > 0")],
}


def test_wrong_answers_are_reasked_with_a_reason():
    answers = []
    for k, right in enumerate(ANSWERS):
        answers += [bad for bad, _ in WRONG.get(k, [])]
        answers.append(right)
    ask, _ = scripted(answers)
    said: list[str] = []
    v = run_dialogue(ask, said.append)
    reasons = [s for s in said if s.startswith("  **")]
    expected = [why for k in sorted(WRONG) for _, why in WRONG[k]]
    assert len(reasons) == len(expected)
    for got, why in zip(reasons, expected, strict=True):
        assert why in got and got.endswith("please answer again") and "\n" not in got
    ask, _ = scripted(ANSWERS)
    assert_same_numbers(v, run_dialogue(ask, lambda s: None))


def test_help_answer_explains_and_asks_again():
    ask, log = scripted(["?", *ANSWERS])
    said: list[str] = []
    run_dialogue(ask, said.append)
    assert said[0].startswith("Up to 60 characters")
    assert log[0].startswith("ENTER VEHICLE IDENTIFICATION") and log[1].startswith("ENTER")


@pytest.mark.parametrize("cut", [0, 5, len(ANSWERS) - 1])
def test_end_of_input_raises_dialogue_ended(cut):
    ask, _ = scripted(ANSWERS[:cut])
    with pytest.raises(DialogueEnded) as e:
        run_dialogue(ask, lambda s: None)
    assert e.value.question.endswith("?") or e.value.question.endswith(":")


def test_cli_end_of_input_exits_cleanly(tmp_path, monkeypatch, capsys):
    out = tmp_path / "part.veh"
    rc, _, err = run_cli(monkeypatch, capsys, ["create", str(out)],
                         "\n".join(TRANSCRIPT[:9]) + "\n")
    assert rc == 1
    assert "input ended at" in err and "no file written" in err and "Traceback" not in err
    assert not out.exists()


def test_cli_refuses_to_overwrite_before_asking(tmp_path, monkeypatch, capsys):
    # Refused at DATA ENTRY, before its first question (TAPE8 may exist to be checked:
    # 4, 8 and 9 read it).
    out = tmp_path / "old.veh"
    out.write_text("keep me\n")
    rc, stdout, err = run_cli(monkeypatch, capsys, ["create", str(out)], "0\n")
    assert rc == 2 and "--force" in err and "ENTER VEHICLE" not in stdout
    assert out.read_text() == "keep me\n"


# -- the other parts: tandem, wheel weights, sprocket, hitch, no damper ------------------


def test_tandem_sprocket_hitch_and_wheel_weights(tmp_path, monkeypatch, capsys):
    # A three-axle tractor: wheel 1 at +100 in, a tandem of wheels 2 and 3 at -60 / -110 in.
    answers = [
        "0",                                     # OPTIONS: DATA ENTRY
        "TEST TRACTOR", "20000,4000", "0", "60000,90,20", "3,1,1",
        "100", "60", "110",                      # rear wheels typed as distances
        "1000", "500", "500",                    # wheel weights, one side (= 4000 / 2)
        "2,800",                                 # tandem: wheels 2-3, 800 slug-ft^2
        "2", "1000", "5,5000", "3000",           # spring 1: 1000 lb/in, stop at 5 in
        "-1",                                    # wheel 1: no damper
        "0",                                     # tires differ per wheel
        "4000,1",
        "0",                                     # spring 2 = previous
        "2", "0", "0,0", "20",                   # damper 2: 20 lb-s/in in jounce only
        "4500,2",
        "0", "0",                                # wheel 3: previous spring and damper
        "4500,2",
        "20", "3", "4,130,6000", "-30,25000,60",  # 3: a bumper or sprocket and a hitch
        "-1",                                    # OPTIONS: STOP
    ]
    out = tmp_path / "tractor.veh"
    rc, _, err = run_cli(monkeypatch, capsys, ["create", "--full-precision", str(out)],
                         "\n".join(answers) + "\n")
    assert rc == 0, err
    text = out.read_text().splitlines()
    # DMPTYP (card 4, after 3 tandem, 3 spring and 3 damper digits): none, then a curve
    # with no rebound force: compression only (1), and wheel 3 reuses it.
    assert text[3][9:12] == "011"
    # --full-precision writes spaced fields (8.3333333 -5.), never run together.
    assert text[2] == " 8.3333333        5. 9.1666667"
    for line in text[6:]:
        assert all(line[k] == " " for k in range(0, len(line), 10)), line
    v = cards.read_vehicle(out)
    x = np.asarray(v.wheel_x)
    # 8 significant digits in the spaced 9 columns.
    np.testing.assert_allclose(x, [100 / 12, -60 / 12, -110 / 12], rtol=1e-7)
    np.testing.assert_allclose([float(w.weight) for w in v.wheels], [1000, 500, 500])
    (t,) = v.tandems
    assert t.front == 1
    assert float(t.pivot_x) == pytest.approx(-85 / 12, rel=1e-7)
    assert float(t.arm) == pytest.approx(25 / 12, rel=1e-7)
    assert float(t.inertia) == 800
    assert v.wheels[0].damper is None
    assert not v.wheels[1].damper.two_way and not v.wheels[2].damper.two_way
    # 20 lb-s/in = 240 lb-s/ft in jounce, nothing in rebound.
    c = v.wheels[2].damper.curve
    assert float(c(1.0)) == pytest.approx(240.0) and float(c(-1.0)) == 0.0
    assert float(v.wheels[0].tire_spring.slope_lo) == 48000.0
    assert float(v.wheels[2].tire_spring.slope_lo) == 54000.0
    s, h = v.sprocket, v.hitch
    assert (float(s.clearance), float(s.x), float(s.rate)) == pytest.approx(
        (4 / 12, 130 / 12, 72000.0), rel=1e-7)
    assert (float(h.x), float(h.rate), float(h.damping)) == pytest.approx(
        (-30 / 12, 300000.0, 720.0), rel=1e-7)
    assert float(v.driver_y) == pytest.approx(20 / 12, rel=1e-7)


def test_classic_round_keeps_a_curve_the_digits_would_move():
    # Slopes 10.0 and 10.2 lb/in: the knot is where the lines meet, and rounding the
    # intercepts to 1 lb would move it by ~0.5 lb / 2.4 lb/ft = 0.2 ft: kept exact.
    spec = _SPEC_TEMPLATE.replace("SPRING", "initial_slope_lb_per_in = 10\n"
                                  "breakpoints_in_lb = [[3.3, 33]]\nfinal_slope_lb_per_in = 10.2")
    v = parse_spec(spec)
    r = classic_round(v)
    assert r.wheels[0].spring is v.wheels[0].spring


# -- the TOML spec ------------------------------------------------------------------------

_SPEC_TEMPLATE = """
name = "T"
sprung_weight_lb = 2000
unsprung_weight_lb = 400
pitch_inertia_slug_ft2 = 500
driver_x_in = 0
rolling_radius_in = 15
[[wheel]]
x_in = 40
tire = {rate_lb_per_in = 600}
damper = "none"
[wheel.spring]
SPRING
[[wheel]]
x_in = -40
spring = "previous"
damper = "none"
tire = "previous"
"""


def _lbf_n():
    return 4.4482216152605  # N per lbf (exact by definition)


def test_si_spec_equals_the_imperial_one():
    # The jeep in SI, converted by hand with 1 in = 25.4 mm and 1 lbf = 4.4482216152605 N.
    n, mm = _lbf_n(), 25.4
    si = f"""
name = "M151A1 1/4 TON TRUCK"
sprung_weight_n = {2710 * n!r}
unsprung_weight_n = {410 * n!r}
pitch_inertia_kg_m2 = {719 * 14.593902937206364 * 0.3048**2!r}
driver_x_mm = {1 * mm!r}
driver_y_m = 0
rolling_radius_m = {16 * 0.0254!r}
[[wheel]]
x_mm = {44 * mm!r}
[wheel.spring]
initial_slope_n_per_mm = {143 * n / mm!r}
breakpoints_mm_n = [[0, 0], [{10 * mm!r}, {1430 * n!r}]]
final_slope_n_per_m = {4200 * n / 0.0254!r}
[wheel.damper]
initial_slope_n_s_per_m = 0
breakpoints_mm_per_s_n = [[{-34.8 * mm!r}, {-480 * n!r}], [0, 0], [{14.4 * mm!r}, {200 * n!r}]]
final_slope_n_s_per_mm = 0
[wheel.tire]
rate_n_per_m = {675 * n / 0.0254!r}
damping_n_s_per_m = {0.75 * n / 0.0254!r}
[[wheel]]
x_m = {-40 * 0.0254!r}
spring = "previous"
damper = "previous"
tire = "previous"
"""
    assert_same_numbers(parse_spec(si), read_spec(DATA / "m151a1.toml"), rel=1e-12)


@pytest.mark.parametrize("edit, key", [
    (("sprung_weight_lb = 2000", "sprung_weigth_lb = 2000"), "sprung_weight"),
    (("sprung_weight_lb = 2000", "sprung_weight_kg = 2000"), "sprung_weight"),
    (("x_in = 40", "x_in = \"forty\""), "wheel[1].x_in"),
    (("x_in = -40", "x_in = 50"), "wheel[2].x"),
    (("rolling_radius_in = 15", "rolling_radius_in = -1"), "rolling_radius_in"),
    (("tire = {rate_lb_per_in = 600}", "tire = {rate_lb_per_in = 600, damp = 1}"),
     "wheel[1].tire.damp"),
    (("spring = \"previous\"", "spring = \"same\""), "wheel[2].spring"),
    (("SPRING", "initial_slope_lb_per_in = 100\nbreakpoints_in_lb = [[5, 500], [4, 600]]\n"
      "final_slope_lb_per_in = 100"), "wheel[1].spring.breakpoints_in_lb"),
    (("SPRING", "initial_slope_lb_per_in = -1\nbreakpoints_in_lb = [[5, 500]]\n"
      "final_slope_lb_per_in = 100"), "wheel[1].spring.initial_slope_lb_per_in"),
    (("SPRING", "slope_lb_per_in = 100\nbreakpoints_lb_in = [[5, 500]]"),
     "wheel[1].spring.breakpoints_lb_in"),
    (("name = \"T\"", "name = \"T\" x"), None),
])
def test_spec_errors_name_the_key(edit, key):
    base = _SPEC_TEMPLATE.replace("SPRING", "slope_lb_per_in = 100")
    text = base.replace(*edit) if edit[0] != "SPRING" else _SPEC_TEMPLATE.replace(*edit)
    with pytest.raises(InputError) as e:
        parse_spec(text, file="t.toml")
    assert e.value.file == "t.toml"
    if key is None:
        assert "valid TOML" in e.value.expected
    else:
        assert e.value.field is not None and e.value.field.startswith(key), e.value
    assert "\n" not in str(e.value)


def test_spec_one_segment_spring():
    v = parse_spec(_SPEC_TEMPLATE.replace("SPRING", "slope_lb_per_in = 100\n"
                                          "force_at_zero_lb = 250"))
    s = v.wheels[0].spring
    assert s.n_segments == 1
    assert float(s(0.5)) == pytest.approx(250 + 1200 * 0.5)
    assert math.isclose(float(v.wheels[0].weight), 100.0)


def test_menu_session_zero_pitch_and_data_check(tmp_path, monkeypatch, capsys):
    # The report's session, then ZERO PITCH (5 in, 4 in) and DATA CHECK 9, then STOP.
    import jax.numpy as jnp

    from ridejax.dynamics import suspension_deflections
    from ridejax.equilibrium import static_equilibrium

    monkeypatch.chdir(tmp_path)
    answers = [*TRANSCRIPT[:-1], "4", "5", "4", "9", "-1"]
    rc, stdout, err = run_cli(monkeypatch, capsys, ["create"], "\n".join(answers) + "\n")
    assert rc == 0, err
    assert "(leveled file)" in stdout and "from the 1978 start" in stdout
    lev = cards.read_vehicle(tmp_path / "VEHLEV.veh")
    assert lev.leveled and (tmp_path / "VEHLEV.veh").read_text().splitlines()[1][59] == "1"
    q, _ = static_equilibrium(lev)
    d, _ = suspension_deflections(q, jnp.zeros_like(q), lev)
    assert abs(float(q[1])) < 1e-9  # level
    np.testing.assert_allclose([float(w.spring.x[-1]) - float(d[i])
                                for i, w in enumerate(lev.wheels)],
                               [5 / 12, 4 / 12], atol=1e-6)
    assert (tmp_path / "VEHLEV_check.png").stat().st_size > 5000
    assert_same_numbers(cards.read_vehicle(tmp_path / "VEHIN.veh"),
                        cards.read_vehicle(REPORT_FILE))


def test_menu_refuses_an_unknown_option_and_stops_on_eof(tmp_path, monkeypatch, capsys):
    ask_said: list[str] = []
    from ridejax.bcret import Asker
    from ridejax.commands.create import _option

    answers = iter(["7", "-1"])
    a = Asker(lambda p: next(answers), ask_said.append)
    assert a.ask("OPTION ? ", _option) == -1
    assert ask_said == ["  ** answer -1 (stop), 0 (data entry), 4 (zero pitch), 8 (data "
                        "check of TAPE8) or 9 (data check of TAPE9); please answer again"]
    # Input that ends at the menu is a STOP: nothing was entered, nothing written.
    rc, stdout, _ = run_cli(monkeypatch, capsys, ["create", str(tmp_path / "V.veh")], "")
    assert rc == 0 and "taken as STOP" in stdout and not (tmp_path / "V.veh").exists()
