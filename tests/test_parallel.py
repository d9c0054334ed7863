"""The execution seam (stlc.parallel) and Monte Carlo through it: same results on every executor."""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlc.errors import UsageError
from stlc.parallel import (DEFAULT_MEMORY_BUDGET, SerialExecutor, chunk_rng, estimate_and_check,
                           get_executor, map_chunks, memory_budget, parse_bytes, reduce_min)
from stlc.task import load_task
from stlc.validate import validate

try:
    import distributed  # noqa: F401
    HAVE_DASK = True
except ImportError:
    HAVE_DASK = False


def square_slowly(i: int, payload: float) -> tuple[int, float]:
    """Module level so that worker processes can import it; early chunks finish last."""
    time.sleep(0.02 * (4 - i % 5))
    return i, payload * payload


def chunk_min(i: int, payload: tuple[int, np.ndarray]) -> tuple[float, int]:
    """(min, flat index of the first minimum) of one chunk of a flat array."""
    start, values = payload
    if values.size == 0 or np.isnan(values).all():
        return float("nan"), -1
    k = int(np.nanargmin(values))
    return float(values[k]), start + k


@pytest.fixture(scope="module")
def segway():
    return load_task("examples/segway.stl")


# the `pool` and `dask_local` fixtures are in conftest.py


def _executors(request, names):
    return [request.getfixturevalue(n) if n != "serial" else SerialExecutor() for n in names]


@pytest.mark.parametrize("name", ["serial", "pool", "dask_local"])
def test_map_and_map_chunks_preserve_order(request, name):
    ex = _executors(request, [name])[0]
    xs = [float(v) for v in range(11)]
    assert list(ex.map(square_slowly, range(11), xs)) == [(i, x * x) for i, x in enumerate(xs)]
    seen: list[int] = []
    parts = map_chunks(square_slowly, iter(xs), ex, max_in_flight=3,
                       on_result=lambda i, part: seen.append(i))
    assert parts == [(i, x * x) for i, x in enumerate(xs)]
    assert seen == list(range(11))


def test_map_chunks_consumes_chunks_lazily(pool):
    produced = []
    collected = []

    def gen():
        for i in range(12):
            produced.append(i)
            yield float(i)

    def on_result(i, part):
        # never more than max_in_flight chunks produced beyond those collected
        assert len(produced) - len(collected) <= 2
        collected.append(i)

    map_chunks(square_slowly, gen(), pool, max_in_flight=2, on_result=on_result)
    assert collected == list(range(12))


def test_worker_errors_propagate(pool):
    with pytest.raises(TypeError):
        map_chunks(square_slowly, [1.0, "x"], pool)


@pytest.mark.parametrize("name", ["serial", "pool", "dask_local"])
def test_chunked_grid_min_equals_numpy(request, name):
    """A δ⁰-style grid pass: chunked min/argmin == np.argmin of the whole array (first minimum)."""
    ex = _executors(request, [name])[0]
    rng = np.random.default_rng(5)
    v = np.round(rng.normal(size=10_000), 1)  # many ties
    v[[17, 4000]] = np.nan
    payloads = ((s, v[s:s + 777]) for s in range(0, v.size, 777))
    best, at = reduce_min(map_chunks(chunk_min, payloads, ex))
    assert at == int(np.nanargmin(v)) and best == float(np.nanmin(v))


@settings(deadline=None, max_examples=60)
@given(st.lists(st.tuples(st.sampled_from([0.0, 1.0, -1.0, float("nan"), float("inf")]),
                          st.integers(0, 50)), max_size=12), st.randoms())
def test_reduce_min_is_order_independent(parts, rnd):
    shuffled = list(parts)
    rnd.shuffle(shuffled)
    a, b = reduce_min(parts), reduce_min(shuffled)
    assert (a == b) or (np.isnan(a[0]) and np.isnan(b[0]) and a[1] == b[1] == -1)
    finite = [(v, i) for v, i in parts if not np.isnan(v)]
    if finite:
        assert a == min(finite, key=lambda p: (p[0], p[1]))


@pytest.mark.slow  # Monte Carlo three times (serial, pool, Dask) (~2 s idle); the executors' map order stays fast
def test_monte_carlo_identical_on_every_executor(segway, pool, request):
    """Serial, 2 worker processes and a 2-worker Dask LocalCluster: the same JSON, exactly."""
    kw = dict(delta=0.6, trials=26, seed=7, chunk=13, family="mixed", keep=2)
    ref = json.dumps(validate(segway, **kw), allow_nan=False)
    got_pool = json.dumps(validate(segway, executor=pool, **kw), allow_nan=False)
    assert got_pool == ref
    if HAVE_DASK:
        dask_ex = request.getfixturevalue("dask_local")
        assert json.dumps(validate(segway, executor=dask_ex, **kw), allow_nan=False) == ref
    # and a different seed is a different experiment (the comparison above is not vacuous)
    other = validate(segway, executor=pool, **{**kw, "seed": 8, "trials": 13, "keep": 0})
    assert other["min_robustness"] != json.loads(ref)["min_robustness"]


def test_monte_carlo_progress_with_executor(segway, pool):
    calls = []
    validate(segway, delta=0.3, trials=25, seed=1, chunk=10, keep=0, executor=pool,
             progress=lambda d, n: calls.append((d, n)))
    assert calls == [(10, 25), (20, 25), (25, 25)]


def test_unpicklable_model_is_a_usage_error():
    from types import SimpleNamespace

    from stlc.task import task_recipe as _recipe

    with pytest.raises(UsageError, match="cannot be sent to worker processes"):
        _recipe(SimpleNamespace(spec=None, model=lambda x: x))


def test_missing_dask_is_a_clear_usage_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    with pytest.raises(UsageError) as err:
        get_executor(workers=2, scheduler="local")
    assert 'pip install "stlc[dask]"' in err.value.render()
    from stlc.cli import main

    code = main(["simulate", "examples/segway.stl", "--delta", "0.5", "--trials", "4",
                 "--scheduler", "tcp://127.0.0.1:8786"])
    assert code == 2 and 'pip install "stlc[dask]"' in capsys.readouterr().err


@pytest.mark.parametrize("workers, scheduler", [(0, None), (-1, None), (True, None), (2.5, None),
                                                (1, ""), (1, "myhost:8786"), (2, "local cluster")])
def test_bad_executor_arguments(workers, scheduler):
    with pytest.raises(UsageError):
        get_executor(workers, scheduler)


def test_cli_workers_match_serial(tmp_path):
    from stlc.cli import main

    outs = []
    for extra in ([], ["--workers", "2"]):
        out = tmp_path / f"o{len(outs)}.json"
        assert main(["simulate", "examples/segway.stl", "--delta", "0.4", "--trials", "6",
                     "--json", str(out), *extra]) in (0, 1)
        outs.append(json.loads(out.read_text())["validation"])
    assert outs[0] == outs[1]


def test_budget_refuses_with_the_estimate():
    with pytest.raises(UsageError) as err:
        estimate_and_check(43_046_721, 4 * 8 * 6, what="δ⁰ grid 81⁴", memory_budget_bytes=2**30)
    msg = err.value.render()
    assert "δ⁰ grid 81⁴" in msg and "7.7 GiB" in msg and "1 GiB" in msg and "43,046,721" in msg
    ok = estimate_and_check(65_536, 192, what="one chunk", memory_budget_bytes=2**30)
    assert ok["bytes"] == 65_536 * 192
    with pytest.raises(UsageError, match="time budget"):
        estimate_and_check(65_536, 192, what="grid", total_points=10**9, seconds_per_point=1e-6,
                           time_budget_seconds=60, workers=2, memory_budget_bytes=2**30)
    est = estimate_and_check(10, 1, what="grid", total_points=10**6, seconds_per_point=1e-6,
                             time_budget_seconds=60, workers=2)
    assert est["seconds"] == pytest.approx(0.5)


def test_budget_default_and_env(monkeypatch):
    monkeypatch.delenv("STLC_MEMORY_BUDGET", raising=False)
    assert memory_budget() == DEFAULT_MEMORY_BUDGET == 2 * 2**30
    monkeypatch.setenv("STLC_MEMORY_BUDGET", "500MB")
    assert memory_budget() == 500_000_000
    with pytest.raises(UsageError, match="exceeds the memory budget"):
        estimate_and_check(10**6, 1000, what="x")
    assert parse_bytes("2GiB") == 2**31 and parse_bytes(1e9) == 10**9 and parse_bytes("1.5 kib") == 1536
    for bad in ("lots", "-1GB", "0", "3 parsecs"):
        with pytest.raises(UsageError):
            parse_bytes(bad)


def test_chunk_rng_depends_on_seed_and_index_only():
    a = chunk_rng(3, 5).random(4)
    assert np.array_equal(a, chunk_rng(3, 5).random(4))
    assert not np.array_equal(a, chunk_rng(3, 6).random(4))
    assert not np.array_equal(a, chunk_rng(4, 5).random(4))


def _scrub(x):
    """The certificate without wall-clock values (timings, elapsed seconds)."""
    if isinstance(x, dict):
        return {k: _scrub(v) for k, v in x.items()
                if k not in ("timings", "bounds_timings", "elapsed_s", "time_s", "estimate_time_s")}
    if isinstance(x, list):
        return [_scrub(v) for v in x]
    return x


@pytest.mark.slow  # a whole check three times (serial, pool, Dask), falsifier included (~1.5 s idle)
def test_check_identical_on_every_executor_falsifier_included(pool, request):
    """`stlc check` serially, on 2 worker processes and on Dask: the same certificate JSON apart
    from wall-clock times, the falsification block included (its budget is in simulations)."""
    import stlc
    from stlc.model.schema import model_from_text

    model = model_from_text("name: decay\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n")
    spec = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\nspec = G[0,1] mu\n"
    kw = dict(trials=40, falsify_evaluations=1500, cells=8, resolution=11, cache=False)
    ref = stlc.check(spec, model, **kw).to_json()
    assert ref["falsification"]["delta_upper"] is not None and ref["falsification"]["stopped"] == "converged"
    runs = [pool] + ([request.getfixturevalue("dask_local")] if HAVE_DASK else [])
    for ex in runs:
        got = stlc.check(spec, model, executor=ex, **kw).to_json()
        assert json.dumps(_scrub(got), sort_keys=True) == json.dumps(_scrub(ref), sort_keys=True)


def test_blas_threads_caps_blas_inside_and_restores_it():
    """The linearised tube's products run on one BLAS thread (stlc.parallel.blas_threads);
    without threadpoolctl the context changes nothing."""
    import sys

    import numpy as np

    from stlc.parallel import blas_threads

    threadpoolctl = pytest.importorskip("threadpoolctl")
    a = np.ones((40, 40))
    a @ a                                                    # load BLAS
    blas = [i for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    if not blas:
        pytest.skip("numpy's BLAS is not visible to threadpoolctl")
    before = [i["num_threads"] for i in blas]
    with blas_threads(1):
        assert all(i["num_threads"] == 1 for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas")
    assert [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"] == before
    saved = sys.modules.get("threadpoolctl")
    sys.modules["threadpoolctl"] = None                      # not importable
    try:
        with blas_threads(1):
            assert [i["num_threads"] for i in saved.threadpool_info() if i["user_api"] == "blas"] == before
    finally:
        sys.modules["threadpoolctl"] = saved
