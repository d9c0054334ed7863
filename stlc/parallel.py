"""The one execution seam: map a pure function over chunks, serially, in processes, or on Dask.

Every parallel stage of stlc (grid cells for δ⁰ and L_f, initial states for Δ_d, Monte Carlo
trials, falsifier candidates) is a map of a *pure, picklable, module-level* function over
chunks followed by a reduction that the caller does **in chunk order**::

    with get_executor(workers=2) as ex:                  # or scheduler="local" / "tcp://h:p"
        parts = map_chunks(work, payloads, ex)           # parts[i] = work(i, payloads[i])
    best = reduce_min(parts)                             # exact, smallest index wins ties

Three executors share one interface (``map(fn, *iterables)`` in order, ``submit``,
``shutdown``, context manager), that of :class:`concurrent.futures.Executor`:

* ``get_executor()``: :class:`SerialExecutor`, in this process (the default; no start-up cost).
* ``get_executor(workers=N)``, N > 1: a :class:`concurrent.futures.ProcessPoolExecutor` with
  N processes started by **forkserver** (POSIX) or **spawn**, never ``fork``: forking a process
  that already runs threads (BLAS pools, a Dask event loop, a progress thread) can copy a lock
  in its held state and deadlock the child.  Workers import the function's module afresh, so
  the function must be importable by name (module level) and its arguments picklable.
* ``get_executor(scheduler="tcp://host:port")``: an existing Dask cluster, through
  ``distributed.Client(address).get_executor(pure=False)``; ``scheduler="local"``: a
  ``distributed.LocalCluster`` of ``workers`` single-threaded workers (at least 2) started for
  the run and closed on shutdown.  ``distributed`` is an optional extra
  (``pip install "stlc[dask]"``), imported only here and only when asked for.

**Determinism.**  A chunk's result may depend only on ``(chunk_index, payload)``: randomness is
seeded from the chunk index (:func:`chunk_rng`) or, better, from global item indices (trial i
draws from ``(seed, i)``), never from the worker's identity, its pid or the time.  Since every
executor returns the parts in chunk order and the reduction is exact (min with the smallest
index winning ties, integer counts, max), results are bit-for-bit identical whatever the
executor and the number of workers.

**Memory.**  The chunk size bounds what a worker holds at once; :func:`map_chunks` keeps at most
``max_in_flight`` chunks submitted, so payloads and results of the whole run are never all
resident.  :func:`estimate_and_check` refuses, before any work starts, a job whose estimated
per-worker memory (or wall time) exceeds a budget, and says what the estimate was.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import re
import threading
from collections import OrderedDict, deque
from typing import Any, Callable, Iterable, Sequence

from .errors import UsageError

__all__ = [
    "DEFAULT_MEMORY_BUDGET",
    "SerialExecutor",
    "Executor",
    "get_executor",
    "map_chunks",
    "reduce_min",
    "chunk_rng",
    "estimate_and_check",
    "parse_bytes",
    "memory_budget",
    "is_serial",
    "WorkerCache",
]

DEFAULT_MEMORY_BUDGET = 2 * 2**30  # bytes per worker; override with STLC_MEMORY_BUDGET="4GiB"
_DASK_HINT = 'install the optional extra: pip install "stlc[dask]" (it provides `distributed`)'


class SerialExecutor(cf.Executor):
    """Runs every call at once in this process; ``map`` is the builtin ``map`` (lazy, ordered)."""

    kind = "serial"
    workers = 1

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - delivered through the future, like a pool
            fut.set_exception(exc)
        return fut

    def map(self, fn, *iterables, timeout=None, chunksize=1):
        return map(fn, *iterables)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"kind": "serial", "workers": 1}


class Executor(cf.Executor):
    """A process pool or a Dask client behind the :class:`concurrent.futures.Executor` interface.

    ``kind`` is ``"process"`` or ``"dask"``; ``workers`` the number of workers (for a remote
    Dask cluster, those connected at start).  ``shutdown`` closes what this object started (the
    pool; the Dask client and, for ``scheduler="local"``, the cluster), never a remote cluster.
    """

    def __init__(self, inner: cf.Executor, kind: str, workers: int, *,
                 closers: Sequence[Callable[[], Any]] = (), address: str | None = None) -> None:
        self._inner = inner
        self.kind = kind
        self.workers = workers
        self.address = address
        self._closers = list(closers)
        self._closed = False

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        return self._inner.submit(fn, *args, **kwargs)

    def map(self, fn, *iterables, timeout=None, chunksize=1):
        if self.kind == "process":
            return self._inner.map(fn, *iterables, timeout=timeout, chunksize=chunksize)
        return self._inner.map(fn, *iterables, timeout=timeout)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self.kind == "process":
                self._inner.shutdown(wait=wait, cancel_futures=cancel_futures)
            else:
                self._inner.shutdown(wait=wait)
        finally:
            for close in self._closers:
                try:
                    close()
                except Exception:  # noqa: BLE001 - best effort: the work is already done
                    pass

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "workers": self.workers}
        if self.address:
            d["scheduler"] = self.address
        return d


class WorkerCache:
    """A small thread-safe LRU of what a worker rebuilds from a shipped recipe (compiled
    kernels, barrier lists, simulation contexts), keyed by the sha256 of the shipped bytes.

    Kernels are code made at run time and cannot be pickled, so workers rebuild them once per
    process and keep the last ``size`` of them.  Dask workers with ``processes=False`` are threads
    of one process, hence the lock.
    """

    def __init__(self, size: int = 4) -> None:
        self._items: OrderedDict[bytes, Any] = OrderedDict()
        self._lock = threading.RLock()
        self.size = size

    def get(self, key: bytes, build: Callable[[], Any]) -> Any:
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit
            value = build()
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)
            return value


def blas_threads(limit: int = 1):
    """A context in which BLAS uses at most ``limit`` threads (threadpoolctl's
    ``threadpool_limits``; a no-op context when threadpoolctl is not importable).

    For the small products of one certification (the linearised tube's (N+1)×(N+1)×n ones):
    OpenBLAS's threads cost more than they give there, and they spin when the machine's other
    cores are busy; the parallelism of stlc is that of its executors.  Single-threaded BLAS
    also sums in one order on every machine."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        from contextlib import nullcontext

        return nullcontext()
    return threadpool_limits(limits=limit, user_api="blas")


def is_serial(executor: Any) -> bool:
    """True for None or a :class:`SerialExecutor` (callers may then skip pickling entirely)."""
    return executor is None or isinstance(executor, SerialExecutor)


def _mp_context() -> multiprocessing.context.BaseContext:
    """forkserver where the platform has it (Linux, macOS), else spawn; ``STLC_MP_START`` overrides."""
    methods = multiprocessing.get_all_start_methods()
    want = os.environ.get("STLC_MP_START")
    if want:
        if want not in methods:
            raise UsageError(f"STLC_MP_START={want!r} is not a start method on this platform",
                             hint="one of " + ", ".join(methods))
        return multiprocessing.get_context(want)
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _check_workers(workers: Any) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise UsageError(f"--workers must be an integer ≥ 1, got {workers!r}")
    return workers


def get_executor(workers: int = 1, scheduler: str | None = None, *, processes: bool = True,
                 threads_per_worker: int = 1) -> SerialExecutor | Executor:
    """The executor for ``--workers N`` / ``--scheduler ADDR|local`` (see the module docstring).

    ``processes`` and ``threads_per_worker`` apply to ``scheduler="local"`` only
    (``processes=False`` runs the Dask workers as threads of this process, handy in tests).
    With ``scheduler="local"`` and ``workers=1`` the cluster gets 2 workers: a one-worker
    cluster is never what anyone wants.
    """
    workers = _check_workers(workers)
    if scheduler is None:
        if workers == 1:
            return SerialExecutor()
        pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context())
        return Executor(pool, "process", workers)
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise UsageError(f"bad --scheduler {scheduler!r}",
                         hint="`local` for a LocalCluster, or an address such as tcp://host:8786")
    scheduler = scheduler.strip()
    if scheduler != "local" and not re.match(r"^[a-z][a-z0-9+.-]*://\S+$", scheduler):
        raise UsageError(f"bad --scheduler {scheduler!r}",
                         hint="`local` for a LocalCluster, or an address such as tcp://host:8786")
    distributed = _import_distributed()
    closers: list[Callable[[], Any]] = []
    try:
        if scheduler == "local":
            n = max(2, workers)
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=threads_per_worker,
                                               processes=processes, dashboard_address=None,
                                               silence_logs=40)
            client = distributed.Client(cluster, set_as_default=False)
            closers = [client.close, cluster.close]
            address = "local"
        else:
            try:
                client = distributed.Client(scheduler, set_as_default=False, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {scheduler}: {exc}",
                                 hint="start one with `dask scheduler` and `dask worker ADDR`, "
                                      "or use --scheduler local") from None
            closers = [client.close]
            n = len(client.scheduler_info().get("workers", {})) or 1
            address = scheduler
        inner = client.get_executor(pure=False)
    except BaseException:
        for close in closers:
            try:
                close()
            except Exception:  # noqa: BLE001
                pass
        raise
    return Executor(inner, "dask", n, closers=closers, address=address)


def _import_distributed():
    try:
        import distributed  # type: ignore[import-not-found]
    except ImportError:
        raise UsageError("--scheduler needs Dask's `distributed` package, which is not installed",
                         hint=_DASK_HINT) from None
    return distributed


def map_chunks(fn: Callable[[int, Any], Any], chunks: Iterable[Any],
               executor: cf.Executor | None = None, *, max_in_flight: int | None = None,
               on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[fn(0, c₀), fn(1, c₁), …]`` computed on ``executor`` (None: serially), in chunk order.

    ``fn`` must be a pure module-level function of ``(chunk_index, chunk_payload)``, so that a
    worker process can import it and its result depends on nothing else.  At most
    ``max_in_flight`` chunks (default ``2·workers + 2``) are submitted but not yet collected,
    which bounds the memory held in payloads and results; ``chunks`` is consumed lazily, so a
    generator of payloads is never materialised.  ``on_result(i, part)`` is called as part i is
    collected, in order (progress bars).  The reduction is the caller's: do it over the list in
    order, exactly (see :func:`reduce_min`).
    """
    out: list[Any] = []
    if is_serial(executor):
        for i, c in enumerate(chunks):
            part = fn(i, c)
            out.append(part)
            if on_result is not None:
                on_result(i, part)
        return out
    if max_in_flight is None:
        max_in_flight = 2 * int(getattr(executor, "workers", 4) or 4) + 2
    if max_in_flight < 1:
        raise UsageError(f"max_in_flight must be ≥ 1, got {max_in_flight!r}")
    pending: deque[cf.Future] = deque()
    it = iter(enumerate(chunks))
    try:
        while True:
            while len(pending) < max_in_flight:
                try:
                    i, c = next(it)
                except StopIteration:
                    break
                pending.append(executor.submit(fn, i, c))
            if not pending:
                break
            part = pending.popleft().result()
            if on_result is not None:
                on_result(len(out), part)
            out.append(part)
    finally:
        for f in pending:
            f.cancel()
    return out


def reduce_min(parts: Iterable[tuple[float, int]]) -> tuple[float, int]:
    """Exact minimum over ``(value, flat_index)`` parts; ties go to the smallest index.

    NaN values are skipped; with no finite-or-infinite value the result is ``(nan, -1)``.  The
    answer does not depend on the order of the parts, hence not on chunking or scheduling.
    """
    best_v, best_i = math.nan, -1
    for v, i in parts:
        v = float(v)
        if math.isnan(v):
            continue
        if best_i < 0 or v < best_v or (v == best_v and i < best_i):
            best_v, best_i = v, int(i)
    return best_v, best_i


def chunk_rng(seed: int, chunk_index: int):
    """``numpy.random.Generator`` of chunk ``chunk_index``: ``SeedSequence([seed, chunk_index])``.

    Depends on the seed and the chunk index only.  Prefer per-item streams (``(seed, i)`` for
    item i) where items are the natural unit, so results do not depend on the chunk size either.
    """
    import numpy as np

    return np.random.default_rng(np.random.SeedSequence([int(seed), int(chunk_index)]))


_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9,
          "gb": 10**9, "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20, "gib": 2**30,
          "tib": 2**40}


def parse_bytes(text: str | int | float) -> int:
    """``"2GiB"`` → 2147483648, ``"500MB"`` → 500000000, a bare number is bytes."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        v = float(text)
        unit = ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
        if not m or m.group(2).lower() not in _UNITS:
            raise UsageError(f"bad memory size {text!r}", hint="e.g. 2GiB, 500MB or 1e9")
        v, unit = float(m.group(1)), m.group(2).lower()
    if not (math.isfinite(v) and v > 0):
        raise UsageError(f"a memory size must be positive, got {text!r}")
    return int(v * _UNITS[unit])


def memory_budget() -> int:
    """The per-worker budget: ``STLC_MEMORY_BUDGET`` (e.g. ``4GiB``) or 2 GiB."""
    env = os.environ.get("STLC_MEMORY_BUDGET")
    return parse_bytes(env) if env else DEFAULT_MEMORY_BUDGET


def _fmt_bytes(b: float) -> str:
    for unit, k in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if b >= k:
            return f"{b / k:.3g} {unit}"
    return f"{b:.0f} B"


def _fmt_seconds(s: float) -> str:
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


def estimate_and_check(points: int, bytes_per_point: float, *, what: str,
                       memory_budget_bytes: int | None = None, total_points: int | None = None,
                       seconds_per_point: float | None = None,
                       time_budget_seconds: float | None = None, workers: int = 1,
                       hint: str | None = None) -> dict[str, float]:
    """Refuse, before any work starts, a job that would exceed the memory or time budget.

    ``points`` are those one worker holds at once (a chunk, or everything if the stage does not
    chunk), so the memory estimate is ``points × bytes_per_point`` per worker, checked against
    ``memory_budget_bytes`` (default :func:`memory_budget`).  If ``seconds_per_point`` and
    ``time_budget_seconds`` are given, the wall time ``total_points × seconds_per_point /
    workers`` is checked as well.  Raises :class:`UsageError` giving the estimate, the budget,
    and how to proceed; returns ``{"bytes": …, "seconds": …}`` otherwise.
    """
    if isinstance(points, bool) or int(points) != points or points < 0:
        raise UsageError(f"points must be a non-negative integer, got {points!r}")
    if not (math.isfinite(bytes_per_point) and bytes_per_point >= 0):
        raise UsageError(f"bytes_per_point must be finite and ≥ 0, got {bytes_per_point!r}")
    budget = memory_budget() if memory_budget_bytes is None else int(memory_budget_bytes)
    est = float(points) * float(bytes_per_point)
    if est > budget:
        raise UsageError(
            f"{what}: estimated {_fmt_bytes(est)} per worker ({int(points):,} points × "
            f"{bytes_per_point:g} B) exceeds the memory budget of {_fmt_bytes(budget)}",
            hint=hint or "use a coarser resolution or a smaller chunk, or raise the budget "
                         "(STLC_MEMORY_BUDGET=8GiB)")
    secs = math.nan
    if seconds_per_point is not None:
        n = int(points if total_points is None else total_points)
        secs = n * float(seconds_per_point) / max(1, int(workers))
        if time_budget_seconds is not None and secs > time_budget_seconds:
            raise UsageError(
                f"{what}: estimated {_fmt_seconds(secs)} ({n:,} points at "
                f"{seconds_per_point:.3g} s each on {workers} worker(s)) exceeds the time budget "
                f"of {_fmt_seconds(time_budget_seconds)}",
                hint=hint or "use a coarser resolution, more --workers, or a Dask cluster "
                             "(--scheduler tcp://host:8786)")
    return {"bytes": est, "seconds": secs}
