"""The one XLA option that matters for ridejax on CPU: whole time loops in one kernel.

XLA:CPU compiles a ``while`` loop into a single kernel only when the loop's state is
under 1 KiB per iteration (``xla_cpu_small_while_loop_byte_threshold``).  A run's time
loop is far over that (it carries the buffers its samples are written into), so by
default every RK4 step dispatches ~30 small kernels: about 3.5 us of fixed cost per
step, which makes the Appendix I run take ~35 ms instead of ~3 ms, and a batched
sweep 1.6x slower (``studies/benchmarks.md``).  Raising the threshold changes no
number, only how the loop is compiled.

The option is process-wide and read once, when JAX starts its CPU backend; JAX cannot
set it per compilation.  So it has to be in ``XLA_FLAGS`` before the first
computation, which :func:`use_fast_cpu_loops` arranges (the way
``numpyro.set_host_device_count`` sets its flag).  The ``ridejax`` command line calls
it at start-up, with one XLA CPU device per core (:func:`use_cpu_devices`, so that a
sweep's batch is sharded over every core); set ``RIDEJAX_FAST_CPU_LOOPS=0`` to keep
XLA's defaults.  In a notebook or script, call them right after ``import ridejax``.
"""

from __future__ import annotations

import os
import tempfile
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ._compile_options import QUICK_COMPILE_OPTIONS, quick_compile_options

__all__ = ["FAST_CPU_LOOPS_OPTION", "FAST_CPU_LOOPS_FLAG", "use_fast_cpu_loops",
           "use_cpu_devices", "default_cache_dir", "use_compilation_cache", "CompileStats",
           "compile_stats", "QUICK_COMPILE_OPTIONS", "quick_compile_options"]

FAST_CPU_LOOPS_OPTION = "xla_cpu_small_while_loop_byte_threshold=1000000000"
"""The backend option: loops with up to 1 GB of state per iteration are one kernel."""

FAST_CPU_LOOPS_FLAG = f"--xla_backend_extra_options={FAST_CPU_LOOPS_OPTION}"
"""The same, as an ``XLA_FLAGS`` entry."""

_EXTRA = "--xla_backend_extra_options="


def _with_option(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with the option added, other options kept."""
    if "xla_cpu_small_while_loop_byte_threshold" in flags:
        return flags  # the user chose a value: theirs stands
    parts = flags.split()
    for i, p in enumerate(parts):
        if p.startswith(_EXTRA):
            # One map-valued flag: a second occurrence would replace the first.
            rest = p[len(_EXTRA):]
            parts[i] = _EXTRA + (f"{rest},{FAST_CPU_LOOPS_OPTION}" if rest else
                                 FAST_CPU_LOOPS_OPTION)
            return " ".join(parts)
    return " ".join(parts + [FAST_CPU_LOOPS_FLAG])


def backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - private module moved: assume not started
        return False
    started = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(started()) if started is not None else False


def _set_flag(present: str, add: Callable[[str], str], caller: str, why: str = "") -> bool:
    """The steps of both setters: an ``XLA_FLAGS`` that holds ``present`` stands (True);
    after JAX's backend started, a warning naming ``caller`` (False); else
    ``XLA_FLAGS = add(XLA_FLAGS)`` (True)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if present in flags:
        return True
    if backend_started():
        warnings.warn(f"{caller}() was called after JAX started its backend; call it before "
                      f"the first computation{why}", stacklevel=3)
        return False
    os.environ["XLA_FLAGS"] = add(flags)
    return True


def use_fast_cpu_loops() -> bool:
    """Compile whole time loops into one kernel on CPU (speed only; results unchanged).

    Adds :data:`FAST_CPU_LOOPS_OPTION` to ``XLA_FLAGS`` for this process, keeping any
    other flags (and a threshold the user set).  Must run before JAX's first
    computation.

    Returns:
        True when the option is in effect (set now, or already in ``XLA_FLAGS`` when
        the backend started); False, with a warning, when JAX's backend had already
        started without it (restart the kernel and call this first).
    """
    return _set_flag("xla_cpu_small_while_loop_byte_threshold", _with_option,
                     "use_fast_cpu_loops", " (XLA reads XLA_FLAGS once)")


_DEVICES = "--xla_force_host_platform_device_count"


def use_cpu_devices(n: int | None = None) -> bool:
    """Expose ``n`` XLA CPU devices (default: the usable cores), so sweeps use every core.

    A sweep shards its batch over ``jax.devices()`` (:mod:`ridejax.sweep`); on CPU, XLA
    runs one device's loop on one core, so one device leaves the other cores idle.
    Single runs are unaffected (they run on the first device).  Like
    :func:`use_fast_cpu_loops`: process-wide, before the first computation, a count the
    user set stands.

    Returns:
        True when set now or already set; False, with a warning, when JAX's backend had
        already started.
    """
    def add(flags: str) -> str:
        count = n
        if count is None:
            try:
                count = len(os.sched_getaffinity(0))
            except AttributeError:  # pragma: no cover - not on Linux
                count = os.cpu_count() or 1
        return " ".join(p for p in (flags, f"{_DEVICES}={int(count)}") if p)

    return _set_flag(_DEVICES, add, "use_cpu_devices")


def configure_command_line() -> None:
    """The ``ridejax`` command's process settings (skipped when JAX already runs here,
    e.g. ``cli.main`` called from a notebook or a test)."""
    if os.environ.get("RIDEJAX_FAST_CPU_LOOPS", "1") == "0" or backend_started():
        return
    use_fast_cpu_loops()
    use_cpu_devices()


# -- the persistent compilation cache ----------------------------------------------------

CACHE_DIR_ENV = "RIDEJAX_CACHE_DIR"
"""Environment variable: the folder of ridejax's compilation cache."""

CACHE_SWITCH_ENV = "RIDEJAX_CACHE"
"""Environment variable: ``0`` turns the ``ridejax`` command's compilation cache off."""


def default_cache_dir() -> Path:
    """Where compiled kernels are kept: ``$RIDEJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/ridejax/jax``, else ``~/.cache/ridejax/jax``."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ridejax" / "jax"


def use_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep compiled XLA programs on disk, so a later process loads instead of compiling.

    Turns on JAX's persistent compilation cache (``jax_compilation_cache_dir``) in
    ``path`` (default :func:`default_cache_dir`), for every program however fast it
    compiled: a ``ridejax ride`` compiles a few programs of 0.1-3 s each, and loading
    one takes milliseconds.  The cache is keyed by the program, the XLA flags, the
    devices and the JAX version, so a stale entry is never used; it is safe to delete
    the folder at any time.  Call it before the first computation (a program compiled
    earlier in the process is not written).  The ``ridejax`` command calls it at
    start-up unless ``--no-cache`` or ``RIDEJAX_CACHE=0``; the Python API leaves it to
    the caller.

    A folder that cannot be created or written is not an error: a warning says so and
    the process compiles as usual.  A damaged entry is read as a miss (JAX warns and
    compiles).

    Returns:
        The folder in use, or None when the cache could not be turned on.
    """
    import jax

    folder = Path(path).expanduser() if path is not None else default_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as e:
        warnings.warn(f"compilation cache {folder}: cannot write there ({e.strerror or e}); "
                      "compiling without it", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    from . import _aot

    try:
        (folder / "exported").mkdir(exist_ok=True)
        _aot.set_folder(folder / "exported")
    except OSError:
        _aot.set_folder(None)
    return folder


@dataclass
class CompileStats:
    """What JAX spent on making programs, from its monitoring events (s, counts).

    ``trace_s`` tracing to jaxprs, ``lower_s`` lowering to StableHLO, ``compile_s``
    XLA compiles and persistent-cache loads, and the executables ridejax keeps itself
    (:mod:`ridejax._aot`) loaded (``cache_hits`` of the ``compiles`` requests were
    loaded, ``cache_misses`` compiled and written).  ``background_s``:
    the part of those seconds spent on threads other than the main one (a kernel
    compiled ahead, :mod:`ridejax._ahead`), alongside the main thread's work.
    """

    traces: int = 0
    trace_s: float = 0.0
    lowerings: int = 0
    lower_s: float = 0.0
    compiles: int = 0
    compile_s: float = 0.0
    cache_hits: int = 0
    cache_misses: int = 0
    background_s: float = 0.0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def snapshot(self) -> CompileStats:
        with self._lock:
            return CompileStats(self.traces, self.trace_s, self.lowerings, self.lower_s,
                                self.compiles, self.compile_s, self.cache_hits,
                                self.cache_misses, self.background_s)

    def __sub__(self, other: CompileStats) -> CompileStats:
        return CompileStats(*(getattr(self, k) - getattr(other, k) for k in (
            "traces", "trace_s", "lowerings", "lower_s", "compiles", "compile_s",
            "cache_hits", "cache_misses", "background_s")))


_STATS: CompileStats | None = None


def compile_stats() -> CompileStats:
    """The process's running :class:`CompileStats` (listening starts at the first call;
    take a ``snapshot()`` before and subtract)."""
    global _STATS
    if _STATS is None:
        from jax import monitoring

        stats = CompileStats()
        from . import _aot

        durations = {"/jax/core/compile/jaxpr_trace_duration": ("traces", "trace_s"),
                     "/jax/core/compile/jaxpr_to_mlir_module_duration": ("lowerings", "lower_s"),
                     "/jax/core/compile/backend_compile_duration": ("compiles", "compile_s"),
                     _aot.LOAD_EVENT: ("compiles", "compile_s")}
        counts = {"/jax/compilation_cache/cache_hits": "cache_hits",
                  "/jax/compilation_cache/cache_misses": "cache_misses"}

        def on_duration(event, secs, **_):
            if event in durations:
                n, t = durations[event]
                with stats._lock:
                    setattr(stats, n, getattr(stats, n) + 1)
                    setattr(stats, t, getattr(stats, t) + secs)
                    if event == _aot.LOAD_EVENT:  # a kept executable: the cache served it
                        stats.cache_hits += 1
                    if threading.current_thread() is not threading.main_thread():
                        stats.background_s += secs

        def on_event(event, **_):
            if event in counts:
                with stats._lock:
                    setattr(stats, counts[event], getattr(stats, counts[event]) + 1)

        monitoring.register_event_duration_secs_listener(on_duration)
        monitoring.register_event_listener(on_event)
        _STATS = stats
    return _STATS
