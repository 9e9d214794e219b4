"""Execute the notebooks top to bottom and save them in place with their outputs.

    python notebooks/run.py                # all notebooks/*.ipynb, saved with outputs
    python notebooks/run.py 02 04          # by number, stem or file name
    python notebooks/run.py --check        # execute, save nothing; exit 1 on any failure

Each notebook runs in its own folder with a fresh kernel whose PYTHONPATH starts with this
checkout's ``src`` (so the package next to the notebooks is the one executed, whatever is
installed). A notebook is saved only when every cell ran without error and it shows at least one
``image/png`` figure -- the same conditions ``tests/test_notebooks_saved.py`` checks on the saved
files. Saved files carry no execution timestamps (``execution_count`` s stay); the printed
durations and solver times inside the outputs are the only run-to-run differences.

Needs only ``nbclient`` and ``nbformat`` (installed with ``nbmake``, the ``dev`` extra).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
TIMEOUT = 900  # seconds per cell
MAX_BYTES = 2_000_000  # the limit tests/test_notebooks_saved.py enforces


def find(names: list[str]) -> list[Path]:
    """The notebooks named (``02``, ``02_exact_vs_relaxations``, a file name or path), or all."""
    every = sorted(HERE.glob("*.ipynb"))
    if not names:
        return every
    out = []
    for name in names:
        p = Path(name)
        if p.suffix == ".ipynb" and p.exists():
            out.append(p.resolve())
            continue
        hits = [q for q in every if q.name == name or q.stem == name
                or q.stem.startswith(f"{name}_")]
        if len(hits) != 1:
            sys.exit(f"run.py: {name!r} names {len(hits)} notebooks in {HERE}")
        out.extend(hits)
    return out


def kernel_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SRC), env.get("PYTHONPATH")) if p)
    return env


def strip(nb) -> None:
    """Drop volatile metadata: execution timestamps and editor state in cell metadata."""
    for cell in nb.cells:
        for key in ("execution", "collapsed", "scrolled", "jupyter"):
            cell.metadata.pop(key, None)


def n_figures(nb) -> int:
    return sum("image/png" in out.get("data", {})
               for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", []))


def run(path: Path, *, save: bool) -> tuple[str | None, int]:
    """Execute ``path``; save it when ``save`` and all is well.

    Returns ``(error or None, size in bytes of the notebook with its outputs)``.
    """
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=TIMEOUT, record_timing=False,
                            resources={"metadata": {"path": str(path.parent)}})
    try:
        client.execute(env=kernel_env())
    except CellExecutionError as exc:
        return "a cell failed:\n" + re.sub(r"\x1b\[[0-9;]*m", "", str(exc)), 0
    if n_figures(nb) == 0:
        return "no image/png output (every notebook must show a figure)", 0
    strip(nb)
    text = nbformat.writes(nb)
    if not text.endswith("\n"):
        text += "\n"
    size = len(text.encode())
    if size >= MAX_BYTES:
        return f"{size / 1e6:.2f} MB with outputs (limit {MAX_BYTES / 1e6:.0f} MB)", size
    if save:
        path.write_text(text, encoding="utf-8")
    return None, size


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="notebooks to run (default: all)")
    ap.add_argument("--check", action="store_true",
                    help="execute without saving; exit 1 if one fails or shows no figure")
    args = ap.parse_args(argv)
    failed = []
    t_all = time.perf_counter()
    for path in find(args.names):
        t = time.perf_counter()
        error, size = run(path, save=not args.check)
        dt = time.perf_counter() - t
        if error:
            failed.append(path.name)
            print(f"FAIL  {path.name}  {dt:6.1f} s  {error}", flush=True)
        else:
            what = "ok   " if args.check else "saved"
            print(f"{what} {path.name}  {dt:6.1f} s  {size / 1e3:6.0f} kB", flush=True)
    print(f"total {time.perf_counter() - t_all:.1f} s"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
