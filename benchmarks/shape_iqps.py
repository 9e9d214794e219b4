"""The pipeline's IQPs on the shared TOSCA pairs: certified within the default limit or not.

For each pair of ``dense.py``'s ``r5k`` and ``tosca`` sets: the paper's pipeline
(``qapcorr.match_shapes(x, y, verify=False)``, the default solver ``auto`` and IQP limit), and
for each of its IQPs (one per kept sign sequence) the solver ``auto`` ran, status, seconds,
objective, proven bound and gap. An IQP left open at the limit is solved again from the same
problem (``MatchResult.pair``) with ``--long-limit`` seconds, to say how far its proof is.

Run: ``python benchmarks/shape_iqps.py`` (every pair), ``--sets r5k``, ``--pairs "r5k
cat1-cat2"``, ``--time-limit`` (default: the pipeline's, 10), ``--long-limit`` (default 120;
0: no second solve). Needs the shared data (``--data``). The stage cache is used (stages 1--3
are not what is measured).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table  # noqa: E402
from dense import pairs  # noqa: E402

COLUMNS = ["pair", "IQP", "signs", "solver", "status", "s", "objective", "bound", "gap %",
           "long status", "long s", "long bound", "long gap %"]


def _gap(r) -> str:
    return "—" if r.gap is None else f"{100 * r.gap:.3g}"


def measure(entry: dict, time_limit: float | None, long_limit: float) -> list[dict]:
    """One row per IQP of the pair's paper pipeline."""
    import qapcorr
    from qapcorr.correspondence.config import MatchConfig

    kw = {} if time_limit is None else {"time_limit": time_limit}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = qapcorr.match_shapes(entry["x"], entry["y"], verify=False, **kw)
    cfg = MatchConfig(**kw)
    rows = []
    for rank, a in enumerate(m.alignments):
        r = a.result
        row = {"pair": entry["name"], "IQP": a.kind,
               "signs": "".join("+" if s > 0 else "-" for s in a.signs or ()),
               "solver": r.solver, "status": r.status, "s": f"{r.time_s:.2f}",
               "objective": f"{r.objective:.6g}",
               "bound": "—" if r.bound is None else f"{r.bound:.6g}", "gap %": _gap(r)}
        if r.status != "optimal" and long_limit > 0:
            p = m.pair.problem(a.signs, cfg.descriptor, cfg.lam, cfg.variant, cfg.constraints,
                               name=f"{m.pair.name}#{rank}", perm=a.perm)
            rl = qapcorr.solve(p, cfg.solver, time_limit=long_limit, seed=cfg.seed)
            row.update({"long status": rl.status, "long s": f"{rl.time_s:.2f}",
                        "long bound": "—" if rl.bound is None else f"{rl.bound:.6g}",
                        "long gap %": _gap(rl)})
        rows.append(row)
        print(row, flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=SHARED / "meshes", help="meshes folder")
    ap.add_argument("--sets", default="r5k,tosca", help="comma-separated: r5k, tosca")
    ap.add_argument("--pairs", default=None, help="comma-separated pair names (default: all)")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="seconds per IQP (default: the pipeline's)")
    ap.add_argument("--long-limit", type=float, default=120.0,
                    help="seconds of the second solve of an open IQP (0: none)")
    args = ap.parse_args(argv)
    wanted = None if args.pairs is None else set(args.pairs.split(","))
    rows = []
    for entry in pairs(args.data, args.sets.split(",")):
        if wanted is None or entry["name"] in wanted:
            rows += measure(entry, args.time_limit, args.long_limit)
    print(header("The pipeline's IQPs on the shared TOSCA pairs"))
    print(markdown_table(rows, COLUMNS))
    done = sum(r["status"] == "optimal" for r in rows)
    print(f"\ncertified within the limit: {done} of {len(rows)}")


if __name__ == "__main__":
    main()
