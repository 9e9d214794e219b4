"""``bnb`` throughput on a fixed tree: CPU seconds for a node budget, from the known optimum.

The search starts from the ``.sln`` permutation (so the cut is the optimum from the first node
and the tree does not depend on the incumbent heuristic) and stops at ``--nodes``; two
checkouts given the same instance and budget then walk the same tree, so the ratio of their
CPU seconds is the speed of the bounding code alone. Run both one after the other, interleaved::

    python benchmarks/bnb_speed.py --instances esc16b,tai15a --nodes 3000 --repeats 2
    PYTHONPATH=/path/to/other/checkout/src python benchmarks/bnb_speed.py ...

``CPU s`` is ``time.process_time()`` of the solve (less sensitive than wall time to other jobs
on the 2 shared cores); ``nodes`` and ``bound`` show whether the trees agree.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table  # noqa: E402

import qapcorr  # noqa: E402
from qapcorr.io.qaplib import read_sln  # noqa: E402


def run(name: str, nodes: int, data: Path) -> dict:
    """One solve of ``name`` with a node budget, from its optimal permutation."""
    p = qapcorr.read_qaplib(data / f"{name}.dat")
    opt = read_sln(data / f"{name}.sln")[2]
    wall, cpu = time.perf_counter(), time.process_time()
    r = qapcorr.solve(p, "bnb", seed=0, node_limit=nodes, incumbent=opt)
    return {"instance": name, "status": r.status, "nodes": r.nodes,
            "sweeps": r.extra["sweeps"], "bound": r.bound,
            "CPU s": round(time.process_time() - cpu, 2),
            "wall s": round(time.perf_counter() - wall, 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", default="esc16b,tai15a", help="comma-separated names")
    ap.add_argument("--nodes", type=int, default=3000, help="node budget per solve")
    ap.add_argument("--repeats", type=int, default=1, help="solves per instance")
    ap.add_argument("--data", type=Path, default=SHARED / "qaplib", help="QAPLIB folder")
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        print(f"bnb_speed: no QAPLIB data at {args.data}", file=sys.stderr)
        return 2
    print(header(f"bnb_speed.py ({qapcorr.__file__})"))
    rows = [run(name.strip(), args.nodes, args.data)
            for _ in range(args.repeats) for name in args.instances.split(",") if name.strip()]
    print(markdown_table(rows, list(rows[0])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
