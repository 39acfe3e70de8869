"""Vehicle files (TR 12413 Appendix II): the reader, and where each field was read.

:func:`parse_vehicle` reads the cards in the appendix's order into a
:class:`~ridejax.vehicle.Vehicle`; :func:`field_location` tells the physical checks on
which card and columns a field was found.  The writer is :mod:`ridejax.vehicle_writer`;
columns are :mod:`ridejax._columns`'.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import jax
import numpy as np

from ._columns import (
    Deck,
    parse_float,
    parse_int,
    read_card_text,
    read_fields,
    read_list,
    rest_blank,
)
from .curves import PiecewiseLinear, from_card
from .errors import InputError, warn
from .vehicle import CardOptions, Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

__all__ = ["parse_vehicle", "read_vehicle", "field_location", "CURVE_KINDS", "CURVE_LABELS"]


# Curve kinds in the order Appendix II reads them for each wheel (cards 8-10).
CURVE_KINDS = ("spring", "damper", "tire_spring", "tire_damper")
_COUNT = {"spring": "NOSSEG", "damper": "NODSEG", "tire_spring": "NORSEG", "tire_damper": "NORDEG"}
_OPTION = {"spring": "SPOPT", "damper": "DAMOPT", "tire_spring": "SRUBOP", "tire_damper": "DRUBOP"}
CURVE_LABELS = {"spring": "spring", "damper": "damper", "tire_spring": "tire spring",
                "tire_damper": "tire damper"}
# Card 5, 7I4: (name, allowed values or None for ">= 1").
_CARD5 = (("VELOPT", (0, 1)), ("POOPT", (0, 1)), ("SPOPT", None), ("DAMOPT", None),
          ("SRUBOP", None), ("DRUBOP", None), ("KTYPE", (0, 1)))
# A tandem wheel more than this far (ft) from pivot +- arm is reported: the printed
# F10.3 values of L, LK and LWB together are good to about 0.002 ft.
_TANDEM_TOL_FT = 0.01
# POOPT = 1 wheel weights may be printed rounded; their sum must match WU/2 this well.
_MW_REL_TOL = 1e-3


def _scalar(deck: Deck, card: int, line: str, first: int, width: int, field: str,
            kind: str = "float"):
    """The fixed-column field ``first..first+width-1`` (1-based) of ``line``."""
    parse = parse_float if kind == "float" else parse_int
    return parse(line[first - 1 : first - 1 + width], deck, card, (first, first + width - 1),
                 field)


def _require(ok: bool, deck: Deck, expected: str, card: int, cols, field: str, value) -> None:
    if not ok:
        raise deck.error(expected, card=card, columns=cols, field=field, value=value)


def _a(v: float):
    # Put, not converted: an eager jnp conversion compiles a program in a new process.
    return jax.device_put(np.float64(v))


def _plain(v):
    """NumPy scalars as Python numbers, so messages read ``0.833``, not ``np.float64(...)``."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (tuple, list)):
        return type(v)(_plain(u) for u in v)
    return v


def parse_vehicle(text: str, *, file: str = "<vehicle>") -> Vehicle:
    """Parse the text of a classic vehicle file (TR 12413 Appendix II).

    Cards, in order (the appendix's own card numbers in its text are off by one in
    places; this is the order the example file and the reading notes support):

    1. ``(6A10)`` name, columns 1-60.
    2. ``(5F10.0, 4I2)`` WS, WU (lb, whole vehicle), J (slug-ft^2), XC, YC (driver, ft);
       N, NCG, NT, NTCG in columns 51-58; the leveled flag in column 60 (1 = leveled,
       blank or 0 = not).
    3. ``(7F10.0)`` L(1..N): absolute distances CG to wheel (ft), front to rear; wheels
       1..NCG are ahead of the CG.
    4. ``(60I1)`` TNDARY, NOSSEG, NODSEG, DMPTYP, NORSEG, NORDEG, N digits each.
    5. ``(7I4)`` VELOPT, POOPT, SPOPT, DAMOPT, SRUBOP, DRUBOP, KTYPE; text after
       column 28 is ignored (the report's file has a date there).
    6. ``(7F10.0)`` MW(1..N), lb, one side: only if POOPT = 1 (else WU / 2N each).
    7. ``(3F10.0)`` TNDJ, LWB, LK per tandem, front to rear; the first NTCG tandems
       are ahead of the CG.
    8-10. ``(6F10.0)`` for each wheel, for its spring, damper, tire spring and tire
       damper with a positive segment count: slopes, intercepts, segment ends (lb/ft,
       lb, ft; lb-s/ft, lb, ft/s for dampers).  A count of 0 reuses the previous
       wheel's curve.
    11. ``(F10.0)`` DIAM, effective wheel diameter, **inches**.
    12. ``(3F10.0)`` SPRCL (ft), SPROC (ft, signed), SPRK (lb/ft): only if VELOPT = 1.
    13. ``(3F10.0)`` CGHT (ft, signed), SRHT (lb/ft), DRHT (lb-s/ft): only if KTYPE = 1.

    Lists longer than a card continue on the next card.  Text after the last field a
    card should hold is an error (only card 5 may carry more, e.g. a date), as are
    non-blank cards after the last expected one; error card numbers are line numbers.

    Checks the report implies but does not spell out: wheels strictly front to rear;
    TNDARY 1 always followed by 2 and as many 1s as NT; SPOPT..DRUBOP = 1 only when
    card 4 reads at most one curve of that kind, and DAMOPT = 2 when only some wheels
    have dampers; POOPT = 1 weights sum to WU/2 within 0.1 %.  A count of 0 on a
    damped wheel reuses the last damper curve read, skipping undamped wheels between.
    A tandem whose wheels are not at LK +- LWB (within 0.01 ft) gets a
    :class:`~ridejax.errors.ModelWarning`, not an error.

    Args:
        text: the file's contents.
        file: name used in error messages.

    Returns:
        The vehicle; ``Vehicle.options`` records how the file shared curves, so
        :func:`format_vehicle` writes the same card structure back.

    Raises:
        InputError: naming the file, card (line) number, columns and field.
    """
    deck = Deck(text, file, where=True)
    _WHERE[file] = deck.where
    while len(_WHERE) > 64:  # the last files read are enough for their error messages
        _WHERE.pop(next(iter(_WHERE)))
    for k, ln in enumerate(deck.lines):
        if "\t" in ln:
            c = ln.index("\t") + 1
            raise deck.error("spaces, not tabs (fields are read by column)", card=k + 1,
                             columns=(c, c), field="card text")

    # Card 1
    card, line = deck.next("the vehicle name (Appendix II card 1)", field="name")
    rest_blank(deck, card, line, 60, "name", "the name is columns 1-60")
    name = line[:60].strip()

    # Card 2
    card, line = deck.next("WS, WU, J, XC, YC, N, NCG, NT, NTCG (Appendix II card 2)",
                           field="WS")
    c2 = card
    ws, wu, jj, xc, yc = (
        _scalar(deck, card, line, 1 + 10 * k, 10, f) for k, f in
        enumerate(("WS", "WU", "J", "XC", "YC"))
    )
    n, ncg, nt, ntcg = (
        _scalar(deck, card, line, 51 + 2 * k, 2, f, "int") for k, f in
        enumerate(("N", "NCG", "NT", "NTCG"))
    )
    _require(not line[58:59].strip(), deck, "column 59 blank (the leveled flag is column 60)",
             card, (59, 59), "leveled flag", line[58:59])
    flag_text = line[59:60].strip()
    leveled = 0 if not flag_text else parse_int(flag_text, deck, card, (60, 60), "leveled flag")
    rest_blank(deck, card, line, 60, "leveled flag", "the leveled flag is column 60")
    _require(ws > 0, deck, "a positive sprung weight (lb)", card, (1, 10), "WS", ws)
    _require(wu > 0, deck, "a positive unsprung weight (lb)", card, (11, 20), "WU", wu)
    _require(jj > 0, deck, "a positive pitch inertia (slug-ft^2)", card, (21, 30), "J", jj)
    _require(n >= 1, deck, "at least 1 wheel per side", card, (51, 52), "N", n)
    _require(0 <= ncg <= n, deck, f"between 0 and N = {n} wheels ahead of the CG", card,
             (53, 54), "NCG", ncg)
    _require(0 <= 2 * nt <= n, deck, f"between 0 and N/2 = {n // 2} tandems", card, (55, 56),
             "NT", nt)
    _require(0 <= ntcg <= nt, deck, f"between 0 and NT = {nt} tandems ahead of the CG", card,
             (57, 58), "NTCG", ntcg)
    _require(leveled in (0, 1), deck, "1 (leveled) or 0 / blank (not leveled)", card, (60, 60),
             "leveled flag", flag_text)

    # Card 3
    ls, lwhere = read_fields(deck, n, 10, 7, "L", names=[f"L({i + 1})" for i in range(n)],
                             strict=True, what="L(1..N) (Appendix II card 3)")
    for i, (v, (cd, cols)) in enumerate(zip(ls, lwhere, strict=True)):
        _require(v >= 0, deck, "the absolute distance from the CG (ft, >= 0; NCG says which "
                 "wheels are ahead)", cd, cols, f"L({i + 1})", v)
    x = [v if i < ncg else -v for i, v in enumerate(ls)]
    for i in range(1, n):
        cd, cols = lwhere[i]
        _require(x[i] < x[i - 1], deck,
                 f"wheels front to rear (x = {x[i]:g} ft is not behind wheel {i} at "
                 f"x = {x[i - 1]:g} ft; NCG = {ncg})", cd, cols, f"L({i + 1})", ls[i])

    # Card 4
    groups = ("TNDARY", "NOSSEG", "NODSEG", "DMPTYP", "NORSEG", "NORDEG")
    names4 = [f"{g}({i + 1})" for g in groups for i in range(n)]
    digits, dwhere = read_fields(deck, 6 * n, 1, 60, "TNDARY..NORDEG", "int", names=names4,
                                 strict=True, what="TNDARY..NORDEG (Appendix II card 4)")
    col4 = {g: digits[k * n : (k + 1) * n] for k, g in enumerate(groups)}
    at4 = {g: dwhere[k * n : (k + 1) * n] for k, g in enumerate(groups)}

    def bad4(g: str, i: int, expected: str):
        cd, cols = at4[g][i]
        return deck.error(expected, card=cd, columns=cols, field=f"{g}({i + 1})",
                          value=col4[g][i])

    for g in ("TNDARY", "DMPTYP"):
        for i, v in enumerate(col4[g]):
            if v not in (0, 1, 2):
                raise bad4(g, i, "0, 1 or 2")
    tnd, dmp = col4["TNDARY"], col4["DMPTYP"]
    fronts = []
    for i, t in enumerate(tnd):
        if t == 1:
            if i + 1 >= n or tnd[i + 1] != 2:
                raise bad4("TNDARY", min(i + 1, n - 1),
                           f"2 for the wheel after the tandem front wheel {i + 1}")
            fronts.append(i)
        elif t == 2 and (i == 0 or tnd[i - 1] != 1):
            raise bad4("TNDARY", i, "2 only right after a 1 (the tandem's front wheel)")
    if len(fronts) != nt:
        raise deck.error(f"NT = {nt} tandems (card 2); TNDARY marks {len(fronts)}",
                         card=at4["TNDARY"][0][0], columns=(1, min(n, 60)), field="TNDARY",
                         value="".join(map(str, tnd)))
    counts = {kind: col4[_COUNT[kind]] for kind in CURVE_KINDS}
    for kind in CURVE_KINDS:
        g = _COUNT[kind]
        have = False
        for i, c in enumerate(counts[kind]):
            damped = kind != "damper" or dmp[i] > 0
            if kind == "damper" and not damped and c > 0:
                raise bad4(g, i, f"0 for a wheel with no damper (DMPTYP({i + 1}) = 0)")
            if damped and c == 0 and not have:
                first = "wheel 1" if kind != "damper" else "the first wheel with a damper"
                raise bad4(g, i, f"a positive segment count for {first} (0 means 'same "
                           "as the previous wheel')")
            have = have or c > 0

    # Card 5
    card, line = deck.next("VELOPT, POOPT, SPOPT, DAMOPT, SRUBOP, DRUBOP, KTYPE "
                           "(Appendix II card 5)", field="VELOPT")
    c5 = card
    opts = {}
    for k, (f, allowed) in enumerate(_CARD5):
        v = _scalar(deck, card, line, 1 + 4 * k, 4, f, "int")
        cols = (1 + 4 * k, 4 + 4 * k)
        if allowed is None:
            _require(v >= 1, deck, "1 (all wheels share one curve) or more", card, cols, f, v)
        else:
            _require(v in allowed, deck, "0 or 1", card, cols, f, v)
        opts[f] = v
    card5_names = [name5 for name5, _ in _CARD5]
    for kind in CURVE_KINDS:
        f = _OPTION[kind]
        k = card5_names.index(f)
        if opts[f] == 1 and sum(c > 0 for c in counts[kind]) > 1:
            raise deck.error(
                f"{f} = 1 only when one {CURVE_LABELS[kind]} curve is read ({_COUNT[kind]}(I) = 0 "
                "after the first); card 4 gives more: use 2", card=card,
                columns=(1 + 4 * k, 4 + 4 * k), field=f, value=opts[f])
    if opts["DAMOPT"] == 1 and 0 < sum(d > 0 for d in dmp) < n:
        raise deck.error(
            "DAMOPT = 2 when only some wheels have dampers (DMPTYP on card 4 has 0s)",
            card=card, columns=(13, 16), field="DAMOPT", value=1)

    # Card 6
    if opts["POOPT"] == 1:
        mw, mwhere = read_fields(deck, n, 10, 7, "MW", names=[f"MW({i + 1})" for i in range(n)],
                                 strict=True, what="MW(1..N) (Appendix II card 6, POOPT = 1)")
        for i, (v, (cd, cols)) in enumerate(zip(mw, mwhere, strict=True)):
            _require(v > 0, deck, "a positive wheel weight (lb)", cd, cols, f"MW({i + 1})", v)
        half = wu / 2.0
        if abs(sum(mw) - half) > _MW_REL_TOL * half:
            raise deck.error(
                f"wheel weights summing to WU/2 = {half:g} lb (WU = {wu:g} on card {c2}); "
                f"they sum to {sum(mw):g} lb", card=mwhere[0][0], field="MW",
                value=[float(v) for v in mw])
    else:
        mw = [wu / (2.0 * n)] * n

    # Card 7
    tandems = []
    for k, front in enumerate(fronts):
        vals, tw = read_fields(
            deck, 3, 10, 3, "TNDJ, LWB, LK",
            names=[f"TNDJ({k + 1})", f"LWB({k + 1})", f"LK({k + 1})"], strict=True,
            what=f"tandem {k + 1} TNDJ, LWB, LK (Appendix II card 7)")
        tj, lwb, lk = vals
        _require(tj > 0, deck, "a positive tandem inertia (slug-ft^2)", *tw[0],
                 f"TNDJ({k + 1})", tj)
        _require(lwb > 0, deck, "a positive wheel-to-pivot distance (ft)", *tw[1],
                 f"LWB({k + 1})", lwb)
        _require(lk >= 0, deck, "the absolute distance CG to pivot (ft, >= 0; NTCG says "
                 "which are ahead)", *tw[2], f"LK({k + 1})", lk)
        px = lk if k < ntcg else -lk
        off = max(abs(x[front] - (px + lwb)), abs(x[front + 1] - (px - lwb)))
        if off > _TANDEM_TOL_FT:
            warn(
                f"{file}, card {tw[0][0]}: tandem {k + 1} (wheels {front + 1}, {front + 2} "
                f"at x = {x[front]:g}, {x[front + 1]:g} ft) is not at pivot {px:g} ft "
                f"+- LWB {lwb:g} ft (off by {off:.3g} ft); the beam uses LK and LWB"
            )
        tandems.append(Tandem(front=front, inertia=_a(tj), arm=_a(lwb), pivot_x=_a(px)))

    # Cards 8-10
    last: dict[str, PiecewiseLinear | None] = dict.fromkeys(CURVE_KINDS)
    shared: dict[str, list[bool]] = {kind: [] for kind in CURVE_KINDS}
    per_wheel: list[dict[str, PiecewiseLinear | None]] = []
    for i in range(n):
        got: dict[str, PiecewiseLinear | None] = {}
        for kind in CURVE_KINDS:
            c = counts[kind][i]
            if kind == "damper" and dmp[i] == 0:
                got[kind] = None
                shared[kind].append(False)
                continue
            if c == 0:
                got[kind] = last[kind]
                shared[kind].append(True)
                continue
            label = f"wheel {i + 1} {CURVE_LABELS[kind]}"
            parts = []
            first_card = deck.pos + 1
            deck.saw(label, first_card, None)
            for part, app in (("slope", 8), ("intercept", 9), ("end", 10)):
                parts.append(read_list(
                    deck, c, 10, 6, label, names=[f"{label} {part}({j + 1})" for j in range(c)],
                    strict=True, what=f"the {label} {part}s (Appendix II card {app}, "
                    f"{_COUNT[kind]}({i + 1}) = {c})",
                    why=f"{_COUNT[kind]}({i + 1}) = {c} on card 4: {c} {part}s"))
            try:
                curve = from_card(*parts, field=label)
            except InputError as err:
                raise InputError(err.expected, file=deck.file, card=first_card,
                                 columns=err.columns, field=err.field,
                                 value=_plain(err.value)) from None
            got[kind] = last[kind] = curve
            shared[kind].append(False)
        per_wheel.append(got)

    # Card 11
    card, line = deck.next("DIAM (Appendix II card 11)", field="DIAM")
    diam = _scalar(deck, card, line, 1, 10, "DIAM")
    rest_blank(deck, card, line, 10, "DIAM", "card 11 holds DIAM only")
    _require(diam >= 0, deck, "an effective wheel diameter >= 0 (inches; 0 = no bridging)",
             card, (1, 10), "DIAM", diam)
    end_of = "DIAM (Appendix II card 11)"

    # Card 12
    sprocket = None
    if opts["VELOPT"] == 1:
        (cl, sx, sk), sw = read_fields(
            deck, 3, 10, 3, "SPRCL, SPROC, SPRK", names=["SPRCL", "SPROC", "SPRK"], strict=True,
            what="SPRCL, SPROC, SPRK (Appendix II card 12, VELOPT = 1)")
        _require(cl > 0, deck, "a positive clearance (ft)", *sw[0], "SPRCL", cl)
        _require(sk >= 0, deck, "a spring rate >= 0 (lb/ft)", *sw[2], "SPRK", sk)
        sprocket = Sprocket(clearance=_a(cl), x=_a(sx), rate=_a(sk))
        end_of = "the sprocket card (Appendix II card 12)"

    # Card 13
    hitch = None
    if opts["KTYPE"] == 1:
        (hx, hk, hd), hw = read_fields(
            deck, 3, 10, 3, "CGHT, SRHT, DRHT", names=["CGHT", "SRHT", "DRHT"], strict=True,
            what="CGHT, SRHT, DRHT (Appendix II card 13, KTYPE = 1)")
        _require(hk >= 0, deck, "a spring rate >= 0 (lb/ft)", *hw[1], "SRHT", hk)
        _require(hd >= 0, deck, "a damping rate >= 0 (lb-s/ft)", *hw[2], "DRHT", hd)
        hitch = Hitch(x=_a(hx), rate=_a(hk), damping=_a(hd))
        end_of = "the hitch card (Appendix II card 13)"

    for k in range(deck.pos, len(deck.lines)):
        if deck.lines[k].strip():
            raise deck.error(
                f"no more cards: the file ends with {end_of} (card {c5} has VELOPT = "
                f"{opts['VELOPT']}, KTYPE = {opts['KTYPE']}; or the segment counts on card 4 "
                "are too small)", card=k + 1, field="extra card",
                value=deck.lines[k].strip()[:30])

    wheels = tuple(
        Wheel(
            x=_a(x[i]),
            weight=_a(mw[i]),
            spring=per_wheel[i]["spring"],
            damper=None if per_wheel[i]["damper"] is None
            else Damper(per_wheel[i]["damper"], two_way=dmp[i] == 2),
            tire_spring=per_wheel[i]["tire_spring"],
            tire_damper=per_wheel[i]["tire_damper"],
        )
        for i in range(n)
    )
    options = CardOptions(
        spopt=opts["SPOPT"], damopt=opts["DAMOPT"], srubop=opts["SRUBOP"],
        drubop=opts["DRUBOP"], shared=tuple((kind, tuple(shared[kind])) for kind in CURVE_KINDS),
        even_split=opts["POOPT"] == 0,
    )
    try:
        return Vehicle(
            name=name, sprung_weight=_a(ws), pitch_inertia=_a(jj), driver_x=_a(xc),
            driver_y=_a(yc), wheels=wheels, tandems=tuple(tandems), sprocket=sprocket,
            hitch=hitch, tire_diameter=_a(diam / 12.0), leveled=leveled == 1, options=options,
        )
    except InputError as err:
        raise err.located(file=deck.file) from None


_WHERE: dict[str, dict] = {}


def field_location(file: str | os.PathLike | None, field: str | None
                   ) -> tuple[int | None, tuple[int, int] | None]:
    """``(card, columns)`` of a field of a vehicle file read in this process, or Nones.

    For the physical checks (:mod:`ridejax.validate`), which see the vehicle, not its
    file: ``"WS"``, ``"MW(2)"``, ``"wheel 1 tire spring"`` (its first card) ... are found
    where the reader took them; a field of a terrain file, ``"ATAB(k)"``, ``"NTER"``,
    ``"DISINC"``, by the Appendix III layout (six elevations to a card after card 1).
    """
    if file is None or field is None:
        return None, None
    m = re.fullmatch(r"ATAB\((\d+)\)", field)
    if m:
        k = int(m.group(1)) - 1
        return 2 + k // 6, (10 * (k % 6) + 1, 10 * (k % 6) + 10)
    if field in ("NTER", "DISINC") and str(file).lower().endswith(".ter"):
        return 1, ((1, 5) if field == "NTER" else (6, 15))
    where = _WHERE.get(str(file)) or {}
    if field in where:
        return where[field]
    # "wheel 1 spring curve", "wheel 2 damper (static)": the longest field it starts with.
    best = max((k for k in where if field.startswith(k + " ")), key=len, default=None)
    return where[best] if best is not None else (None, None)


def read_vehicle(path: str | os.PathLike) -> Vehicle:
    """Read a classic vehicle file (Appendix II); see :func:`parse_vehicle`."""
    p = Path(path)
    return parse_vehicle(read_card_text(p), file=str(p))
