"""Regenerate the shipped terrain catalog: ``python terrains/make_catalog.py``.

Rebuilds the discrete obstacles of TR 12413 Appendix IV (LEVELRD, BUMP6, BUMPS3, ROUND3,
ROUND6, ROUND8, ROUND12) in the Appendix III card format, deterministically.  The shapes
beyond Appendix IV's one-line descriptions and point counts are ours; README.md beside
this file lists them.  BUMPS3's bump shape is provisional: :func:`bumps3` takes it as
parameters so that a sweep against the report's Appendix I results (0.47 g peak, 0.15 g
RMS, 1.00 W at 10 mph) can build candidates, and ``--bumps3-*`` options write one.

Options: ``--out DIR`` (default: this folder), ``--check`` (write nothing; exit 1 if a
shipped file differs from what would be written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
try:
    import ridejax  # noqa: F401
except ImportError:  # a plain checkout: the package sits beside this folder
    sys.path.insert(0, str(HERE.parent))

import jax  # noqa: E402

# Before any array exists: elevations must not pass through float32 on their way out.
jax.config.update("jax_enable_x64", True)

from ridejax.cards import write_terrain_set  # noqa: E402
from ridejax.terrain import Terrain, level, semicircle, trapezoid_bumps  # noqa: E402

INCH_FT = 1.0 / 12.0
# Level ground ahead of every obstacle: the run starts with the front wheel 2 ft before
# the first point, so the wheel meets the obstacle after 7 ft on level ground.
LEAD_FT = 5.0

# The shipped BUMPS3 shape (ours; the report says only "three inch trapezoidal bumps
# spaced 31 ft apart", 190 points at 1 ft): four bumps with 2-ft ramps and a 1-ft top,
# 31 ft of level ground between them (36-ft pitch), the first 10 ft in.  The report's
# peak and P/RMS^2 fix the bump, its RMS the count (4.1 such bumps):
# studies/00_appendix_i_and_bumps3.ipynb; five bumps fit no symmetric trapezoid
# (the same notebook, section 4).
BUMPS3_SHAPE = {"ramp_ft": 2.0, "top_ft": 1.0, "first_ft": 10.0, "spacing": "gap", "count": 4}


def bumps3(*, ramp_ft: float = 2.0, top_ft: float = 3.0, first_ft: float = 10.0,
           spacing: str = "gap", apart_ft: float = 31.0, height_ft: float = 0.25,
           count: int | None = None, n_points: int = 190, spacing_ft: float = 1.0) -> Terrain:
    """BUMPS3: 3-in trapezoidal bumps 31 ft apart, 190 points at 1 ft (Appendix IV).

    Lengths in ft.  ``spacing="gap"`` reads "31 ft apart" as 31 ft of level ground
    between bumps (pitch = 31 ft + base); ``"pitch"`` as 31 ft from bump to bump.
    ``count=None`` puts as many bumps as fit whole in the 189 ft.
    """
    base = 2.0 * ramp_ft + top_ft
    if spacing not in ("gap", "pitch"):
        raise ValueError(f"spacing must be 'gap' or 'pitch', not {spacing!r}")
    pitch_ft = apart_ft + base if spacing == "gap" else apart_ft
    return trapezoid_bumps(
        height_ft, top_ft=top_ft, ramp_ft=ramp_ft, pitch_ft=pitch_ft, count=count,
        first_ft=first_ft, n_points=n_points, spacing_ft=spacing_ft,
        label=f"THREE INCH TRAPEZOIDAL BUMPS SPACED {apart_ft:g} FT APART", name="BUMPS3",
    )


def _round(name: str, height_in: int, n_points: int, word: str) -> Terrain:
    h = height_in * INCH_FT
    tail = (n_points - 1) * INCH_FT - LEAD_FT - 2 * h
    return semicircle(h, spacing_ft=INCH_FT, lead_ft=LEAD_FT, tail_ft=tail,
                      label=f"ONE {word} INCH SEMICIRCULAR BUMP", name=name)


def build(bumps3_shape: dict | None = None) -> dict[str, Terrain]:
    """Every catalog terrain by file stem."""
    shape = dict(BUMPS3_SHAPE if bumps3_shape is None else bumps3_shape)
    return {
        "LEVELRD": level(131.0, 132, label="FLAT LEVEL ROAD", name="LEVELRD"),
        "BUMP6": trapezoid_bumps(
            0.5, top_ft=1.0, ramp_ft=1.0, count=1, first_ft=LEAD_FT, n_points=190,
            spacing_ft=0.5, label="ONE 6 INCH TRAPEZOIDAL BUMP", name="BUMP6",
        ),
        "BUMPS3": bumps3(**shape),
        "ROUND3": _round("ROUND3", 3, 220, "3"),
        "ROUND6": _round("ROUND6", 6, 132, "6"),
        "ROUND8": _round("ROUND8", 8, 370, "8"),
        "ROUND12": _round("ROUND12", 12, 370, "12"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="folder to write (default: %(default)s)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if a file in --out differs")
    ap.add_argument("--bumps3-ramp-ft", type=float, default=BUMPS3_SHAPE["ramp_ft"])
    ap.add_argument("--bumps3-top-ft", type=float, default=BUMPS3_SHAPE["top_ft"])
    ap.add_argument("--bumps3-first-ft", type=float, default=BUMPS3_SHAPE["first_ft"])
    ap.add_argument("--bumps3-spacing", choices=("gap", "pitch"),
                    default=BUMPS3_SHAPE["spacing"])
    ap.add_argument("--bumps3-count", type=int, default=BUMPS3_SHAPE["count"],
                    help="number of bumps (0: as many as fit)")
    a = ap.parse_args(argv)
    shape = {"ramp_ft": a.bumps3_ramp_ft, "top_ft": a.bumps3_top_ft,
             "first_ft": a.bumps3_first_ft, "spacing": a.bumps3_spacing,
             "count": a.bumps3_count or None}
    stale = write_terrain_set(build(shape), a.out, check=a.check)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
