"""The report's Appendix I run, and the convergence of the default step and sample rate.

Expectations from TR 12413: the test jeep over BUMPS3 at 10 mph printed a 13.6 s run,
0.47 g peak, 0.15 g RMS and 1.00 W.
"""

import dataclasses

import numpy as np
import pytest

import ridejax

REPORT = {"length_of_run_s": 13.6, "peak_g": 0.47, "rms_g": 0.15, "absorbed_power_w": 1.00}


@pytest.fixture(scope="module")
def jeep():
    return ridejax.load_vehicle("m151a1")


@pytest.fixture(scope="module")
def appendix_i(jeep):
    return ridejax.ride(jeep, ridejax.load_terrain("BUMPS3"), 10.0)


def test_length_of_run(appendix_i):
    assert round(appendix_i.length_of_run_s, 1) == REPORT["length_of_run_s"]


def test_rms_reproduced(appendix_i):
    # RMS is the figure least sensitive to the unknown bump shape (0.13-0.19 g over the
    # plausible trapezoids): 10 % is the tolerance.
    assert abs(appendix_i.rms_g - REPORT["rms_g"]) / REPORT["rms_g"] < 0.10


def test_peak_and_power_reproduced(appendix_i):
    # 10 % is the issue's tolerance.  BUMPS3's shape is not given: the shipped
    # reconstruction (four 2/1/2-ft trapezoids, terrains/README.md) was chosen because a
    # single bump's peak and P/RMS^2 match the report's (studies/00_appendix_i_and_bumps3.ipynb), not tuned to pass.
    assert abs(appendix_i.peak_g - REPORT["peak_g"]) / REPORT["peak_g"] < 0.10
    assert abs(appendix_i.absorbed_power_w - REPORT["absorbed_power_w"]) < 0.10


def test_psd_area_equals_rms(appendix_i):
    # The report prints PSD area = RMS (0.15, 0.15; 0.38, 0.38): Parseval on a record
    # that starts and ends at rest (mean ~ 0).
    assert abs(appendix_i.psd_area_g - appendix_i.rms_g) < 0.005


def test_two_absorbed_power_routes_agree(appendix_i):
    # Time-domain filter vs PSD: they differ only by end effects and the sample hold.
    r = appendix_i
    assert abs(r.absorbed_power_w - r.absorbed_power_psd_w) / r.absorbed_power_psd_w < 0.01


def test_halving_step_changes_metrics_below_1e_4(jeep, appendix_i):
    # RK4's error falls as dt^4: at the 1 ms step the three figures are converged to the
    # README's "< 1e-4 relative" (measured: 1.0e-5 peak, 2.6e-5 RMS, 8.5e-5 power).
    fine = ridejax.ride(jeep, ridejax.load_terrain("BUMPS3"), 10.0, dt=0.5e-3)
    for key in ("peak_g", "rms_g", "absorbed_power_w"):
        a, b = getattr(appendix_i, key), getattr(fine, key)
        assert abs(a - b) / abs(b) < 1e-4, key


def test_peak_converged_in_sample_rate(jeep):
    # The README: on ROUND6 at 8 mph the peak moves 0.02 % from 1 kHz to 2 kHz sampling,
    # and a 100 Hz record (every tenth sample) reads it 0-30 % low, by where its samples
    # fall: the peak is a property of the sampled signal, so the sample rate is part of it.
    ter = ridejax.load_terrain("ROUND6")
    coarse = ridejax.ride(jeep, ter, 8.0)
    fine = ridejax.ride(jeep, ter, 8.0, dt=0.5e-3)
    assert round(100 * abs(coarse.peak_g - fine.peak_g) / fine.peak_g, 2) == 0.02
    tr = coarse.trajectory
    a = np.abs(np.asarray(tr.driver_accel)[np.asarray(tr.valid)])
    low = [100 * (1 - a[k::10].max() / a.max()) for k in range(10)]
    assert round(min(low)) == 0 and round(max(low)) == 30, low


def test_leveled_flag_is_read_and_vehicle_starts_at_rest(jeep):
    lev = dataclasses.replace(jeep, leveled=True)
    res = ridejax.ride(lev, ridejax.load_terrain("LEVELRD"), 5.0)
    assert res.peak_g < 1e-6
