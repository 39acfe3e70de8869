"""Results as tables: HTML for Jupyter, pandas DataFrames and xarray Datasets.

The HTML needs nothing beyond the standard library.  The conversions need the optional
``notebook`` extra (``pip install "ridejax[notebook]"``: pandas, xarray, jupyter); without
it they raise an ImportError that says so.  Nothing here computes physics: every number
is one the result already holds, with its unit.

* :func:`ride_html` / ``RideResult._repr_html_``: the classic outputs of one run.
* :func:`runs_to_pandas` / ``RideResult.to_pandas()``: one row per run.
* :func:`grid_to_xarray` / ``SweepResult.to_xarray()`` and ``LimitSurface.to_xarray()``:
  every metric on the course x speed grid, with the limiting speed per course.
* :func:`surface_html` / ``LimitSurface._repr_html_``: the limiting speed per course.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable

__all__ = ["CLASSIC_OUTPUTS", "ride_html", "runs_to_pandas", "grid_to_xarray",
           "surface_to_pandas", "surface_html", "require"]

NOTEBOOK_EXTRA = 'pip install "ridejax[notebook]"'

CLASSIC_OUTPUTS = (
    # (attribute, what, unit, format)
    ("length_of_run_s", "length of run", "s", ".2f"),
    ("peak_g", "peak driver vertical acceleration", "g", ".3f"),
    ("peak_g_30hz", "the same after the 30 Hz low-pass", "g", ".3f"),
    ("rms_g", "RMS driver vertical acceleration", "g", ".3f"),
    ("psd_area_g", "PSD area (square root)", "g", ".3f"),
    ("absorbed_power_w", "driver absorbed power", "W", ".3f"),
    ("absorbed_power_psd_w", "the same through the PSD (1978 route)", "W", ".3f"),
)
"""The BVRIDE outputs a :class:`ridejax.RideResult` holds, with names and units."""


def require(module: str, what: str):
    """Import ``module`` (pandas, xarray) or raise an ImportError naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{what} needs {module}, which is not installed: {NOTEBOOK_EXTRA} "
                          f"(or pip install {module})") from e


def _fmt(x, spec: str) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return html.escape(str(x))
    return "&ndash;" if not math.isfinite(x) else format(x, spec)


def ride_html(result) -> str:
    """The classic outputs of one :class:`ridejax.RideResult` as a small HTML table."""
    head = (f"{html.escape(str(result.vehicle.name))} over "
            f"{html.escape(str(result.terrain.name or result.terrain.label))} at "
            f"{float(result.speed_mph):g} mph ({html.escape(str(result.method))}, "
            f"{1.0 / float(result.trajectory.dt):g} Hz samples)")
    rows = "".join(
        f"<tr><td style='text-align:left'>{what}</td>"
        f"<td style='text-align:right'>{_fmt(getattr(result, key), spec)}</td>"
        f"<td style='text-align:left'>{unit}</td></tr>"
        for key, what, unit, spec in CLASSIC_OUTPUTS)
    return (f"<table><caption style='text-align:left'>{head}</caption>"
            "<tr><th>output</th><th>value</th><th>unit</th></tr>"
            f"{rows}</table>")


def runs_to_pandas(results: Iterable):
    """One row per :class:`ridejax.RideResult`: inputs and classic outputs, units in names.

    Columns: ``vehicle``, ``terrain``, ``speed_mph``, ``method``, ``sample_rate_hz`` and
    every entry of :data:`CLASSIC_OUTPUTS` (``length_of_run_s``, ``peak_g``, ...).
    """
    pd = require("pandas", "to_pandas()")
    rows = []
    for r in results:
        s = r.summary()
        rows.append({"vehicle": s["vehicle"], "terrain": s["terrain_name"] or s["terrain"],
                     "speed_mph": float(s["speed_mph"]), "method": s["method"],
                     "sample_rate_hz": float(s["sample_rate_hz"]),
                     **{k: float(s[k]) for k, *_ in CLASSIC_OUTPUTS}})
    return pd.DataFrame(rows)


def _unit(metric: str) -> str:
    """The unit a metric's name ends with (``absorbed_power_w`` -> W, ``peak_g_30hz`` -> g)."""
    for suffix, unit in (("_w", "W"), ("_g", "g"), ("_g_30hz", "g"), ("_s", "s")):
        if metric.endswith(suffix):
            return unit
    return ""


def grid_to_xarray(grid, surface=None):
    """A :class:`ridejax.sweep.SweepResult` as an ``xarray.Dataset`` (course x speed).

    Dimensions ``course`` (the terrain names) and ``speed_mph``; one variable per metric
    (units in the names and in ``attrs["units"]``), coordinates ``rms_in`` and ``label``
    per course.  With ``surface`` (a :class:`ridejax.speed_limit.LimitSurface` of this
    grid), also ``limit_speed_mph`` and ``limit_status`` per course, ``height_in`` for
    obstacles, and the limit in the attributes.
    """
    import numpy as np

    xr = require("xarray", "to_xarray()")
    data = {}
    for k, v in grid.values.items():
        u = _unit(k)
        data[k] = (("course", "speed_mph"), np.asarray(v, float), {"units": u})
    coords = {"course": list(grid.names), "speed_mph": np.asarray(grid.speeds_mph, float),
              "rms_in": ("course", np.asarray(grid.rms_in, float), {"units": "in"}),
              "label": ("course", list(grid.labels))}
    attrs = {"dt_s": float(grid.dt), "n_steps": int(grid.n_steps), "complete": grid.complete}
    if surface is not None:
        c = surface.crossings
        data["limit_speed_mph"] = ("course", np.asarray(c.speed_mph, float), {"units": "mph"})
        data["limit_status"] = ("course", list(c.status))
        if surface.heights_in is not None:
            coords["height_in"] = ("course", np.asarray(surface.heights_in, float),
                                   {"units": "in"})
        attrs.update(vehicle=surface.vehicle_name, kind=surface.kind, metric=c.metric,
                     limit=float(c.limit), refined=bool(c.refined))
    return xr.Dataset(data, coords=coords, attrs=attrs)


def surface_to_pandas(surface):
    """The limiting speed per course of a LimitSurface as a DataFrame (one row a course)."""
    pd = require("pandas", "to_pandas()")
    g, c = surface.grid, surface.crossings
    rows = []
    for i, name in enumerate(g.names):
        row = {"course": name, "rms_in": float(g.rms_in[i])}
        if surface.heights_in is not None:
            row["height_in"] = float(surface.heights_in[i])
        row.update(limit_status=c.status[i], limit_speed_mph=float(c.speed_mph[i]))
        rows.append(row)
    return pd.DataFrame(rows)


def surface_html(surface) -> str:
    """The limiting speed per course of a LimitSurface as a small HTML table."""
    g, c = surface.grid, surface.crossings
    unit = "W" if c.metric.endswith("_w") else "g"
    lo, hi = float(min(g.speeds_mph)), float(max(g.speeds_mph))
    obstacle = surface.heights_in is not None
    rows = []
    for i, name in enumerate(g.names):
        size = (f"{float(surface.heights_in[i]):g} in high" if obstacle
                else f"{float(g.rms_in[i]):.2f} in RMS")
        rows.append(f"<tr><td style='text-align:left'>{html.escape(str(name))}</td>"
                    f"<td style='text-align:right'>{size}</td>"
                    f"<td style='text-align:left'>{html.escape(c.describe(i, lo, hi, unit))}"
                    "</td></tr>")
    head = (f"{html.escape(surface.vehicle_name)}: speed at {c.limit:g} {unit} "
            f"({html.escape(c.metric)}), grid {lo:g}-{hi:g} mph")
    return (f"<table><caption style='text-align:left'>{head}</caption>"
            "<tr><th>course</th><th>size</th><th>limiting speed</th></tr>"
            + "".join(rows) + "</table>")
