"""Every shipped example that certifies (the nonlinear loops, the saturated double integrator and
its matched-disturbance variant, the paper's Segway and single integrator): each certificate
survives Monte Carlo with the adversarial and the mixed families at the certified δ, the
falsifier's smallest violation lies above it, and both are what the README's table says."""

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
    "duffing.stl": (0.5140, 0.8398),
    "vanderpol.stl": (0.1141, 0.1544),
    "saturated.stl": (0.6673, 0.7084),
    "pendulum_reach.stl": (0.07821, 0.07882),
    "segway.stl": (0.2104, 0.3630),
    "double_integrator.stl": (0.2279, 0.2314),
    "matched.stl": (0.4554, 0.5121),
    "single_integrator.stl": (0.1438, 0.1897),
}
#: the nonlinear loops issue 14 aims at 0.6 for (certified / δ_upper)
AIM = {"duffing.stl": 0.6, "vanderpol.stl": 0.6, "saturated.stl": 0.6, "pendulum_reach.stl": 0.6,
       "single_integrator.stl": 0.5}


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
    assert doc["delta"] / fz["delta_upper"] >= AIM.get(example, 0.0)
    task = load_task(spec)
    for family, seed in (("adversarial", 11), ("mixed", 12)):
        mc = validate(task, delta=doc["delta"], trials=300, seed=seed, family=family)
        assert mc["satisfied"] == mc["trials"], (example, family)
