"""BCRET: vehicle data in engineering units, from a dialogue or a TOML spec file.

TR 12413's BCRET asked the engineer for the vehicle "in the form the engineer would most
likely have received them": weights in lb, the pitch inertia in slug-ft^2, positions in
inches, spring and damper curves as an initial slope, breakpoints and a final slope in
lb/in and lb-s/in, tire rates, the rolling radius.  This module is that data entry:

* :func:`run_dialogue` asks the Appendix I questions through an *input function* (like
  :func:`input`: shows a prompt, returns the answer, raises :class:`EOFError` at the end)
  and an *output function* (one line of text), so a test can script it and the CLI can
  run it on a terminal.  Every answer is checked at once; a typo or an out-of-range
  value is answered with a one-line reason and the question is asked again (with
  ``strict``, for answers piped from a file, the first refused answer raises
  :class:`AnswerRefused` instead: a re-asked question would shift every later answer
  onto the wrong question).  Input that ends early raises :class:`DialogueEnded`,
  never a traceback.  With ``validate``, the finished vehicle goes through the physical
  validation before it is returned; a refusal names the question to correct.
* :func:`read_spec` reads the same data from a TOML file whose keys carry their units
  (``sprung_weight_lb = 2710``, ``x_in = 44``); every error names the TOML key.
* :func:`classic_round` rounds what BCRET converted (inches to feet, lb/in to lb/ft,
  breakpoints to card slopes and intercepts) to the digits BCRET printed in its file
  (Appendix I), so the Appendix I transcript writes the report's own numbers.

Both routes end in the same :func:`assemble`, in model units (lb, ft, s; curves in
breakpoint form), so they cannot disagree.

Choices where the report is silent (ours):

* Wheel positions are asked as distances from the CG; wheels ``1..NCG`` are ahead of
  it, the others behind (a rear wheel may also be typed negative).
* A curve of one segment is a straight line: a spring asks its slope and its force at
  zero deflection, a damper only its slope (zero force at rest).
* The damper type is carried by the damping curve itself, as in the report's session
  (which asks no damper-type question): -1 segments is no damper (DMPTYP 0); a curve
  whose force is zero at every rebound rate (initial slope 0 and no force at any
  breakpoint <= 0 in/s) is compression only (DMPTYP 1); any other is two-way (DMPTYP
  2).  The model's one-way damper gives exactly that curve's force, so the choice only
  labels the card.
* The fifth-wheel hitch (card 13) is asked only when the last question calls for it:
  "IS A BUMPER OR SPROCKET TO BE INCLUDED" takes 0 (neither, the report's answer), 1
  (bumper or sprocket), 2 (fifth-wheel hitch) or 3 (both).
* Tandem (walking-beam) pairs are given by their front wheel and the beam's pitch
  inertia; the pivot is midway between the two wheels and the arm half their spacing
  (the model's beam has one arm for both wheels).
* Tires are linear (one spring and one damper segment), as in 1978 ("the only feature
  not available from BCRET is ... non-linear tire characteristics").
* Curves must not fall: slopes >= 0 and breakpoint forces that do not decrease.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .curves import PiecewiseLinear, from_card
from .errors import InputError
from .units import INCH, KILOGRAM, LB_PER_IN, LB_S_PER_IN, METRE, NEWTON
from .vehicle import CardOptions, Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

__all__ = [
    "AnswerRefused",
    "DataRefused",
    "DialogueEnded",
    "CurveData",
    "WheelData",
    "assemble",
    "run_dialogue",
    "read_spec",
    "parse_spec",
    "classic_round",
]

InputFn = Callable[[str], str]
OutputFn = Callable[[str], None]

_MAX_SEGMENTS = 9  # one digit per curve on card 4
_MAX_WHEELS = 99  # I2 on card 2
_MAX_NAME = 60  # card 1, 6A10


class DialogueEnded(Exception):
    """The answers ran out (end of input) before the vehicle was complete.

    Attributes:
        question: the question that was being asked.
    """

    def __init__(self, question: str):
        self.question = question
        super().__init__(f"input ended at the question {question!r}")


class AnswerRefused(Exception):
    """An answer refused when answers are not re-asked (``strict``: piped input).

    Attributes:
        question: the question it answered (prompt text).
        answer: the answer as typed.
        reason: why it was refused (one line).
        number: its position in the input, 1-based (the line of an answer file).
    """

    def __init__(self, question: str, answer: str, reason: str, number: int):
        self.question, self.answer, self.reason, self.number = question, answer, reason, number
        super().__init__(f"answer {number} {answer!r} to {question!r} refused: {reason}")


class Reject(ValueError):
    """An answer that cannot be used; the message is the one-line reason."""


# -- the data, in model units --------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CurveData:
    """A curve in breakpoint form, model units (lb and ft, or lb and ft/s).

    ``knots`` are ``(x, force)`` pairs; with no knots the curve is the line of slope
    ``initial_slope`` through ``(0, force_at_zero)``.
    """

    initial_slope: float
    knots: tuple[tuple[float, float], ...] = ()
    final_slope: float = 0.0
    force_at_zero: float = 0.0

    def curve(self) -> PiecewiseLinear:
        if not self.knots:
            return PiecewiseLinear([0.0], [self.force_at_zero], self.initial_slope)
        xs, ys = zip(*self.knots, strict=True)
        return PiecewiseLinear(list(xs), list(ys), self.initial_slope, self.final_slope)


@dataclasses.dataclass(frozen=True)
class WheelData:
    """One wheel station, model units.

    ``spring`` / ``damper`` / tire rates of ``None`` mean "the previous wheel's"
    (BCRET's "0 FOR PREVIOUS CURVE"); ``damper = "none"`` is an undamped wheel.
    """

    x: float  # ft, + forward of the CG
    spring: CurveData | None
    damper: CurveData | str | None
    one_way: bool = False
    tire_rate: float | None = None  # lb/ft
    tire_damping: float | None = None  # lb-s/ft
    weight: float | None = None  # lb, one side; None = WU split evenly


def assemble(
    *,
    name: str,
    sprung_weight: float,
    unsprung_weight: float,
    pitch_inertia: float,
    driver_x: float,
    driver_y: float,
    wheels: Sequence[WheelData],
    tandems: Sequence[tuple[int, float]] = (),
    rolling_radius: float,
    sprocket: tuple[float, float, float] | None = None,
    hitch: tuple[float, float, float] | None = None,
) -> Vehicle:
    """Build the :class:`~ridejax.vehicle.Vehicle` from checked data in model units.

    Args:
        name: identification (card 1).
        sprung_weight, unsprung_weight: whole-vehicle weights, lb.
        pitch_inertia: whole-vehicle sprung pitch inertia, slug-ft^2.
        driver_x, driver_y: driver's station from the CG, ft (forward, up).
        wheels: the wheels of one side, front to rear.
        tandems: ``(front wheel index 0-based, beam pitch inertia slug-ft^2)``; the
            pivot is midway between the pair, the arm half their spacing.
        rolling_radius: ft; the bridging diameter is twice it (0 = no bridging).
        sprocket: ``(clearance ft, x ft, rate lb/ft)`` or None.
        hitch: ``(x ft, rate lb/ft, damping lb-s/ft)`` or None.
    """
    n = len(wheels)
    if any(w.weight is None for w in wheels):
        weights = [unsprung_weight / (2.0 * n)] * n
        even = True
    else:
        weights = [float(w.weight) for w in wheels]
        even = False
    built = []
    last = {"spring": None, "damper": None, "tire": None}
    shared = {"spring": [], "damper": [], "tire_spring": [], "tire_damper": []}
    for i, w in enumerate(wheels):
        if w.spring is None:
            spring = last["spring"]
            shared["spring"].append(True)
        else:
            spring = last["spring"] = w.spring.curve()
            shared["spring"].append(False)
        if w.damper == "none":
            damper = None
        elif w.damper is None:
            damper = last["damper"]
        else:
            damper = last["damper"] = Damper(w.damper.curve(), two_way=not w.one_way)
        # BCRET wrote every damped wheel's curve out (Appendix I: NODSEG 4 4, DAMOPT 2).
        shared["damper"].append(False)
        if w.tire_rate is None:
            tk, tc = last["tire"]
            shared["tire_spring"].append(True)
            shared["tire_damper"].append(True)
        else:
            tk = from_card([w.tire_rate], [0.0], [100.0])
            tc = from_card([w.tire_damping], [0.0], [100.0])
            last["tire"] = (tk, tc)
            shared["tire_spring"].append(False)
            shared["tire_damper"].append(False)
        built.append(Wheel(jnp.asarray(w.x), jnp.asarray(weights[i]), spring, damper, tk, tc))
    tnd = []
    for front, inertia in tandems:
        xf, xr = wheels[front].x, wheels[front + 1].x
        tnd.append(Tandem(front=front, inertia=jnp.asarray(inertia),
                          arm=jnp.asarray((xf - xr) / 2.0), pivot_x=jnp.asarray((xf + xr) / 2.0)))
    options = CardOptions(shared=tuple((k, tuple(v)) for k, v in shared.items()),
                          even_split=even)
    return Vehicle(
        name=name,
        sprung_weight=jnp.asarray(sprung_weight),
        pitch_inertia=jnp.asarray(pitch_inertia),
        driver_x=jnp.asarray(driver_x),
        driver_y=jnp.asarray(driver_y),
        wheels=tuple(built),
        tandems=tuple(tnd),
        sprocket=None if sprocket is None else Sprocket(*(jnp.asarray(v) for v in sprocket)),
        hitch=None if hitch is None else Hitch(*(jnp.asarray(v) for v in hitch)),
        tire_diameter=jnp.asarray(2.0 * rolling_radius),
        options=options,
    )


# -- checks shared by the dialogue and the spec reader ----------------------------------


def _check_name(name: str) -> str | None:
    if not name.strip():
        return "the identification must not be blank"
    if len(name.strip()) > _MAX_NAME:
        return f"at most {_MAX_NAME} characters (card 1), this has {len(name.strip())}"
    if not name.isascii():
        return "plain ASCII characters only (the card file is ASCII)"
    return None


def _check_wheel_x(xs: Sequence[float], ncg: int) -> str | None:
    """Wheels 1..NCG ahead of (or at) the CG, the rest behind, strictly front to rear."""
    for i, x in enumerate(xs):
        if i < ncg and x < 0:
            return f"wheel {i + 1} is ahead of the CG (NCG = {ncg}): its x must be >= 0"
        if i >= ncg and x > 0:
            return f"wheel {i + 1} is behind the CG (NCG = {ncg}): its x must be <= 0"
        if i > 0 and not x < xs[i - 1]:
            return f"wheels go front to rear: wheel {i + 1} must be behind wheel {i}"
    return None


def _check_knot(prev: tuple[float, float] | None, knot: tuple[float, float],
                xunit: str, funit: str) -> str | None:
    if prev is None:
        return None
    if not knot[0] > prev[0]:
        return (f"breakpoints go left to right: {knot[0]:g} {xunit} must be more than the "
                f"previous {prev[0]:g} {xunit}")
    if knot[1] < prev[1]:
        return (f"the curve must not fall: {knot[1]:g} {funit} is less than the previous "
                f"breakpoint's {prev[1]:g} {funit}")
    return None


def _check_tandems(tandems: Sequence[tuple[int, float]], n: int) -> str | None:
    used = -2
    for k, (front, inertia) in enumerate(tandems):
        if not 0 <= front < n - 1:
            return f"tandem {k + 1}: the front wheel must be 1 to {n - 1}"
        if front <= used + 1:
            return (f"tandem {k + 1}: tandems go front to rear and share no wheel (its front "
                    f"wheel must be after wheel {used + 2})")
        if not inertia > 0:
            return f"tandem {k + 1}: the beam pitch inertia must be > 0"
        used = front
    return None


# -- the dialogue -----------------------------------------------------------------------


_NUM = re.compile(r"[,\s]+")


def _numbers(text: str, count: int, what: str) -> list[float]:
    parts = [p for p in _NUM.split(text.strip()) if p]
    if len(parts) != count:
        got = "nothing" if not parts else f"{len(parts)}"
        raise Reject(f"expected {count} number{'s' if count > 1 else ''} ({what}), got {got}")
    out = []
    for p in parts:
        try:
            v = float(p.replace("D", "E").replace("d", "e"))
        except ValueError:
            raise Reject(f"{p!r} is not a number ({what})") from None
        if not math.isfinite(v):
            raise Reject(f"{p!r} is not a finite number ({what})")
        out.append(v)
    return out


def _integers(text: str, count: int, what: str) -> list[int]:
    vals = _numbers(text, count, what)
    if any(v != int(v) for v in vals):
        raise Reject(f"whole numbers please ({what})")
    return [int(v) for v in vals]


def _yes(text: str) -> bool:
    t = text.strip().lower()
    if t in ("1", "y", "yes"):
        return True
    if t in ("0", "n", "no", "2"):
        return False
    raise Reject("answer 1 (yes) or 0 (no)")


class Asker:
    """Ask until an answer parses and passes its check.

    ``strict``: the first refused answer raises :class:`AnswerRefused` (piped answers:
    asking again would read the next line, meant for the next question).  ``replay``:
    ``(prompt, answer)`` pairs answered again without input (shown as answered), for a
    dialogue re-entered from a later question; ``defaults``: earlier answers offered by
    ``(prompt, occurrence)``, taken on an empty answer.  ``asked`` records every
    accepted ``(prompt, answer)``; ``count`` the answers read.
    """

    def __init__(self, input_fn: InputFn, output_fn: OutputFn, *, strict: bool = False,
                 replay: Sequence[tuple[str, str]] = (),
                 defaults: dict[tuple[str, int], str] | None = None):
        self._input = input_fn
        self.out = output_fn
        self.strict = strict
        self.no_previous_damper = True  # "0 = previous" needs a damper curve before
        self.count = 0
        self.asked: list[tuple[str, str]] = []
        self._replay = list(replay)
        self._defaults = dict(defaults or {})
        self._seen: dict[str, int] = {}

    def input(self, prompt: str) -> str:
        """One answer: replayed, or read (an empty answer takes the offered default)."""
        if self._replay:
            p, text = self._replay.pop(0)
            if p == prompt:
                self.out(prompt + text)
                return text
            self._replay = []  # the dialogue took another path: ask from here on
        occurrence = self._seen.get(prompt, 0)
        default = self._defaults.get((prompt, occurrence))
        shown = prompt if default is None else f"{prompt}[{default}] "
        self.count += 1
        text = self._input(shown)
        if default is not None and not text.strip():
            return default
        return text

    def accepted(self, prompt: str, text: str) -> None:
        self._seen[prompt] = self._seen.get(prompt, 0) + 1
        self.asked.append((prompt, text))

    def refuse(self, prompt: str, text: str, reason: str) -> None:
        """Say why an answer is refused, or raise :class:`AnswerRefused` if ``strict``."""
        if self.strict:
            raise AnswerRefused(prompt.strip(), text, reason, self.count)
        self.out(f"  ** {reason}; please answer again")

    def ask(self, prompt: str, parse: Callable[[str], object], help: str | None = None):
        while True:
            try:
                text = self.input(prompt)
            except EOFError:
                raise DialogueEnded(prompt.strip()) from None
            if text.strip() in ("?", "help") and help:
                self.out(help)
                continue
            try:
                value = parse(text)
            except Reject as r:
                self.refuse(prompt, text, str(r))
                continue
            self.accepted(prompt, text)
            return value

    def numbers(self, prompt, count, what, check=None, help=None, ints=False):
        def parse(text):
            vals = (_integers if ints else _numbers)(text, count, what)
            reason = check(vals) if check else None
            if reason:
                raise Reject(reason)
            return vals
        return self.ask(prompt, parse, help)

    def number(self, prompt, what, check=None, help=None, ints=False):
        return self.numbers(prompt, 1, what, None if check is None else lambda v: check(v[0]),
                            help, ints)[0]

    def yes(self, prompt, help=None) -> bool:
        return self.ask(prompt, _yes, help)


def compression_only(c: CurveData) -> bool:
    """True for a damping curve with no force at any rebound rate (DMPTYP 1).

    The force below the first breakpoint follows the initial slope, so the curve is
    zero for every rate <= 0 when that slope is 0 and every breakpoint at a rate <= 0
    has zero force (and at least one breakpoint is at a rate <= 0, pinning the level).
    A straight line (no breakpoints) through zero pushes both ways.
    """
    if not c.knots or c.initial_slope != 0.0:
        return False
    rebound = [f for x, f in c.knots if x <= 0.0]
    return bool(rebound) and all(f == 0.0 for f in rebound)


def _extras(text: str) -> int:
    t = text.strip().lower()
    codes = {"0": 0, "n": 0, "no": 0, "1": 1, "y": 1, "yes": 1, "2": 2, "3": 3}
    if t not in codes:
        raise Reject("answer 0 (neither), 1 (bumper or sprocket), 2 (fifth-wheel hitch) "
                     "or 3 (both)")
    return codes[t]


def _at_least(lo: float, what: str, strict: bool = False):
    def check(v):
        if (v <= lo) if strict else (v < lo):
            return f"{what} must be {'>' if strict else '>='} {lo:g}"
        return None
    return check


def _ask_curve(a: Asker, kind: str, i: int) -> CurveData | str | None:
    """One suspension curve in engineering units; None = previous, "none" = no damper."""
    spring = kind == "spring"
    if spring:
        prompt = f"NO. OF SEGMENTS IN SPRING CURVE {i} (OR 0 FOR PREVIOUS CURVE) ? "
        lo = 1 if i == 1 else 0
        xunit, sunit, xname = "in", "lb/in", "INCHES"
        xs, ss = INCH, LB_PER_IN
    else:
        prompt = (f"NO. OF SEGMENTS IN DAMPING CURVE {i} (OR 0=PREVIOUS CURVE; "
                  "-1=NO DAMPING) ? ")
        lo = -1
        xunit, sunit, xname = "in/s", "lb-s/in", "IN/SEC"
        xs, ss = INCH, LB_S_PER_IN

    def seg_check(v):
        if v == 0 and kind == "damper" and a.no_previous_damper:
            return "there is no previous damping curve yet: give its segments, or -1"
        if v == 0 and spring and i == 1:
            return "wheel 1 has no previous curve: give the number of segments (1 to 9)"
        if not lo <= v <= _MAX_SEGMENTS:
            return f"the number of segments must be {lo} to {_MAX_SEGMENTS}"
        return None

    help_ = ("A curve of S segments is its initial slope, S-1 breakpoints (deflection, "
             "force) and its final slope; 1 segment is a straight line.  Deflection is "
             "jounce (compression) positive.")
    nseg = a.number(prompt, "segments", seg_check, help_, ints=True)
    if nseg == 0:
        return None
    if nseg == -1:
        return "none"
    nonneg = _at_least(0.0, "a slope")
    if nseg == 1:
        if spring:
            slope = a.number("SLOPE (LBS/IN) ? ", f"slope, {sunit}", nonneg)
            f0 = a.number("FORCE AT ZERO DEFLECTION (LBS) ? ", "force, lb")
            return CurveData(slope * ss, (), 0.0, f0)
        slope = a.number("SLOPE (LBS/IN/SEC) ? ", f"slope, {sunit}", nonneg)
        return CurveData(slope * ss)
    init = a.number(f"INITIAL SLOPE ({'LBS/IN' if spring else 'LBS/IN/SEC'}) ? ",
                    f"slope, {sunit}", nonneg)
    knots: list[tuple[float, float]] = []
    for j in range(1, nseg):
        prev = knots[-1] if knots else None

        def knot_check(v, prev=prev):
            if prev is None:
                return None
            return _check_knot((prev[0] / xs, prev[1]), (v[0], v[1]), xunit, "lb")

        x, f = a.numbers(f"BREAKPOINT {j} ({xname},LBS) ? ", 2, f"{xunit}, lb", knot_check)
        knots.append((x * xs, f))
    final_name = "JOUNCE STOP SLOPE (LBS/IN)" if spring else "FINAL SLOPE (LBS/IN/SEC)"
    final = a.number(f"{final_name} ? ", f"slope, {sunit}", nonneg)
    return CurveData(init * ss, tuple(knots), final * ss)


class DataRefused(Exception):
    """The finished vehicle failed the physical validation (``strict`` dialogue).

    Attributes:
        reason: the validation's message (names the card field).
        question: the question whose answer to correct (prompt text).
        error: the :class:`~ridejax.errors.InputError` raised by the validation.
    """

    def __init__(self, reason: str, question: str, error: InputError):
        self.reason, self.question, self.error = reason, question, error
        super().__init__(f"{reason} (answered at {question!r})")


def run_dialogue(input_fn: InputFn, output_fn: OutputFn, *, strict: bool = False,
                 validate: Callable[[Vehicle], None] | None = None,
                 asker: Asker | None = None) -> Vehicle:
    """The BCRET data-entry dialogue (TR 12413 Appendix I), in engineering units.

    Args:
        input_fn: shows a prompt and returns one answer (like :func:`input`); raises
            :class:`EOFError` when the answers run out.
        output_fn: writes one line for the user (re-ask reasons, notes).
        strict: refuse, do not re-ask: the first refused answer raises
            :class:`AnswerRefused` (for answers piped from a file).
        validate: called with the finished vehicle; an
            :class:`~ridejax.errors.InputError` it raises (the physical validation,
            :func:`ridejax.validate.validate_vehicle`) names a card field, which is
            traced back to the question that set it.  Not ``strict``: the reason and
            the question are shown and the dialogue is taken up again at that question
            (earlier answers kept, later ones offered: Enter keeps them); ``strict``:
            :class:`DataRefused`.
        asker: the :class:`Asker` to use (a session that goes on after the dialogue
            keeps counting its answers); default: a new one on ``input_fn``.

    Returns:
        The vehicle, in model units, not rounded (see :func:`classic_round`).

    Raises:
        DialogueEnded: the input ended before the last question.
        AnswerRefused: ``strict`` and an answer failed its check.
        DataRefused: ``strict`` and the finished vehicle failed ``validate``.
    """
    a = asker if asker is not None else Asker(input_fn, output_fn, strict=strict)
    while True:
        start = len(a.asked)
        vehicle = _dialogue(a)
        asked = a.asked[start:]
        if validate is None:
            return vehicle
        try:
            validate(vehicle)
            return vehicle
        except InputError as e:
            k = question_for(e.field, asked, e.expected)
            reason = e.expected if e.field is None else f"{e.field}: {e.expected}"
            question = asked[k][0].strip()
            if a.strict:
                raise DataRefused(reason, question, e) from None
            output_fn(f"  ** the data fail the physical check: {reason}")
            output_fn(f"  ** please correct the answer to {question!r}; the answers after "
                      "it are offered again (Enter keeps one)")
            # Offered by (prompt, occurrence) over the whole pass, as the asker counts
            # them; the answer to correct is not offered (Enter would keep it).
            defaults: dict[tuple[str, int], str] = {}
            seen: dict[str, int] = {}
            for j, (p, text) in enumerate(asked):
                if j > k:
                    defaults[(p, seen.get(p, 0))] = text
                seen[p] = seen.get(p, 0) + 1
            a._replay = list(asked[:k])
            a._defaults = defaults
            a._seen = {}
            a.no_previous_damper = True


_FIELD_QUESTION = [
    (r"WS|static equilibrium", "SPRUNG & UNSPRUNG WEIGHT"),
    (r"MW\((\d+)\)", "WEIGHT OF WHEEL {0} "),
    (r"J|XC|YC", "PITCH MOMENT"),
    (r"N|NCG", "NO. OF WHEELS"),
    (r"L\((\d+)\)", "WHEEL NO. {0} "),
    (r"(?:TNDJ|LWB|LK)\((\d+)\)", "TANDEM {0}:"),
    (r"DIAM", "ROLLING RADIUS"),
    (r"SPRCL|SPROC|SPRK", "SPROCKET CLEARANCE"),
    (r"CGHT|SRHT|DRHT", "HITCH POSITION"),
]


def question_for(field: str | None, asked: Sequence[tuple[str, str]],
                 expected: str = "") -> int:
    """Index in ``asked`` of the question that set a validation field.

    ``wheel i spring`` (``damper``, ``tire ...``) is the curve wheel ``i`` uses: its
    own, or the last one entered before it ("0 FOR PREVIOUS CURVE").  A spring or tire
    that cannot carry its static load may as well be a weight typed wrong (1e9 lb): the
    weights question comes first, so the dialogue is taken up there.  Unknown fields:
    the first data question.
    """
    def find(prefix: str) -> int | None:
        return next((k for k, (p, _) in enumerate(asked) if p.startswith(prefix)), None)

    weights = find("SPRUNG & UNSPRUNG WEIGHT")
    first = weights if weights is not None else 0
    if field is None:
        return first
    if m := re.fullmatch(r"wheel (\d+) (spring|damper|tire spring|tire damper)", field):
        i, kind = int(m.group(1)), m.group(2)
        pattern = {"spring": r"NO\. OF SEGMENTS IN SPRING CURVE (\d+) ",
                   "damper": r"NO\. OF SEGMENTS IN DAMPING CURVE (\d+) ",
                   "tire spring": r"TIRE (\d+) SPRING", "tire damper": r"TIRE (\d+) SPRING"}
        best = None
        for k, (p, text) in enumerate(asked):
            mm = re.match(pattern[kind], p)
            if mm and int(mm.group(1)) <= i and text.strip() not in ("0",):
                best = k
        if best is None:
            return first
        load = any(w in expected for w in ("static", "load", "carry", "weight", "WS"))
        return min(best, first) if load and kind in ("spring", "tire spring") else best
    for pattern, prefix in _FIELD_QUESTION:
        if m := re.fullmatch(pattern, field):
            k = find(prefix.format(*m.groups()))
            if k is not None:
                return k
    return first


def _dialogue(a: Asker) -> Vehicle:
    """The questions, asked through ``a`` (see :func:`run_dialogue`)."""
    output_fn = a.out

    def name_parse(t):
        r = _check_name(t)
        if r:
            raise Reject(r)
        return t.strip()

    name = a.ask("ENTER VEHICLE IDENTIFICATION: ", name_parse,
                 "Up to 60 characters; it labels every output.")
    ws, wu = a.numbers(
        "SPRUNG & UNSPRUNG WEIGHT (LBS) ? ", 2, "sprung, unsprung weight in lb",
        lambda v: None if v[0] > 0 and v[1] > 0 else "both weights must be > 0 lb",
        "Whole-vehicle weights (both sides), lb.")
    even = a.yes("UNSPRUNG WEIGHT EVENLY DISTRIBUTED (YES=1) ? ",
                 "1: each wheel gets WU / (2 N); 0: you give each wheel's weight.")
    jj, dx, dy = a.numbers(
        "PITCH MOMENT (SLUG-FT^2) AND DRIVER (X,Y) (INCHES) ? ", 3,
        "pitch inertia slug-ft^2, driver x and y in inches",
        lambda v: None if v[0] > 0 else "the pitch moment of inertia must be > 0",
        "Whole-vehicle sprung pitch inertia about the CG; the driver's station forward "
        "of (x) and above (y) the CG, inches.")

    def counts_check(v):
        n, ncg, nt = v
        if not 1 <= n <= _MAX_WHEELS:
            return f"the number of wheels per side must be 1 to {_MAX_WHEELS}"
        if not 0 <= ncg <= n:
            return f"the wheels fore of the CG must be 0 to {n}"
        if not 0 <= 2 * nt <= n:
            return f"the number of tandems must be 0 to {n // 2} (two wheels each)"
        return None

    n, ncg, nt = a.numbers(
        "NO. OF WHEELS, NO. OF WHEELS FORE OF CG, & NO. OF TANDEMS ? ", 3,
        "wheels per side, wheels fore of CG, tandems", counts_check,
        "Per side.  Wheels are numbered front to rear.", ints=True)

    output_fn("HORIZONTAL WHEEL POSITION FROM CG (IN INCHES) ?")
    xs: list[float] = []
    for i in range(n):
        def x_check(v, i=i):
            return _check_wheel_x([*xs, (v if i < ncg else -abs(v)) * INCH], ncg)
        v = a.number(f"WHEEL NO. {i + 1} ? ", "inches from the CG", x_check,
                     "Distance from the CG; wheels 1..NCG are ahead of it, the rest behind.")
        xs.append((v if i < ncg else -abs(v)) * INCH)

    weights: list[float | None] = [None] * n
    if not even:
        half = wu / 2.0
        while True:
            for i in range(n):
                weights[i] = a.number(f"WEIGHT OF WHEEL {i + 1} (LBS, ONE SIDE) ? ", "lb",
                                      _at_least(0.0, "a wheel weight", strict=True))
            total = math.fsum(weights)
            if abs(total - half) <= 1e-3 * half:
                break
            last = f"WEIGHT OF WHEEL {n} (LBS, ONE SIDE) ? "
            a.refuse(last, a.asked[-1][1],
                     f"the wheel weights sum to {total:g} lb, not half the unsprung weight "
                     f"({half:g} lb); give them again from wheel 1")

    tandems: list[tuple[int, float]] = []
    for k in range(nt):
        def t_check(v, k=k):
            front = int(v[0]) - 1
            if v[0] != int(v[0]):
                return "the front wheel number must be a whole number"
            return _check_tandems([*tandems, (front, v[1])], n)
        fw, tj = a.numbers(f"TANDEM {k + 1}: FRONT WHEEL NO. & PITCH MOMENT ABOUT PIVOT "
                           "(SLUG-FT^2) ? ", 2, "front wheel number, slug-ft^2", t_check,
                           "The pair is that wheel and the next; the pivot is midway.")
        tandems.append((int(fw) - 1, tj))

    wheels: list[WheelData] = []
    same_tire = True
    for i in range(1, n + 1):
        spring = _ask_curve(a, "spring", i)
        damper = _ask_curve(a, "damper", i)
        one_way = False
        if isinstance(damper, CurveData):
            a.no_previous_damper = False
            one_way = compression_only(damper)
        elif damper is None:
            one_way = next(w.one_way for w in reversed(wheels)
                           if isinstance(w.damper, CurveData) or w.damper is None)
        if i == 1 and n > 1:
            same_tire = a.yes("SAME TIRE CHARACTERISTICS FOR EACH WHEEL (YES=1) ? ")
        kt = ct = None
        if i == 1 or not same_tire:
            kt, ct = a.numbers(
                f"TIRE {i} SPRING & DAMPING RATES (LBS/IN & LBS/IN/SEC) ? ", 2,
                "lb/in, lb-s/in",
                lambda v: None if v[0] > 0 and v[1] >= 0 else
                "the tire spring rate must be > 0 and its damping >= 0")
            kt, ct = kt * LB_PER_IN, ct * LB_S_PER_IN
        wheels.append(WheelData(x=xs[i - 1], spring=spring, damper=damper, one_way=one_way,
                                tire_rate=kt, tire_damping=ct, weight=weights[i - 1]))

    radius = a.number("ROLLING RADIUS (INCHES) ? ", "inches", _at_least(0.0, "the radius"),
                      "Tire bridging: rolling radius (road wheel + track for tracks); 0 = off.")
    extras = a.ask("IS A BUMPER OR SPROCKET TO BE INCLUDED (YES=1; FIFTH WHEEL HITCH=2; "
                   "BOTH=3) ? ", _extras,
                   "0: neither; 1: a bumper or sprocket (card 12); 2: a fifth-wheel hitch "
                   "(card 13); 3: both.")
    sprocket = None
    if extras in (1, 3):
        cl, sx, sk = a.numbers(
            "SPROCKET CLEARANCE AT STATIC (IN), POSITION FROM CG (IN, + FORWARD) & SPRING "
            "RATE (LBS/IN) ? ", 3, "in, in, lb/in",
            lambda v: None if v[0] > 0 and v[2] >= 0 else
            "the clearance must be > 0 and the rate >= 0")
        sprocket = (cl * INCH, sx * INCH, sk * LB_PER_IN)
    hitch = None
    if extras in (2, 3):
        hx, hk, hc = a.numbers(
            "HITCH POSITION FROM CG (IN, + FORWARD), SPRING RATE (LBS/IN) & DAMPING RATE "
            "(LBS/IN/SEC) ? ", 3, "in, lb/in, lb-s/in",
            lambda v: None if v[1] >= 0 and v[2] >= 0 else "the rates must be >= 0")
        hitch = (hx * INCH, hk * LB_PER_IN, hc * LB_S_PER_IN)
    return assemble(name=name, sprung_weight=ws, unsprung_weight=wu, pitch_inertia=jj,
                    driver_x=dx * INCH, driver_y=dy * INCH, wheels=wheels, tandems=tandems,
                    rolling_radius=radius * INCH, sprocket=sprocket, hitch=hitch)


# -- the TOML spec ----------------------------------------------------------------------

_LENGTH = {"in": INCH, "ft": 1.0, "mm": METRE / 1000.0, "m": METRE}
_FORCE = {"lb": 1.0, "n": NEWTON}
_INERTIA = {"slug_ft2": 1.0, "kg_m2": KILOGRAM * METRE**2}
_RATE = {"lb_per_in": LB_PER_IN, "lb_per_ft": 1.0, "n_per_mm": NEWTON * 1000.0 / METRE,
         "n_per_m": NEWTON / METRE}
_DAMPING = {"lb_s_per_in": LB_S_PER_IN, "lb_s_per_ft": 1.0,
            "n_s_per_mm": NEWTON * 1000.0 / METRE, "n_s_per_m": NEWTON / METRE}
_VELOCITY = {"in_per_s": INCH, "ft_per_s": 1.0, "mm_per_s": METRE / 1000.0, "m_per_s": METRE}


class _Table:
    """A TOML table with its dotted path; remembers which keys were used."""

    def __init__(self, data: dict, path: str, file: str):
        self.data, self.path, self.file = data, path, file
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def error(self, k: str, expected: str, value=None) -> InputError:
        return InputError(expected, file=self.file, field=self.key(k), value=value)

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str):
        self.used.add(k)
        return self.data[k]

    def _unit_key(self, base: str, units: dict[str, float]) -> tuple[str, float] | None:
        found = [(k, units[k[len(base) + 1:]]) for k in self.data
                 if k.startswith(base + "_") and k[len(base) + 1:] in units]
        if len(found) > 1:
            raise self.error(found[1][0], f"one of {', '.join(k for k, _ in found)}, not both")
        return found[0] if found else None

    def quantity(self, base: str, units: dict[str, float], *, default: float | None = None,
                 optional: bool = False,
                 check: Callable[[float], str | None] | None = None) -> float | None:
        """The value of ``base_<unit>`` in model units (unit factor applied).

        Absent: ``default`` if given, None if ``optional``, else an error.
        """
        hit = self._unit_key(base, units)
        names = ", ".join(f"{base}_{u}" for u in units)
        if hit is None:
            if default is not None or optional:
                return default
            raise self.error(base, f"a value with its unit in the key: one of {names}")
        k, factor = hit
        v = self.number(k)
        if check is not None:
            reason = check(v)
            if reason:
                raise self.error(k, reason, v)
        return v * factor

    def number(self, k: str) -> float:
        v = self.raw(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(k, "a finite number", v)
        return float(v)

    def integer(self, k: str) -> int:
        v = self.raw(k)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(k, "a whole number", v)
        return v

    def string(self, k: str) -> str:
        v = self.raw(k)
        if not isinstance(v, str):
            raise self.error(k, "a string", v)
        return v

    def table(self, k: str) -> _Table:
        v = self.raw(k)
        if not isinstance(v, dict):
            raise self.error(k, "a table", v)
        return _Table(v, self.key(k), self.file)

    def tables(self, k: str) -> list[_Table]:
        v = self.raw(k)
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise self.error(k, f"an array of tables ([[{k}]])", v)
        return [_Table(t, f"{self.key(k)}[{i + 1}]", self.file) for i, t in enumerate(v)]

    def finish(self) -> None:
        extra = [k for k in self.data if k not in self.used]
        if extra:
            raise self.error(extra[0], "a known key (misspelt, or a unit this key does not take?)")


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "a value >= 0"


def _positive(v: float) -> str | None:
    return None if v > 0 else "a value > 0"


def _spec_curve(t: _Table, spring: bool) -> CurveData:
    rate = _RATE if spring else _DAMPING
    xunits = _LENGTH if spring else _VELOCITY
    bp_key = None
    for k in t.data:
        if k.startswith("breakpoints_"):
            suffix = k[len("breakpoints_"):]
            for xu, xf in xunits.items():
                fu = suffix[len(xu) + 1:]
                if suffix.startswith(xu + "_") and fu in _FORCE:
                    bp_key = (k, xf, _FORCE[fu], xu, fu)
    if bp_key is None and any(k.startswith("breakpoints") for k in t.data):
        k = next(k for k in t.data if k.startswith("breakpoints"))
        names = "breakpoints_in_lb" if spring else "breakpoints_in_per_s_lb"
        raise t.error(k, f"breakpoints with their units in the key, e.g. {names}")
    if bp_key is None:
        slope = t.quantity("slope", rate, check=_nonneg)
        f0 = t.quantity("force_at_zero", _FORCE, default=0.0) if spring else 0.0
        if not spring and t.has("force_at_zero_lb"):
            raise t.error("force_at_zero_lb", "no force at zero for a damper (it is 0)")
        t.finish()
        return CurveData(slope, (), 0.0, f0)
    k, xf, ff, xu, fu = bp_key
    pts = t.raw(k)
    if (not isinstance(pts, list) or not pts or not all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in p) for p in pts)):
        raise t.error(k, f"a list of [{xu}, {fu}] pairs, e.g. [[0, 0], [10, 1430]]", pts)
    if len(pts) > _MAX_SEGMENTS - 1:
        raise t.error(k, f"at most {_MAX_SEGMENTS - 1} breakpoints ({_MAX_SEGMENTS} segments)",
                      len(pts))
    for j in range(1, len(pts)):
        reason = _check_knot(tuple(pts[j - 1]), tuple(pts[j]), xu, fu)
        if reason:
            raise t.error(k, f"breakpoint {j + 1}: {reason}", pts[j])
    init = t.quantity("initial_slope", rate, check=_nonneg)
    final = t.quantity("final_slope", rate, check=_nonneg)
    t.finish()
    return CurveData(init, tuple((float(x) * xf, float(f) * ff) for x, f in pts), final)


def parse_spec(text: str, *, file: str = "<spec>") -> Vehicle:
    """Build a vehicle from the text of a TOML spec; see :func:`read_spec`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"valid TOML ({e})", file=file) from None
    top = _Table(data, "", file)
    if not top.has("name"):
        raise top.error("name", "the vehicle identification (name = \"...\")")
    name = top.string("name")
    reason = _check_name(name)
    if reason:
        raise top.error("name", reason, name)
    ws = top.quantity("sprung_weight", _FORCE, check=_positive)
    wu = top.quantity("unsprung_weight", _FORCE, check=_positive)
    jj = top.quantity("pitch_inertia", _INERTIA, check=_positive)
    dx = top.quantity("driver_x", _LENGTH)
    dy = top.quantity("driver_y", _LENGTH, default=0.0)
    radius = top.quantity("rolling_radius", _LENGTH, check=_nonneg)
    if not top.has("wheel"):
        raise top.error("wheel", "at least one [[wheel]] table, front to rear")
    wtabs = top.tables("wheel")
    if not 1 <= len(wtabs) <= _MAX_WHEELS:
        raise top.error("wheel", f"1 to {_MAX_WHEELS} [[wheel]] tables", len(wtabs))
    wheels: list[WheelData] = []
    xs: list[float] = []
    have_damper = False
    for i, wt in enumerate(wtabs):
        x = wt.quantity("x", _LENGTH)
        if xs and not x < xs[-1]:
            raise wt.error(next(k for k in wt.data if k.startswith("x_")),
                           f"wheels front to rear: {wt.key('x')} behind wheel {i}", x)
        xs.append(x)
        weight = wt.quantity("weight", _FORCE, optional=True, check=_positive)
        parts = {}
        for kind in ("spring", "damper", "tire"):
            if not wt.has(kind):
                allowed = {"spring": "a table or \"previous\"",
                           "damper": "a table, \"previous\" or \"none\"",
                           "tire": "a table or \"previous\""}[kind]
                raise wt.error(kind, allowed)
            v = wt.data[kind]
            if isinstance(v, str):
                wt.raw(kind)
                ok = ("previous", "none") if kind == "damper" else ("previous",)
                if v not in ok:
                    raise wt.error(kind, " or ".join(f'"{o}"' for o in ok) + " or a table", v)
                if v == "previous" and i == 0:
                    raise wt.error(kind, "a table: wheel 1 has no previous wheel", v)
                if kind == "damper" and v == "previous" and not have_damper:
                    raise wt.error(kind, "a table or \"none\": no damper given before", v)
                parts[kind] = None if v == "previous" else v
            else:
                parts[kind] = wt.table(kind)
        spring = None if parts["spring"] is None else _spec_curve(parts["spring"], True)
        damper = parts["damper"]
        one_way = False
        if isinstance(damper, _Table):
            if damper.has("one_way"):
                ow = damper.raw("one_way")
                if not isinstance(ow, bool):
                    raise damper.error("one_way", "true or false", ow)
                one_way = ow
            damper = _spec_curve(damper, False)
            have_damper = True
        elif damper is None:
            one_way = next(w.one_way for w in reversed(wheels) if w.damper != "none")
        kt = ct = None
        if isinstance(parts["tire"], _Table):
            tt = parts["tire"]
            kt = tt.quantity("rate", _RATE, check=_positive)
            ct = tt.quantity("damping", _DAMPING, default=0.0, check=_nonneg)
            tt.finish()
        wt.finish()
        wheels.append(WheelData(x=x, spring=spring, damper=damper, one_way=one_way,
                                tire_rate=kt, tire_damping=ct, weight=weight))
    given = [w.weight is not None for w in wheels]
    if any(given) and not all(given):
        raise wtabs[given.index(False)].error("weight_lb",
                                              "a weight on every wheel, or on none")
    if all(given) and abs(math.fsum(w.weight for w in wheels) - wu / 2) > 1e-3 * wu / 2:
        raise wtabs[0].error("weight_lb", f"wheel weights summing to half the unsprung "
                             f"weight ({wu / 2:g} lb)", [w.weight for w in wheels])
    tandems: list[tuple[int, float]] = []
    if top.has("tandem"):
        for tt in top.tables("tandem"):
            if not tt.has("front_wheel"):
                raise tt.error("front_wheel", "the front wheel number of the pair (1-based)")
            front = tt.integer("front_wheel") - 1
            inertia = tt.quantity("pitch_inertia", _INERTIA, check=_positive)
            reason = _check_tandems([*tandems, (front, inertia)], len(wheels))
            if reason:
                raise tt.error("front_wheel", reason, front + 1)
            tt.finish()
            tandems.append((front, inertia))
    sprocket = hitch = None
    if top.has("sprocket"):
        st = top.table("sprocket")
        sprocket = (st.quantity("clearance", _LENGTH, check=_positive),
                    st.quantity("x", _LENGTH), st.quantity("rate", _RATE, check=_nonneg))
        st.finish()
    if top.has("hitch"):
        ht = top.table("hitch")
        hitch = (ht.quantity("x", _LENGTH), ht.quantity("rate", _RATE, check=_nonneg),
                 ht.quantity("damping", _DAMPING, check=_nonneg))
        ht.finish()
    top.finish()
    return assemble(name=name.strip(), sprung_weight=ws, unsprung_weight=wu,
                    pitch_inertia=jj, driver_x=dx, driver_y=dy, wheels=wheels,
                    tandems=tandems, rolling_radius=radius, sprocket=sprocket, hitch=hitch)


def read_spec(path: str | Path) -> Vehicle:
    """Read a TOML vehicle spec (``ridejax create --from spec.toml``).

    Every number's key ends in its unit: ``sprung_weight_lb``, ``x_in``,
    ``initial_slope_lb_per_in``, ``breakpoints_in_lb = [[0, 0], [10, 1430]]``.  Lengths
    take ``in, ft, mm, m``; forces ``lb, n``; inertia ``slug_ft2, kg_m2``; rates
    ``lb_per_in, lb_per_ft, n_per_mm, n_per_m``; damping ``lb_s_per_in, lb_s_per_ft,
    n_s_per_mm, n_s_per_m``; damper velocities ``in_per_s, ft_per_s, mm_per_s,
    m_per_s``.  ``ridejax/data/m151a1.toml`` is the Appendix I jeep, commented.

    Raises:
        InputError: naming the file and the TOML key.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("an existing TOML spec file", file=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"a readable UTF-8 text file ({e})", file=str(p)) from None
    return parse_spec(text, file=str(p))


# -- the 1978 file's digits -------------------------------------------------------------

# Decimals BCRET printed (Appendix I file): positions F10.3 ft; spring slopes and
# intercepts F10.0 (1716., -40570.); damper slopes and intercepts F10.1 (165.5, -480.0);
# segment ends F10.3 (.833, -2.900); tire damping F10.1 (9.0).
_FT_DP, _SPRING_DP, _DAMPER_DP, _END_DP = 3, 0, 1, 3


def _round_curve(c: PiecewiseLinear, dp: int, field: str) -> PiecewiseLinear:
    s, b, e = (np.asarray(v, float) for v in c.to_card())
    e_r = np.concatenate([np.round(e[:-1], _END_DP), e[-1:]])
    try:
        r = from_card(np.round(s, dp), np.round(b, dp), e_r, field=field)
    except InputError:
        return c
    # Keep the exact curve when the printed digits would move it (close knots, slope
    # changes too small for the rounding): 0.01 in and 0.5 lb.
    if (r.n_segments != c.n_segments
            or np.max(np.abs(np.asarray(r.x) - np.asarray(c.x))) > 0.01 * INCH
            or np.max(np.abs(np.asarray(r.y) - np.asarray(c.y))) > 0.5):
        return c
    return r


def classic_round(vehicle: Vehicle) -> Vehicle:
    """The vehicle with BCRET's converted values rounded to the digits of its file.

    What the engineer typed in the card's own units (weights, inertias, the rolling
    radius) is kept as typed; what BCRET converted is rounded as the Appendix I file
    prints it: positions to 0.001 ft, spring slopes and intercepts to 1 lb/ft and 1 lb,
    damper and tire-damping slopes and intercepts to 0.1, segment ends to 0.001 (the
    card reader then puts each knot where the rounded lines meet).  A curve that the
    rounding would move by more than 0.01 in or 0.5 lb is kept exact.
    """
    r3 = lambda v: jnp.asarray(round(float(v), _FT_DP))  # noqa: E731
    wheels = []
    for i, w in enumerate(vehicle.wheels):
        damper = None if w.damper is None else Damper(
            _round_curve(w.damper.curve, _DAMPER_DP, f"wheel {i + 1} damper"), w.damper.two_way)
        wheels.append(Wheel(
            r3(w.x), w.weight, _round_curve(w.spring, _SPRING_DP, f"wheel {i + 1} spring"),
            damper, _round_curve(w.tire_spring, _SPRING_DP, f"wheel {i + 1} tire spring"),
            _round_curve(w.tire_damper, _DAMPER_DP, f"wheel {i + 1} tire damper")))
    tandems = tuple(Tandem(front=t.front, inertia=t.inertia, arm=r3(t.arm),
                           pivot_x=r3(t.pivot_x)) for t in vehicle.tandems)
    s, h = vehicle.sprocket, vehicle.hitch
    return dataclasses.replace(
        vehicle, driver_x=r3(vehicle.driver_x), driver_y=r3(vehicle.driver_y),
        wheels=tuple(wheels), tandems=tandems,
        sprocket=None if s is None else Sprocket(r3(s.clearance), r3(s.x),
                                                 jnp.asarray(round(float(s.rate)))),
        hitch=None if h is None else Hitch(r3(h.x), jnp.asarray(round(float(h.rate))),
                                           jnp.asarray(round(float(h.damping), 1))))
