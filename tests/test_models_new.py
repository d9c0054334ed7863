"""`stlc models new NAME`: a commented template that loads, that `stlc check` certifies with the
spec printed in its comments, and that never overwrites a file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from stlc.cli import main
from stlc.model import load_model


def _example_spec(text: str) -> str:
    """The spec lines of the template's comments ('#   ...' between 'Save these lines' and 'and run')."""
    lines = text.splitlines()
    start = next(i for i, l in enumerate(lines) if "Save these lines" in l)
    end = next(i for i, l in enumerate(lines) if l.startswith("# and run"))
    return "\n".join(l[len("#   "):] for l in lines[start:end] if l.startswith("#   ")) + "\n"


@pytest.mark.slow  # a whole `stlc check` of the template with 100 trials and the falsifier (~4 s idle)
def test_new_writes_a_valid_model_and_a_spec_that_checks(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["models", "new", "my_plant"]) == 0
    assert "wrote my_plant.yaml" in capsys.readouterr().out
    text = Path("my_plant.yaml").read_text()
    assert text.startswith("# my_plant: a closed-loop model for stlc")
    m = load_model("my_plant.yaml")
    assert m.name == "my_plant"
    assert [(s.name, s.lo, s.hi, s.unit) for s in m.states] == [("p", -1.0, 1.0, "m"), ("v", -2.0, 2.0, "m/s")]
    assert m.controller.type == "pd" and m.saturated
    spec = _example_spec(text)
    assert spec.startswith("model ./my_plant.yaml\n") and "spec = G[0,2] near" in spec
    # the comment says: save it next to the model as my_plant.stl and run `stlc check my_plant.stl`
    Path("my_plant.stl").write_text(spec)
    rc = main(["check", "my_plant.stl", "--trials", "100", "--falsify-budget", "2", "--quiet",
               "--json", "c.json"])
    cert = json.loads(Path("c.json").read_text())
    assert rc == 0, cert["reason"]
    assert cert["verdict"] == "certified"
    assert cert["delta"] >= 0.35            # what the template's comment promises
    assert cert["validation"]["satisfied"] == cert["validation"]["trials"] == 100


def test_new_never_overwrites(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("plant.yaml").write_text("mine\n")
    assert main(["models", "new", "plant"]) == 2
    err = capsys.readouterr().err
    assert "'plant.yaml' already exists; stlc models new never overwrites a file" in err
    assert Path("plant.yaml").read_text() == "mine\n"
    assert main(["models", "new", "other", "-o", "plant.yaml"]) == 2
    assert Path("plant.yaml").read_text() == "mine\n"


def test_new_with_output_path(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("models").mkdir()
    assert main(["models", "new", "arm", "-o", "models/arm_v2.yml"]) == 0
    text = Path("models/arm_v2.yml").read_text()
    assert load_model("models/arm_v2.yml").name == "arm"
    assert _example_spec(text).startswith("model ./arm_v2.yml\n")
    assert "`stlc check arm_v2.stl`" in text
    mode = os.stat("models/arm_v2.yml").st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask            # an ordinary file, created with the user's umask


@pytest.mark.parametrize("argv,expect", [
    (["models", "new", "a/b"], "'a/b' is not a valid model name"),
    (["models", "new", "1plant"], "is not a valid model name"),
    (["models", "new", "p", "-o", "nowhere/p.yaml"], "folder 'nowhere' does not exist"),
    (["models", "new", "p", "-o", "."], "is a folder"),
])
def test_new_bad_arguments(tmp_path, monkeypatch, capsys, argv, expect):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert expect in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
