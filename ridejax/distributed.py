"""Several processes, one study: JAX's multi-controller runtime for sweeps and surfaces.

Every process runs the same command (or script) with the same arguments and files;
:func:`initialize` joins them into one JAX runtime (``jax.distributed.initialize``)
before anything starts JAX's backend.  ``jax.devices()`` then lists every process's
devices, and :mod:`ridejax.sweep` lays each chunk's batch axis over all of them (one
1-D mesh, axis ``"batch"``): every process builds the same full chunk from the same
inputs, :func:`put` makes each global array from each process's own slices of it (no
data is sent), each device runs its runs, and the chunk's metrics are gathered
to every process (:func:`to_host`, ``multihost_utils.process_allgather``) so that every
process takes the same next decision (chunk order, refinement brackets).  Process 0
(:func:`is_main`) alone prints and writes; the command line silences the others'
standard output and prefixes their error lines with their process id.

Where the cluster comes from, first found first used, per value:

1. the arguments (``--coordinator HOST:PORT --num-processes N --process-id I``);
2. the environment: :data:`ENV_COORDINATOR`, :data:`ENV_NUM_PROCESSES`,
   :data:`ENV_PROCESS_ID` (and JAX's own ``JAX_COORDINATOR_ADDRESS``);
3. JAX's detection of the cluster it runs in (SLURM, Open MPI, Cloud TPU).

On CPU the cross-process collectives are gloo's (``jax_cpu_collectives_implementation``),
chosen here.  Needs jax and jaxlib 0.4.35 or later (this project's floor; gloo
collectives on CPU came in 0.4.34); tested with 0.10.2.

Faults end the job in bounded time: when the processes have not all joined within
``timeout_s`` (default :data:`DEFAULT_TIMEOUT_S`, or :data:`ENV_TIMEOUT`), each waiting
process prints one line naming itself, the coordinator and whether it answered, and
exits with status 4 (JAX's own wait would end the process from C++ with a fatal log, so
:func:`initialize` ends it first, from a watchdog thread); a process that
dies mid-run breaks the others' next collective (an error naming this process, see
:func:`failure_message`), and one that stops answering is declared dead by JAX's
heartbeat after ``timeout_s`` (JAX then ends every process, naming the silent task).
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
from dataclasses import dataclass

from .errors import InputError, RidejaxError

__all__ = ["ENV_COORDINATOR", "ENV_NUM_PROCESSES", "ENV_PROCESS_ID", "ENV_TIMEOUT",
           "DEFAULT_TIMEOUT_S", "Cluster", "DistributedError", "initialize", "is_main",
           "is_distributed", "is_shared", "process_label", "put", "to_host", "from_main",
           "failure_message"]

ENV_COORDINATOR = "RIDEJAX_COORDINATOR"
"""Environment variable: the coordinator's ``HOST:PORT`` (process 0's host)."""

ENV_NUM_PROCESSES = "RIDEJAX_NUM_PROCESSES"
"""Environment variable: how many processes take part."""

ENV_PROCESS_ID = "RIDEJAX_PROCESS_ID"
"""Environment variable: this process's id, 0 to ``N - 1``."""

ENV_TIMEOUT = "RIDEJAX_DISTRIBUTED_TIMEOUT"
"""Environment variable: seconds to wait for the others (see :func:`initialize`)."""

DEFAULT_TIMEOUT_S = 60
"""Seconds a process waits for the coordinator at start, and after which a silent
process is declared dead during the run."""


class DistributedError(RidejaxError):
    """The processes could not start together, or lost one another mid-run."""


@dataclass(frozen=True)
class Cluster:
    """Where this process stands: ``process_id`` of ``num_processes``, its devices
    (``local_devices``) of every process's (``devices``)."""

    process_id: int
    num_processes: int
    local_devices: int
    devices: int

    @property
    def is_main(self) -> bool:
        return self.process_id == 0


def _resolve_int(value, env: str, option: str, what: str, low: int) -> int | None:
    src = value if value is not None else os.environ.get(env)
    if src is None or (isinstance(src, str) and not src.strip()):
        return None
    field = option if value is not None else env
    try:
        f = float(src)
        ok = f == int(f)
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or int(f) < low:
        raise InputError(f"{what}: a whole number >= {low}", field=field, value=src)
    return int(f)


def _check_address(text: str, field: str) -> str:
    host, sep, port = str(text).strip().rpartition(":")
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not sep or not host or not 0 < p < 65536:
        raise InputError("the coordinator as HOST:PORT (process 0's host name or address "
                         "and a free port 1-65535, the same on every process)",
                         field=field, value=text)
    return f"{host}:{p}"


def _timeout(timeout_s) -> int:
    src = timeout_s if timeout_s is not None else os.environ.get(ENV_TIMEOUT)
    if src is None:
        return DEFAULT_TIMEOUT_S
    field = "--distributed-timeout" if timeout_s is not None else ENV_TIMEOUT
    try:
        t = float(src)
    except (TypeError, ValueError):
        t = float("nan")
    if not (t >= 1 and t < 1e6):
        raise InputError("seconds to wait for the other processes, a number >= 1",
                         field=field, value=src)
    return int(round(t))


def _here() -> Cluster:
    import jax

    return Cluster(jax.process_index(), jax.process_count(), len(jax.local_devices()),
                   len(jax.devices()))


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, *, timeout_s: float | None = None) -> Cluster:
    """Join this process to the others (``jax.distributed.initialize``); before any JAX
    computation in the process.

    Args:
        coordinator: process 0's ``HOST:PORT`` (it serves the coordination there); else
            :data:`ENV_COORDINATOR`, else JAX's detection.
        num_processes: how many processes; else :data:`ENV_NUM_PROCESSES`, else detected.
        process_id: this process's id, ``0 <= id < num_processes``; else
            :data:`ENV_PROCESS_ID`, else detected (SLURM's ``SLURM_PROCID``, ...).
        timeout_s: seconds to wait for the coordinator at start, and after which a
            process that stopped sending heartbeats is declared dead; else
            :data:`ENV_TIMEOUT`, else :data:`DEFAULT_TIMEOUT_S`.

    Returns:
        The :class:`Cluster` (called again in a process already joined: the same, no
        new join).

    Raises:
        InputError: a value out of range or unreadable, named by option or variable, or
            no cluster given or detected.
        DistributedError: JAX already started here as a single process, or JAX's join
            raised.

    When the processes have not all joined within ``timeout_s`` the process does not
    return: it prints one line on stderr (``ridejax: error: process I of N: no cluster
    within T s: ...``, saying whether the coordinator answered) and exits with status 4,
    ahead of JAX's own wait, which would end it from C++ with a fatal log.
    """
    import jax

    from .xla_options import backend_started

    if jax.distributed.is_initialized():
        return _here()
    addr_src = coordinator if coordinator is not None else os.environ.get(ENV_COORDINATOR)
    addr = None if not addr_src else _check_address(
        addr_src, "--coordinator" if coordinator is not None else ENV_COORDINATOR)
    n = _resolve_int(num_processes, ENV_NUM_PROCESSES, "--num-processes",
                     "the number of processes", 1)
    i = _resolve_int(process_id, ENV_PROCESS_ID, "--process-id", "this process's id", 0)
    if n is not None and i is not None and i >= n:
        raise InputError(f"a process id from 0 to {n - 1} (--num-processes is {n})",
                         field="--process-id" if process_id is not None else ENV_PROCESS_ID,
                         value=i)
    timeout = _timeout(timeout_s)
    if backend_started():
        raise DistributedError("ridejax.distributed.initialize() must run before JAX's "
                               "first computation in the process (JAX already started here "
                               "as a single process); call it first")
    # CPU collectives across processes: gloo (read when the CPU client is made).
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    who = f"process {i} of {n}" if i is not None and n is not None else "this process"
    # JAX's own wait ends the process from C++ (a fatal log, no Python exception); a
    # watchdog a little earlier says why in one line, naming this process, and exits.
    watchdog = threading.Timer(timeout, _join_timed_out, (who, addr, n, timeout))
    watchdog.daemon = True
    watchdog.start()
    try:
        jax.distributed.initialize(addr, n, i, initialization_timeout=timeout + 5,
                                   heartbeat_timeout_seconds=timeout,
                                   shutdown_timeout_seconds=timeout)
    except ValueError as e:
        missing = [o for o, v in (("--coordinator HOST:PORT", addr),
                                  ("--num-processes N", n), ("--process-id I", i))
                   if v is None]
        raise InputError("a cluster JAX detects (SLURM, Open MPI) or every one of "
                         f"--coordinator, --num-processes, --process-id (or {ENV_COORDINATOR}, "
                         f"{ENV_NUM_PROCESSES}, {ENV_PROCESS_ID}); missing: "
                         f"{', '.join(missing) or '?'} ({' '.join(str(e).split())})",
                         field="--distributed") from None
    except Exception as e:  # jaxlib's runtime error, where JAX raises one
        _shutdown_quietly()
        raise DistributedError(f"{who} could not join the coordinator {addr or '(detected)'}: "
                               f"{_first_line(e)}") from None
    finally:
        watchdog.cancel()
    return _here()


def _reachable(addr: str | None) -> bool:
    if addr is None:
        return False
    host, _, port = addr.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2):
            return True
    except OSError:
        return False


def _join_timed_out(who: str, addr: str | None, n: int | None, timeout: int) -> None:
    """The processes did not all join in time: one line on stderr, exit status 4."""
    if _reachable(addr):
        why = (f"the coordinator {addr} answers but not all {n or '?'} processes joined "
               "(is every process started, with the same --num-processes and its own "
               "--process-id?)")
    else:
        why = (f"could not reach the coordinator {addr or '(detected)'} (is process 0 "
               "running there, with the same --num-processes, and is the port open?)")
    with contextlib.suppress(OSError):
        os.write(2, f"ridejax: error: {who}: no cluster within {timeout} s: {why}\n".encode())
    os._exit(4)


def _shutdown_quietly() -> None:
    import jax

    with contextlib.suppress(Exception):
        jax.distributed.shutdown()


def _first_line(e: BaseException, limit: int = 300) -> str:
    text = " ".join(str(e).split())
    return text[:limit] + ("..." if len(text) > limit else "")


def is_distributed() -> bool:
    """Whether this process was joined to others by :func:`initialize` (or by JAX)."""
    import jax

    return jax.distributed.is_initialized()


def is_main() -> bool:
    """Whether this process prints and writes: process 0 (always, in a single process)."""
    import jax

    return not is_distributed() or jax.process_index() == 0


def is_shared() -> bool:
    """Whether this process is one of several (joined, more than one process): then a
    decision only process 0 can take (its files) is taken there (:func:`from_main`)."""
    if not is_distributed():
        return False
    import jax

    return jax.process_count() > 1


class _Repr:
    """A value that prints as the text it was sent as (an error's value, re-made)."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _error_fields(e: InputError) -> dict:
    return {"expected": e.expected, "file": e.file, "card": e.card,
            "columns": None if e.columns is None else list(e.columns), "field": e.field,
            "value": None if e.value is None else repr(e.value)}


def _error_of(d: dict) -> InputError:
    return InputError(d["expected"], file=d["file"], card=d["card"],
                      columns=None if d["columns"] is None else tuple(d["columns"]),
                      field=d["field"], value=None if d["value"] is None else _Repr(d["value"]))


def _broadcast_bytes(blob: bytes | None) -> bytes:
    """Process 0's ``blob`` in every process (``None`` elsewhere): its length, then its
    bytes, each one ``broadcast_one_to_all`` of uint8 (exact: the sum of one process's
    bytes and the others' zeros, whatever the x64 setting)."""
    import numpy as np
    from jax.experimental import multihost_utils

    n = np.frombuffer(len(blob).to_bytes(8, "little") if blob is not None else bytes(8),
                      np.uint8)
    n = int.from_bytes(np.asarray(multihost_utils.broadcast_one_to_all(n), np.uint8)
                       .tobytes(), "little")
    data = (np.frombuffer(blob, np.uint8) if blob is not None else np.zeros(n, np.uint8))
    return np.asarray(multihost_utils.broadcast_one_to_all(data), np.uint8).tobytes()


def from_main(decide):
    """``decide()`` in process 0 alone, its outcome in every process.

    ``decide`` returns ``(meta, arrays)``: a JSON value and a list of NumPy arrays (sent
    as their bytes: every bit kept, NaN payloads and signed zeros included).  Within one
    process (or not joined) it is just ``decide()``.  Across processes it is a
    collective: every process calls it at the same point; process 0 runs ``decide`` and
    sends the outcome in two ``broadcast_one_to_all`` (a length, then the bytes), so the
    others need not know its size.  When ``decide`` raises in process 0, the others get
    the error too, instead of waiting at their next collective for a process that has
    stopped: an :class:`~ridejax.errors.InputError` is raised again in every process
    with the same message (the command line's exit status 2 everywhere); any other error
    is raised in process 0 and as a :class:`DistributedError` naming it in the others.

    Returns:
        ``(meta, arrays)``, process 0's.
    """
    if not is_shared():
        return decide()
    import json

    import jax
    import numpy as np

    if jax.process_index() == 0:
        raised = None
        try:
            meta, arrays = decide()
            arrays = [np.ascontiguousarray(a) for a in arrays]
            head = {"meta": meta, "arrays": [[a.dtype.str, list(a.shape)] for a in arrays]}
        except InputError as e:
            raised, arrays = e, []
            head = {"error": _error_fields(e)}
        except Exception as e:
            raised, arrays = e, []
            head = {"failed": f"{type(e).__name__}: {_first_line(e)}"}
        text = json.dumps(head).encode()
        _broadcast_bytes(len(text).to_bytes(8, "little") + text
                         + b"".join(a.tobytes() for a in arrays))
        if raised is not None:
            raise raised
        return meta, arrays
    blob = _broadcast_bytes(None)
    size = int.from_bytes(blob[:8], "little")
    head = json.loads(blob[8:8 + size])
    if "error" in head:
        raise _error_of(head["error"])
    if "failed" in head:
        raise DistributedError(f"{process_label()}: process 0 failed where it decides for "
                               f"every process: {head['failed']}")
    arrays, at = [], 8 + size
    for dtype, shape in head["arrays"]:
        dt = np.dtype(dtype)
        n = dt.itemsize * int(np.prod(shape, dtype=np.int64))
        arrays.append(np.frombuffer(blob[at:at + n], dt).reshape(shape).copy())
        at += n
    return head["meta"], arrays


def process_label() -> str:
    """``"process I of N"`` (for messages)."""
    import jax

    return f"process {jax.process_index()} of {jax.process_count()}"


def put(tree, sharding):
    """``jax.device_put(tree, sharding)`` for host (NumPy) leaves, cheap across processes.

    Within one process it is ``device_put`` itself.  With a sharding that spans
    processes, each leaf (the same value in every process) is made with
    ``jax.make_array_from_callback`` from this process's own slices: nothing is sent or
    compared, where ``device_put`` there costs about 10 ms a leaf (2 processes, this
    machine), which a chunk of a sweep pays for each of its 7 leaves.
    """
    import jax
    import numpy as np

    if sharding.is_fully_addressable:
        return jax.device_put(tree, sharding)

    def one(x):
        a = np.asarray(x)
        return jax.make_array_from_callback(a.shape, sharding, lambda index: a[index])

    return jax.tree.map(one, tree)


def to_host(tree):
    """Every array leaf of ``tree`` as a NumPy array of its global value.

    A leaf this process holds whole (one process, or replicated) is read directly; the
    leaves sharded across processes are gathered from all of them in one call
    (``multihost_utils.process_allgather``: a collective, so every process must call
    this on the same arrays in the same order).
    """
    import jax
    import numpy as np

    leaves, treedef = jax.tree.flatten(tree)
    spread = [k for k, x in enumerate(leaves) if isinstance(x, jax.Array)
              and not (x.is_fully_addressable or x.is_fully_replicated)]
    out = [np.asarray(x) for x in leaves] if not spread else list(leaves)
    if spread:
        from jax.experimental import multihost_utils

        got = multihost_utils.process_allgather([leaves[k] for k in spread], tiled=True)
        for k, g in zip(spread, got, strict=True):
            out[k] = g
        out = [np.asarray(x) for x in out]
    return jax.tree.unflatten(treedef, out)


def failure_message(e: BaseException) -> str:
    """What to say when a run across processes broke (``e``: JAX's runtime error)."""
    return (f"{process_label()}: the run across processes failed: another process died or "
            f"stopped answering (see its own messages; JAX names a silent one as a task "
            f"number = process id): {_first_line(e)}")
