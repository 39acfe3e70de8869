"""Vehicle files (TR 12413 Appendix II) written: :func:`format_vehicle`, :func:`write_vehicle`.

The text reads back (:func:`ridejax.vehicle_cards.parse_vehicle`) to the same numbers:
each value is the shortest text that does, in 10 columns or, ``spaced``, in
:data:`~ridejax._columns.SPACED_COLUMNS`.  Files are written atomically
(:mod:`ridejax._io`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._columns import SPACED_COLUMNS, fixed, format_f10
from ._io import atomic_write_text
from .curves import PiecewiseLinear, from_card
from .errors import InputError
from .vehicle import Vehicle
from .vehicle_cards import CURVE_KINDS, CURVE_LABELS

__all__ = ["format_vehicle", "write_vehicle"]


def _num(v, field: str) -> float:
    """A leaf as a finite Python float (the writer works on concrete values only)."""
    try:
        f = float(v)
    except Exception:  # a tracer, or not a scalar
        raise InputError("a concrete scalar (not traced or batched)", field=field) from None
    if not math.isfinite(f):
        raise InputError("a finite number", field=field, value=f)
    return f


def _fmt_back(v: float, back, target: float, width: int = 10) -> str:
    """The shortest fixed-point text of ``v`` for which ``back(float(text)) == target``.

    For card values that the reader transforms (DIAM / 12, WU / 2N): the text need not
    read back to ``v`` itself, only to the stored value.  Else :func:`format_f10`.
    """
    for d in range(0, 10):
        s = f"{v:.{d}f}" + ("." if d == 0 else "")
        if len(s) > width:
            s = fixed(v, d, width < 10)
            if len(s) > width:
                break
        if back(float(s)) == target:
            return s
    return format_f10(v, width)


def _short(v: float, tol: float, width: int = 10) -> str:
    """The shortest fixed-point text within ``tol`` of ``v`` in ``width`` columns (else
    :func:`format_f10`)."""
    for d in range(0, 10):
        s = f"{v:.{d}f}" + ("." if d == 0 else "")
        if len(s) > width:
            s = fixed(v, d, width < 10)  # without its leading zero it may still fit
            if len(s) > width:
                break
        if abs(float(s) - v) <= tol:
            return "0." if float(s) == 0.0 else s
    return format_f10(v, width)


def _same_curve(a: PiecewiseLinear, b: PiecewiseLinear) -> bool:
    return (
        a.n_segments == b.n_segments
        and a.last_end == b.last_end
        and np.array_equal(np.asarray(a.x), np.asarray(b.x))
        and np.array_equal(np.asarray(a.y), np.asarray(b.y))
        and float(a.slope_lo) == float(b.slope_lo)
        and (a.n_segments == 1 or float(a.slope_hi) == float(b.slope_hi))
    )


def _curve_texts(curve: PiecewiseLinear, field: str,
                 width: int = 10) -> tuple[list[str], list[str], list[str]]:
    """Slopes, intercepts and ends of ``curve`` as card texts that read back to it.

    ``to_card`` recomputes slopes and intercepts from the knots, which leaves a few ulps
    of noise on the values a file gave (``1716.0000000000002``).  Candidates, in order:
    the shortest texts within 1e-10 of each value's scale, with the kinked segment ends
    at 6 significant digits (the reader snaps those to where the lines meet) and
    collinear ones exact; then every value by :func:`format_f10`, as close as the format
    allows.  The first that rebuilds the curve bit for bit is written (a file's curve
    always is, in 10 columns), else the first.  Every text fits in ``width`` columns.
    """
    try:
        s, c, e = (np.asarray(a, float) for a in curve.to_card())
    except Exception:  # traced or batched leaves
        raise InputError("a concrete, unbatched curve", field=field) from None
    if not all(np.all(np.isfinite(a)) for a in (s, c, e)):
        raise InputError("finite curve values", field=field)
    n = s.size
    ax = np.concatenate([e[:1], e[:-1]]) if n > 1 else np.zeros(1)
    ay = s * ax + c
    smax = float(np.max(np.abs(s)))

    def short(width: int):
        st = [_short(float(v), 1e-10 * max(abs(v), smax, 1.0), width) for v in s]
        ct = [_short(float(c[j]), 1e-10 * max(abs(c[j]), abs(ay[j]), abs(s[j] * ax[j]),
                                              1.0), width)
              for j in range(n)]
        sc = [float(t) for t in st]
        et = []
        for j in range(n):
            if j < n - 1 and sc[j] != sc[j + 1]:
                et.append(format_f10(float(f"{e[j]:.6g}"), width))
            else:
                et.append(format_f10(e[j], width))
        return st, ct, et

    def printed(width: int):
        # BCRET's own listing (Appendix I): segment ends F10.3 (.833, 1.200), which the
        # reader snaps back to where the lines meet.  Taken only when it does so exactly.
        st, ct, et = short(width)
        for j in range(n - 1):
            if sc_differ(st, j):
                et[j] = format_f10(round(float(e[j]), 3), width)
        return st, ct, et

    def sc_differ(st, j):
        return float(st[j]) != float(st[j + 1])

    def full(width: int):
        return tuple([format_f10(v, width) for v in a] for a in (s, c, e))

    fallback = None
    for texts in (printed(width), short(width), full(width)):
        try:
            back = from_card(*([float(t) for t in part] for part in texts), field=field)
        except InputError:
            continue
        if _same_curve(back, curve):
            return texts
        fallback = fallback or texts
    if fallback is None:
        raise InputError("a curve that can be written in 10-column fields (knots too close "
                         "together?)", field=field)
    return fallback


def _lines(texts: Sequence[str], per_card: int) -> list[str]:
    return ["".join(f"{t:>10}" for t in texts[i : i + per_card])
            for i in range(0, len(texts), per_card)]


def _option(kind: str, given: int, explicit: int) -> int:
    """Card 5 option for a curve kind, keeping the file's value when it still fits."""
    if explicit <= 1:
        return given if given >= 1 else 1
    if given >= 2:
        return given
    # SPOPT > 1 is "the number of curves to be read"; the others are 2 = "not all same".
    return explicit if kind == "spring" else 2


def format_vehicle(vehicle: Vehicle, *, spaced: bool = False) -> str:
    """The classic text of a vehicle (Appendix II), as :func:`parse_vehicle` reads it.

    Curves are shared (segment count 0) where ``vehicle.options`` says the file shared
    them and the curve is still the previous wheel's; every other curve is written out,
    and SPOPT..DRUBOP are set to agree.  Weights are split evenly (POOPT = 0) when
    ``options.even_split`` and all wheels weigh the same, else written per wheel.
    Numbers are written with as many digits as their 10 columns hold (a value built in
    Python may not be exactly representable; one read from a file always is).

    With ``spaced``, every number is written in :data:`SPACED_COLUMNS` (9) columns,
    rounded where it needs more (fractions drop their leading zero where that makes
    room, ``.8333333``), so that every field keeps a leading blank and a person can read
    the card (``1737.1852 1716. 51022.223``, not ``1737.185221716.51022.2233``).  A
    number that fits (every number of the 1978 files) is written exactly; one that
    does not (computed in Python: tuned, leveled) keeps 7 significant digits, 6 or 7
    decimals below 1.

    Raises:
        InputError: the vehicle cannot be written in the classic format (name over 60
            characters, wheels not front to rear, more than 9 segments in a curve, more
            than 99 wheels, traced values, ...).
    """
    width = SPACED_COLUMNS if spaced else 10

    def f10(value: float) -> str:
        return format_f10(value, width)

    v = vehicle
    opt = v.options
    n = v.n_wheels
    name = v.name
    if len(name) > 60 or not name.isascii() or any(ch in name for ch in "\r\n\t"):
        raise InputError("a name of at most 60 ASCII characters on one line", field="name",
                         value=name)
    if n > 99:
        raise InputError("at most 99 wheels per side (I2 field)", field="N", value=n)
    x = [_num(w.x, f"wheel {i + 1} x") for i, w in enumerate(v.wheels)]
    for i in range(1, n):
        if not x[i] < x[i - 1]:
            raise InputError(f"wheels front to rear (wheel {i + 1} at {x[i]:g} ft is not "
                             f"behind wheel {i} at {x[i - 1]:g} ft)", field=f"L({i + 1})")
    ahead = [not math.copysign(1.0, xi) < 0 for xi in x]
    ncg = sum(ahead)
    tandems = sorted(v.tandems, key=lambda t: t.front)
    px = [_num(t.pivot_x, f"tandem {k + 1} pivot_x") for k, t in enumerate(tandems)]
    tahead = [not math.copysign(1.0, p) < 0 for p in px]
    ntcg = sum(tahead)
    if any(tahead[ntcg:]):
        raise InputError("tandems ahead of the CG before those behind it (front to rear)",
                         field="LK", value=px)

    w = [_num(wh.weight, f"wheel {i + 1} weight") for i, wh in enumerate(v.wheels)]
    even = opt.even_split and all(wi == w[0] for wi in w)
    if even:
        wu_text = _fmt_back(2.0 * n * w[0], lambda t: t / (2.0 * n), w[0], width)
    else:
        wu_text = f10(2.0 * math.fsum(w))
    head = [f10(_num(v.sprung_weight, "WS")), wu_text,
            f10(_num(v.pitch_inertia, "J")), f10(_num(v.driver_x, "XC")),
            f10(_num(v.driver_y, "YC"))]
    card2 = ("".join(f"{t:>10}" for t in head) + f"{n:2d}{ncg:2d}{len(tandems):2d}{ntcg:2d}"
             + " " + ("1" if v.leveled else "0"))

    tnd = [0] * n
    for t in tandems:
        tnd[t.front], tnd[t.front + 1] = 1, 2
    dmp = [0 if wh.damper is None else (2 if wh.damper.two_way else 1) for wh in v.wheels]
    counts = {kind: [0] * n for kind in CURVE_KINDS}
    explicit = dict.fromkeys(CURVE_KINDS, 0)
    carried: dict[str, tuple | None] = dict.fromkeys(CURVE_KINDS)
    curve_cards: list[str] = []
    for i, wh in enumerate(v.wheels):
        for kind in CURVE_KINDS:
            if kind == "damper":
                curve = None if wh.damper is None else wh.damper.curve
            else:
                curve = getattr(wh, kind)
            if curve is None:
                continue
            label = f"wheel {i + 1} {CURVE_LABELS[kind]}"
            texts = _curve_texts(curve, label, width)
            if opt.reused(kind, n)[i] and carried[kind] == texts:
                continue
            if curve.n_segments > 9:
                raise InputError("at most 9 segments (one digit on card 4)", field=label,
                                 value=curve.n_segments)
            counts[kind][i] = curve.n_segments
            explicit[kind] += 1
            carried[kind] = texts
            for part in texts:
                curve_cards += _lines(part, 6)
    digits = "".join(str(d) for d in tnd + counts["spring"] + counts["damper"] + dmp
                     + counts["tire_spring"] + counts["tire_damper"])
    card4 = [digits[i : i + 60] for i in range(0, len(digits), 60)]

    given = {"spring": opt.spopt, "damper": opt.damopt, "tire_spring": opt.srubop,
             "tire_damper": opt.drubop}
    if 0 < sum(d > 0 for d in dmp) < n:
        # Appendix II: "If only certain wheels have damping, a 2 must be entered."
        given["damper"] = max(given["damper"], 2)
    card5 = [1 if v.sprocket is not None else 0, 0 if even else 1,
             *(_option(kind, given[kind], explicit[kind]) for kind in CURVE_KINDS),
             1 if v.hitch is not None else 0]

    out = [name, card2, *_lines([f10(abs(xi)) for xi in x], 7), *card4,
           "".join(f"{o:4d}" for o in card5)]
    if not even:
        out += _lines([f10(wi) for wi in w], 7)
    for k, t in enumerate(tandems):
        out += _lines([f10(_num(t.inertia, f"TNDJ({k + 1})")),
                       f10(_num(t.arm, f"LWB({k + 1})")), f10(abs(px[k]))], 3)
    out += curve_cards
    d_ft = _num(v.tire_diameter, "DIAM")
    out.append(f"{_fmt_back(12.0 * d_ft, lambda t: t / 12.0, d_ft, width):>10}")
    if v.sprocket is not None:
        s = v.sprocket
        out += _lines([f10(_num(s.clearance, "SPRCL")), f10(_num(s.x, "SPROC")),
                       f10(_num(s.rate, "SPRK"))], 3)
    if v.hitch is not None:
        h = v.hitch
        out += _lines([f10(_num(h.x, "CGHT")), f10(_num(h.rate, "SRHT")),
                       f10(_num(h.damping, "DRHT"))], 3)
    return "\n".join(out) + "\n"


def write_vehicle(vehicle: Vehicle, path: str | os.PathLike, *, spaced: bool = False) -> Path:
    """Write a classic vehicle file atomically; see :func:`format_vehicle`."""
    return atomic_write_text(path, format_vehicle(vehicle, spaced=spaced))
