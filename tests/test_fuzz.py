"""Fuzzing the readers and the checks: every outcome is a good run or an InputError.

Hypothesis mutates the shipped classic files -- the Appendix I jeep
(``ridejax/data/m151a1.veh``) and the catalog terrains (``terrains/*.ter``) -- the way
transcription goes wrong: truncated files, deleted, duplicated or swapped cards, columns
shifted, digits garbled, NaN / inf / huge numbers in a field, wrong counts.  For every
mutant the property is the issue's: either the reader or the validation raises
:class:`~ridejax.InputError` (naming a field, a card or a file), or the mutant is a valid
input that simulates to finite, sane results.  Any other exception fails the test.
The same property is fuzzed on the other readers: the TOML vehicle spec
(``ridejax/data/m151a1.toml``, :func:`ridejax.bcret.parse_spec`), the analyzer's OTHER
combinations and signal names (:mod:`ridejax.analyze`: a finite signal or an
InputError) and damaged record files (:func:`ridejax.load_record`), byte by byte and
array by array (NaN samples, a zero or text rate, names shorter than the record).  On the
command line (issue 14): numeric options (NaN, inf, negative, absurd sizes: an InputError
naming the option, or finite values reaching the engine, stubbed) and output paths (an
input by any spelling or link, folders, existing and read-only files, long names: refused
before any work, inputs unchanged).  Card-file mutants are read from a file and checked
at the command line's boundary (:mod:`ridejax.commands._shared`), and every InputError
must name that file, whichever check raised it.

Cost control: a mutant that parses and validates is simulated for a short run
(``SHORT_RUN_S`` at ``SPEED_MPH``) with the step :func:`ridejax.validate.choose_time_step`
picks, through one ``eqx.filter_jit(simulate)``: the labels are stripped
(:func:`ridejax.validate.physics_only`) and the roads padded to power-of-two lengths
(padding with the last elevation is exact: the profile is level past its end), so
mutants that keep the file's structure reuse one compiled run.  A terrain mutant is
driven over a window of the profile that starts a few feet before its first mutated
card, so the run crosses the damage.

Case counts: ``FUZZ_CASES`` per test, 3,100 in all; the default suite runs 40 % of
them (``derandomize=True``: the same 1,240 cases on every CI run, no example database),
``HYPOTHESIS_PROFILE=full`` all 3,100.  A longer, random search::

    HYPOTHESIS_PROFILE=long python3 -m pytest tests/test_fuzz.py

runs ten times as many cases (31,000) with fresh random seeds (before the command-line
cases were added, 25,000 took about 6 minutes on this project's shared 2-core machine).
"""

from __future__ import annotations

import math
import os
import shlex
import tempfile
import warnings
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ridejax
from ridejax import validate
from ridejax.analyze import RunRecord, other_signal, parse_other, signal
from ridejax.bcret import parse_spec
from ridejax.cards import (
    parse_terrain,
    parse_vehicle,
    read_terrain,
    read_vehicle,
)
from ridejax.catalog import builtin_vehicle_path
from ridejax.cli import main
from ridejax.commands._shared import check_terrain, check_vehicle
from ridejax.errors import InputError, ModelWarning
from ridejax.integrate import Road, make_road, simulate
from ridejax.terrain import Terrain
from ridejax.units import MPH

REPO = Path(__file__).resolve().parents[1]
VEHICLE_TEXT = builtin_vehicle_path("m151a1").read_text()
TERRAIN_TEXTS = {p.stem: p.read_text() for p in sorted((REPO / "terrains").glob("*.ter"))}
SPEC_TEXT = (REPO / "ridejax" / "data" / "m151a1.toml").read_text()

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
# "ci" (the default suite) runs 40 % of the cases below, 1,240 fixed ones; "full" all
# 3,100; "long" ten times that with fresh seeds.  The cases are fixed (derandomized), so
# CI sees the same 1,240 every run.
SCALE = {"ci": 0.4, "full": 1.0, "long": 10.0, "quick": 0.1}.get(PROFILE, 0.4)
FUZZ_CASES = {"vehicle": 500, "vehicle_digits": 300, "terrain": 500, "terrain_digits": 250,
              "spec": 350, "other": 300, "signal": 150, "record": 150, "record_arrays": 150,
              "options": 300, "outputs": 150}
SHORT_RUN_S = 0.5
SPEED_MPH = 20.0


def fuzz_settings(kind: str):
    return settings(
        max_examples=max(1, int(FUZZ_CASES[kind] * SCALE)),
        derandomize=PROFILE != "long",
        database=None,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                               HealthCheck.filter_too_much],
    )


# -- mutations -------------------------------------------------------------------------

TOKENS = ["NaN", "nan", "inf", "-inf", "+Infinity", "1e308", "-1e308", "1e30", "-1e30",
          "1e-30", "1e400", "0", "0.", "-0.", "-1", "-1.", "9999999999", "1.5", "2", "10",
          "1D3", "1e", "--1", "1.2.3", "***", "", "  ", "0x10", "1_000"]
GARBLE = "0123456789.-+eEdD x*"


@st.composite
def mutated(draw, text: str, *, digits_only: bool = False):
    """``(mutant text, first mutated line index)`` of a card file."""
    lines = text.splitlines()
    touched = []
    for _ in range(draw(st.integers(1, 3))):
        n = len(lines)
        if digits_only:
            op = draw(st.sampled_from(["digit", "digit", "decimal"]))
        else:
            op = draw(st.sampled_from(["truncate", "delete", "duplicate", "swap", "shift",
                                       "garble", "digit", "token", "token", "count", "blank",
                                       "append"]))
        k = draw(st.integers(0, max(n - 1, 0))) if n else 0
        touched.append(k)
        if n == 0:
            lines = [draw(st.text(GARBLE, max_size=20))]
        elif op == "truncate":
            lines = lines[: k + 1]
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
        elif op == "delete":
            del lines[k]
        elif op == "duplicate":
            lines.insert(k, lines[k])
        elif op == "swap" and k + 1 < n:
            lines[k], lines[k + 1] = lines[k + 1], lines[k]
        elif op == "shift":
            c = draw(st.integers(0, len(lines[k])))
            s = draw(st.integers(1, 5))
            if draw(st.booleans()):
                lines[k] = lines[k][:c] + " " * s + lines[k][c:]
            else:
                lines[k] = lines[k][:c] + lines[k][c + s :]
        elif op == "garble" and lines[k]:
            c = draw(st.integers(0, len(lines[k]) - 1))
            lines[k] = lines[k][:c] + draw(st.sampled_from(GARBLE)) + lines[k][c + 1 :]
        elif op == "digit":
            where = [i for i, ch in enumerate(lines[k]) if ch.isdigit()]
            if where:
                c = draw(st.sampled_from(where))
                lines[k] = lines[k][:c] + draw(st.sampled_from("0123456789")) + lines[k][c + 1 :]
        elif op == "decimal":
            # a digit written into a field's fraction: '0.' -> '0.7', '.833' -> '.873'
            spots = [i for i, ch in enumerate(lines[k]) if ch == "."]
            if spots:
                c = draw(st.sampled_from(spots)) + 1
                d = draw(st.sampled_from("0123456789"))
                line = lines[k]
                if c < len(line) and line[c].isdigit():
                    lines[k] = line[:c] + d + line[c + 1 :]
                elif c - 1 - 9 >= 0 and line[c - 10] == " ":
                    lines[k] = line[: c - 10] + line[c - 9 : c] + d + line[c:]
        elif op == "token":
            j = draw(st.integers(0, 6))
            tok = draw(st.sampled_from(TOKENS))
            line = lines[k].ljust(10 * (j + 1))
            lines[k] = line[: 10 * j] + f"{tok:>10}"[-10:] + line[10 * (j + 1) :]
        elif op == "count":
            # the integer fields: terrain NTER (1-5), vehicle card 2 N..NTCG (51-58),
            # card 4 digits, card 5 options (I4)
            c = draw(st.integers(0, max(len(lines[k]) - 1, 0)))
            w = draw(st.sampled_from([1, 2, 4, 5]))
            val = draw(st.sampled_from(["0", "1", "2", "3", "9", "-1", "12", "99", "9999"]))
            line = lines[k].ljust(c + w)
            lines[k] = line[:c] + f"{val:>{w}}"[-w:] + line[c + w :]
        elif op == "blank":
            lines[k] = ""
        elif op == "append":
            lines.append(draw(st.text(GARBLE, max_size=60)))
            touched[-1] = len(lines) - 1
    return "\n".join(lines) + "\n", min(touched)


# -- the short run ---------------------------------------------------------------------

_SIM = eqx.filter_jit(simulate)


def _pad(t: Terrain, n: int) -> Terrain:
    z = np.asarray(t.elevation, float)
    return Terrain(np.concatenate([z, np.full(n - z.size, z[-1])]), t.spacing)


def _bucket(n: int) -> int:
    return 1 << max(7, (n - 1).bit_length())


def short_run(vehicle, terrain: Terrain, *, check=None, file=None):
    """Validate and simulate ``SHORT_RUN_S`` at ``SPEED_MPH``; assert finite and sane."""
    check = check or validate.validate_vehicle(vehicle)
    validate.validate_terrain(terrain, vehicle=vehicle)
    dt = validate.choose_time_step(vehicle, check=check, file=file)
    road = make_road(vehicle, terrain)
    road = Road(_pad(road.wheels, _bucket(road.wheels.n_points)),
                _pad(terrain, _bucket(terrain.n_points)), length=terrain.length)
    n = int(math.ceil(SHORT_RUN_S / dt)) + 1
    traj = _SIM(validate.physics_only(vehicle), road, jnp.asarray(SPEED_MPH * MPH), dt=dt,
                n_steps=n)
    status = validate.check_run(traj)  # raises SimulationError: a validation gap
    assert bool(status.ok)
    for leaf in (traj.q, traj.v, traj.a, traj.driver_accel):
        assert np.all(np.isfinite(np.asarray(leaf)))
    return traj


def _input_error_is_located(e: InputError, file: str | None = None) -> None:
    assert str(e)
    assert e.field or e.card is not None or e.file is not None, str(e)
    if file is not None:  # every error names its file, whichever check raised it
        assert e.file == file and str(e).startswith(file), str(e)


_FUZZ_DIR = Path(tempfile.mkdtemp(prefix="ridejax-fuzz-"))


_ROUND6 = parse_terrain(TERRAIN_TEXTS["ROUND6"], name="ROUND6")


def _vehicle_case(text: str) -> str:
    """The mutant as a file, read and checked at the command line's boundary
    (:mod:`ridejax.commands._shared`): every InputError names the file."""
    path = _FUZZ_DIR / "fuzz.veh"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    file = str(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        try:
            veh = read_vehicle(path)
        except InputError as e:
            _input_error_is_located(e, file)
            return "parse"
        try:
            check = check_vehicle(veh, file)
            short_run(veh, _ROUND6, check=check, file=file)
        except InputError as e:
            _input_error_is_located(e, file)
            return "invalid"
    return "ran"


def _window(terrain: Terrain, line: int) -> Terrain:
    """The stretch of ``terrain`` a short run should cross: from 4 ft before ``line``."""
    dx = float(terrain.spacing)
    n = terrain.n_points
    first = max(0, (line - 1) * 6)  # card 2 holds points 1-6
    back = int(4.0 / dx)
    i0 = min(max(0, first - back), n - 2)
    span = max(2, min(int(16.0 / dx) + 2, 512))
    z = np.asarray(terrain.elevation)[i0 : i0 + span]
    return Terrain(z, dx)


_JEEP = parse_vehicle(VEHICLE_TEXT)
_JEEP_CHECK = None


def _terrain_case(text: str, line: int) -> str:
    global _JEEP_CHECK
    path = _FUZZ_DIR / "fuzz.ter"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    file = str(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        try:
            ter = read_terrain(path)
        except InputError as e:
            _input_error_is_located(e, file)
            return "parse"
        try:
            check_terrain(ter, file, _JEEP)
        except InputError as e:
            _input_error_is_located(e, file)
            return "invalid"
        _JEEP_CHECK = _JEEP_CHECK or validate.validate_vehicle(_JEEP)
        short_run(_JEEP, _window(ter, line), check=_JEEP_CHECK)
    return "ran"


# -- the properties --------------------------------------------------------------------

OUTCOMES: dict[str, dict[str, int]] = {}


def _count(kind: str, outcome: str) -> None:
    OUTCOMES.setdefault(kind, {}).setdefault(outcome, 0)
    OUTCOMES[kind][outcome] += 1


@fuzz_settings("vehicle")
@given(mutated(VEHICLE_TEXT))
def test_fuzz_vehicle_file(case):
    text, _ = case
    _count("vehicle", _vehicle_case(text))


@fuzz_settings("vehicle_digits")
@given(mutated(VEHICLE_TEXT, digits_only=True))
def test_fuzz_vehicle_digits(case):
    # Digit-for-digit garbles keep the file's structure: most parse, so this is the
    # property's physics half (validation must stop whatever cannot run).
    text, _ = case
    _count("vehicle_digits", _vehicle_case(text))


@fuzz_settings("terrain")
@given(st.sampled_from(sorted(TERRAIN_TEXTS)).flatmap(lambda k: mutated(TERRAIN_TEXTS[k])))
def test_fuzz_terrain_file(case):
    text, line = case
    _count("terrain", _terrain_case(text, line))


@fuzz_settings("terrain_digits")
@given(st.sampled_from(sorted(TERRAIN_TEXTS)).flatmap(
    lambda k: mutated(TERRAIN_TEXTS[k], digits_only=True)))
def test_fuzz_terrain_digits(case):
    text, line = case
    _count("terrain_digits", _terrain_case(text, line))


# -- the TOML spec and the analyzer's signals (issue 6) ---------------------------------

SPEC_TOKENS = ["nan", "inf", "-inf", "1e308", "-1e308", "1e30", "0", "-0.0", "-1", "1.5",
               '"x"', "true", "[]", "[[0, 0]]", "[[0, 0], [0, 1]]", "[[10, 0], [0, 1]]",
               "{}", "9" * 30, "0x10", "1_000", "[[0, 1e308], [1, -1e308]]"]
SPEC_KEYS = ["_lb", "_in", "_ft", "_mm", "_n", "_lb_per_in", "_kg_m2", "_furlong", ""]


@st.composite
def mutated_spec(draw):
    """The shipped TOML spec with values, keys and lines damaged."""
    lines = SPEC_TEXT.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        if not lines:
            break
        k = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["value", "value", "unit", "delete", "duplicate",
                                   "digit", "truncate", "garble"]))
        line = lines[k]
        if op == "value" and "=" in line:
            key = line.split("=", 1)[0]
            lines[k] = f"{key}= {draw(st.sampled_from(SPEC_TOKENS))}"
        elif op == "unit" and "=" in line and "_" in line.split("=", 1)[0]:
            key, rest = line.split("=", 1)
            stem = key.strip().rsplit("_", 1)[0]
            lines[k] = f"{stem}{draw(st.sampled_from(SPEC_KEYS))} ={rest}"
        elif op == "delete":
            del lines[k]
        elif op == "duplicate":
            lines.insert(k, line)
        elif op == "digit":
            where = [i for i, ch in enumerate(line) if ch.isdigit()]
            if where:
                c = draw(st.sampled_from(where))
                lines[k] = line[:c] + draw(st.sampled_from("0123456789")) + line[c + 1 :]
        elif op == "truncate":
            lines = lines[: k + 1]
            lines[k] = line[: draw(st.integers(0, len(line)))]
        elif op == "garble" and line:
            c = draw(st.integers(0, len(line) - 1))
            lines[k] = line[:c] + draw(st.sampled_from('[]{}=".,#0123456789-')) + line[c + 1 :]
    return "\n".join(lines) + "\n"


@fuzz_settings("spec")
@given(mutated_spec())
def test_fuzz_toml_spec(text):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        try:
            veh = parse_spec(text, file="fuzz.toml")
        except InputError as e:
            _input_error_is_located(e)
            _count("spec", "parse")
            return
        try:
            short_run(veh, _ROUND6)
        except InputError as e:
            _input_error_is_located(e)
            _count("spec", "invalid")
            return
    _count("spec", "ran")


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    res = ridejax.ride(_JEEP, _ROUND6, SPEED_MPH)
    return RunRecord.load(ridejax.save_record(res, tmp_path_factory.mktemp("fuzz") / "r.npz"))


_OTHER_PIECES = ["item", "ITEM", "#", "item ", "*", "+", "-", " ", "12", "1", "3", "0",
                 "9", "14", "15", "99", "1e3", "1e308", "1e400", ".5", "-.5", "e", "E",
                 "nan", "inf", "(", ")", "/", "**", "x", "item-1", "\t", "\u00b2"]


_SCALES = st.one_of(st.sampled_from(["", "12*", "1e308*", "1e-300*", "0*", "2.5*", ".5 * "]),
                    st.floats(0, 1e300, allow_nan=False).map(lambda v: f"{v!r}*"))


@st.composite
def other_text(draw):
    """Near-valid OTHER combinations (terms with odd scales and item numbers) or junk."""
    if draw(st.booleans()):
        return "".join(draw(st.lists(st.sampled_from(_OTHER_PIECES), max_size=12)))
    parts = []
    for j in range(draw(st.integers(1, 4))):
        sign = draw(st.sampled_from(["+", "-", " + ", " - "])) if j else draw(
            st.sampled_from(["", "-", "+"]))
        item = draw(st.sampled_from(["item", "#", "ITEM "]))
        parts.append(f"{sign}{draw(_SCALES)}{item}{draw(st.integers(-1, 20))}")
    return "".join(parts)


@fuzz_settings("other")
@given(other_text(),
       st.sampled_from(["DRIVER ACCEL", "", "  ", "X"]), st.sampled_from(["ft/s^2", "in", ""]))
def test_fuzz_other_expression(record, text, label, units):
    """OTHER: any text either parses to (item, finite scale) terms or is an InputError;
    parsed terms give a finite signal of the record's length or an InputError."""
    try:
        terms = parse_other(text)
    except InputError as e:
        assert e.field == "OTHER", str(e)
        _count("other", "parse")
        return
    assert 1 <= len(terms) <= 3
    assert all(isinstance(k, int) and math.isfinite(c) for k, c in terms)
    try:
        sig = other_signal(record, terms, label, units)
    except InputError as e:
        assert e.field in ("OTHER", "OTHER label"), str(e)
        _count("other", "invalid")
        return
    assert sig.values.shape == (record.record.shape[0],)
    assert np.all(np.isfinite(sig.values)), (text, terms)
    _count("other", "ran")


_SIGNAL_WORDS = ["cg", "wheel", "point", "driver", "item", "pitch", "vertical",
                 "acceleration", "accel", "velocity", "vel", "displacement", "disp",
                 "position", "pos", "profile", "under", "spring", "damper", "tire",
                 "deflection", "in inches", "(in)", "1", "2", "3", "0", "-1", "99",
                 "44,0", "1e9,0", ",", "x=", "y=", "nan,0", "shock", "to chassis"]


_MOTIONS = st.sampled_from(["acceleration", "accel", "velocity", "vel", "displacement",
                            "disp", "position", "pos", ""])
_NUM = st.one_of(st.integers(-200, 200).map(str),
                 st.floats(-1e300, 1e300, allow_nan=False).map(lambda v: f"{v:.6g}"))


@st.composite
def signal_name(draw):
    """Signal names from the templates with odd numbers, or word salad."""
    kind = draw(st.integers(0, 5))
    if kind == 0:
        return " ".join(draw(st.lists(st.sampled_from(_SIGNAL_WORDS), min_size=1, max_size=6)))
    tail = draw(st.sampled_from(["", " in inches", " (in)"]))
    if kind == 1:
        what = draw(st.sampled_from(["vertical {m}", "{m}", "profile", "spring deflection",
                                     "damper velocity", "tire deflection"]))
        return f"wheel {draw(st.integers(-1, 4))} {what.format(m=draw(_MOTIONS))}{tail}"
    if kind == 2:
        return f"point {draw(_NUM)},{draw(_NUM)} vertical {draw(_MOTIONS)}{tail}"
    if kind == 3:
        return f"item {draw(st.integers(-1, 20))}{tail}"
    if kind == 4:
        return f"cg {draw(st.sampled_from(['vertical ', 'pitch ', '']))}{draw(_MOTIONS)}{tail}"
    return f"driver vertical {draw(_MOTIONS)}{tail}"


@fuzz_settings("signal")
@given(signal_name())
def test_fuzz_signal_names(record, name):
    try:
        sig = signal(record, name)
    except InputError as e:
        assert e.field == "signal", str(e)
        _count("signal", "parse")
        return
    assert sig.values.shape == (record.record.shape[0],)
    assert np.all(np.isfinite(sig.values)), name
    _count("signal", "ran")


@fuzz_settings("record")
@given(st.data())
def test_fuzz_record_file(record, tmp_path_factory, data):
    """A damaged record file (truncated, bytes flipped or inserted) loads or is an
    InputError, through both readers (``ridejax.load_record``, ``RunRecord.load``)."""
    blob = bytearray(Path(record.path).read_bytes())
    for _ in range(data.draw(st.integers(0, 3))):  # 0: the intact file (must load)
        op = data.draw(st.sampled_from(["truncate", "flip", "insert"]))
        k = data.draw(st.integers(0, len(blob) - 1))
        if op == "truncate":
            del blob[k:]
        elif op == "flip":
            blob[k] ^= data.draw(st.integers(1, 255))
        else:
            blob[k:k] = data.draw(st.binary(min_size=1, max_size=8))
        if not blob:
            break
    path = tmp_path_factory.mktemp("rec") / "damaged.npz"
    path.write_bytes(bytes(blob))
    try:
        ridejax.load_record(path)
        RunRecord.load(path)
    except InputError as e:
        assert e.file == str(path), str(e)
        _count("record", "parse")
        return
    _count("record", "ran")


# -- record files by value, command-line options, output paths (issue 14) ----------------


_RECORD_DAMAGE = ["nan", "inf", "zero", "negative", "text", "short", "empty", "2d", "drop",
                  "huge"]


@fuzz_settings("record_arrays")
@given(st.data())
def test_fuzz_record_arrays(record, tmp_path_factory, data):
    """A record whose arrays are damaged (NaN or inf samples, a zero, negative or text
    rate, names shorter than the record, a missing key ...) is an InputError naming the
    file and the array, or it loads and every statistic is finite."""
    import numpy as _np

    arrays = dict(record.data)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(arrays)))
        how = data.draw(st.sampled_from(_RECORD_DAMAGE))
        a = _np.asarray(arrays[key])
        if how == "drop":
            arrays.pop(key)
            continue
        if how == "text":
            arrays[key] = _np.array("fast")
        elif how == "short":
            arrays[key] = a.reshape(-1)[: max(0, a.size // 2)]
        elif how == "empty":
            arrays[key] = _np.zeros((0,))
        elif how == "2d":
            arrays[key] = _np.zeros((2, 2))
        elif a.dtype.kind == "f" and a.size:
            b = a.copy().reshape(-1)
            k = data.draw(st.integers(0, b.size - 1))
            b[k] = {"nan": _np.nan, "inf": _np.inf, "zero": 0.0, "negative": -abs(b[k]) - 1,
                    "huge": 1e300}[how]
            arrays[key] = b.reshape(a.shape)
    path = tmp_path_factory.mktemp("rec") / "arrays.npz"
    _np.savez(path, **arrays)
    try:
        rec = RunRecord.load(path)
        sig = signal(rec, "item 1")
    except InputError as e:
        assert e.file == str(path) and str(e).startswith(str(path)), str(e)
        _count("record_arrays", "parse")
        return
    from ridejax.analyze import statistics

    assert all(math.isfinite(v) for v in statistics(sig).values())
    assert rec.dt > 0 and math.isfinite(rec.dt)
    _count("record_arrays", "ran")


class _Ran(Exception):
    """The engine was reached: the options passed every check."""


def _engine_stub(*args, **kwargs):
    for v in list(args) + list(kwargs.values()):
        if isinstance(v, float):
            assert math.isfinite(v), (args, kwargs)
    raise _Ran


_OPTION_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "1e-300", "1e6", "1e-9", "x", "",
                  "5", "12.5", "1_0", "1e400", "0x10", "3:1:2", "1:1e-9:2", "5:nan:9",
                  "1,nan", "2:1:40", "5,1e6"]
_COMMANDS = {
    "ride": (["ride", "m151a1", "BUMPS3"], ["--speed", "--dt"]),
    "surface": (["surface", "m151a1", "--terrain", "ROUND6", "--obstacle-heights", "6"],
                ["--speeds", "--power-limit", "--limit-g", "--xtol", "--memory-mb",
                 "--chunk-size", "--dt", "--obstacle-speeds", "--obstacle-heights"]),
    "obstacle": (["obstacle", "m151a1"], ["--height", "--speeds", "--initial", "--delta",
                                          "--final", "--limit-g", "--dt"]),
    "sensitivity": (["sensitivity", "m151a1", "BUMPS3"], ["--speed", "--temperature"]),
    "tune": (["tune", "m151a1", "--terrain", "BUMPS3", "--out", "T.veh"],
             ["--speeds", "--steps", "--learning-rate"]),
    "level": (["level", "m151a1", "-o", "L.veh"], ["--travel"]),
}


@fuzz_settings("options")
@given(st.sampled_from(sorted(_COMMANDS)).flatmap(lambda c: st.tuples(
    st.just(c),
    st.lists(st.tuples(st.sampled_from(_COMMANDS[c][1]), st.sampled_from(_OPTION_VALUES)),
             min_size=1, max_size=3))))
def test_fuzz_command_line_options(tmp_path_factory, case):
    """Numeric options: every value is an InputError naming the option (exit 2), or it
    reaches the engine (stubbed here) as finite numbers.  Never a traceback."""
    import ridejax.run as run_mod
    import ridejax.speed_limit as sl
    import ridejax.tune as tune_mod

    name, options = case
    argv = list(_COMMANDS[name][0])
    for opt, val in options:
        argv += [f"{opt}={val}"]
    saved = {(m, f): getattr(m, f) for m, f in [(run_mod, "ride"), (sl, "speed_limit_surface"),
                                                 (sl, "obstacle_surface"), (sl, "bwheels"),
                                                 (tune_mod, "tune"), (tune_mod, "sensitivities")]}
    import ridejax.leveling as lev

    saved[(lev, "level_vehicle")] = lev.level_vehicle
    cwd = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("opt"))
    try:
        for (m, f) in saved:
            setattr(m, f, _engine_stub)
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except _Ran:
                _count("options", "ran")
                return
            except SystemExit as e:  # argparse: not a number where one is typed
                rc = e.code
        text = err.getvalue()
        assert rc == 2, (shlex.join(argv), rc, text)
        assert "error:" in text and "Traceback" not in text, text
        if "usage:" not in text:
            assert any(f"field {opt}" in text for opt, _ in options) or "field " in text, text
        _count("options", "parse")
    finally:
        os.chdir(cwd)
        for (m, f), v in saved.items():
            setattr(m, f, v)


_PATHS = ["input", "link", "hardlink", "dotslash", "dotdot", "folder", "missing-folder",
          "existing", "long", "read-only", "new", "second-output"]


@fuzz_settings("outputs")
@given(st.sampled_from(["ride", "surface", "analyze", "obstacle", "check", "tune", "level",
                        "create"]),
       st.sampled_from(_PATHS), st.booleans())
def test_fuzz_output_paths(tmp_path_factory, command, kind, force):
    """Output paths: an input (directly, by a symbolic or hard link, by another spelling),
    a folder, a missing folder, an existing or read-only file, a name too long, two
    outputs that are one file.  Each is refused (exit 2, naming the option) before any
    work, leaving every input byte for byte, or (a new file, an existing one with
    --force) accepted."""
    import ridejax.analyze as an
    import ridejax.catalog as catalog_mod

    d = tmp_path_factory.mktemp("out")
    veh, ter, rec, spec = d / "v.veh", d / "t.ter", d / "r.npz", d / "s.toml"
    veh.write_text(VEHICLE_TEXT)
    ter.write_text(TERRAIN_TEXTS["BUMPS3"])
    rec.write_bytes(b"record")
    spec.write_text(SPEC_TEXT)
    (d / "dir").mkdir()
    (d / "old.out").write_text("old")
    (d / "ro.out").write_text("ro")
    (d / "ro.out").chmod(0o444)
    inp = {"ride": veh, "surface": ter, "analyze": rec, "obstacle": veh, "check": veh,
           "tune": ter, "level": veh, "create": spec}[command]
    os.symlink(inp, d / "link")
    os.link(inp, d / "hard")
    out = {"input": str(inp), "link": str(d / "link"), "hardlink": str(d / "hard"),
           "dotslash": f"{d}/./{inp.name}", "dotdot": f"{d}/dir/../{inp.name}",
           "folder": str(d / "dir"), "missing-folder": str(d / "no" / "x.out"),
           "existing": str(d / "old.out"), "long": str(d / ("a" * 300)),
           "read-only": str(d / "ro.out"), "new": str(d / "new.out"),
           "second-output": str(d / "new.out")}[kind]
    argv = {"ride": ["ride", str(veh), str(ter), "--out", out],
            "surface": ["surface", str(veh), "--terrain", str(d), "--out", out],
            "analyze": ["analyze", str(rec), "--signal", "item 1", "--csv", out],
            "obstacle": ["obstacle", str(veh), "--final", "0", "--out", out],
            "check": ["check", str(veh), "--plot", out],
            "tune": ["tune", str(veh), "--terrain", str(ter), "--out", out],
            "level": ["level", str(veh), "--travel", "5", "-o", out],
            "create": ["create", "--from", str(spec), out]}[command]
    if kind == "second-output":
        argv += {"ride": [], "surface": ["--plot", out], "analyze": ["--plot", out]}.get(
            command, [])
    if force:
        argv.append("--force")
    before = {p: p.read_bytes() for p in (veh, ter, rec, spec)}

    def no_work(*a, **k):
        raise _Ran

    saved = (catalog_mod.load_vehicle, catalog_mod.load_terrain, an.RunRecord.load,
             ridejax.bcret.read_spec)
    catalog_mod.load_vehicle = catalog_mod.load_terrain = no_work
    an.RunRecord.load = no_work
    ridejax.bcret.read_spec = no_work
    import contextlib
    import io

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except _Ran:
                rc = None
    finally:
        (catalog_mod.load_vehicle, catalog_mod.load_terrain, an.RunRecord.load,
         ridejax.bcret.read_spec) = saved
        (d / "ro.out").chmod(0o644)
    assert {p: p.read_bytes() for p in before} == before
    accepted = kind == "new" or (kind == "existing" and force) or (
        kind == "second-output" and command not in ("surface", "analyze"))
    if accepted:
        assert rc is None, (shlex.join(argv), err.getvalue())
        _count("outputs", "ran")
    else:
        assert rc == 2, (shlex.join(argv), rc, err.getvalue())
        assert "error:" in err.getvalue() and "Traceback" not in err.getvalue()
        _count("outputs", "parse")


def test_fuzz_case_count():
    """The issue's floor: at least 2,000 fuzz cases in all; and the counts the README
    quotes (default suite, ``full``, ``long``) are the ones the profiles run."""
    assert sum(FUZZ_CASES.values()) >= 2000
    readme = (REPO / "README.md").read_text()
    profiles = {"ci": 0.4, "full": 1.0, "long": 10.0}
    counts = {k: sum(max(1, int(n * f)) for n in FUZZ_CASES.values()) for k, f in profiles.items()}
    for words in (f"{counts['ci']:,} fixed cases in the default suite",
                  f"all {counts['full']:,} with", f"({counts['long']:,} cases"):
        assert words in " ".join(readme.split()), words


def test_fuzz_exercised_both_outcomes():
    """Each fuzz test produced both rejected and simulated mutants (it tested something).

    Runs after the fuzz tests in file order; skipped when they were deselected.
    """
    if not OUTCOMES:
        pytest.skip("the fuzz tests did not run in this session")
    for kind, counts in OUTCOMES.items():
        assert counts.get("ran", 0) > 0, (kind, counts)
        assert counts.get("parse", 0) + counts.get("invalid", 0) > 0, (kind, counts)


@pytest.fixture(autouse=True, scope="module")
def _report_outcomes():
    yield
    if OUTCOMES:
        print("\nfuzz outcomes:", {k: dict(v) for k, v in OUTCOMES.items()})


def test_unmutated_files_run():
    """The shipped files themselves pass and run (the fuzzers' baseline)."""
    assert _vehicle_case(VEHICLE_TEXT) == "ran"
    for name, text in TERRAIN_TEXTS.items():
        assert _terrain_case(text, 1) == "ran", name


def test_padding_is_exact():
    """The power-of-two padding used for cost control does not change a run."""
    veh = validate.physics_only(_JEEP)
    ter = _ROUND6
    road = make_road(veh, ter)
    a = simulate(veh, road, 20 * MPH, n_steps=400)
    padded = Road(_pad(road.wheels, _bucket(road.wheels.n_points)),
                  _pad(ter, _bucket(ter.n_points)), length=ter.length)
    b = simulate(veh, padded, 20 * MPH, n_steps=400)
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    np.testing.assert_array_equal(np.asarray(a.driver_accel), np.asarray(b.driver_accel))

