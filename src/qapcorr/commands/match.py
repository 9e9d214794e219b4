"""``qapcorr match X Y``: the paper's pipeline on two mesh files."""

from __future__ import annotations

import json
import sys

NAME = "match"
HELP = "match two meshes (spectral descriptors + geodesic IQP), one alignment per symmetry"


def add_arguments(p) -> None:
    p.add_argument("x", help="mesh X (.off/.obj/.ply)")
    p.add_argument("y", help="mesh Y (.off/.obj/.ply)")
    add_match_options(p)
    p.add_argument("--gt", default=None, metavar="identity|X.vts,Y.vts",
                   help="ground truth to score the alignments (geodesic error, Eq. 30)")
    p.add_argument("--sym-gt", default=None, metavar="X.vts,Y.sym.vts",
                   help="mirrored ground truth (scores the symmetric alignment): row k of the "
                   "first file <-> row k of the second, e.g. X.vts with Y.sym.vts")


def _defaults():
    # The defaults are MatchConfig's (config.py imports nothing heavy at module level).
    from ..correspondence.config import MatchConfig

    return MatchConfig.defaults()


def add_sampling_options(p) -> None:
    """Samples, λ and K: shared by ``match``, ``demo`` and ``ablation``."""
    d = _defaults()
    p.add_argument("--n-x", type=int, default=d["n_x"], help=f"samples on X (default {d['n_x']})")
    p.add_argument("--n-y", type=int, default=d["n_y"], help=f"samples on Y (default {d['n_y']})")
    p.add_argument("--lam", type=float, default=d["lam"],
                   help=f"weight of the distortion term (default {d['lam']})")
    p.add_argument("--k", type=int, default=d["k"],
                   help=f"eigenfunctions in the descriptor (default {d['k']})")
    p.add_argument("--n-coarse", type=int, default=d["n_coarse"],
                   help=f"coarse samples of the sign estimation (default {d['n_coarse']}, the "
                        "paper's N1)")
    p.add_argument("--no-cache", dest="cache", action="store_false",
                   help="recompute stages 1-3 instead of reusing them from the cache "
                        "(qapcorr cache info)")


def add_run_options(p, time_limit: str | None = "config") -> None:
    """Seed, per-IQP time limit and JSON output: shared by ``match``, ``demo``, ``ablation``.

    ``time_limit="config"`` takes MatchConfig's default; ``None`` means no limit (a study
    that compares solvers lets each finish).
    """
    d = _defaults()
    p.add_argument("--seed", type=int, default=d["seed"])
    tl = d["time_limit"] if time_limit == "config" else None
    p.add_argument("--time-limit", type=float, default=tl,
                   help=f"seconds per IQP (default: {'none' if tl is None else f'{tl:g}'}; "
                        "inf: until proven)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (no progress bar)")


def add_match_options(p) -> None:
    """The options shared by ``match`` and ``demo``.

    Names are not restricted with ``choices``: the registries (``qapcorr solvers`` lists the
    solvers) validate them when the config is built, with a did-you-mean message.
    """
    from ..core.problem import VARIANTS

    d = _defaults()
    add_sampling_options(p)
    p.add_argument("--descriptor", default=d["descriptor"],
                   help=f"eig, abs, hks or wks (default {d['descriptor']})")
    p.add_argument("--metric", default=d["metric"],
                   help=f"heat, fmm, exact, commute or diffusion (default {d['metric']})")
    p.add_argument("--scale", default=d["scale"],
                   help="scale normalisation: area, diameter or mean-distance "
                        f"(default {d['scale']})")
    p.add_argument("--laplacian", default=d["laplacian"],
                   help=f"robust, cotan or graph (default {d['laplacian']})")
    p.add_argument("--no-despike", dest="despike", action="store_false",
                   help="keep spikes (vertices far off the surface, e.g. scanner outliers) "
                        "where they are; by default they move to their neighbours' centroid")
    p.add_argument("--switch-gap", type=float, default=d["switch_gap"],
                   help="eigenfunctions whose eigenvalues are this close (relative) may switch "
                        f"order between the shapes (default {d['switch_gap']}; 0.2 for holed "
                        "or noisy scans, slower)")
    p.add_argument("--solver", default=d["solver"], help=f"solver name (default {d['solver']})")
    p.add_argument("--constraints", default=d["constraints"],
                   help=f"many-to-one, injective or bijective (default {d['constraints']})")
    p.add_argument("--variant", default=d["variant"], choices=VARIANTS,
                   help="cost minimised: Eq. 11, lambda = 0 or b = 0 (default combined)")
    p.add_argument("--symmetries", type=int, default=d["symmetries"],
                   help="number of alignments (sign sequences); default: chosen automatically")
    p.add_argument("--no-verify", dest="verify", action="store_false",
                   help="the paper's pipeline: one IQP per kept sign sequence, labelled by "
                        "orientation (by default several map hypotheses are solved and "
                        "verified on their dense maps)")
    p.add_argument("--hypothesis-time-limit", type=float,
                   default=d["hypothesis_time_limit"],
                   help="seconds per IQP of the hypotheses beyond the sign stage's own "
                        f"(default {d['hypothesis_time_limit']:g})")
    tb = d["time_budget"]
    p.add_argument("--time-budget", type=float, default=tb,
                   help="seconds for the whole match: when short, hypotheses are cut, not "
                        f"lengthened (default {'none' if tb is None else f'{tb:g}'}; inf: none)")
    p.add_argument("--no-refine", dest="refine", action="store_false",
                   help="keep the IQP's sample-to-sample map (no vertex-level refinement)")
    p.add_argument("--refine-radius", type=float, default=d["refine_radius"],
                   help="refinement search radius, in covering radii of Y's samples "
                        f"(default {d['refine_radius']})")
    p.add_argument("--workers", type=int, default=d["workers"],
                   help="processes for the per-shape stages: 1 or 2 (default: 2 on large "
                        "meshes)")
    add_run_options(p)
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="write a figure of the alignments (with a colour transfer through "
                        "the dense maps, which it computes)")
    p.add_argument("--dense", dest="dense_dir", default=None, metavar="DIR",
                   help="compute a dense map per alignment and write DIR/<kind>.vts: line i "
                        "= 1-based vertex of Y matched to vertex i of X's file")
    p.add_argument("--no-dense", action="store_true",
                   help="no dense maps (by default they are computed with --dense, --plot or "
                        "a ground truth, whose JSON then has dense_error)")
    p.add_argument("--partial", action="store_true",
                   help="X is a part of Y (a cut or holey scan): match it into Y "
                        "(qapcorr.match_partial; --n-y defaults to 120 there; --dense writes "
                        "DIR/partial.vts and DIR/covered.vts, the vertices of Y the part "
                        "covers; --time-limit there caps each hypothesis' tabu moves, none "
                        "by default)")
    p.add_argument("--dense-method", default=d["dense_method"],
                   help="landmarks, landmarks2, zoomout, landmarks2+zoomout, oriented, "
                        f"bijective or shells (default {d['dense_method']})")


def match_config(args, *, scored: bool = False):
    """The :class:`~qapcorr.correspondence.config.MatchConfig` of the parsed arguments.

    The dense maps are computed when they are written (``--dense``), drawn (``--plot``) or
    scored (``scored``: a ground truth is given, so the JSON gets ``dense_error``), unless
    ``--no-dense``.
    """
    from ..correspondence.config import MatchConfig

    known = MatchConfig.defaults()
    given = {k: v for k, v in vars(args).items() if k in known}
    given["progress"] = False if args.json or getattr(args, "quiet", False) else None
    wanted = bool(getattr(args, "dense_dir", None) or getattr(args, "plot", None) or scored)
    given["dense"] = wanted and not getattr(args, "no_dense", False)
    return MatchConfig(**given)


def run_and_report(x, y, args, gt=None, sym_gt=None, *, header: str | None = None) -> int:
    """Run :func:`qapcorr.match_shapes`, score, print (text or JSON), plot."""
    from ..correspondence.evaluation import evaluate_match
    from ..correspondence.pipeline import match_shapes

    config = match_config(args, scored=bool(gt or sym_gt))
    if getattr(args, "dense_dir", None):
        from ..correspondence.dense import check_dense_dir

        check_dense_dir(args.dense_dir)  # before the expensive stages
    try:
        result = match_shapes(x, y, config)
    except RuntimeError as exc:  # a solver that found nothing within its limit
        print(f"qapcorr: error: {exc}", file=sys.stderr)
        return 1
    pair_metrics = evaluate_match(result, gt, sym_gt) if (gt or sym_gt) else {}
    written = []
    if getattr(args, "dense_dir", None):
        from ..correspondence.dense import write_dense_maps

        written = write_dense_maps(args.dense_dir, result.alignments)
    if args.plot:
        from ..viz.plotting import save_match_figure

        save_match_figure(result, args.plot)
    if args.json:
        out = result.to_dict()
        out.update(pair_metrics)
        print(json.dumps(_finite(out)))
    else:
        print(summary(result, pair_metrics, header=header))
        if args.plot:
            print(f"figure: {args.plot}")
        if written:
            print(f"dense maps: {', '.join(str(w) for w in written)}")
    return 0


def _finite(v):
    if isinstance(v, float) and v != v:
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def summary(result, pair_metrics: dict, *, header: str | None = None) -> str:
    """A short human report: alignments, errors, timings."""
    p = result.params
    lines = [header] if header else []
    lines.append(f"{p['x']} ({result.x.mesh.n_vertices} v) -> {p['y']} "
                 f"({result.y.mesh.n_vertices} v): {p['n_x']}x{p['n_y']} samples, k={p['k']}, "
                 f"lambda={p['lam']}, {p['descriptor']} descriptor, {p['metric']} metric, "
                 f"solver {p['solver']}")
    for a in result.alignments:
        signs = "" if a.signs is None else "".join("+" if s > 0 else "-" for s in a.signs)
        line = (f"  {a.kind:<11} signs {signs or '-':<8} support {a.support:>2}  "
                f"Dis {a.dis:.4f} (l {a.dis_l:.4f}, q {a.dis_q:.4f})  {a.status} "
                f"{a.time_s:.1f}s")
        if a.refinement is not None:
            line += f"  refined Dis {a.refinement.dis:.4f} ({a.refinement.moved} moved)"
        if a.map_orientation is not None:
            line += (f"  orientation spectrum {a.orientation:+.2f} map {a.map_orientation:+.2f}"
                     + (" (label from the map)" if a.labelled_by == "map" else ""))
        if a.perm is not None:
            line += f"  Y eigenfunctions reordered {list(a.perm)}"
        if "geodesic_error" in a.scores:
            line += (f"  error {a.scores['geodesic_error']:.4f}·√area "
                     f"({a.scores['geodesic_error_pct_diameter']:.1f}% of diameter)")
        if "geodesic_error_sym" in a.scores:
            line += f"  sym error {a.scores['geodesic_error_sym']:.4f}"
        for key, label in (("dense_error", "dense error"), ("dense_error_sym", "dense sym")):
            if key in a.scores:
                line += f"  {label} {a.scores[key]:.4f}"
        lines.append(line)
    v = getattr(result, "verification", None)
    if v is not None:
        lines.append("  " + verification_line(v))
    if "sampling_floor" in pair_metrics:
        lines.append(f"  sampling floor {pair_metrics['sampling_floor']:.4f}·√area "
                     "(best y sample for each x; refined pairs can go below it)")
    t = result.timings
    iqp = ", ".join(f"{v:.1f}" for v in t["iqp"])
    ref = f", refine {sum(t['refine']):.1f}s" if t.get("refine") else ""
    ref += f", dense {sum(t['dense']):.1f}s" if t.get("dense") else ""
    lines.append(f"  time: LBO {t['lbo']:.1f}s, geodesics {t['geodesics']:.1f}s, sampling "
                 f"{t['sampling']:.1f}s, signs {t['signs']:.1f}s, IQP [{iqp}]s{ref}, "
                 f"total {t['total']:.1f}s")
    return "\n".join(lines)


def verification_line(v) -> str:
    """How the maps were chosen: hypotheses, candidates, the kept ones and their margins."""
    n_h = len({c.hypothesis for c in v.candidates})
    parts = [f"verification: {n_h} hypotheses, {len(v.candidates)} candidate maps"]
    for kind in ("primary", "symmetric"):
        c = getattr(v.decision, kind)
        if c is None:
            continue
        m = v.decision.margins[kind]
        close = " (close)" if m < CLOSE_MARGIN else ""
        parts.append(f"{kind} = candidate {c.index} ({c.hypothesis.source}), margin "
                     + ("none" if m == float("inf") else f"{100 * m:.0f}%") + close)
    return "; ".join(parts)


#: A kept map whose runner-up scores within this (relative) is flagged as a close call.
CLOSE_MARGIN = 0.1


def check_gt_spec(spec: str | None, option: str) -> None:
    """Fail before the expensive stages: ``identity`` or two existing ``.vts`` files."""
    from pathlib import Path

    if spec is None or spec == "identity":
        return
    parts = [q.strip() for q in spec.split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"{option} must be 'identity' or 'X.vts,Y.vts', got {spec!r}")
    for q in parts:
        if not Path(q).is_file():
            raise FileNotFoundError(f"{option}: no such ground-truth file: {q}")


def check_pair_inputs(args) -> None:
    """The two mesh files and the ``--gt``/``--sym-gt`` specs, before any expensive stage."""
    import warnings
    from pathlib import Path

    for f in (args.x, args.y):
        if not Path(f).is_file():
            raise FileNotFoundError(f"no such mesh file: {f}")
    check_gt_spec(args.gt, "--gt")
    check_gt_spec(args.sym_gt, "--sym-gt")
    sym = args.sym_gt
    if sym and all(q.strip().endswith(".sym.vts") for q in sym.split(",")):
        # X.sym.vts[k] and Y.sym.vts[k] are both the mirror of template point k: that pair is
        # the direct map again. The mirrored map is X.vts <-> Y.sym.vts.
        warnings.warn("--sym-gt with two .sym.vts files describes the direct map; the "
                      "mirrored ground truth is X.vts,Y.sym.vts", stacklevel=1)


def run_partial(args) -> int:
    """``--partial``: :func:`qapcorr.match_partial`, its JSON or summary, its dense map and
    covered region with ``--dense``."""
    from pathlib import Path

    import numpy as np

    from ..correspondence.dense import check_dense_dir, write_dense
    from ..correspondence.partial import N_Y, match_partial

    if args.gt or args.sym_gt:
        raise ValueError("--partial takes no --gt/--sym-gt (score a partial map with "
                         "benchmarks/partial.py)")
    d = _defaults()
    n_y = N_Y if args.n_y == d["n_y"] else args.n_y
    limit = {} if args.time_limit == d["time_limit"] else {"time_limit": args.time_limit}
    if args.dense_dir:
        check_dense_dir(args.dense_dir)
    r = match_partial(args.x, args.y, n_x=args.n_x, n_y=n_y, seed=args.seed,
                      cache=args.cache, **limit)
    written = []
    if args.dense_dir:
        folder = Path(args.dense_dir)
        written.append(write_dense(folder / "partial.vts", r.dense))
        # the covered region as the 1-based ids of Y's covered vertices (a .vts list)
        written.append(write_dense(folder / "covered.vts", np.flatnonzero(r.mask)))
    if args.plot:
        from ..viz.plotting import save_partial_figure

        save_partial_figure(r, args.plot)
    if args.json:
        print(json.dumps(_finite(r.to_dict())))
        return 0
    h = r.hypotheses[r.kept]
    print(f"partial: {r.part.name} (area {r.area_ratio:.2f} of {r.full.name}), "
          f"{len(r.pairs)} samples; kept hypothesis {r.kept} ({h.source}, distortion "
          f"{h.distortion:.3f}) of {len(r.hypotheses)}, orientation "
          f"{r.orientation:+.2f} ({'mirrored' if r.mirrored else 'direct'}); covers "
          f"{int(r.mask.sum())} of {r.full.n_original} vertices; {r.timings['total']:.1f} s")
    if args.plot:
        print(f"figure: {args.plot}")
    if written:
        print(f"dense map: {', '.join(str(w) for w in written)}")
    return 0


def run(args) -> int:
    check_pair_inputs(args)
    if getattr(args, "partial", False):
        return run_partial(args)
    return run_and_report(args.x, args.y, args, args.gt, args.sym_gt)
