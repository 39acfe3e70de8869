"""The record file's tandem beam items: pitch, pitch rate and pitch acceleration.

Checked on tests/vehicles.py's tractor (a walking-beam tandem) over a seeded random
profile: the stored rate integrates to the stored pitch, and the stored acceleration to
the stored rate, within the trapezoid rule's error bound worked out from the stored
samples themselves (an independent check of which column is which and of their units);
a file without the new keys (an older file) still loads and analyzes.
"""

from __future__ import annotations

import numpy as np
import pytest
from vehicles import random_terrain, truck_tandem_hitch

from ridejax.analyze import RunRecord
from ridejax.run import load_record, ride, save_record

KEYS = ("tandem_pitch_rad", "tandem_pitch_rate_radps", "tandem_pitch_accel_radps2")


@pytest.fixture(scope="module")
def truck_record(tmp_path_factory):
    veh = truck_tandem_hitch()
    res = ride(veh, random_terrain(1.0, length_ft=60.0), 10.0)
    path = save_record(res, tmp_path_factory.mktemp("rec") / "truck.npz")
    return veh, res, path


def _trapezoid_bound(dt: float, deriv: np.ndarray) -> float:
    """Bound on |int f dt - trapezoid sum| from samples of f' (``deriv``).

    On one step the trapezoid error is ``-1/2 int (x - a)(b - x) f''(x) dx``, at most
    ``dt^2 / 8 int |f''|``; summed, ``dt^2 / 8 TV(f')``.  The sampled total variation
    ``sum |diff(f')|`` can miss a little between samples: a factor 2.
    """
    return 2.0 * dt**2 / 8.0 * float(np.sum(np.abs(np.diff(deriv))))


def test_tandem_pitch_rate_and_acceleration_are_recorded(truck_record):
    veh, res, path = truck_record
    rec = load_record(path)
    n = rec["record"].shape[0]
    nw = veh.n_wheels
    for k in KEYS:
        assert rec[k].shape == (n, 1), k
    # The same numbers as the trajectory's tandem degree of freedom (index 2 + N).
    traj = res.trajectory
    np.testing.assert_array_equal(rec["tandem_pitch_rate_radps"][:, 0],
                                  np.asarray(traj.v)[:n, 2 + nw])
    np.testing.assert_array_equal(rec["tandem_pitch_accel_radps2"][:, 0],
                                  np.asarray(traj.a)[:n, 2 + nw])
    dt = 1.0 / float(rec["sample_rate_hz"])
    phi, rate, acc = (rec[k][:, 0] for k in KEYS)
    assert np.ptp(phi) > 1e-3  # the beam pitches (else the checks below prove nothing)
    # pitch(t) - pitch(0) = integral of the rate, at every sample
    gap = np.abs(np.concatenate([[0.0], np.cumsum(0.5 * dt * (rate[1:] + rate[:-1]))])
                 - (phi - phi[0]))
    assert float(np.max(gap)) <= _trapezoid_bound(dt, acc) + 1e-12
    # rate(t) - rate(0) = integral of the acceleration; f' = the acceleration's rate,
    # sampled as its differences / dt
    gap = np.abs(np.concatenate([[0.0], np.cumsum(0.5 * dt * (acc[1:] + acc[:-1]))])
                 - (rate - rate[0]))
    assert float(np.max(gap)) <= _trapezoid_bound(dt, np.diff(acc) / dt) + 1e-12
    # a bound that is not vacuous: well below the pitch and rate swings themselves
    assert _trapezoid_bound(dt, acc) < 1e-2 * np.ptp(phi)
    assert _trapezoid_bound(dt, np.diff(acc) / dt) < 1e-1 * np.ptp(rate)


def test_a_vehicle_without_tandems_records_empty_columns(tmp_path):
    from helpers import jeep

    from ridejax.terrain import level

    res = ride(jeep(), level(20.0, 21), 10.0)
    rec = load_record(save_record(res, tmp_path / "jeep.npz"))
    n = rec["record"].shape[0]
    assert all(rec[k].shape == (n, 0) for k in KEYS)


def test_an_older_record_without_the_new_keys_still_loads(truck_record, tmp_path):
    _, _, path = truck_record
    with np.load(path, allow_pickle=False) as f:
        old = {k: f[k] for k in f.files if k not in KEYS[1:]}
    np.savez(tmp_path / "old.npz", **old)
    rec = load_record(tmp_path / "old.npz")
    assert not set(KEYS[1:]) & set(rec)
    np.testing.assert_array_equal(rec["tandem_pitch_rad"], load_record(path)["tandem_pitch_rad"])
    assert RunRecord.load(tmp_path / "old.npz").n_wheels == 3


def test_a_static_state_saved_as_text_is_refused_naming_the_file_and_field(truck_record,
                                                                            tmp_path):
    # Found by tests/test_fuzz.py (record arrays): a text static_q reached float() and
    # raised ValueError instead of the file's InputError.
    from ridejax.errors import InputError

    _, _, path = truck_record
    arrays = dict(np.load(path))
    arrays["static_q"] = np.array("fast")
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(InputError) as e:
        RunRecord.load(bad)
    assert e.value.file == str(bad) and e.value.field == "static_q"
