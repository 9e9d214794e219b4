"""``qapcorr cache {info,clear,warm}``: the on-disk caches.

``info`` / ``clear``: the cache of the shape stages (scale, eigenpairs, FPS), in
``$QAPCORR_CACHE_DIR`` if set, else the user's cache folder
(:func:`qapcorr.shapes.cache.cache_dir`); ``--dir`` names another one. ``warm``: compile
``bnb``'s numba kernels into numba's own cache (:func:`qapcorr.solvers.warm_up`), so
that no solve's time limit pays for the compilation.
"""

from __future__ import annotations

import json

NAME = "cache"
HELP = ("show (info) or empty (clear) the cache of prepared shapes; compile bnb's numba "
        "kernels (warm)")


def add_arguments(p) -> None:
    # a positional with choices, not sub-subparsers: two verbs with the same options
    p.add_argument("action", choices=["info", "clear", "warm"],
                   help="info: folder, entries and size; clear: delete every entry; warm: "
                        "compile bnb's numba kernels (the 'fast' extra) once, ahead of solves")
    p.add_argument("--dir", default=None, metavar="FOLDER",
                   help="the cache folder (default: $QAPCORR_CACHE_DIR, else the user's cache "
                        "folder)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _size(n: int) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def run(args) -> int:
    from ..shapes.cache import cache_dir, cache_info, clear_cache

    if args.dir is not None and not args.dir.strip():
        raise ValueError("--dir: an empty folder name")
    if args.action == "warm":
        return _warm(args)
    folder = args.dir if args.dir is not None else cache_dir()
    if args.action == "clear":
        removed = clear_cache(folder)
        if args.json:
            print(json.dumps({"folder": str(folder), "removed": removed}))
        else:
            print(f"removed {removed} cache entr{'y' if removed == 1 else 'ies'} from {folder}")
        return 0
    info = cache_info(folder)
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"folder:  {info['folder']}")
    print(f"entries: {info['entries']}")
    print(f"size:    {_size(info['bytes'])}")
    return 0


def _warm(args) -> int:
    from ..solvers import warm_up

    if args.dir is not None:
        raise ValueError("--dir: 'warm' writes numba's own cache, not a folder of qapcorr's")
    try:
        seconds = warm_up()
    except ImportError as exc:  # numba not installed: one line, as for any unusable input
        import sys

        print(f"qapcorr: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"kernels": "numba", "seconds": round(seconds, 3)}))
    else:
        print(f"bnb's numba kernels ready in {seconds:.1f} s (compiled, or loaded from numba's "
              "cache)")
    return 0
