"""``qapcorr sweep CONFIG.toml --out DIR``: run a grid of solver experiments (resumable)."""

from __future__ import annotations

import sys
from collections import Counter

NAME = "sweep"
EXIT_INTERRUPTED = 130  # as the CLI's own Ctrl-C exit
HELP = "run a sweep (instances x presets x lambda x constraints x variants) into a folder"


def add_arguments(p) -> None:
    p.add_argument("config", help="sweep config (.toml; format in qapcorr.studies.experiments)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: runs.jsonl (resumable log), results.csv/.json/.parquet; "
                        "rerunning with the same folder does only the unfinished runs")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="parallel runs on this machine (default 1; -1 = all cores)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run on a dask.distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from ..studies.experiments import LOG_NAME, load_config, run_sweep

    if args.jobs is not None and args.dask is not None:
        raise ValueError("give --jobs or --dask, not both (a dask cluster sets its own "
                         "parallelism)")
    config = load_config(args.config)  # every config mistake surfaces here, before --out
    counter = {"new": 0}

    def count(_row) -> None:
        counter["new"] += 1

    try:
        rows = run_sweep(config, args.out, n_jobs=args.jobs, dask_address=args.dask,
                         progress=not args.no_progress, on_row=count)
    except KeyboardInterrupt:
        print(f"qapcorr: sweep interrupted after {counter['new']} new run(s), logged in "
              f"{args.out}/{LOG_NAME}; run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    statuses = Counter(r["status"] for r in rows)
    reused = len(rows) - counter["new"]
    print(f"{len(rows)} runs ({counter['new']} new, {reused} reused from {LOG_NAME}): "
          + ", ".join(f"{n} {s}" for s, n in statuses.most_common()))
    print(f"results in {args.out}/ (results.csv, results.json"
          + (", results.parquet" if _wrote_parquet(args.out) else "") + ")")
    if statuses.get("error"):
        print(f"qapcorr: warning: {statuses['error']} run(s) failed; see the message column",
              file=sys.stderr)
    return 0


def _wrote_parquet(out: str) -> bool:
    from pathlib import Path

    return (Path(out) / "results.parquet").exists()
