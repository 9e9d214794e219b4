"""``bnb`` throughput on a fixed tree: the numpy and the numba kernel, interleaved, one run.

The search starts from the ``.sln`` permutation (so the cut is the optimum from the first node
and the tree does not depend on the incumbent heuristic) and stops at ``--nodes``; both kernels
then walk the same tree (the columns ``nodes`` and ``sweeps`` show it), so the ratio of their
times is the speed of the bounding code alone. Each (instance, repeat) solves with the numpy
kernel, then the numba one, in this process (numba's compiled code is loaded from its cache,
or compiled, by a first small solve before any timing)::

    python benchmarks/bnb_speed.py --instances esc16b,tai15a --nodes 3000 --repeats 2

``CPU s`` is ``time.process_time()`` of the whole solve (less sensitive than wall time to other
jobs on the 2 shared cores); ``search nodes/s`` counts the nodes below the root over the CPU
seconds of the search (the root's sweeps and the symmetry detection excluded). ``PYTHONPATH`` to
another checkout's ``src`` with ``--kernels numpy`` times that checkout's bnb alone.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table  # noqa: E402

import qapcorr  # noqa: E402
from qapcorr.io.qaplib import read_sln  # noqa: E402


def run(name: str, nodes: int, data: Path, kernel: str) -> dict:
    """One solve of ``name`` with a node budget, from its optimal permutation."""
    p = qapcorr.read_qaplib(data / f"{name}.dat")
    opt = read_sln(data / f"{name}.sln")[2]
    wall, cpu = time.perf_counter(), time.process_time()
    r = qapcorr.solve(p, "bnb", seed=0, node_limit=nodes, incumbent=opt, kernel=kernel)
    cpu = time.process_time() - cpu
    return {"instance": name, "kernel": r.extra["kernel"], "status": r.status,
            "nodes": r.nodes, "sweeps": r.extra["sweeps"], "bound": r.bound,
            "CPU s": round(cpu, 3), "wall s": round(time.perf_counter() - wall, 2),
            "search nodes/s": round((r.nodes - 1) / max(r.extra["search_cpu_seconds"], 1e-9))}


def ratios(rows: list[dict]) -> list[dict]:
    """Per instance: the numpy / numba ratio of CPU seconds and of search nodes/s (medians
    over the repeats), and whether the trees agreed."""
    out = []
    for name in dict.fromkeys(r["instance"] for r in rows):
        mine = [r for r in rows if r["instance"] == name]
        by = {k: [r for r in mine if r["kernel"] == k] for k in ("numpy", "numba")}
        if not by["numpy"] or not by["numba"]:
            continue

        def med(kernel, key, by=by):
            return round(statistics.median(r[key] for r in by[kernel]), 3)

        same = len({(r["nodes"], r["sweeps"], r["bound"]) for r in mine}) == 1
        out.append({"instance": name, "nodes": by["numba"][0]["nodes"], "same tree": same,
                    "CPU s numpy": med("numpy", "CPU s"), "CPU s numba": med("numba", "CPU s"),
                    "CPU ratio": round(med("numpy", "CPU s") / med("numba", "CPU s"), 2),
                    "search nodes/s numpy": med("numpy", "search nodes/s"),
                    "search nodes/s numba": med("numba", "search nodes/s"),
                    "search ratio": round(med("numba", "search nodes/s")
                                          / max(med("numpy", "search nodes/s"), 1), 2)})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", default="esc16b,tai15a", help="comma-separated names")
    ap.add_argument("--nodes", type=int, default=3000, help="node budget per solve")
    ap.add_argument("--repeats", type=int, default=1, help="solves per instance and kernel")
    ap.add_argument("--kernels", default="numpy,numba",
                    help="comma-separated, of numpy, numba (in this order within a repeat)")
    ap.add_argument("--data", type=Path, default=SHARED / "qaplib", help="QAPLIB folder")
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"bnb_speed: no QAPLIB data at {args.data}", file=sys.stderr)
        return 2
    kernels = [k for k in args.kernels.split(",") if k]
    bad = [k for k in kernels if k not in ("numpy", "numba")]
    if bad:
        print(f"bnb_speed: unknown kernel(s) {', '.join(bad)}", file=sys.stderr)
        return 2
    names = [name.strip() for name in args.instances.split(",") if name.strip()]
    print(header(f"bnb_speed.py ({qapcorr.__file__})"))
    if "numba" in kernels:  # load (or compile) the kernel before timing anything
        run(names[0], 5, args.data, "numba")
    rows = [run(name, args.nodes, args.data, k)
            for _ in range(args.repeats) for name in names for k in kernels]
    print(markdown_table(rows, list(rows[0])))
    summary = ratios(rows)
    if summary:
        print("\n" + markdown_table(summary, list(summary[0])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
