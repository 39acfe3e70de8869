"""Traced programs kept on disk, so that a warm process neither traces nor lowers them.

JAX's persistent compilation cache (:func:`ridejax.xla_options.use_compilation_cache`)
skips XLA's compile, but it is keyed by the lowered program, so every process still
traces and lowers each kernel first: for the static solve and the RK4 step that is most
of what a warm ``ridejax ride`` waits for.  :func:`kept` wraps an eager entry point so
that, when the cache folder is set, its traced and lowered form is serialized with
``jax.export`` beside the compilation cache and loaded by later processes; the loaded
module is then compiled through the persistent cache (a load, not a compile).

The key is everything the program depends on: the function, the source of every
ridejax module (any edit makes new keys), the JAX version, the argument tree with its
static values, and every array's shape, dtype and sharding.  Programs called eagerly go
through here, sharded ones with their ``NamedSharding`` (under a trace, or with the
cache off, the plain ``equinox.filter_jit`` runs).  Any failure to read or write an
entry falls back to the plain path: the cache can only save time, never change or fail
a run.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from pathlib import Path

import equinox as eqx
import jax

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

    path = _FOLDER[0] / f"{fun.__name__}-{key}.jaxexport"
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
    tmp = None
    try:
        blob = exp.serialize()
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
    except Exception:  # an unwritable folder or an unserializable tree: not kept
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return exp


def top_level() -> bool:
    """Whether no JAX trace is active (jit, grad, vmap): a call here is compiled alone."""
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # pragma: no cover - private name moved: assume nested
        return False
    return trace_state_clean()


def kept(fun=None, *, once: bool = False):
    """``equinox.filter_jit(fun)``, with its traced form kept on disk (see the module).

    ``once=True`` marks a program that runs once per vehicle or call (the static solve,
    the validation's linearisation): it is compiled for compile speed
    (:func:`ridejax.xla_options.quick_compile_options`).  Use as ``@kept`` or
    ``@kept(once=True)``.
    """
    if fun is None:
        return functools.partial(kept, once=once)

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
        dyn, static = eqx.partition(args, is_leaf)
        leaves, treedef = jax.tree.flatten(dyn)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):  # under a trace
            return None, leaves
        # The dict key is cheap to build (hashable pieces); the file key (a digest of
        # their text and the source) only on a first call.
        fast = (fun, treedef, _hashable(static),
                tuple((x.shape, x.dtype, _sharding_key(x)) for x in leaves))
        if fast not in _LOADED:
            try:
                exp = _load_or_export(fun, _key(fun, static, treedef, leaves), static,
                                      treedef, leaves)
                _LOADED[fast] = {top: jax.jit(exp.call, compiler_options=quick()
                                              if once and top else None)
                                 for top in (True, False)}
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
        return run[top_level()](*leaves)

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
        run, leaves = loaded(args, _array_or_spec)
        if run is None:
            return False
        # Arrays as given (a committed one lowers to another module than a spec without
        # a sharding), specs with their sharding.
        low = run[True].lower(*[x if eqx.is_array(x) else jax.ShapeDtypeStruct(
            x.shape, x.dtype, sharding=_named_sharding(x)) for x in leaves])
        if lowered is not None:
            lowered()
        low.compile()
        return True

    call.precompile = precompile
    return call


def _array_or_spec(x) -> bool:
    return eqx.is_array(x) or isinstance(x, jax.ShapeDtypeStruct)
