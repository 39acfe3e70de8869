"""ridejax.xla_options: the loop option is added to XLA_FLAGS without losing the user's."""

import subprocess
import sys

import pytest

from ridejax import bench
from ridejax.xla_options import FAST_CPU_LOOPS_FLAG, FAST_CPU_LOOPS_OPTION, _with_option


@pytest.mark.parametrize("before, after", [
    ("", FAST_CPU_LOOPS_FLAG),
    ("--xla_force_host_platform_device_count=2",
     f"--xla_force_host_platform_device_count=2 {FAST_CPU_LOOPS_FLAG}"),
    # one map-valued flag: merged, since a second occurrence would replace the first
    ("--xla_backend_extra_options=foo=1",
     f"--xla_backend_extra_options=foo=1,{FAST_CPU_LOOPS_OPTION}"),
    # a threshold the user chose stands
    ("--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=5",
     "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=5"),
])
def test_option_is_merged_into_existing_flags(before, after):
    assert _with_option(before) == after


def test_bench_defaults_pass_drops_the_inherited_option():
    flags = f"--xla_force_host_platform_device_count=2 {_with_option('--xla_backend_extra_options=foo=1')}"
    assert bench._without_loop_option(flags) == "--xla_backend_extra_options=foo=1"
    assert bench._without_loop_option(FAST_CPU_LOOPS_FLAG) == ""
    assert bench._without_loop_option("--xla_force_host_platform_device_count=2") == ""


_PROBE = """
import os, warnings, jax, ridejax, jax.numpy as jnp
print(ridejax.use_fast_cpu_loops(), ridejax.use_cpu_devices(3), os.environ["XLA_FLAGS"])
jnp.zeros(1).block_until_ready()
print(len(jax.devices("cpu")))
os.environ["XLA_FLAGS"] = ""
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    print(ridejax.use_fast_cpu_loops(), ridejax.use_cpu_devices(), len(w))
"""


def test_set_before_the_backend_starts_and_refused_after():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         env={"PATH": "", "XLA_FLAGS": ""}, check=True).stdout.split("\n")
    assert out[0] == (f"True True {FAST_CPU_LOOPS_FLAG} "
                      "--xla_force_host_platform_device_count=3")
    assert out[1] == "3"
    assert out[2] == "False False 2"


def test_quick_compile_drops_an_option_this_xla_does_not_know(monkeypatch):
    """XLA is retiring the older CPU emitters: once it no longer knows the option, the
    one-shot programs must still compile (without it), not fail the run."""
    from ridejax import _compile_options, xla_options

    monkeypatch.setattr(_compile_options, "QUICK_COMPILE_OPTIONS",
                        {"xla_backend_optimization_level": 0, "xla_no_such_option": True})
    monkeypatch.setattr(_compile_options, "_QUICK", [])
    assert xla_options.quick_compile_options() == {"xla_backend_optimization_level": 0}
    monkeypatch.setattr(_compile_options, "_QUICK", [])
    monkeypatch.setenv("RIDEJAX_QUICK_COMPILE", "0")
    assert xla_options.quick_compile_options() == {}


def test_quick_compiled_static_solve_equals_the_default_compile():
    """The static solve compiled for compile speed gives the state compiled at XLA's
    defaults (set explicitly per program: the test session's XLA_FLAGS lower them), to
    float64 rounding: the options change how XLA compiles, not the arithmetic."""
    import equinox as eqx
    import jax
    import numpy as np

    import ridejax
    from ridejax.dynamics import DEFAULT_SMOOTHING, JaxOps
    from ridejax.equilibrium import static_equilibrium
    from ridejax.vehicle import physics_only
    from ridejax.xla_options import quick_compile_options

    quick = quick_compile_options()
    assert quick.get("xla_backend_optimization_level") == 0
    # XLA's own defaults for the options quick changes (level 3; the newer emitters).
    default = {"xla_backend_optimization_level": 3}
    if "xla_cpu_use_fusion_emitters" in quick:
        default["xla_cpu_use_fusion_emitters"] = True
    veh = physics_only(ridejax.load_vehicle("m151a1"))
    dyn, static = eqx.partition(veh, eqx.is_array)

    def solve(d):
        return static_equilibrium(eqx.combine(d, static), JaxOps(DEFAULT_SMOOTHING))

    low = jax.jit(solve).lower(dyn)
    q_quick, _ = low.compile(compiler_options=quick)(dyn)
    q_full, _ = low.compile(compiler_options=default)(dyn)
    # 1e-12 ft on a ~1 ft state: rounding (FMA contraction differs); measured 6e-17.
    np.testing.assert_allclose(np.asarray(q_quick), np.asarray(q_full), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kept_on_disk", [False, True])
def test_a_one_shot_program_called_inside_a_trace_is_inlined(kept_on_disk, monkeypatch):
    """JAX takes compile options only for a top-level jit: the static solve called with a
    concrete vehicle inside a jitted caller (a jitted gradient with respect to something
    else, as a sweep's batch gradient is) must be inlined there, with the value it has alone;
    with the exported programs kept on disk (the test session's cache) and without."""
    import jax
    import numpy as np

    import ridejax
    from ridejax import _aot
    from ridejax.equilibrium import solve_static

    if not kept_on_disk:
        monkeypatch.setattr(_aot, "_FOLDER", [None])

    from ridejax.bench_process import spread_wheels

    # A structure no other test solves, so that its first call is the traced one (a
    # program traced at top level first is reused inside the trace without complaint).
    veh = spread_wheels(ridejax.load_vehicle("m151a1"), 3 if kept_on_disk else 5)
    value, slope = jax.jit(jax.value_and_grad(lambda s: s * solve_static(veh)[0][0]))(2.0)
    alone = float(solve_static(veh)[0][0])
    np.testing.assert_allclose([float(value), float(slope)], [2.0 * alone, alone],
                               rtol=1e-12)


def test_quick_compile_options_probe_once_when_asked_from_two_threads(monkeypatch):
    """The probes run once per process even when two compile threads (ridejax._ahead)
    ask at the same time: unguarded, a second process counted two programs more than the
    first (the probes twice) and the cache test above failed under load."""
    import threading

    from ridejax import _compile_options as co
    from ridejax.xla_options import compile_stats

    monkeypatch.setattr(co, "_QUICK", [])
    go = threading.Barrier(2)
    got = []

    def ask():
        go.wait()
        got.append(co.quick_compile_options())

    s0 = compile_stats().snapshot()
    threads = [threading.Thread(target=ask) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    d = compile_stats().snapshot() - s0
    assert got[0] == got[1]
    assert d.traces == len(co.QUICK_COMPILE_OPTIONS), d  # one one-line program per option
