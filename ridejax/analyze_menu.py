"""BANALYZE's interactive menu (:func:`run_menu`): pick a signal, then its statistics,
PSD, histogram, plots, a CSV or the PRINT report, through an :class:`~ridejax.asker.Asker`."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from .asker import Asker, DialogueEnded, Reject
from .errors import InputError
from .run_record import RunRecord
from .signal_stats import (
    PrintReport,
    hist_lines,
    hist_summary,
    histogram,
    power_lines,
    psd_lines,
    psd_summary,
    psd_table,
    stats_lines,
    write_csv,
)
from .signals import MAX_OTHER_ITEMS, SIGNAL_HELP, Signal, other_signal, signal

__all__ = [
    "MENU",
    "run_menu",
]


# -- the interactive menu ---------------------------------------------------------------

MENU = ("OPTIONS: STOP=-1; NEW SIGNAL=0; STATISTICS=1; PSD=2; TIME PLOT=3; HISTOGRAM=4; "
        "ABSORBED POWER=5; CSV=6")


def _menu_option(text: str) -> int:
    t = text.strip()
    try:
        v = float(t)
    except ValueError:
        v = None
    if v is None or v != int(v) or not -1 <= v <= 6:
        said = f"{t!r} is not a number" if v is None else f"{t} is not one of the options"
        raise Reject(f"{said}: answer -1 (stop), 0 (new signal), 1 (statistics), 2 (PSD), "
                     "3 (time plot), 4 (histogram), 5 (absorbed power) or 6 (CSV)")
    return int(v)


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")[:60] or "signal"


def _ask_signal(a: Asker, rec: RunRecord) -> Signal | None:
    """Ask for a signal; None = STOP."""
    while True:
        try:
            text = a.input("SIGNAL ? ")
        except EOFError:
            raise DialogueEnded("SIGNAL ?") from None
        t = text.strip().lower()
        if t in ("stop", "-1", "quit", "q"):
            return None
        if t in ("?", "help", ""):
            a.out(SIGNAL_HELP)
            continue
        if t == "list":
            for k in range(1, rec.n_items + 1):
                desc, units = rec.item_name(k)
                a.out(f"  ITEM {k:3d}  {desc} ({units})")
            continue
        if t == "other":
            return _ask_other(a, rec)
        try:
            sig = signal(rec, text)
        except InputError as e:
            a.refuse("SIGNAL ? ", text, e.expected)
            continue
        a.accepted("SIGNAL ? ", text)
        return sig


def _ask_other(a: Asker, rec: RunRecord) -> Signal:
    label = a.ask("LABEL ? ", lambda s: s.strip() or _fail("a label please"))
    units = a.ask("UNITS ? ", lambda s: s.strip() or _fail("the units please (e.g. in)"))
    count = a.number(f"NUMBER OF ITEMS (1-{MAX_OTHER_ITEMS}) ? ", "items",
                     lambda v: None if 1 <= v <= MAX_OTHER_ITEMS
                     else f"1 to {MAX_OTHER_ITEMS} items", ints=True)
    terms = []
    for j in range(count):
        k, s = a.numbers(
            f"ITEM NO. & SCALE FACTOR {j + 1} ? ", 2, "item number, scale factor",
            lambda v: None if v[0] == int(v[0]) and 1 <= v[0] <= rec.n_items
            else f"the item number must be 1 to {rec.n_items} (LIST at SIGNAL shows them)")
        terms.append((int(k), s))
    return other_signal(rec, terms, label, units)


def _fail(reason: str):
    raise Reject(reason)


def _ask_file(a: Asker, what: str, default: str, check=None) -> str:
    def parse(s):
        p = s.strip() or default
        folder = Path(p).parent
        if not folder.is_dir():
            raise Reject(f"no folder {folder}")
        if check is not None:
            try:
                check(p)
            except InputError as e:
                raise Reject(str(e)) from None
        return p
    return a.ask(f"{what} [{default}] ? ", parse)


def run_menu(rec: RunRecord, report: PrintReport, input_fn: Callable[[str], str],
             output_fn: Callable[[str], None], *, fmax: float = 25.0,
             check_output: Callable[[str], None] | None = None,
             strict: bool = False) -> None:
    """The interactive BANALYZE session: signal, then options, until STOP.

    Args:
        rec: the run.
        report: the PRINT report the session writes.
        input_fn, output_fn: as for :func:`ridejax.bcret.run_dialogue`.
        fmax: highest frequency of PSD tables and plots, Hz.
        check_output: called with every plot or CSV file name answered; an
            :class:`InputError` it raises (the file is an input, or exists) asks again.
        strict: the first refused answer raises
            :class:`~ridejax.bcret.AnswerRefused` (piped answers: asking again would
            read the next line, meant for the next question).

    Raises:
        DialogueEnded: the input ended (the PRINT file is complete up to then).
    """
    from . import plotting

    a = Asker(input_fn, output_fn, strict=strict)
    for line in rec.identification():
        output_fn(line)
    output_fn(SIGNAL_HELP)
    sig = _ask_signal(a, rec)
    while sig is not None:
        report.section(sig)
        output_fn(f"SIGNAL: {sig.heading} = {sig.definition}")
        listed: set[tuple] = set()  # tables already in PRINT for this signal

        def table_once(key: tuple, lines: list[str], listed: set[tuple] = listed) -> None:
            # Asked twice (a table, then a plot, or the table again), a table goes into
            # PRINT once; the second time PRINT says where it is.
            if key in listed:
                report.add([f"{lines[0]}: the table is listed above"])
            else:
                listed.add(key)
                report.add(lines)

        while True:
            output_fn(MENU)
            opt = a.ask("OPTION ? ", _menu_option, MENU)
            if opt == -1:
                output_fn(f"PRINT FILE: {report.path}")
                return
            if opt == 0:
                break
            slug = _slug(sig.label)
            if opt == 1:
                lines = stats_lines(sig)
                for ln in lines:
                    output_fn(ln)
                report.add(lines)
            elif opt == 2:
                table = a.ask("TABLE=1 OR PLOT=2 ? ", _table_or_plot)
                f, s, df = psd_table(sig, rec.dt)
                if table == 1:
                    # TR 12413: the tabular PSD goes to PRINT only, not to the terminal.
                    table_once(("psd", fmax), psd_lines(sig, rec.dt, fmax))
                    output_fn(f"  PSD table written to {report.path} (df = {df:.4g} Hz, "
                              f"0 to {fmax:g} Hz)")
                else:
                    path = _ask_file(a, "PLOT FILE", f"psd_{slug}.png", check_output)
                    plotting.plot_signal_psd(f, s, df=df, label=sig.label, units=sig.units,
                                             title=rec.title(), path=path, fmax=fmax)
                    report.add([*psd_summary(sig, rec.dt, fmax), f"  PSD PLOT: {path}"])
                    output_fn(f"  PSD plot written to {path} (df = {df:.4g} Hz)")
            elif opt == 3:
                path = _ask_file(a, "PLOT FILE", f"time_{slug}.png", check_output)
                plotting.plot_signal(rec.t, sig.values, label=sig.label, units=sig.units,
                                     title=rec.title(), path=path)
                output_fn(f"  time plot written to {path}")
            elif opt == 4:
                table = a.ask("TABLE=1 OR PLOT=2 ? ", _table_or_plot)
                bins = a.ask("NUMBER OF BINS [20] ? ", _bins)
                lines = hist_lines(sig, bins)
                if table == 1:
                    table_once(("hist", bins), lines)
                    for ln in lines:
                        output_fn(ln)
                else:
                    edges, counts = histogram(sig, bins)
                    path = _ask_file(a, "PLOT FILE", f"hist_{slug}.png", check_output)
                    plotting.plot_signal_histogram(edges, counts, label=sig.label,
                                                   units=sig.units, title=rec.title(),
                                                   path=path)
                    report.add([*hist_summary(sig, bins), f"  HISTOGRAM PLOT: {path}"])
                    output_fn(f"  histogram plot written to {path}")
            elif opt == 5:
                try:
                    lines = power_lines(sig, rec.dt)
                except InputError as e:
                    output_fn(f"  ** refused: {e.expected}")
                    continue
                for ln in lines:
                    output_fn(ln)
                report.add(lines)
            elif opt == 6:
                path = _ask_file(a, "CSV FILE", f"{slug}.csv", check_output)
                write_csv(rec, sig, path)
                output_fn(f"  {sig.heading} written to {path}")
        sig = _ask_signal(a, rec)
    output_fn(f"PRINT FILE: {report.path}")


def _table_or_plot(s: str) -> int:
    t = s.strip().lower()
    if t in ("1", "table", "t"):
        return 1
    if t in ("2", "plot", "p"):
        return 2
    raise Reject("answer 1 (table) or 2 (plot)")


def _bins(s: str) -> int:
    t = s.strip()
    if not t:
        return 20
    try:
        v = int(t)
    except ValueError:
        raise Reject(f"{t!r} is not a whole number of bins") from None
    if not 1 <= v <= 1000:
        raise Reject("1 to 1000 bins")
    return v
