"""The nonlinear examples (a cubic loop, Van der Pol, a saturated loop, a reach task far from the
equilibrium): each certificate survives Monte Carlo with the adversarial and the mixed
families at the certified δ, the falsifier's smallest violation lies above it, and the ratio
certified/δ_upper is what the README's table says (at least 0.5 on each)."""

from __future__ import annotations

from pathlib import Path

import pytest

import stlc
from stlc.task import load_task
from stlc.validate import validate

ROOT = Path(__file__).resolve().parent.parent

#: example → (certified δᵀ, falsifier's δ_upper) as measured for the README, to 3 significant
#: digits (`stlc check examples/E.stl --no-cache`)
EXPECTED = {
    "duffing.stl": (0.4956, 0.8398),
    "vanderpol.stl": (0.09883, 0.1544),
    "saturated.stl": (0.6352, 0.7084),
    "pendulum_reach.stl": (0.07712, 0.07882),
}


@pytest.mark.slow
@pytest.mark.parametrize("example", sorted(EXPECTED))
def test_a_nonlinear_example_is_certified_soundly(example):
    spec = str(ROOT / "examples" / example)
    doc = stlc.check(spec, trials=300, cache=False).to_json()
    certified, upper = EXPECTED[example]
    assert doc["verdict"] == "certified"
    assert doc["delta"] == pytest.approx(certified, rel=1e-3)
    fz = doc["falsification"]
    assert fz["delta_upper"] is not None and fz["delta_upper"] > doc["delta"]
    assert fz["delta_upper"] == pytest.approx(upper, rel=2e-3)
    assert doc["delta"] / fz["delta_upper"] >= 0.5
    task = load_task(spec)
    for family, seed in (("adversarial", 11), ("mixed", 12)):
        mc = validate(task, delta=doc["delta"], trials=300, seed=seed, family=family)
        assert mc["satisfied"] == mc["trials"], (example, family)
