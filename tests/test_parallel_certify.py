"""δ⁰ grid and Δ_d nominal simulations through stlc.parallel: the serial results, bit for bit.

Every comparison is ``==`` on the full result (floats compared exactly), against the serial run
of the same inputs, on a 2-process pool and on a 2-worker Dask ``LocalCluster``
(``processes=False``).  Monte Carlo on the same executors is covered by
``tests/test_parallel.py::test_monte_carlo_identical_on_every_executor``.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses

import numpy as np
import pytest

from stlc.certify import CertifyOptions, certify_conjunct, certify_task
from stlc.certify import grid as G
from stlc.certify.delta0 import (GAMMAS, Delta0Options, GridStats, _lyapunov_ellipsoid, _member_fns,
                                 grid_estimate, grid_source, literal_barriers,
                                 lyapunov_matrices, region_barriers)
from stlc.certify.delta1 import (Delta1Options, _Cells, _literal_formula, aligned_dt,
                                 choose_ellipsoid, compute_rates)
from stlc.errors import UsageError
from stlc.parallel import SerialExecutor
from stlc.spec.fragments import classify
from stlc.task import load_task



@pytest.fixture(scope="module")
def segway():
    return load_task("examples/segway.stl")


@pytest.fixture(scope="module")
def di():
    return load_task("examples/double_integrator.stl")


@pytest.fixture(scope="module")
def di_rates(di):
    ell, note = choose_ellipsoid(di)
    return compute_rates(di, Delta1Options(), ell), note


# the `pool` and `dask_local` fixtures are in conftest.py


@pytest.fixture(params=["pool", "dask_local"])
def executor(request):
    return request.getfixturevalue(request.param)


class CountingExecutor(cf.Executor):
    """Forwards to a real executor and counts the submitted chunks (is the executor used?)."""

    def __init__(self, inner):
        self.inner = inner
        self.workers = inner.workers
        self.calls = 0

    def submit(self, fn, /, *args, **kwargs):
        self.calls += 1
        return self.inner.submit(fn, *args, **kwargs)


def conj_of(task, fragment, text=None):
    return next(c for c in classify(task.spec.formula)
                if c.fragment == fragment and (text is None or c.text == text))


def without_times(obj):
    """A result as plain data, minus its wall-clock fields (the only legitimate differences)."""
    d = dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else obj
    if isinstance(d, dict):
        return {k: without_times(v) for k, v in d.items() if not k.endswith("time_s")}
    if isinstance(d, (list, tuple)):
        return [without_times(v) for v in d]
    return d


# ----------------------------------------------------------------------------- δ⁰ grid


def _barrier_sets(task):
    """The literals alone, with the domain faces, and with a Lyapunov ellipsoid (each region
    kind a worker must rebuild)."""
    conj = conj_of(task, "delta0")
    lits = literal_barriers(conj, task)
    P = lyapunov_matrices(task)[0][1]
    ell = _lyapunov_ellipsoid(task, 0.05, P)
    return conj, [(None, None, lits), ("faces", None, lits + region_barriers("faces", task, None)),
                  ("lyapunov", ell, lits + region_barriers("lyapunov", task, ell))]


def test_grid_stats_identical_on_every_executor(segway, executor):
    conj, sets = _barrier_sets(segway)
    ax = G.axes(segway.domain.lo, segway.domain.hi, 15)
    for region, ell, bars in sets:
        kw = dict(gammas=GAMMAS, chunk=4096)
        ref = grid_estimate(bars, _member_fns(bars), segway.kernels.f_cl, ax, **kw)
        counter = CountingExecutor(executor)
        got = grid_estimate(bars, _member_fns(bars), segway.kernels.f_cl, ax, executor=counter,
                            source=grid_source(conj, segway, bars, region, ell, counter), **kw)
        assert counter.calls > 1                   # several chunks really went to the workers
        assert got == ref                          # every (value, flat index) and every count
        assert ref.total == 15 ** 4 and ref.points_in_set > 0 and len(ref.best) == len(bars) * len(GAMMAS)


def test_grid_stats_are_chunk_independent_and_merge_exactly(segway):
    """The serial pass is the reference the workers reproduce; it must itself not depend on the
    chunk size, and merging the stats of disjoint parts in any order gives the whole."""
    conj, sets = _barrier_sets(segway)
    _, _, bars = sets[1]
    ax = G.axes(segway.domain.lo, segway.domain.hi, 11)
    args = (bars, _member_fns(bars), segway.kernels.f_cl, ax)
    whole = grid_estimate(*args, gammas=GAMMAS, chunk=1 << 20)
    assert grid_estimate(*args, gammas=GAMMAS, chunk=997) == whole
    from stlc.certify.delta0 import _grid_part
    gam = np.asarray(GAMMAS)
    parts = [_grid_part(*args, gam, s, min(11 ** 4, s + 2000), 1000, 1e-9) for s in range(0, 11 ** 4, 2000)]
    for order in (parts, parts[::-1], parts[1::2] + parts[::2]):
        acc = GridStats(tuple(GAMMAS))
        for p in order:
            acc.merge(p)
        assert acc.best == whole.best and acc.total == whole.total
        assert acc.points_in_set == whole.points_in_set


def test_grid_min_matches_a_plain_loop(di):
    """The chunked (and merged) grid minimum against an obviously-correct per-point loop."""
    conj = conj_of(di, "delta0")
    (b,) = literal_barriers(conj, di)
    ax = G.axes(di.domain.lo, di.domain.hi, 21)
    st = grid_estimate([b], [b.h], di.kernels.f_cl, ax, gammas=(0.5,), chunk=37)
    X = G.points(ax, 0, G.size(ax))
    best = (np.inf, -1)
    for i, x in enumerate(X):
        x = x[None]
        if b.h(x)[0] < 0:
            continue
        g = b.grad(x)[0]
        nrm = float(np.sqrt(g @ g))
        q = np.inf if not nrm > 0 else float((g @ di.kernels.f_cl(x)[0] + 0.5 * b.h(x)[0]) / nrm)
        if q < best[0]:
            best = (q, i)
    v, i = st.best[(0, 0)]
    assert i == best[1] and v == pytest.approx(best[0], rel=1e-12, abs=1e-12)


def _delta0_only(**kw):
    return CertifyOptions(delta0=Delta0Options(**kw), methods=("delta0_paper", "delta0_region"))


def test_certify_delta0_identical_on_every_executor(di, executor):
    conj = conj_of(di, "delta0")
    ref = certify_conjunct(di, conj, _delta0_only(resolution=13))
    got = certify_conjunct(di, conj, _delta0_only(resolution=13, executor=executor))
    assert ref.certified is not None
    assert without_times(got) == without_times(ref)


# ----------------------------------------------------------------------------- Δ_d


@pytest.mark.parametrize("cache", [True, False])
def test_nominal_cells_identical_on_every_executor(di, executor, cache):
    """Chunk by chunk, states, signals and defects equal; cached or re-simulated in windows."""
    conj = conj_of(di, "delta1")
    formula, preds = _literal_formula(conj)
    dt = aligned_dt(conj.a, conj.b, 0.01)
    kw = dict(cells=9, chunk_floats=20_000, cache_floats=10**8 if cache else 0)
    ref = _Cells(di, conj, preds, dt, Delta1Options(**kw))
    got = _Cells(di, conj, preds, dt, Delta1Options(executor=executor, **kw))
    assert len(ref) == len(got) > 2
    for _ in range(2):                        # a second pass: from the cache, or simulated again
        pairs = list(zip(ref, got))
        assert len(pairs) == len(ref)
        for a, b in pairs:
            assert np.array_equal(a.X, b.X) and np.array_equal(a.times, b.times)
            assert np.array_equal(a.defect, b.defect) and np.array_equal(a.step, b.step)
            assert np.array_equal(a.in_initial, b.in_initial) and np.array_equal(a.centres, b.centres)
            assert list(a.signals) == list(b.signals) == [p for p, _ in preds]
            assert all(np.array_equal(a.signals[p], b.signals[p]) for p, _ in preds)
    assert (got._cache is not None) == cache


_DELTA1_SERIAL: dict[bool, object] = {}


# slow: δ¹ on 6 cells serially and on each executor (~1.5 s idle); δ⁰, the grid statistics and the nominal
# cells stay fast on every executor
@pytest.mark.slow
@pytest.mark.parametrize("cache", [True, False])
def test_certify_delta1_identical_on_every_executor(di, di_rates, executor, cache):
    rates, note = di_rates
    conj = conj_of(di, "delta1")
    kw = dict(cells=6, chunk_floats=30_000, cache_floats=10**8 if cache else 0)
    # the serial reference is the same for every executor: computed once per module
    if cache not in _DELTA1_SERIAL:
        _DELTA1_SERIAL[cache] = certify_conjunct(di, conj, CertifyOptions(delta1=Delta1Options(**kw)))
    ref = _DELTA1_SERIAL[cache]
    got = certify_conjunct(di, conj, CertifyOptions(delta1=Delta1Options(executor=executor, **kw)))
    assert ref.details["chunks"] > 1 and ref.Delta is not None and ref.certified is not None
    assert got.Delta == ref.Delta and got.certified == ref.certified and got.bounds == ref.bounds
    assert without_times(got) == without_times(ref)


# ----------------------------------------------------------------------------- threading


@pytest.mark.slow
def test_executor_reaches_the_bounds_through_the_api(pool):
    from stlc.api import certify

    # cache=False: the second run must compute (on the executor), not read the first one's results
    ref = certify("examples/double_integrator.stl", resolution=9, cells=4, cache=False)
    counter = CountingExecutor(pool)
    got = certify("examples/double_integrator.stl", resolution=9, cells=4, executor=counter, cache=False)
    assert counter.calls > 0
    assert got.delta == ref.delta and got.verdict == ref.verdict
    assert without_times(list(got.conjuncts)) == without_times(list(ref.conjuncts))


@pytest.mark.slow  # a whole serial certification plus one on the pool (~2 s idle)
def test_serial_executor_pickles_nothing(di, pool, monkeypatch):
    """The serial path ships nothing: it never builds the recipe (so a model that does not
    pickle still certifies serially); a parallel executor does."""
    from types import SimpleNamespace

    import stlc.certify.delta0 as d0

    with pytest.raises(UsageError, match="cannot be sent to worker processes"):
        d0.task_recipe(SimpleNamespace(spec=None, model=lambda x: x))

    def boom(task):
        raise RuntimeError("pickled the task")

    monkeypatch.setattr(d0, "task_recipe", boom)
    res = certify_task(di, CertifyOptions(resolution=7, cells=3, executor=SerialExecutor()))
    assert res.conjuncts
    with pytest.raises(RuntimeError, match="pickled the task"):
        certify_task(di, CertifyOptions(resolution=7, cells=3, executor=pool))


# ----------------------------------------------------------------------------- budgets


def test_grid_budget_refuses_with_the_estimate(di, monkeypatch):
    conj = conj_of(di, "delta0")
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "1MB")
    with pytest.raises(UsageError) as err:
        certify_conjunct(di, conj, _delta0_only(resolution=401))
    msg = err.value.render()
    assert "δ⁰ grid 401 × 401 = 160,801 points" in msg and "exceeds the memory budget" in msg
    per_point = 8 * (3 * 2 + 8 + 3 * len(GAMMAS))       # the estimate of a 2-state chunk
    assert f"estimated {65536 * per_point / 2**20:.3g} MiB per worker (65,536 points × {per_point} B)" in msg
    assert "budget of 977 KiB" in msg
    monkeypatch.delenv("STLC_MEMORY_BUDGET")
    with pytest.raises(UsageError, match=r"δ⁰ grid .* exceeds the time budget of 0.001 s"):
        certify_conjunct(di, conj, _delta0_only(resolution=401, time_budget_s=1e-3))


def test_nominal_budget_refuses_with_the_estimate(di, di_rates, monkeypatch):
    rates, note = di_rates
    conj = conj_of(di, "delta1")
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "100MB")
    with pytest.raises(UsageError) as err:            # 10⁸ cells: refused before any allocation
        certify_conjunct(di, conj, CertifyOptions(delta1=Delta1Options(cells=10_000)))
    msg = err.value.render()
    assert "Δ_d over 100,000,000 cells" in msg and "exceeds the memory budget of 95.4 MiB" in msg
    with pytest.raises(UsageError, match="Δ_d nominal simulations, chunks of"):
        certify_conjunct(di, conj, CertifyOptions(delta1=Delta1Options(cells=200, chunk_floats=10**9)))
    monkeypatch.delenv("STLC_MEMORY_BUDGET")
    with pytest.raises(UsageError, match="Δ_d nominal simulations.*exceeds the time budget"):
        certify_conjunct(di, conj, CertifyOptions(delta1=Delta1Options(cells=200, time_budget_s=0.01)))


def test_certify_task_refuses_before_any_stage_runs(di, monkeypatch):
    """The budgets of every conjunct are checked up front: a Δ_d that does not fit stops the
    run before the δ⁰ stage of the first conjunct starts."""
    import stlc.certify.compose as cert

    def boom(*a, **k):
        raise AssertionError("a stage ran before the budget check")

    monkeypatch.setattr(cert, "schedule", boom)
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "100MB")
    with pytest.raises(UsageError, match="Δ_d over 100,000,000 cells"):
        certify_task(di, CertifyOptions(cells=10_000))
    with pytest.raises(UsageError, match="exceeds the time budget"):
        certify_task(di, CertifyOptions(resolution=2001, time_budget_s=0.1))


def test_cli_check_stops_early_on_the_budget(monkeypatch, capsys):
    from stlc.cli import main

    monkeypatch.setenv("STLC_MEMORY_BUDGET", "1MB")
    code = main(["check", "examples/double_integrator.stl", "--resolution", "301", "--trials", "0",
                 "--no-falsify", "--json", "-"])
    err = capsys.readouterr().err
    assert code == 2 and "δ⁰ grid 301 × 301" in err and "exceeds the memory budget" in err
