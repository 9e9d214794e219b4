"""Settings for every test run from the repository: the suite (tests/), the notebooks and the
docstring examples of the package (``--doctest-modules`` on src/qapcorr, pyproject.toml)."""

from __future__ import annotations

import os
import shutil
import tempfile

_OWN_CACHE: str | None = None


def pytest_configure(config):
    # The suite must not fill the user's shape cache (qapcorr.shapes.cache): every test, and
    # every subprocess and notebook kernel it starts, uses one throw-away folder -- unless the
    # caller chose a folder by setting QAPCORR_CACHE_DIR.
    global _OWN_CACHE
    if not os.environ.get("QAPCORR_CACHE_DIR"):
        _OWN_CACHE = tempfile.mkdtemp(prefix="qapcorr-test-cache-")
        os.environ["QAPCORR_CACHE_DIR"] = _OWN_CACHE


def pytest_unconfigure(config):
    if _OWN_CACHE is not None:
        os.environ.pop("QAPCORR_CACHE_DIR", None)
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)
