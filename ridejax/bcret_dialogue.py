"""BCRET's dialogue: the Appendix I questions, each answer checked at once.

:func:`run_dialogue` asks for the vehicle "in the form the engineer would most likely
have received them" (weights in lb, positions in inches, curves as an initial slope,
breakpoints and a final slope in lb/in and lb-s/in) through an :class:`~ridejax.asker.Asker`;
with ``validate`` the finished vehicle goes through the physical validation before it is
returned, and a refusal names the question to correct (:func:`question_for`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence

from .asker import Asker, InputFn, OutputFn, Reject
from .bcret_data import (
    MAX_SEGMENTS,
    MAX_WHEELS,
    CurveData,
    WheelData,
    assemble,
    check_knot,
    check_name,
    check_tandems,
    check_wheel_x,
    compression_only,
)
from .errors import InputError
from .units import INCH, LB_PER_IN, LB_S_PER_IN
from .vehicle import Vehicle

__all__ = [
    "DataRefused",
    "run_dialogue",
    "question_for",
]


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
        if not lo <= v <= MAX_SEGMENTS:
            return f"the number of segments must be {lo} to {MAX_SEGMENTS}"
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
            return check_knot((prev[0] / xs, prev[1]), (v[0], v[1]), xunit, "lb")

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
        r = check_name(t)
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
        if not 1 <= n <= MAX_WHEELS:
            return f"the number of wheels per side must be 1 to {MAX_WHEELS}"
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
            return check_wheel_x([*xs, (v if i < ncg else -abs(v)) * INCH], ncg)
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
            return check_tandems([*tandems, (front, v[1])], n)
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
