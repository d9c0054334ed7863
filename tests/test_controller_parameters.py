"""Controller gains and LQR weights that name a model parameter (``Q: [q, 1]`` with
``parameters: {q: 10}``), and parameter values replaced at load time (one point of a sweep).

The reference is the same model written with plain numbers: every matrix the loader derives
(K, P, the closed loop, its eigenvalues) must be equal, not close."""

from __future__ import annotations

import math

import pytest

from stlc import _resources
from stlc.errors import ModelError
from stlc.model import load_model, model_from_text

PENDULUM = _resources.read_text("models", "inverted_pendulum.yaml")


def pendulum(q_entry: str = "10", extra: str = "", r_entry: str = "[1]") -> str:
    text = PENDULUM.replace("Q: [10, 1]", f"Q: [{q_entry}, 1]").replace("R: [1]", f"R: {r_entry}")
    return text.replace("  b: 0.1      # N m s/rad", "  b: 0.1      # N m s/rad\n" + extra)


def same_controller(a, b) -> None:
    for key in ("K", "Q", "R", "P", "A_cl", "eigenvalues", "law"):
        assert getattr(a.controller, key) == getattr(b.controller, key), key


def test_a_weight_named_by_a_parameter_is_the_number_it_names():
    named = model_from_text(pendulum("q", "  q: 10\n"))
    same_controller(named, load_model("inverted_pendulum"))
    assert dict(named.parameters)["q"] == 10.0


def test_a_scalar_weight_and_a_matrix_entry_may_name_parameters():
    named = model_from_text(pendulum("q", "  q: 10\n  r: 2\n", r_entry="r"))
    plain = model_from_text(pendulum("10", r_entry="2"))
    same_controller(named, plain)
    full = model_from_text(pendulum("q", "  q: 10\n", r_entry="[[1]]").replace("Q: [q, 1]", "Q: [[q, 0], [0, 1]]"))
    same_controller(full, load_model("inverted_pendulum"))


def test_linear_and_pd_gains_may_name_parameters():
    base = PENDULUM.split("controller:")[0].replace("  b: 0.1      # N m s/rad", "  b: 0.1\n  kp: 20\n  kd: 5")
    linear = model_from_text(base + "controller:\n  type: linear\n  K: [kp, kd]\n")
    linear_plain = model_from_text(base + "controller:\n  type: linear\n  K: [20, 5]\n")
    same_controller(linear, linear_plain)
    pd = model_from_text(base + "controller:\n  type: pd\n  position: theta\n  velocity: omega\n  Kp: kp\n  Kd: [kd]\n")
    assert pd.controller.K == ((20.0, 5.0),)
    same_controller(pd, linear_plain)


def test_replaced_parameters_are_the_file_written_with_those_values():
    """``parameters=`` is one point of a sweep: the same as editing the file, dynamics (b) and
    the Riccati gain (q) alike."""
    text = pendulum("q", "  q: 10\n")
    swept = model_from_text(text, parameters={"q": 100.0, "b": 0.3})
    edited = model_from_text(pendulum("q", "  q: 100\n").replace("b: 0.1 ", "b: 0.3 "))
    same_controller(swept, edited)
    assert swept.dynamics == edited.dynamics and swept.parameters == edited.parameters
    assert swept.controller.K != model_from_text(text).controller.K


def test_a_name_that_is_not_a_parameter_is_located_with_a_hint():
    with pytest.raises(ModelError) as ei:
        model_from_text(pendulum("qq", "  q: 10\n"), source="p.yaml")
    text = ei.value.render()
    line = next(i for i, ln in enumerate(pendulum("qq", "  q: 10\n").splitlines(), 1) if "Q: [qq" in ln)
    assert text.startswith(f"p.yaml:{line}:7: error: controller.Q[0]: 'qq' is not a parameter of the model")
    assert "          ^" in text.splitlines()[2]
    assert "did you mean 'q'?" in text and "known parameters: b, g, l, m, q" in text


@pytest.mark.parametrize("entry, message", [
    ("on", "expected a number or the name of a parameter, got True"),
    ("'2*q'", "expected a number or the name of a parameter, got '2*q'"),
    ("{a: 1}", "expected a number or the name of a parameter, got a mapping"),
])
def test_an_entry_that_is_neither_a_number_nor_a_name_is_an_error(entry, message):
    with pytest.raises(ModelError, match="controller.Q") as ei:
        model_from_text(pendulum(entry, "  q: 10\n"), source="p.yaml")
    assert message in ei.value.render()


def test_entries_elsewhere_stay_numbers():
    """Only gains and weights may name parameters: a state's bounds may not."""
    with pytest.raises(ModelError, match=r"states\[0\].min: expected a number"):
        model_from_text(pendulum("q", "  q: 10\n").replace("min: -0.5", "min: q"))


@pytest.mark.parametrize("values, message", [
    ({"z": 1.0}, "'z' is not a parameter of model 'inverted_pendulum'"),
    ({"q": math.inf}, "the value of 'q' must be a finite number"),
    ({"q": True}, "the value of 'q' must be a finite number"),
])
def test_replacing_an_unknown_parameter_or_with_a_non_number_is_an_error(values, message):
    with pytest.raises(ModelError) as ei:
        model_from_text(pendulum("q", "  q: 10\n"), source="p.yaml", parameters=values)
    assert message in ei.value.render()


def test_a_weight_that_makes_lqr_fail_is_reported_for_that_value():
    """q = -5 makes Q indefinite: the loader's LQR checks apply to the value the name stands for."""
    with pytest.raises(ModelError):
        model_from_text(pendulum("q", "  q: 10\n"), parameters={"q": -5.0})
