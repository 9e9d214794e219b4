"""The eigenfunction-order search at two widths on the shared pairs (the ``wide-switch`` method).

For every within-class pair of ``shapes.py`` (six TOSCA, six tosca_r5k): stages 1--3 as
``qapcorr.match_shapes`` runs them (through the stage cache), then the sign-sequence stage
(``correspondence.pipeline.sign_stage``) with ``switch_gap`` 0.05 (the old default)
and 0.2. Printed per pair and width: the near-degenerate groups, the orders tried, the order
kept (``id`` = the computed order), the sign sequences of the alignments, and the stage's
seconds. When both widths keep the same order and the same sequences, every later stage (the
IQPs, the refinement, the dense maps) is the same computation, so the pair's results are
identical by construction.

Run: ``python benchmarks/switching.py`` (``--gaps 0.05,0.2``, ``--pairs``, ``--data``).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from _harness import header

from qapcorr.correspondence.config import MatchConfig
from qapcorr.correspondence.pipeline import _despiked, prepare_pair, sign_stage
from qapcorr.correspondence.switching import degenerate_groups
from qapcorr.shapes.mesh import load_mesh
from shapes import DEFAULT_DATA, pairs


def order_search(sx, sy, cfg: MatchConfig, gap: float) -> dict:
    """The sign stage at one width: groups, orders tried, order kept, sequences, seconds."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the near-degenerate note, once per pair and width
        est, choices = sign_stage(sx, sy, cfg.with_(switch_gap=gap))
    groups = degenerate_groups(sx.spectrum.evals, sy.spectrum.evals, cfg.k, gap)
    return dict(groups=groups, tried=len(est.perm_distortions), perm=est.perm,
                seqs=[tuple(int(v) for v in c.signs) for c in choices],
                kinds=[c.kind for c in choices], time=time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--gaps", default="0.05,0.2")
    ap.add_argument("--pairs", default=None, help="comma-separated pair names (default: all)")
    args = ap.parse_args(argv)
    gaps = [float(g) for g in args.gaps.split(",")]
    print(header("eigenfunction-order search: switch_gap " + " vs ".join(map(str, gaps))))
    cfg = MatchConfig(progress=False)
    print("| pair | gap | groups | orders tried | order kept | sequences | signs (s) |")
    print("|---|---|---|---|---|---|---|")
    same = 0
    rows = [p for p in pairs(args.data, quick=False)
            if args.pairs is None or p["name"] in args.pairs.split(",")]
    for p in rows:
        mx, my = (_despiked(load_mesh(p[s])) for s in ("x", "y"))
        sx, sy = prepare_pair(mx, my, cfg)
        out = [order_search(sx, sy, cfg, g) for g in gaps]
        for g, o in zip(gaps, out, strict=True):
            kept = "id" if o["perm"] == tuple(range(cfg.k)) else str(o["perm"])
            seqs = ", ".join(f"{k} {''.join('+' if v > 0 else '-' for v in s)}"
                             for k, s in zip(o["kinds"], o["seqs"], strict=True))
            print(f"| {p['name']} | {g:g} | {o['groups'] or '—'} | {o['tried']} | {kept} | "
                  f"{seqs} | {o['time']:.1f} |", flush=True)
        same += all((o["perm"], o["seqs"]) == (out[0]["perm"], out[0]["seqs"]) for o in out)
    print(f"\nsame order and sequences at every width: {same} of {len(rows)} pairs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
