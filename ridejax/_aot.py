"""Traced programs kept on disk, so that a warm process neither traces nor lowers them.

JAX's persistent compilation cache (:func:`ridejax.xla_options.use_compilation_cache`)
skips XLA's compile, but it is keyed by the lowered program, so every process still
traces and lowers each kernel first: for the static solve and the RK4 step that is most
of what a warm ``ridejax ride`` waits for.  :func:`kept` wraps an eager entry point so
that, when the cache folder is set, its traced and lowered form is serialized with
``jax.export`` beside the compilation cache and loaded by later processes; the loaded
module is then compiled through the persistent cache (a load, not a compile).

Beside each exported program its compiled executable is kept too, at top level
(:class:`_TopLevel`, ``jax.experimental.serialize_executable``): a warm process loads
it and runs, neither lowering the exported module (0.2-0.3 s of Python for the sweep
kernel, most of a warm ``ride``'s programs' time) nor asking the compilation cache.

The key is everything the program depends on: the function, the source of every
ridejax module (any edit makes new keys), the JAX version, the argument tree with its
static values, and every array's shape, dtype and sharding; an executable's key adds
jaxlib's version, the backend, ``XLA_FLAGS``, the compile options and the devices each
argument is on.  Programs called eagerly go
through here, sharded ones with their ``NamedSharding`` (under a trace, or with the
cache off, the plain ``equinox.filter_jit`` runs).  Any failure to read or write an
entry falls back to the plain path: the cache can only save time, never change or fail
a run.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import tempfile
import threading
import time
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

__all__ = ["enabled", "kept", "set_folder", "top_level"]

_FOLDER: list[Path | None] = [None]
_LOADED: dict[str, object] = {}


def set_folder(path: Path | None) -> None:
    """Where exported programs are kept (None: nowhere; the plain jit path)."""
    _FOLDER[0] = None if path is None else Path(path)
    _LOADED.clear()


def enabled() -> bool:
    """Whether programs are kept on disk (the cache folder is set)."""
    return _FOLDER[0] is not None


@functools.cache
def _source_hash() -> str:
    h = hashlib.sha256(jax.__version__.encode())
    for p in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _key(fun, static, treedef, leaves) -> str:
    sig = (fun.__module__, fun.__qualname__, _source_hash(), str(treedef),
           str(jax.tree.structure(static)), repr(jax.tree.leaves(static)),
           tuple((tuple(x.shape), str(x.dtype), _sharding_key(x)) for x in leaves))
    return hashlib.sha256(repr(sig).encode()).hexdigest()[:40]


def _hashable(static):
    leaves, tree = jax.tree.flatten(static)
    try:
        hash(tuple(leaves))
        return tree, tuple(leaves)
    except TypeError:
        return tree, repr(leaves)


def _named_sharding(x):
    s = getattr(x, "sharding", None)
    return s if isinstance(s, jax.sharding.NamedSharding) else None


def _sharding_key(x) -> str:
    s = _named_sharding(x)
    return "" if s is None else f"{s.spec}@{s.mesh.devices.size}"


def _load_or_export(fun, key: str, static, treedef, leaves):
    from jax import export

    path = _export_path(fun, key)
    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # absent or damaged: export again
        pass

    def flat(*xs):
        return fun(*eqx.combine(jax.tree.unflatten(treedef, list(xs)), static))

    # Sharded arguments (a sweep's batch over the devices) keep their layout, so the
    # exported program runs on as many devices as the jitted one would.
    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=_named_sharding(x))
             for x in leaves]
    exp = export.export(jax.jit(flat))(*specs)
    try:
        blob = exp.serialize()
    except Exception:  # an unserializable tree: not kept
        return exp
    _write_atomic(path, blob)  # an unwritable folder: not kept
    return exp


def _export_path(fun, key: str) -> Path:
    return _FOLDER[0] / f"{fun.__name__}-{key}.jaxexport"


_CACHE_HITS = threading.local()  # per thread: did JAX's compilation cache serve a compile


def _on_event(event, **_):
    if event == "/jax/compilation_cache/cache_hits":
        _CACHE_HITS.seen = True


jax.monitoring.register_event_listener(_on_event)

LOAD_EVENT = "/ridejax/aot/executable_load_duration"
"""The :mod:`jax.monitoring` duration event of an executable loaded by :class:`_TopLevel`
(:func:`ridejax.xla_options.compile_stats` counts it as a compile served by the cache)."""


def _write_atomic(path: Path, blob: bytes) -> None:
    """``blob`` into ``path`` through a temporary file beside it (never a partial file);
    any failure (an unwritable folder) leaves nothing behind and is not raised."""
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
    except Exception:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _placement(x) -> str:
    """Where an argument lives, for an executable's key: its devices and layout."""
    s = getattr(x, "sharding", None)
    # A spec without a sharding is compiled for the default device, where an array
    # made without one lives too.
    ids = [jax.devices()[0].id] if s is None else sorted(d.id for d in s.device_set)
    return f"{getattr(s, 'spec', '')}@{ids}"


@functools.cache
def _lapack_ready() -> bool:
    """Whether LAPACK's function table is set up, as JAX does when it lowers a call of
    it (a linear solve).  A loaded executable skips that lowering, and its LAPACK calls
    would jump through an empty table (a crash): without this, no executable calling
    LAPACK is loaded."""
    try:
        from jax._src.lax.linalg import initialize_lapack  # private: may move
    except ImportError:  # pragma: no cover
        return False
    import sys

    if "scipy.linalg" in sys.modules:
        initialize_lapack()
        return True
    # jaxlib takes LAPACK's and BLAS's function pointers from SciPy's two Cython
    # modules, and importing them imports all of scipy.linalg first (0.2 s, in every
    # warm process that loads the static solve).  The two extensions alone load in
    # ~10 ms; they are then taken out of sys.modules again, so that a later import of
    # scipy.linalg goes its usual way (the library stays loaded: the pointers hold).
    names = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
    try:
        _load_extensions_alone(names)
        initialize_lapack()
    except Exception:  # noqa: BLE001 - a layout we do not know: the usual way
        for n in names:
            sys.modules.pop(n, None)
        initialize_lapack()
    finally:
        for n in names:
            sys.modules.pop(n, None)
    return True


def _load_extensions_alone(names) -> None:
    """Load extension modules ``names`` (``package.sub.mod``) into ``sys.modules``
    without running their packages' ``__init__``."""
    import importlib.machinery
    import importlib.util
    import sys

    for full in names:
        top, *mid, leaf = full.split(".")
        folder = Path(importlib.util.find_spec(top).submodule_search_locations[0], *mid)
        suffixes = importlib.machinery.EXTENSION_SUFFIXES
        path = next(folder / (leaf + s) for s in suffixes if (folder / (leaf + s)).exists())
        loader = importlib.machinery.ExtensionFileLoader(full, str(path))
        spec = importlib.util.spec_from_file_location(full, path, loader=loader)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[full] = mod
        loader.exec_module(mod)


def _past_jax_cache():
    """A context in which this thread's compiles write nothing to JAX's persistent
    cache (an executable it would serve could not be kept, :meth:`_TopLevel._compile`),
    or a no-op where JAX has no such thread-local setting."""
    try:
        from jax._src.config import persistent_cache_min_compile_time_secs as min_s  # private
        return min_s(float("inf"))
    except (ImportError, TypeError):  # pragma: no cover
        return contextlib.nullcontext()


def _keepable(exp) -> bool:
    """Whether an exported program's executable may be kept: it calls no external code
    but LAPACK's (set up by :func:`_lapack_ready` before any load; anything else, a
    host callback or a library JAX sets up when lowering, is compiled every time)."""
    import re

    if b"custom_call" not in exp.mlir_module_serialized:  # cheap: most have none
        return True
    targets = set(re.findall(r"custom_call @(\w+)", exp.mlir_module()))
    return all(t.startswith("lapack_") for t in targets)


@functools.cache
def _host_cpu() -> str:
    """The processor executables are compiled for (XLA:CPU targets the host's
    instruction set): its model and feature flags, so that a cache folder shared with
    another machine never hands one over."""
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f.read().splitlines()
                     if ln.startswith(("model name", "flags", "Features"))]
        info = "|".join(dict.fromkeys(lines))
    except OSError:  # not Linux
        info = ""
    return hashlib.sha256(f"{platform.machine()}|{platform.processor()}|{info}".encode()
                          ).hexdigest()[:16]


def _execution_devices(leaves) -> list:
    """The devices a program over these arguments runs on, in its mesh's order (the
    widest argument's: a sharded batch's mesh; else the one device it is on)."""
    best: list = []
    for x in leaves:
        s = getattr(x, "sharding", None)
        if s is None:
            continue
        devs = (list(s.mesh.devices.flat) if isinstance(s, jax.sharding.NamedSharding)
                else sorted(s.device_set, key=lambda d: d.id))
        if len(devs) > len(best):
            best = devs
    return best or [jax.devices()[0]]


def _executable_path(base: Path, quick: bool, where: tuple, devices: list) -> Path:
    """The kept executable of export ``base`` for arguments placed ``where``."""
    import jaxlib

    sig = (base.name, jaxlib.__version__, jax.default_backend(),
           jax.devices()[0].client.platform_version, _host_cpu(),
           os.environ.get("XLA_FLAGS", ""), quick, where, tuple(d.id for d in devices))
    h = hashlib.sha256(repr(sig).encode()).hexdigest()[:40]
    return base.parent / f"{base.name.split('-')[0]}-{h}.xlaexe"


def _given(leaves) -> list:
    """Arrays as given (a committed one lowers to another module than a spec without a
    sharding), specs with their sharding."""
    return [x if eqx.is_array(x) else jax.ShapeDtypeStruct(
        x.shape, x.dtype, sharding=_named_sharding(x)) for x in leaves]


class _TopLevel:
    """An exported program called at top level, through its executable kept on disk.

    The first call for a placement of the arguments loads the executable from
    ``base``'s file for that placement (``jax.experimental.serialize_executable``), or
    else lowers and compiles ``jitted`` (through JAX's persistent cache) and writes the
    executable there.  A file that cannot be read or loaded is compiled again; one that
    cannot be written is not kept.  Thread-safe (a compile-ahead thread and the caller
    may ask at once: one of them compiles).
    """

    def __init__(self, exp, options, base: Path, quick: bool):
        # ``options()``: the compile options, asked only to compile (for the quick ones
        # XLA is probed with two small programs, which a loading process need not do);
        # ``quick`` stands for them in the key.
        self.exp, self.options, self.base, self.quick = exp, options, base, quick
        self._jitted = None
        self.compiled: dict[tuple, object] = {}
        self.lock = threading.Lock()
        self.keep: bool | None = None  # _keepable(exp), asked before writing
        self.loaded: dict = {}  # executables read from disk, not yet run once: their files

    def jitted(self):
        if self._jitted is None:
            self._jitted = jax.jit(self.exp.call, compiler_options=self.options())
        return self._jitted

    def _path(self, where: tuple, devices: list) -> Path:
        return _executable_path(self.base, self.quick, where, devices)

    def _load(self, path: Path, devices: list):
        from jax.experimental.serialize_executable import deserialize_and_load

        t0 = time.perf_counter()
        try:
            blob = path.read_bytes()
        except OSError:
            return None
        try:
            c = deserialize_and_load(blob, self.exp.in_tree, self.exp.out_tree,
                                     execution_devices=devices)
        except Exception:  # damaged, or from another runtime: compile again
            return None
        jax.monitoring.record_event_duration_secs(LOAD_EVENT, time.perf_counter() - t0)
        return c

    def _compile(self, path: Path | None, leaves, lowered):
        from jax.experimental.serialize_executable import serialize

        low = self.jitted().lower(*leaves)
        if lowered is not None:
            lowered()
        if path is not None and self.keep is None:  # the module's text: only to compile
            self.keep = _keepable(self.exp)
        keep = path is not None and self.keep
        # An executable JAX loaded from its cache does not serialize whole (jaxlib
        # 0.10.2: the copy's kernels are missing, "Function ... not found" when run), so
        # JAX's cache is given no copy of one to be kept: else a program exported again
        # (a new ridejax) would find JAX's copy, never be kept, and every later process
        # would pay JAX's slower load.  (The kept file is the cache for these.)
        with _past_jax_cache() if keep else contextlib.nullcontext():
            _CACHE_HITS.seen = False
            c = low.compile()
        if not keep or _CACHE_HITS.seen:
            return c
        try:
            blob, _, _ = serialize(c)
        except Exception:  # not serializable here: kept in this process only
            return c
        _write_atomic(path, blob)
        return c

    def compiled_for(self, leaves, lowered=None):
        """The executable for these arguments (arrays or specs with their sharding).

        ``lowered``: called once no Python work is left (after the lowering, before
        XLA's compile; before an executable kept on disk is read; at the end when this
        process has it already)."""
        where = tuple(_placement(x) for x in leaves)
        c = self.compiled.get(where)
        if c is None:
            with self.lock:
                c = self.compiled.get(where)
                if c is None:
                    devices = _execution_devices(leaves)
                    # Any kept file was judged keepable when written (_compile); loading
                    # one that calls LAPACK needs its table (set up once: ~0.1 s).
                    lapack = b"lapack_" in self.exp.mlir_module_serialized
                    path = (self._path(where, devices)
                            if not lapack or _lapack_ready() else None)
                    if lowered is not None and path is not None and path.exists():
                        # Nothing to lower: the waiting thread may go on now.
                        lowered()
                        lowered = None
                    c = None if path is None else self._load(path, devices)
                    if c is None:
                        c, lowered = self._compile(path, leaves, lowered), None
                    else:
                        self.loaded[c] = path
                    self.compiled[where] = c
        if lowered is not None:
            lowered()
        return c

    def __call__(self, *leaves):
        c = self.compiled_for(leaves)
        if c not in self.loaded:
            return c(*leaves)
        try:
            out = c(*leaves)
        except jax.errors.JaxRuntimeError:
            # A kept executable that does not run here (it was loaded, so the program
            # itself compiled and ran before): drop it and compile the program.
            with self.lock:
                with contextlib.suppress(OSError):
                    self.loaded.pop(c).unlink()
                c = self._compile(None, leaves, None)
                self.compiled[tuple(_placement(x) for x in leaves)] = c
            return c(*leaves)
        self.loaded.pop(c, None)  # it ran: from now on called directly
        return out


def top_level() -> bool:
    """Whether no JAX trace is active (jit, grad, vmap): a call here is compiled alone."""
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # pragma: no cover - private name moved: assume nested
        return False
    return trace_state_clean()


def kept(fun=None, *, once: bool = False, results: bool = False):
    """``equinox.filter_jit(fun)``, with its traced form kept on disk (see the module).

    ``once=True`` marks a program that runs once per vehicle or call (the static solve,
    the validation's linearisation): it is compiled for compile speed
    (:func:`ridejax.xla_options.quick_compile_options`).  ``results=True`` also keeps
    what a top-level call returns, keyed by its executable's key and the bytes of every
    argument array (:func:`_result_path`): a later call with the same arguments reads
    it instead of loading and running the program (for a pure function of its
    arguments whose result is small: the static solve of a vehicle).  Use as ``@kept``
    or ``@kept(once=True)``.
    """
    if fun is None:
        return functools.partial(kept, once=once, results=results)

    @functools.cache
    def quick() -> dict | None:
        # Asked at the first call, of the backend then running.
        from ._compile_options import quick_compile_options

        return quick_compile_options() or None

    @functools.cache
    def jitted(top: bool):
        # JAX takes compile options only for a top-level jit: called inside another
        # trace (a gradient, a jitted caller) the program is inlined into that one.
        return eqx.filter_jit(fun, compiler_options=quick() if once and top else None)

    def loaded(args, is_leaf):
        """``(programs or None, leaves)``: the exported program for ``args`` (loaded,
        or exported and kept), jitted at top level (with the quick options when
        ``once``) and nested; None under a trace or where it cannot be exported (the
        plain path then)."""
        static, treedef, leaves = _flat(args, is_leaf)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):  # under a trace
            return None, leaves
        # The dict key is cheap to build (hashable pieces); the file key (a digest of
        # their text and the source) only on a first call.
        fast = (fun, treedef, _hashable(static),
                tuple((x.shape, x.dtype, _sharding_key(x)) for x in leaves))
        if fast not in _LOADED:
            try:
                key = _key(fun, static, treedef, leaves)
                exp = _load_or_export(fun, key, static, treedef, leaves)
                _LOADED[fast] = {
                    True: _TopLevel(exp, lambda: quick() if once else None,
                                    _export_path(fun, key), once),
                    False: jax.jit(exp.call)}
            except Exception:  # e.g. a tree jax.export cannot describe
                _LOADED[fast] = None
        return _LOADED[fast], leaves

    @functools.wraps(fun)
    def call(*args):
        if _FOLDER[0] is None:
            return jitted(top_level())(*args)
        run, leaves = loaded(args, eqx.is_array)
        if run is None:
            return jitted(top_level())(*args)
        top = top_level()
        path = _result_path(run[True], once, leaves) if results and top else None
        if path is not None:
            got = _read_result(path, run[True].exp.out_tree,
                               _execution_devices(_given(leaves))[0])
            if got is not None:
                return got
        out = run[top](*leaves)
        if path is not None:
            _write_result(path, out)
        return out

    def precompile(*args, lowered=None) -> bool:
        """Compile the top-level program for ``args`` now, without running it.

        ``args`` as for a call, any array given as a ``jax.ShapeDtypeStruct`` (with its
        sharding): a later call with arrays of those shapes, dtypes and shardings finds
        the program compiled.  For a background thread (:mod:`ridejax._ahead`): XLA
        compiles without the GIL, so the caller's thread goes on meanwhile.  Only with
        the cache folder set (else nothing is done: False); False for a program that
        cannot be exported, as a call would then take the plain path.  ``lowered``: called
        (no argument) once the Python part (export, lowering) is done, before XLA's.
        """
        if _FOLDER[0] is None:
            return False
        if results and _result_on_disk(args):
            # A call will read the result: nothing to compile or load.
            if lowered is not None:
                lowered()
            return False
        if lowered is not None and _kept_on_disk(args):
            # Only a load is left (the export is read first): the waiting thread goes on.
            lowered()
            lowered = None
        run, leaves = loaded(args, _array_or_spec)
        if run is None:
            return False
        run[True].compiled_for(_given(leaves), lowered)
        return True

    def _kept_on_disk(args) -> bool:
        try:
            static, treedef, leaves = _flat(args, _array_or_spec)
            given = _given(leaves)
            base = _export_path(fun, _key(fun, static, treedef, leaves))
            return _executable_path(base, once, tuple(_placement(x) for x in given),
                                    _execution_devices(given)).exists()
        except Exception:  # e.g. a tree that cannot be keyed: the plain path decides
            return False

    def _result_on_disk(args) -> bool:
        try:
            run, leaves = loaded(args, _array_or_spec)
            if run is None or not all(eqx.is_array(x) for x in leaves):
                return False
            path = _result_path(run[True], once, leaves)
            return path is not None and path.exists()
        except Exception:  # noqa: BLE001 - the call decides
            return False

    call.precompile = precompile
    return call


def _result_path(top: _TopLevel, quick: bool, leaves) -> Path | None:
    """Where a top-level call's result is kept: the executable's key (program,
    runtime, host processor, flags, placement) and a digest of the argument arrays;
    None for a program over several devices (only one device's results are kept)."""
    try:
        given = _given(leaves)
        devices = _execution_devices(given)
        if len(devices) != 1:
            return None
        exe = _executable_path(top.base, quick, tuple(_placement(x) for x in given), devices)
        h = hashlib.sha256(exe.name.encode())
        for x in leaves:
            a = np.asarray(x)
            h.update(f"{a.dtype}{a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes())
    except Exception:  # noqa: BLE001 - an argument that cannot be read: not kept
        return None
    return exe.with_name(f"{exe.stem}-{h.hexdigest()[:40]}.result.npz")


def _read_result(path: Path, out_tree, device):
    """The result kept at ``path`` (jax arrays in ``out_tree``, committed to ``device``
    as the program's own outputs are: a later program then sees the arrays it would
    have seen), or None: absent, damaged or of another shape of tree, in which case the
    program runs."""
    import io

    try:
        with np.load(io.BytesIO(path.read_bytes()), allow_pickle=False) as z:
            arrays = [z[f"r{i}"] for i in range(len(z.files))]
    except Exception:  # noqa: BLE001 - absent or damaged
        return None
    if len(arrays) != out_tree.num_leaves:
        return None
    return jax.tree.unflatten(out_tree, [jax.device_put(a, device) for a in arrays])


def _write_result(path: Path, out) -> None:
    import io

    try:
        buf = io.BytesIO()
        np.savez(buf, **{f"r{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(out))})
    except Exception:  # noqa: BLE001 - not an array result: not kept
        return
    _write_atomic(path, buf.getvalue())


def _flat(args, is_leaf):
    """``(static, treedef, leaves)``: ``args`` split into its static part and the flat
    leaves ``is_leaf`` picks (what a program's keys are made of)."""
    dyn, static = eqx.partition(args, is_leaf)
    leaves, treedef = jax.tree.flatten(dyn)
    return static, treedef, leaves


def _array_or_spec(x) -> bool:
    return eqx.is_array(x) or isinstance(x, jax.ShapeDtypeStruct)
