"""Plots: matplotlib only (imported lazily); takes results, computes no physics.

Every plot function takes an optional ``ax=`` (matplotlib Axes to draw on; a new figure
by default) and returns the figure, so a notebook can compose panels; given a ``path``
(the functions the command line uses), it writes the file instead and returns the path.
Files are written atomically (a temporary file in the same folder, then renamed), and
every axis carries its signal's label and units.  Outside Jupyter, with no backend
chosen, the Agg backend is used.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ._io import atomic_savefig


def _pyplot():
    """pyplot, on the Agg backend unless a backend was already chosen.

    A Jupyter kernel (``MPLBACKEND`` set to the inline backend) or a session that imported
    pyplot keeps its own backend, so figures show inline there.
    """
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _new_or_given(ax, **subplots):
    """``(fig, ax, owned)``: a new figure's axes, or the given axes and their figure."""
    if ax is None:
        fig, ax = _pyplot().subplots(**subplots)
        return fig, ax, True
    return ax.figure, ax, False


def _finish(fig, path, owned: bool, *, dpi: int = 110, fmt: str | None = "png"):
    """Write ``fig`` to ``path`` (atomically) and return the path; with no path, the figure.

    A figure made here is closed once written; a figure the caller's axes belong to is
    left open (the caller may draw more on it).
    """
    if path is None:
        if owned:
            fig.tight_layout()
        return fig
    if owned:
        fig.tight_layout()
        return _save_atomic(fig, path, dpi=dpi, fmt=fmt)
    return atomic_savefig(fig, path, dpi=dpi, **({} if fmt is None else {"format": fmt}))


def _save_atomic(fig, path, *, dpi: int, fmt: str | None = None) -> Path:
    """Save ``fig`` at ``path`` atomically (:func:`ridejax._io.atomic_savefig`); close it.

    ``fmt`` None takes the format from the suffix (.png, .pdf, .svg; none: PNG).
    """
    try:
        return atomic_savefig(fig, path, dpi=dpi, **({} if fmt is None else {"format": fmt}))
    finally:
        _pyplot().close(fig)


def _save_png_atomic(fig, path) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically; close the figure."""
    return _save_atomic(fig, path, dpi=110, fmt="png")


# -- BCRET data check and BANALYZE signals (ridejax check / analyze) ---------------------


def plot_data_check(t, pitch_rad, z_ft, *, title: str, verdict: str, path=None, ax=None):
    """The data check: CG pitch (deg) and CG vertical displacement (in) against time (s).

    Args:
        t, pitch_rad, z_ft: time (s), CG pitch (rad, front up), CG height change (ft).
        title, verdict: figure title and the verdict text printed under the plots.
        path: write the figure there (PNG, atomically) and return the path; None: return
            the figure.
        ax: a pair of matplotlib Axes ``(pitch, displacement)`` to draw on (default: a
            new two-panel figure).
    """
    import numpy as np

    plt = _pyplot()
    t = np.asarray(t, float)
    pitch_deg = np.degrees(np.asarray(pitch_rad, float))
    z_in = np.asarray(z_ft, float) * 12.0

    def limits(y, span, include=None):
        # A flat line should look flat: never zoom in below ``span``.
        y = y[np.isfinite(y)]
        if y.size == 0:
            return -0.5 * span, 0.5 * span
        lo, hi = float(np.min(y)), float(np.max(y))
        if include is not None:
            lo, hi = min(lo, include), max(hi, include)
        mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo) * 1.15, 0.5 * span)
        return mid - half, mid + half

    owned = ax is None
    if owned:
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    else:
        ax1, ax2 = ax
        fig = ax1.figure
    ax1.plot(t, pitch_deg, color="C0")
    ax1.axhline(0.0, color="k", lw=0.6, ls="--")
    ax1.set_ylim(*limits(pitch_deg, 0.2, include=0.0))
    ax1.set_ylabel("CG pitch, front up (deg)")
    ax1.grid(True, alpha=0.4)
    ax1.ticklabel_format(axis="y", useOffset=False)
    ax2.plot(t, z_in, color="C1")
    ax2.set_ylim(*limits(z_in, 0.5))
    ax2.set_ylabel("CG vertical displacement (in)")
    ax2.set_xlabel("time (s)")
    ax2.grid(True, alpha=0.4)
    ax2.ticklabel_format(axis="y", useOffset=False)
    if not owned:
        ax1.set_title(title, fontsize=10)
        return fig if path is None else atomic_savefig(fig, path, dpi=110, format="png")
    fig.suptitle(title, fontsize=10)
    fig.text(0.01, 0.005, verdict, fontsize=7, family="monospace", va="bottom")
    fig.tight_layout(rect=(0, 0.11, 1, 1))
    return fig if path is None else _save_png_atomic(fig, path)


def plot_signal(t, values, *, label: str, units: str, title: str, path=None, ax=None):
    """A signal against time (BANALYZE's time plot).

    ``path``: write a PNG there and return the path (None: return the figure); ``ax``:
    matplotlib Axes to draw on (default: a new figure).
    """
    import numpy as np

    fig, ax, owned = _new_or_given(ax, figsize=(7.5, 4.0))
    ax.plot(np.asarray(t, float), np.asarray(values, float), lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{label} ({units})", fontsize=8)
    ax.set_title(f"{title}\n{label}", fontsize=9)
    ax.grid(True, alpha=0.4)
    return _finish(fig, path, owned)


def plot_signal_psd(f_hz, psd, *, df: float, label: str, units: str, title: str, path=None,
                    fmax: float = 25.0, ax=None):
    """A signal's PSD (units^2/Hz) against frequency, 0 to ``fmax`` Hz, df stated.

    ``path`` and ``ax`` as :func:`plot_signal`.
    """
    import numpy as np

    f = np.asarray(f_hz, float)
    s = np.asarray(psd, float)
    keep = f <= fmax
    fig, ax, owned = _new_or_given(ax, figsize=(7.5, 4.0))
    ax.plot(f[keep], s[keep], lw=0.8)
    ax.set_xlabel(f"frequency (Hz); resolution df = {df:.4g} Hz")
    ax.set_ylabel(f"PSD ({units})^2/Hz", fontsize=8)
    ax.set_title(f"{title}\nPSD OF {label}", fontsize=9)
    ax.set_xlim(0.0, fmax)
    ax.grid(True, alpha=0.4)
    return _finish(fig, path, owned)


def plot_signal_histogram(edges, counts, *, label: str, units: str, title: str,
                          path=None, ax=None):
    """A signal's histogram: percent of samples per bin.

    ``path`` and ``ax`` as :func:`plot_signal`.
    """
    import numpy as np

    e = np.asarray(edges, float)
    c = np.asarray(counts, float)
    fig, ax, owned = _new_or_given(ax, figsize=(7.5, 4.0))
    ax.bar(e[:-1], 100.0 * c / max(c.sum(), 1.0), width=np.diff(e), align="edge",
           edgecolor="k", linewidth=0.4)
    ax.set_xlabel(f"{label} ({units})", fontsize=8)
    ax.set_ylabel("percent of samples")
    ax.set_title(f"{title}\nHISTOGRAM OF {label}", fontsize=9)
    ax.grid(True, alpha=0.4, axis="y")
    return _finish(fig, path, owned)


# -- speed-limit surfaces (ridejax surface / obstacle; ridejax.speed_limit) --------------
# Self-contained: these take ridejax.speed_limit.LimitSurface results and draw them.


_sl_pyplot = _pyplot  # the name the studies use


def _sl_save(fig, path) -> Path:
    """Save ``fig`` (format from the suffix: .png, .pdf, .svg) atomically; close it."""
    return _save_atomic(fig, path, dpi=120)


def plot_ride_limit_vs_rms(surfaces, ax=None, *, labels=None):
    """Ride-limiting speed (mph) against terrain RMS roughness (in), like TR 12413 Figs 3-4.

    Args:
        surfaces: one ``LimitSurface`` of ``kind="terrain"`` or a list of them (one line
            per vehicle).
        ax: matplotlib axes to draw on (default: a new figure's).
        labels: legend label per surface (default: the vehicle names).

    Terrains where the limit is not reached are drawn as open up-triangles at the
    highest speed run ("at least this fast"), those where it is reached below the lowest
    speed as open down-triangles at the lowest.  Returns the figure the axes belong to.
    """
    import numpy as np

    from .speed_limit import BELOW_LOWEST, NOT_REACHED, REACHED

    plt = _sl_pyplot()
    if not isinstance(surfaces, (list, tuple)):
        surfaces = [surfaces]
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, s in enumerate(surfaces):
        color = f"C{k}"
        label = labels[k] if labels is not None else s.vehicle_name
        rms = np.asarray(s.grid.rms_in, float)
        st = s.crossings.status
        v = np.asarray(s.crossings.speed_mph, float)
        order = np.argsort(rms)
        hit = [i for i in order if st[i] == REACHED]
        ax.plot(rms[hit], v[hit], "o-", color=color, label=label)
        top = [i for i in order if st[i] == NOT_REACHED]
        if top:
            ax.plot(rms[top], np.full(len(top), s.grid.speeds_mph.max()), "^", color=color,
                    mfc="none", label=f"{label}: not reached by {s.grid.speeds_mph.max():g} mph")
        low = [i for i in order if st[i] == BELOW_LOWEST]
        if low:
            ax.plot(rms[low], np.full(len(low), s.grid.speeds_mph.min()), "v", color=color,
                    mfc="none", label=f"{label}: reached below {s.grid.speeds_mph.min():g} mph")
    lim = surfaces[0].crossings.limit
    ax.set_xlabel("terrain roughness (in RMS, detrended)")
    ax.set_ylabel(f"speed at {lim:g} W absorbed power (mph)")
    ax.set_title("Ride-limiting speed vs terrain roughness", fontsize=10)
    top = max(float(s.grid.speeds_mph.max()) for s in surfaces)
    ax.set_ylim(0.0, 1.08 * top)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=7)
    return ax.figure


def plot_limit_by_roughness(result, ax=None, *, label: str | None = None, color: str = "C0"):
    """Limiting speed (mph) against RMS roughness (in) over random courses: mean and band.

    Args:
        result: a :class:`ridejax.limit_uncertainty.RoughnessLimits`.
        ax: matplotlib Axes to draw on (default: a new figure's).
        label: legend label of the mean (default: the vehicle name).
        color: the colour of this result's line, band and dots.

    Each course's speed is a dot; the level's mean a line through the levels and its
    interval (``result.method_description()``) a shaded band between them.  A course
    that never reaches the limit is an open up-triangle at the highest grid speed, one
    that reaches it below the lowest an open down-triangle at the lowest; a level with
    such a course has no mean, so the line and band skip it.  Returns the figure.
    """
    import numpy as np

    from .speed_limit import BELOW_LOWEST, NOT_REACHED

    plt = _sl_pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.5))
    label = result.vehicle_name if label is None else label
    x = np.asarray(result.rms_in, float)
    v = np.asarray(result.speeds_mph, float)
    order = np.argsort(x)
    n = result.realizations
    xs = np.repeat(x, n).reshape(v.shape)
    ok = np.isfinite(v)
    ax.plot(xs[ok], v[ok], ".", color=color, alpha=0.35, ms=4,
            label=f"one course ({n} per level)")
    top, low = float(result.grid_speeds_mph.max()), float(result.grid_speeds_mph.min())
    for which, y, mark, word in ((NOT_REACHED, top, "^", f"not reached by {top:g} mph"),
                                 (BELOW_LOWEST, low, "v", f"reached below {low:g} mph")):
        hit = np.array([[s == which for s in row] for row in result.status])
        if hit.any():
            ax.plot(xs[hit], np.full(int(hit.sum()), y), mark, color=color, mfc="none",
                    label=f"course {word}")
    m = np.asarray(result.mean_mph, float)[order]
    lo = np.asarray(result.low_mph, float)[order]
    hi = np.asarray(result.high_mph, float)[order]
    ax.fill_between(x[order], lo, hi, color=color, alpha=0.25, lw=0,
                    label=f"interval of the mean ({result.method_description()})")
    ax.errorbar(x[order], m, yerr=[m - lo, hi - m], fmt="none", ecolor=color, capsize=4,
                lw=1)  # the band between levels, the bar at each (one level: no band)
    ax.plot(x[order], m, "o-", color=color, ms=4, label=f"{label}: mean")
    ax.set_xlabel("terrain roughness (in RMS, detrended)")
    ax.set_ylabel(f"speed at {result.limit_w:g} W absorbed power (mph)")
    ax.set_title(f"Ride-limiting speed over random courses ({n} per level, seed "
                 f"{result.seed})", fontsize=10)
    ax.set_ylim(0.0, 1.08 * top)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=7)
    return ax.figure


def plot_obstacle_peaks(surface, ax=None):
    """Peak vertical acceleration (g) against speed (mph), one line per obstacle height.

    ``surface`` is a ``LimitSurface`` of ``kind="obstacle"``; the limit is a dashed line
    and each height's limiting speed a cross on it.  ``ax``: matplotlib Axes to draw on
    (default: a new figure).  Returns the figure.
    """
    import numpy as np

    from .speed_limit import REACHED, bad_runs

    plt = _sl_pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.5))
    g = surface.grid
    v = np.asarray(g.speeds_mph, float)
    # A diverged run's value means nothing: leave a gap.
    f = np.where(bad_runs(g, surface.metric), np.nan,
                 np.asarray(g.values[surface.metric], float))
    lim = surface.crossings.limit
    for i, h in enumerate(surface.heights_in):
        ax.plot(v, f[i], "-", marker=".", color=f"C{i % 10}", label=f"{h:g} in")
        if surface.crossings.status[i] == REACHED:
            ax.plot([surface.crossings.speed_mph[i]], [lim], "x", color=f"C{i % 10}", ms=8)
    ax.axhline(lim, color="k", ls="--", lw=0.8)
    which = "30 Hz low-passed " if surface.metric.endswith("30hz") else ""
    ax.set_xlabel("speed (mph)")
    ax.set_ylabel(f"driver {which}peak vertical acceleration (g)")
    ax.set_title(f"Semicircular obstacles: peak g vs speed ({lim:g} g limit)", fontsize=10)
    ax.grid(True, alpha=0.4)
    ax.legend(title="height", fontsize=7)
    return ax.figure


def plot_power_map(surface, ax=None):
    """Absorbed power (W) on the terrain x speed grid as a heat map, with the limit contour.

    Rows are the terrains sorted by RMS roughness (labelled name and RMS), columns the
    speeds; the colour scale is logarithmic; the limit (6 W) is a contour and each
    terrain's refined limiting speed a white dot; a diverged run's cell is left blank.
    ``ax``: matplotlib Axes to draw on (default: a new figure).  Returns the figure.
    """
    import numpy as np
    from matplotlib.colors import LogNorm

    from .speed_limit import REACHED, bad_runs

    plt = _sl_pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.5, 4.5))
    g = surface.grid
    order = np.argsort(np.asarray(g.rms_in, float))
    p = np.where(bad_runs(g, surface.metric), np.nan,
                 np.asarray(g.values[surface.metric], float))[order]
    v = np.asarray(g.speeds_mph, float)
    rows = np.arange(len(order))
    positive = p[np.isfinite(p) & (p > 0)]
    lo = max(float(positive.min()), 1e-3) if positive.size else 1e-3
    hi = max(float(positive.max()), lo * 10) if positive.size else 1.0
    mesh = ax.pcolormesh(v, rows, np.clip(p, lo, None), shading="nearest",
                         norm=LogNorm(vmin=lo, vmax=hi), cmap="viridis")
    plt.colorbar(mesh, ax=ax, label="absorbed power (W)")
    lim = surface.crossings.limit
    if np.nanmin(p) < lim < np.nanmax(p) and len(rows) > 1 and v.size > 1:
        ax.contour(v, rows, p, levels=[lim], colors="w", linewidths=1.5)
    for r, i in enumerate(order):
        if surface.crossings.status[i] == REACHED:
            ax.plot([surface.crossings.speed_mph[i]], [r], "o", color="w", ms=4)
    ax.set_yticks(rows)
    ax.set_yticklabels([f"{g.names[i]} ({g.rms_in[i]:.2f} in)" for i in order], fontsize=7)
    ax.set_xlabel("speed (mph)")
    ax.set_title(f"Absorbed power; white: the {lim:g} W contour and limiting speeds",
                 fontsize=10)
    return ax.figure


def plot_speed_limit_summary(terrains=None, obstacles=None, path="surface.png", *,
                             title: str | None = None, ax=None, levels=None):
    """The ``ridejax surface --plot`` figure: every panel there is data for, one file.

    Args:
        terrains: a ``LimitSurface`` of ``kind="terrain"`` (or a list: one line per
            vehicle in the limit-speed panel; the heat map shows the first), or None.
        obstacles: a ``LimitSurface`` of ``kind="obstacle"``, or None.
        path: output file; the format follows the suffix (.png, .pdf, .svg).
        title: figure title (default: the vehicle name).
        ax: a sequence of matplotlib Axes, one per panel (limit speeds and power map if
            there are terrains, the band over random courses if there are levels,
            obstacle peaks if there are obstacles); default: a new figure with a row of
            panels.
        levels: a :class:`ridejax.limit_uncertainty.RoughnessLimits` (``surface --rms``),
            drawn by :func:`plot_limit_by_roughness`, or None.

    Returns:
        The path written (atomically), or the figure when ``path`` is None.
    """
    plt = _sl_pyplot()
    ters = terrains if isinstance(terrains, (list, tuple)) else (
        [terrains] if terrains is not None else [])
    panels = ((2 if ters else 0) + (1 if levels is not None else 0)
              + (1 if obstacles is not None else 0))
    if panels == 0:
        raise ValueError("nothing to plot: give terrain, level and/or obstacle results")
    owned = ax is None
    if owned:
        fig, axes = plt.subplots(1, panels, figsize=(6.0 * panels, 4.8))
        axes = list(axes) if panels > 1 else [axes]
    else:
        axes = list(ax) if isinstance(ax, (list, tuple)) or hasattr(ax, "flat") else [ax]
        axes = list(getattr(ax, "flat", axes))
        if len(axes) != panels:
            raise ValueError(f"ax: {panels} axes needed (one per panel), got {len(axes)}")
        fig = axes[0].figure
    k = 0
    if ters:
        plot_ride_limit_vs_rms(ters, axes[0])
        plot_power_map(ters[0], axes[1])
        k = 2
    if levels is not None:
        plot_limit_by_roughness(levels, axes[k])
        k += 1
    if obstacles is not None:
        plot_obstacle_peaks(obstacles, axes[k])
    name = (ters[0] if ters else levels if levels is not None else obstacles).vehicle_name
    fig.suptitle(title or name, fontsize=11)
    return _finish(fig, path, owned, dpi=120, fmt=None)


# -- tuning (ridejax tune; ridejax.tune) ----------------------------------------------------
# Self-contained: these take ridejax.tune.TuneHistory and PiecewiseLinear curves.


def plot_tune_history(history, ax=None, *, unit: str = "W", label: str = "objective",
                      path=None):
    """Convergence of a tuning run: objective and gradient norm against step.

    Args:
        history: a :class:`ridejax.tune.TuneHistory` (``objective``, ``grad_norm``).
        ax: an axis to draw on (default: a new figure).
        unit, label: the objective's unit and name for the axis.
        path: if given, write the figure there (format from the suffix) and return the
            path; otherwise return the figure.
    """
    import numpy as np

    plt = _sl_pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
    f = np.asarray(history.objective, float)
    k = np.arange(f.size)
    ax.plot(k, f, "o-", color="C0", ms=3, label=label)
    ax.set_xlabel("step")
    ax.set_ylabel(f"{label} ({unit})", color="C0")
    ax2 = ax.twinx()
    ax2.semilogy(k, np.maximum(np.asarray(history.grad_norm, float), 1e-300), "s--",
                 color="C1", ms=3)
    ax2.set_ylabel(f"|gradient| ({unit} per typical change)", color="C1")
    ax.set_title("convergence")
    ax.grid(True, alpha=0.3)
    return _finish(ax.figure, path, fig is not None, dpi=120, fmt=None)


def plot_curve_change(before, after, ax=None, *, xlabel: str = "rate (in/s)",
                      ylabel: str = "force (lb)", x_scale: float = 12.0, span=None,
                      title: str = "", path=None):
    """A force curve before and after tuning (exact, kinked curves), knots marked.

    Args:
        before, after: :class:`ridejax.curves.PiecewiseLinear` curves.
        ax: an axis (default: a new figure).
        xlabel, ylabel: axis labels; ``x_scale`` converts the abscissa (default ft -> in,
            or ft/s -> in/s).
        span: ``(lo, hi)`` abscissa range in the curve's own unit (default: the knots
            widened by a third of their span).
        path: as :func:`plot_tune_history`.
    """
    import numpy as np

    plt = _sl_pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
    xs = np.concatenate([np.asarray(before.x, float), np.asarray(after.x, float)])
    if span is None:
        lo, hi = float(xs.min()), float(xs.max())
        pad = max(hi - lo, 1e-3) / 3.0
        span = (lo - pad, hi + pad)
    u = np.linspace(span[0], span[1], 400)
    for c, name, style in ((before, "before", "C7--"), (after, "after", "C0-")):
        ax.plot(u * x_scale, np.asarray(c(u)), style, label=name)
        ax.plot(np.asarray(c.x) * x_scale, np.asarray(c.y), style[:2] + "o", ms=4)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    ax.grid(True, alpha=0.3)
    return _finish(ax.figure, path, fig is not None, dpi=120, fmt=None)


def plot_pareto(result, ax=None, *, path=None):
    """The front between cross-country ride and obstacle peak g (:mod:`ridejax.pareto`).

    Args:
        result: a :class:`ridejax.pareto.ParetoFront`.
        ax: matplotlib Axes to draw on (default: a new figure's).
        path: if given, write the figure there (atomically) and return the path.

    Each design is a point at (mean absorbed power W, mean peak g) on the exact reference
    path (on the tune's model where the front was not verified): the non-dominated ones
    filled and joined in order of power, the dominated ones open grey circles; the
    starting design a black star; each point labelled with its weight ``w``.  The
    tune's model values are small crosses, so the two models' gap shows.  Returns the
    figure (or the path).
    """
    import numpy as np

    plt = _sl_pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 4.8))
    ver = bool(result.verified)
    x = np.asarray(result.reference_power_w if ver else result.model_power_w, float)
    y = np.asarray(result.reference_peak_g if ver else result.model_peak_g, float)
    nd = np.asarray(result.non_dominated, bool)
    where = "exact reference path" if ver else "tune's model (not verified)"
    order = np.flatnonzero(nd)[np.argsort(x[nd])]
    ax.plot(x[order], y[order], "o-", color="C0", ms=6,
            label=f"non-dominated ({int(nd.sum())} of {nd.size}), {where}")
    if (~nd).any():
        ax.plot(x[~nd], y[~nd], "o", mfc="none", mec="0.5", ms=7,
                label=f"dominated ({int((~nd).sum())})")
    if ver:
        ax.plot(result.model_power_w, result.model_peak_g, "x", color="C1", ms=4,
                label="the tune's model (smoothed; smooth peak)")
    sx = result.start_reference_power_w if ver else result.start_model_power_w
    sy = result.start_reference_peak_g if ver else result.start_model_peak_g
    ax.plot([sx], [sy], "*", color="k", ms=13, label="starting design")
    for k in range(x.size):
        ax.annotate(f"w={result.weights[k]:.2g}", (x[k], y[k]), textcoords="offset points",
                    xytext=(4, 4), fontsize=7, color="0.3")
    ax.set_xlabel(f"mean absorbed power over {len(result.courses)} course(s) x "
                  f"{len(result.speeds_mph)} speed(s) (W)")
    ax.set_ylabel(f"mean peak |a| over {len(result.heights_in)} obstacle(s) (g)")
    ax.set_title(f"{result.vehicle_name}: ride against obstacle peak ({result.size} "
                 f"designs, weighted sum, {result.steps} steps)", fontsize=9)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=7)
    return _finish(ax.figure, path, fig is not None, dpi=120, fmt=None)
