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

The modules: :mod:`ridejax.asker` (asking one checked answer at a time),
:mod:`ridejax.bcret_data` (the data, its shared checks, :func:`assemble`,
:func:`classic_round`), :mod:`ridejax.bcret_dialogue` (the questions) and
:mod:`ridejax.vehicle_spec` (the TOML spec); this module holds their public names.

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

from .asker import AnswerRefused, Asker, DialogueEnded, Reject
from .bcret_data import CurveData, WheelData, assemble, classic_round
from .bcret_dialogue import DataRefused, run_dialogue
from .vehicle_spec import parse_spec, read_spec

__all__ = [
    "AnswerRefused",
    "Asker",
    "Reject",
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
