"""The benchmark harness and the pieces its figures rest on.

No timing is asserted (the machine is shared): these check that ``ridejax bench`` runs
and reports every figure, that its baselines integrate the same equations as ridejax,
and that the counting it reports (flops, peak rate) is right on cases with known
answers.
"""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import REPO
from vehicles import VEHICLES

from ridejax import bench, bench_flops
from ridejax._baselines import NumpyOps, numpy_vehicle, profile_np
from ridejax.catalog import load_terrain
from ridejax.dynamics import (
    EXACT,
    JaxOps,
    RoadInput,
    StaticReference,
    generalized_forces,
    masses,
    n_dof,
    sincos,
    vector_field,
)
from ridejax.equilibrium import static_equilibrium
from ridejax.integrate import _Profile, make_road
from ridejax.terrain import profile_at


def _random_states(vehicle, rng, k):
    """States around the static one: wheels off the ground, on the stops, fast."""
    nd, nw = n_dof(vehicle), vehicle.n_wheels
    q0 = np.asarray(static_equilibrium(vehicle)[0])
    out = []
    for _ in range(k):
        q = q0 + rng.normal(0.0, 0.3, nd) * np.r_[1.0, 0.1, np.ones(nw), 0.1 * np.ones(nd - 2 - nw)]
        v = rng.normal(0.0, 3.0, nd)
        road = RoadInput(rng.normal(0.0, 0.3, nw), rng.normal(0.0, 5.0, nw), rng.normal(0.0, 0.2))
        ref = StaticReference(*rng.normal(0.0, 0.3, 3))
        out.append((q, v, road, ref))
    return out


# The bench's baselines run the jeep; the other vehicles (tracked6 15 s, the truck 11 s:
# each compiles the vector field of another structure) check the tandem, sprocket and
# hitch terms of the NumPy backend, which only those vehicles have: the slow set.
@pytest.mark.parametrize("name", [n if n == "jeep" else pytest.param(n, marks=pytest.mark.slow)
                                  for n in sorted(VEHICLES)])
def test_numpy_baseline_rhs_is_vector_field(name):
    # The same equations (generalized_forces) over two backends: only the curve
    # evaluation (segment line vs sum of ramps) and sin/cos (libm vs ridejax's) differ,
    # each by a few ulp of the largest force; 1e-12 of the largest component leaves
    # three orders of margin and catches any wrong term (those are O(1)).
    veh = VEHICLES[name]()
    plain = numpy_vehicle(veh)
    inv_m = 1.0 / np.asarray(masses(veh))
    nd = n_dof(veh)
    rng = np.random.default_rng(12413)
    vf = jax.jit(lambda y, r, ref: vector_field(0.0, y, (veh, r, ref, JaxOps(EXACT))))
    for q, v, road, ref in _random_states(veh, rng, 40):
        y = np.concatenate([q, v])
        want = np.asarray(vf(jnp.asarray(y), road, ref))
        np_road = RoadInput(road.height.tolist(), road.rate.tolist(), float(road.sprocket_height))
        np_ref = StaticReference(*(float(x) for x in ref))
        f = generalized_forces(q.tolist(), v.tolist(), np_road, plain, np_ref, NumpyOps)
        got = np.concatenate([v, f * inv_m])
        scale = np.max(np.abs(want[nd:]))
        np.testing.assert_allclose(got[nd:], want[nd:], rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(got[:nd], want[:nd])


def test_profile_lookups_match_profile_at():
    # The baselines' NumPy lookup and simulate's segment table use profile_at's own
    # arithmetic (compiled, as simulate used it); they may differ from it only by a
    # fused multiply-add's rounding of z0 + frac dz: an ulp of the largest height.
    ter = make_road(VEHICLES["jeep"](), load_terrain("BUMPS3")).wheels
    end = float(ter.length)
    s = np.concatenate([np.linspace(-5.0, end + 5.0, 20001), [0.0, end]])
    h, slope = (np.asarray(a) for a in jax.jit(profile_at)(ter, jnp.asarray(s)))
    hn, sn = profile_np(np.asarray(ter.elevation), float(ter.spacing), s)
    hp, sp = (np.asarray(a) for a in jax.jit(lambda p, x: p.at(x))(_Profile(ter), jnp.asarray(s)))
    scale = np.max(np.abs(h))
    for got_h, got_s in ((hn, sn), (hp, sp)):
        np.testing.assert_allclose(got_h, h, rtol=0, atol=4.5e-16 * scale)
        np.testing.assert_allclose(got_s, slope, rtol=1e-15, atol=1e-15)


def test_sincos_is_libm_to_an_ulp():
    rng = np.random.default_rng(0)
    small = np.concatenate([rng.uniform(-np.pi / 4, np.pi / 4, 100_000),
                            np.linspace(-1e-3, 1e-3, 1001)])
    s, c = (np.asarray(a) for a in jax.jit(sincos)(small))
    assert np.all(np.abs(s - np.sin(small)) <= np.spacing(np.abs(np.sin(small))))
    assert np.all(np.abs(c - np.cos(small)) <= np.spacing(np.abs(np.cos(small))))
    wide = rng.uniform(-100.0, 100.0, 100_000)
    s, c = (np.asarray(a) for a in jax.jit(sincos)(wide))
    # Cody-Waite reduction by pi/2 in three parts: absolute error a few 1e-16.
    assert np.max(np.abs(s - np.sin(wide))) < 5e-16
    assert np.max(np.abs(c - np.cos(wide))) < 5e-16
    ds, dc = jax.vmap(jax.grad(lambda x: sincos(x)[0]))(wide[:100]), jax.vmap(
        jax.grad(lambda x: sincos(x)[1]))(wide[:100])
    np.testing.assert_allclose(ds, np.cos(wide[:100]), atol=5e-16)
    np.testing.assert_allclose(dc, -np.sin(wide[:100]), atol=5e-16)


def test_peak_rate_is_cores_clock_width():
    base = {"cores": 2, "clock_ghz": 2.25, "vendor": "AuthenticAMD", "family": "23"}
    zen2 = bench.peak_fp64({**base, "model": "49", "flags": "sse2 avx avx2 fma"})
    assert zen2["peak_fp64_flops"] == pytest.approx(2 * 2.25e9 * 16)  # 2 FMA x 4 doubles x 2
    zen1 = bench.peak_fp64({**base, "model": "1", "flags": "sse2 avx avx2 fma"})
    assert zen1["peak_fp64_flops"] == pytest.approx(2 * 2.25e9 * 8)  # 128-bit FMA pipes
    skx = bench.peak_fp64({**base, "vendor": "GenuineIntel", "model": "85",
                           "flags": "sse2 avx avx2 fma avx512f"})
    assert skx["peak_fp64_flops"] == pytest.approx(2 * 2.25e9 * 32)
    old = bench.peak_fp64({**base, "flags": "sse2"})
    assert old["peak_fp64_flops"] == pytest.approx(2 * 2.25e9 * 4)


def test_hlo_loop_count_of_a_known_loop():
    # x <- 1.5 x + 2 on 64 numbers, 100 times: a multiply and an add per element per
    # iteration (plus the loop counter's one add).
    def f(x):
        return jax.lax.scan(lambda c, _: (1.5 * c + 2.0, None), x, None, length=100)[0]

    hlo = jax.jit(f).lower(jnp.ones(64)).compile().as_text()
    (body,) = bench_flops.hlo_loop_ops(hlo, 100).values()
    assert body["multiply"] == 64
    assert body["add"] == 64 + 1

    # A (16, 3) x (3, 3) product per iteration: 16 * 3 outputs of 3 multiply-adds.
    phi = jnp.asarray(np.arange(9.0).reshape(3, 3))

    def g(x):
        return jax.lax.scan(lambda c, _: (c @ phi, None), x, None, length=100)[0]

    hlo = jax.jit(g).lower(jnp.ones((16, 3))).compile().as_text()
    (body,) = bench_flops.hlo_loop_ops(hlo, 100).values()
    assert body["dot"] == 2 * 16 * 3 * 3


@pytest.mark.slow  # slow: over 15 s; the default suite must fit 10 min on 2 cores (README, Tests)
def test_bench_tiny_reports_every_figure():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    proc = subprocess.run([sys.executable, "-m", "ridejax.cli", "bench", "--tiny", "--json",
                           "--quiet"], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout)
    for section, keys in bench.FIGURE_KEYS.items():
        if section == "throughput":
            assert set(r[section]) == {"m151a1", "tracked6"}
            for v in r[section].values():
                assert all(v[k] is not None for k in keys), (section, v)
        else:
            missing = [k for k in keys if k not in r[section]]
            assert not missing, (section, missing)
    for name in ("m151a1", "tracked6"):
        assert r["flops"][name]["xla_ops_per_step"] > 100
        assert 0 < r["flops"][name]["fraction_of_peak"] < 1
    assert r["gradient"]["check"]["grad_finite"]
    assert r["gradient"]["check"]["value_matches_forward"]
    assert r["baselines"]["reference"]["available"]
    assert r["machine"]["cpu"]["cores"] >= 1


def test_section_6_report_states_both_wheel_ratios():
    """Section 6's report from given figures (no process run): the wheel-count ratio of
    XLA's compile seconds against its target, and the steadier CPU ratio of the first ride."""
    from ridejax.bench_process import format_process

    fig = {"unit_s": 2.0, "ride_warm_s": 3.0, "ride_cold_s": 10.0, "ride_no_cache_s": 9.0,
           "compile_jeep": {"compile_s": 4.0, "cpu_s": 8.0, "trace_s": 1.0, "lower_s": 0.5},
           "compile_12_wheels": {"compile_s": 7.0, "cpu_s": 6.0, "trace_s": 1.5,
                                 "lower_s": 0.5},
           "ratios": {"ride_warm_units": 1.5, "compile_12_wheels_vs_jeep": 7.0 / 4.0}}
    text = "\n".join(format_process(fig))
    assert "7.00 s / 4.00 s = 1.75 (target <= 1.5, NOT MET)" in text
    assert "6.00 s / 8.00 s = 0.75" in text


def test_section_6_report_marks_the_issue_time_ratio_and_not_the_emulation():
    """With the issue-time code timed, its ratio is marked against the issue's 1/3; the
    padded emulation on today's code is reported, unmarked; without it, the report says
    why it is missing."""
    from ridejax.bench_process import ISSUE_TIME_COMMIT, format_process

    fig = {"unit_s": 1.0, "ride_warm_s": 1.5, "ride_cold_s": 4.0, "ride_no_cache_s": 4.5,
           "compile_jeep": {"compile_s": 1.0, "cpu_s": 2.0, "trace_s": 0.5, "lower_s": 0.2},
           "compile_12_wheels": {"compile_s": 1.1, "cpu_s": 2.2, "trace_s": 0.5,
                                 "lower_s": 0.2},
           "surface_warm_s": 2.5, "surface_cold_s": 6.0, "surface_padded_s": 12.0,
           "surface_issue_time_s": 15.0, "surface_100_warm_s": 3.0, "surface_refine_runs": 10,
           "ratios": {"ride_warm_units": 1.5, "compile_12_wheels_vs_jeep": 1.1,
                      "surface_warm_units": 2.5, "surface_cold_units": 6.0,
                      "surface_vs_padded": 0.5, "surface_vs_issue_time": 0.4,
                      "surface_100_vs_30": 1.2, "executed_over_useful": 1.09}}
    text = "\n".join(format_process(fig))
    assert f"({ISSUE_TIME_COMMIT}, no cache: 15.00 s): 0.40 (target <= 0.333, NOT MET)" in text
    assert "padded, without cache (12.00 s): 0.50\n" in text
    del fig["surface_issue_time_s"], fig["ratios"]["surface_vs_issue_time"]
    assert f"not timed, no git checkout holding {ISSUE_TIME_COMMIT}" in "\n".join(
        format_process(fig))


def test_section_6_names_the_ml_dtypes_in_the_unit():
    """The unit's line says which ml_dtypes every start-up imported and what it took: the
    version is the installed distribution's (its metadata, not the module's own word)."""
    import importlib.metadata

    from ridejax.bench_process import _ml_dtypes_import, format_process

    got = _ml_dtypes_import(sys.executable, dict(os.environ))
    assert got["version"] == importlib.metadata.version("ml_dtypes")
    assert 0 < got["import_s"] < 60
    fig = {"unit_s": 0.5, "ride_warm_s": 1.0, "ride_cold_s": 4.0, "ride_no_cache_s": 4.5,
           "ml_dtypes": {"version": "9.9.9", "import_s": 0.25},
           "compile_jeep": {"compile_s": 1.0, "cpu_s": 2.0, "trace_s": 0.5, "lower_s": 0.2},
           "compile_12_wheels": {"compile_s": 1.1, "cpu_s": 2.2, "trace_s": 0.5,
                                 "lower_s": 0.2},
           "ratios": {"ride_warm_units": 2.0, "compile_12_wheels_vs_jeep": 1.1}}
    assert "= 0.50 s; of every start-up, import ml_dtypes 9.9.9 0.25 s)" in format_process(
        fig)[0]


def test_issue_time_code_is_the_commit_of_the_day_issue_12_was_filed(tmp_path):
    """``issue_time_code`` extracts that commit's package (read-only: ``git archive``):
    its files are the commit's, not this checkout's (a module this session added is
    absent), and the terrains it runs over come with it."""
    from ridejax.bench_process import ISSUE_TIME_COMMIT, issue_time_code

    here = subprocess.run(["git", "rev-parse", "--is-inside-work-tree"], capture_output=True,
                          cwd=REPO)
    has = subprocess.run(["git", "cat-file", "-e", ISSUE_TIME_COMMIT], capture_output=True,
                         cwd=REPO)
    if here.returncode or has.returncode:
        pytest.skip("not a git checkout holding the issue-time commit")
    old = issue_time_code(tmp_path)
    assert (old / "ridejax" / "cli.py").is_file()
    assert (old / "terrains" / "random").is_dir()
    assert not (old / "ridejax" / "_ahead.py").exists()  # added after issue 12 was filed
    want = subprocess.run(["git", "show", f"{ISSUE_TIME_COMMIT}:ridejax/cli.py"],
                          capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert (old / "ridejax" / "cli.py").read_text() == want
