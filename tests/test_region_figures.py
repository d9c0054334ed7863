"""The certified-region and phase-plane figures tell the truth, and the tube they draw is sound.

Most tests read ``data/certificates/region.json``, a real certificate of the double-integrator
example (``make_region_certificate.py``: the pipeline's own tubes, cells and Monte Carlo runs),
so the containment test is a soundness check of the proof against simulation, not of the figure
against itself.  The slow tests run the pipeline afresh on three examples."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.collections import PatchCollection
from matplotlib.colors import Normalize, to_rgba

from stlc.report import evidence, figdata, figures, view

from test_figures import draw

DATA = Path(__file__).parent / "data" / "certificates"
ROOT = Path(__file__).resolve().parents[1]


def region_doc() -> dict:
    return json.loads((DATA / "region.json").read_text(encoding="utf-8"))


def _paved(doc: dict, i: int) -> dict:
    return next(m for m in doc["conjuncts"][i]["methods"] if m["method"] == "paved")["evidence"]


def _boxes(cells, names):
    return sorted(tuple((c["box"][nm][0], c["box"][nm][1]) for nm in names) for c in cells)


def _drawn_boxes(cells, names):
    return sorted(tuple((c["lo"][j], c["hi"][j]) for j in range(len(names))) for c in cells)


# ---------------------------------------------------------------------------------------------
# the certified-region figure


def test_region_cells_equal_the_certificates_cells():
    doc = region_doc()
    data = figdata.region_data(doc)
    names = ["p", "v"]
    i, _ = figdata.binding_conjunct(doc)
    assert doc["conjuncts"][i]["certified"] == doc["delta"]
    assert [L["kind"] for L in data["layers"]] == ["paving", "region"]
    paving = [p for p in data["panels"] if p["layer"] == 0]
    region = [p for p in data["panels"] if p["layer"] == 1]
    assert len(paving) == len(region) == 1            # two wide dimensions: one pair
    # a 2-D X₀: every cell lies on the slice, exactly the certificate's boxes and values
    ev = _paved(doc, i)
    assert _drawn_boxes(paving[0]["cells"], names) == _boxes(ev["cells"], names)
    by_box = {tuple(tuple(c["box"][nm]) for nm in names): c["delta"] for c in ev["cells"]}
    for c in paving[0]["cells"]:
        assert c["value"] == by_box[tuple((c["lo"][j], c["hi"][j]) for j in range(2))]
    assert [c["binding"] for c in paving[0]["cells"]].count(True) == 1
    b = next(c for c in paving[0]["cells"] if c["binding"])
    assert b["value"] == doc["delta"] == min(c["value"] for c in paving[0]["cells"])
    cr = doc["certified_region"]
    assert _drawn_boxes(region[0]["cells"], names) == _boxes(cr["cells"], names)
    ok = {tuple(tuple(c["box"][nm]) for nm in names): (c["certified"], c["reason"]) for c in cr["cells"]}
    for c in region[0]["cells"]:
        assert (c["certified"], c["reason"]) == ok[tuple((c["lo"][j], c["hi"][j]) for j in range(2))]
    assert 0 < sum(c["certified"] for c in region[0]["cells"]) < len(region[0]["cells"])


def test_region_axes_are_x0s_box_with_the_margin_and_labelled_with_units():
    doc = region_doc()
    data = figdata.region_data(doc)
    ib = doc["certified_set"]["initial_box"]
    fig, axes = draw("region_plot", data)
    for p, a in zip(data["panels"], axes):
        for key, nm, lim in (("xlim", p["axes"][0], a.get_xlim()), ("ylim", p["axes"][1], a.get_ylim())):
            lo, hi = ib[nm]
            want = [lo - figdata.REGION_MARGIN * (hi - lo), hi + figdata.REGION_MARGIN * (hi - lo)]
            assert p[key] == pytest.approx(want, abs=1e-15) and list(lim) == pytest.approx(want, abs=1e-15)
        assert (a.get_xlabel(), a.get_ylabel()) == ("p (m)", "v (m/s)")


def test_region_colours_follow_delta_and_certified_cells_are_green():
    doc = region_doc()
    data = figdata.region_data(doc)
    fig, axes = draw("region_plot", data)
    L = data["layers"][0]
    norm = Normalize(L["vmin"], L["vmax"])
    import matplotlib

    cmap = matplotlib.colormaps[L["cmap"]]
    for p, a in zip(data["panels"], axes):
        coll = next(c for c in a.collections if isinstance(c, PatchCollection) and c.get_gid() == "cells")
        faces = coll.get_facecolors()
        assert len(faces) == len(p["cells"])
        if p["layer"] == 0:
            for c, f in zip(p["cells"], faces):
                assert tuple(f) == pytest.approx(cmap(norm(c["value"])))
            # a larger δ is further along viridis (its luminance grows monotonically)
            lum = [0.2126 * f[0] + 0.7152 * f[1] + 0.0722 * f[2] for f in faces]
            by_value = [lm for _, lm in sorted(zip([c["value"] for c in p["cells"]], lum))]
            assert by_value == sorted(by_value)
            assert L["vmin"] == min(c["delta"] for c in _paved(doc, data["layers"][0]["conjunct"])["cells"])
        else:
            for c, f in zip(p["cells"], faces):
                assert tuple(f) == pytest.approx(to_rgba(figures.C_OK if c["certified"] else "#f1a9a0"))
    # the colour bar is labelled in δ's terms
    labels = [a.get_ylabel() for a in fig.axes if a not in axes]
    assert any("δ" in lb and "‖d(t)‖₂" in lb for lb in labels), labels


def test_region_marks_the_counterexample_at_its_x0():
    doc = region_doc()
    x0 = doc["falsification"]["counterexample"]["x0"]
    data = figdata.region_data(doc)
    assert data["x0"] == x0
    _, axes = draw("region_plot", data)
    for p, a in zip(data["panels"], axes):
        assert p["x0"] == [x0[p["axes"][0]], x0[p["axes"][1]]]
        marks = [ln for ln in a.get_lines() if ln.get_marker() == "X"]
        assert len(marks) == 1
        assert (list(marks[0].get_xdata()), list(marks[0].get_ydata())) == ([p["x0"][0]], [p["x0"][1]])


def _three_d_doc() -> dict:
    """A region certificate in three states: cells split along z too, so that a slice at the
    binding cell's centre keeps only the cells around it."""
    doc = region_doc()
    doc["model"]["states"].append({"name": "z", "min": -1.0, "max": 1.0, "unit": "m"})
    doc["certified_set"]["initial_box"]["z"] = [-0.4, 0.4]
    doc["certified_set"]["domain"]["z"] = [-1.0, 1.0]
    ev = _paved(doc, figdata.binding_conjunct(doc)[0])
    cells = []
    for c in ev["cells"]:
        for z in ([-0.4, 0.0], [0.0, 0.4]):
            cells.append({**c, "box": {**c["box"], "z": z}, "delta": c["delta"] + (0.0 if z[0] < 0 else 0.01)})
    ev["cells"] = cells
    ev["binding_cell"] = {**ev["binding_cell"], "box": {**ev["binding_cell"]["box"], "z": [-0.4, 0.0]}}
    doc["certified_region"] = None
    doc["falsification"]["counterexample"]["x0"]["z"] = 0.3
    return doc


def test_region_slices_three_dimensions_through_the_binding_cell():
    doc = _three_d_doc()
    data = figdata.region_data(doc)
    assert [p["axes"] for p in data["panels"]] == [["p", "v"], ["p", "z"], ["v", "z"]]
    bc = _paved(doc, figdata.binding_conjunct(doc)[0])["binding_cell"]["box"]
    centre = {nm: 0.5 * (a + b) for nm, (a, b) in bc.items()}
    assert data["through"] == pytest.approx(centre)
    cells = _paved(doc, figdata.binding_conjunct(doc)[0])["cells"]
    for p in data["panels"]:
        (other,) = set(["p", "v", "z"]) - set(p["axes"])
        on_slice = [c for c in cells if c["box"][other][0] <= centre[other] <= c["box"][other][1]]
        assert _drawn_boxes(p["cells"], ["p", "v", "z"]) == _boxes(on_slice, ["p", "v", "z"])
        assert p["held"] == {other: centre[other]}
    # the p–v slice holds only the z < 0 half, where the binding cell is
    assert all(c["hi"][2] == 0.0 for c in data["panels"][0]["cells"])
    draw("region_plot", data)


def test_region_of_a_point_x0_is_a_note_not_an_empty_plot():
    doc = region_doc()
    for nm in doc["certified_set"]["initial_box"]:
        doc["certified_set"]["initial_box"][nm] = [0.1, 0.1]
    req = {f["key"]: f for f in view.figure_requests(doc)}["region"]
    assert req["data"] is None and "X₀ is a single point" in req["why"]


def test_region_without_paving_or_region_says_how_to_get_one():
    doc = region_doc()
    doc["certified_region"] = None
    for c in doc["conjuncts"]:
        c["methods"] = [m for m in c["methods"] if m["method"] != "paved"]
    req = {f["key"]: f for f in view.figure_requests(doc)}["region"]
    assert req["data"] is None and "--at-delta" in req["why"]


# ---------------------------------------------------------------------------------------------
# the phase-plane figure and the tube


def _runs_inside(t, lo, hi, runs, tol=1e-9):
    """Every sample of every run lies in a box whose time interval holds the sample's time."""
    T = np.array(t)
    lo, hi = np.array(lo), np.array(hi)
    n = 0
    for r in runs:
        for tt, x in zip(r["times"], r["states"]):
            ks = np.flatnonzero((T[:-1] <= tt + 1e-12) & (T[1:] >= tt - 1e-12))
            assert ks.size, f"t = {tt} lies outside the tube's time span"
            x = np.array(x, dtype=float)
            assert any(np.all(x >= lo[k] - tol) and np.all(x <= hi[k] + tol) for k in ks), \
                f"the run {r.get('label')} leaves the tube at t = {tt}: x = {x}"
            n += 1
    return n


def test_the_tube_contains_every_drawn_monte_carlo_sample():
    """Soundness: the proved tube (the binding cell's, at δ = δᵀ) holds every sample of the runs
    simulated at δᵀ from that cell, and those are the samples drawn."""
    doc = region_doc()
    data = figdata.phase_plane_data(doc)
    pp = doc["phase_plane"]
    tube = evidence.tube(doc["conjuncts"][pp["conjunct"]])
    assert pp["delta"] == doc["delta"] and tube["delta"] >= pp["delta"]
    assert tube["initial"] == pp["initial"]
    n = _runs_inside(tube["t"], tube["lo"], tube["hi"], pp["trajectories"])
    assert n > 100 and len(pp["trajectories"]) >= 6
    # the drawn runs are these samples, projected on the plane
    a, b = (tube["states"].index(s) for s in data["axes"])
    for r, dr in zip(pp["trajectories"], data["runs"]):
        assert dr["x"] == [s[a] for s in r["states"]] and dr["y"] == [s[b] for s in r["states"]]
    # and every run starts in the tube's initial box
    for r in pp["trajectories"]:
        assert all(tube["initial"][k][0] <= v <= tube["initial"][k][1] for k, v in r["x0"].items())


def test_the_paved_tube_is_the_binding_cells_at_its_delta():
    doc = region_doc()
    i, c = figdata.binding_conjunct(doc)
    assert evidence.chosen(c)["method"] == "paved"
    ev = _paved(doc, i)
    tube = ev["tube"]
    assert tube["initial"] == ev["binding_cell"]["box"] and tube["delta"] == ev["binding_cell"]["delta"]
    # the first box holds the initial box
    for j, nm in enumerate(tube["states"]):
        assert tube["lo"][0][j] <= tube["initial"][nm][0] and tube["hi"][0][j] >= tube["initial"][nm][1]
    assert len(tube["lo"]) <= 300 and len(tube["t"]) == len(tube["lo"]) + 1


def test_the_figures_read_the_tube_of_whichever_method_decided():
    """One mechanism: a tube method of another kind (the coming ``tvlin``) that decided the
    conjunct is read by its ``tube`` field, not by its name."""
    doc = region_doc()
    i, c = figdata.binding_conjunct(doc)
    m = evidence.chosen(c)
    tube = copy.deepcopy(m["evidence"]["tube"])
    m.update(method="tvlin")
    m["evidence"] = {"kind": "tvlin", "value": c["certified"], "tube": tube}
    c["method"] = "tvlin"
    assert evidence.tube(c) == tube
    reqs = {f["key"]: f for f in view.figure_requests(doc)}
    assert reqs["phase-plane"]["data"]["boxes"][0]["x"] == [tube["lo"][0][0], tube["hi"][0][0]]
    assert reqs[f"tube-{i}"]["data"]["states"][0]["lower"] == [r[0] for r in tube["lo"]]
    # the paving layer is gone with the paved method; the certified region remains
    assert [L["kind"] for L in reqs["region"]["data"]["layers"]] == ["region"]


def test_phase_plane_boxes_grid_and_ranges_are_the_certificates():
    doc = region_doc()
    pp = doc["phase_plane"]
    data = figdata.phase_plane_data(doc)
    tube = evidence.tube(doc["conjuncts"][pp["conjunct"]])
    a, b = (tube["states"].index(s) for s in pp["axes"])
    assert [bx["x"] for bx in data["boxes"]] == [[lo[a], hi[a]] for lo, hi in zip(tube["lo"], tube["hi"])]
    assert [bx["y"] for bx in data["boxes"]] == [[lo[b], hi[b]] for lo, hi in zip(tube["lo"], tube["hi"])]
    assert data["grid"]["h"] == pp["grid"]["h"]
    # the safe set is the binding predicate's: settle = 0.5 − |p| (v does not enter it)
    assert pp["predicate"] == "settle" and pp["axes"] == ["p", "v"]
    for j, y in enumerate(pp["grid"]["y"]):
        for k, x in enumerate(pp["grid"]["x"]):
            assert pp["grid"]["h"][j][k] == pytest.approx(0.5 - abs(x), abs=1e-12)
    assert data["boundary"]
    fig, (ax,) = draw("phase_plane_plot", data)
    assert data["xlim"] == [pp["grid"]["x"][0], pp["grid"]["x"][-1]]
    assert list(ax.get_xlim()) == pytest.approx(data["xlim"])
    assert list(ax.get_ylim()) == pytest.approx([pp["grid"]["y"][0], pp["grid"]["y"][-1]])
    # the grid covers the tube and the runs (the figure never cuts the tube off)
    assert data["xlim"][0] <= min(bx["x"][0] for bx in data["boxes"]) and \
        data["xlim"][1] >= max(bx["x"][1] for bx in data["boxes"])
    coll = next(c for c in ax.collections if c.get_gid() == "tube")
    assert len(coll.get_paths()) == len(data["boxes"])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("p (m)", "v (m/s)")


def test_tube_downsampling_keeps_every_proved_box_inside_a_drawn_one():
    """tube_summary's hulls: each original step's box and time interval lie inside the drawn box
    that covers them, and a short tube is kept as it is."""
    from stlc.certify.linearised import Tube, tube_summary

    rng = np.random.default_rng(3)
    for N1, h in ((1001, 0.01), (300, 0.02), (7, 0.5)):
        xs = np.array([0.5, -1.0, 0.0])
        off = rng.normal(size=(N1, 3))
        lo, hi = off - rng.uniform(0, 1, (N1, 3)), off + rng.uniform(0, 1, (N1, 3))
        ctx = SimpleNamespace(names=["a", "b", "c"], h=h, initial=(xs - 0.1, xs + 0.1),
                              _boxes=lambda o_lo, o_hi: (xs + o_lo, xs + o_hi))
        s = tube_summary(ctx, Tube(True, lo, hi, 1), 0.3)
        t, glo, ghi = np.array(s["t"]), np.array(s["lo"]), np.array(s["hi"])
        assert len(glo) <= 300 and len(t) == len(glo) + 1 and s["states"] == ["a", "b", "c"]
        assert t[0] == 0.0 and t[-1] == pytest.approx(N1 * h)
        if N1 <= 300:
            assert np.array_equal(glo, xs + lo) and np.array_equal(ghi, xs + hi)
        for k in range(N1):
            j = int(np.searchsorted(t, k * h + 0.5 * h) - 1)
            assert t[j] <= k * h + 1e-12 and (k + 1) * h <= t[j + 1] + 1e-12
            assert np.all(glo[j] <= xs + lo[k]) and np.all(ghi[j] >= xs + hi[k])


def test_a_certificate_of_the_earlier_tube_form_still_draws_its_tube():
    old = {"t": [0.0, 0.5], "step": 0.5, "lower": {"x": [-0.1, -0.2]}, "upper": {"x": [0.1, 0.3]}}
    c = {"method": "theorem 2: linearised", "details": {"linearised": {"tube": old}}}
    t = evidence.tube(c)
    assert t == {"t": [0.0, 0.5, 1.0], "lo": [[-0.1], [-0.2]], "hi": [[0.1], [0.3]], "states": ["x"]}


def figure_page(doc: dict, keys=("region", "phase-plane")) -> str:
    """A page of the report's CSS with the figures ``keys`` of ``doc`` drawn by the report's own
    figure macro (the whole report would draw every figure)."""
    from stlc.report import html as report_html

    env = report_html.environment()
    macro = env.get_template("_macros.html.j2").module.figure
    reqs = {f["key"]: f for f in view.figure_requests(doc)}
    body = []
    for k in keys:
        report_html._draw(reqs[k])
        body.append(str(macro(reqs[k])))
    css = env.get_template("report.css").render()
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"/><title>t</title><style>" + css
            + "</style></head><body><main><div class=\"figgrid\">" + "".join(body) + "</div></main></body></html>")


def test_html_has_both_figures_with_alt_text():
    text = figure_page(region_doc())
    for fid in ("fig-region", "fig-phase-plane"):
        start = text.index(f'<figure id="{fid}"')
        block = text[start:text.index("</figure>", start)]
        assert 'role="img"' in block and "<svg" in block
        alt = block.split('aria-label="', 1)[1].split('"', 1)[0]
        assert len(alt) > 40, alt
    region_alt = text.split('aria-label="', 1)[1].split('"', 1)[0]
    assert "p (m) against v (m/s)" in region_alt and "counterexample" in region_alt


# ---------------------------------------------------------------------------------------------
# fresh runs of the pipeline


@pytest.mark.slow
@pytest.mark.parametrize("example", ["double_integrator", "duffing", "vanderpol"])
def test_fresh_certificates_tube_contains_its_runs_and_the_figures_draw(example):
    import stlc

    cert = stlc.check(str(ROOT / "examples" / f"{example}.stl"), trials=50, seed=1, cache=False)
    doc = cert.to_json()
    pp = doc["phase_plane"]
    assert pp is not None and pp["delta"] == doc["delta"]
    tube = evidence.tube(doc["conjuncts"][pp["conjunct"]])
    assert _runs_inside(tube["t"], tube["lo"], tube["hi"], pp["trajectories"]) > 100
    for key in ("region", "phase-plane"):
        req = {f["key"]: f for f in view.figure_requests(doc)}[key]
        if req["data"] is not None:
            draw(req["plot"], req["data"])
        else:
            assert "not available" in req["why"]
