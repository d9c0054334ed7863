"""stlc check end to end: exit codes, the JSON schema, gold certificates, the Python API.

Gold files hold the certificate JSON with timings, versions and the command scrubbed and floats
rounded to 9 significant digits; on a mismatch the actual output is written next to the gold
file (``*.actual.json``) for inspection.  ``STLC_UPDATE_GOLD=1`` rewrites the gold files.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import stlc
from stlc.cli import main
from stlc.errors import UsageError

ROOT = Path(__file__).resolve().parent.parent
GOLD = Path(__file__).parent / "golden" / "check"
SCHEMA = json.loads((ROOT / "stlc" / "schema" / "certificate-2.json").read_text())

DECAY = """name: decay2
description: "x' = -x in the plane <script>alert(1)</script>"
states:
  - {name: x1, min: -2.0, max: 2.0}
  - {name: x2, min: -2.0, max: 2.0}
dynamics:
  x1: -x1
  x2: -x2
"""

FAST = ["--trials", "100", "--no-falsify", "--cells", "16", "--resolution", "21"]


def _validate_schema(doc):
    import jsonschema

    jsonschema.validate(doc, SCHEMA)


def _scrub(x):
    if isinstance(x, dict):
        return {k: _scrub(v) for k, v in x.items()
                if k not in ("timings", "versions", "command", "bounds_timings", "time_s",
                             "estimate_time_s", "elapsed_s", "spec_file", "source")}
    if isinstance(x, list):
        return [_scrub(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.9g}")
    return x


@pytest.fixture
def decay_model(tmp_path):
    p = tmp_path / "decay.yaml"
    p.write_text(DECAY)
    return p


def _spec(tmp_path, body: str, name: str = "task.stl") -> Path:
    p = tmp_path / name
    p.write_text(body)
    return p


def test_exit_0_when_certified_and_bar_met(tmp_path, decay_model, capsys):
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.5, 0.5]\n"
                           "initial x2 in [-0.5, 0.5]\nrequire delta >= 0.5\nspec = G[0,2] p\n")
    out_json = tmp_path / "c.json"
    junit = tmp_path / "c.xml"
    rc = main(["check", str(spec), "--model", str(decay_model), "--json", str(out_json),
               "--junit", str(junit), *FAST])
    out = capsys.readouterr().out
    assert rc == 0, out
    doc = json.loads(out_json.read_text())
    _validate_schema(doc)
    assert doc["verdict"] == "certified" and doc["meets_requirement"] is True
    assert 0.5 <= doc["delta"] <= 1.0
    assert doc["validation"]["trials"] == 100 and doc["validation"]["satisfied"] == 100
    assert "CERTIFIED" in out
    import xml.etree.ElementTree as ET
    suite = ET.parse(junit).getroot()
    assert suite.find(".//failure") is None


@pytest.mark.slow  # a whole check (~1.5 s idle); exit 1 is also test_exit_1_not_certified's
def test_exit_1_below_the_bar(tmp_path, decay_model):
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.5, 0.5]\n"
                           "initial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    assert main(["check", str(spec), "--model", str(decay_model), "--require", "5", *FAST]) == 1


def test_exit_1_not_certified(tmp_path, decay_model, capsys):
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\nspec = G[0,2] p\n")  # X₀ = X
    out_json = tmp_path / "c.json"
    rc = main(["check", str(spec), "--model", str(decay_model), "--json", str(out_json), *FAST])
    assert rc == 1
    doc = json.loads(out_json.read_text())
    _validate_schema(doc)
    assert doc["verdict"] == "not_certified" and doc["delta"] is None and doc["reason"]


@pytest.mark.slow  # a whole check whose Monte Carlo and falsifier must contradict the claim (~2 s idle)
def test_exit_1_unsound_when_contradicted(tmp_path, decay_model, monkeypatch):
    """A deliberately broken certificate (the bound is inflated past the true radius 1)."""
    import stlc.certify as C

    real = C.certify_task

    def broken(task, opts=None, progress=None):
        r = real(task, opts, progress=progress)
        import dataclasses
        return dataclasses.replace(r, delta=1.5)

    monkeypatch.setattr(C, "certify_task", broken)
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.7, 0.7]\n"
                           "initial x2 in [-0.7, 0.7]\nspec = G[0,2] p\n")
    out_json = tmp_path / "c.json"
    rc = main(["check", str(spec), "--model", str(decay_model), "--json", str(out_json),
               "--trials", "200", "--falsify-budget", "5", "--cells", "16", "--resolution", "21"])
    assert rc == 1
    doc = json.loads(out_json.read_text())
    assert doc["verdict"] == "unsound"
    assert "contradicted" in doc["reason"]
    assert doc["falsification"]["counterexample"] is not None


def test_exit_2_input_errors(tmp_path, decay_model, capsys):
    bad = _spec(tmp_path, "predicate p = x1 >= \nspec = G[0,1] p\n", "bad.stl")
    assert main(["check", str(bad), "--model", str(decay_model)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:1:" in err and "Traceback" not in err
    assert main(["check", str(tmp_path / "missing.stl"), "--model", str(decay_model)]) == 2
    ok = _spec(tmp_path, "predicate p = 1 - x1^2 >= 0\nspec = G[0,1] p\n")
    assert main(["check", str(ok), "--model", str(decay_model), "--json", str(tmp_path / "no" / "x.json")]) == 2
    assert main(["check", str(ok), "--model", str(decay_model), "--json", str(ok)]) == 2  # never overwrite input
    assert main(["check", str(ok)]) == 2  # no model
    assert main(["check", str(ok), "--model", "segwya"]) == 2
    assert main(["check", str(ok), "--model", str(decay_model), "--trials", "-1"]) == 2


def test_exit_3_internal_error(tmp_path, decay_model, monkeypatch, capsys):
    import stlc.pipeline as P

    def boom(*a, **k):
        raise RuntimeError("kaboom")

    monkeypatch.setattr(P, "_run_check", boom)
    ok = _spec(tmp_path, "predicate p = 1 - x1^2 >= 0\nspec = G[0,1] p\n")
    assert main(["check", str(ok), "--model", str(decay_model)]) == 3
    err = capsys.readouterr().err
    assert "internal error" in err and "Traceback" not in err
    assert main(["check", str(ok), "--model", str(decay_model), "--debug"]) == 3
    assert "Traceback" in capsys.readouterr().err


# slow: a whole check and two reports with every figure (~1 s idle); byte-identical rendering is also
# test_report's
@pytest.mark.slow
def test_report_rerenders_saved_certificate(tmp_path, decay_model):
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.5, 0.5]\n"
                           "initial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    cj, h1, h2 = tmp_path / "c.json", tmp_path / "a.html", tmp_path / "b.html"
    assert main(["check", str(spec), "--model", str(decay_model), "--json", str(cj), "--report", str(h1), *FAST]) == 0
    assert main(["report", str(cj), "--report", str(h2)]) == 0
    a, b = h1.read_text(), h2.read_text()
    assert a == b                       # a report is a pure function of the certificate
    assert "<script>alert(1)</script>" not in a and "&lt;script&gt;" in a


# slow: a whole check through the Python API (~1 s idle); test_exit_0_when_certified_and_bar_met is the same
# check through the CLI
@pytest.mark.slow
def test_python_api_three_lines(tmp_path, decay_model):
    spec = _spec(tmp_path, "predicate p = 1 - x1^2 - x2^2 >= 0\ninitial x1 in [-0.5, 0.5]\n"
                           "initial x2 in [-0.5, 0.5]\nspec = G[0,2] p\n")
    cert = stlc.check(str(spec), model=str(decay_model), trials=50, falsify=False, cells=16, resolution=21)
    assert cert.verdict == "certified" and cert.delta > 0.5
    assert cert.to_json()["schema"] == "stlc.certificate/2"
    with pytest.raises(UsageError):
        stlc.check(str(spec), model=str(decay_model), trails=10)


@pytest.mark.slow   # two thorough checks (~6 s and ~10 s idle)
@pytest.mark.parametrize("name", ["single_integrator", "double_integrator"])
def test_gold_certificates(name):
    # thorough: every method's value is pinned, also those that cannot change δᵀ (the decisive
    # schedule's δᵀ equals the thorough one: tests/test_schedule.py)
    cert = stlc.check(str(ROOT / "examples" / f"{name}.stl"), trials=100, falsify=False, thorough=True)
    doc = cert.to_json()
    _validate_schema(doc)
    actual = _scrub(doc)
    gold_path = GOLD / f"{name}.json"
    if os.environ.get("STLC_UPDATE_GOLD"):
        GOLD.mkdir(parents=True, exist_ok=True)
        gold_path.write_text(json.dumps(actual, indent=1, sort_keys=True) + "\n")
    gold = json.loads(gold_path.read_text())
    if actual != gold:
        (GOLD / f"{name}.actual.json").write_text(json.dumps(actual, indent=1, sort_keys=True) + "\n")
    assert actual == gold, f"certificate differs from {gold_path}; see {name}.actual.json"


def test_parse_and_compile_time_of_a_preloaded_task_is_its_load_time():
    """The command line loads the task before the work (to check the inputs), then runs the
    pipeline on it: the certificate's parse+compile time is the load's, not ~0."""
    from stlc.pipeline import CheckOptions, run_check
    from stlc.task import load_task

    task = load_task(str(ROOT / "examples" / "single_integrator.stl"))
    assert task.load_s is not None and task.load_s > 0
    cert = run_check(task, None, CheckOptions(trials=20, falsify=False, cells_budget=1))
    assert cert.to_json()["timings"]["parse+compile"] == task.load_s
