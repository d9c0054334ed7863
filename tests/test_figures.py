"""Figures tell the truth: each figure's data object (stlc.report.figdata) is checked against the
certificate's numbers, and the drawing against its data object (axis ranges, colour norms, legend
texts), from the hand-made certificates in tests/data/certificates and new-style variants of them
(units, per-conjunct histograms, a recorded binding predicate, a nominal run from the worst x₀,
a boundary value) built here."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import TwoSlopeNorm
from matplotlib.legend import Legend

from stlc.report import figdata, figures, view

DATA = Path(__file__).parent / "data" / "certificates"


def load(name: str) -> dict:
    return json.loads((DATA / f"{name}.json").read_text(encoding="utf-8"))


UNITS = {"x": "m", "v": "m/s", "theta": "rad", "dtheta": "rad/s"}


def new_style(name: str = "certified") -> dict:
    """An old-style test certificate with the keys other changes add: units per state, a
    per-conjunct Monte Carlo histogram and out-of-domain counts, the nominal run from the worst
    trial's x₀, the binding predicate of the counterexample and a δ⁰ boundary value."""
    doc = load(name)
    for s in doc["model"]["states"]:
        s["unit"] = UNITS[s["name"]]
    val = doc["validation"]
    worst = next(t for t in val["trajectories"] if t["label"] == "worst")
    worst["x0"] = {"x": 0.02, "v": -0.01, "theta": 0.025, "dtheta": -0.02}
    nominal = next(t for t in val["trajectories"] if t["label"] == "nominal")
    nominal["x0"] = dict(worst["x0"])
    val["conjuncts"] = [
        {"formula": "F[0, 2] mu1", "min_robustness": 0.02, "satisfied": 998,
         "histogram": {"edges": [0.02, 0.05, 0.08, 0.11], "counts": [10, 600, 388]}},
        {"formula": "G[0, 2] mu2", "min_robustness": 0.6, "satisfied": 998,
         "histogram": {"edges": [0.6, 0.7, 0.8, 0.9], "counts": [5, 500, 493]}},
    ]
    val["left_domain_count"] = 2
    val["in_domain_violations"] = 0
    ce = doc["falsification"]["counterexample"]
    t = ce["times"]
    ce["predicates"] = {"mu1": [0.2 - 0.1 * x for x in t], "mu2": [0.5 - 0.3 * x for x in t]}
    ce["binding"] = {"predicate": "mu2", "time": 1.68}
    doc["conjuncts"][1]["details"]["boundary_value"] = -3.5
    return doc


def draw(plot: str, data):
    """Draw with the report's style; returns (figure, axes list) with a renderer attached."""
    with figures.style("test"):
        out = figures.PLOTS[plot](data)
    axes = out if isinstance(out, list) else [out]
    fig = axes[0].figure
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig, axes


def request(doc: dict, key: str) -> dict:
    reqs = {f["key"]: f for f in view.figure_requests(doc)}
    assert not reqs[key]["why"], reqs[key]["why"]
    return reqs[key]


# ---------------------------------------------------------------------------------------------
# counterexample


def test_counterexample_is_drawn_against_time_up_to_the_horizon():
    doc = load("certified")
    ce = doc["falsification"]["counterexample"]
    data = request(doc, "counterexample")["data"]
    horizon = ce["times"][-1]
    assert horizon == 2.0 and data["xlim"] == [0.0, horizon]
    # ‖d(t)‖ is drawn at the sample times (not the sample index), held to the horizon
    assert data["d_times"][:-1] == ce["times"][:len(ce["disturbance"])]
    assert max(data["d_times"]) == horizon and min(data["d_times"]) == 0.0
    np.testing.assert_allclose(data["d_norm"][:-1], np.linalg.norm(np.array(ce["disturbance"]), axis=1))
    fig, axes = draw("counterexample_plot", data)
    for ax in axes:
        assert ax.get_xlim() == (0.0, horizon)
        assert ax.get_xlabel() == "t (s)"
    step_line = next(ln for ln in axes[1].get_lines() if ln.get_label() == "‖d(t)‖₂")
    assert step_line.get_xdata().max() == horizon


def test_counterexample_with_disturbance_rows_one_fewer_than_times():
    """The pipeline's layout: disturbance[k] held on [t_k, t_{k+1}), 200 rows for 201 samples."""
    doc = load("certified")
    ce = doc["falsification"]["counterexample"]
    ce["times"] = [k * 0.01 for k in range(201)]
    ce["states"] = [ce["states"][0]] * 201
    ce["disturbance"] = [[0.1, 0.2, 0.0, 0.0]] * 200
    data = figdata.counterexample_data(doc)
    assert data["d_times"][0] == 0.0 and data["d_times"][-1] == ce["times"][-1] == 2.0
    assert len(data["d_times"]) == 201 and data["xlim"] == [0.0, 2.0]
    assert data["d_norm"][0] == pytest.approx(math.hypot(0.1, 0.2))


def test_counterexample_marks_the_recorded_binding_predicate():
    doc = new_style()
    data = request(doc, "counterexample")["data"]
    b = data["binding"]
    assert b["predicate"] == "mu2" and b["time"] == 1.68 and b["how"] == "recorded by the falsifier"
    ce = doc["falsification"]["counterexample"]
    k = min(range(len(ce["times"])), key=lambda i: abs(ce["times"][i] - 1.68))
    assert b["value"] == pytest.approx(ce["predicates"]["mu2"][k])
    assert b["label"].startswith("μ₂ fails") and "t = 1.68 s" in b["label"]
    fig, axes = draw("counterexample_plot", data)
    assert len(axes) == 3
    h = axes[2]
    assert any(ln.get_label() == "threshold h = 0" and list(ln.get_ydata()) == [0.0, 0.0] for ln in h.get_lines())
    marks = [ln for ln in h.get_lines() if ln.get_label() == b["label"]]
    assert marks and marks[0].get_xdata()[0] == 1.68


def test_counterexample_binding_computed_from_the_predicates_when_not_recorded():
    doc = new_style()
    del doc["falsification"]["counterexample"]["binding"]
    t = doc["falsification"]["counterexample"]["times"]
    # G[0,2] mu2 fails first where 0.5 − 0.3 t < 0, i.e. after t = 5/3; F[0,2] mu1 holds at t = 0
    b = figdata.counterexample_data(doc)["binding"]
    first = next(x for x in t if 0.5 - 0.3 * x < 0)
    assert b["predicate"] == "mu2" and b["time"] == first and b["conjunct"] == "G[0, 2] mu2"
    # an F conjunct fails when h < 0 all over its window: marked where h is highest
    doc["falsification"]["counterexample"]["predicates"] = {"mu1": [-0.3 + 0.1 * x for x in t],
                                                            "mu2": [0.5 for _ in t]}
    b = figdata.counterexample_data(doc)["binding"]
    assert b["predicate"] == "mu1" and b["time"] == 2.0 and b["value"] == pytest.approx(-0.1)


# ---------------------------------------------------------------------------------------------
# certified ≤ true ≤ falsified


def _shown(data: dict) -> list[float]:
    return [m["value"] for m in data["markers"]]


def test_interval_chart_is_scaled_to_the_values_not_to_the_search_cap():
    doc = load("certified")
    doc["delta"], doc["paper_delta"] = 0.2057, -0.7544
    doc["falsification"].update(delta_upper=0.3632, cap=498.2)
    doc["validation"]["delta"] = 0.2057
    data = figdata.interval_data(doc)
    vals = _shown(data)
    assert sorted(vals) == [0.2057, 0.2057, 0.3632]
    lo, hi = data["xlim"]
    assert lo >= min(vals) / 2 and hi <= 2 * max(vals), data["xlim"]   # within 2× of the values
    assert not data["log"] and data["cap"] == 498.2
    assert data["ticks"] and all(lo <= t <= hi for t in data["ticks"]) and len(data["tick_labels"]) == len(data["ticks"])
    assert [o["key"] for o in data["off_scale"]] == ["paper"] and "no bound" in data["off_scale"][0]["label"]
    fig, (ax,) = draw("interval_plot", data)
    assert ax.get_xlim() == pytest.approx((lo, hi))
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == data["tick_labels"] and all(labels)


def test_interval_chart_without_a_violation_does_not_run_to_the_cap():
    doc = load("certified")
    doc["falsification"].update(delta_upper=None, counterexample=None, cap=800.0)
    data = figdata.interval_data(doc)
    assert data["xlim"][1] <= 2 * max(_shown(data))
    assert data["band"]["kind"] == "open" and "800" in data["band"]["label"]


def test_interval_chart_log_scale_and_a_paper_value_far_below():
    doc = load("certified")
    doc["delta"], doc["paper_delta"] = 0.03182, 0.002
    doc["falsification"].update(delta_upper=0.1764)
    doc["validation"]["delta"] = 0.03182
    data = figdata.interval_data(doc)
    assert data["log"] and data["xlim"][0] >= 0.002 / 2 and data["xlim"][1] <= 2 * 0.1764
    assert data["tick_labels"] and all(data["xlim"][0] <= t <= data["xlim"][1] for t in data["ticks"])
    fig, (ax,) = draw("interval_plot", data)
    assert ax.get_xscale() == "log" and [t.get_text() for t in ax.get_xticklabels()] == data["tick_labels"]
    for tiny in (1.53e-05, 2.76e-35):  # the single integrator's and the Segway's paper values: off-scale marks
        doc["paper_delta"] = tiny
        data = figdata.interval_data(doc)
        assert data["off_scale"][0]["value"] == tiny and "off-scale" in data["off_scale"][0]["label"]
        assert data["xlim"][0] >= 0.03182 / 2


# ---------------------------------------------------------------------------------------------
# δ⁰(γ)


def test_delta0_gamma_plots_the_certificates_values_and_the_boundary_asymptote():
    doc = new_style()
    c = doc["conjuncts"][1]
    data = request(doc, "delta0-gamma-1")["data"]
    assert data["gamma"] == [g for g, _ in c["delta0_by_gamma"]]
    assert data["value"] == [v for _, v in c["delta0_by_gamma"]]
    assert data["boundary_value"] == -3.5
    fig, (ax,) = draw("delta0_gamma_plot", data)
    curve = ax.get_lines()[0]
    np.testing.assert_array_equal(curve.get_xdata(), data["gamma"])
    np.testing.assert_array_equal(curve.get_ydata(), [np.nan if v is None else v for v in data["value"]])
    asym = [ln for ln in ax.get_lines() if "boundary value" in ln.get_label()]
    assert asym and set(asym[0].get_ydata()) == {-3.5}
    texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert not any("best" in t for t in texts), texts
    assert ax.get_ylim()[0] <= min(v for v in data["value"] if v is not None)


def test_delta0_gamma_caption_flags_grid_values_that_disagree_with_the_table():
    doc = load("certified")
    c = doc["conjuncts"][1]
    data = figdata.delta0_gamma_data(c)
    top = max(v for _, v in c["delta0_by_gamma"] if v is not None)
    assert data["largest"]["value"] == top
    assert data["consistent"] == math.isclose(top, c["paper"], rel_tol=1e-6)
    c["delta0_by_gamma"] = [[1.0, -2.0], [10.0, -0.75], [100.0, -1.0]]
    c["paper"] = -0.75
    data = figdata.delta0_gamma_data(c)
    assert data["consistent"] and "Note" not in figdata.delta0_gamma_caption(data)
    c["delta0_by_gamma"][2][1] = 11.0
    assert "not the table's δ⁰" in figdata.delta0_gamma_caption(figdata.delta0_gamma_data(c))


# ---------------------------------------------------------------------------------------------
# δ⁰ landscape


def test_landscape_colour_map_is_diverging_centred_at_zero_and_clipped_at_quantiles():
    doc = load("certified")
    c = doc["conjuncts"][1]
    s0 = c["details"]["landscape"][0]
    # a singularity (∇h = 0) must not set the colour range
    s0["values"][3][3] = 140000.0
    data = figdata.landscape_data(doc, c)
    for s_in, s in zip(c["details"]["landscape"], data["slices"]):
        finite = np.array([v for row in s_in["values"] for v in row if v is not None], dtype=float)
        q_lo, q_hi = np.quantile(finite, [0.02, 0.98])
        n = s["norm"]
        assert n["vcenter"] == 0.0 and n["vmin"] < 0 < n["vmax"]
        assert n["vmax"] == pytest.approx(q_hi if q_hi > 0 else -q_lo)
        assert n["vmin"] == pytest.approx(q_lo if q_lo < 0 else -n["vmax"])
        assert n["data_max"] == pytest.approx(finite.max())
    assert data["slices"][0]["norm"]["vmax"] < 140000.0 and data["slices"][0]["norm"]["clipped_high"] >= 1
    caption = request(doc, "landscape-1")["caption"]
    assert "centred at 0" in caption and "2 % and 98 % quantiles" in caption
    fig, axes = draw("landscape_plot", data)
    for ax, s in zip(axes, data["slices"]):
        mesh = ax.collections[0]
        assert isinstance(mesh.norm, TwoSlopeNorm) and mesh.norm.vcenter == 0.0
        assert (mesh.norm.vmin, mesh.norm.vmax) == pytest.approx((s["norm"]["vmin"], s["norm"]["vmax"]))
        assert mesh.get_cmap().name == "RdBu"


def test_quantile_matches_numpy():
    rng = np.random.default_rng(3)
    xs = list(rng.normal(size=37))
    for q in (0.0, 0.02, 0.5, 0.98, 1.0):
        assert figdata.quantile(xs, q) == pytest.approx(float(np.quantile(xs, q)))


# ---------------------------------------------------------------------------------------------
# trajectories


def test_nominal_run_from_the_worst_trials_x0_is_labelled_so():
    data = request(new_style(), "trajectories")["data"]
    assert data["nominal_from"] == "worst"
    nominal = next(r for r in data["runs"] if r["label"] == "nominal")
    assert nominal["legend"].startswith("nominal (no disturbance) from the worst trial's x₀")
    fig, axes = draw("trajectories_plot", data)
    texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any(t.startswith("nominal (no disturbance) from the worst trial's x₀") for t in texts)
    caption = request(new_style(), "trajectories")["caption"]
    assert "from the worst trial's x₀" in caption


def test_nominal_run_from_elsewhere_does_not_claim_the_worst_x0():
    doc = new_style()
    nominal = next(t for t in doc["validation"]["trajectories"] if t["label"] == "nominal")
    nominal["x0"] = {"x": 0.0, "v": 0.0, "theta": 0.0, "dtheta": 0.0}
    data = figdata.trajectories_data(doc)
    legend = next(r for r in data["runs"] if r["label"] == "nominal")["legend"]
    assert data["nominal_from"] == "other" and "worst" not in legend and "θ = 0" in legend
    old = figdata.trajectories_data(load("certified"))   # old certificates record no x₀
    assert old["nominal_from"] == "unknown"
    assert "worst" not in next(r for r in old["runs"] if r["label"] == "nominal")["legend"]


def test_states_carry_units_when_the_model_gives_them_and_greek_names():
    data = figdata.trajectories_data(new_style())
    titles = [p["title"] for p in data["panels"]]
    assert titles[:4] == ["x (m)", "v (m/s)", "θ (rad)", "dθ (rad/s)"]
    assert titles[4:] == ["h of μ₁ (threshold h = 0)", "h of μ₂ (threshold h = 0)"]
    assert data["xlim"] == [0.0, 2.0] and data["xlabel"] == "t (s)"
    plain = figdata.trajectories_data(load("certified"))
    assert [p["title"] for p in plain["panels"]][:4] == ["x", "v", "θ", "dθ"]
    ce = figdata.counterexample_data(new_style())
    assert [s["label"] for s in ce["states"]] == ["x (m)", "v (m/s)", "θ (rad)", "dθ (rad/s)"]
    land = figdata.landscape_data(new_style(), new_style()["conjuncts"][1])
    assert (land["slices"][0]["xlabel"], land["slices"][0]["ylabel"]) == ("θ (rad)", "dθ (rad/s)")
    assert figdata.state_label("omega", " ") == "ω" and figdata.state_label("x1", "m") == "x1 (m)"


# ---------------------------------------------------------------------------------------------
# robustness map


def test_robustness_map_shows_its_span_and_keeps_a_minimum_span():
    doc = load("certified")
    c = doc["conjuncts"][0]
    rmap = c["details"]["robustness_map"]
    base = 0.9
    rmap["values"] = [[base + 1.5e-4 * ((i + j) % 3) / 2 for i in range(len(rmap["x"]))] for j in range(len(rmap["y"]))]
    data = figdata.robustness_map_data(doc, c)
    assert data["span"] == pytest.approx(1.5e-4)
    assert data["widened"] and data["vmax"] - data["vmin"] == pytest.approx(figdata.MIN_SPAN_FRACTION * (base + 1.5e-4))
    assert data["vmin"] <= base and data["vmax"] >= base + 1.5e-4
    caption = request(doc, "robustness-map-0")["caption"]
    assert "span 1.5 × 10⁻⁴" in caption and "colour scale spans" in caption
    fig, (ax, *_) = draw("robustness_map_plot", data)
    mesh = ax.collections[0]
    assert (mesh.norm.vmin, mesh.norm.vmax) == pytest.approx((data["vmin"], data["vmax"]))
    # a map whose values already span more keeps its own range
    rmap["values"] = [[0.1 + 0.01 * i for i in range(len(rmap["x"]))] for _ in rmap["y"]]
    data = figdata.robustness_map_data(doc, c)
    assert not data["widened"] and (data["vmin"], data["vmax"]) == pytest.approx((0.1, 0.1 + 0.01 * (len(rmap["x"]) - 1)))


def test_robustness_map_of_a_point_initial_set_is_a_note_not_an_empty_chart():
    doc = load("certified")
    rmap = doc["conjuncts"][0]["details"]["robustness_map"]
    rmap["x"] = [0.0] * len(rmap["x"])
    rmap["y"] = [0.0] * len(rmap["y"])
    req = {f["key"]: f for f in view.figure_requests(doc)}["robustness-map-0"]
    assert req["data"] is None and "single point" in req["why"]


def test_robustness_map_changing_sign_is_diverging_at_zero():
    doc = load("certified")
    c = doc["conjuncts"][0]
    rmap = c["details"]["robustness_map"]
    rmap["values"] = [[-0.2 + 0.05 * i for i in range(len(rmap["x"]))] for _ in rmap["y"]]
    data = figdata.robustness_map_data(doc, c)
    assert data["diverging"] and data["zero_contour"]
    fig, (ax, *_) = draw("robustness_map_plot", data)
    assert isinstance(ax.collections[0].norm, TwoSlopeNorm) and ax.collections[0].norm.vcenter == 0.0


# ---------------------------------------------------------------------------------------------
# Monte Carlo histograms


def test_histogram_per_conjunct_with_the_out_of_domain_count():
    doc = new_style()
    req = request(doc, "histogram")
    data = req["data"]
    assert data["per_conjunct"] and [p["title"] for p in data["panels"]] == ["ρ of F[0, 2] mu1", "ρ of G[0, 2] mu2"]
    for p, c in zip(data["panels"], doc["validation"]["conjuncts"]):
        assert p["counts"] == c["histogram"]["counts"] and p["edges"] == c["histogram"]["edges"]
        assert p["min_robustness"] == c["min_robustness"]
    assert "2 left the domain X (not counted satisfied)" in data["title"]
    assert "left the domain" in req["caption"]
    fig, axes = draw("histogram_plot", data)
    assert len(axes) == 2
    for ax, p in zip(axes, data["panels"]):
        heights = [r.get_height() for r in ax.patches]
        assert heights == p["counts"]


def test_histogram_falls_back_on_the_aggregate_for_old_certificates():
    doc = load("certified")
    data = figdata.histogram_data(doc)
    assert not data["per_conjunct"] and len(data["panels"]) == 1
    assert data["panels"][0]["counts"] == doc["validation"]["histogram"]["counts"]
    # the zero line is shown when near the data, else the panel says where it is
    p = data["panels"][0]
    edges = doc["validation"]["histogram"]["edges"]
    assert p["zero_shown"] == (edges[0] - 2 * (edges[-1] - edges[0]) <= 0 <= edges[-1] + 2 * (edges[-1] - edges[0]))
    far = copy.deepcopy(doc)
    far["validation"]["histogram"] = {"edges": [0.20, 0.21, 0.22], "counts": [3, 4]}
    p = figdata.histogram_data(far)["panels"][0]
    assert not p["zero_shown"] and "left of the chart" in p["note"] and p["xlim"][0] > 0.19


# ---------------------------------------------------------------------------------------------
# layout: no clipped text, no legend over data


def off_scale_paper() -> dict:
    """The single integrator's verdict chart: a paper value 2000× below δᵀ (a long legend entry)."""
    doc = load("certified")
    doc.update(delta=0.03182, paper_delta=1.53e-05)
    doc["falsification"].update(delta_upper=0.1764)
    doc["validation"]["delta"] = 0.03182
    return doc


def undisturbed() -> dict:
    """A counterexample at ‖d‖ = 0: the task fails without disturbance."""
    doc = new_style()
    ce = doc["falsification"]["counterexample"]
    ce["delta"] = 0.0
    ce["disturbance"] = [[0.0] * 4 for _ in ce["disturbance"]]
    doc["falsification"]["delta_upper"] = 0.0
    return doc


def test_counterexample_without_disturbance_says_so():
    data = figdata.counterexample_data(undisturbed())
    assert data["delta"] == 0.0 and data["d_title"] == "‖d‖ = 0: fails undisturbed"
    assert set(data["d_norm"]) == {0.0}


FIGURE_DOCS = {"certified": lambda: load("certified"), "new_style": new_style, "off_scale": off_scale_paper,
               "undisturbed": undisturbed,
               "unsound": lambda: load("unsound"), "not_certified": lambda: load("not_certified"),
               "region": lambda: load("region")}


LAYOUT_FAST_DOCS = {"new_style", "off_scale"}


def _all_requests():
    for name, make in FIGURE_DOCS.items():
        doc = make()
        v = view.build_view(doc)
        reqs = [f for f in v["figures"] if not f["why"]]
        if v["verdict"]["interval"]:
            reqs.append({"key": "interval", "plot": "interval_plot", "data": v["verdict"]["interval"]})
        for f in reqs:
            # slow: ~0.5 s per figure drawn; every figure kind is drawn fast for the new-style and
            # the off-scale documents (the layouts most likely to overflow), the rest with -m slow
            marks = () if name in LAYOUT_FAST_DOCS else (pytest.mark.slow,)
            yield pytest.param(f["plot"], f["data"], id=f"{name}-{f['key']}", marks=marks)


@pytest.mark.parametrize("plot, data", list(_all_requests()))
def test_no_text_outside_the_figure_and_no_legend_over_an_axes(plot, data):
    fig, _ = draw(plot, data)
    renderer = fig.canvas.get_renderer()
    # everything drawn (tick labels in view, titles, legends, colour bars) lies inside the figure
    tight = fig.get_tightbbox(renderer)   # inches
    w, h = fig.get_size_inches()
    assert tight.x0 >= -0.01 and tight.y0 >= -0.01 and tight.x1 <= w + 0.01 and tight.y1 <= h + 0.01, \
        f"drawn content {tight} exceeds the figure (0, 0, {w}, {h})"
    axes_boxes = [a.get_window_extent(renderer) for a in fig.axes if a.get_visible()]
    for lg in fig.findobj(Legend):
        e = lg.get_window_extent(renderer)
        for ab in axes_boxes:
            assert not e.overlaps(ab), f"legend {[t.get_text() for t in lg.get_texts()]} overlaps an axes"
