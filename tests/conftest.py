"""Shared fixtures: the parallel executors of the equality tests (one per session), and the
cache folder of the session.

The cache on disk (:mod:`stlc.cache`) is on by default in ``stlc check`` and ``stlc.check``.  A
test run must never read or write the user's own cache, so the session points
``STLC_CACHE_DIR`` at a fresh temporary folder before anything is imported (subprocesses inherit
it) and deletes it at the end.  Tests whose point is to compute something twice (serial against
parallel, run against run) pass ``cache=False`` / ``--no-cache``.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import tempfile

import pytest

SESSION_CACHE = tempfile.mkdtemp(prefix="stlc-test-cache-")
os.environ["STLC_CACHE_DIR"] = SESSION_CACHE
atexit.register(shutil.rmtree, SESSION_CACHE, ignore_errors=True)

from stlc.parallel import get_executor

HAVE_DASK = importlib.util.find_spec("distributed") is not None


@pytest.fixture(scope="session")
def pool():
    """A 2-process pool (forkserver), started once per session: start-up is the slow part."""
    with get_executor(workers=2) as ex:
        yield ex


@pytest.fixture(scope="session")
def dask_local():
    """A Dask LocalCluster of 2 thread workers (processes=False), once per session."""
    if not HAVE_DASK:
        pytest.skip("distributed is not installed (pip install 'stlc[dask]')")
    with get_executor(workers=2, scheduler="local", processes=False) as ex:
        yield ex
