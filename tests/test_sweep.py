"""Batched runs (ridejax.sweep): batch == single run, no recompilation, chunks, devices.

Speeds here are "generic" (not round numbers) on purpose.  At a round speed on a
1/12 ft bridged table, RK4 stage positions land exactly on table points; the road
rate there is the slope of whichever segment rounding picks, and two differently
compiled graphs of the same arithmetic (XLA reassociates ``speed * t``) can pick
different ones, which moves the metrics by ~1e-5 relative.  That is a property of the
piecewise-linear road in ``integrate``, not of batching; away from exact ties the
batch agrees with a single run to rounding.
"""

import json
import os
import subprocess
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import REPO

from ridejax import sweep as sw
from ridejax.catalog import load_vehicle
from ridejax.errors import InputError
from ridejax.integrate import make_road, simulate, steps_for
from ridejax.roughness import random_profile
from ridejax.terrain import profile_at
from ridejax.units import MPH

VEH = load_vehicle("m151a1")
# Two terrains of different lengths and spacings (so different bridged table lengths
# and spacings), three generic speeds.
TERRAINS = [
    random_profile(2.0, seed=1, n_points=41, spacing_ft=1.0),
    random_profile(3.0, seed=2, n_points=61, spacing_ft=0.5),
]
SPEEDS = np.array([7.31234567, 11.7654321, 16.0987654])
CHUNK = 4  # 6 runs: two chunks, the second padded by repeating its last run

# Rounding only: every metric is a sum or max over a few thousand float64 samples of a
# trajectory computed in a differently compiled (vmapped) graph; 1e-12 relative leaves
# three orders of magnitude over the ~1e-15 observed.
RTOL = 1e-12


@pytest.fixture(scope="module")
def grid():
    return sw.sweep(VEH, TERRAINS, SPEEDS, chunk_size=CHUNK)


_single = eqx.filter_jit(simulate)


def test_each_batch_element_equals_the_run_alone(grid):
    assert grid.chunks_total == 2 and grid.chunk_size == CHUNK and grid.complete
    # The longest run (slowest speed, longest terrain) sets n_steps; every run is shorter.
    assert grid.n_steps == max(steps_for(VEH, make_road(VEH, t), SPEEDS[0] * MPH)
                               for t in TERRAINS)
    for i, t in enumerate(TERRAINS):
        road = make_road(VEH, t)
        for j, v in enumerate(SPEEDS):
            speed = jnp.asarray(v * MPH)
            # Alone, as a user calls it (eagerly: the block kernel, the step count a
            # runtime value), with the batch's n_steps ...
            runs = [simulate(VEH, road, speed, n_steps=grid.n_steps)]
            # ... and, for two of them, with the run's own minimal n_steps.
            if (i, j) in ((0, 2), (1, 0)):
                runs.append(simulate(VEH, road, speed))
            for alone in runs:
                m = sw.ride_metrics(alone)
                for k in sw.METRICS:
                    np.testing.assert_allclose(grid[k][i, j], float(m[k]), rtol=RTOL, atol=0,
                                               err_msg=f"{k} terrain {i} speed {v}")


def test_padding_after_a_run_does_not_change_it(grid):
    # Causality of the scan: the same run with more steps has the same first samples,
    # bit for bit, and its metrics (masked) are the run's own.
    road = make_road(VEH, TERRAINS[1])
    speed = jnp.asarray(SPEEDS[1] * MPH)
    n = steps_for(VEH, road, speed)
    short = _single(VEH, road, speed, n_steps=n)
    long = _single(VEH, road, speed, n_steps=grid.n_steps)
    assert grid.n_steps > n + 1000
    np.testing.assert_array_equal(np.asarray(long.driver_accel)[:n],
                                  np.asarray(short.driver_accel))
    assert int(long.valid.sum()) == int(short.valid.sum()) == n
    a, b = sw.ride_metrics(short), sw.ride_metrics(long)
    for k in sw.METRICS:
        np.testing.assert_allclose(float(b[k]), float(a[k]), rtol=RTOL, atol=0)


def test_no_recompilation_when_only_values_change(grid):
    before = sw.trace_count()
    # Other speeds, other terrain values (same shapes), another vehicle value.
    others = [random_profile(1.0, seed=9, n_points=41, spacing_ft=1.0),
              random_profile(4.0, seed=8, n_points=61, spacing_ft=0.5)]
    heavier = eqx.tree_at(lambda v: v.sprung_weight, VEH, VEH.sprung_weight * 1.1)
    a = sw.sweep(VEH, others, SPEEDS + 0.5, chunk_size=CHUNK, n_steps=grid.n_steps)
    b = sw.sweep(heavier, TERRAINS, SPEEDS * 1.2, chunk_size=CHUNK, n_steps=grid.n_steps)
    assert sw.trace_count() == before
    assert a.complete and b.complete
    assert not np.allclose(a["absorbed_power_w"], grid["absorbed_power_w"])


def test_ctrl_c_keeps_the_finished_chunks(grid):
    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(sw.SweepInterrupted) as e:
        sw.sweep(VEH, TERRAINS, SPEEDS, chunk_size=CHUNK, progress=stop)
    part = e.value.partial
    assert (part.chunks_done, part.chunks_total) == (1, 2) and not part.complete
    p = part["absorbed_power_w"].ravel()
    # The first chunk holds the longest runs (runs are made longest first): CHUNK of
    # them are kept, equal to the whole grid's, and the rest are NaN.
    done = np.isfinite(p)
    assert done.sum() == CHUNK
    np.testing.assert_array_equal(p[done], grid["absorbed_power_w"].ravel()[done])
    steps = np.array([[steps_for(VEH, make_road(VEH, t), v * MPH) for v in SPEEDS]
                      for t in TERRAINS]).ravel()
    assert steps[done].min() >= steps[~done].max()


def test_padded_terrain_is_the_same_ground():
    t = TERRAINS[1]
    p = sw.pad_terrain(t, t.n_points + 37)
    s = np.linspace(-3.0, float(t.length) + 25.0, 2001)
    for a, b in zip(profile_at(t, s), profile_at(p, s), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    roads = [make_road(VEH, x) for x in TERRAINS]
    st = sw.stack_roads(roads)
    assert st.wheels.elevation.shape == (2, max(r.wheels.n_points for r in roads))
    np.testing.assert_array_equal(np.asarray(st.length), [float(x.length) for x in TERRAINS])
    np.testing.assert_array_equal(np.asarray(st.wheels.spacing),
                                  [float(r.wheels.spacing) for r in roads])


def test_chunk_size_bounds_memory():
    n = 140_000
    c = sw.chunk_size_for(VEH, n, n_devices=2, memory_mb=1024.0)
    assert c % 2 == 0 and c >= 2
    assert c * 8.0 * (6 * VEH.n_wheels + 16) * n <= 1024e6
    assert sw.chunk_size_for(VEH, 10**9, n_devices=4, memory_mb=1.0) == 4


def test_parse_speeds():
    np.testing.assert_allclose(sw.parse_speeds("2:1:31"), np.arange(2.0, 32.0))
    np.testing.assert_allclose(sw.parse_speeds("5:2.5:40"), 5 + 2.5 * np.arange(15))
    np.testing.assert_allclose(sw.parse_speeds("5, 10,20"), [5, 10, 20])
    for bad in ("2:0:10", "10:1:2", "a:b:c", "1:2", "0,5", ""):
        with pytest.raises(InputError):
            sw.parse_speeds(bad)


_TWO_DEVICES = r"""
import json, sys
import jax
import numpy as np
import ridejax
from ridejax import sweep as sw
from ridejax.roughness import random_profile
assert len(jax.devices()) == 2, jax.devices()
veh = ridejax.load_vehicle("m151a1")
ters = [random_profile(2.0, seed=1, n_points=41, spacing_ft=1.0),
        random_profile(3.0, seed=2, n_points=61, spacing_ft=0.5)]
speeds = np.array(json.loads(sys.argv[1]))
res = sw.sweep(veh, ters, speeds, chunk_size=4)
roads = sw.stack_roads(sw.prepare_roads(veh, ters))
out = sw.batched_metrics(veh, roads, speeds[:2] * ridejax.units.MPH, n_steps=res.n_steps)
print(json.dumps({"n_devices": res.n_devices,
                  "shards": len(out["peak_g"].sharding.device_set),
                  "values": {k: v.tolist() for k, v in res.values.items()}}))
"""


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_two_forced_cpu_devices_give_the_numbers_of_one(grid):
    # The flag must be set before JAX initialises: hence a fresh interpreter.  The
    # child runs the same grid as the `grid` fixture (same terrains, speeds, chunks).
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", _TWO_DEVICES, json.dumps(SPEEDS.tolist())],
                          env=env, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    two = json.loads(proc.stdout.strip().splitlines()[-1])
    assert two["n_devices"] == 2 and two["shards"] == 2
    one = grid
    assert one.n_devices == 1
    for k, v in one.values.items():
        np.testing.assert_allclose(np.array(two["values"][k]), v, rtol=RTOL, atol=0,
                                   err_msg=k)


_PER_DEVICE_STEPS = r"""
import json
import jax
import numpy as np
import ridejax
from ridejax import sweep as sw
from ridejax.integrate import make_road, steps_for
from ridejax.roughness import random_profile
from ridejax.units import MPH
assert len(jax.devices()) == 2, jax.devices()
veh = ridejax.load_vehicle("m151a1")
ters = [random_profile(2.0, seed=1, n_points=41, spacing_ft=1.0),
        random_profile(3.0, seed=2, n_points=61, spacing_ft=0.5)]
speeds = np.array([4.1234567, 7.31234567, 11.7654321, 16.0987654, 23.4567891])
ti = np.repeat([0, 1], speeds.size)
v = np.tile(speeds, 2) * MPH
plan = sw.Plan(veh, ters, min_speed_mph=speeds.min(), chunk_size=4)
assert plan.slots == 1  # a chunk size given: one group a device a call
layout, group_steps = plan.schedule(ti, v)
out = plan.evaluate(ti, v)
# The default chunking: several groups a device a call, dealt out by length.
auto = sw.Plan(veh, ters, min_speed_mph=speeds.min(), max_batch=ti.size, speeds_mph=speeds)
auto_layout, auto_steps = auto.schedule(ti, v)
auto_out = auto.evaluate(ti, v)
alone = [ridejax.simulate_metrics(veh, make_road(veh, ters[i]), s) for i, s in zip(ti, v)]
steps = [steps_for(veh, make_road(veh, ters[i]), s) for i, s in zip(ti, v)]
print(json.dumps({"group_size": plan.group_size, "group_steps": group_steps[..., 0].tolist(),
                  "executed": plan.executed_steps, "steps": [int(n) for n in steps],
                  "batch": {k: np.asarray(x).tolist() for k, x in out.items()},
                  "auto": {"slots": auto.slots, "group_size": auto.group_size,
                           "layout": auto_layout.tolist(), "steps": auto_steps.tolist(),
                           "executed": auto.executed_steps,
                           "batch": {k: np.asarray(x).tolist() for k, x in auto_out.items()}},
                  "alone": {k: [float(a[k]) for a in alone] for k in out}}))
"""


def test_each_device_of_a_chunk_takes_its_own_groups_steps():
    """Two forced CPU devices, ten runs of five lengths in chunks of 4 (2 a device): the
    runs sorted longest first fill groups of 2, each device's group takes its own
    longest run's steps (a chunk's two devices differ; the third chunk's second group is
    empty and takes none), executed steps are exactly that sum, and every run equals
    the same run made alone."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", _PER_DEVICE_STEPS], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    g = r["group_size"]
    assert g == 2
    s = sorted(r["steps"], reverse=True)  # steps_for of each run, independently
    groups = [max(s[i:i + g]) for i in range(0, len(s), g)] + [0]  # 5 groups, 3 chunks
    assert r["group_steps"] == [groups[0:2], groups[2:4], groups[4:6]]
    assert groups[0] != groups[1]
    assert r["executed"] == g * sum(groups)
    # One step count a chunk (the longest run's on every device) would execute more.
    assert r["executed"] < 2 * g * sum(groups[0::2])
    for k, batch in r["batch"].items():
        np.testing.assert_allclose(batch, r["alone"][k], rtol=RTOL, atol=0, err_msg=k)
    # Default chunking: one call whose groups (longest first) go each to the device with
    # the fewer steps so far; every run is placed once; a device runs its groups one
    # after the other, each for its own longest run's steps.
    a = r["auto"]
    assert a["slots"] > 1
    assert len(a["steps"]) == 1  # one call: 10 runs fit its slots
    layout, st = np.array(a["layout"]), np.array(a["steps"])
    placed = layout[layout >= 0]
    assert sorted(placed.tolist()) == list(range(10))
    for idx, n in zip(layout.reshape(-1, a["group_size"]), st.ravel(), strict=True):
        real = idx[idx >= 0]
        assert n == (max(r["steps"][i] for i in real) if real.size else 0)
    heads = sorted(st.ravel().tolist(), reverse=True)
    loads = [0, 0]
    for h in heads:  # the longest-processing-time rule, worked out here
        loads[loads.index(min(loads))] += h
    assert sorted(st[0].sum(axis=1).tolist()) == sorted(loads)
    assert a["executed"] == a["group_size"] * int(st.sum())
    for k, batch in a["batch"].items():
        np.testing.assert_allclose(batch, r["alone"][k], rtol=RTOL, atol=0, err_msg=k)


def test_streaming_chunk_is_bounded_by_work_not_memory():
    # The streaming kernel keeps nothing per step: the chunk is cut by MAX_CHUNK_STEPS.
    n = 20_000
    c = sw.chunk_size_for(VEH, n, n_devices=2, streaming=True)
    assert c % 2 == 0 and (c - 2) * n < sw.MAX_CHUNK_STEPS <= (c + 2) * n


def test_default_chunks_are_balanced():
    # 10 runs under a memory bound of 7 runs per chunk: two chunks of 5, not 7 + 3
    # padded to 7; under a bound of 4: ceil(10 / 4) = 3 chunks of ceil(10 / 3) = 4.
    n = steps_for(VEH, make_road(VEH, TERRAINS[0]), SPEEDS[0] * MPH)
    for per_chunk, expect in ((7, 5), (4, 4)):
        # chunk_size_for's own estimate for per_chunk runs, with a sliver of slack
        mem = per_chunk * 8.0 * (6 * VEH.n_wheels + 16) * n / 1e6 * 1.0001
        plan = sw.Plan(VEH, TERRAINS[:1], min_speed_mph=SPEEDS[0], n_steps=n,
                       metric_fn=_driver_sum, memory_mb=mem, max_batch=10)
        assert plan.chunk_size == -(-expect // plan.n_devices) * plan.n_devices


def _driver_sum(traj):
    return {"s": jnp.sum(traj.driver_accel)}
