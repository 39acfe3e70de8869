"""Execute the study notebooks (a tool, not a study).

    python studies/run_notebooks.py            # full mode: re-execute every notebook and
                                               # save its outputs in place (what is committed)
    python studies/run_notebooks.py --quick    # quick mode (RIDEJAX_QUICK=1), as CI runs them;
                                               # executed copies go to studies/out/quick/executed/
    python studies/run_notebooks.py 00 02      # only the notebooks whose names start so

Each notebook runs in a fresh Jupyter kernel (nbclient) whose working directory is
``studies/`` and whose ``PYTHONPATH`` starts with this checkout, so it imports this tree's
``ridejax`` and ``nbtools``.  A notebook that raises (a failed ``check``) stops at that
cell and is reported with the cell's error (the others still run; the exit status is
1).  In full mode every figure in a cell tagged ``readme-figure`` is also written to
``studies/figures/<notebook>.png`` (the README shows them).  The per-
notebook and total wall times are printed; ``--json FILE`` writes them.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
FIGURES = HERE / "figures"
README_TAG = "readme-figure"


def notebooks(prefixes=()) -> list[Path]:
    """The study notebooks in order, or those whose names start with one of ``prefixes``."""
    found = sorted(HERE.glob("[0-9][0-9]_*.ipynb"))
    if prefixes:
        found = [p for p in found if any(p.name.startswith(x) for x in prefixes)]
    return found


@contextlib.contextmanager
def _environment(quick: bool, out: Path | None):
    """The kernel's environment: the mode variable, this checkout first on the path."""
    old = dict(os.environ)
    os.environ["RIDEJAX_QUICK"] = "1" if quick else "0"
    os.environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(REPO), old.get("PYTHONPATH", "")) if p)
    if out is not None:
        os.environ["RIDEJAX_STUDY_OUT"] = str(out)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(old)


def execute(path: Path, *, quick: bool, out: Path | None = None, timeout: int = 1800,
            keep_failed: Path | None = None):
    """Run one notebook top to bottom in a fresh kernel; returns ``(notebook, seconds)``.

    Raises ``nbclient.exceptions.CellExecutionError`` on the first cell that fails (after
    writing the partly executed notebook to ``keep_failed``, if given).
    """
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(HERE)}})
    t0 = time.perf_counter()
    try:
        with _environment(quick, out):
            client.execute()
    except Exception:
        if keep_failed is not None:  # the notebook as far as it got, for the traceback
            keep_failed.parent.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, keep_failed)
        raise
    return nb, time.perf_counter() - t0


def readme_figures(nb, stem: str) -> list[Path]:
    """Write the PNG outputs of cells tagged ``readme-figure`` to ``studies/figures/``."""
    written = []
    for cell in nb.cells:
        if README_TAG not in cell.get("metadata", {}).get("tags", []):
            continue
        for o in cell.get("outputs", []):
            png = o.get("data", {}).get("image/png")
            if png:
                k = len(written)
                p = FIGURES / (f"{stem}.png" if k == 0 else f"{stem}_{k + 1}.png")
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(base64.b64decode(png))
                written.append(p)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("only", nargs="*", help="notebook name prefixes (default: all)")
    ap.add_argument("--quick", action="store_true",
                    help="quick mode (RIDEJAX_QUICK=1); copies go to studies/out/quick/executed/")
    ap.add_argument("--out", type=Path, default=None,
                    help="the notebooks' output folder (RIDEJAX_STUDY_OUT; default studies/out)")
    ap.add_argument("--timeout", type=int, default=1800, help="per-cell limit, s")
    ap.add_argument("--json", type=Path, help="write the wall times here")
    args = ap.parse_args(argv)
    import nbformat

    paths = notebooks(args.only)
    if not paths:
        print("no notebooks matched", file=sys.stderr)
        return 2
    times, errors = {}, []
    t0 = time.perf_counter()
    for p in paths:
        print(f"{p.name} ({'quick' if args.quick else 'full'} mode) ...", flush=True)
        mode = "quick" if args.quick else "full"
        failed = (args.out or HERE / "out") / mode / "failed" / p.name
        try:
            nb, s = execute(p, quick=args.quick, out=args.out, timeout=args.timeout,
                            keep_failed=failed)
        except Exception as e:  # noqa: BLE001 - report it, run the others, fail at the end
            errors.append(p.name)
            print(f"  FAILED ({type(e).__name__}); the notebook as far as it got: {failed}\n"
                  f"{str(e)[-2000:]}", flush=True)
            continue
        times[p.name] = s
        if args.quick:
            dest = (args.out or HERE / "out") / "quick" / "executed" / p.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, dest)
        else:
            nbformat.write(nb, p)
            for f in readme_figures(nb, p.stem):
                print(f"  wrote {f.relative_to(REPO)}")
        print(f"  {s:.0f} s", flush=True)
    total = time.perf_counter() - t0
    print(f"all {len(paths)} notebooks: {total:.0f} s ({'quick' if args.quick else 'full'} mode)")
    if args.json:
        args.json.write_text(json.dumps({"mode": "quick" if args.quick else "full",
                                         "seconds": times, "total_s": total}, indent=2))
    if errors:
        print(f"FAILED: {', '.join(errors)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
