"""BANALYZE: any signal of a run, by name, and its statistics, PSD, histogram and plots.

TR 12413's post-processor read the BVRIDE binary file and let the engineer ask for a
signal "in terms he can understand", built it as a linear combination of the stored
items (Table 1), and labelled it on every output.  This module reads the ``.npz`` record
of :func:`ridejax.run.save_record` and does the same.

Signals by name (case and spacing free; ``accel``, ``vel``, ``disp``, ``pos`` abbreviate):

* ``cg vertical acceleration|velocity|displacement`` (items 1-3);
  ``cg pitch [acceleration|velocity|displacement]`` (items 4-6, rad);
* ``driver vertical ...`` and ``point X,Y vertical ...``: a point on the hull ``X``
  inches forward of and ``Y`` inches above the CG, exact rigid-body kinematics
  (displacement ``z + X sin(theta) + Y (cos(theta) - 1)``: zero in the reference
  configuration, like item 3);
* ``wheel N vertical acceleration|velocity|position`` (items 4N+3..4N+5),
  ``wheel N profile`` / ``profile under wheel N`` (item 4N+6);
* ``wheel N spring deflection`` (also ``wheel N to chassis displacement``): wheel
  position minus the suspension attachment height, jounce positive; for a tandem wheel
  the attachment is its end of the beam; ``wheel N damper velocity``: its rate (a
  tandem beam's pitch rate is not in the record and is differentiated from its pitch,
  second-order central differences); ``wheel N tire deflection``: profile minus wheel;
* ``item K``: one record item as stored; OTHER (:func:`other_signal`): up to three
  items with scale factors, a label and units, e.g. ``12*item9 - 12*item3``.

A trailing ``in inches`` (or ``(in)``) gives lengths in inches (in, in/s, in/s^2); the
default is the record's ft.  Absorbed power is computed only for a vertical
acceleration in ft/s^2, as the report warns.

**About static or absolute.**  A displacement (any signal whose units are not a rate:
ft, in, rad) is absolute, measured from the model's zero (springs and tires undeflected
on ground at 0): the jeep's CG displacement sits near -5.9 in at rest, and its mean and
RMS carry that offset.  Its statistics say so and give the static value: the signal
evaluated at the static equilibrium the run starts from (the record's ``static_q``, at
rest on the level ground under the wheels at t = 0).  A trailing ``about static`` (or
``--about-static``) subtracts it: the motion about the static position.  Rates and
accelerations are zero at static, so theirs are the same either way.

The modules: :mod:`ridejax.run_record` (the record), :mod:`ridejax.signals` (signals by
name), :mod:`ridejax.signal_stats` (statistics, PSD, histogram, absorbed power, the PRINT
report) and :mod:`ridejax.analyze_menu` (the interactive menu); this module holds their
public names.
"""

from __future__ import annotations

from .analyze_menu import run_menu
from .run_record import RunRecord
from .signal_stats import (
    PrintReport,
    absorbed_power,
    hist_lines,
    hist_summary,
    histogram,
    power_lines,
    psd_lines,
    psd_summary,
    psd_table,
    statistics,
    stats_lines,
    write_csv,
)
from .signals import SIGNAL_HELP, Signal, other_signal, parse_other, signal

__all__ = [
    "RunRecord",
    "Signal",
    "signal",
    "other_signal",
    "parse_other",
    "statistics",
    "psd_table",
    "histogram",
    "absorbed_power",
    "PrintReport",
    "SIGNAL_HELP",
    "run_menu",
    "write_csv",
    "stats_lines",
    "psd_lines",
    "psd_summary",
    "hist_lines",
    "hist_summary",
    "power_lines",
]
