"""Compiling a command's kernel in a background thread while the vehicle is checked.

A first ``ridejax surface`` process spends its seconds in three serial stretches: the
vehicle's checks (the static solve, traced and compiled), the sweep kernel's trace and
its XLA compile (~2.5 s for the jeep), then the runs.  XLA compiles without holding
Python's GIL, so on a machine with a second core the kernel can be compiled while the
checks trace and compile theirs: the kernel needs the vehicle's structure and the
courses' table lengths, not the static solve (its result is data to the kernel).

:func:`start` does that speculatively, from a vehicle that has only been read: whatever
goes wrong there (an invalid vehicle, a course that does not bridge) is dropped, and the
checks that follow raise it with their own message; at worst a kernel was compiled for
nothing.  The caller :meth:`Ahead.join` s it before the sweep, so the sweep's first chunk
finds the kernel compiled and nothing is compiled twice.  Nothing here changes a
number: the kernel compiled is the one the sweep would have compiled itself.
"""

from __future__ import annotations

import threading

__all__ = ["Ahead", "start"]


class Ahead:
    """A background compile (a thread); :meth:`join` waits for it, never raises."""

    def __init__(self, thread: threading.Thread | None, traced: threading.Event | None = None):
        self._thread = thread
        self._traced = traced

    def wait_traced(self, timeout_s: float = 10.0) -> None:
        """Wait until the kernel is traced and lowered (or the thread gave up), at most
        ``timeout_s``: the two threads' traces share the GIL, so letting the kernel's go
        first starts its XLA compile (the longest stretch) as early as it can start."""
        if self._traced is not None:
            self._traced.wait(timeout_s)

    def join(self) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None


def start(precompile) -> Ahead:
    """Run ``precompile(lowered)`` in a daemon thread; exceptions there are dropped.

    ``precompile``: compiles the programs the command will run, with the arguments it
    will give them (``lambda lowered: plan.precompile(lowered=lowered)`` for a
    :class:`ridejax.sweep.Plan` made as the sweep's), calling ``lowered()`` when its
    Python part is done.
    """

    traced = threading.Event()

    def work():
        try:
            precompile(traced.set)
        except Exception:  # noqa: S110 - speculative: the checks that follow say it
            pass
        finally:
            traced.set()

    thread = threading.Thread(target=work, name="ridejax-compile-ahead", daemon=True)
    thread.start()
    return Ahead(thread, traced)

