"""Relaxations side by side: spectral, Frank--Wolfe, LP, local search, scipy, POT, pygmtools.

One run, three sections, Markdown tables on stdout (progress on stderr)::

    python benchmarks/relaxations.py              # the full run
    python benchmarks/relaxations.py --quick      # QAPLIB n <= 15, one shape seed, scale <= 100x200
    python benchmarks/relaxations.py --json out.json

1. **QAPLIB** (the 35 instances of ../shared/data/qaplib): % gap to ``optima.csv`` and time of
   every relaxation, alone and with local search (LS), and in the same run scipy's
   ``quadratic_assignment`` -- ``faq`` from the barycenter, ``faq`` best of 10 random starts
   (``P0="randomized"``, rng 0..9) and ``2opt`` (rng 0). ``lp`` only for n <= 12.
2. **Shape-like many-to-one L1 instances** (10x20, 20x40; λ = 0.3; normalised), against the
   exact optimum of ``milp``, with POT's (semi-relaxed) fused Gromov--Wasserstein and, when
   installed, pygmtools' ``sm`` / ``rrwm`` / ``ipfp``, all scored with qapcorr's objective.
3. **Scale**: ``frank-wolfe`` on 50x100, 100x200, 200x400 L1 instances, each in a fresh process:
   wall time, peak traced allocations (tracemalloc) and peak RSS.

The shape-like instances (:func:`shape_instance`): Y is ``n_y`` points drawn from a mixture of
four anisotropic 3-D Gaussians with random centres (an irregular cloud with no symmetry); X is
a random subsample of ``n_x`` of them moved by the smooth nonrigid field
``0.05 sin(2 (y, z, x))`` plus 1 % jitter. D_X, D_Y are Euclidean distances; the descriptor of a
point is the 10, 26, 42, 58, 74, 90 % quantiles of its distances to the rest of its own cloud
(intrinsic, so indifferent to the rigid placement), with 5 % Gaussian noise on X's; b is the
descriptor distance. The planted subsample is reported as "truth" (it need not be optimal).

Timing: BLAS is pinned to one thread (``OPENBLAS_NUM_THREADS=1``, set before numpy loads)
because every product here is small and OpenBLAS's thread pool on a shared 2-core machine made
LAPACK calls up to 50x slower; scipy and POT run under the same setting.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import SHARED, header, markdown_table, run_isolated  # noqa: E402

import qapcorr  # noqa: E402
from qapcorr import QAPProblem  # noqa: E402
from qapcorr.solvers.starts import random_start  # noqa: E402

QAPLIB = SHARED / "qaplib"
LAM = 0.3

#: (label, solver, options) of the qapcorr methods on QAPLIB; ``n<=12`` only for lp
QAPLIB_METHODS = [
    ("spectral", "spectral", {"local_search": False}),
    ("spectral+LS", "spectral", {}),
    ("FW", "frank-wolfe", {"local_search": False}),
    ("FW×10", "frank-wolfe", {"restarts": 9, "local_search": False}),
    ("FW+LS", "frank-wolfe", {}),
    ("FW×10+LS", "frank-wolfe", {"restarts": 9}),
    ("FW×300+LS", "frank-wolfe", {"restarts": 299, "maxiter": 10}),
    ("LS×300", "local-search", {"restarts": 299}),
    ("lp+LS", "lp", {}),
]
SCIPY_METHODS = ["scipy faq", "scipy faq×10", "scipy 2opt"]

#: the methods of the shape section (label, solver, options)
SHAPE_METHODS = [
    ("lp", "lp", {"local_search": False}),
    ("lp+LS", "lp", {}),
    ("spectral", "spectral", {"local_search": False}),
    ("spectral+LS", "spectral", {}),
    ("FW", "frank-wolfe", {"local_search": False}),
    ("FW+LS", "frank-wolfe", {}),
    ("FW×10+LS", "frank-wolfe", {"restarts": 9}),
    ("LS (cheap start)", "local-search", {}),
]


# --------------------------------------------------------------------------- instances
def _dist(Z: np.ndarray) -> np.ndarray:
    return np.sqrt(((Z[:, None, :] - Z[None, :, :]) ** 2).sum(axis=-1))


def shape_instance(n_x: int, n_y: int, seed: int, lam: float = LAM,
                   constraints: str = "many-to-one") -> tuple[QAPProblem, np.ndarray]:
    """A shape-like L1 metric-distortion instance and its planted assignment (module doc)."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=1.5, size=(4, 3))
    spread = rng.uniform(0.3, 0.8, size=(4, 3))
    part = rng.integers(0, 4, n_y)
    Y = centres[part] + spread[part] * rng.normal(size=(n_y, 3))
    truth = np.sort(rng.choice(n_y, n_x, replace=False))
    X = Y[truth] + 0.05 * np.sin(2.0 * Y[truth][:, [1, 2, 0]]) + 0.01 * rng.normal(size=(n_x, 3))
    DX, DY = _dist(X), _dist(Y)
    qs = np.linspace(0.1, 0.9, 6)
    fy, fx = np.quantile(DY, qs, axis=1).T, np.quantile(DX, qs, axis=1).T
    fx = fx + 0.05 * fx.std(axis=0) * rng.normal(size=fx.shape)
    b = np.sqrt(((fx[:, None, :] - fy[None, :, :]) ** 2).sum(axis=-1))
    p = QAPProblem.from_metric(DX, DY, b, lam=lam, loss="l1", constraints=constraints,
                               normalize=True, name=f"shape-{n_x}x{n_y}-s{seed}")
    return p, truth


def qaplib_rows(quick: bool) -> list[dict]:
    with open(QAPLIB / "optima.csv", newline="") as fh:
        rows = [dict(r, n=int(r["n"]), optimum=float(r["optimum"])) for r in csv.DictReader(fh)]
    return [r for r in rows if r["n"] <= 15] if quick else rows


# --------------------------------------------------------------------------- section 1
def _gap(value: float, ref: float) -> float:
    return 100.0 * (value - ref) / abs(ref)


def scipy_value(label: str, A: np.ndarray, B: np.ndarray) -> float:
    """The objective scipy's ``quadratic_assignment`` reaches for one of SCIPY_METHODS."""
    from scipy.optimize import quadratic_assignment

    if label == "scipy faq":
        return quadratic_assignment(A, B, method="faq").fun
    if label == "scipy faq×10":
        return min(quadratic_assignment(A, B, method="faq", options={
            "P0": "randomized", "rng": np.random.default_rng(k)}).fun for k in range(10))
    return quadratic_assignment(A, B, method="2opt",
                                options={"rng": np.random.default_rng(0)}).fun


def run_qaplib(quick: bool) -> tuple[list[dict], dict]:
    from scipy.optimize import quadratic_assignment

    rows, raw = [], {}
    for inst in qaplib_rows(quick):
        name, n, opt = inst["name"], inst["n"], inst["optimum"]
        p = qapcorr.read_qaplib(QAPLIB / f"{name}.dat")
        A, B = p.pairwise.A, p.pairwise.B
        res: dict[str, tuple[float, float] | None] = {}
        extra = {}
        for label, solver, opts in QAPLIB_METHODS:
            if solver == "lp" and n > 12:
                res[label] = None
                continue
            c = time.process_time()
            r = qapcorr.solve(p, solver, seed=0, **opts)
            res[label] = (r.objective, r.time_s, time.process_time() - c)
            if solver == "lp":
                extra["lp bound gap %"] = _gap(opt, r.bound) if r.bound is not None else None
        for label in SCIPY_METHODS:
            t, c = time.perf_counter(), time.process_time()
            value = scipy_value(label, A, B)
            res[label] = (value, time.perf_counter() - t, time.process_time() - c)
        # the same 10 random doubly-stochastic starts given to both FAQ and FW+LS
        same = []
        for k in range(10):
            P0 = random_start(p, np.random.default_rng(1000 + k))
            theirs = quadratic_assignment(A, B, method="faq", options={"P0": P0}).fun
            raw_fw = qapcorr.solve(p, "frank-wolfe", P0=P0, local_search=False).objective
            ours = qapcorr.solve(p, "frank-wolfe", P0=P0).objective
            same.append((raw_fw, ours, theirs))
        extra["same_start_pairs"] = same
        raw[name] = {k: (None if v is None else {"objective": v[0], "time_s": v[1],
                                                 "cpu_s": v[2]})
                     for k, v in res.items()} | {"optimum": opt, **extra}
        row = {"instance": name, "n": n}
        for k, v in res.items():
            row[k] = "—" if v is None else f"{_gap(v[0], opt):.2f} ({v[1]:.2f})"
        lb = extra.get("lp bound gap %")
        row["lp bound gap %"] = "—" if lb is None else f"{lb:.2f}"
        rows.append(row)
        print(f"  qaplib {name:<8} done", file=sys.stderr, flush=True)
    return rows, raw


def qaplib_summary(raw: dict) -> list[dict]:
    labels = [m[0] for m in QAPLIB_METHODS] + SCIPY_METHODS
    out = []
    for label in labels:
        gaps, times, cpus = [], [], []
        for d in raw.values():
            if d[label] is not None:
                gaps.append(_gap(d[label]["objective"], d["optimum"]))
                times.append(d[label]["time_s"])
                cpus.append(d[label]["cpu_s"])
        if not gaps:
            continue
        g = np.array(gaps)
        out.append({"method": label, "instances": len(g), "median gap %": float(np.median(g)),
                    "mean gap %": float(g.mean()), "max gap %": float(g.max()),
                    "optimum found": int((g <= 1e-9).sum()),
                    "median wall s": float(np.median(times)), "max wall s": float(max(times)),
                    "median CPU s": float(np.median(cpus)), "max CPU s": float(max(cpus))})
    return out


def faq_comparison(raw: dict) -> list[dict]:
    """How often a qapcorr method is worse than scipy FAQ, per instance or per shared start."""
    pairs = [("FW", "scipy faq", "barycenter (same)"), ("FW+LS", "scipy faq", "barycenter (same)"),
             ("FW×10+LS", "scipy faq×10", "own random starts"),
             ("FW×300+LS", "scipy faq×10", "own random starts")]
    out = []
    for ours, theirs, starts in pairs:
        worse = [k for k, d in raw.items() if d[ours]["objective"] > d[theirs]["objective"]]
        better = sum(d[ours]["objective"] < d[theirs]["objective"] for d in raw.values())
        out.append({"qapcorr": ours, "scipy": theirs, "starts": starts, "runs": len(raw),
                    "better": better, "equal": len(raw) - better - len(worse),
                    "worse": len(worse), "worse on": ", ".join(worse) or "—"})
    for label, idx in (("FW", 0), ("FW+LS", 1)):
        pairs = [(name, trip[idx], trip[2]) for name, d in raw.items()
                 for trip in d["same_start_pairs"]]
        worse = sorted({name for name, o, t in pairs if o > t})
        n_worse = sum(o > t for _, o, t in pairs)
        better = sum(o < t for _, o, t in pairs)
        out.append({"qapcorr": label, "scipy": "scipy faq", "starts": "10 random P0 (same)",
                    "runs": len(pairs), "better": better,
                    "equal": len(pairs) - better - n_worse, "worse": n_worse,
                    "worse on": ", ".join(worse) or "—"})
    return out


# --------------------------------------------------------------------------- section 2
def _pot(p: QAPProblem, semirelaxed: bool) -> tuple[np.ndarray, float]:
    """POT's (semi-relaxed) FGW with the square loss, its coupling rounded row by row.

    ``M = b``; ``C1, C2 = scale * D`` so that ``|C1 - C2|`` is the problem's normalised C; with a
    coupling ``T = P / n_x`` the FGW objective is ``(1-α)/n_x <b, P> + α/n_x² <P, Q₂ P>``, so
    ``α = λ n_x / (1 + λ n_x)`` weighs the two terms as λ does (for the square loss Q₂).
    """
    import ot

    n_x, n_y = p.shape
    pw = p.pairwise
    alpha = p.lam * n_x / (1.0 + p.lam * n_x)
    C1, C2 = pw.scale * pw.DX, pw.scale * pw.DY
    px = np.full(n_x, 1.0 / n_x)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if semirelaxed:
            T = ot.gromov.semirelaxed_fused_gromov_wasserstein(
                p.b, C1, C2, p=px, loss_fun="square_loss", alpha=alpha)
        else:
            T = ot.gromov.fused_gromov_wasserstein(
                p.b, C1, C2, p=px, q=np.full(n_y, 1.0 / n_y), loss_fun="square_loss",
                alpha=alpha)
    return np.argmax(T, axis=1), time.perf_counter() - t


def pygm_affinity(p: QAPProblem) -> np.ndarray:
    """pygmtools' K (maximised, column-major) from the problem: spectral's transform.

    ``K = λ (c_max - (Q + Qᵀ)/2) + diag(b_max - b)``, zero for the pairs that no assignment
    uses (``i == m, j != n``), as pygmtools' own affinities are; then reindexed from qapcorr's
    row-major ``i n_y + j`` to pygmtools' ``j n_x + i``.
    """
    n_x, n_y = p.shape
    N = n_x * n_y
    Q = p.dense_q()
    K = p.lam * (p.pairwise.max_abs() - 0.5 * (Q + Q.T))
    K[np.diag_indices(N)] += (p.b.max() - p.b).ravel()
    ii = np.repeat(np.arange(n_x), n_y)
    jj = np.tile(np.arange(n_y), n_x)
    K[(ii[:, None] == ii[None, :]) & (jj[:, None] != jj[None, :])] = 0.0
    c = np.arange(N)
    order = (c % n_x) * n_y + c // n_x  # column-major position c -> row-major index
    return K[np.ix_(order, order)]


def _pygm(p: QAPProblem, method: str) -> tuple[np.ndarray, float]:
    import pygmtools as pygm

    n_x, n_y = p.shape
    K = pygm_affinity(p)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # rrwm/ipfp divide 0/0 on ties
        X = getattr(pygm, method)(K, n_x, n_y, backend="numpy")
    return np.argmax(np.asarray(X), axis=1), time.perf_counter() - t


def pygmtools_status() -> str | None:
    """None when pygmtools imports with its numpy backend, else the reason it does not."""
    try:
        import pygmtools  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means "not available"
        return f"pygmtools not available ({type(exc).__name__}: {exc})"
    return None


def run_shapes(quick: bool) -> tuple[list[dict], dict, str | None]:
    sizes = [(10, 20), (20, 40)]
    seeds = [0] if quick else [0, 1, 2]
    pygm_missing = pygmtools_status()
    table: dict[str, dict] = {}
    raw: dict[str, dict] = {}
    names = []
    for n_x, n_y in sizes:
        for seed in seeds:
            p, truth = shape_instance(n_x, n_y, seed)
            names.append(p.name)
            exact = qapcorr.solve(p, "milp", time_limit=300)
            ref = exact.objective if exact.status == "optimal" else exact.bound
            ref_kind = "optimum" if exact.status == "optimal" else "bound"
            cells = {"milp (exact)": (exact.objective, exact.time_s)}
            cells["planted truth"] = (p.objective(truth), None)
            for label, solver, opts in SHAPE_METHODS:
                r = qapcorr.solve(p, solver, seed=0, **opts)
                cells[label] = (r.objective, r.time_s)
                if solver == "lp" and not opts:
                    cells["lp bound"] = (r.bound, None)
            for label, semi in (("POT srFGW", True), ("POT FGW", False)):
                a, dt = _pot(p, semi)
                cells[label] = (p.objective(a), dt)
            if pygm_missing is None:
                for method in ("sm", "rrwm", "ipfp"):
                    a, dt = _pygm(p, method)
                    cells[f"pygm {method}"] = (p.objective(a), dt)
            raw[p.name] = {"reference": ref, "reference_kind": ref_kind,
                           **{k: {"objective": v[0], "time_s": v[1]} for k, v in cells.items()}}
            for k, (v, dt) in cells.items():
                cell = "—" if v is None else f"{_gap(v, ref) + 0.0:.2f}"
                if dt is not None:
                    cell += f" ({dt:.2f})"
                table.setdefault(k, {"method": k})[p.name] = cell
            print(f"  shape {p.name} done (milp {exact.status})", file=sys.stderr, flush=True)
    rows = list(table.values())
    for row in rows:
        if row["method"] == "lp bound":
            continue  # a bound, not an assignment: its gap is <= 0 by construction
        gaps = [_gap(raw[n][row["method"]]["objective"], raw[n]["reference"]) for n in names
                if raw[n].get(row["method"], {}).get("objective") is not None]
        row["mean gap %"] = float(np.mean(gaps)) if gaps else None
        row["optimum found"] = f"{sum(g <= 1e-7 for g in gaps)}/{len(gaps)}"
    return rows, raw, pygm_missing


# --------------------------------------------------------------------------- section 3
def scale_run(n_x: int, n_y: int, start: str) -> dict:
    """One frank-wolfe run on a fresh shape instance (runs in a child process)."""
    import tracemalloc

    p, truth = shape_instance(n_x, n_y, seed=0)
    tracemalloc.start()
    r = qapcorr.solve(p, "frank-wolfe", seed=0, P0=start)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # VmHWM, not ru_maxrss: a spawned child's ru_maxrss starts at its parent's peak (Linux
    # keeps it across fork + exec), VmHWM belongs to the child's own address space.
    with open("/proc/self/status") as fh:
        hwm = next((int(line.split()[1]) / 1024 for line in fh if line.startswith("VmHWM")),
                   None)
    return {"objective": r.objective, "truth objective": p.objective(truth),
            "matches truth %": 100.0 * float(np.mean(r.assignment == truth)),
            "solve_s": r.time_s, "fw iterations": r.extra["iterations"],
            "LS moves": r.extra["local_search_moves"], "traced peak MiB": peak / 2**20,
            "peak RSS MiB": hwm, "dense Q GiB": p.pairwise.dense_nbytes() / 2**30}


def run_scale(quick: bool) -> list[dict]:
    sizes = [(50, 100), (100, 200)] if quick else [(50, 100), (100, 200), (200, 400)]
    rows = []
    for n_x, n_y in sizes:
        for start in ("linear", "barycenter"):
            out, wall, _ = run_isolated(scale_run, n_x, n_y, start, timeout=1800)
            rows.append({"size": f"{n_x}x{n_y}", "P0": start, **out,
                         "wall s (instance + solve)": wall})
            print(f"  scale {n_x}x{n_y} {start} done", file=sys.stderr, flush=True)
    return rows


# --------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="QAPLIB n <= 15, one shape seed per size, scale up to 100x200")
    ap.add_argument("--json", default=None, help="also write all figures to this file")
    args = ap.parse_args(argv)
    print(header("Relaxations: spectral, Frank-Wolfe, LP, local search vs scipy, POT, "
                 "pygmtools"))
    print("BLAS threads: " + os.environ.get("OPENBLAS_NUM_THREADS", "?") + "\n")
    report: dict = {"command": " ".join(sys.argv)}

    if QAPLIB.exists():
        rows, raw = run_qaplib(args.quick)
        print("## QAPLIB: % gap to optima.csv (time s)\n")
        print("FW = frank-wolfe (barycenter start = FAQ's, up to 200 iterations, best rounding "
              "along the path), ×k = k starts (barycenter + random), +LS = local search (2-opt) "
              "on each start, FW×300 uses 10 iterations per start, LS×300 = local search from "
              "300 random permutations; lp (RLT-1 LP, HiGHS ipm) only for n <= 12.\n")
        cols = ["instance", "n"] + [m[0] for m in QAPLIB_METHODS] + SCIPY_METHODS
        cols.append("lp bound gap %")
        print(markdown_table(rows, cols) + "\n")
        summary = qapcorr_summary = qaplib_summary(raw)
        print("### QAPLIB summary\n")
        print(markdown_table(summary, list(summary[0])) + "\n")
        cmp_rows = faq_comparison(raw)
        print("### Against scipy FAQ (objective per instance)\n")
        print(markdown_table(cmp_rows, list(cmp_rows[0])) + "\n")
        report["qaplib"] = {"instances": raw, "summary": qapcorr_summary, "vs_faq": cmp_rows}
    else:
        print(f"## QAPLIB: skipped, no data at {QAPLIB}\n")

    rows, raw, pygm_missing = run_shapes(args.quick)
    print(f"## Shape-like many-to-one L1 instances (λ = {LAM}): % gap to the milp optimum "
          "(time s)\n")
    print("lp bound row: gap of the LP bound below the optimum (negative = below). POT: "
          "square-loss FGW, coupling rounded by row argmax. pygm: pygmtools "
          "(numpy backend) on spectral's affinity, rounded by row argmax. All scored with "
          "qapcorr's objective.\n")
    if pygm_missing:
        print(f"pygmtools: {pygm_missing}\n")
    cols = ["method"] + list(raw) + ["mean gap %", "optimum found"]
    print(markdown_table(rows, cols) + "\n")
    report["shapes"] = raw

    rows = run_scale(args.quick)
    print("## Scale: frank-wolfe (1 start + LS) on many-to-one L1 shape instances\n")
    print("P0 = linear (default: entropic minimiser of the descriptor term) or barycenter "
          "(FAQ's start); each row a fresh process; peak RSS = the child's VmHWM.\n")
    print(markdown_table(rows, list(rows[0])) + "\n")
    report["scale"] = rows

    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
