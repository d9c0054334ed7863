"""The linearised tube over an adaptive paving of X₀ (``paved``): δ = min over cells, each cell
proved by its own tube."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlc.certify import CertifyOptions, certify_task
from stlc.certify.paving import PavingOptions
from stlc.model import model_from_text
from stlc.task import load_task

PLANE = ("name: plane\nstates:\n  - {name: x1, min: -1.5, max: 1.5}\n  - {name: x2, min: -1.5, max: 1.5}\n"
         "dynamics:\n  x1: -x1\n  x2: -x2\n")
DECAY = "name: decay\nstates:\n  - {name: x, min: -3, max: 3}\ndynamics:\n  x: -x\n"


def method(c, name):
    (m,) = [m for m in c.methods if m["method"] == name]
    return m


@pytest.mark.slow  # a paved certification and its Monte Carlo (~2 s idle); the paving's stop rules stay fast
def test_a_paving_certifies_more_than_the_single_cell_and_stays_sound():
    """The saturated double integrator's settling task: the spread of X₀ binds the single tube,
    and halving X₀ raises δ; every cell's δ is at least the reported one, the cells tile X₀'s
    box, and an adversarial Monte Carlo at the paved δ finds no violation."""
    from stlc.validate import validate

    task = load_task("model double_integrator\ninitial p in [-0.2, 0.2]\ninitial v in [-0.2, 0.2]\n"
                     "spec = G[2,3] (0.5 - abs(p) >= 0)\n")
    (c,) = certify_task(task, CertifyOptions(methods=("linearised", "paved"))).conjuncts
    lin, paved = method(c, "linearised"), method(c, "paved")
    assert c.method == "paved" and c.certified == paved["value"]
    assert paved["value"] > 1.02 * lin["value"]
    ev = paved["evidence"]
    assert ev["root_delta"] == lin["value"] and ev["delta_by_split"][0] == lin["value"]
    deltas = [cell["delta"] for cell in ev["cells"]]
    assert min(deltas) == paved["value"] == ev["binding_cell"]["delta"]
    vol = sum(math.prod(b - a for a, b in cell["box"].values()) for cell in ev["cells"])
    assert vol == pytest.approx(0.4 * 0.4, rel=1e-12)
    assert ev["searched"] <= PavingOptions().max_cells
    mc = validate(task, delta=paved["value"], trials=300, seed=3, family="adversarial")
    assert mc["satisfied"] == mc["trials"]


def test_a_paving_that_cannot_help_stops_after_one_probe():
    """ẋ = −x from [0, 0.2], G[0,3] (x ≤ 1): the worst start is x₀ = 0.2 in either half of any
    split, so no split can raise δ; the probe of the first split fails and the paving stops with
    the single tube; then the binding cell's tube step is halved while that gains, which raises δ
    towards the exact radius (each finer grid's δ verified, never above the exact value)."""
    task = load_task("initial x in [0, 0.2]\nspec = G[0,3] (x <= 1)\n", model_from_text(DECAY, source="d.yaml"))
    (c,) = certify_task(task, CertifyOptions(methods=("linearised", "paved"))).conjuncts
    paved, lin = method(c, "paved"), method(c, "linearised")
    ev = paved["evidence"]
    assert ev["searched"] == 1 and ev["splits"] == 0
    assert "cannot raise" in ev["stopped"]
    exact = (1 - 0.2 * math.exp(-3)) / (1 - math.exp(-3))
    (ref,) = ev["step_refinements"]
    assert ref["from"] == lin["value"] and ref["to"] == paved["value"] == c.certified
    assert ev["cells"][0]["step"] < lin["evidence"]["step"]
    assert lin["value"] < paved["value"] <= exact and c.method == "paved"
    # the finer grid closes most of the gap to the exact radius
    assert (exact - paved["value"]) < 0.6 * (exact - lin["value"])


# slow: a paved certification (~1 s idle); test_a_paving_certifies_more_than_the_single_cell_and_stays_sound
# stays fast
@pytest.mark.slow
def test_cells_outside_X0_are_dropped_and_the_rest_certified():
    """X₀ = the unit disk (box [−1, 1]² and norm ≤ 1), G[0,1] (1.2 − r² ≥ 0): from the box's hull
    the tube fails at δ = 0 (corners r² = 2); the paving drops the corner cells that lie outside
    the disk and certifies the rest, below the exact radius √1.2."""
    task = load_task("predicate p = 1.2 - x1^2 - x2^2 >= 0\ninitial x1 in [-1, 1]\ninitial x2 in [-1, 1]\n"
                     "initial norm(x1, x2) <= 1\nspec = G[0,1] p\n", model_from_text(PLANE, source="p.yaml"))
    opts = CertifyOptions(methods=("linearised", "paved"), paving=PavingOptions(max_cells=400, time_budget_s=120))
    (c,) = certify_task(task, opts).conjuncts
    assert method(c, "linearised")["value"] is None
    paved = method(c, "paved")
    ev = paved["evidence"]
    assert ev["dropped_outside_X0"] > 0
    assert paved["value"] is not None and 0 < paved["value"] <= math.sqrt(1.2)
    # no kept cell lies wholly outside the disk: its nearest point to the origin is within r = 1
    for cell in ev["cells"]:
        (a1, b1), (a2, b2) = cell["box"]["x1"], cell["box"]["x2"]
        near = np.hypot(max(a1, 0, -b1), max(a2, 0, -b2))
        assert near <= 1 + 1e-12


def test_a_point_X0_has_nothing_to_pave_and_cells_budget_1_turns_it_off():
    task = load_task("initial x in [0.1, 0.1]\nspec = G[0,1] (x <= 1)\n", model_from_text(DECAY, source="d.yaml"))
    (c,) = certify_task(task, CertifyOptions(methods=("linearised", "paved"))).conjuncts
    assert "single point" in method(c, "paved")["skipped"]
    task = load_task("initial x in [0, 0.1]\nspec = G[0,1] (x <= 1)\n", model_from_text(DECAY, source="d.yaml"))
    (c,) = certify_task(task, CertifyOptions(methods=("linearised", "paved"), paving=False)).conjuncts
    assert "turned off" in method(c, "paved")["skipped"]
