"""A spec's `model` line: a bare name (built-in or entry point) or a YAML path relative to the
spec file, through `stlc parse`, `check`, `compile`, the IR path of `load_task` and `pytest
--stlc`; a Python model named in a spec is refused and never imported."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stlc.cli import main
from stlc.errors import SpecError, StlcError

ROOT = Path(__file__).resolve().parent.parent

DATA = Path(__file__).parent / "data" / "models"
DECAY = (DATA / "decay.yaml").read_text()
TASK = "predicate near = 1 - x >= 0\ninitial x in [-0.5, 0.5]\nrequire delta >= 0.1\nspec = G[0,1] near\n"


def _tree(tmp_path: Path, ref: str, model_at: str) -> Path:
    """tmp/specs/task.stl naming `ref`, with the model file written at tmp/<model_at>."""
    spec = tmp_path / "specs" / "task.stl"
    spec.parent.mkdir(parents=True, exist_ok=True)
    m = tmp_path / model_at
    m.parent.mkdir(parents=True, exist_ok=True)
    m.write_text(DECAY)
    spec.write_text(f"model {ref}\n" + TASK)
    return spec


@pytest.mark.parametrize("ref,model_at", [
    ("./decay.yaml", "specs/decay.yaml"),
    ("decay.yaml", "specs/decay.yaml"),
    ("../models/decay.yml", "models/decay.yml"),
    ("sub/decay.yaml", "specs/sub/decay.yaml"),
])
def test_relative_model_resolves_from_the_spec_folder(tmp_path, monkeypatch, capsys, ref, model_at):
    spec = _tree(tmp_path, ref, model_at)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)              # not the spec's folder: the path is relative to the spec
    rc = main(["parse", os.path.relpath(spec), "--json", "-"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["model"] == "decay" and doc["names_checked"] is True
    assert f"model {ref}\n" in doc["spec"]    # the canonical text keeps the reference as written


def test_check_with_relative_model_from_another_cwd(tmp_path, monkeypatch, capsys):
    spec = _tree(tmp_path, "./decay.yaml", "specs/decay.yaml")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    rc = main(["check", "../specs/task.stl", "--trials", "20", "--no-falsify", "--quiet",
               "--json", "cert.json"])
    assert rc == 0, capsys.readouterr().err
    cert = json.loads(Path("cert.json").read_text())
    assert cert["verdict"] == "certified" and cert["meets_requirement"] is True
    assert cert["model"]["name"] == "decay"
    assert cert["model"]["states"] == [{"name": "x", "min": -2.0, "max": 2.0, "unit": "m"}]
    assert cert["model"]["inputs"][0]["unit"] == "m/s"
    # u = -2x: the closed loop is dx/dt = -2x
    assert cert["model"]["controller"]["eigenvalues"] == [[-2.0, 0.0]]
    assert spec.exists()


def test_missing_model_file_is_a_located_error(tmp_path, monkeypatch, capsys):
    spec = tmp_path / "specs" / "task.stl"
    spec.parent.mkdir()
    spec.write_text("# a task\nmodel   ./nowhere.yaml\n" + TASK)
    monkeypatch.chdir(tmp_path)
    rc = main(["check", "specs/task.stl", "--trials", "0", "--no-falsify"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.splitlines()
    assert lines[0] == ("specs/task.stl:2:9: error: model file './nowhere.yaml' does not exist "
                        "(looked for specs/nowhere.yaml)")
    assert lines[1] == "    model   ./nowhere.yaml"
    assert lines[2] == "            " + "^" * len("./nowhere.yaml")
    assert lines[3].startswith("hint: a model path in a spec is relative to the spec file's folder")
    assert "Traceback" not in err


def test_folder_instead_of_model_file(tmp_path, capsys):
    (tmp_path / "m.yaml").mkdir()
    (tmp_path / "t.stl").write_text("model m.yaml\n" + TASK)
    assert main(["parse", str(tmp_path / "t.stl")]) == 2
    assert "is a folder, not a model file" in capsys.readouterr().err


def test_error_inside_the_model_points_into_the_model_file(tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text(DECAY.replace("x: u", "x: u + y"))
    (tmp_path / "t.stl").write_text("model ./bad.yaml\n" + TASK)
    assert main(["parse", str(tmp_path / "t.stl")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{tmp_path / 'bad.yaml'}:8:10: error: dynamics.x: unknown name 'y'"), err


@pytest.mark.parametrize("ref", ["evil.py:MODEL", "./evil.py:MODEL", "evil.py", "sub/evil.PY",
                                 "evil_pkg.module:MODEL"])
def test_python_model_in_a_spec_is_refused_and_never_imported(tmp_path, monkeypatch, capsys, ref):
    marker = tmp_path / "imported.txt"
    code = f"open({str(marker)!r}, 'w').write('ran')\nMODEL = None\n"
    (tmp_path / "evil.py").write_text(code)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "evil.PY").write_text(code)
    spec = tmp_path / "t.stl"
    spec.write_text(f"model {ref}\n" + TASK)
    monkeypatch.chdir(tmp_path)
    for argv in (["parse", "t.stl"], ["check", "t.stl", "--trials", "0", "--no-falsify"],
                 ["compile", "t.stl"], ["simulate", "t.stl", "--delta", "0.1"], ["certify", "t.stl"]):
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        assert err.startswith("t.stl:1:7: error: a spec cannot name a Python model"), err
        assert "hint: pass it on the command line instead, e.g. `stlc check SPEC --model" in err
    assert not marker.exists(), "a spec's model line imported Python code"


def test_python_model_refused_through_the_api(tmp_path):
    import stlc

    (tmp_path / "t.stl").write_text("model m.py:M\n" + TASK)
    with pytest.raises(SpecError, match="cannot name a Python model"):
        stlc.parse_spec(tmp_path / "t.stl")
    with pytest.raises(SpecError, match="cannot name a Python model"):
        stlc.check(str(tmp_path / "t.stl"), trials=0, falsify=False)


@pytest.mark.parametrize("ref", ["1", "decay.json", "./decay", "a.b"])
def test_neither_name_nor_yaml_path(tmp_path, capsys, ref):
    (tmp_path / "t.stl").write_text(f"model {ref}\n" + TASK)
    assert main(["parse", str(tmp_path / "t.stl")]) == 2
    err = capsys.readouterr().err
    assert f":1:7: error: '{ref}' is neither a model name nor a path to a YAML model file" in err
    assert "hint: write `model segway`" in err


def test_bare_name_is_never_a_file(tmp_path, monkeypatch, capsys):
    """`model segway` is the built-in even with a file called `segway` next to the spec or in the
    current folder; an unknown bare name is an error at the model line, not a file lookup."""
    (tmp_path / "segway").write_text(DECAY)
    (tmp_path / "decay").write_text(DECAY)
    (tmp_path / "t.stl").write_text("model segway\npredicate p = 0.3 - abs(theta) >= 0\nspec = G[0,1] p\n")
    (tmp_path / "u.stl").write_text("model decay\n" + TASK)
    monkeypatch.chdir(tmp_path)
    assert main(["parse", "t.stl", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == "segway"
    assert main(["parse", "u.stl"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("u.stl:1:7: error: unknown model 'decay'")
    assert "model ./my_model.yaml" in err


def test_cli_model_overrides_and_is_relative_to_cwd(tmp_path, monkeypatch, capsys):
    _tree(tmp_path, "./missing.yaml", "specs/decay.yaml")
    monkeypatch.chdir(tmp_path)
    # --model replaces the spec's (broken) model line; its path is relative to the current folder
    assert main(["parse", "specs/task.stl", "--model", "specs/decay.yaml", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == "decay"


def test_compile_resolves_the_relative_model(tmp_path, monkeypatch, capsys):
    _tree(tmp_path, "../models/decay.yaml", "models/decay.yaml")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert main(["compile", "../specs/task.stl", "-o", "k.py"]) == 0
    capsys.readouterr()
    ns: dict = {}
    exec(compile(Path("k.py").read_text(), "k.py", "exec"), ns)   # our own generated module
    import numpy as np

    np.testing.assert_allclose(ns["f_cl"](np.array([[0.25]])), [[-0.5]])


def test_load_task_from_ir_uses_the_spec_folder(tmp_path, monkeypatch):
    from stlc.api import resolve_spec
    from stlc.task import load_task

    spec_path = _tree(tmp_path, "./decay.yaml", "specs/decay.yaml")
    spec, _ = resolve_spec(spec_path)
    monkeypatch.chdir(tmp_path)
    task = load_task(spec)
    assert task.model.name == "decay" and task.model.states[0].unit == "m"


def test_spec_text_without_file_resolves_from_cwd(tmp_path, monkeypatch):
    from stlc.api import resolve_spec

    (tmp_path / "decay.yaml").write_text(DECAY)
    monkeypatch.chdir(tmp_path)
    _, model = resolve_spec("model ./decay.yaml\n" + TASK)
    assert model.name == "decay"


def _plugin_run(cwd: Path, *args):
    from importlib.metadata import entry_points

    if not any(ep.name == "stlc" for ep in entry_points(group="pytest11")):
        args = ("-p", "stlc.pytest_plugin", *args)
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
                          capture_output=True, text=True, cwd=cwd, env=env)


@pytest.mark.slow  # a pytest run in a subprocess (~3 s idle)
def test_pytest_stlc_with_a_relative_model(tmp_path):
    """`pytest --stlc` run from the project root collects specs in subfolders whose model lines
    are paths relative to each spec; one passes, one fails below its bar, one names Python."""
    proj = tmp_path / "proj"
    _tree(proj, "../models/decay.yaml", "models/decay.yaml")
    (proj / "specs" / "strict.stl").write_text("model ../models/decay.yaml\n" + TASK.replace("0.1", "50"))
    (proj / "specs" / "py.stl").write_text("model ../models/evil.py:MODEL\n" + TASK)
    (proj / "pytest.ini").write_text("[pytest]\nstlc_trials = 20\nstlc_falsify_budget = 1\n")
    r = _plugin_run(proj, "--stlc", "specs")
    out = r.stdout + r.stderr
    assert r.returncode == 1, out
    assert "2 failed, 1 passed" in out, out
    assert "below the requirement" in out
    assert "a spec cannot name a Python model" in out
    assert "Traceback" not in out


# --------------------------------------------------------------------------- stlc parse without a model


FREE_SPEC = ("let r = norm(x, v)\npredicate mu = 0.3 - abs(theta) >= 0\ndomain theta in [-0.4, 0.4]\n"
             "initial x in [-1, 1]\ninitial r <= 0.1\nspec = G[0,2] mu & F[0,1] (y >= 0)\n")


def test_parse_without_model_checks_syntax_with_free_names(tmp_path, capsys):
    f = tmp_path / "free.stl"
    f.write_text(FREE_SPEC)
    assert main(["parse", str(f)]) == 0
    out = capsys.readouterr().out
    assert "names: not checked: no model (no `model` line in the spec, no --model)" in out
    assert "  names used: theta, v, x, y\n" in out        # `r` is a let: inlined, not a free name
    assert "G[0, 2] mu      delta0" in out
    assert main(["parse", str(f), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["model"] is None and doc["names_checked"] is False
    assert doc["unchecked_names"] == ["theta", "v", "x", "y"]


def test_parse_without_model_still_reports_other_errors(tmp_path, capsys):
    f = tmp_path / "bad.stl"
    f.write_text("predicate mu = x >= 0\nspec = G[2,1] mu\n")
    assert main(["parse", str(f)]) == 2
    assert "interval is empty" in capsys.readouterr().err
    f.write_text("predicate mu = x >= 0\nspec = G[0,1] nu\n")
    assert main(["parse", str(f)]) == 2
    assert "nu" in capsys.readouterr().err                 # an undefined predicate is still an error


def test_parse_with_model_resolves_names(tmp_path, capsys):
    f = tmp_path / "free.stl"
    f.write_text(FREE_SPEC)
    assert main(["parse", str(f), "--model", "segway"]) == 2        # y is not a Segway state
    err = capsys.readouterr().err
    assert "unknown name 'y'" in err
    f.write_text(FREE_SPEC.replace("(y >= 0)", "(v >= 0)"))
    assert main(["parse", str(f), "--model", "segway"]) == 0
    out = capsys.readouterr().out
    assert "names: resolved against model 'segway'" in out and "not checked" not in out


def test_api_without_model_stays_strict():
    """The Python API's parse_spec without a model still rejects free names (documented)."""
    import stlc

    with pytest.raises(StlcError, match="unknown name 'x'"):
        stlc.parse_spec(FREE_SPEC)
