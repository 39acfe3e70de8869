"""Fixed-column fields of the 1978 card files: the only code that knows about columns.

The internal interface of the card readers and writers (:mod:`ridejax.vehicle_cards`,
:mod:`ridejax.vehicle_writer`, :mod:`ridejax.terrain_cards`).  Fields are read by their
fixed columns as the appendices give them (``F10.0`` = ten columns, ``I4`` = four, ...);
a field that is read must not be blank.  Lists longer than one card continue on the
next card, as Fortran format reversion does.  Every problem is an
:class:`~ridejax.errors.InputError` that names the file, the card, the columns and the
field.  Numbers are written back as the shortest text that reads back exactly.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

from .errors import InputError

__all__ = [
    "SPACED_COLUMNS",
    "Deck",
    "fixed",
    "format_f10",
    "f10_cards",
    "parse_float",
    "parse_int",
    "read_fields",
    "read_list",
    "read_card_text",
    "rest_blank",
]


class Deck:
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


def parse_float(text: str, deck: Deck, card: int, cols: tuple[int, int], field: str) -> float:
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


def parse_int(text: str, deck: Deck, card: int, cols: tuple[int, int], field: str) -> int:
    deck.saw(field, card, cols)
    t = text.strip()
    if not t:
        raise deck.error("an integer (field is blank)", card=card, columns=cols, field=field)
    if not _INTEGER.match(t):  # int() would also take '1_000'
        raise deck.error("an integer", card=card, columns=cols, field=field, value=t)
    return int(t)


def read_fields(
    deck: Deck,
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
    parse = parse_float if kind == "float" else parse_int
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
            rest_blank(deck, card, line, take * width, field,
                       why or f"{n} value{'s' if n != 1 else ''} in all")
    return out, where


def read_list(deck: Deck, *args, **kwargs) -> list:
    """The values of :func:`read_fields` (same arguments), without their columns."""
    return read_fields(deck, *args, **kwargs)[0]


def rest_blank(deck: Deck, card: int, line: str, col: int, field: str, why: str) -> None:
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


def fixed(v: float, d: int, bare: bool) -> str:
    """``v`` with ``d`` decimals; ``bare`` drops a fraction's leading zero (``-.833``, as
    the 1978 listings write it: one more digit in the same columns)."""
    s = f"{v:.{d}f}"
    if bare and d > 0:
        if s.startswith("0."):
            return s[1:]
        if s.startswith("-0."):
            return "-" + s[2:]
    return s


def format_f10(v: float, width: int = 10) -> str:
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
        s = fixed(v, d, False)
        if len(s) > width:
            s = fixed(v, d, bare)  # without its leading zero it may still fit
            if len(s) > width:
                break
        if float(s) == v:
            return s
    best = None
    for d in range(0, 10):
        s = fixed(v, d, bare) + ("." if d == 0 else "")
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


def f10_cards(values: Sequence[float], per_card: int) -> list[str]:
    """Right-justified F10 fields, ``per_card`` to a card."""
    lines = []
    for i in range(0, len(values), per_card):
        lines.append("".join(f"{format_f10(v):>10}" for v in values[i : i + per_card]))
    return lines


def read_card_text(path: str | os.PathLike) -> str:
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
