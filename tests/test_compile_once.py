"""Compile once per process, keep compiled code between processes (issue 12).

What a user waits for is compiling, not the 3 ms run: a second call with the same
vehicle structure at another speed, or over another course with as many points, must
compile nothing; a second process must load what the first compiled; and a speed sweep
must execute close to the steps its runs need.  Counts come from JAX's own monitoring
events (:func:`ridejax.xla_options.compile_stats`), not from timings (the speed targets
are met in ``ridejax bench``).
"""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from helpers import REPO

import ridejax
from ridejax import sweep as sw
from ridejax.integrate import make_road, steps_for
from ridejax.roughness import random_profile
from ridejax.units import MPH
from ridejax.xla_options import compile_stats

VEH = ridejax.load_vehicle("m151a1")
BUMPS = ridejax.load_terrain("BUMPS3")


def _compiles(fn):
    """(result, programs traced or compiled while calling fn)."""
    s0 = compile_stats().snapshot()
    out = fn()
    d = compile_stats().snapshot() - s0
    return out, d.traces + d.compiles


def test_second_ride_at_another_speed_compiles_nothing():
    ridejax.ride(VEH, BUMPS, 10.0)
    # 12 mph: a shorter run (another step count); 4.5 mph: more blocks than at 10 mph.
    for v in (12.0, 4.5):
        res, n = _compiles(lambda v=v: ridejax.ride(VEH, BUMPS, v))
        assert n == 0, f"ride at {v} mph compiled {n} program(s)"
        assert res.trajectory.driver_accel.shape[0] == steps_for(VEH, BUMPS, v * MPH)


def test_second_ride_on_another_course_of_the_same_size_compiles_nothing():
    a = random_profile(2.0, seed=3, n_points=150, spacing_ft=1.0)
    b = random_profile(3.0, seed=4, n_points=150, spacing_ft=1.0)
    ridejax.ride(VEH, a, 15.0)
    res, n = _compiles(lambda: ridejax.ride(VEH, b, 11.0))
    assert n == 0
    assert np.isfinite(res.absorbed_power_w)



def test_exact_and_smoothed_static_solves_share_one_program():
    """The static solve is the largest program a first run compiles; validation solves
    it with the exact curves, a sweep or a tune with the smoothed ones.  The widths are
    data of one program, so the second smoothing compiles nothing, and each state equals
    the solve traced with its widths as constants (the kernels' own path under a trace),
    to float64 rounding."""
    import jax

    from ridejax.dynamics import DEFAULT_SMOOTHING, EXACT, JaxOps
    from ridejax.equilibrium import solve_static, static_equilibrium
    from ridejax.vehicle import physics_only

    veh = physics_only(VEH)
    solve_static(veh, EXACT)
    for sm in (DEFAULT_SMOOTHING, EXACT):
        (q, res), n = _compiles(lambda sm=sm: solve_static(veh, sm))
        assert n == 0, f"{sm}: {n} program(s)"
        q_ref, res_ref = jax.jit(lambda v, sm=sm: static_equilibrium(v, JaxOps(sm)))(veh)
        # 1e-12 ft: rounding of a solve whose state is ~1 ft (measured equal bitwise).
        np.testing.assert_allclose(np.asarray(q), np.asarray(q_ref), rtol=0, atol=1e-12)
        assert abs(float(res) - float(res_ref)) <= 1e-9  # lb, of a ~5 000 lb vehicle
    # The two smoothings' states differ (the smoothed curves are not the exact ones).
    q_e = np.asarray(solve_static(veh, EXACT)[0])
    q_s = np.asarray(solve_static(veh, DEFAULT_SMOOTHING)[0])
    assert np.max(np.abs(q_e - q_s)) > 0.0


def test_reference_record_metrics_compile_once_per_padded_size():
    """The reference path's record has a new length at every speed: its run checks and
    metrics go through a record padded to a power of two (an invalid tail), so a second
    run in the same size class compiles nothing there, and the figures equal those of
    the unpadded record (the jnp metrics on its exact length, computed here) to 1e-12:
    the tail is masked, the PSD route is the same periodogram in NumPy."""
    from ridejax import metrics
    from ridejax.metrics import record_metrics
    from ridejax.reference import simulate_exact
    from ridejax.units import G

    road = make_road(VEH, BUMPS)
    # 13.6 s and 11.4 s: 13 637 and 11 365 samples, both padded to 16 384.
    runs = [simulate_exact(VEH, road, v * MPH) for v in (10.0, 12.0)]
    assert len({r.ts.shape[0] for r in runs}) == 2
    record_metrics(runs[0])
    got, n = _compiles(lambda: record_metrics(runs[1]))
    assert n == 0, f"the second record's checks and metrics compiled {n} program(s)"
    r = runs[1]
    acc, valid = r.driver_accel, r.valid
    a_valid = acc[: int(np.asarray(valid).sum())]
    want = {
        "peak_g": float(metrics.peak_g(acc, valid)),
        "peak_g_30hz": float(metrics.peak_g(acc, valid, lowpass_hz=30.0, dt=r.dt)),
        "rms_g": float(metrics.rms_g(acc, valid)),
        "psd_area_g": float(metrics.psd_area(a_valid / G, r.dt)),
        "absorbed_power_w": float(metrics.absorbed_power_w(acc, r.dt, valid)),
        "absorbed_power_psd_w": float(metrics.absorbed_power_psd_w(a_valid, r.dt)),
    }
    assert set(got) == set(want)
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_eager_simulate_and_simulate_metrics_compile_once():
    road = make_road(VEH, BUMPS)
    ridejax.simulate(VEH, road, 10 * MPH)
    ridejax.simulate_metrics(VEH, road, 10 * MPH)
    traj, n1 = _compiles(lambda: ridejax.simulate(VEH, road, 13.3 * MPH))
    m, n2 = _compiles(lambda: ridejax.simulate_metrics(VEH, road, 7.7 * MPH))
    assert (n1, n2) == (0, 0)
    assert traj.ts.shape[0] == steps_for(VEH, road, 13.3 * MPH)
    assert float(m["run_ok"]) == 1.0


def test_eager_block_path_equals_the_traced_scan():
    # The eager path (blocks of steps, runtime count) against simulate under jit (one
    # scan, static count): the same RK4 steps, so equal to rounding (1e-12: a few
    # thousand float64 steps through differently fused graphs, ~1e-15 observed).
    import equinox as eqx

    road = make_road(VEH, BUMPS)
    speed = 9.87654 * MPH
    eager = ridejax.simulate(VEH, road, speed)
    traced = eqx.filter_jit(ridejax.simulate)(VEH, road, speed,
                                             n_steps=steps_for(VEH, road, speed))
    np.testing.assert_allclose(np.asarray(eager.q), np.asarray(traced.q), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(np.asarray(eager.driver_accel),
                               np.asarray(traced.driver_accel), rtol=1e-9, atol=1e-9)
    res = ridejax.ride(VEH, BUMPS, 9.87654)
    ref = sw.ride_metrics(traced)
    for k in ("absorbed_power_w", "peak_g", "peak_g_30hz", "rms_g"):
        np.testing.assert_allclose(getattr(res, k), float(ref[k]), rtol=1e-11)


def test_speed_sweep_executes_close_to_its_useful_steps():
    # The 10 x 30 surface of the issue (ten 401-ft courses, 2..31 mph): runs grouped by
    # length in chunks of one size, each chunk as long as its longest run.
    roads = [make_road(VEH, ridejax.load_terrain(f"RAND{r}"))
             for r in ("050", "075", "100", "150", "200", "250", "300", "350", "400", "500")]
    speeds = np.arange(2.0, 32.0)
    plan = sw.Plan(VEH, roads, min_speed_mph=2.0, speeds_mph=speeds, devices=None)
    ti = np.repeat(np.arange(10), speeds.size)
    v = np.tile(speeds, 10) * MPH
    est = sw.estimate(plan, ti, v)
    useful = sum(steps_for(VEH, roads[i], s) for i, s in zip(ti, v, strict=True))
    assert est["useful_steps"] == useful
    assert est["executed_steps"] <= 1.10 * useful
    # Padding every run to the longest, as before, executed about 5x as much.
    assert 300 * max(steps_for(VEH, r, 2.0 * MPH) for r in roads) > 4 * useful


def test_refinement_reuses_the_grid_kernel():
    # RAND500 reaches 6 W between 16 and 20 mph (README: 18.05 mph).
    ter = [ridejax.load_terrain("RAND500")]
    before = sw.trace_count()
    surf = ridejax.speed_limit_surface(VEH, ter, [14.0, 16.0, 20.0, 22.0])
    assert surf.crossings.status[0] == "reached" and surf.crossings.refine_runs > 0
    # At most the grid's own kernel was traced (none if this shape ran before); the
    # refinement's runs went through it.
    assert sw.trace_count() - before <= 1
    # The refined speed is a root: the run there is at the limit (to the refinement's
    # 1e-3 mph in speed times dP/dv ~ 0.4 W/mph, plus the mean's sample-count steps).
    v = float(surf.crossings.speed_mph[0])
    at = ridejax.simulate_metrics(VEH, make_road(VEH, ter[0]), v * MPH)
    assert abs(float(at["absorbed_power_w"]) - 6.0) < 2e-3


def test_a_kernel_compiled_ahead_is_the_one_the_grid_runs(tmp_path):
    """``ridejax surface`` compiles its grid's kernel on a second thread while the vehicle
    is checked (ridejax._ahead): the grid must then compile nothing and give the runs'
    own numbers.  The chunk size (3, used nowhere else) makes a kernel no other test
    compiled, so a precompile that missed the grid's program shows as a trace here."""
    from ridejax import _ahead, _aot
    from ridejax.speed_limit import surface_plan

    ters = [ridejax.load_terrain("RAND100"), ridejax.load_terrain("RAND300")]
    speeds = np.array([13.0, 15.0, 17.0])
    saved = _aot._FOLDER[0]
    _aot.set_folder(tmp_path)
    try:
        plan = surface_plan(VEH, ters, speeds, dt=1e-3, chunk_size=3)
        plan._static  # noqa: B018 - the static solve first: only the kernel is counted
        before = sw.trace_count()
        _ahead.start(lambda lowered: plan.precompile(lowered=lowered)).join()
        assert sw.trace_count() == before + 1  # traced (exported) on the thread
        ti, v = np.repeat([0, 1], 3), np.tile(speeds, 2) * MPH
        out, n = _compiles(lambda: plan.evaluate(ti, v))
    finally:
        _aot.set_folder(saved)
    assert n == 0, f"the grid compiled {n} program(s) after the kernel was compiled ahead"
    # Same numbers as the run made alone (another program: the wheels as arrays, not per
    # dof), to 1e-12 as the sweep tests: rounding differences of ~1e-16 per step, and
    # this run does not amplify them (a 1-ulp change of its speed moves the power by
    # ~4e-15; at 25 mph on this course, where wheels leave the ground and meet the
    # stops, the same 1 ulp moves it by 1.4e-5, so no program-to-program 1e-12 holds).
    alone = ridejax.simulate_metrics(VEH, make_road(VEH, ters[1]), 15.0 * MPH)
    want = float(alone["absorbed_power_w"])
    assert abs(out["absorbed_power_w"][4] - want) <= 1e-12 * abs(want)


def test_memory_bound_sizes_a_streaming_chunk_with_long_tables():
    # A 1e6-point table is 16 MB per run (both tables): 100 MB holds six runs; the
    # catalog's tables are far below any sensible bound, so it does not bind there.
    small = sw.chunk_size_for(VEH, 20000, 1, 100.0, streaming=True, road_points=2 * 10**6)
    big = sw.chunk_size_for(VEH, 20000, 1, 10000.0, streaming=True, road_points=2 * 10**6)
    assert small == 3 and big > 100 * small // 2


def _cli(args, cache, *extra_env):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIDEJAX_")}
    env.pop("PYTEST_CURRENT_TEST", None)
    env.update({"RIDEJAX_CACHE_DIR": str(cache), **dict(extra_env)})
    return subprocess.run([sys.executable, "-m", "ridejax.cli", *args], env=env,
                          cwd=REPO, capture_output=True, text=True, timeout=600)


def _timings(stderr: str) -> dict:
    line = next(x for x in stderr.splitlines() if x.startswith("timings:"))
    progs, hits = line.split("program(s)")[0].split(":")[-1], line.split("program(s), ")[1]
    return {"programs": int(progs.strip()), "hits": int(hits.split()[0])}


@pytest.fixture(scope="module")
def two_processes(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    first = _cli(["ride", "--json", "--timings"], cache)
    second = _cli(["ride", "--json", "--timings"], cache)
    return cache, first, second


def test_a_second_process_loads_what_the_first_compiled(two_processes):
    cache, first, second = two_processes
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    t1, t2 = _timings(first.stderr), _timings(second.stderr)
    assert t1["hits"] == 0 and t1["programs"] > 0
    # Every program of the second is loaded; it asks for no more than the first
    # compiled (fewer: the compile-option probes are run only to compile).
    assert 0 < t2["hits"] == t2["programs"] <= t1["programs"]
    a, b = json.loads(first.stdout), json.loads(second.stdout)
    for k in ("peak_g", "rms_g", "absorbed_power_w", "absorbed_power_psd_w"):
        assert a[k] == b[k]
    assert any(cache.iterdir())


def test_a_second_process_runs_the_kept_executables_without_lowering(two_processes):
    """The first process kept each top-level program's executable beside its export
    (``*.xlaexe``); the second lowered none of them: its lowerings are the few programs
    that are not kept (the compile-option probes), against the first's."""
    cache, first, second = two_processes
    kept = list((cache / "exported").glob("*.xlaexe"))
    assert len(kept) >= 4, sorted(p.name for p in (cache / "exported").iterdir())
    line = lambda r: next(x for x in r.stderr.splitlines() if x.startswith("timings:"))  # noqa: E731
    lowering = lambda r: float(line(r).split("lowering ")[1].split()[0].rstrip(","))  # noqa: E731
    assert lowering(second) < 0.15 * lowering(first), (line(first), line(second))


def test_programs_exported_again_are_kept_again(two_processes, tmp_path):
    """A new ridejax makes its exports again (their key holds the package's source),
    while JAX's cache may still hold executables for the same programs.  An executable
    loaded from JAX's cache cannot be kept (jaxlib 0.10.2), so a program to be kept is
    compiled past that cache: the process after the exports are gone keeps as many
    executables as the first did."""
    import shutil

    cache, first, _ = two_processes
    copy = tmp_path / "cache"
    shutil.copytree(cache, copy)
    kept = sorted(p.name for p in (copy / "exported").glob("*.xlaexe"))
    for p in (copy / "exported").iterdir():  # a new ridejax: none of its keys match
        if p.suffix in (".xlaexe", ".jaxexport", ".npz"):
            p.unlink()
    again = _cli(["ride", "--json", "--timings"], copy)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in (copy / "exported").glob("*.xlaexe")) == kept
    assert json.loads(again.stdout)["peak_g"] == json.loads(first.stdout)["peak_g"]


def test_a_kept_executable_that_does_not_run_is_dropped_and_compiled(tmp_path, monkeypatch):
    """An executable read from the folder that fails when run (JAX's runtime error) is
    removed and the program compiled: the call gives the compiled program's numbers."""
    from ridejax import _aot

    class Broken:
        def __call__(self, *args):
            raise jax.errors.JaxRuntimeError("NOT_FOUND: Function fusion not found")

    _aot.set_folder(tmp_path)
    try:
        want = ridejax.simulate_metrics(VEH, make_road(VEH, BUMPS), 10.0 * MPH)
        files = list(tmp_path.glob("*.xlaexe"))
        assert files
        for f in tmp_path.glob("*.result.npz"):  # so that every program runs
            f.unlink()
        _aot.set_folder(tmp_path)  # a new process: nothing loaded yet
        monkeypatch.setattr(_aot._TopLevel, "_load", lambda self, path, devices: Broken())
        got = ridejax.simulate_metrics(VEH, make_road(VEH, BUMPS), 10.0 * MPH)
    finally:
        _aot.set_folder(None)
    for k in want:
        assert float(got[k]) == float(want[k]), k
    assert not any(f.exists() for f in files)  # dropped (and not written again here)


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_no_cache_flag_and_variable_keep_the_folder_empty(tmp_path):
    for args, env in ((["ride", "--no-cache"], ()), (["ride"], (("RIDEJAX_CACHE", "0"),))):
        cache = tmp_path / f"c{len(env)}"
        r = _cli(args, cache, *env)
        assert r.returncode == 0, r.stderr
        assert not cache.exists() or not any(cache.iterdir())


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_a_damaged_cache_warns_and_compiles(two_processes, tmp_path):
    cache, first, _ = two_processes
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in cache.rglob("*"):  # JAX's entries, the exports and the kept executables
        if f.is_file():
            (bad / f.relative_to(cache)).parent.mkdir(parents=True, exist_ok=True)
            (bad / f.relative_to(cache)).write_bytes(b"not an executable" + f.read_bytes()[:50])
    r = _cli(["ride", "--json"], bad)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["peak_g"] == json.loads(first.stdout)["peak_g"]


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_an_unwritable_cache_warns_and_compiles(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    r = _cli(["ride", "--json"], blocker / "cache")
    assert r.returncode == 0, r.stderr
    assert "compilation cache" in r.stderr and "compiling without it" in r.stderr
    assert json.loads(r.stdout)["method"] == "rk4"


def _count_equations(eqns) -> int:
    """Equations of a jaxpr's ``eqns``, those of nested jaxprs (loop bodies, inner jits)
    included."""
    n = 0
    for eqn in eqns:
        n += 1
        for p in eqn.params.values():
            for sub in p if isinstance(p, tuple | list) else (p,):
                sub = getattr(sub, "jaxpr", sub)  # a ClosedJaxpr's own
                if hasattr(sub, "eqns"):
                    n += _count_equations(sub.eqns)
    return n


def _program_size(fn) -> int:
    """Operations of the largest program ``fn`` (an eager entry point) compiles: the
    equations of that top-level jit's jaxpr, nested ones included.  (The eager
    operations around it are traced too, each its own small program in a real call,
    compiled once per shape: not counted.)"""
    return max(_count_equations([eqn]) for eqn in jax.make_jaxpr(fn)().jaxpr.eqns)


def test_one_shot_programs_do_not_grow_with_the_wheel_count(monkeypatch):
    """Issue 12: compile time nearly flat in the wheel count.  The static solve and the
    validation's linearisation take the wheels stacked (``WheelArrays``, made on the
    host) and evaluate them as array operations, so their programs have nearly the
    same operations for 12 wheels a side as for 2: measured 4 327 -> 4 507 equations
    (1.04x: a ``stop_gradient`` of each wheel's unread leaves, pruned before lowering:
    the StableHLO is 5 645 lines both) and 890 -> 890.  Written wheel by wheel
    (each wheel's curves separate leaves, stacked or evaluated inside the program) they
    had 5 219 -> 9 219 (1.77x) and 1 337 -> 3 237 (2.4x), and XLA's compile time
    followed (static solve 2.6 -> 4.4 CPU-s, linearisation 0.6 -> 1.6).  The bound of
    1.1x leaves room for a constant or two per wheel, not for a term per wheel."""
    from ridejax import _aot
    from ridejax.bench_process import spread_wheels
    from ridejax.dynamics import DEFAULT_SMOOTHING
    from ridejax.equilibrium import solve_static
    from ridejax.linear_modes import linearised

    monkeypatch.setattr(_aot, "_FOLDER", [None])  # the jitted programs, not exported ones
    sizes = {}
    for n in (2, 12):
        veh = VEH if n == 2 else spread_wheels(VEH, n)
        q0 = np.zeros(2 + n)  # the state; its values do not shape the program
        sizes[n] = (_program_size(lambda v=veh: solve_static(v, DEFAULT_SMOOTHING)),
                    _program_size(lambda v=veh, q=q0: linearised(v, q)))
    for what, small, large in zip(("static solve", "linearisation"), *sizes.values(),
                                  strict=True):
        assert large <= 1.1 * small, (what, small, large)


def _named_program_size(fn, name: str) -> int:
    """Operations (nested included, as :func:`_program_size`) of the top-level jit named
    ``name`` that ``fn`` (an eager entry point) calls."""
    jaxpr = jax.make_jaxpr(fn)().jaxpr
    sizes = [_count_equations([e]) for e in jaxpr.eqns if e.params.get("name") == name]
    assert len(sizes) == 1, f"{name}: {len(sizes)} programs"
    return sizes[0]


def test_eager_simulate_metrics_program_does_not_grow_with_the_wheel_count(monkeypatch):
    """The eager ``simulate_metrics`` takes the wheels stacked on the host (as
    ``ride``'s blocks do): its program has the same operations for 12 wheels a side as
    for 2 (measured 1 255 both; with the wheels stacked inside it, 1 426 -> 2 136)."""
    from ridejax import _aot
    from ridejax.bench_process import spread_wheels

    monkeypatch.setattr(_aot, "_FOLDER", [None])  # the jitted programs, not exported ones
    road = make_road(VEH, BUMPS)
    sizes = {}
    for n in (2, 12):
        veh = VEH if n == 2 else spread_wheels(VEH, n)
        # n_steps given: the eager sizing needs concrete values, make_jaxpr traces them.
        sizes[n] = _named_program_size(
            lambda v=veh: ridejax.simulate_metrics(v, road, 10 * MPH, n_steps=3000), "_eager")
    assert sizes[12] <= 1.1 * sizes[2], sizes


def test_eager_simulate_metrics_reuses_its_program_for_a_vehicle_of_the_same_structure():
    """Another vehicle of the same structure (other values) compiles nothing, and its
    metrics equal those of ``ride`` (another program: the blocks with every time
    history, the same accumulators folded in) to rounding."""
    import equinox as eqx

    from ridejax.bench_process import spread_wheels

    a = spread_wheels(VEH, 3)
    b = eqx.tree_at(lambda v: v.sprung_weight, a, a.sprung_weight * 1.05)
    ridejax.simulate_metrics(a, BUMPS, 10 * MPH)
    got, n = _compiles(lambda: ridejax.simulate_metrics(b, BUMPS, 12 * MPH))
    assert n == 0
    want = ridejax.ride(b, BUMPS, 12.0)
    for key in ("absorbed_power_w", "peak_g", "peak_g_30hz", "rms_g", "length_of_run_s"):
        assert float(got[key]) == pytest.approx(getattr(want, key), rel=1e-12, abs=1e-15), key


def test_a_second_validation_builds_no_stiffest_curves(monkeypatch):
    """``validate_vehicle`` linearises the vehicle on its stiffest segments; those
    wheels are built once per vehicle (values), so a second validation of the same
    vehicle is cheap, and it finds what the first found, bitwise.  A vehicle with other
    values builds its own."""
    import equinox as eqx

    from ridejax import linear_modes, validate
    from ridejax.bench_process import spread_wheels

    built = []
    real = linear_modes._stiffest
    monkeypatch.setattr(linear_modes, "_stiffest", lambda v: built.append(1) or real(v))
    monkeypatch.setattr(linear_modes, "_STIFF_ARRAYS", {})
    veh = spread_wheels(VEH, 4)
    first, second = (validate.validate_vehicle(veh) for _ in range(2))
    assert len(built) == 1
    for f, s in zip(first[:4], second[:4], strict=True):
        np.testing.assert_array_equal(np.asarray(f), np.asarray(s))
    assert first.modes == second.modes
    # The stiffest mode against the same vehicle's, its values changed (another key).
    tire = veh.wheels[0].tire_spring
    stiffer = eqx.tree_at(lambda v: (v.wheels[0].tire_spring.slope_lo,
                                     v.wheels[0].tire_spring.slope_hi), veh,
                          (4.0 * tire.slope_lo, 4.0 * tire.slope_hi))
    other = validate.validate_vehicle(stiffer)
    assert len(built) == 2
    assert other.modes[1].rate > first.modes[1].rate


def test_validation_compiles_its_two_programs_side_by_side_and_once(tmp_path, monkeypatch):
    """With the cache folder set, ``validate_vehicle`` compiles the static solve on a
    second thread and the linearisation beside it (ridejax.validate), and the calls that
    follow must find both compiled: it compiles as many programs as a validation with
    the two precompiles stubbed out (which compiles each in its call), and the static
    solve's compile ran on the second thread.  Each vehicle's structure (knots added to
    the front spring: 3, then 4) is used by no other test, so every program is new."""
    from ridejax import _aot
    from ridejax import validate as vd
    from ridejax.xla_options import quick_compile_options

    quick_compile_options()  # its one-line probes, once per process: not counted below
    saved = _aot._FOLDER[0]
    _aot.set_folder(tmp_path)
    try:
        with monkeypatch.context() as m:
            m.setattr(vd, "precompile_static", lambda *a, **k: False)
            m.setattr(vd, "precompile_linearised", lambda *a, **k: False)
            plain, _ = _stats(lambda: vd.validate_vehicle(_more_knots(VEH, 3)))
        ahead, _ = _stats(lambda: vd.validate_vehicle(_more_knots(VEH, 4)))
    finally:
        _aot.set_folder(saved)
    assert plain.compiles >= 2 and ahead.compiles == plain.compiles, (plain, ahead)
    assert plain.background_s == 0.0 < ahead.background_s, (plain, ahead)


def _stats(fn):
    s0 = compile_stats().snapshot()
    out = fn()
    return compile_stats().snapshot() - s0, out


def _more_knots(vehicle, k: int):
    """``vehicle`` with ``k`` knots added on the front spring's last segment (the same
    curve: another program structure)."""
    import equinox as eqx

    from ridejax.curves import PiecewiseLinear

    c = vehicle.wheels[0].spring
    x, y, s_hi = np.asarray(c.x), np.asarray(c.y), float(c.slope_hi)
    dx = 0.01 * np.arange(1, k + 1)
    spring = PiecewiseLinear(np.concatenate([x, x[-1] + dx]),
                             np.concatenate([y, y[-1] + s_hi * dx]), c.slope_lo, c.slope_hi)
    return eqx.tree_at(lambda v: v.wheels[0].spring, vehicle, spring)


def test_a_ride_compiled_ahead_is_the_one_the_run_runs(tmp_path):
    """``ridejax ride`` compiles its run's two programs on a second thread while the
    vehicle is checked (``ridejax.run.precompile_ride``): the run must then compile
    nothing and give the run's own numbers.  A structure no other test uses (five knots
    more on the front spring), checked first, so that only the run's programs are new."""
    from ridejax import _aot
    from ridejax.run import precompile_ride
    from ridejax.validate import validate_vehicle

    veh = _more_knots(VEH, 5)
    saved = _aot._FOLDER[0]
    _aot.set_folder(tmp_path)
    try:
        validate_vehicle(veh)
        assert precompile_ride(veh, BUMPS, 10.0)
        res, n = _compiles(lambda: ridejax.ride(veh, BUMPS, 10.0))
    finally:
        _aot.set_folder(saved)
    assert n == 0, f"the ride compiled {n} program(s) after its programs were compiled ahead"
    # The same number as the run made by another program (the streaming metrics), to
    # 1e-12 as the sweep tests (rounding differences of ~1e-16 per step, not amplified
    # on this course at 10 mph: test_streaming compares the two routes there).
    want = float(ridejax.simulate_metrics(veh, make_road(veh, BUMPS), 10.0 * MPH)
                 ["absorbed_power_w"])
    assert abs(res.absorbed_power_w - want) <= 1e-12 * abs(want)


def test_a_kept_static_solve_is_read_not_run_and_a_damaged_one_is_run(tmp_path, monkeypatch):
    """``solve_static`` keeps its result beside the executable (``*.result.npz``, keyed
    by the executable's key and the argument bytes): a new process reads it without
    loading or running the program, gets the same numbers to the bit, and a damaged
    file is run again.  Another vehicle (one spring rate changed) is another key."""
    import dataclasses

    from ridejax import _aot
    from ridejax.equilibrium import solve_static

    _aot.set_folder(tmp_path)
    try:
        want = [np.asarray(x) for x in solve_static(VEH)]
        kept = list(tmp_path.glob("_solved-*.result.npz"))
        assert len(kept) == 1
        _aot.set_folder(tmp_path)  # a new process: nothing loaded yet

        def no_run(self, *leaves):
            raise AssertionError("the program ran")

        with monkeypatch.context() as m:
            m.setattr(_aot._TopLevel, "__call__", no_run)
            got = [np.asarray(x) for x in solve_static(VEH)]
        for a, b in zip(want, got, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b)
        kept[0].write_bytes(b"not a result" + kept[0].read_bytes()[:40])
        _aot.set_folder(tmp_path)
        again = [np.asarray(x) for x in solve_static(VEH)]
        for a, b in zip(want, again, strict=True):
            assert np.array_equal(a, b)
        w0 = VEH.wheels[0]
        other = dataclasses.replace(VEH, wheels=(dataclasses.replace(
            w0, spring=dataclasses.replace(w0.spring, y=np.asarray(w0.spring.y) * 1.01)),
            *VEH.wheels[1:]))
        q_other = np.asarray(solve_static(other)[0])
        assert not np.array_equal(q_other, want[0])
        assert len(list(tmp_path.glob("_solved-*.result.npz"))) == 2
    finally:
        _aot.set_folder(None)


def test_a_linearisation_traced_under_jit_leaves_no_tracer_for_an_eager_one():
    """``linearised`` of a concrete vehicle closed over inside a ``jax.jit`` trace builds
    its stiffest wheels with ``jax.numpy`` (tracers); those must not be kept for the
    host: the eager call after it gives the numbers an eager call gives alone (it raised
    JAX's UnexpectedTracerError when a test ordering put it after such a trace)."""
    from ridejax import _aot
    from ridejax.linear_modes import _STIFF_ARRAYS, linearised

    veh = _more_knots(VEH, 3)  # a vehicle no other test keeps arrays for
    q0 = np.zeros(4)
    saved = _aot._FOLDER[0]
    _aot.set_folder(None)
    try:
        jax.jit(lambda: linearised(veh, q0)).lower()
        assert not any(any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(v))
                       for v in _STIFF_ARRAYS.values())
        after = [np.asarray(a) for a in linearised(veh, q0)]
    finally:
        _aot.set_folder(saved)
    assert all(np.all(np.isfinite(a)) for a in after)
