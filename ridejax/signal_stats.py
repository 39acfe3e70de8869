"""A signal's statistics, PSD, histogram and absorbed power, and BANALYZE's printed
tables of them (:class:`PrintReport`, the ``*_lines`` functions)."""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._io import atomic_write_text
from .errors import InputError
from .run_record import RunRecord
from .signals import Signal, unit_text

__all__ = [
    "statistics",
    "psd_table",
    "histogram",
    "absorbed_power",
    "write_csv",
    "PrintReport",
    "reference_line",
    "stats_lines",
    "psd_lines",
    "hist_lines",
    "power_lines",
    "psd_summary",
    "hist_summary",
]


# -- processing -------------------------------------------------------------------------


def statistics(sig: Signal) -> dict:
    """``n, min, max, mean, rms`` (rms = sqrt(mean(x^2)), about zero, as in 1978)."""
    x = np.asarray(sig.values, float)
    return {"n": int(x.size), "min": float(np.min(x)), "max": float(np.max(x)),
            "mean": float(np.mean(x)), "rms": float(np.sqrt(np.mean(x * x)))}


def psd_table(sig: Signal, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """One-sided periodogram of the signal (:func:`ridejax.metrics.psd`).

    Returns:
        ``(f_hz, S, df)``: frequencies (Hz), PSD (units^2/Hz) and the frequency
        resolution ``df = 1 / (n dt)`` (Hz).  ``sum(S) * df`` is the signal's variance.
    """
    from . import metrics

    f, s = metrics.psd(np.asarray(sig.values, float), float(dt))
    n = np.asarray(sig.values).size
    return np.asarray(f, float), np.asarray(s, float), 1.0 / (n * dt)


def histogram(sig: Signal, bins: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """``(edges (bins + 1,), counts (bins,))``: equal bins from the minimum to the maximum."""
    if not 1 <= int(bins) <= 1000:
        raise InputError("1 to 1000 bins", field="bins", value=bins)
    counts, edges = np.histogram(np.asarray(sig.values, float), bins=int(bins))
    return edges, counts


def absorbed_power(sig: Signal, dt: float) -> tuple[float, float]:
    """Driver-style absorbed power of a vertical acceleration, W: (time route, PSD route).

    Raises:
        InputError: the signal is not a vertical acceleration in ft/s^2 (the weighting
            is defined for that input only; TR 12413: "the results ... will have their
            normal significance only if the signal specified represents a vertical
            acceleration in ft/sec^2").
    """
    from . import metrics

    if not (sig.vertical_acceleration and unit_text(sig.units) == "ft/s^2"):
        raise InputError(
            "a vertical acceleration in ft/s^2 for absorbed power (the weighting is "
            f"defined for that input only); this signal is {sig.label} in {sig.units}",
            field="absorbed power")
    x = np.asarray(sig.values, float)
    return (float(metrics.absorbed_power_w(x, float(dt))),
            float(metrics.absorbed_power_psd_w(x, float(dt))))


def write_csv(rec: RunRecord, sig: Signal, path: str | Path) -> Path:
    """The signal against time, ``t_s,<label> (<units>)``, written atomically."""
    head = f"t_s,{sig.heading.replace(',', ';')}"
    body = "\n".join(f"{t:.6f},{v:.10g}" for t, v in zip(rec.t, sig.values, strict=True))
    return atomic_write_text(path, f"{head}\n{body}\n")


# -- the PRINT report -------------------------------------------------------------------


class PrintReport:
    """The PRINT file: run identification, then each signal and every table asked for.

    Each signal section opens with its identification and the limited statistics
    (n, min, max, mean); the RMS is added when statistics, PSD or absorbed power ran,
    as in 1978.  The whole file is rewritten atomically after every addition, so it is
    complete up to the last option even if the session ends abruptly.  An existing PRINT
    file is appended to, as the 1978 program's PRINT file was: what it held is kept,
    and this session follows it.
    """

    def __init__(self, rec: RunRecord, path: str | Path):
        self.rec = rec
        self.path = Path(path)
        self._before = ""
        if self.path.is_file():
            try:
                old = self.path.read_text(encoding="utf-8", errors="replace")
            except OSError as e:
                raise InputError(f"a readable PRINT file to append to ({e.strerror})",
                                 file=str(self.path), field="--print") from None
            self._before = old if not old or old.endswith("\n") else old + "\n"
            if self._before:
                self._before += "\n"
        stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
        self.lines = [f"RIDEJAX ANALYZE (BANALYZE) PRINT FILE  {stamp}", "",
                      *rec.identification()]

    def section(self, sig: Signal) -> None:
        st = statistics(sig)
        self.lines += ["", "-" * 72, f"SIGNAL {sig.heading}", f"  = {sig.definition}",
                       f"  N = {st['n']}   MIN = {st['min']:.6g}   MAX = {st['max']:.6g}   "
                       f"MEAN = {st['mean']:.6g}  {sig.units}"]
        self.write()

    def add(self, lines: Sequence[str]) -> None:
        self.lines += ["", *lines]
        self.write()

    def write(self) -> Path:
        return atomic_write_text(self.path, self._before + "\n".join(self.lines) + "\n")


def reference_line(sig: Signal) -> str | None:
    """Whether a displacement's statistics are about static or absolute (None: a rate)."""
    if not sig.displacement:
        return None
    if sig.about_static:
        return (f"  ABOUT STATIC: the static value {sig.static_value:.6g} {sig.units} (at rest "
                "at the start of the run) is subtracted")
    known = ("" if sig.static_value is None else
             f"; the static value is {sig.static_value:.6g} {sig.units}")
    return (f"  ABSOLUTE: from the model's zero (springs and tires undeflected){known}; "
            f"ask '{sig.label} ABOUT STATIC' for the motion about it")


def stats_lines(sig: Signal) -> list[str]:
    st = statistics(sig)
    ref = reference_line(sig)
    return [f"STATISTICS OF {sig.heading}", *([ref] if ref else []),
            f"  NUMBER OF SAMPLES {st['n']}",
            f"  MINIMUM {st['min']:.6g}", f"  MAXIMUM {st['max']:.6g}",
            f"  MEAN    {st['mean']:.6g}", f"  RMS     {st['rms']:.6g}"]


def psd_lines(sig: Signal, dt: float, fmax: float) -> list[str]:
    f, s, df = psd_table(sig, dt)
    n = np.asarray(sig.values).size
    area = float(np.sum(s) * df)
    amp = np.sqrt(np.where((f == 0) | ((n % 2 == 0) & (f == f[-1])), 1.0, 2.0) * s * df)
    keep = f <= fmax
    lines = [f"PSD OF {sig.heading}",
             f"  periodogram, rectangular window, mean removed; {n} samples at "
             f"{1.0 / dt:.0f} Hz",
             f"  FREQUENCY RESOLUTION DF = 1/(N DT) = {df:.6g} HZ; listed 0 to {fmax:g} HZ "
             f"({int(keep.sum())} lines)",
             f"  AREA (ALL FREQUENCIES) = {area:.6g} ({sig.units})^2 = the variance "
             f"(standard deviation {math.sqrt(area):.6g} {sig.units})",
             f"  RMS {statistics(sig)['rms']:.6g} {sig.units} (about zero"
             + (", which includes the mean" if sig.displacement and not sig.about_static
                else "") + ")",
             "  AMPLITUDE: of the sine with the power of that line, sqrt(2 S df)",
             f"  {'FREQ (HZ)':>12}{'PSD (' + sig.units + ')^2/HZ':>24}"
             f"{'AMPLITUDE (' + sig.units + ')':>22}"]
    lines += [f"  {fk:12.4f}{sk:24.6e}{ak:22.6e}" for fk, sk, ak in
              zip(f[keep], s[keep], amp[keep], strict=True)]
    return lines


def hist_lines(sig: Signal, bins: int) -> list[str]:
    edges, counts = histogram(sig, bins)
    n = int(counts.sum())
    lines = [f"HISTOGRAM OF {sig.heading}: {bins} equal bins, {n} samples",
             f"  {'FROM':>14}{'TO':>14}{'COUNT':>9}{'PERCENT':>9}"]
    lines += [f"  {lo:14.6g}{hi:14.6g}{c:9d}{100.0 * c / n:9.2f}"
              for lo, hi, c in zip(edges[:-1], edges[1:], counts, strict=True)]
    return lines


def power_lines(sig: Signal, dt: float) -> list[str]:
    p_time, p_psd = absorbed_power(sig, dt)
    return [f"ABSORBED POWER OF {sig.heading}",
            f"  RMS {statistics(sig)['rms']:.6g} {sig.units}",
            f"  ABSORBED POWER = {p_time:.3f} WATTS (time-domain filter; "
            f"{p_psd:.3f} W through the PSD, the 1978 route)"]


def psd_summary(sig: Signal, dt: float, fmax: float) -> list[str]:
    """The PSD block without its table (what PRINT gets for a PSD plot)."""
    return psd_lines(sig, dt, fmax)[:6]


def hist_summary(sig: Signal, bins: int) -> list[str]:
    """The histogram heading without its table (what PRINT gets for a histogram plot)."""
    return hist_lines(sig, bins)[:1]
