"""The validation hooks of the design tools and the data check (issue 7).

A designed vehicle, a tuning start (tests/test_tune.py) and the data check's vehicle go
through ``ridejax.validate.validate_vehicle``; each test hands in a vehicle that is
physically wrong for a reason worked out here by hand, and checks that the error names
the field (and the vehicle's role) instead of a run going on with it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import JEEP_WS, JEEP_X, jeep

from ridejax import cli
from ridejax.cards import write_vehicle
from ridejax.curves import PiecewiseLinear
from ridejax.datacheck import data_check
from ridejax.design import DesignSpace, check_vehicle
from ridejax.errors import InputError
from ridejax.units import INCH


def _pushing_damper_design():
    """The jeep's damper space, and a design whose wheel 1 damper pushes in rebound.

    The jeep's damper knot 1 is (-34.8 in/s, -480 lb).  At +100 lb the force has the
    rate's sign there: ``F v > 0``, the damper adds energy.
    """
    veh = jeep()
    space = DesignSpace.of(veh, vary=("damper",))
    j = space.names.index("wheel 1 damper force[1]")
    p = np.asarray(space.vector(veh), float).copy()
    assert p[j] == -480.0
    p[j] = 100.0
    return veh, space, p


def test_designed_vehicle_outside_the_physical_range_is_refused():
    veh, space, p = _pushing_damper_design()
    with pytest.raises(InputError) as e:
        space.designed(veh, p)
    assert e.value.file == "designed vehicle" and e.value.field == "wheel 1 damper"
    assert "would add energy" in str(e.value) and str(e.value).startswith("designed vehicle")
    # The starting design itself passes and comes back as apply() gives it.
    p0 = np.asarray(space.vector(veh))
    np.testing.assert_array_equal(np.asarray(space.vector(space.designed(veh, p0))), p0)


def test_designed_refuses_a_non_finite_value_by_name():
    veh, space, p = _pushing_damper_design()
    p = np.asarray(space.vector(veh), float).copy()
    p[1] = np.inf
    with pytest.raises(InputError) as e:
        space.designed(veh, p, role="tuned vehicle")
    assert e.value.field == space.names[1] == "wheel 1 damper rate[3]"
    assert e.value.file == "tuned vehicle"


def test_check_vehicle_puts_the_role_beside_the_file():
    bad = dataclasses.replace(jeep(), sprung_weight=np.asarray(-JEEP_WS))
    with pytest.raises(InputError) as e:
        check_vehicle(bad, "starting vehicle")
    assert e.value.field == "WS" and e.value.file == "starting vehicle"
    with pytest.raises(InputError) as e:
        check_vehicle(bad, "starting vehicle", file="j.veh")
    assert e.value.file == "j.veh (starting vehicle)"


def _weak_jeep():
    """The jeep on springs that top out at 20 lb (10 lb/in to 2 in, then flat).

    Hand statics (two wheels: the lever rule): the front spring carries
    ``WS/2 * 40/84 = 645 lb``, the rear ``WS/2 * 44/84 = 710 lb``; 20 lb carries
    neither, so the front spring (wheel 1, checked first) is the one named.
    """
    weak = PiecewiseLinear([0.0, 2 * INCH], [0.0, 20.0], 10.0 / INCH, 0.0)
    veh = jeep()
    return dataclasses.replace(veh, wheels=tuple(dataclasses.replace(w, spring=weak)
                                                 for w in veh.wheels))


def test_data_check_refuses_springs_that_cannot_carry_the_vehicle():
    front = JEEP_WS / 2 * (-JEEP_X[1]) / (JEEP_X[0] - JEEP_X[1])
    assert round(front) == 645
    with pytest.raises(InputError) as e:
        data_check(_weak_jeep())
    assert e.value.field == "wheel 1 spring"
    assert f"about {front:.0f} lb" in str(e.value) and "never exceeds 20 lb" in str(e.value)


def test_data_check_refuses_a_step_too_large_for_the_fastest_mode():
    # Even the slowest wheel hop (tire 8100 + spring 1716 lb/ft on 102.5 lb = 3.19 slug)
    # is sqrt(9816 / 3.19) = 55 rad/s: a 0.1 s step gives |lambda| dt = 5.5, past RK4's
    # accuracy bound of 1 (and its stability limit of 2.83).
    with pytest.raises(InputError) as e:
        data_check(jeep(), dt=0.1)
    assert e.value.field == "dt"


def test_cli_check_names_the_weak_spring_in_one_line(tmp_path, capsys):
    path = write_vehicle(_weak_jeep(), tmp_path / "weak.veh")
    assert cli.main(["check", str(path), "--no-plot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) <= 2 and "wheel 1 spring" in err[0] and "Traceback" not in "".join(err)


def test_sensitivities_refuse_a_vehicle_the_model_cannot_run():
    # The pushing damper of _pushing_damper_design, as a vehicle: refused before any run.
    from ridejax.catalog import load_terrain
    from ridejax.tune import sensitivities

    veh, space, p = _pushing_damper_design()
    bad = space.apply(veh, p)
    with pytest.raises(InputError) as e:
        sensitivities(bad, load_terrain("BUMPS3"), 10.0)
    assert e.value.field == "wheel 1 damper" and "would add energy" in str(e.value)
