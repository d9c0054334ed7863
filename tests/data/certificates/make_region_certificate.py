"""Regenerate ``region.json`` (``python make_region_certificate.py``): a real certificate of the
double-integrator example, from ``stlc check examples/double_integrator.stl --at-delta 0.23``
with 100 Monte Carlo trials, for the truth tests of the certified-region and phase-plane figures
(tests/test_region_figures.py).  Unlike the hand-made certificates beside it, this one comes
from the pipeline: its tubes, cells and Monte Carlo runs are what stlc proved and simulated, so
a test that the tube contains the runs is a real soundness check.  To keep the file small the
methods' evidence other than the tube methods' and the δ⁰ / robustness-map arrays are dropped
(the report then says "not available" for those figures)."""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
KEEP_EVIDENCE = ("paved", "linearised")


def make() -> dict:
    import stlc

    cert = stlc.check(str(ROOT / "examples" / "double_integrator.stl"), trials=100, seed=0, at_delta=0.23,
                      cache=False)
    doc = cert.to_json()
    for c in doc["conjuncts"]:
        for m in c["methods"]:
            ev = m.get("evidence") or {}
            if ev.get("kind") not in KEEP_EVIDENCE:
                m["evidence"] = {"kind": ev["kind"]} if ev else ev
        c["delta0_by_gamma"] = None
    doc["kernel"] = {}
    for k in ("timings", "versions", "command"):
        doc[k] = {} if k != "command" else None
    doc["settings"].pop("bounds_timings", None)
    doc["settings"]["spec_file"] = "examples/double_integrator.stl"
    return doc


if __name__ == "__main__":
    (HERE / "region.json").write_text(json.dumps(make(), sort_keys=True, ensure_ascii=False) + "\n",
                                      encoding="utf-8")
