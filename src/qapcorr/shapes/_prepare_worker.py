"""Child process of :func:`qapcorr.shapes.prepare.prepare_shapes`: one shape's stages 1--3.

Run as ``python -m qapcorr.shapes._prepare_worker IN OUT``: ``IN`` holds the pickled
``(mesh, options)`` for :func:`qapcorr.shapes.prepare.prepare_shape`, ``OUT`` receives the
pickled :class:`ShapeData` without its heat solver (a factorisation cannot be pickled; the
parent rebuilds it).

A ``python -m`` child instead of :mod:`multiprocessing`: the spawn and forkserver start methods
re-run the caller's ``__main__`` script, which breaks any script that calls
:func:`qapcorr.match_shapes` outside an ``if __name__ == "__main__"`` guard, and fork is unsafe
once BLAS threads exist.
"""

from __future__ import annotations

import dataclasses
import pickle
import sys


def main(argv: list[str]) -> int:
    src, dst = argv
    from qapcorr.shapes.prepare import prepare_shape

    with open(src, "rb") as fh:
        mesh, options = pickle.load(fh)
    shape = prepare_shape(mesh, **options)
    with open(dst, "wb") as fh:
        pickle.dump(dataclasses.replace(shape, heat=None), fh, protocol=pickle.HIGHEST_PROTOCOL)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
