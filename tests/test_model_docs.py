"""docs/models.md and the model file's JSON Schema (stlc/schema/model-1.json).

* every ```yaml block of docs/models.md builds a model and validates against the schema, or is
  marked `# invalid: MESSAGE` and fails to load with that message;
* what the page says about its examples holds (the pd and linear pendulums are one closed loop,
  the stated eigenvalues and gains, the Python example loads);
* every built-in model, the `stlc models new` template and every loadable YAML file under
  tests/data validate against the schema; each malformed file in tests/data/bad_models says in
  its header whether the schema rejects it (`# schema: invalid`) or it is a semantic error the
  schema cannot express (`# schema: valid (...)`), and the schema agrees;
* the schema's lists (keys, controller types, reserved names, the numeral pattern, the unit
  length) are the loader's.
"""

from __future__ import annotations

import json
import keyword
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from stlc.errors import ModelError
from stlc.model import load_model, model_from_text
from stlc.model import schema as S

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "models.md"
SCHEMA = json.loads((ROOT / "stlc" / "schema" / "model-1.json").read_text())
VALIDATOR = jsonschema.Draft7Validator(SCHEMA)
DATA = Path(__file__).parent / "data"


def _blocks(lang: str) -> list[tuple[int, str]]:
    """(line number, text) of every fenced block of ``lang`` in docs/models.md."""
    out, lines = [], DOC.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() == f"```{lang}":
            start = i + 1
            j = start
            while lines[j].strip() != "```":
                j += 1
            out.append((start + 1, "\n".join(lines[start:j]) + "\n"))
            i = j
        i += 1
    return out


YAML_BLOCKS = _blocks("yaml")
VALID = [(n, t) for n, t in YAML_BLOCKS if not t.startswith("# invalid:")]
INVALID = [(n, t) for n, t in YAML_BLOCKS if t.startswith("# invalid:")]


def _schema_errors(data) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in VALIDATOR.iter_errors(data)]


def test_schema_is_a_valid_draft7_schema():
    jsonschema.Draft7Validator.check_schema(SCHEMA)


def test_docs_have_an_example_of_everything():
    assert len(VALID) >= 9 and len(INVALID) >= 5
    types = {(yaml.safe_load(t).get("controller") or {}).get("type") for _, t in VALID}
    assert set(S.CONTROLLER_TYPES) <= types          # one example per controller type at least
    assert any("controller" not in yaml.safe_load(t) for _, t in VALID)      # and an autonomous one
    text = DOC.read_text(encoding="utf-8")
    for heading in ("## Units", "## The equilibrium", "## Inputs and saturation", "## Parameters",
                    "## Python models", "## Entry points", "## Disturbance channel"):
        assert heading in text
    # every top-level key the loader knows is documented in the key table
    for key in S.TOP_KEYS:
        assert f"| `{key}` |" in text


@pytest.mark.parametrize("line,text", VALID, ids=[f"line{n}" for n, _ in VALID])
def test_doc_example_builds_a_model_and_validates(line, text):
    m = model_from_text(text, source=f"docs/models.md:{line}")
    assert m.name == yaml.safe_load(text)["name"]
    assert m.controller.eigenvalues is not None
    assert max(z.real for z in m.controller.eigenvalues) < 0     # every example is a stable loop
    assert _schema_errors(yaml.safe_load(text)) == []


@pytest.mark.parametrize("line,text", INVALID, ids=[f"line{n}" for n, _ in INVALID])
def test_invalid_doc_example_fails_with_its_documented_error(line, text):
    expect = text.splitlines()[0][len("# invalid:"):].strip()
    with pytest.raises(ModelError) as ei:
        model_from_text(text, source="typo.yaml")
    assert expect in ei.value.render()


def test_documented_error_output_is_what_stlc_prints():
    """The page shows the full diagnostic of the misspelt-key example; it is the real one."""
    doc = DOC.read_text(encoding="utf-8")
    shown = doc.split("```yaml\n# invalid: unknown key 'dynamic'", 1)[1].split("```\n\n```\n", 1)[1]
    shown = shown.split("\n```", 1)[0]
    text = next(t for _, t in INVALID if "unknown key 'dynamic'" in t)
    with pytest.raises(ModelError) as ei:
        model_from_text(text, source="typo.yaml")     # the block as shown is the file
    assert ei.value.render() == shown


def _example(name: str):
    text = next(t for _, t in VALID if yaml.safe_load(t)["name"] == name)
    return model_from_text(text)


def test_doc_pd_and_linear_pendulums_are_one_closed_loop():
    pd, lin = _example("pendulum_pd"), _example("pendulum_linear")
    assert pd.controller.law == lin.controller.law
    np.testing.assert_array_equal(pd.controller.matrix("A_cl"), lin.controller.matrix("A_cl"))
    eig = sorted(pd.controller.eigenvalues, key=lambda z: z.imag)
    np.testing.assert_allclose(eig, [-2.55 - 1.92j, -2.55 + 1.92j], atol=5e-3)   # as the page says


def test_doc_numbers():
    m = _example("inverted_pendulum")
    builtin = load_model("inverted_pendulum")      # the page says the example is the built-in
    assert (m.states, m.inputs, m.parameters, m.dynamics, m.controller) == \
        (builtin.states, builtin.inputs, builtin.parameters, builtin.dynamics, builtin.controller)
    np.testing.assert_allclose(m.controller.matrix("K"), [[20.12, 6.32]], atol=5e-3)
    np.testing.assert_allclose(sorted(np.real(m.controller.eigenvalues)), [-3.27, -3.15], atol=5e-3)
    cart = _example("saturated_cart")
    np.testing.assert_allclose(cart.controller.matrix("K"), load_model("double_integrator").controller.matrix("K"),
                               rtol=1e-15)
    sp = _example("spring_cart_set_point")
    assert dict(sp.controller.equilibrium) == {"p": 0.5, "v": 0.0, "u": 1.0}
    planar = _example("planar_pd")
    np.testing.assert_array_equal(planar.controller.matrix("K"),
                                  [[4.0, 0.5, 3.0, 0.0], [0.0, 4.0, 0.0, 3.0]])


def test_doc_python_example_loads_and_matches_its_jacobian(tmp_path):
    (py,) = [t for _, t in _blocks("python")]
    f = tmp_path / "plant.py"
    f.write_text(py)
    m = load_model(f"{f}:PLANT")
    assert m.kind == "python" and m.jacobian_source == "user"
    assert [s.unit for s in m.states] == ["rad", "rad/s"]
    X = np.array([[0.1, -0.3], [-0.2, 0.5]])
    eps = 1e-6
    fd = np.stack([(m.python.f_cl(X + eps * e) - m.python.f_cl(X - eps * e)) / (2 * eps)
                   for e in np.eye(2)], axis=2)
    np.testing.assert_allclose(m.python.jacobian(X), fd, atol=1e-6)


# --------------------------------------------------------------------------- the schema's coverage


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "models").glob("*.yaml")))
def test_builtin_models_validate(name):
    assert _schema_errors(yaml.safe_load((ROOT / "models" / f"{name}.yaml").read_text())) == []


def test_template_validates():
    from stlc.model.template import template_text

    assert _schema_errors(yaml.safe_load(template_text("my_plant"))) == []


def _data_yaml() -> list[Path]:
    """Model files under tests/data, except the hostile corpus of the fuzz harness."""
    return sorted(p for p in DATA.rglob("*") if p.suffix in (".yaml", ".yml") and "hostile" not in p.parts)


def test_loadable_data_files_validate():
    loaded = 0
    for p in _data_yaml():
        try:
            model_from_text(p.read_text(), source=str(p))
        except ModelError:
            continue
        loaded += 1
        assert _schema_errors(yaml.safe_load(p.read_text())) == [], p
    assert loaded == len([p for p in _data_yaml() if "bad_models" not in p.parts]) >= 2


def _bad() -> list[Path]:
    return sorted(p for p in (DATA / "bad_models").glob("*.yaml") if p.name != "bad_yaml.yaml")


@pytest.mark.parametrize("path", _bad(), ids=lambda p: p.name)
def test_bad_models_schema_verdict(path):
    header = path.read_text().splitlines()[1]
    assert header.startswith("# schema: "), f"{path.name}: second line must say '# schema: valid|invalid'"
    with pytest.raises(ModelError):
        model_from_text(path.read_text())          # the loader refuses every one of them
    errors = _schema_errors(yaml.safe_load(path.read_text()))
    if header.startswith("# schema: invalid"):
        assert errors, f"{path.name}: the schema accepts a structurally invalid model"
    else:
        assert header.startswith("# schema: valid (")
        assert errors == [], f"{path.name}: {errors}"


def test_schema_matches_the_loader():
    props = SCHEMA["properties"]
    assert set(props) == set(S.TOP_KEYS)
    assert set(SCHEMA["required"]) == {"name", "states", "dynamics"}
    d = SCHEMA["definitions"]
    assert set(d["state"]["properties"]) == set(S.STATE_KEYS)
    assert set(d["input"]["properties"]) == set(S.INPUT_KEYS)
    assert d["controller"]["properties"]["type"]["enum"] == list(S.CONTROLLER_TYPES)
    by_type = {c["if"]["properties"]["type"]["const"]: c["then"] for c in d["controller"]["allOf"]}
    assert set(by_type["pd"]["properties"]) == set(S.PD_KEYS)
    assert set(by_type["lqr"]["properties"]) == {"type", "Q", "R", "equilibrium"}
    assert set(by_type["linear"]["properties"]) == {"type", "K", "equilibrium"}
    assert set(d["name"]["not"]["enum"]) == set(S.RESERVED) | set(keyword.kwlist)
    assert d["name"]["pattern"] == S._NAME_RE.pattern
    assert d["number"]["oneOf"][1]["pattern"] == S._NUMBER_RE.pattern
    assert d["unit"]["maxLength"] == S.UNIT_MAX_LEN


@pytest.mark.parametrize("bad", [
    {"name": "m", "states": [{"name": "x", "min": -1, "max": 1}], "dynamics": {"x": "-x"}, "extra": 1},
    {"name": "m", "states": [], "dynamics": {"x": "-x"}},
    {"name": "m", "states": [{"name": "1x", "min": -1, "max": 1}], "dynamics": {"1x": "-x"}},
    {"name": "m", "states": [{"name": "x", "min": "low", "max": 1}], "dynamics": {"x": "-x"}},
    {"name": "m", "states": [{"name": "x", "min": -1, "max": 1, "unit": "a\nb"}], "dynamics": {"x": "-x"}},
    {"name": "m", "states": [{"name": "x", "min": -1, "max": 1}], "inputs": [{"name": "u"}],
     "dynamics": {"x": "u"}, "controller": {"type": "pd", "position": "x", "velocity": "x", "Kp": 1}},
    {"name": "m", "states": [{"name": "x", "min": -1, "max": 1}], "inputs": [{"name": "u"}],
     "dynamics": {"x": "u"}, "controller": {"type": "linear", "K": [1], "Q": [1]}},
    {"name": "m", "states": [{"name": "x", "min": -1, "max": 1}], "inputs": [{"name": "u"}],
     "dynamics": {"x": "u"}, "controller": {"type": "expression", "u": ""}},
])
def test_schema_rejects_structural_errors_the_loader_also_rejects(bad):
    assert _schema_errors(bad)
    with pytest.raises(ModelError):
        model_from_text(yaml.safe_dump(bad))


def test_numeral_strings_are_numbers_for_both():
    text = "name: m\nstates:\n  - {name: x, min: -1e0, max: 1e0}\ndynamics:\n  x: -x\n"
    assert isinstance(yaml.safe_load(text)["states"][0]["min"], str)   # YAML 1.1 reads 1e0 as text
    assert model_from_text(text).states[0].hi == 1.0
    assert _schema_errors(yaml.safe_load(text)) == []
    assert re.fullmatch(SCHEMA["definitions"]["number"]["oneOf"][1]["pattern"], "1e0")
