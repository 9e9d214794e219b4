"""``qapcorr cache {info,clear}``: the on-disk cache of the shape stages (scale, eigenpairs, FPS).

The folder is ``$QAPCORR_CACHE_DIR`` if set, else the user's cache folder
(:func:`qapcorr.shapes.cache.cache_dir`); ``--dir`` names another one.
"""

from __future__ import annotations

import json

NAME = "cache"
HELP = "show (info) or empty (clear) the cache of prepared shapes"


def add_arguments(p) -> None:
    # a positional with choices, not sub-subparsers: two verbs with the same options
    p.add_argument("action", choices=["info", "clear"],
                   help="info: folder, entries and size; clear: delete every entry")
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
