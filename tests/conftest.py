"""Test configuration: float64 everywhere (the reference and validation precision).

Memory: a test process releases its compiled programs (``jax.clear_caches``) after the
module that takes it past ``_KEEP_BELOW_MB`` resident, so it never holds the whole
suite's programs (it grew to 6 GB), and modules in between share what they traced.
What a later module compiles again comes from a compilation cache on disk that lives for
the session (one folder, shared by pytest-xdist's workers), so the release costs a load,
not a compile, and a program that both workers need is compiled once.
"""

import ctypes
import gc
import os


def _add_xla_flag(flag: str) -> None:
    """``flag`` appended to ``XLA_FLAGS`` unless the user set that option already."""
    flags = os.environ.get("XLA_FLAGS", "")
    if flag.split("=")[0] not in flags:
        os.environ["XLA_FLAGS"] = " ".join(filter(None, [flags, flag]))


# The tests check what the programs compute, not how fast: XLA's LLVM back end at its
# lowest optimisation level compiles the same HLO programs faster (XLA time of
# test_gradients + test_adjoint 221 s -> 171 s; the suite's CPU 1464 s -> 1307 s, both on
# a loaded box), at the price of slower machine code, which the tests' short runs do not
# feel.  It can change rounding (a multiply-add fused or not), which every
# tolerance here already covers: each compares programs that XLA compiles differently
# anyway (a batch against a run alone, a block kernel against one scan).  Speed is
# measured by ``ridejax bench``, at XLA's default level.  Set before JAX starts its
# back end, and inherited by the processes the tests start (the command line, notebooks).
_add_xla_flag("--xla_backend_optimization_level=0")

# For the same reason, XLA:CPU's older (non-MLIR) fusion emitters: the same HLO programs,
# compiled in about half the CPU time (jeep, 3 000-step run, CPU seconds of
# ``.compile()``, O0: forward 5.5 -> 2.85 s, its gradient 9.4 -> 5.6 s); values equal to
# rounding (a gradient 1.2e-13 relative).  XLA is retiring that route and a flag it no
# longer knows aborts the process, so it is used only where a child process started with
# it runs (asked once per session; the answer is passed on to workers and subprocesses).
# What users run (the new emitters, XLA's default level) stays covered: the packaging
# test (tests/test_packaging.py) runs the Appendix I job from the installed wheel with
# XLA's own flags and checks it against the report.
_LEGACY = "--xla_cpu_use_fusion_emitters=false"
_PROBED = "RIDEJAX_TEST_LEGACY_EMITTERS"
if _PROBED not in os.environ:
    import subprocess
    import sys

    _env = {**os.environ, "XLA_FLAGS": f"{os.environ['XLA_FLAGS']} {_LEGACY}"}
    _ok = subprocess.run([sys.executable, "-c", "import jax; jax.devices('cpu')"], env=_env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode == 0
    os.environ[_PROBED] = "1" if _ok else "0"
if os.environ[_PROBED] == "1":
    _add_xla_flag(_LEGACY)

# The ``ridejax`` command keeps compiled programs in the user's cache folder by default
# (``~/.cache/ridejax/jax``); the commands the tests start write into a folder of the
# session's instead (made once, by the first process, and inherited), so a test run
# neither fills the user's cache nor starts from what an earlier run left there.
_SESSION_CACHE = "RIDEJAX_TEST_SESSION_CACHE"
if _SESSION_CACHE not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ[_SESSION_CACHE] = os.environ["RIDEJAX_CACHE_DIR"] = tempfile.mkdtemp(
        prefix="ridejax-test-cache-")
    atexit.register(shutil.rmtree, os.environ[_SESSION_CACHE], ignore_errors=True)

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(scope="session", autouse=True)
def _session_compilation_cache(tmp_path_factory):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # One folder for the session's workers (their base folders share a parent): a
        # program one worker compiled, the other loads.  JAX writes an entry once and a
        # reader that meets a half-written one warns and compiles (never a wrong program:
        # a truncated entry fails to decompress).
        folder = tmp_path_factory.getbasetemp().parent / "jax-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("jax-cache")
    before = {k: getattr(jax.config, k) for k in (
        "jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")}
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Loading a program takes milliseconds; anything slower than that to compile is kept.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.05)
    yield folder
    for k, v in before.items():
        jax.config.update(k, v)


def _return_freed_memory() -> None:
    """Hand the heap's free pages back to the system (glibc keeps them by default)."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: nothing to do
        pass


_KEEP_BELOW_MB = 900.0
"""A test process keeps its compiled programs between modules while it holds less than
this (resident), and releases them after the module that crossed it."""


def _resident_mb() -> float:
    """This process's resident memory, MB; infinite where /proc is not there (release)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return float("inf")


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    yield
    # Releasing after every module bounded the memory but made each later module trace
    # and load again what an earlier one had (the traces alone were ~13 % of the suite's
    # time): release only when the process has grown.
    if _resident_mb() >= _KEEP_BELOW_MB:
        jax.clear_caches()
        gc.collect()
        _return_freed_memory()


# The longest files first, longest to shortest: pytest-xdist's ``loadfile`` (the README's
# command) hands a worker the next file when it is almost done with its last, so this is
# the longest-first rule of list scheduling, and the suite ends on short files instead of
# one worker running a long one alone.  The notebooks start at once, on one worker, while
# the other works through the rest.  Order measured with ``--durations=0`` (2026-12-17);
# files not listed follow in their collected order.
_LONGEST_FIRST = (
    "test_notebooks.py", "test_fuzz.py", "test_dynamics.py", "test_validate.py",
    "test_compile_once.py", "test_leveling.py", "test_gradients.py", "test_speed_limit.py",
    "test_reference.py", "test_adjoint.py", "test_sweep.py", "test_record.py",
    "test_bcret.py", "test_limit_uncertainty.py", "test_appendix_i.py", "test_metrics.py",
    "test_packaging.py", "test_equilibrium_robust.py", "test_bench.py",
)


def pytest_configure(config):
    # pytest-xdist's loadfile otherwise sends the files with the most tests first, which
    # puts the notebooks (few tests, four minutes) last.
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: order kept within
