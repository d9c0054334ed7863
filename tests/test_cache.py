"""The cache on disk (stlc/cache.py): the store's guarantees, the kernels' entries, the bounds'
entries through ``Context.cached``, and that a changed input never hits a stale entry.

Every test here uses a folder of its own (``store`` / ``cache_dir`` fixtures), never the
session's, so that counts of entries and hits are exact.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

import stlc
import stlc.api
from stlc import cache
from stlc.model.schema import model_from_text
from stlc.task import cached_kernels, load_task

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"

DECAY = ("name: decay\nstates:\n  - {name: x, min: -5, max: 5}\n  - {name: y, min: -5, max: 5}\n"
         "parameters: {a: 1.0}\ndynamics:\n  x: -a*x + 0.1*y\n  y: -2*y\n")
SPEC = "predicate mu = 1 - x >= 0\ninitial x in [0, 0.5]\ninitial y in [-0.1, 0.1]\nspec = G[0.5,1] mu\n"
FAST = dict(cells=4, resolution=9)


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV_DIR, str(d))
    return d


@pytest.fixture
def store(cache_dir):
    return cache.open_store()


def _entries(cache_dir: Path, kind: str) -> set[str]:
    folder = cache_dir / f"v{cache.LAYOUT}"
    return {p.name for p in folder.glob(f"{kind}-*")} if folder.is_dir() else set()


def _scrub(x):
    """A certificate without wall-clock values."""
    if isinstance(x, dict):
        return {k: _scrub(v) for k, v in x.items()
                if k not in ("timings", "bounds_timings", "elapsed_s", "time_s", "estimate_time_s")}
    if isinstance(x, list):
        return [_scrub(v) for v in x]
    return x


def _same(a, b) -> bool:
    return json.dumps(_scrub(a), sort_keys=True) == json.dumps(_scrub(b), sort_keys=True)


# --------------------------------------------------------------------------- where


def test_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "x"))
    assert cache.cache_dir() == tmp_path / "x"
    monkeypatch.setenv(cache.ENV_DIR, "~/y")
    assert cache.cache_dir() == Path.home() / "y"
    monkeypatch.delenv(cache.ENV_DIR)
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert cache.default_cache_dir() == tmp_path / "xdg" / "stlc"
        assert cache.cache_dir() == tmp_path / "xdg" / "stlc"          # platformdirs agrees, if installed
        monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")        # ignored, as the XDG spec says
        assert cache.default_cache_dir() == Path.home() / ".cache" / "stlc"
        monkeypatch.delenv("XDG_CACHE_HOME")
        assert cache.default_cache_dir() == Path.home() / ".cache" / "stlc"
        assert cache.cache_dir() == Path.home() / ".cache" / "stlc"


def test_folder_is_platformdirs_when_installed(monkeypatch, tmp_path):
    """With platformdirs importable its answer is used; without it, the fallback."""
    import types

    monkeypatch.delenv(cache.ENV_DIR)
    fake = types.ModuleType("platformdirs")
    fake.user_cache_dir = lambda app, appauthor=None: str(tmp_path / "pd" / app)
    monkeypatch.setitem(sys.modules, "platformdirs", fake)
    assert cache.cache_dir() == tmp_path / "pd" / "stlc"
    monkeypatch.setitem(sys.modules, "platformdirs", None)          # import fails
    assert cache.cache_dir() == cache.default_cache_dir()


def test_size_limit_parses_units(monkeypatch):
    monkeypatch.setenv(cache.ENV_SIZE, "2GiB")
    assert cache.size_limit() == 2 * 2**30
    monkeypatch.setenv(cache.ENV_SIZE, "500MB")
    assert cache.size_limit() == 500 * 10**6
    monkeypatch.setenv(cache.ENV_SIZE, "lots")
    with pytest.raises(stlc.StlcError, match="STLC_CACHE_SIZE"):
        cache.size_limit()


# --------------------------------------------------------------------------- the store


def test_round_trip_leaves_no_temporary_file(store, cache_dir):
    k = cache.key("test", 1)
    assert store.get("test", k) is None
    assert store.put("test", k, b"payload")
    assert store.get("test", k) == b"payload"
    names = os.listdir(cache_dir / "v1")
    assert names == [f"test-{k}"]
    if os.name == "posix":
        assert (cache_dir / "v1").stat().st_mode & 0o777 == 0o700
        assert cache_dir.stat().st_mode & 0o777 == 0o700


@pytest.mark.parametrize("damage", ["truncate", "flip", "rename", "garbage", "empty"])
def test_a_damaged_entry_is_ignored_deleted_and_rewritten(store, cache_dir, damage):
    k, other = cache.key("test", "a"), cache.key("test", "b")
    payload = bytes(range(256)) * 40
    store.put("test", k, payload)
    p = store.path("test", k)
    data = p.read_bytes()
    if damage == "truncate":
        p.write_bytes(data[:-100])
    elif damage == "flip":
        p.write_bytes(data[:-10] + bytes([data[-10] ^ 1]) + data[-9:])
    elif damage == "rename":      # another key's file under this name
        store.put("test", other, payload)
        os.replace(store.path("test", other), p)
    elif damage == "garbage":
        p.write_bytes(b"not a cache entry at all")
    else:
        p.write_bytes(b"")
    assert store.get("test", k) is None
    assert not p.exists()
    assert store.put("test", k, payload) and store.get("test", k) == payload


def test_a_damaged_json_or_pickle_payload_is_a_miss(store):
    k = cache.key("test", "json")
    store.put("test", k, b"{not json")
    assert store.get_json("test", k) is None
    assert not store.path("test", k).exists()
    k = cache.key("test", "pickle")
    store.put("test", k, b"\x80\x05 not a pickle")
    assert store.get_pickle("test", k) is None
    assert not store.path("test", k).exists()


def test_size_is_bounded_least_recently_used_first(cache_dir):
    s = cache.Store(cache_dir, limit=3 * 1200)
    keys = [cache.key("test", i) for i in range(3)]
    for i, k in enumerate(keys):
        assert s.put("test", k, bytes(1000))
        os.utime(s.path("test", k), (1000 + i, 1000 + i))   # oldest first
    assert s.get("test", keys[0]) is not None                # a hit makes it the newest
    s.put("test", cache.key("test", 3), bytes(1000))
    left = {name.split("-", 1)[1] for name, _ in s.entries()}
    assert keys[0] in left and keys[1] not in left and keys[2] in left
    assert sum(size for _, size in s.entries()) <= s.limit
    assert not s.put("test", cache.key("test", 4), bytes(5000))   # larger than the limit


def _hammer(args):
    folder, worker = args
    s = cache.Store(folder)
    shared = cache.key("test", "shared")
    payload = b"x" * 200_000
    bad = 0
    for i in range(30):
        s.put("test", shared, payload)
        s.put("test", cache.key("test", worker, i), bytes([worker]) * 5000)
        got = s.get("test", shared)
        if got is not None and got != payload:
            bad += 1
    return bad


@pytest.mark.slow  # four processes write and read 30 times each (~1 s idle)
def test_concurrent_writers_and_readers(cache_dir):
    """Four processes write one entry (and their own) and read it back, 30 times each: a read
    sees the whole entry or nothing, never a part."""
    from concurrent.futures import ProcessPoolExecutor

    from stlc.parallel import _mp_context

    with ProcessPoolExecutor(4, mp_context=_mp_context()) as ex:
        bad = list(ex.map(_hammer, [(str(cache_dir), w) for w in range(4)]))
    assert bad == [0, 0, 0, 0]
    s = cache.Store(cache_dir)
    assert s.get("test", cache.key("test", "shared")) == b"x" * 200_000
    assert len(s.entries()) == 1 + 4 * 30
    assert not [n for n in os.listdir(cache_dir / "v1") if n.startswith(".tmp-")]


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_a_folder_others_can_write_is_not_used(cache_dir, capsys):
    cache_dir.mkdir(mode=0o700)
    os.chmod(cache_dir, 0o777)
    cache._WARNED.clear()
    assert cache.open_store() is None
    assert "writable by other users" in capsys.readouterr().err
    os.chmod(cache_dir, 0o700)
    assert cache.open_store() is not None
    assert cache.open_store(enabled=False) is None


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /dev/null",))


class _EvilStlcFunction:
    def __reduce__(self):
        from stlc.io import write_json

        return (write_json, ("/tmp/stlc-never-written.json", {}))


@pytest.mark.parametrize("evil", [_Evil(), _EvilStlcFunction()])
def test_a_pickle_builds_only_arrays_and_stlc_classes(store, evil):
    k = cache.key("test", "evil")
    store.put("test", k, pickle.dumps(evil))
    assert store.get_pickle("test", k) is None                 # refused, not run
    assert not Path("/tmp/stlc-never-written.json").exists()
    from stlc.certify.delta1 import Rates

    value = {"a": np.arange(5.0), "r": Rates("X", M=np.eye(2)), "t": (1, 2.5, None, "s", 1 + 2j)}
    assert store.put_pickle("test", k, value)
    got = store.get_pickle("test", k)
    assert got["t"] == value["t"] and np.array_equal(got["a"], value["a"])
    assert got["r"].region == "X" and np.array_equal(got["r"].M, np.eye(2))


def test_keys_are_exact():
    assert cache.key("k", 0.0) != cache.key("k", -0.0)
    assert cache.key("k", 1.0) != cache.key("k", 1.0 + 2**-52)
    assert cache.key("k", np.zeros(3)) != cache.key("k", np.zeros(3, np.float32))
    assert cache.key("k", np.zeros(3)) != cache.key("k", np.zeros((3, 1)))
    assert cache.key("k", [1, 2]) == cache.key("k", (1, 2))
    assert cache.key("k", float("nan")) == cache.key("k", float("nan"))
    assert cache.key("a", 1) != cache.key("b", 1)
    with pytest.raises(TypeError):
        cache.key("k", object())


def test_the_stlc_version_and_code_are_in_every_key(monkeypatch):
    import stlc._version as V

    before = cache.key("k", 1)
    monkeypatch.setattr(cache, "_FINGERPRINT", None)
    monkeypatch.setattr(V, "__version__", "99.0")
    assert cache.key("k", 1) != before
    monkeypatch.setattr(cache, "_FINGERPRINT", None)
    monkeypatch.undo()
    monkeypatch.setattr(cache, "_FINGERPRINT", None)
    assert cache.key("k", 1) == before


# --------------------------------------------------------------------------- kernels


def _same_kernels(a, b) -> None:
    assert a == b and a.source == b.source and a.sha256 == b.sha256
    assert a.f_cl_expr == b.f_cl_expr and a.jac_f_cl_expr == b.jac_f_cl_expr
    assert a.saturation == b.saturation and a.notes == b.notes and a.jacobian_source == b.jacobian_source
    for p, q in zip(a.predicates, b.predicates, strict=True):
        assert (p.h_expr, p.grad_h_expr, p.alpha_expr, p.alpha_auto) == (q.h_expr, q.grad_h_expr,
                                                                         q.alpha_expr, q.alpha_auto)
    assert [k.constraint for k in a.initial] == [k.constraint for k in b.initial]
    X = np.random.default_rng(0).uniform(-0.3, 0.3, (50, a.n))
    assert np.array_equal(a.f_cl(X), b.f_cl(X)) and np.array_equal(a.jac_f_cl(X), b.jac_f_cl(X))
    for p, q in zip(a.predicates, b.predicates):
        for fn in ("h", "grad_h"):
            assert np.array_equal(getattr(p, fn)(X), getattr(q, fn)(X), equal_nan=True)
        assert np.array_equal(p.alpha(X[:, 0]), q.alpha(X[:, 0]))
    for p, q in zip(a.initial, b.initial):
        assert np.array_equal(p.g(X), q.g(X))


SPECS = [
    "examples/segway.stl",
    "examples/double_integrator.stl",        # saturated LQR: saturation slopes
    "examples/single_integrator.stl",
    ("model segway\npredicate mu = 0.3 - abs(theta) >= 0\nalpha mu = 2*h\n"
     "initial norm(x, v) <= 0.02\ninitial theta in [-0.01, 0.01]\nspec = G[0,1] mu & F[0,1] (x >= -1)\n"),
]


@pytest.mark.parametrize("spec", SPECS)
def test_cached_kernels_equal_compiled_ones(cache_dir, spec, monkeypatch):
    from stlc.symbolic import emit

    spec = str(ROOT / spec) if spec.endswith(".stl") else spec
    cold = load_task(spec, cache=True)
    assert len(_entries(cache_dir, "kernels")) == 1

    def no_sympy(*a, **k):
        raise AssertionError("compiled with sympy despite a cached entry")

    monkeypatch.setattr(emit, "compile_kernels", no_sympy)
    warm = load_task(spec, cache=True)
    monkeypatch.undo()
    _same_kernels(warm.kernels, emit.compile_kernels(cold.model, cold.spec))
    _same_kernels(warm.kernels, cold.kernels)


def test_cached_kernels_of_a_python_model(cache_dir, monkeypatch):
    from stlc.model.registry import load_model
    from stlc.spec import parse_spec
    from stlc.symbolic import emit

    model = load_model(f"{DATA / 'pymodel.py'}:PENDULUM")
    spec = parse_spec("predicate p = 0.4 - abs(theta) >= 0\nspec = G[0,1] p\n", model.signature())
    cold = cached_kernels(model, spec)
    monkeypatch.setattr(emit, "compile_kernels", None)
    warm = cached_kernels(model, spec)
    monkeypatch.undo()
    _same_kernels(warm, cold)
    assert warm.jacobian_source == "user"


def _variant(**change):
    model, spec = DECAY, SPEC
    for old, new in change.get("model", ()):
        assert old in model
        model = model.replace(old, new)
    for old, new in change.get("spec", ()):
        assert old in spec
        spec = spec.replace(old, new)
    return model, spec


CHANGES = {
    "a model parameter": {"model": [("a: 1.0", "a: 1.25")]},
    "a dynamics constant": {"model": [("0.1*y", "0.2*y")]},
    "a predicate constant": {"spec": [("1 - x", "1.5 - x")]},
    "a strict predicate": {"spec": [("1 - x >= 0", "1 - x > 0")]},
    "an alpha line": {"spec": [("spec =", "alpha mu = 3*h\nspec =")]},
    "an initial constraint": {"spec": [("spec =", "initial norm(x, y) <= 0.4\nspec =")]},
}


def test_kernel_key_is_content_not_file_names(cache_dir, tmp_path):
    model, spec = _variant()
    for i in (1, 2):
        d = tmp_path / f"copy{i}"
        d.mkdir()
        (d / "m.yaml").write_text(model)
        (d / "task.stl").write_text("# a comment and another layout\n\n" * i + spec)
        load_task(str(d / "task.stl"), str(d / "m.yaml"), cache=True)
    assert len(_entries(cache_dir, "kernels")) == 1


@pytest.mark.parametrize("what", sorted(CHANGES))
def test_a_changed_input_misses_the_kernel_cache(cache_dir, what):
    base = load_task(_variant()[1], model_from_text(_variant()[0]), cache=True)
    model, spec = _variant(**CHANGES[what])
    changed = load_task(spec, model_from_text(model), cache=True)
    assert len(_entries(cache_dir, "kernels")) == 2
    assert changed.kernels.source != base.kernels.source or changed.kernels.predicates != base.kernels.predicates


def test_a_tampered_kernel_entry_is_recompiled_and_rewritten(cache_dir):
    model, spec = _variant()
    load_task(spec, model_from_text(model), cache=True)
    (name,) = _entries(cache_dir, "kernels")
    s = cache.open_store()
    k = name.split("-", 1)[1]
    rec = s.get_json("kernels", k)
    rec["source"] = rec["source"].replace("def f_cl", "def f_cl_renamed")     # sha256 no longer fits
    s.put_json("kernels", k, rec)
    task = load_task(spec, model_from_text(model), cache=True)
    assert "def f_cl(" in task.kernels.source
    assert s.get_json("kernels", k)["source"] == task.kernels.source


# --------------------------------------------------------------------------- workers


def test_workers_rebuild_kernels_from_the_shipped_source(monkeypatch):
    """The recipe carries the generated source; rebuilding it compiles no sympy and gives the
    same kernels (the parallel tests check the results on real pools)."""
    import stlc.task as T
    from stlc.symbolic import emit

    task = load_task(str(ROOT / "examples" / "double_integrator.stl"))
    recipe = T.task_recipe(task)
    assert task.kernels.source.encode() in recipe
    monkeypatch.setattr(emit, "compile_kernels", None)
    monkeypatch.setattr(T, "_REBUILT", None)
    rebuilt = T.task_from_recipe(recipe)
    _same_kernels(rebuilt.kernels, task.kernels)
    assert np.array_equal(rebuilt.domain.lo, task.domain.lo)
    assert np.array_equal(rebuilt.initial.box.hi, task.initial.box.hi)


def test_workers_reimport_a_python_model(monkeypatch):
    import stlc.task as T

    spec = "predicate p = 0.4 - abs(theta) >= 0\ninitial theta in [-0.1, 0.1]\nspec = G[0,1] p\n"
    task = load_task(spec, f"{DATA / 'pymodel.py'}:PENDULUM")
    monkeypatch.setattr(T, "_REBUILT", None)
    rebuilt = T.task_from_recipe(T.task_recipe(task))
    assert rebuilt.model.kind == "python" and rebuilt.kernels.jacobian_source == "user"
    _same_kernels(rebuilt.kernels, task.kernels)


# --------------------------------------------------------------------------- the bounds


def _certify(model_text=DECAY, spec=SPEC, **kw):
    return stlc.certify(spec, model_from_text(model_text), **{**FAST, **kw}).to_json()


def test_a_warm_certificate_equals_a_cold_one_and_runs_no_method(cache_dir, monkeypatch):
    import stlc.certify.context as C

    cold = _certify()
    assert _entries(cache_dir, "certify")
    uncached = _certify(cache=False)

    def no_run(self, method, conj):
        return self.cached(("method", method.name, conj.formula), _fail, persist=True)

    def _fail():
        raise AssertionError("a method ran although its result is on disk")

    monkeypatch.setattr(C.Context, "run_method", no_run)
    warm = _certify()
    assert _same(warm, cold) and _same(uncached, cold)
    assert cold["delta"] is not None and cold["verdict"] == "certified"


def test_check_end_to_end_warm_equals_cold(cache_dir):
    kw = dict(trials=30, falsify_evaluations=600)
    cold = stlc.check(SPEC, model_from_text(DECAY), **FAST, **kw).to_json()
    warm = stlc.check(SPEC, model_from_text(DECAY), **FAST, **kw).to_json()
    assert _same(warm, cold)
    assert _entries(cache_dir, "kernels") and _entries(cache_dir, "certify")


def test_a_warm_check_reruns_no_monte_carlo_and_no_falsifier(cache_dir, monkeypatch):
    """Monte Carlo and the falsifier are deterministic: a warm run reads them back (with their
    elapsed time the read's), and a change of their inputs (trials, seed) misses."""
    import stlc.validate as V

    kw = dict(trials=30, falsify_evaluations=600)
    cold = stlc.check(SPEC, model_from_text(DECAY), **FAST, **kw).to_json()
    assert _entries(cache_dir, "validation") and _entries(cache_dir, "falsification")

    def boom(*a, **k):
        raise AssertionError("recomputed although cached")

    with monkeypatch.context() as m:
        m.setattr(V, "validate", boom)
        m.setattr(V, "falsify", boom)
        warm = stlc.check(SPEC, model_from_text(DECAY), **FAST, **kw).to_json()
    assert _same(warm, cold)
    assert warm["falsification"]["elapsed_s"] < 1.0
    other = stlc.check(SPEC, model_from_text(DECAY), **FAST, trials=31, falsify_evaluations=600, seed=1).to_json()
    fresh = stlc.check(SPEC, model_from_text(DECAY), **FAST, trials=31, falsify_evaluations=600, seed=1,
                       cache=False).to_json()
    assert _same(other, fresh) and other["validation"]["trials"] == 31
    assert len(_entries(cache_dir, "validation")) == 2 and len(_entries(cache_dir, "falsification")) == 2


def test_a_falsifier_stopped_by_its_time_cap_is_not_kept(cache_dir, monkeypatch):
    import stlc.validate as V

    real = V.falsify

    def capped(*a, **k):
        return {**real(*a, **k), "stopped": "budget"}

    monkeypatch.setattr(V, "falsify", capped)
    stlc.check(SPEC, model_from_text(DECAY), **FAST, trials=0, falsify_evaluations=300)
    assert not _entries(cache_dir, "falsification")


@pytest.mark.parametrize("damage", ["truncate", "garbage"])
def test_damaged_entries_of_a_run_are_rebuilt_not_crashed_on(cache_dir, damage):
    """Every entry of a cold run (kernels and bounds) damaged on disk: the next run reads
    none of them, gives the cold run's certificate and writes them whole again."""
    cold = _certify()
    files = sorted((cache_dir / f"v{cache.LAYOUT}").glob("*-*"))
    assert any(p.name.startswith("certify-") for p in files) and any(p.name.startswith("kernels-") for p in files)
    for p in files:
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"\x00garbage" * 7)
    again = _certify()
    assert _same(again, cold)
    s = cache.open_store()
    for p in files:
        kind, k = p.name.split("-", 1)
        assert s.get(kind, k) is not None, f"{p.name} was not rewritten"


@pytest.mark.parametrize("what", sorted(CHANGES) + ["an option (cells)", "an option (dt)", "the stlc version"])
def test_a_changed_input_misses_the_bounds_cache(cache_dir, what, monkeypatch):
    base = _certify()
    n0 = len(_entries(cache_dir, "certify"))
    assert n0 > 0
    if what.startswith("an option"):
        kw = {"cells": 5} if "cells" in what else {"dt": 0.02}
        changed = _certify(**kw)
        fresh = _certify(**kw, cache=False)
    elif what == "the stlc version":
        import stlc._version as V

        monkeypatch.setattr(cache, "_FINGERPRINT", None)
        monkeypatch.setattr(V, "__version__", "99.0")
        changed = _certify()
        fresh = _certify(cache=False)
    else:
        model, spec = _variant(**CHANGES[what])
        changed = _certify(model, spec)
        fresh = _certify(model, spec, cache=False)
    # the changed run hits no entry of the base run: it writes as many new entries as it writes
    # into an empty cache (what it computes may differ: a method the base ran may be dominated)
    written = _entries(cache_dir, "certify")
    alone_dir = cache_dir.parent / "alone"
    monkeypatch.setenv(cache.ENV_DIR, str(alone_dir))
    if what.startswith("an option"):
        _certify(**kw)
    elif what == "the stlc version":
        _certify()
    else:
        _certify(model, spec)
    assert len(written) - n0 == len(_entries(alone_dir, "certify")) > 0
    assert _same(changed, fresh)
    if what != "the stlc version":
        assert not _same(changed, base) or what == "a strict predicate"


# slow: certify twice, then check, simulate and falsify with --no-cache (~1.5 s idle); the other cache tests
# stay fast
@pytest.mark.slow
def test_no_cache_reads_and_writes_nothing(cache_dir, tmp_path):
    from stlc.cli import main

    spec = tmp_path / "t.stl"
    spec.write_text("model double_integrator\n" + "predicate stay = 1 - p^2 >= 0\n"
                    "initial p in [-0.2, 0.2]\ninitial v in [-0.2, 0.2]\nspec = G[0.5,1] stay\n")
    assert main(["certify", str(spec), "--cells", "3", "--resolution", "7", "--quiet", "--no-cache"]) in (0, 1)
    assert not cache_dir.exists()
    assert main(["certify", str(spec), "--cells", "3", "--resolution", "7", "--quiet"]) in (0, 1)
    assert _entries(cache_dir, "kernels") and _entries(cache_dir, "certify")
    for cmd in ("check", "simulate", "falsify"):
        from stlc.cli import build_parser

        args = build_parser().parse_args([cmd, str(spec), "--no-cache"])
        assert args.cache is False


def test_the_api_checks_the_cache_option(cache_dir):
    with pytest.raises(stlc.StlcError, match="cache"):
        stlc.check(SPEC, model_from_text(DECAY), cache="yes")
    with pytest.raises(stlc.StlcError, match="cache"):
        stlc.api.validate(SPEC, model_from_text(DECAY), cache=1, delta=0.1, trials=4)


def test_python_models_are_never_cached_across_runs(cache_dir):
    spec = "predicate p = 0.4 - abs(theta) >= 0\ninitial theta in [-0.05, 0.05]\nspec = G[0,1] p\n"
    stlc.certify(spec, f"{DATA / 'pymodel.py'}:PENDULUM", cells=3, resolution=7)
    assert not _entries(cache_dir, "certify")      # its f_cl is code no key can see
    assert _entries(cache_dir, "kernels")           # the predicates' kernels are data


# --------------------------------------------------------------------------- the seam


def _ctx(task, **kw):
    from stlc.certify.context import CertifyOptions, Context

    return Context.make(task, CertifyOptions(cache=True, **kw))


def test_cached_values_are_bound_to_this_run_and_verified(cache_dir):
    model, spec = _variant()
    task = load_task(spec, model_from_text(model))
    built = []

    def build():
        built.append(1)
        return {"f": task.kernels.f_cl, "h": task.kernels.predicates[0].h, "task": task, "x": np.arange(3.0)}

    v1 = _ctx(task).cached(("probe", task.spec.formula), build, persist=True)
    other = load_task(spec, model_from_text(model))          # another run: new objects, same content
    v2 = _ctx(other).cached(("probe", other.spec.formula), build, persist=True)
    assert built == [1]
    assert v2["f"] is other.kernels.f_cl and v2["h"] is other.kernels.predicates[0].h and v2["task"] is other
    assert np.array_equal(v2["x"], v1["x"])
    # a value that fails its verification is rebuilt (and rewritten)
    v3 = _ctx(other).cached(("probe", other.spec.formula), build, persist=True, verify=lambda v: False)
    assert built == [1, 1] and v3["task"] is task
    # without persist, or without a store, nothing is read from disk
    _ctx(other).cached(("probe", other.spec.formula), build)
    from stlc.certify.context import CertifyOptions, Context

    Context.make(other, CertifyOptions()).cached(("probe", other.spec.formula), build, persist=True)
    assert built == [1, 1, 1, 1]


def test_an_unpicklable_value_is_returned_and_not_kept(cache_dir):
    model, spec = _variant()
    task = load_task(spec, model_from_text(model))
    v = _ctx(task).cached("lambda", lambda: (lambda x: x), persist=True)
    assert v(3) == 3 and not _entries(cache_dir, "certify")


def test_keys_with_ir_are_stable_across_runs(cache_dir):
    model, spec = _variant()
    a = _ctx(load_task(spec, model_from_text(model)))
    b = _ctx(load_task("# another file\n" + spec, model_from_text(model)))
    assert a._disk_key(("nominal", a.task.spec.formula)) == b._disk_key(("nominal", b.task.spec.formula))
    c = _ctx(load_task(spec, model_from_text(model)), cells=7)
    assert a._disk_key("rates") != c._disk_key("rates")
    assert a._disk_key(("x", object())) is None


def test_a_cached_tube_result_is_re_proved_before_it_is_used():
    """The linearised and paved methods re-prove a result read from disk: the true result is
    accepted, one whose δ was inflated (a stale or tampered entry) is rejected, and so is a
    paving whose cells no longer tile X₀."""
    from dataclasses import replace

    from stlc.certify import CertifyOptions
    from stlc.certify.context import Context
    from stlc.certify.methods import by_name
    from stlc.spec.fragments import classify
    from stlc.task import load_task

    task = load_task("model double_integrator\ninitial p in [-0.2, 0.2]\ninitial v in [-0.2, 0.2]\n"
                     "spec = G[2,3] (0.5 - abs(p) >= 0)\n")
    from stlc.certify.paving import PavingOptions

    ctx = Context.make(task, CertifyOptions(methods=("linearised", "paved"), cache=False,
                                            paving=PavingOptions(max_cells=4, refine_cells=1)))
    (conj,) = classify(task.spec.formula)
    for name in ("linearised", "paved"):
        m = by_name(name)
        res = m.run(conj, ctx)
        assert res.value is not None and m.verify(res, conj, ctx)
        assert not m.verify(replace(res, value=res.value * 1.5), conj, ctx)
    res = by_name("paved").run(conj, ctx)
    cells = [dict(c) for c in res.evidence.cells]
    cells[0] = {**cells[0], "box": {k: [a, (a + b) / 2] for k, (a, b) in cells[0]["box"].items()}}
    assert not by_name("paved").verify(replace(res, evidence=replace(res.evidence, cells=cells)), conj, ctx)


LQR = ("name: lqr_di\nstates:\n  - {name: p, min: -1, max: 1}\n  - {name: v, min: -1, max: 1}\n"
       "inputs:\n  - {name: u}\ndynamics:\n  p: v\n  v: u\ncontroller:\n  type: lqr\n  Q: [1, 1]\n  R: [1]\n")
LQR_SPEC = "predicate stay = 1 - p^2 >= 0\ninitial p in [-0.1, 0.1]\ninitial v in [-0.1, 0.1]\nspec = G[0,1] stay\n"


def _lqr_task(tmp_path, model_text, cache_on):
    (tmp_path / "m.yaml").write_text(model_text)
    (tmp_path / "t.stl").write_text(LQR_SPEC)
    return load_task(str(tmp_path / "t.stl"), str(tmp_path / "m.yaml"), cache=cache_on)


def test_the_controller_design_is_kept_by_content(cache_dir, tmp_path):
    """The model's Jacobians and Riccati solution come from the cache on a second load, and a
    changed model (R = 1 → 4) computes its own: never the stale gains."""
    import numpy as np

    first = _lqr_task(tmp_path, LQR, True).model.controller
    n1 = len(_entries(cache_dir, "model"))
    assert n1 >= 3                      # the Jacobian, the residual and the CARE at least
    again = _lqr_task(tmp_path, LQR, True).model.controller
    assert len(_entries(cache_dir, "model")) == n1
    assert np.array_equal(np.asarray(again.K), np.asarray(first.K))
    # the closed form of the CARE for Q = I, R = 1: K = [1, √3]
    assert np.allclose(np.asarray(first.K), [[1.0, 3 ** 0.5]], rtol=1e-12)
    changed = _lqr_task(tmp_path, LQR.replace("R: [1]", "R: [4]"), True).model.controller
    fresh = _lqr_task(tmp_path, LQR.replace("R: [1]", "R: [4]"), False).model.controller
    assert len(_entries(cache_dir, "model")) > n1
    assert np.array_equal(np.asarray(changed.K), np.asarray(fresh.K))
    assert not np.allclose(np.asarray(changed.K), np.asarray(first.K))


def test_a_model_loaded_without_the_cache_writes_nothing(cache_dir, tmp_path):
    _lqr_task(tmp_path, LQR, False)
    assert not _entries(cache_dir, "model")


@pytest.mark.slow   # two whole checks in subprocesses (~6 s idle)
def test_a_warm_check_needs_neither_sympy_nor_scipy(cache_dir, tmp_path):
    """Kernels, controller design, bounds, Monte Carlo, the phase plane and the falsifier all come
    from the cache on a warm run: it imports neither sympy nor scipy (their import alone is
    about 0.5 s), and its certificate is the cold one's."""
    import json
    import subprocess
    import sys

    (tmp_path / "m.yaml").write_text(LQR)
    (tmp_path / "t.stl").write_text(LQR_SPEC)
    probe = ("import sys, json; from stlc.cli import main\n"
             "rc = main(['check', sys.argv[1], '--model', sys.argv[2], '--json', sys.argv[3], '--quiet',"
             " '--trials', '50', '--falsify-evaluations', '300'])\n"
             "print(json.dumps({'rc': rc, 'heavy': [m for m in ('sympy', 'scipy') if m in sys.modules]}))\n")
    runs = []
    for name in ("cold", "warm"):
        out = subprocess.run([sys.executable, "-c", probe, str(tmp_path / "t.stl"), str(tmp_path / "m.yaml"),
                              str(tmp_path / f"{name}.json")], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0]["heavy"]                      # the cold run compiled with sympy
    assert runs[1]["heavy"] == [], runs[1]
    cold, warm = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("cold", "warm"))
    assert cold.pop("command").endswith("cold.json") and warm.pop("command").endswith("warm.json")
    assert _scrub(cold) == _scrub(warm)
