"""Whole-pipeline wall time on the 28k-vertex TOSCA cat, serial against two processes.

``match_shapes`` prepares the two shapes (LBO, 2 x 1000 heat solves for the FPS, sampling) in
one process (``workers=1``) or prepares Y in a child process meanwhile (``workers=2``, the
default on meshes this size). The runs alternate, each in a fresh process, so drift of a noisy
machine hits both; the table gives every run, the medians and their ratio, and checks that both
settings return the same pairs. ``peak_MiB`` is the matching process's own peak; with two
workers the child that prepares Y holds about as much again, briefly.

Run: ``python benchmarks/pipeline.py [--repeats 2] [--pair cat0 cat1]``; needs the shared data.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings

from _harness import SHARED, header, markdown_table, run_isolated


def _run(x: str, y: str, workers: int) -> dict:
    from qapcorr.correspondence.pipeline import match_shapes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = match_shapes(x, y, workers=workers, cache=False)  # time the stages, not the cache
    t = r.timings
    return dict(total=t["total"], prepare=t["prepare"], iqp=sum(t["iqp"]),
                pairs=[a.pairs.tolist() for a in r.alignments])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--pair", nargs=2, default=["cat0", "cat1"], metavar=("X", "Y"))
    args = ap.parse_args(argv)
    x, y = (SHARED / "meshes" / "tosca" / f"{n}.off" for n in args.pair)
    if not (x.is_file() and y.is_file()):
        print(f"shared TOSCA meshes not found under {SHARED}", file=sys.stderr)
        return 2
    print(header(f"match_shapes {args.pair[0]} -> {args.pair[1]}: workers=1 vs workers=2"))
    rows, out = [], {1: [], 2: []}
    for rep in range(args.repeats):
        for w in (1, 2):
            res, wall, peak = run_isolated(_run, str(x), str(y), w)
            out[w].append(res)
            rows.append(dict(run=rep + 1, workers=w, total_s=f"{res['total']:.1f}",
                             stages_1_3_s=f"{res['prepare']:.1f}", iqp_s=f"{res['iqp']:.1f}",
                             peak_MiB=f"{peak:.0f}"))
    print(markdown_table(rows, ["run", "workers", "total_s", "stages_1_3_s", "iqp_s",
                                "peak_MiB"]))
    same = all(a["pairs"] == b["pairs"] for a, b in zip(out[1], out[2], strict=True))
    med = {w: statistics.median(r["total"] for r in out[w]) for w in out}
    prep = {w: statistics.median(r["prepare"] for r in out[w]) for w in out}
    print(f"\nmedian total: {med[1]:.1f} s serial, {med[2]:.1f} s with two processes "
          f"(ratio {med[1] / med[2]:.2f}); stages 1-3: {prep[1]:.1f} s vs {prep[2]:.1f} s "
          f"(ratio {prep[1] / prep[2]:.2f}); same pairs: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
