"""XLA compile options for the programs that run once: compiled for compile speed.

:func:`ridejax._aot.kept` asks for them (``@kept(once=True)``); ridejax.xla_options
re-exports them, where the rest of the XLA options are.  Its own module so that both can
import it: ``_aot`` may not import ``xla_options``, whose
:func:`~ridejax.xla_options.use_compilation_cache` sets ``_aot``'s folder.
"""

from __future__ import annotations

import os
import threading

__all__ = ["QUICK_COMPILE_OPTIONS", "quick_compile_options"]

QUICK_COMPILE_OPTIONS = {"xla_backend_optimization_level": 0,
                         "xla_cpu_use_fusion_emitters": False}
"""XLA compile options for programs that run once per vehicle or per call.

The static solve, the validation's linearisation and a run's start take milliseconds to
run and seconds to compile: a cold ``ridejax ride`` compiled them for ~7 of its ~10 s of
XLA time.  XLA's lowest back-end optimisation level and XLA:CPU's older fusion emitters
compile the jeep's static solve in 2.5 CPU-s instead of 5.4 (run 2 ms either way; the
state equal to 6e-17 ft).  Per program (``jax.jit(..., compiler_options=...)``), so the
time loops keep XLA's defaults.  Options this XLA does not know are left out
(:func:`quick_compile_options`): XLA is retiring the older emitters (openxla/xla#48001).
"""

_QUICK: list[dict] = []
_QUICK_LOCK = threading.Lock()  # asked from compile threads too (ridejax._ahead)


def quick_compile_options() -> dict:
    """The :data:`QUICK_COMPILE_OPTIONS` this XLA accepts (asked once per process by
    compiling a one-line program with each; an unknown option is an error there, not the
    abort an unknown ``XLA_FLAGS`` entry is).  ``RIDEJAX_QUICK_COMPILE=0`` gives none."""
    with _QUICK_LOCK:
        return _quick_locked()


def _quick_locked() -> dict:
    if not _QUICK:
        opts: dict = {}
        if os.environ.get("RIDEJAX_QUICK_COMPILE", "1") != "0":
            import jax

            for k, v in QUICK_COMPILE_OPTIONS.items():
                try:
                    jax.jit(lambda x: x + 1, compiler_options={k: v}).lower(1.0).compile()
                except Exception:  # this XLA does not know it: compile as usual
                    continue
                opts[k] = v
        _QUICK.append(opts)
    return dict(_QUICK[0])
