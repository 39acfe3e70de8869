"""The ``ridejax`` command line: the 1978 programs as subcommands.

``ridejax ride`` (BVRIDE), ``ridejax catalog`` (Appendix IV); the other programs are
added as their modules land in :mod:`ridejax.commands`.  Bad input is reported in one
or two lines naming the file, card and field, with exit status 2; a run that diverged,
exit status 3; processes of a ``--distributed`` run that could not start together or
lost one another (:mod:`ridejax.distributed`), exit status 4, naming the process; Ctrl-C,
130; anything else (a bug) in one line with exit status 1.
Warnings are printed one per line.  ``--debug`` shows the tracebacks instead.
At start-up the command line sets XLA:CPU's loop option
(:func:`ridejax.xla_options.use_fast_cpu_loops`: ~10x a single run's speed, no number
changes) and one CPU device per core (:func:`~ridejax.xla_options.use_cpu_devices`, so
sweeps use every core); ``RIDEJAX_FAST_CPU_LOOPS=0`` keeps XLA's defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings

from ._startup import INTERRUPTED, interrupted_lines
from .errors import InputError, ModelWarning, SimulationError

__all__ = ["main", "entry", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from .commands import COMMANDS

    parser = argparse.ArgumentParser(
        prog="ridejax",
        description="Vehicle ride dynamics (TR 12413, 1978) in JAX.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = importlib.import_module(f".commands.{name}", __package__)
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
        _add_process_options(p)
    return parser


def _add_process_options(p: argparse.ArgumentParser) -> None:
    """Options every subcommand takes: the compilation cache and the timing split."""
    g = p.add_argument_group("process")
    g.add_argument("--no-cache", action="store_true",
                   help="do not keep or load compiled kernels on disk (default: keep them "
                        "in $RIDEJAX_CACHE_DIR or ~/.cache/ridejax/jax; RIDEJAX_CACHE=0 "
                        "also turns it off)")
    g.add_argument("--timings", action="store_true",
                   help="print on stderr where the process's time went: start-up and "
                        "imports, JAX tracing, lowering, compiling or loading from the "
                        "cache, and the rest (the run itself, checks, output)")


def _process_age_s() -> float | None:
    """Seconds since this process started (Linux /proc), or None."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = float(f.read().rpartition(")")[2].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _timings_line(startup_s: float | None, stats, total_s: float) -> str:
    jax_s = stats.trace_s + stats.lower_s + stats.compile_s
    start = f"start-up and imports {startup_s:.2f} s; " if startup_s is not None else ""
    # What a second thread spent alongside (a kernel compiled ahead) is not waited for.
    rest = total_s - (jax_s - stats.background_s)
    ahead = (f"; {stats.background_s:.2f} s of it on a second thread, alongside"
             if stats.background_s > 0 else "")
    return (f"timings: {start}JAX {jax_s:.2f} s (tracing {stats.trace_s:.2f}, lowering "
            f"{stats.lower_s:.2f}, compiling or loading {stats.compile_s:.2f}: "
            f"{stats.compiles} program(s), {stats.cache_hits} from the cache{ahead}); the rest "
            f"{rest:.2f} s (the runs, checks and output); total "
            f"{total_s + (startup_s or 0.0):.2f} s")


def main(argv: list[str] | None = None, *, command_line: bool = False) -> int:
    """Run one ``ridejax`` command; returns its exit status.

    ``command_line=True`` (the console script, :func:`entry`) also turns on the
    persistent compilation cache unless ``--no-cache`` or ``RIDEJAX_CACHE=0``; called
    from Python (a notebook, the tests) the process's JAX settings are left alone.
    """
    import time

    t_main = time.perf_counter()
    startup = _process_age_s() if command_line else None
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    prog = f"ridejax {args.command}"
    try:
        with warnings.catch_warnings():
            if not args.debug:
                warnings.showwarning = _one_line_warnings(prog)
            if command_line and not args.no_cache and os.environ.get(
                    "RIDEJAX_CACHE", "1") != "0":
                from .xla_options import use_compilation_cache

                use_compilation_cache()
            stats0 = None
            if args.timings:
                from .xla_options import compile_stats

                stats0 = compile_stats().snapshot()
            try:
                return int(args._run(args) or 0)
            finally:
                if stats0 is not None:
                    from .xla_options import compile_stats

                    print(_timings_line(startup, compile_stats().snapshot() - stats0,
                                        time.perf_counter() - t_main), file=sys.stderr)
    except InputError as e:
        if args.debug:
            raise
        if e.field == "dt" and e.file is None and getattr(args, "dt", None) is not None:
            # The library names its argument; on the command line it is the option.
            e = InputError(e.expected, field="--dt", value=e.value)
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        if args.debug:
            raise
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        if getattr(args, "json", False):  # the format asked for, even now
            import json

            print(json.dumps({"interrupted": True, "command": args.command,
                              "message": INTERRUPTED}))
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``ridejax ... --json | head -c1``): stop quietly, as cat
        # does; 141 = 128 + SIGPIPE, what a shell reports for cat there.
        _quiet_stdout()
        return 141
    except OSError as e:
        # The system refused a path (too long, a folder where a file was expected, no
        # permission): bad input, named, not a bug.
        if args.debug or e.filename is None:
            raise
        err = InputError(f"a usable path ({e.strerror or type(e).__name__})",
                         file=os.fsdecode(e.filename))
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except Exception as e:
        failed = _distributed_failure(e)
        if failed is not None and not args.debug:
            print(f"{prog}: error: {failed}", file=sys.stderr)
            return 4
        # A bug, not bad input: one line for users; the traceback with --debug, and
        # always under pytest or RIDEJAX_DEBUG=1 so that tests see the real failure.
        if args.debug or os.environ.get("RIDEJAX_DEBUG") or "PYTEST_CURRENT_TEST" in os.environ:
            raise
        text = " ".join(str(e).split())[:200]
        print(f"{prog}: internal error: {type(e).__name__}: {text} "
              "(run with --debug for details)", file=sys.stderr)
        return 1


def _distributed_failure(e: BaseException) -> str | None:
    """The message for ``e`` if it ended a run across processes, else None."""
    if "jax" not in sys.modules:
        return None
    from .distributed import DistributedError, failure_message, is_distributed

    if isinstance(e, DistributedError):
        return str(e)
    import jax

    if is_distributed() and isinstance(e, jax.errors.JaxRuntimeError):
        return failure_message(e)
    return None


def _keep_interrupts() -> None:
    """Make a Ctrl-C that lands in a garbage-collector callback count.

    Python raises KeyboardInterrupt in whatever Python code runs when the signal arrives;
    inside a ``gc`` callback (JAX registers one) the exception is printed as "Exception
    ignored" and lost, and the command ran on to the end.  The unraisable hook sees it:
    the interrupt is raised again 20 ms later (by a one-shot SIGALRM), in whatever code
    runs then, which is ordinary code (or, rarely, another callback: then once more).
    """
    import signal

    default = sys.unraisablehook

    def again(signum, frame):
        raise KeyboardInterrupt

    def hook(unraisable):
        if (unraisable.exc_type is not None and issubclass(unraisable.exc_type,
                                                           KeyboardInterrupt)
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            signal.signal(signal.SIGALRM, again)
            signal.setitimer(signal.ITIMER_REAL, 0.02)
            return
        default(unraisable)

    sys.unraisablehook = hook


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so the exit's flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _one_line_warnings(prog: str):
    """A ``warnings.showwarning`` printing ``prog: warning: message`` on one line."""

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        kind = "warning" if issubclass(category, ModelWarning) else category.__name__
        print(f"{prog}: {kind}: {text}", file=sys.stderr if file is None else file)

    return show


def _joined() -> bool:
    if "jax" not in sys.modules:
        return False
    from .distributed import is_distributed

    return is_distributed()


def entry() -> None:
    """The ``ridejax`` console script: the process's XLA settings, then :func:`main`.

    Kept apart from :func:`main` so that calling ``main`` in a running Python process
    (a notebook, the tests) never changes that process's XLA flags.
    """
    from . import _startup
    from .xla_options import configure_command_line

    # From here a Ctrl-C is a KeyboardInterrupt that main's handlers turn into the
    # command's message (while the package imported, ridejax._startup answered it).
    _startup.release()
    _keep_interrupts()
    try:
        configure_command_line()  # before any computation: XLA reads its flags once
        status = main(command_line=True)
    except KeyboardInterrupt:  # during start-up, before main's handlers
        out, err = interrupted_lines(sys.argv[1:])
        if out is not None:
            print(out)
        print(err, file=sys.stderr)
        status = 130
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_stdout()
        status = 141
    if status == 0 and _joined():
        sys.exit(0)  # a --distributed run that finished: JAX's exit syncs the processes
    # Everything is said and flushed (the outputs are written and closed as they are
    # made): leave without the interpreter's teardown.  It takes ~0.3 s that the user
    # waits for (freeing the compiled programs and XLA's runtime), and after a failure or
    # an interrupt with work still on XLA's threads or a compile thread
    # (ridejax._ahead) it died by SIGSEGV in 4 of 6 tries; a failed --distributed run
    # would wait at JAX's shutdown barrier for processes that may be dead.
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    os._exit(status if isinstance(status, int) else 0)


if __name__ == "__main__":
    entry()
