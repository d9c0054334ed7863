"""The decisive stage first (stlc/certify/compose.py ``schedule``): the methods that cannot change
Theorem 3's δᵀ are not computed, and are marked so; ``thorough`` computes them all; δᵀ, the
verdict and the reasons are the same either way.

The schedule's logic is tested on stand-in methods (values chosen per conjunct, every ordering and
outcome enumerated) against the obviously-correct reference, the thorough min-max; then on the
examples, whose δᵀ is pinned.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from dataclasses import dataclass
from pathlib import Path

import pytest

import stlc
from stlc.certify import compose
from stlc.certify import methods as M
from stlc.certify.context import CertifyOptions, Context
from stlc.certify.protocol import PAPER, SKIPPED, SOUND, MethodResult
from stlc.model.schema import model_from_text
from stlc.task import load_task

ROOT = Path(__file__).resolve().parent.parent

DECAY = "name: decay\nstates:\n  - {name: x, min: -5, max: 5}\ndynamics:\n  x: -x\n"
SPEC3 = ("predicate a = 1 - x >= 0\npredicate b = 2 - x >= 0\npredicate c = 3 - x >= 0\n"
         "initial x in [0, 0.5]\nspec = G[0,1] a & G[0,1] b & G[0,1] c\n")

UNB = "unbounded"       # a stand-in result: proves every δ
NONE = None             # a stand-in result: no value (fails)


@dataclass(frozen=True)
class _Stub:
    """A stand-in method: its result on conjunct i is ``table[i]``; it logs every run."""

    name: str
    role: str
    cost: int
    table: tuple
    log: list
    bound: tuple | None = None
    theorem: str = "stand-in"

    def applies(self, conj, ctx):
        return None

    def run(self, conj, ctx):
        i = _index(ctx, conj)
        self.log.append((self.name, i))
        v = self.table[i]
        if v == UNB:
            return MethodResult(self.name, self.role, self.theorem, unbounded=True)
        if v is None:
            return MethodResult(self.name, self.role, self.theorem, reason=f"{self.name} fails on {i}")
        return MethodResult(self.name, self.role, self.theorem, value=float(v))

    def dominated(self, conj, ctx, beat):
        b = None if self.bound is None else self.bound[_index(ctx, conj)]
        return f"this method cannot give more than {b:.6g}" if b is not None and b <= beat else None


def _index(ctx, conj) -> int:
    return [c.text for c in ctx._conjs].index(conj.text)


@pytest.fixture(scope="module")
def task3():
    return load_task(SPEC3, model_from_text(DECAY))


def _run(task, stubs, monkeypatch, *, thorough=False):
    from stlc.spec.fragments import classify

    monkeypatch.setattr(M, "REGISTRY", tuple(stubs))
    ctx = Context.make(task, CertifyOptions(thorough=thorough))
    conjs = classify(task.spec.formula)
    object.__setattr__(ctx, "_conjs", conjs)
    return conjs, compose.schedule(ctx, conjs)


def _reference(tables) -> float:
    """Theorem 3 over every method: min over conjuncts of the best value (+∞ unbounded, -∞ none)."""
    def v(x):
        return math.inf if x == UNB else -math.inf if x is None else x

    return min(max((v(t[i]) for t in tables), default=-math.inf) for i in range(len(tables[0])))


def _answer(slots) -> float:
    return min(compose.in_hand(s) for s in slots)


def test_the_bottleneck_conjunct_alone_runs_its_remaining_methods(task3, monkeypatch):
    log: list = []
    stubs = [_Stub("paper", PAPER, 1, (0.0, 0.0, 0.0), log),
             _Stub("fast", SOUND, 2, (0.5, 0.2, 0.9), log),
             _Stub("slow", SOUND, 3, (0.6, 0.3, 0.1), log)]
    conjs, slots = _run(task3, stubs, monkeypatch)
    # every paper estimate runs; then `fast` everywhere it is needed, `slow` on the bottlenecks only
    assert [x for x in log if x[0] == "paper"] == [("paper", 0), ("paper", 1), ("paper", 2)]
    assert ("slow", 1) in log and ("slow", 0) not in log and ("slow", 2) not in log
    assert _answer(slots) == pytest.approx(0.3) == _reference([s.table for s in stubs[1:]])
    skipped = slots[0][2]
    assert skipped.status == SKIPPED and skipped.skipped.startswith("not computed (dominated by δᵀ = 0.3")
    assert "conjunct 1" in skipped.skipped and conjs[1].text in skipped.skipped
    # thorough: everything, and the same answer
    log.clear()
    _, full = _run(task3, stubs, monkeypatch, thorough=True)
    assert len(log) == 9 and not any(r.status == SKIPPED for s in full for r in s)
    assert _answer(full) == _answer(slots)


def test_an_unbounded_conjunct_needs_nothing_more(task3, monkeypatch):
    log: list = []
    stubs = [_Stub("a", SOUND, 1, (UNB, 0.2, 0.3), log), _Stub("b", SOUND, 2, (0.9, 0.25, 0.1), log)]
    _, slots = _run(task3, stubs, monkeypatch)
    assert ("b", 0) not in log
    assert "another method proves every δ" in slots[0][1].skipped
    assert _answer(slots) == pytest.approx(0.25)


def test_every_uncertified_conjunct_runs_everything_and_says_why(task3, monkeypatch):
    log: list = []
    stubs = [_Stub("a", SOUND, 1, (None, None, 0.3), log), _Stub("b", SOUND, 2, (None, None, 0.1), log)]
    _, slots = _run(task3, stubs, monkeypatch)
    assert {("a", 0), ("b", 0), ("a", 1), ("b", 1)} <= set(log) and ("b", 2) not in log
    assert all(r.reason for r in slots[0] + slots[1])                  # each failure keeps its reason
    assert "is not certified" in slots[2][1].skipped
    assert _answer(slots) == -math.inf


def test_a_method_bounded_by_the_value_in_hand_is_not_computed(task3, monkeypatch):
    log: list = []
    stubs = [_Stub("a", SOUND, 1, (0.5, 0.5, 0.5), log),
             _Stub("b", SOUND, 2, (0.4, 0.7, 0.1), log, bound=(0.45, 0.8, 0.5))]
    _, slots = _run(task3, stubs, monkeypatch)
    # conjunct 0 is a bottleneck (tie at 0.5) but b can give at most 0.45 there: not computed;
    # so conjunct 0 is exhausted at 0.5 and δᵀ = 0.5
    assert ("b", 0) not in log
    assert slots[0][1].skipped.startswith("not computed (dominated by the value in hand δ = 0.5")
    assert "cannot give more than 0.45" in slots[0][1].skipped
    assert _answer(slots) == pytest.approx(0.5) == _reference([s.table for s in stubs])
    _, full = _run(task3, stubs, monkeypatch, thorough=True)
    assert _answer(full) == _answer(slots)


VALUES = (None, 0.1, 0.2, UNB)


def test_the_answer_is_the_thorough_answer_for_every_table(task3, monkeypatch):
    """Every outcome table of two sound methods on three conjuncts (and random ones of three
    methods, with sound upper bounds): the lazy δᵀ is the thorough min-max."""
    tables = list(itertools.product(VALUES, repeat=6))
    rng = random.Random(0)
    cases = [((t[:3], t[3:]), None) for t in tables]
    for _ in range(300):
        t = tuple(tuple(rng.choice(VALUES) for _ in range(3)) for _ in range(3))
        bounds = tuple(tuple(math.inf if v == UNB else (rng.choice([v, v + 0.05]) if v is not None else
                                                       rng.choice([0.0, 0.5]))
                             for v in row) for row in t)
        cases.append((t, bounds))
    for t, bounds in cases:
        log: list = []
        stubs = [_Stub(f"m{j}", SOUND, j, row, log, bound=None if bounds is None else bounds[j])
                 for j, row in enumerate(t)]
        _, slots = _run(task3, stubs, monkeypatch)
        assert _answer(slots) == _reference(t), (t, bounds)
        assert len(log) <= 3 * len(t)


# --------------------------------------------------------------------------- the examples


def _methods(doc):
    return [{m["method"]: m for m in c["methods"]} for c in doc["conjuncts"]]


# slow: two whole certifications of the double integrator, one thorough (~5 s idle);
# test_the_answer_is_the_thorough_answer_for_every_table stays fast
@pytest.mark.slow
def test_double_integrator_decisive_and_thorough_give_the_same_delta():
    spec = str(ROOT / "examples" / "double_integrator.stl")
    lazy = stlc.certify(spec, cache=False).to_json()
    full = stlc.certify(spec, cache=False, thorough=True).to_json()
    assert lazy["delta"] == full["delta"] == pytest.approx(0.22785448023497473, rel=1e-12, abs=0)
    assert lazy["verdict"] == full["verdict"] == "certified"
    lz, fu = _methods(lazy), _methods(full)
    # `G[2,3] settle` decides δᵀ (0.2279 by the paved tube): it runs everything it cannot rule
    # out; its polyline tubes are ruled out by their cheap ceiling (they fail at the 0.2045 of its
    # single tube, and the thorough run finds 0.054).  `G[0,3] stay` runs its cheaper methods
    # while it is the lowest in hand (0.2058 by its single tube), and once its paved tube lifts it
    # to 0.239 its δ⁰ region (cost 4) cannot change δᵀ
    assert fu[1]["polyline"]["status"] == "verified" and fu[1]["polyline"]["value"] < lz[1]["linearised"]["value"]
    assert lz[1]["polyline"]["status"] == "skipped"
    assert lz[1]["polyline"]["skipped"].startswith("not computed (dominated by the value in hand δ = 0.204473: "
                                                   "every polyline tube")
    assert lz[0]["paved"]["status"] == fu[0]["paved"]["status"] == "chosen"
    assert lz[0]["delta0_region"]["status"] == "skipped"
    assert lz[0]["delta0_region"]["skipped"].startswith("not computed (dominated by δᵀ = 0.227854 from conjunct 1")
    assert fu[0]["delta0_region"]["status"] == "verified" and fu[0]["delta0_region"]["value"] < full["delta"]
    assert lazy["conjuncts"][0]["certified"] == full["conjuncts"][0]["certified"]
    assert lazy["settings"]["thorough"] is False and full["settings"]["thorough"] is True


@pytest.mark.slow  # a whole certification of the double integrator and its report (~3 s idle)
def test_the_report_shows_what_was_not_computed(tmp_path):
    from stlc.report import view

    spec = str(ROOT / "examples" / "double_integrator.stl")
    doc = stlc.certify(spec, cache=False).to_json()
    rows = view.method_rows(doc["conjuncts"][0])
    by = {r["name"]: r for r in rows}
    assert by["delta0_region"]["not_computed"] and by["delta0_region"]["value"].startswith("not computed (dominated")
    assert by["paved"]["chosen"] and by["paved"]["value"] == view.num(doc["conjuncts"][0]["certified"])
    html = tmp_path / "r.html"
    from stlc.cli import main

    cj = tmp_path / "c.json"
    cj.write_text(json.dumps(doc))
    assert main(["report", str(cj), "--report", str(html)]) == 0
    text = html.read_text()
    assert "not computed (dominated by δᵀ = 0.227854 from conjunct 1" in text


@pytest.mark.slow
def test_segway_decisive_and_thorough_give_the_same_delta():
    spec = str(ROOT / "examples" / "segway.stl")
    lazy = stlc.certify(spec, cache=False).to_json()
    full = stlc.certify(spec, cache=False, thorough=True).to_json()
    assert lazy["delta"] == full["delta"] == pytest.approx(0.21040741717815398, rel=1e-12, abs=0)
    lz = _methods(lazy)
    assert lz[0]["polyline"]["status"] == "skipped"                     # F[0,2] mu1 does not decide
    # the paving's one cell, its tube step refined, beats the linearised tube it started from
    assert lz[1]["paved"]["status"] == "chosen" and lz[1]["linearised"]["status"] == "verified"
