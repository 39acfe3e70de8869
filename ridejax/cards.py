"""Read and write the 1978 card files: the only module that knows about columns.

Vehicle file: TR 12413 Appendix II.  Terrain file: Appendix III.  Fields are read by
their fixed columns as the appendices give them (``F10.0`` = ten columns, ``I4`` =
four, ...); a field that is read must not be blank.  Lists longer than one card
continue on the next card, as Fortran format reversion does.  Every problem is an
:class:`~ridejax.errors.InputError` that names the file, the card, the columns and the
field.

Writers produce files that these readers read back to the same numbers; outputs are
written atomically (temporary file in the same folder, then renamed).
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from . import _io
from .curves import PiecewiseLinear, from_card
from .errors import InputError, warn
from .terrain import Terrain
from .vehicle import CardOptions, Damper, Hitch, Sprocket, Tandem, Vehicle, Wheel

__all__ = [
    "parse_vehicle",
    "read_vehicle",
    "format_vehicle",
    "write_vehicle",
    "parse_terrain",
    "read_terrain",
    "format_terrain",
    "write_terrain",
    "write_terrain_set",
    "atomic_write_text",
]


# -- low-level helpers ---------------------------------------------------------------


class _Deck:
    """The lines of a card file with a cursor; errors carry the file and card number."""

    def __init__(self, text: str, file: str, *, where: bool = False):
        self.lines = text.splitlines()
        self.file = file
        self.pos = 0
        # Where each field was read, ``{field: (card, columns)}`` (vehicle files only):
        # lets a later physical check name the card (:func:`field_location`).
        self.where: dict[str, tuple[int, tuple[int, int] | None]] | None = (
            {} if where else None)

    def saw(self, field: str, card: int, cols: tuple[int, int] | None) -> None:
        if self.where is not None:
            self.where.setdefault(field, (card, cols))

    def next(self, what: str, field: str | None = None) -> tuple[int, str]:
        if self.pos >= len(self.lines):
            raise InputError(
                f"a card for {what}", file=self.file, card=self.pos + 1, field=field
            )
        self.pos += 1
        return self.pos, self.lines[self.pos - 1].rstrip("\r\n")

    def error(self, expected, *, card=None, columns=None, field=None, value=None):
        return InputError(
            expected, file=self.file, card=card, columns=columns, field=field, value=value
        )


_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([EeDd][+-]?\d+)?\Z")
_INTEGER = re.compile(r"[+-]?\d+\Z")


def _parse_float(text: str, deck: _Deck, card: int, cols: tuple[int, int], field: str) -> float:
    deck.saw(field, card, cols)
    t = text.strip()
    if not t:
        raise deck.error("a number (field is blank)", card=card, columns=cols, field=field)
    if not _NUMBER.match(t):
        # Python's float() would also take '1_000', 'inf', 'nan', 'Infinity': a card
        # holds Fortran numbers only (D exponents and a trailing '.' included).
        finite = not any(w in t.lower() for w in ("inf", "nan"))
        raise deck.error("a number" if finite else "a finite number", card=card,
                         columns=cols, field=field, value=t)
    v = float(t.replace("D", "E").replace("d", "e"))
    if not math.isfinite(v):
        raise deck.error("a finite number", card=card, columns=cols, field=field, value=t)
    return v


def _parse_int(text: str, deck: _Deck, card: int, cols: tuple[int, int], field: str) -> int:
    deck.saw(field, card, cols)
    t = text.strip()
    if not t:
        raise deck.error("an integer (field is blank)", card=card, columns=cols, field=field)
    if not _INTEGER.match(t):  # int() would also take '1_000'
        raise deck.error("an integer", card=card, columns=cols, field=field, value=t)
    return int(t)


def _read_fields(
    deck: _Deck,
    n: int,
    width: int,
    per_card: int,
    field: str,
    kind: str = "float",
    *,
    names: Sequence[str] | None = None,
    strict: bool = False,
    what: str | None = None,
    why: str | None = None,
) -> tuple[list, list[tuple[int, tuple[int, int]]]]:
    """Read ``n`` fixed-width values, ``per_card`` to a card, continuing on new cards.

    Args:
        names: the field name of each value (default ``field(i)``).
        strict: text after the last value read from a card is an error (it means the
            counts that sized the list disagree with the data).
        what: description of the card for a "missing card" error (default ``field``).
        why: the reason given when ``strict`` finds text after the last value.

    Returns:
        ``(values, where)``: the values, and each one's ``(card, (first, last column))``.
    """
    out: list = []
    where: list[tuple[int, tuple[int, int]]] = []
    parse = _parse_float if kind == "float" else _parse_int
    while len(out) < n:
        name0 = names[len(out)] if names is not None else field
        card, line = deck.next(what or field, field=name0 if names is not None else None)
        take = min(per_card, n - len(out))
        for j in range(take):
            a, b = j * width, (j + 1) * width
            idx = len(out) + 1
            if names is not None:
                name = names[idx - 1]
            else:
                name = f"{field}({idx})" if n > 1 else field
            out.append(parse(line[a:b], deck, card, (a + 1, b), name))
            where.append((card, (a + 1, b)))
        if strict:
            _rest_blank(deck, card, line, take * width, field,
                        why or f"{n} value{'s' if n != 1 else ''} in all")
    return out, where


def _read_list(deck: _Deck, *args, **kwargs) -> list:
    """The values of :func:`_read_fields` (same arguments), without their columns."""
    return _read_fields(deck, *args, **kwargs)[0]


def _rest_blank(deck: _Deck, card: int, line: str, col: int, field: str, why: str) -> None:
    """Raise unless ``line`` is blank after column ``col`` (0-based end of the last field)."""
    rest = line[col:]
    if rest.strip():
        first = col + len(rest) - len(rest.lstrip()) + 1
        raise deck.error(
            f"nothing after column {col} ({why})",
            card=card,
            columns=(first, len(line.rstrip())),
            field=field,
            value=rest.strip(),
        )


SPACED_COLUMNS = 9
"""Columns a computed number is rounded to by the spaced writer (``spaced=True``): one
blank keeps adjacent 10-column fields apart."""


def _fixed(v: float, d: int, bare: bool) -> str:
    """``v`` with ``d`` decimals; ``bare`` drops a fraction's leading zero (``-.833``, as
    the 1978 listings write it: one more digit in the same columns)."""
    s = f"{v:.{d}f}"
    if bare and d > 0:
        if s.startswith("0."):
            return s[1:]
        if s.startswith("-0."):
            return "-" + s[2:]
    return s


def _fmt_f10(v: float, width: int = 10) -> str:
    """A number in at most 10 columns, the shortest text that reads back exactly.

    Integral values keep the trailing '.' of the 1978 listings (``1716.``); a value
    that cannot be written exactly in ``width`` columns gets as many digits as fit.
    ``width`` 10: every digit the field holds.  :data:`SPACED_COLUMNS` (9): a leading
    blank that keeps the field apart from the one before it (a fraction drops its
    leading zero where that makes room, ``.83333333``).
    """
    v = float(v)
    if v == int(v) and abs(v) < 1e8 and len(f"{int(v)}.") <= width:
        return f"{int(v)}."
    bare = width < 10
    for d in range(1, 10):
        s = _fixed(v, d, False)
        if len(s) > width:
            s = _fixed(v, d, bare)  # without its leading zero it may still fit
            if len(s) > width:
                break
        if float(s) == v:
            return s
    best = None
    for d in range(0, 10):
        s = _fixed(v, d, bare) + ("." if d == 0 else "")
        if len(s) > width:
            break
        best = s
    if best is not None and float(best) != 0.0:
        return best
    for w in dict.fromkeys((width, 10)):
        for d in range(6, 0, -1):
            s = f"{v:.{d}E}"
            if len(s) <= w:
                return s
    raise ValueError(f"{v!r} does not fit in 10 columns")


def _fields(values: Sequence[float], per_card: int) -> list[str]:
    """Right-justified F10 fields, ``per_card`` to a card."""
    lines = []
    for i in range(0, len(values), per_card):
        lines.append("".join(f"{_fmt_f10(v):>10}" for v in values[i : i + per_card]))
    return lines


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder.

    An interrupted write leaves either the old file or the new one, never a part.
    (The implementation is :func:`ridejax._io.atomic_write_text`, shared by every
    writer; kept here under its original name.)
    """
    return _io.atomic_write_text(path, text)


def _read_text(path: str | os.PathLike) -> str:
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError("an existing file", file=str(p)) from None
    except IsADirectoryError:
        raise InputError("a file, not a folder", file=str(p)) from None
    except OSError as e:
        raise InputError(f"a readable file ({e.strerror})", file=str(p)) from None
    try:
        return data.decode("ascii")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise InputError("plain ASCII text (a card file)", file=str(p), card=line) from None


# -- terrain files (Appendix III) ------------------------------------------------------


def parse_terrain(text: str, *, file: str = "<terrain>", name: str = "") -> Terrain:
    """Parse a terrain file's text.

    Card 1 ``(I5, F10.0, 5A10)``: NTER (columns 1-5), DISINC spacing in ft (6-15), label
    (16-65).  Cards 2 on ``(6F10.0)``: NTER elevations in ft.
    """
    deck = _Deck(text, file)
    card, line = deck.next("NTER, DISINC and the label")
    nter = _parse_int(line[0:5], deck, card, (1, 5), "NTER")
    if nter < 2:
        raise deck.error("at least 2 points", card=card, columns=(1, 5), field="NTER", value=nter)
    dx = _parse_float(line[5:15], deck, card, (6, 15), "DISINC")
    if dx <= 0:
        raise deck.error("a positive spacing (ft)", card=card, columns=(6, 15), field="DISINC",
                         value=dx)
    label = line[15:65].strip()
    try:
        z = _read_list(deck, nter, 10, 6, "ATAB")
    except InputError as e:
        # The list ran out (no more cards, or blank fields to the end of the file):
        # NTER promises more points than the file has.
        ran_out = "a card for" in e.expected or (
            "field is blank" in e.expected
            and not "".join(deck.lines[e.card - 1][e.columns[0] - 1 :].split())
            and not any(ln.strip() for ln in deck.lines[e.card :])
        )
        if ran_out:
            have = sum(
                1
                for ln in deck.lines[1:]
                for j in range(6)
                if ln[j * 10 : (j + 1) * 10].strip()
            )
            raise deck.error(
                f"NTER = {nter} elevations, found about {have}", card=1, columns=(1, 5),
                field="NTER", value=nter,
            ) from None
        raise
    last = deck.lines[deck.pos - 1]
    used = (nter - 1) % 6 + 1
    if last[10 * used : 60].strip():
        first = 10 * used + len(last[10 * used :]) - len(last[10 * used :].lstrip()) + 1
        raise deck.error(
            f"no more elevations after the {nter}th on card {deck.pos} (NTER may be too "
            "small)", card=deck.pos, columns=(first, 60), field="NTER", value=nter,
        )
    extra = [ln for ln in deck.lines[deck.pos :] if ln.strip()]
    if extra:
        raise deck.error(
            f"no cards after the {nter} elevations (NTER may be too small)",
            card=deck.pos + 1, field="NTER", value=nter,
        )
    return Terrain(np.asarray(z), dx, label=label, name=name)


def read_terrain(path: str | os.PathLike) -> Terrain:
    """Read a classic terrain file (Appendix III).  The name is the file's stem."""
    p = Path(path)
    return parse_terrain(_read_text(p), file=str(p), name=p.stem.upper())


def format_terrain(terrain: Terrain) -> str:
    """The classic text of a terrain (Appendix III)."""
    z = np.asarray(terrain.elevation, float)
    head = f"{len(z):5d}{_fmt_f10(float(terrain.spacing)):>10}{terrain.label[:50]}"
    return "\n".join([head, *_fields(z.tolist(), 6)]) + "\n"


def write_terrain(terrain: Terrain, path: str | os.PathLike) -> Path:
    """Write a terrain file atomically."""
    return atomic_write_text(path, format_terrain(terrain))


def write_terrain_set(terrains: Mapping[str, Terrain], folder: str | os.PathLike, *,
                      check: bool = False,
                      describe: Callable[[Terrain], str] | None = None) -> list[str]:
    """Write a set of terrain files, or check that the files on disk are that set.

    What the catalog scripts (``terrains/make_catalog.py``, ``make_random.py``) do.

    Args:
        terrains: ``{file stem: terrain}``; each goes to ``folder/<stem>.ter``.
        folder: the folder (created when writing).
        check: write nothing; compare each file's text with what would be written.
        describe: when writing, the text printed after ``"<path>: "`` for each file
            (default: points, spacing and label).

    Returns:
        With ``check``, the names of the files that differ or are missing (also printed
        on stderr, ``out of date: ...``); else ``[]``.
    """
    folder = Path(folder)
    if describe is None:
        def describe(t: Terrain) -> str:
            return f"{t.n_points} points at {float(t.spacing):.6g} ft, {t.label}"
    if not check:
        folder.mkdir(parents=True, exist_ok=True)
    stale = []
    for stem, terrain in terrains.items():
        path = folder / f"{stem}.ter"
        if check:
            have = path.read_text() if path.is_file() else None
            if have != format_terrain(terrain):
                stale.append(path.name)
        else:
            write_terrain(terrain, path)
            print(f"{path}: {describe(terrain)}")
    if stale:
        print("out of date: " + ", ".join(stale), file=sys.stderr)
    return stale


# -- vehicle files (Appendix II) -------------------------------------------------------

# Curve kinds in the order Appendix II reads them for each wheel (cards 8-10).
_KINDS = ("spring", "damper", "tire_spring", "tire_damper")
_COUNT = {"spring": "NOSSEG", "damper": "NODSEG", "tire_spring": "NORSEG", "tire_damper": "NORDEG"}
_OPTION = {"spring": "SPOPT", "damper": "DAMOPT", "tire_spring": "SRUBOP", "tire_damper": "DRUBOP"}
_LABEL = {"spring": "spring", "damper": "damper", "tire_spring": "tire spring",
          "tire_damper": "tire damper"}
# Card 5, 7I4: (name, allowed values or None for ">= 1").
_CARD5 = (("VELOPT", (0, 1)), ("POOPT", (0, 1)), ("SPOPT", None), ("DAMOPT", None),
          ("SRUBOP", None), ("DRUBOP", None), ("KTYPE", (0, 1)))
# A tandem wheel more than this far (ft) from pivot +- arm is reported: the printed
# F10.3 values of L, LK and LWB together are good to about 0.002 ft.
_TANDEM_TOL_FT = 0.01
# POOPT = 1 wheel weights may be printed rounded; their sum must match WU/2 this well.
_MW_REL_TOL = 1e-3


def _scalar(deck: _Deck, card: int, line: str, first: int, width: int, field: str,
            kind: str = "float"):
    """The fixed-column field ``first..first+width-1`` (1-based) of ``line``."""
    parse = _parse_float if kind == "float" else _parse_int
    return parse(line[first - 1 : first - 1 + width], deck, card, (first, first + width - 1),
                 field)


def _require(ok: bool, deck: _Deck, expected: str, card: int, cols, field: str, value) -> None:
    if not ok:
        raise deck.error(expected, card=card, columns=cols, field=field, value=value)


def _a(v: float):
    return jnp.asarray(v, dtype=float)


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
    deck = _Deck(text, file, where=True)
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
    _rest_blank(deck, card, line, 60, "name", "the name is columns 1-60")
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
    leveled = 0 if not flag_text else _parse_int(flag_text, deck, card, (60, 60), "leveled flag")
    _rest_blank(deck, card, line, 60, "leveled flag", "the leveled flag is column 60")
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
    ls, lwhere = _read_fields(deck, n, 10, 7, "L", names=[f"L({i + 1})" for i in range(n)],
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
    digits, dwhere = _read_fields(deck, 6 * n, 1, 60, "TNDARY..NORDEG", "int", names=names4,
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
    counts = {kind: col4[_COUNT[kind]] for kind in _KINDS}
    for kind in _KINDS:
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
    for kind in _KINDS:
        f = _OPTION[kind]
        k = card5_names.index(f)
        if opts[f] == 1 and sum(c > 0 for c in counts[kind]) > 1:
            raise deck.error(
                f"{f} = 1 only when one {_LABEL[kind]} curve is read ({_COUNT[kind]}(I) = 0 "
                "after the first); card 4 gives more: use 2", card=card,
                columns=(1 + 4 * k, 4 + 4 * k), field=f, value=opts[f])
    if opts["DAMOPT"] == 1 and 0 < sum(d > 0 for d in dmp) < n:
        raise deck.error(
            "DAMOPT = 2 when only some wheels have dampers (DMPTYP on card 4 has 0s)",
            card=card, columns=(13, 16), field="DAMOPT", value=1)

    # Card 6
    if opts["POOPT"] == 1:
        mw, mwhere = _read_fields(deck, n, 10, 7, "MW", names=[f"MW({i + 1})" for i in range(n)],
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
        vals, tw = _read_fields(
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
    last: dict[str, PiecewiseLinear | None] = dict.fromkeys(_KINDS)
    shared: dict[str, list[bool]] = {kind: [] for kind in _KINDS}
    per_wheel: list[dict[str, PiecewiseLinear | None]] = []
    for i in range(n):
        got: dict[str, PiecewiseLinear | None] = {}
        for kind in _KINDS:
            c = counts[kind][i]
            if kind == "damper" and dmp[i] == 0:
                got[kind] = None
                shared[kind].append(False)
                continue
            if c == 0:
                got[kind] = last[kind]
                shared[kind].append(True)
                continue
            label = f"wheel {i + 1} {_LABEL[kind]}"
            parts = []
            first_card = deck.pos + 1
            deck.saw(label, first_card, None)
            for part, app in (("slope", 8), ("intercept", 9), ("end", 10)):
                parts.append(_read_list(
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
    _rest_blank(deck, card, line, 10, "DIAM", "card 11 holds DIAM only")
    _require(diam >= 0, deck, "an effective wheel diameter >= 0 (inches; 0 = no bridging)",
             card, (1, 10), "DIAM", diam)
    end_of = "DIAM (Appendix II card 11)"

    # Card 12
    sprocket = None
    if opts["VELOPT"] == 1:
        (cl, sx, sk), sw = _read_fields(
            deck, 3, 10, 3, "SPRCL, SPROC, SPRK", names=["SPRCL", "SPROC", "SPRK"], strict=True,
            what="SPRCL, SPROC, SPRK (Appendix II card 12, VELOPT = 1)")
        _require(cl > 0, deck, "a positive clearance (ft)", *sw[0], "SPRCL", cl)
        _require(sk >= 0, deck, "a spring rate >= 0 (lb/ft)", *sw[2], "SPRK", sk)
        sprocket = Sprocket(clearance=_a(cl), x=_a(sx), rate=_a(sk))
        end_of = "the sprocket card (Appendix II card 12)"

    # Card 13
    hitch = None
    if opts["KTYPE"] == 1:
        (hx, hk, hd), hw = _read_fields(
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
        drubop=opts["DRUBOP"], shared=tuple((kind, tuple(shared[kind])) for kind in _KINDS),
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
    return parse_vehicle(_read_text(p), file=str(p))


# -- writing ---------------------------------------------------------------------------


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
    read back to ``v`` itself, only to the stored value.  Else :func:`_fmt_f10`.
    """
    for d in range(0, 10):
        s = f"{v:.{d}f}" + ("." if d == 0 else "")
        if len(s) > width:
            s = _fixed(v, d, width < 10)
            if len(s) > width:
                break
        if back(float(s)) == target:
            return s
    return _fmt_f10(v, width)


def _short(v: float, tol: float, width: int = 10) -> str:
    """The shortest fixed-point text within ``tol`` of ``v`` in ``width`` columns (else
    :func:`_fmt_f10`)."""
    for d in range(0, 10):
        s = f"{v:.{d}f}" + ("." if d == 0 else "")
        if len(s) > width:
            s = _fixed(v, d, width < 10)  # without its leading zero it may still fit
            if len(s) > width:
                break
        if abs(float(s) - v) <= tol:
            return "0." if float(s) == 0.0 else s
    return _fmt_f10(v, width)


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
    collinear ones exact; then every value by :func:`_fmt_f10`, as close as the format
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
                et.append(_fmt_f10(float(f"{e[j]:.6g}"), width))
            else:
                et.append(_fmt_f10(e[j], width))
        return st, ct, et

    def printed(width: int):
        # BCRET's own listing (Appendix I): segment ends F10.3 (.833, 1.200), which the
        # reader snaps back to where the lines meet.  Taken only when it does so exactly.
        st, ct, et = short(width)
        for j in range(n - 1):
            if sc_differ(st, j):
                et[j] = _fmt_f10(round(float(e[j]), 3), width)
        return st, ct, et

    def sc_differ(st, j):
        return float(st[j]) != float(st[j + 1])

    def full(width: int):
        return tuple([_fmt_f10(v, width) for v in a] for a in (s, c, e))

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
        return _fmt_f10(value, width)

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
    counts = {kind: [0] * n for kind in _KINDS}
    explicit = dict.fromkeys(_KINDS, 0)
    carried: dict[str, tuple | None] = dict.fromkeys(_KINDS)
    curve_cards: list[str] = []
    for i, wh in enumerate(v.wheels):
        for kind in _KINDS:
            if kind == "damper":
                curve = None if wh.damper is None else wh.damper.curve
            else:
                curve = getattr(wh, kind)
            if curve is None:
                continue
            label = f"wheel {i + 1} {_LABEL[kind]}"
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
             *(_option(kind, given[kind], explicit[kind]) for kind in _KINDS),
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
