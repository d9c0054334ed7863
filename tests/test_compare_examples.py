"""The shipped comparison and sweep examples: what the README says about them is what stlc
computes.  ``examples/compare/`` (two PD controllers of one double integrator, one task) and
``examples/sweep/`` (the shipped inverted pendulum with its LQR angle weight named ``q``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import stlc
from stlc.model import load_model
from stlc.report.comparison import gains_text
from stlc.report.notation import num

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_the_sweep_example_is_the_shipped_pendulum_at_q_10():
    named = load_model(EX / "sweep" / "pendulum_q.yaml")
    builtin = load_model("inverted_pendulum")
    assert dict(named.parameters)["q"] == 10.0
    for key in ("K", "Q", "R", "P", "A_cl", "eigenvalues", "law"):
        assert getattr(named.controller, key) == getattr(builtin.controller, key), key
    assert (named.states, named.inputs, named.dynamics) == (builtin.states, builtin.inputs, builtin.dynamics)


def test_the_compare_example_models_are_the_gains_the_readme_names():
    soft = load_model(EX / "compare" / "pd_soft.yaml")
    stiff = load_model(EX / "compare" / "pd_stiff.yaml")
    assert soft.controller.K == ((4.0, 2.0),) and stiff.controller.K == ((10.0, 5.0),)
    assert "K = [4, 2]" in README and "K = [10, 5]" in README


def _readme_row(label: str) -> list[str]:
    m = re.search(rf"^\| {re.escape(label)} \|(.*)\|$", README, re.M)
    assert m, f"no README table row for {label}"
    return [c.strip() for c in m.group(1).split("|")]


@pytest.mark.slow
def test_the_readme_compare_table_is_what_stlc_compare_computes():
    """The README's table, cell by cell, from a fresh run of the command it states (default
    settings: 1,000 Monte Carlo trials, the falsifier's 30,000-simulation budget)."""
    res = stlc.compare(EX / "compare" / "task.stl", [EX / "compare" / "pd_soft.yaml", EX / "compare" / "pd_stiff.yaml"])
    for row in res.rows:
        cells = _readme_row(row.label)
        assert cells[0] == gains_text(row.controller)
        assert cells[1] == f"**{num(row.delta)}**" or cells[1] == num(row.delta)
        assert cells[2] == num(row.delta_upper)
        assert cells[3] == f"{row.ratio:.2f}"
        assert cells[4] == row.method
        # each row equals its own stlc check
        cert = stlc.check(EX / "compare" / "task.stl", EX / "compare" / f"{row.label}.yaml")
        assert row.delta == cert.delta
        assert row.delta_upper == cert.to_json()["falsification"]["delta_upper"]
    assert res.ranking["agree"] is True and res.ranking["certified"][0] == "pd_stiff"
