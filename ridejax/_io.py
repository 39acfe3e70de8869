"""Atomic output files and safe input reading: the one place ridejax touches the disk.

Every file ridejax writes (vehicle and terrain cards, run records, PRINT reports, CSV,
plots) goes through :func:`atomic_open` or one of its wrappers: the data is written to
a temporary file *in the same folder* (so the final rename cannot cross file systems),
flushed and fsynced, then renamed over the target with :func:`os.replace`.  An
interrupted run (Ctrl-C, a crash, a full disk) leaves either the old file or the new
one, never a part; the temporary file is removed on any exception.

Writers refuse to write over an input of the same run (:func:`refuse_overwrite`):
inputs are only ever opened for reading.  NumPy archives are read with
``allow_pickle=False`` (:func:`load_npz`), so a record file cannot run code.

Use, in any module::

    from ._io import atomic_write_text, atomic_write_bytes, atomic_open, atomic_savefig

    atomic_write_text(path, report_text)
    with atomic_open(path, "w") as fh:      # CSV writers, json.dump, ...
        writer = csv.writer(fh); ...
    atomic_savefig(fig, "surface.png", dpi=150)
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = [
    "atomic_open",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_savez",
    "atomic_savefig",
    "load_npz",
    "refuse_overwrite",
    "check_outputs",
]


def _folder(path: Path) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("an existing folder for the output file", file=str(path),
                         field="output folder", value=str(folder))
    return folder


def _mode_for(path: Path) -> int:
    """Permissions for the new file: the old file's, else what a plain open() gives.

    mkstemp creates its file 0600; a report or record should be as readable as any other
    file the user writes.
    """
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        pass
    umask = os.umask(0o022)  # read the process umask (set it back at once)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", *, newline: str | None = "\n",
                encoding: str = "utf-8") -> Iterator:
    """Open ``path`` for writing through a temporary file renamed into place on success.

    Args:
        path: the final file.  Its folder must exist.
        mode: ``"w"`` (text, default) or ``"wb"`` (bytes).
        newline, encoding: as :func:`open`, text mode only (default ``"\\n"`` line ends,
            UTF-8).

    Yields:
        The open file object.  When the ``with`` block ends normally the data is
        flushed, fsynced and renamed over ``path``; if it raises (KeyboardInterrupt
        included) the temporary file is deleted and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files: mode 'w' or 'wb', not {mode!r}")
    path = Path(path)
    folder = _folder(path)
    if path.is_dir():
        raise InputError("an output file, not a folder", file=str(path), field="output")
    if path.exists() and (not os.access(path, os.W_OK) or not path.stat().st_mode & 0o222):
        # A rename would replace a read-only file silently; honour the protection (by
        # its mode bits too: os.access says yes to root whatever they are).
        raise InputError("a writable output file (it is read-only)", file=str(path),
                         field="output")
    _clean_stale_temporaries(path, folder)
    fd, tmp = tempfile.mkstemp(prefix=f"{_temp_prefix(path)}{os.getpid()}.", suffix=".tmp",
                               dir=folder)
    try:
        if mode == "wb":
            fh = os.fdopen(fd, "wb")
        else:
            fh = os.fdopen(fd, "w", newline=newline, encoding=encoding)
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


STALE_TEMP_S = 600.0
"""A temporary file of an older ridejax (no process id in its name) is taken for stale
after this many seconds untouched."""


def _temp_prefix(path: Path) -> str:
    # Cut long names, so that the temporary file's own name stays within NAME_MAX.
    return f".{path.name[:120]}."


def _clean_stale_temporaries(path: Path, folder: Path) -> None:
    """Remove the temporary files of earlier writes of ``path`` that were killed.

    A write that is killed (SIGKILL, a power cut) cannot remove its temporary file
    (``.NAME.PID.XXXXXXXX.tmp``); the next write of the same output removes every one whose
    process is gone (and, from older versions without the id, any untouched for
    :data:`STALE_TEMP_S`).  A live writer's file is left alone.
    """
    import time

    prefix = _temp_prefix(path)
    try:
        names = [n for n in os.listdir(folder) if n.startswith(prefix) and n.endswith(".tmp")]
    except OSError:
        return
    for n in names:
        middle = n[len(prefix):-len(".tmp")]
        pid_text = middle.split(".")[0] if "." in middle else ""
        f = folder / n
        try:
            if pid_text.isdigit():
                pid = int(pid_text)
                if pid == os.getpid():
                    continue
                try:
                    os.kill(pid, 0)
                    continue  # a live writer
                except ProcessLookupError:
                    pass
                except PermissionError:
                    continue  # alive, another user's
            elif time.time() - f.stat().st_mtime < STALE_TEMP_S:
                continue
            f.unlink()
        except OSError:
            pass


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); returns the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically, ``\\n`` line ends; returns the path."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def atomic_savez(path: str | os.PathLike, **arrays) -> Path:
    """:func:`numpy.savez` to ``path`` atomically.  No object arrays (they need pickles)."""
    for k, a in arrays.items():
        if np.asarray(a).dtype == object:
            raise InputError("numeric or string arrays (object arrays need pickles)",
                             file=str(path), field=k)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def atomic_savefig(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig(path, **kwargs)`` atomically.

    The format is taken from ``kwargs["format"]`` or the file's suffix (the temporary
    file's own ``.tmp`` suffix must not decide it).
    """
    path = Path(path)
    fmt = kwargs.pop("format", None) or (path.suffix[1:].lower() or "png")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, **kwargs)
    return atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | os.PathLike, *, what: str = "NumPy archive (.npz)") -> dict:
    """Every array of an ``.npz`` file, read with ``allow_pickle=False``.

    Raises:
        InputError: missing, unreadable or not an ``.npz`` (or it holds pickled objects).
    """
    p = Path(path)
    try:
        f = np.load(p, allow_pickle=False)
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise InputError(f"a {what}, not a single .npy array", file=str(p))
        with f:
            return {k: f[k] for k in f.files}
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(f"an existing {what}", file=str(p)) from None
    except IsADirectoryError:
        raise InputError(f"a {what}, not a folder", file=str(p)) from None
    except OSError as e:
        raise InputError(f"a readable {what} ({e.strerror or type(e).__name__})",
                         file=str(p)) from None
    except (ValueError, EOFError, KeyError) as e:
        # ValueError also covers "Object arrays cannot be loaded when allow_pickle=False".
        raise InputError(f"a {what} ({type(e).__name__}: {e})", file=str(p)) from None
    except Exception as e:  # zipfile.BadZipFile and friends from a damaged archive
        raise InputError(f"a {what} ({type(e).__name__}: {e})", file=str(p)) from None


def same_file(a: Path, b: Path) -> bool:
    """True if ``a`` and ``b`` name one file: by inode where both exist, else by real path."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    try:
        return os.path.realpath(a) == os.path.realpath(b)
    except OSError:
        return False


def _check_name(path: Path, field: str) -> None:
    """Refuse a name the file system cannot hold (ENAMETOOLONG) before anything runs."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        limit = os.pathconf(folder if folder.is_dir() else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    n = len(os.fsencode(path.name))
    if n > limit:
        raise InputError(f"a file name of at most {limit} bytes (this one has {n})",
                         file=str(path), field=field)


def refuse_overwrite(output: str | os.PathLike, *inputs: str | os.PathLike | None,
                     field: str = "output") -> None:
    """Raise :class:`InputError` if ``output`` is the same file as one of ``inputs``.

    Inputs are only opened for reading; an output path that names an input (say
    ``--out vehicle.veh``), directly, through a symbolic link or as a hard link, is
    refused before anything is written.  Inputs that are no file (a built-in name) are
    skipped.
    """
    out = Path(output)
    for inp in inputs:
        if inp is None:
            continue
        p = Path(inp)
        try:
            if not p.is_file():
                continue
        except OSError:
            continue
        if same_file(out, p):
            which = "" if str(out) == str(p) else f" (it is the input {p}, after links)"
            raise InputError(f"an output file that is not one of the command's inputs{which}",
                             file=str(out), field=field)


def stdin_file() -> Path | None:
    """The regular file standard input reads (``< file``), or None."""
    import stat
    import sys

    try:
        st = os.fstat(sys.stdin.fileno())
    except (OSError, ValueError, AttributeError):
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return Path(f"/proc/self/fd/{sys.stdin.fileno()}") if os.path.exists("/proc/self/fd") \
        else None


def check_outputs(outputs, inputs=(), *, force: bool = False, append=(),
                  stdin: bool = False) -> None:
    """The one output rule of every command, applied before the command does any work.

    Args:
        outputs: ``{option: path}`` (``None`` paths skipped), e.g. ``{"--out": "run.npz"}``.
        inputs: every file the command reads (vehicle, terrain, record, spec files;
            built-in names that are no file are skipped).
        force: the user's ``--force``: an existing output may be replaced.
        append: the options whose file is appended to (analyze's PRINT file), never
            replaced, so they need no ``--force``.
        stdin: the command reads standard input (a dialogue): a file redirected into it
            (``< answers.txt``) is an input too.

    Raises:
        InputError: naming the option and the file, when an output is (after links) one
            of the inputs, two outputs are the same file, a name is too long for the file
            system, the folder is missing, the output is a folder or read-only, or it
            exists and neither ``force`` nor ``append`` allows replacing it.
    """
    inputs = [p for p in inputs if p is not None]
    if stdin:
        fd = stdin_file()
        if fd is not None:
            inputs.append(fd)
    seen: list[tuple[str, Path]] = []
    for field, path in outputs.items():
        if path is None:
            continue
        out = Path(path)
        _check_name(out, field)
        refuse_overwrite(out, *inputs, field=field)
        for other_field, other in seen:
            if same_file(out, other):
                raise InputError(f"a different file from {other_field}'s", file=str(out),
                                 field=field)
        seen.append((field, out))
        folder = out.parent if str(out.parent) else Path(".")
        if not folder.is_dir():
            raise InputError("an existing folder for the output file", file=str(out),
                             field=field, value=str(folder))
        if out.is_dir():
            raise InputError("an output file, not a folder", file=str(out), field=field)
        if out.exists() or out.is_symlink():
            if out.exists() and (not os.access(out, os.W_OK)
                                 or not out.stat().st_mode & 0o222):
                raise InputError("a writable output file (it is read-only)", file=str(out),
                                 field=field)
            if not force and field not in append:
                raise InputError("a file that does not exist yet (--force replaces it)",
                                 file=str(out), field=field)
