"""The certified region at a given radius (``--at-delta D``): cells of X₀, each proved by a
linearised tube per conjunct at δ = D."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from stlc.certify.region import RegionOptions, certified_region
from stlc.task import load_task

ROOT = Path(__file__).resolve().parent.parent
DI = ROOT / "examples" / "double_integrator.stl"


@pytest.fixture(scope="module")
def di():
    return load_task(str(DI))


def _cell_task(box: dict):
    text = DI.read_text().replace("initial p in [-0.2, 0.2]\ninitial v in [-0.2, 0.2]\n", "")
    lines = "".join(f"initial {k} in [{a!r}, {b!r}]\n" for k, (a, b) in box.items())
    return load_task(text.replace("spec =", lines + "spec =", 1))


def test_below_the_certified_delta_the_whole_X0_is_one_certified_cell(di):
    r = certified_region(di, 0.2)
    assert r["volume_fraction"] == 1.0 and len(r["cells"]) == 1 and r["cells"][0]["certified"]
    assert r["cells"][0]["box"] == {"p": [-0.2, 0.2], "v": [-0.2, 0.2]}


@pytest.mark.slow  # the bisected region plus 300 adversarial trials from a cell (~2 s idle)
def test_between_certified_and_falsified_most_of_X0_is_certified_and_each_cell_holds(di):
    """δ = 0.23 lies between the certified δᵀ (0.2279) and the falsifier's violation (0.2314):
    the region leaves out the corners where the worst case starts; an adversarial Monte Carlo
    from the largest certified cell at δ = 0.23 finds no violation."""
    from stlc.validate import validate

    r = certified_region(di, 0.23)
    cells = r["cells"]
    ok = [c for c in cells if c["certified"]]
    bad = [c for c in cells if not c["certified"]]
    assert 0.9 < r["volume_fraction"] < 1.0 and ok and bad
    vol = lambda c: math.prod(b - a for a, b in c["box"].values())  # noqa: E731
    assert sum(vol(c) for c in cells) == pytest.approx(0.16, rel=1e-12)     # the cells tile X₀
    assert r["volume_fraction"] == pytest.approx(sum(vol(c) for c in ok) / 0.16, rel=1e-12)
    for c in bad:
        assert "pessimistic robustness" in c["reason"] or "leaves the domain" in c["reason"]
        assert min(abs(v) for a, b in c["box"].values() for v in (a, b)) >= 0.0
    # the failing cells sit at the corners (|p| and |v| near 0.2)
    assert all(max(abs(c["box"]["p"][0]), abs(c["box"]["p"][1])) >= 0.15 for c in bad)
    big = max(ok, key=vol)
    mc = validate(_cell_task(big["box"]), delta=0.23, trials=300, seed=5, family="adversarial")
    assert mc["satisfied"] == mc["trials"]


def test_far_above_the_certified_delta_nothing_is_certified_and_the_budget_says_so(di):
    r = certified_region(di, 0.3, RegionOptions(max_cells=16))
    assert r["volume_fraction"] == 0.0 and not any(c["certified"] for c in r["cells"])
    assert "budget" in r["stopped"]
    assert sum(math.prod(b - a for a, b in c["box"].values()) for c in r["cells"]) == pytest.approx(0.16)


# slow: a whole `stlc check` with the region at δ = 0.23 (~6 s); the region itself is tested fast above
@pytest.mark.slow
def test_check_at_delta_writes_the_region_and_the_summary_says_it(tmp_path, run_stlc):
    jsonschema = pytest.importorskip("jsonschema")
    out = tmp_path / "c.json"
    r = run_stlc("check", DI, "--trials", "20", "--no-falsify", "--at-delta", "0.23", "--json", out, "--no-cache")
    assert r.returncode == 0, r.stderr
    assert "certified region at δ = 0.23: 99.5" in r.stdout
    doc = json.loads(out.read_text())
    schema = json.loads((ROOT / "stlc" / "schema" / "certificate-2.json").read_text())
    jsonschema.validate(doc, schema)
    assert doc["certified_region"]["delta"] == 0.23 and doc["settings"]["at_delta"] == 0.23


def test_check_at_delta_nan_is_an_input_error(run_stlc):
    bad = run_stlc("check", DI, "--at-delta", "nan")
    assert bad.returncode == 2 and "--at-delta" in bad.stderr
