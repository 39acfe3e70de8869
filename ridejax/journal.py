"""The journal of a long sweep: each finished chunk's results, so a killed job can resume.

``ridejax surface --out FILE.json`` keeps ``FILE.json.partial`` beside its output while
it runs (:func:`journal_path`); ``--resume`` picks a killed or interrupted job up from
there, and the output is removed only after ``FILE.json`` is written.  The Python entry
points take the same journal (``journal=`` of :func:`ridejax.sweep.sweep`,
:func:`ridejax.speed_limit.speed_limit_surface`, :func:`~ridejax.speed_limit.obstacle_surface`
and :func:`ridejax.limit_uncertainty.limit_speed_by_roughness`); there the file is kept
(delete it once the result is saved).

The file is text, one record a line: ``<sha256 of the JSON, 16 hex digits> <JSON>``.

* Line 1, the header: the journal's format and the fingerprint of the command (or
  call) that wrote it: what the caller says determines the results (for the command
  line: the vehicle and terrain files' contents, every result-shaping option and the
  ridejax, JAX and back-end versions).  Written atomically
  (:func:`ridejax._io.atomic_write_text`): a file with no valid header is no journal.
* Per grid (a surface runs up to three: terrains, random courses, obstacles), a
  ``grid`` record: the fingerprint of the numbers the grid is made from (the vehicle's
  values, the bridged road tables, the speeds, the step, the smoothing, the chunk size
  and the device count, see :func:`grid_fingerprint`), then one ``chunk`` record per
  finished chunk: its index in the grid's schedule (:meth:`ridejax.sweep.Plan.schedule`),
  the runs it holds and every metric of each run (floats written by ``repr``, which
  reads back to the same bits).
* Records are appended with one ``write`` each, then flushed to disk (``fsync``).  A
  kill at any instant leaves whole records and at most one incomplete last line; on
  reading, the first line whose checksum or newline is missing ends the journal, and
  it (with anything after it) is dropped, the file rewritten atomically without it,
  and those chunks run again.

On resume a grid evaluates the same schedule (the same chunks, in the same order) and
skips the chunks the journal holds, so every result is bit-identical to an
uninterrupted run.  The refinement of the crossings after the grid is not journaled:
it is deterministic given the grid and is re-done (seconds).

Across processes (:mod:`ridejax.distributed`; ``surface --distributed``): process 0 alone
reads and writes the file (the others may not share its file system: theirs is never
opened), and every decision it takes from the file reaches the others through
:func:`ridejax.distributed.from_main`: the header's check at opening (a refusal ends
every process with the same message), each grid's check in :meth:`GridJournal.begin`,
and, before the grid's first chunk, which chunks are finished and their values
(:meth:`GridJournal.agree`: a mask and the values' float64 bytes, bit for bit), so that
every process skips the same chunks, runs the others in lockstep and takes the same
refinement steps.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["SUFFIX", "journal_path", "Journal", "GridJournal", "grid_fingerprint",
           "file_digest", "as_grid_journal", "chunks_in"]

SUFFIX = ".partial"
"""The journal of ``--out FILE`` is ``FILE`` + this."""

FORMAT = "ridejax-journal-1"


def journal_path(out) -> Path:
    """The journal kept beside the output file ``out``."""
    return Path(str(out) + SUFFIX)


def file_digest(path) -> str:
    """sha256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _line(payload: dict) -> str:
    text = json.dumps(payload, separators=(",", ":"), allow_nan=True)
    return f"{hashlib.sha256(text.encode()).hexdigest()[:16]} {text}\n"


def _parse(line: str):
    """The record of one line, or None for a line that is incomplete or damaged."""
    if not line.endswith("\n"):
        return None
    digest, _, text = line[:-1].partition(" ")
    if len(digest) != 16 or hashlib.sha256(text.encode()).hexdigest()[:16] != digest:
        return None
    try:
        rec = json.loads(text)
    except ValueError:
        return None
    return rec if isinstance(rec, dict) and "kind" in rec else None


def _load(path) -> tuple[list[str], dict | None, list[dict]]:
    """A journal file's lines (split at newlines only, each with its newline but a last
    one cut short), its header (None when the first line is no valid header) and its
    valid records after it, up to the first line that is not one."""
    text = Path(path).read_bytes().decode("utf-8", errors="replace")
    parts = text.split("\n")
    lines = [p + "\n" for p in parts[:-1]] + ([parts[-1]] if parts[-1] else [])
    head = _parse(lines[0]) if lines else None
    if head is None or head.get("kind") != "header" or head.get("format") != FORMAT:
        return lines, None, []
    records = []
    for line in lines[1:]:
        rec = _parse(line)
        if rec is None:
            break
        records.append(rec)
    return lines, head, records


def _differences(old: dict, new: dict, words: dict | None = None) -> list[str]:
    """What differs between two fingerprints, one phrase per key."""
    words = words or {}
    out = []
    for k in [*new, *(k for k in old if k not in new)]:
        if old.get(k) != new.get(k):
            a, b = old.get(k), new.get(k)
            what = words.get(k, k)
            if isinstance(a, str | int | float | bool | type(None)) and \
                    isinstance(b, str | int | float | bool | type(None)) and \
                    len(str(a)) <= 40 and len(str(b)) <= 40:
                out.append(f"{what} (journal {a!r}, now {b!r})")
            else:
                out.append(what)
    return out


class Journal:
    """The journal file of one command (or call): its header and its grids' chunks.

    Args:
        path: the journal file.
        fingerprint: ``{key: JSON value}``, what determines the results.
        resume: True to continue an existing journal (its fingerprint must equal
            ``fingerprint``; a missing file starts a new one); False to start a new one
            (an existing file is replaced).
        words: ``{key: phrase}`` naming the keys in the refusal message.

    Raises:
        InputError: naming the journal and what differs, when its fingerprint is
            another's; naming the file, when it is not a journal.
    """

    def __init__(self, path, fingerprint: dict, *, resume: bool, words: dict | None = None):
        from ._io import atomic_write_text
        from .distributed import from_main, is_main, is_shared

        self.path = Path(path)
        self.fingerprint = json.loads(json.dumps(fingerprint))  # as it reads back
        self.resumed = False
        self.dropped = 0  # damaged or incomplete trailing lines dropped on reading
        self.records: list[dict] = []
        self.appended = 0  # chunks recorded by this process
        # Several processes: process 0 alone reads and writes the file (the others may
        # not see its file system); what it found is sent to them (from_main).
        self.shared = is_shared()
        self.main = is_main()

        def decide():
            if resume and self.path.exists():
                self._read(words)
                self.resumed = True
            else:
                atomic_write_text(self.path, _line({"kind": "header", "format": FORMAT,
                                                    "fingerprint": self.fingerprint}))
            return {"resumed": self.resumed, "dropped": self.dropped,
                    "held": self.chunks_held()}, []

        meta, _ = from_main(decide) if self.shared else decide()
        self.resumed, self.dropped, self._held = meta["resumed"], meta["dropped"], meta["held"]
        self._sections: dict[str, GridJournal] = {}

    def _read(self, words):
        from ._io import atomic_write_text

        try:
            lines, head, records = _load(self.path)
        except OSError as e:
            raise InputError(f"a readable journal ({e.strerror})", file=str(self.path)) \
                from None
        if head is None:
            raise InputError(f"a ridejax journal ({FORMAT}; this file has no valid header: "
                             "--force without --resume discards it)", file=str(self.path))
        diff = _differences(head.get("fingerprint", {}), self.fingerprint, words)
        if diff:
            raise InputError("the inputs of the run that wrote the journal, to resume it; "
                             "these differ: " + "; ".join(diff) + " (run with the same "
                             "inputs, or --force without --resume to start again)",
                             file=str(self.path), field="--resume")
        self.records = records
        good = 1 + len(records)
        self.dropped = len(lines) - good
        if self.dropped:
            atomic_write_text(self.path, "".join(lines[:good]))

    def section(self, name: str) -> GridJournal:
        """The part of the journal that holds grid ``name`` (one per grid)."""
        if name not in self._sections:
            self._sections[name] = GridJournal(self, name)
        return self._sections[name]

    def append(self, payload: dict) -> None:
        """One record, in one write, on disk before this returns (process 0's alone)."""
        if not self.main:
            return
        data = _line(payload).encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)

    def remove(self) -> None:
        """Delete the file (once the results it holds are saved elsewhere)."""
        if not self.main:
            return
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass

    def chunks_held(self) -> int:
        """Chunks the journal held when it was opened (resumed)."""
        if hasattr(self, "_held"):
            return self._held
        return sum(1 for r in self.records if r.get("kind") == "chunk")

    def chunks(self) -> int:
        """Chunks the journal holds now."""
        return self.chunks_held() + self.appended


def chunks_in(path) -> int | None:
    """The finished chunks a journal file holds (its valid records), or None when the
    file is no journal (no valid header)."""
    try:
        _, head, records = _load(path)
    except OSError:
        return None
    return None if head is None else sum(r["kind"] == "chunk" for r in records)


_GRID_WORDS = {
    "vehicle": "the vehicle's values",
    "roads": "the terrains (their bridged profiles)",
    "runs": "the number of runs",
    "speeds_mph": "the speeds",
    "dt_s": "the step dt",
    "smoothing": "the smoothing",
    "metric_fn": "the metrics",
    "runtime_steps": "the kernel (RIDEJAX_SWEEP_PADDED)",
    "n_steps": "the steps per run",
    "chunk_size": "the chunk size (give --chunk-size / chunk_size= as the journal's)",
    "slots": "the groups a device takes per chunk (give --chunk-size as the journal's "
             "to make it one)",
    "chunks": "the number of chunks",
    "devices": "the number of devices (on CPU, XLA_FLAGS="
               "--xla_force_host_platform_device_count=N sets it)",
    "xla_flags": "XLA_FLAGS",
}


class GridJournal:
    """One grid's part of a :class:`Journal`: its fingerprint and finished chunks."""

    def __init__(self, journal: Journal, name: str):
        self.journal, self.name = journal, name
        self.fingerprint: dict | None = None
        self.chunks: dict[int, dict] = {}
        self._agreed: dict[int, dict] | None = None  # across processes: see agree()
        self._began = False

    def begin(self, fingerprint: dict) -> None:
        """Check the grid against the journal (or record it): before its first chunk.

        Across processes, process 0 checks (and records) and the others take its
        outcome, the refusal included (:func:`ridejax.distributed.from_main`).

        Raises:
            InputError: naming what differs, when the journal holds this grid made from
                other numbers.
        """
        from .distributed import from_main

        fp = json.loads(json.dumps(fingerprint))

        def decide():
            held = [r for r in self.journal.records if r.get("grid") == self.name]
            head = next((r for r in held if r["kind"] == "grid"), None)
            if head is None:
                self.journal.append({"kind": "grid", "grid": self.name, "fingerprint": fp})
            else:
                diff = _differences(head.get("fingerprint", {}), fp, _GRID_WORDS)
                if diff:
                    raise InputError(f"the {self.name} grid of the run that wrote the "
                                     "journal, to resume it; these differ: "
                                     + "; ".join(diff),
                                     file=str(self.journal.path), field="--resume")
                self.chunks = {int(r["chunk"]): r for r in held if r["kind"] == "chunk"}
            return None, []

        if self.journal.shared:
            from_main(decide)
        else:
            decide()
        self.fingerprint, self._began = fp, True

    def agree(self, chunk_runs) -> None:
        """Across processes, before the first chunk: every process takes process 0's
        finished chunks (``chunk_runs[k]``: the runs of chunk ``k`` of the schedule).

        Process 0 checks each journaled chunk's runs against the schedule (the refusal of
        :meth:`get`, in every process) and sends which chunks are finished (a mask, one
        byte a chunk) and their values (one float64 array of runs x metrics), bit for
        bit; :meth:`get` then answers from them in every process alike.  Within one
        process it does nothing (:meth:`get` reads the records).
        """
        if not self.journal.shared:
            return
        from .distributed import from_main

        runs = [np.asarray(r, dtype=int) for r in chunk_runs]

        def decide():
            names, mask, rows = None, np.zeros(len(runs), np.uint8), []
            for k, dest in enumerate(runs):
                got = self._held_chunk(k, dest)
                if got is None:
                    continue
                if names is None:
                    names = list(got)
                if list(got) != names:
                    raise InputError(f"chunk {k} of the {self.name} grid holding the "
                                     f"metrics {names} as the journal's other chunks (it "
                                     f"holds {list(got)}: --force without --resume starts "
                                     "again)", file=str(self.journal.path), field="--resume")
                mask[k] = 1
                rows.append(np.stack([np.asarray(got[n], float).reshape(dest.size)
                                      for n in names], axis=1))
            values = (np.concatenate(rows) if rows else np.zeros((0, 0), float))
            return {"metrics": names or []}, [mask, np.ascontiguousarray(values, "<f8")]

        meta, (mask, values) = from_main(decide)
        names, at, self._agreed = meta["metrics"], 0, {}
        for k, dest in enumerate(runs):
            if mask[k]:
                block = values[at:at + dest.size]
                self._agreed[k] = {n: block[:, j].astype(float) for j, n in enumerate(names)}
                at += dest.size

    def get(self, k: int, runs: np.ndarray) -> dict | None:
        """Chunk ``k``'s metrics ``{name: (n,) array}`` if journaled, else None.

        Raises:
            InputError: when the journal's chunk ``k`` holds other runs (a journal
                edited by hand, or from another schedule).
        """
        if self._agreed is not None:
            got = self._agreed.get(int(k))
            return None if got is None else {n: v.copy() for n, v in got.items()}
        return self._held_chunk(k, runs)

    def _held_chunk(self, k: int, runs: np.ndarray) -> dict | None:
        rec = self.chunks.get(int(k))
        if rec is None:
            return None
        if [int(x) for x in rec["runs"]] != [int(x) for x in runs]:
            raise InputError(f"chunk {k} of the {self.name} grid holding runs "
                             f"{[int(x) for x in runs][:8]}... as the schedule has it "
                             "(the journal's differ: --force without --resume starts again)",
                             file=str(self.journal.path), field="--resume")
        return {name: np.array(v, dtype=float) for name, v in rec["values"].items()}

    def put(self, k: int, runs: np.ndarray, values: dict) -> None:
        """Record chunk ``k``: its runs and ``{metric: (n,) array}``."""
        self.journal.appended += 1
        self.journal.append({
            "kind": "chunk", "grid": self.name, "chunk": int(k),
            "runs": [int(x) for x in runs],
            "values": {name: [float(x) for x in np.asarray(v, float).ravel()]
                       for name, v in values.items()},
        })


def _digest_arrays(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def grid_fingerprint(plan, speeds_mph, n_runs: int) -> dict:
    """What the grid of ``plan`` at ``speeds_mph`` is made from, as JSON values.

    Digests of the vehicle's values (physics only; names do not count) and of the
    stacked road tables (so terrains and the vehicle's tire bridging), the speeds'
    bits, the step, the smoothing, the metric function, the chunk size, the schedule's
    size, the device count, ``XLA_FLAGS`` and the versions of ridejax, JAX and the back
    end: what could change a bit of a result.
    """
    import equinox as eqx
    import jax

    from . import __version__
    from .validate import physics_only

    leaves, treedef = jax.tree.flatten(eqx.filter(physics_only(plan.vehicle),
                                                  eqx.is_array_like))
    s = plan.stacked
    fn = plan.metric_fn
    return {
        "vehicle": hashlib.sha256((str(treedef) + _digest_arrays(leaves)).encode())
        .hexdigest(),
        "roads": _digest_arrays([s.wheels.elevation, s.wheels.spacing, s.ground.elevation,
                                 s.ground.spacing, s.length]),
        "runs": int(n_runs),
        "speeds_mph": _digest_arrays([np.asarray(speeds_mph, float)]),
        "dt_s": float(plan.dt),
        "smoothing": repr(plan.smoothing),
        "metric_fn": f"{fn.__module__}.{fn.__qualname__}",
        "runtime_steps": bool(plan.runtime_steps),
        "n_steps": int(plan.n_steps),
        "chunk_size": int(plan.chunk_size),
        "slots": int(getattr(plan, "slots", 1)),
        "chunks": int(plan.n_chunks(n_runs)),
        "devices": int(plan.n_devices),
        "ridejax": __version__,
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "x64": bool(jax.config.jax_enable_x64),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def as_grid_journal(journal, name: str, what: str) -> GridJournal | None:
    """``journal=`` of the Python entry points: None, a path (a :class:`Journal` there,
    resumed if it exists, header ``{"call": what}``), a :class:`Journal` (its section
    ``name``) or a :class:`GridJournal`."""
    if journal is None or isinstance(journal, GridJournal):
        return journal
    if isinstance(journal, Journal):
        return journal.section(name)
    if isinstance(journal, str | os.PathLike):
        return Journal(journal, {"call": what}, resume=True).section(name)
    raise InputError("a journal file path (or None)", field="journal", value=journal)
