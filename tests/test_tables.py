"""Notebook display: RideResult._repr_html_, to_pandas / to_xarray, plots on given axes.

Built from hand-made results (no simulation): the conversions carry the numbers the
result holds, with units; pandas and xarray are optional (``ridejax[notebook]``), so
their tests skip without them and the error names the extra.
"""

from __future__ import annotations

import sys
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

import ridejax
from ridejax import plotting, tables
from ridejax.integrate import Trajectory
from ridejax.speed_limit import LimitSurface, crossings_on_grid
from ridejax.sweep import SweepResult

def _importable(name: str) -> bool:
    try:
        __import__(name)
    except ImportError:
        return False
    return True


HAS_PANDAS = _importable("pandas")
HAS_XARRAY = _importable("xarray")


def _result(method="rk4"):
    n = 11
    tr = Trajectory(ts=jnp.arange(n) * 1e-3, q=None, v=None, a=None, road=None,
                    driver_accel=jnp.zeros(n), valid=jnp.ones(n, bool), length_of_run=0.01,
                    speed=jnp.asarray(14.67), static_residual=jnp.asarray(0.0), dt=1e-3)
    return ridejax.RideResult(
        vehicle=ridejax.load_vehicle("m151a1"), terrain=ridejax.load_terrain("BUMPS3"),
        speed_mph=10.0, trajectory=tr, length_of_run_s=13.6364, peak_g=0.4844,
        peak_g_30hz=0.4801, rms_g=0.1479, psd_area_g=0.1479, absorbed_power_w=0.9513,
        absorbed_power_psd_w=0.9514, method=method)


def _surface(kind="terrain"):
    speeds = np.array([5.0, 10.0, 15.0])
    power = np.array([[1.0, 3.0, 5.0], [2.0, 7.0, 12.0]])
    values = {"absorbed_power_w": power, "peak_g": power / 4, "rms_g": power / 20,
              "peak_g_30hz": power / 5, "length_of_run_s": np.full((2, 3), 10.0)}
    grid = SweepResult(speeds_mph=speeds, names=["A", "B"], labels=["a", "b"],
                       rms_in=np.array([1.0, 3.0]), values=values, n_steps=100, dt=1e-3,
                       chunk_size=6, chunks_done=1, chunks_total=1, n_devices=1)
    metric, limit = ("absorbed_power_w", 6.0) if kind == "terrain" else ("peak_g", 2.5)
    c = crossings_on_grid(speeds, values[metric], limit, metric)
    return LimitSurface(vehicle_name="JEEP", kind=kind, grid=grid, crossings=c,
                        heights_in=None if kind == "terrain" else np.array([4.0, 8.0]))


def test_ride_result_html_has_every_classic_output_with_units():
    html = _result()._repr_html_()
    for what in ("length of run", "peak driver vertical acceleration", "absorbed power"):
        assert what in html
    assert "0.484" in html and "0.951" in html and ">W<" in html and ">g<" in html
    assert "BUMPS3" in html and "10 mph" in html


@pytest.mark.skipif(not HAS_PANDAS, reason="pandas not installed (ridejax[notebook])")
def test_runs_to_pandas():
    df = tables.runs_to_pandas([_result(), _result("reference")])
    assert list(df["method"]) == ["rk4", "reference"]
    assert df["absorbed_power_w"].iloc[0] == 0.9513 and df["speed_mph"].iloc[1] == 10.0
    assert _result().to_pandas().shape[0] == 1


@pytest.mark.skipif(not HAS_XARRAY, reason="xarray not installed (ridejax[notebook])")
def test_surface_to_xarray():
    s = _surface()
    ds = s.to_xarray()
    assert ds["absorbed_power_w"].dims == ("course", "speed_mph")
    assert ds["absorbed_power_w"].attrs["units"] == "W"
    assert ds["peak_g_30hz"].attrs["units"] == "g"
    np.testing.assert_array_equal(ds["absorbed_power_w"].sel(course="B").values, [2.0, 7.0, 12.0])
    assert list(ds["limit_status"].values) == list(s.crossings.status)
    assert ds.attrs["limit"] == 6.0
    assert "limit_speed_mph" not in s.grid.to_xarray()
    assert "height_in" in _surface("obstacle").to_xarray().coords


def test_conversions_without_the_extra_name_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"ridejax\[notebook\]"):
        _result().to_pandas()
    with pytest.raises(ImportError, match=r"ridejax\[notebook\]"):
        _surface().to_xarray()


def test_surface_html():
    html = _surface()._repr_html_()
    assert "not reached" in html and "MPH" in html and "3.00 in RMS" in html


def test_every_plot_takes_ax_and_returns_the_figure(tmp_path):
    plt = plotting._pyplot()
    t = np.linspace(0, 1, 50)
    s, o = _surface(), _surface("obstacle")
    curve = ridejax.load_vehicle("m151a1").wheels[0].damper.curve
    hist = SimpleNamespace(objective=np.array([3.0, 2.0, 1.5]), grad_norm=np.array([1.0, 0.5, 0.2]))
    calls = [
        lambda ax: plotting.plot_signal(t, t, label="x", units="ft", title="T", ax=ax),
        lambda ax: plotting.plot_signal_psd(t, t, df=0.1, label="x", units="ft", title="T", ax=ax),
        lambda ax: plotting.plot_signal_histogram(np.arange(4.0), np.ones(3), label="x", units="ft",
                                                  title="T", ax=ax),
        lambda ax: plotting.plot_ride_limit_vs_rms(s, ax),
        lambda ax: plotting.plot_power_map(s, ax),
        lambda ax: plotting.plot_obstacle_peaks(o, ax),
        lambda ax: plotting.plot_tune_history(hist, ax),
        lambda ax: plotting.plot_curve_change(curve, curve, ax),
    ]
    for call in calls:
        fig, ax = plt.subplots()
        assert call(ax) is fig
        assert call(None) is not fig  # a new figure of its own
        plt.close("all")
    fig, axes = plt.subplots(2, 1)
    assert plotting.plot_data_check(t, t, t, title="T", verdict="ok", ax=axes) is fig
    fig, axes = plt.subplots(1, 3)
    assert plotting.plot_speed_limit_summary(s, o, path=None, ax=axes) is fig
    plt.close("all")
    # The command line's form still writes the file and returns its path.
    p = plotting.plot_signal(t, t, label="x", units="ft", title="T", path=tmp_path / "s.png")
    assert p == tmp_path / "s.png" and p.stat().st_size > 1000
    p = plotting.plot_speed_limit_summary(s, o, tmp_path / "sum.png")
    assert p.stat().st_size > 1000
    p = plotting.plot_data_check(t, t, t, title="T", verdict="ok", path=tmp_path / "c.png")
    assert p.stat().st_size > 1000
