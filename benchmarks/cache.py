"""The stage cache: a second ``qapcorr match`` on the same pair against the first.

Both runs are fresh ``qapcorr match X Y --json`` processes with one empty cache folder of their
own (``QAPCORR_CACHE_DIR``): run 1 computes stages 1--3 and stores them, run 2 reads them. The
wall time of each (process start to exit) and their ratio are printed, and the two JSON outputs
are compared with every timing removed (``timings`` and the solvers' ``time_s``).

Run: ``cd benchmarks && python cache.py [--pair cat0 cat1] [--time-limit 120]`` (needs the shared
TOSCA meshes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "tosca"


def _strip_times(obj):
    if isinstance(obj, dict):
        return {k: _strip_times(v) for k, v in obj.items()
                if k not in ("timings", "time_s") and not k.endswith("_s")}
    if isinstance(obj, list):
        return [_strip_times(v) for v in obj]
    return obj


def _run(x: Path, y: Path, env: dict, extra: list[str]) -> tuple[float, dict]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "qapcorr", "match", str(x), str(y), "--json",
                        *extra], capture_output=True, text=True, env=env, check=True)
    return time.perf_counter() - t0, json.loads(p.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pair", nargs=2, default=["cat0", "cat1"])
    ap.add_argument("--time-limit", type=float, default=None)
    args = ap.parse_args()
    x, y = (SHARED / f"{n}.off" for n in args.pair)
    if not x.is_file():
        print(f"shared meshes not found under {SHARED}", file=sys.stderr)
        return 2
    extra = [] if args.time_limit is None else ["--time-limit", str(args.time_limit)]
    with tempfile.TemporaryDirectory(prefix="qapcorr-cache-bench-") as folder:
        env = dict(os.environ, QAPCORR_CACHE_DIR=folder)
        t1, out1 = _run(x, y, env, extra)
        t2, out2 = _run(x, y, env, extra)
    same = _strip_times(out1) == _strip_times(out2)
    print(f"qapcorr match {x.stem} {y.stem} --json{' ' + ' '.join(extra) if extra else ''}")
    print("| run | cache | wall (s) | prepare (s) | total (s) |")
    print("|---|---|---:|---:|---:|")
    for i, (t, o, c) in enumerate(((t1, out1, "miss"), (t2, out2, "hit")), 1):
        print(f"| {i} | {c} | {t:.1f} | {o['timings']['prepare']:.1f} | "
              f"{o['timings']['total']:.1f} |")
    print(f"ratio second/first (wall): {t2 / t1:.2f}; same JSON apart from timings: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
