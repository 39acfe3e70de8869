"""Terrain files (TR 12413 Appendix III): read, write, and the catalog scripts' writer.

Card 1 ``(I5, F10.0, 5A10)``: NTER, DISINC (ft), label; cards 2 on ``(6F10.0)``: the
NTER elevations (ft).  Columns are :mod:`ridejax._columns`'; the files written read back
to the same numbers, written atomically (:mod:`ridejax._io`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ._columns import Deck, f10_cards, format_f10, parse_float, parse_int, read_card_text, read_list
from ._io import atomic_write_text
from .errors import InputError
from .terrain import Terrain

__all__ = ["parse_terrain", "read_terrain", "format_terrain", "write_terrain", "write_terrain_set"]


def parse_terrain(text: str, *, file: str = "<terrain>", name: str = "") -> Terrain:
    """Parse a terrain file's text.

    Card 1 ``(I5, F10.0, 5A10)``: NTER (columns 1-5), DISINC spacing in ft (6-15), label
    (16-65).  Cards 2 on ``(6F10.0)``: NTER elevations in ft.
    """
    deck = Deck(text, file)
    card, line = deck.next("NTER, DISINC and the label")
    nter = parse_int(line[0:5], deck, card, (1, 5), "NTER")
    if nter < 2:
        raise deck.error("at least 2 points", card=card, columns=(1, 5), field="NTER", value=nter)
    dx = parse_float(line[5:15], deck, card, (6, 15), "DISINC")
    if dx <= 0:
        raise deck.error("a positive spacing (ft)", card=card, columns=(6, 15), field="DISINC",
                         value=dx)
    label = line[15:65].strip()
    try:
        z = read_list(deck, nter, 10, 6, "ATAB")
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
    return parse_terrain(read_card_text(p), file=str(p), name=p.stem.upper())


def format_terrain(terrain: Terrain) -> str:
    """The classic text of a terrain (Appendix III)."""
    z = np.asarray(terrain.elevation, float)
    head = f"{len(z):5d}{format_f10(float(terrain.spacing)):>10}{terrain.label[:50]}"
    return "\n".join([head, *f10_cards(z.tolist(), 6)]) + "\n"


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
