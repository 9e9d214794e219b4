"""The notebooks are committed with their outputs (tables and figures readable on GitHub).

Nothing is executed here -- nbmake runs the notebooks as tests (``--nbmake``). These checks read
the saved files: every code cell that ran has its outputs, each notebook shows at least one PNG
figure, none saved an error, and each file stays small. Re-execute and re-save them with
``python notebooks/run.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
MAX_BYTES = 2_000_000
FIX = "re-save it with `python notebooks/run.py`"


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


def _code_cells(path: Path) -> list[dict]:
    nb = json.loads(path.read_text(encoding="utf-8"))
    return [c for c in nb["cells"] if c["cell_type"] == "code" and "".join(c["source"]).strip()]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_saved_with_outputs(path: Path):
    size = path.stat().st_size
    assert size < MAX_BYTES, f"{path.name}: {size / 1e6:.2f} MB; shrink its figures"
    cells = _code_cells(path)
    not_run = [i for i, c in enumerate(cells) if c.get("execution_count") is None]
    assert not not_run, f"{path.name}: code cells {not_run} have no saved outputs; {FIX}"
    outputs = [o for c in cells for o in c.get("outputs", [])]
    errors = [f"{o.get('ename')}: {o.get('evalue')}" for o in outputs
              if o["output_type"] == "error"]
    assert not errors, f"{path.name} was saved with errors {errors}; {FIX}"
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert pngs, f"{path.name} shows no image/png figure; {FIX}"
