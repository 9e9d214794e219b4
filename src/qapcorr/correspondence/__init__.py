"""The pair stages of the pipeline, after each shape is prepared (:mod:`qapcorr.shapes`).

==================  ==============================================================
module              stage
==================  ==============================================================
``config``          :class:`MatchConfig`: every setting, its default and validation
``signs``           sign sequences of the eigenfunctions (Sec. 5.3)
``orientation``     which sequence is the direct map and which the mirrored one
``sequences``       stage 4: the sequences that get an IQP, ordered and labelled
``pair``            :class:`PairProblems`: D_X, D_Y, features -> every IQP of the pair
``refine``          stage 6: vertex-level refinement of a sampled map
``results``         :class:`Alignment`, :class:`MatchResult`
``evaluation``      ground truth and geodesic errors (Eq. 30)
``pipeline``        :func:`match_shapes`: the stages in order
``partial``         :func:`match_partial`: a part (cut, holes) into its full shape
==================  ==============================================================

Names are imported on first use, so ``from qapcorr.correspondence.config import MatchConfig``
(the CLI's parser) does not load the mesh stack.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "MatchConfig": ".config",
    "PairProblems": ".pair",
    "Alignment": ".results",
    "MatchResult": ".results",
    "match_shapes": ".pipeline",
    "match_partial": ".partial",
    "PartialMatch": ".partial",
    "SignChoice": ".sequences",
    "choose_sequences": ".sequences",
    "SignEstimate": ".signs",
    "estimate_sign_sequences": ".signs",
    "GroundTruth": ".evaluation",
    "evaluate_match": ".evaluation",
    "refine_matches": ".refine",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
