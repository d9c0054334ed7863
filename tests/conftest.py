"""Shared fixtures: the parallel executors of the equality tests (one per test module)."""

from __future__ import annotations

import importlib.util

import pytest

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
