"""The bounds-method protocol: the registry, typed evidence, the composition, the schema."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

import stlc
from stlc.certify import methods as M
from stlc.certify.protocol import PAPER, SOUND
from stlc.results import EVIDENCE_KINDS, Evidence

ROOT = Path(__file__).resolve().parent.parent
SCHEMA2 = json.loads((ROOT / "stlc" / "schema" / "certificate-2.json").read_text())


def test_registry_holds_one_method_per_module_with_the_protocol():
    names = [m.name for m in M.REGISTRY]
    assert len(names) == len(set(names))
    for m in M.REGISTRY:
        assert m.role in (SOUND, PAPER) and m.theorem and callable(m.applies) and callable(m.run)
        assert M.by_name(m.name) is m


def test_every_evidence_kind_is_documented_in_the_schema_with_its_fields():
    defs = SCHEMA2["definitions"]
    documented = {k.removeprefix("evidence_") for k in defs if k.startswith("evidence_")}
    assert documented == set(EVIDENCE_KINDS)
    for kind, cls in EVIDENCE_KINDS.items():
        props = set(defs["evidence_" + kind]["properties"])
        assert props == {"kind"} | {f.name for f in dataclasses.fields(cls)}, kind
        assert defs["evidence_" + kind]["description"]


@pytest.mark.parametrize("kind", sorted(EVIDENCE_KINDS))
def test_evidence_round_trips_through_json(kind):
    cls = EVIDENCE_KINDS[kind]
    ev = cls()
    d = ev.to_json()
    assert d["kind"] == kind
    assert Evidence.from_json(d) == ev
    with pytest.raises(ValueError, match="unknown evidence kind"):
        Evidence.from_json({"kind": "no such kind"})


#: the examples whose certification costs more than about a second run with the slow tests
SLOW_EXAMPLES = {"segway.stl", "segway_paper.stl", "double_integrator.stl", "duffing.stl", "vanderpol.stl",
                 "pendulum_reach.stl", "matched.stl", "single_integrator.stl"}


@pytest.mark.parametrize("example", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_EXAMPLES else n
                                     for n in sorted(p.name for p in (ROOT / "examples").glob("*.stl"))])
def test_every_example_certificate_validates_against_the_schema(example):
    jsonschema = pytest.importorskip("jsonschema")
    cert = stlc.certify(str(ROOT / "examples" / example), resolution=7, cells=2)
    doc = cert.to_json()
    jsonschema.validate(doc, SCHEMA2)
    for c in doc["conjuncts"]:
        names = [m["method"] for m in c["methods"]]
        assert names == [m.name for m in M.REGISTRY]
        chosen = [m for m in c["methods"] if m["status"] == "chosen"]
        assert len(chosen) <= 1
        if c["certified"] is not None or c["unbounded"]:
            assert len(chosen) == 1 and chosen[0]["role"] == "sound"
            assert not [a for a in chosen[0]["assumptions"] if a["status"] == "violated"]
        if chosen and not c["unbounded"]:
            assert chosen[0]["value"] == c["certified"]
        paper = "delta0_paper" if c["fragment"] == "delta0" else "delta1_paper"
        got = [m for m in c["methods"] if m["method"] == paper]
        if c["fragment"] != "monitor-only" and got and got[0]["skipped"] is None:
            assert got[0]["value"] == c["paper"]


def test_options_are_never_mutated():
    from stlc.certify import CertifyOptions, Delta0Options, Delta1Options, certify_task
    from stlc.task import load_task

    d0, d1 = Delta0Options(), Delta1Options()
    before = (dataclasses.asdict(d0), {k: v for k, v in vars(d1).items()})
    task = load_task(ROOT / "examples" / "single_integrator.stl")
    # every stage that takes these options runs; the paving (which takes none of them) does not
    certify_task(task, CertifyOptions(resolution=7, cells=2, dt=0.02, delta0=d0, delta1=d1, paving=False))
    assert (dataclasses.asdict(d0), {k: v for k, v in vars(d1).items()}) == before
    with pytest.raises(dataclasses.FrozenInstanceError):
        CertifyOptions().resolution = 3


def test_stlc_certify_stays_callable_after_the_subpackage_is_imported():
    """Importing stlc.certify (the subpackage) binds the name on stlc to the module: the module
    forwards calls to the API function, so `stlc.certify(spec)` works in any order."""
    import importlib

    importlib.import_module("stlc.certify.compose")
    assert callable(stlc.certify)
    cert = stlc.certify(str(ROOT / "examples" / "single_integrator.stl"), resolution=7, cells=2, cells_budget=1)
    assert cert.verdict in ("certified", "not_certified") and cert.validation is None
