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


class _Completed:
    """What ``subprocess.run(..., capture_output=True, text=True)`` returns, for an in-process run."""

    def __init__(self, args: list[str], returncode: int, stdout: str, stderr: str) -> None:
        self.args, self.returncode, self.stdout, self.stderr = args, returncode, stdout, stderr


@pytest.fixture
def run_stlc(capsys, monkeypatch):
    """``stlc ARGS`` run in this process (``stlc.cli.main``, the entry point ``python -m stlc``
    calls), with its exit code and captured output: a subprocess costs a second of imports, and
    only tests whose point is the process itself (imports, signals, a terminal) need one.

    ``run_stlc(*args, cwd=None)`` returns an object with ``returncode``, ``stdout`` and ``stderr``.
    """
    from stlc.cli import main

    def run(*args, cwd=None) -> _Completed:
        argv = [str(a) for a in args]
        capsys.readouterr()                      # drop anything printed before
        with monkeypatch.context() as m:
            if cwd is not None:
                m.chdir(cwd)
            rc = main(argv)
        out, err = capsys.readouterr()
        return _Completed(argv, rc, out, err)

    return run
