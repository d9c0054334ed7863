"""stlc compare and stlc sweep: every row (point) is the result ``stlc check`` gives for that
model (parameter value) with the same options; a parallel run equals the serial one; the figure
data objects show the table's numbers; the Python API's typed results.

The plant is a one-state integrator ``x' = u`` under ``u = -k x``: a check takes well under a
second with the options in ``FAST`` (a coarse grid, a few Monte Carlo trials, a short
falsification), so the whole module stays fast.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import stlc
from stlc.cli import main
from stlc.comparison import Comparison, Row, Sweep, SweepAxis, parse_range
from stlc.errors import UsageError
from stlc.report import figdata
from stlc.report.comparison import best_point, format_comparison, rankings

ROOT = Path(__file__).resolve().parent.parent

SPEC = """predicate stay = 1 - x^2 >= 0
predicate settle = 0.5 - abs(x) >= 0
initial x in [-0.2, 0.2]
spec = G[0,1] stay & G[0.5,1] settle
"""

#: a second task on the same model: settle tighter, later
SPEC_TIGHT = """predicate stay = 1 - x^2 >= 0
predicate settle = 0.3 - abs(x) >= 0
initial x in [-0.2, 0.2]
spec = G[0,1] stay & G[0.8,1] settle
"""


def plant(name: str, k: str | float, *, parameters: str = "") -> str:
    return f"""name: {name}
states:
  - {{name: x, min: -1.0, max: 1.0}}
inputs:
  - {{name: u}}
{parameters}dynamics:
  x: u
controller:
  type: linear
  K: [{k}]
"""


FAST = ["--trials", "20", "--falsify-evaluations", "200", "--cells", "8", "--resolution", "11"]
FAST_API = {"trials": 20, "falsify_evaluations": 200, "cells": 8, "resolution": 11}
SWEEP_FAST = ["--falsify-evaluations", "200", "--cells", "8", "--resolution", "11"]
SWEEP_API = {"falsify_evaluations": 200, "cells": 8, "resolution": 11}
K_VALUES = (1.0, 3.5, 6.0)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    (d / "task.stl").write_text(SPEC)
    (d / "tight.stl").write_text(SPEC_TIGHT)
    (d / "slow.yaml").write_text(plant("gain_2", 2))
    (d / "fast.yaml").write_text(plant("gain_5", 5))
    (d / "gain.yaml").write_text(plant("gain_k", "k", parameters="parameters: {k: 2}\n"))
    for k in K_VALUES:
        (d / f"fixed_{k:g}.yaml").write_text(plant(f"gain_{k:g}", k))
    return d


def _check_json(d: Path, spec: str, model: str, opts: list[str], out: str) -> dict:
    rc = main(["check", str(d / spec), "--model", str(d / model), "--json", str(d / out), "--quiet", *opts])
    assert rc in (0, 1)
    return json.loads((d / out).read_text())


@pytest.fixture(scope="module")
def compared(files):
    """``stlc compare`` of the two gains on one spec (JSON), and ``stlc check`` of each alone."""
    d = files
    rc = main(["compare", str(d / "task.stl"), "--model", str(d / "slow.yaml"), "--model", str(d / "fast.yaml"),
               "--json", str(d / "cmp.json"), "--report", str(d / "cmp.html"), "--plot", str(d / "cmp.svg"), "--quiet",
               *FAST])
    assert rc == 0
    cmp = json.loads((d / "cmp.json").read_text())
    checks = [_check_json(d, "task.stl", m, FAST, f"check_{m}.json") for m in ("slow.yaml", "fast.yaml")]
    return cmp, checks


@pytest.fixture(scope="module")
def swept(files):
    """``stlc sweep`` of the gain over K_VALUES (serial), as JSON."""
    d = files
    rc = main(["sweep", str(d / "task.stl"), "--model", str(d / "gain.yaml"), "--param", "k=1:6:3",
               "--json", str(d / "sweep.json"), "--report", str(d / "sweep.html"), "--quiet", *SWEEP_FAST])
    assert rc == 0
    return json.loads((d / "sweep.json").read_text())


# ------------------------------------------------------------------------------------ compare


def _falsified(cert: dict):
    return (cert.get("falsification") or {}).get("delta_upper")


def test_compare_rows_equal_the_individual_checks(compared):
    cmp, checks = compared
    assert cmp["schema"] == "stlc.comparison/1" and cmp["kind"] == "models"
    assert [r["label"] for r in cmp["rows"]] == ["gain_2", "gain_5"]
    for row, cert in zip(cmp["rows"], checks):
        assert cert["verdict"] == "certified"
        assert row["verdict"] == cert["verdict"]
        assert row["delta"] == cert["delta"]                    # certified δ, bit for bit
        assert row["delta_upper"] == _falsified(cert)           # falsified δ_upper
        assert row["delta_upper"] is not None
        assert row["ratio"] == cert["delta"] / _falsified(cert)
        assert row["monte_carlo"]["min_robustness"] == cert["validation"]["min_robustness"]
        assert row["monte_carlo"]["trials"] == cert["validation"]["trials"] == 20
        assert row["controller"]["K"] == cert["model"]["controller"]["K"]
        # the single point X₀ far from x*: the paving's one cell, proved by the reference tube
        assert row["method"] == "tubes over a paving of X₀ (linearised at x* or along each cell's reference, or moved by their faces) (Thm 2)"
    # the larger gain rejects more; both rankings say so
    assert cmp["rows"][1]["delta"] > cmp["rows"][0]["delta"]
    assert cmp["ranking"]["certified"] == ["gain_5", "gain_2"]
    assert cmp["ranking"]["falsified"] == ["gain_5", "gain_2"]
    assert cmp["ranking"]["agree"] is True


def test_compare_gains_column_shows_each_controller(compared):
    cmp, _ = compared
    assert [r["controller"]["K"] for r in cmp["rows"]] == [[[2.0]], [[5.0]]]
    text = format_comparison(cmp)
    assert "K = [2]" in text and "K = [5]" in text


def test_compare_plot_file_is_the_bracket_chart(compared, files):
    svg = (files / "cmp.svg").read_text(encoding="utf-8")
    assert "<svg" in svg
    for r in compared[0]["rows"]:
        assert r["label"] in svg
    from stlc.report.html import comparison_plot_file

    assert comparison_plot_file(compared[0], fmt="svg").decode("utf-8") == svg


def test_compare_specs_on_one_model_equal_the_individual_checks(files):
    d = files
    res = stlc.compare(specs=[d / "task.stl", d / "tight.stl"], model=d / "fast.yaml", **FAST_API)
    assert isinstance(res, Comparison) and res.kind == "specs"
    assert [r.label for r in res.rows] == ["task", "tight"]
    for row, spec in zip(res.rows, ("task.stl", "tight.stl")):
        cert = stlc.check(d / spec, d / "fast.yaml", **FAST_API).to_json()
        assert (row.verdict, row.delta, row.delta_upper) == (cert["verdict"], cert["delta"], _falsified(cert))
    # the tighter task is certified for less
    assert res.rows[1].delta < res.rows[0].delta


def test_compare_api_round_trips_and_plots(compared, files):
    import matplotlib.figure

    cmp, _ = compared
    res = Comparison.from_json(cmp)
    assert res.to_json()["rows"] == cmp["rows"]
    assert Comparison.from_json(res.to_json()) == res
    fig = res.plot()
    assert isinstance(fig, matplotlib.figure.Figure)
    ax = fig.axes[0]
    data = figdata.bracket_data(cmp)
    assert list(ax.get_xlim()) == pytest.approx(data["xlim"])
    # the y tick labels are the rows, top to bottom in the table's order
    labels = {t.get_text(): t.get_position()[1] for t in ax.get_yticklabels()}
    assert labels["gain_2"] > labels["gain_5"]


@pytest.mark.slow
def test_compare_parallel_equals_serial(files, pool):
    """Rows through the process pool (recipes, not tasks, cross the process boundary)."""
    d = files
    kw = {"spec": d / "task.stl", "models": [d / "slow.yaml", d / "fast.yaml"], **FAST_API}
    serial = stlc.compare(**kw)
    parallel = stlc.compare(**kw, executor=pool)
    assert parallel == serial
    assert parallel.run["executor"]["workers"] == 2


def test_compare_bad_input_is_exit_2(files, capsys):
    d = files
    assert main(["compare", str(d / "task.stl"), "--model", str(d / "slow.yaml")]) == 2
    assert "at least two models" in capsys.readouterr().err
    assert main(["compare", str(d / "task.stl"), "--model", str(d / "slow.yaml"), "--model",
                 str(d / "nowhere.yaml")]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err
    assert main(["compare", "--spec", str(d / "task.stl"), "--spec", str(d / "tight.stl"), "--model",
                 str(d / "slow.yaml"), "--model", str(d / "fast.yaml")]) == 2
    assert "one spec" in capsys.readouterr().err
    with pytest.raises(UsageError, match="labels for"):
        stlc.compare(d / "task.stl", [d / "slow.yaml", d / "fast.yaml"], labels=["a"])


# ------------------------------------------------------------------------------------ sweep


def test_sweep_points_equal_the_individual_checks(swept, files):
    """Each point equals ``stlc check`` of a model file with the gain written as a number (not
    substituted): the sweep rebuilds the model right."""
    d = files
    assert swept["axes"] == [{"name": "k", "values": list(K_VALUES), "scale": "linear"}]
    assert [p["parameters"] for p in swept["points"]] == [{"k": k} for k in K_VALUES]
    for p, k in zip(swept["points"], K_VALUES):
        cert = _check_json(d, "task.stl", f"fixed_{k:g}.yaml", ["--trials", "0", *SWEEP_FAST], f"fixed_{k:g}.json")
        assert p["verdict"] == cert["verdict"] == "certified"
        assert p["delta"] == cert["delta"]
        assert p["delta_upper"] == _falsified(cert) is not None
        assert p["controller"]["K"] == [[k]]
        assert p["monte_carlo"] is None                       # the sweep default: no Monte Carlo


def test_sweep_best_is_the_largest_certified(swept):
    deltas = [p["delta"] for p in swept["points"]]
    k = max(range(len(deltas)), key=deltas.__getitem__)
    assert swept["best"]["index"] == k
    assert swept["best"]["parameters"] == {"k": K_VALUES[k]}
    assert swept["best"]["delta"] == deltas[k]
    assert swept["best"]["edge"] == ["k"] if k in (0, len(deltas) - 1) else swept["best"]["edge"] == []
    assert any("best at k = " in w for w in swept["best"]["why"])


@pytest.mark.slow  # the sweep of three gains twice, serially and on the pool (~1.5 s idle)
def test_sweep_parallel_equals_serial(files, pool):
    d = files
    kw = {"params": {"k": list(K_VALUES)}, **SWEEP_API}
    serial = stlc.sweep(d / "task.stl", d / "gain.yaml", **kw)
    parallel = stlc.sweep(d / "task.stl", d / "gain.yaml", executor=pool, **kw)
    assert isinstance(serial, Sweep)
    assert parallel == serial
    assert parallel.points == serial.points and parallel.best == serial.best
    assert parallel.run["executor"]["workers"] == 2


@pytest.mark.slow
def test_sweep_cli_with_two_workers_equals_serial(files, swept):
    """The command line's --workers 2 (its own process pool, started here: the slow part)."""
    d = files
    rc = main(["sweep", str(d / "task.stl"), "--model", str(d / "gain.yaml"), "--param", "k=1:6:3",
               "--workers", "2", "--json", str(d / "sweep_par.json"), "--quiet", *SWEEP_FAST])
    assert rc == 0
    par = json.loads((d / "sweep_par.json").read_text())

    def results(doc):
        return [{k: v for k, v in p.items() if k != "time_s"} for p in doc["points"]], doc["best"], doc["axes"]

    assert results(par) == results(swept)
    assert par["run"]["executor"]["workers"] == 2


def test_sweep_api_matches_the_cli_and_plots(files, swept):
    import matplotlib.figure

    d = files
    res = stlc.sweep(d / "task.stl", d / "gain.yaml", params={"k": "1:6:3"}, **SWEEP_API)
    assert [p.to_json() | {"time_s": 0} for p in res.points] == [p | {"time_s": 0} for p in swept["points"]]
    assert res.best_point.parameters == {"k": swept["best"]["parameters"]["k"]}
    assert res.grid("delta") == [p["delta"] for p in swept["points"]]
    assert Sweep.from_json(res.to_json()) == res
    fig = res.plot()
    assert isinstance(fig, matplotlib.figure.Figure)
    ax = fig.axes[0]
    data = figdata.sweep_data(res.to_json())
    assert list(ax.get_xlim()) == pytest.approx(data["xlim"])
    assert list(ax.get_ylim()) == pytest.approx(data["ylim"])
    # the certified curve is drawn through the certified points
    curve = next(ln for ln in ax.get_lines() if ln.get_label() == "certified δ (proof)")
    assert list(curve.get_ydata()) == pytest.approx([p.delta for p in res.points])


def test_sweep_a_model_that_does_not_build_at_a_point_is_a_row_with_its_error(files):
    """An LQR weight R = 0 is refused by the model loader: that point is a row with its error,
    the other points run, and the best point is among them."""
    d = files
    lqr = d / "lqr_r.yaml"
    lqr.write_text("""name: lqr_r
states:
  - {name: x, min: -1.0, max: 1.0}
inputs:
  - {name: u}
parameters: {r: 1}
dynamics:
  x: u
controller:
  type: lqr
  Q: [4]
  R: r
""")
    res = stlc.sweep(d / "task.stl", lqr, params={"r": [0.0, 1.0]}, falsify=False, cells=8, resolution=11)
    bad, good = res.points
    assert bad.error and bad.verdict is None and not bad.passed
    assert good.error is None and good.verdict == "certified"
    assert res.best["index"] == 1
    # LQR with Q = 4, R = 1 on x' = u: K = sqrt(Q/R) = 2, the gain_2 plant
    assert good.controller["K"] == [[pytest.approx(2.0)]]
    cert = stlc.check(d / "task.stl", d / "slow.yaml", trials=0, falsify=False, cells=8, resolution=11)
    assert good.delta == pytest.approx(cert.delta, rel=1e-9)


def test_sweep_bad_input_is_exit_2(files, capsys):
    d = files
    base = ["sweep", str(d / "task.stl"), "--model", str(d / "gain.yaml")]
    assert main(base) == 2
    assert "no parameter to sweep" in capsys.readouterr().err
    assert main([*base, "--param", "kk=1:2:3"]) == 2
    err = capsys.readouterr().err
    assert "'kk' is not a parameter" in err and "k" in err
    assert main([*base, "--param", "k=1:2"]) == 2
    assert "START:STOP:N" in capsys.readouterr().err
    assert main([*base, "--param", "k=0:2:3:log"]) == 2
    assert "log spacing" in capsys.readouterr().err
    assert main([*base, "--param", "k=1:2:3", "--plot", str(d / "x.gif")]) == 2
    assert "unknown format" in capsys.readouterr().err


def test_parse_range():
    assert parse_range("1:3:3") == ((1.0, 2.0, 3.0), "linear")
    vals, scale = parse_range("1:100:3:log")
    assert scale == "log" and vals == (1.0, pytest.approx(10.0), 100.0)
    with pytest.raises(UsageError, match="N = 1"):
        parse_range("1:2:1")
    with pytest.raises(UsageError, match="whole number"):
        parse_range("1:2:x")


# ------------------------------------------------------------------------------------ figure data


def test_bracket_data_rows_are_the_table_values(compared):
    cmp, checks = compared
    data = figdata.bracket_data(cmp)
    assert [r["label"] for r in data["rows"]] == [r["label"] for r in cmp["rows"]]
    assert [r["y"] for r in data["rows"]] == [1.0, 0.0]                 # the table's order, top down
    for fr, row, cert in zip(data["rows"], cmp["rows"], checks):
        assert fr["certified"] == row["delta"] == cert["delta"]
        assert fr["upper"] == row["delta_upper"] == _falsified(cert)
        assert fr["kind"] == "bracket"
    # one shared axis that covers every interval, from 0
    lo, hi = data["xlim"]
    assert lo == 0.0 and not data["log"]
    for fr in data["rows"]:
        assert lo <= fr["certified"] <= fr["upper"] <= hi
    assert all(lo <= t <= hi for t in data["ticks"])


def _row(label, delta, upper, verdict="certified", **kw):
    base = {"label": label, "verdict": verdict, "delta": delta, "unbounded": False, "delta_upper": upper,
            "falsifier": {"evaluations": 10, "stopped": "found"} if upper is not None else None, "error": None,
            "parameters": {}, "binding": None, "method": "m", "passed": verdict == "certified"}
    return base | kw


def test_bracket_data_kinds_and_a_log_axis():
    doc = {"rows": [_row("a", 0.001, 0.002), _row("b", 0.5, None, falsifier={"evaluations": 5}),
                    _row("c", None, 0.3, verdict="not_certified"), _row("d", 2.0, 1.0, verdict="unsound"),
                    _row("e", None, None, unbounded=True)]}
    data = figdata.bracket_data(doc)
    assert [r["kind"] for r in data["rows"]] == ["bracket", "open", "upper", "contradiction", "every"]
    # 0.001 … 2.0 spans more than 50×: a log axis, still covering every value
    assert data["log"]
    lo, hi = data["xlim"]
    for r in data["rows"]:
        for v in (r["certified"], r["upper"]):
            assert v is None or lo <= v <= hi
    with pytest.raises(ValueError):
        figdata.bracket_data({"rows": [_row("x", None, None, verdict="not_certified")]})


def test_sweep_data_curves_are_the_points(swept):
    data = figdata.sweep_data(swept)
    pts = swept["points"]
    assert data["x"] == list(K_VALUES)
    assert data["certified"] == [p["delta"] for p in pts]
    assert data["upper"] == [p["delta_upper"] for p in pts]
    assert data["band_lo"] == data["certified"] and data["band_hi"] == data["upper"]
    k = max(range(len(pts)), key=lambda i: pts[i]["delta"])
    assert data["best"]["x"] == K_VALUES[k] and data["best"]["y"] == pts[k]["delta"]
    assert data["best"]["y"] == max(data["certified"])
    lo, hi = data["xlim"]
    assert lo < min(K_VALUES) and hi > max(K_VALUES)
    assert data["ylim"][0] == 0.0 and data["ylim"][1] >= max(data["certified"] + data["upper"])
    assert data["failed"] == [] and data["errors"] == []


def test_sweep_data_marks_failed_and_error_points():
    axes = [{"name": "q", "values": [1.0, 2.0, 3.0, 4.0], "scale": "linear"}]
    pts = [_row("1", 0.2, 0.3, parameters={"q": 1.0}), _row("2", None, 0.1, verdict="not_certified"),
           _row("3", None, None, verdict=None, error="the model does not build"), _row("4", 0.4, None)]
    doc = {"axes": axes, "points": pts, "best": best_point(pts, axes)}
    data = figdata.sweep_data(doc)
    assert data["certified"] == [0.2, None, None, 0.4]
    assert data["band_lo"] == [0.2, None, None, None]
    assert data["failed"] == [2.0] and data["errors"] == [3.0]
    assert doc["best"]["index"] == 3 and data["best"]["x"] == 4.0 and data["best"]["y"] == 0.4


def test_sweep_map_data_is_the_grid():
    axes = [{"name": "a", "values": [1.0, 2.0], "scale": "linear"},
            {"name": "b", "values": [1.0, 10.0, 100.0], "scale": "log"}]
    vals = [0.1, 0.2, None, 0.4, 0.5, 0.3]              # the last axis varies fastest
    pts = [_row(str(i), v, None, verdict="certified" if v is not None else "not_certified",
                parameters={"a": axes[0]["values"][i // 3], "b": axes[1]["values"][i % 3]})
           for i, v in enumerate(vals)]
    doc = {"axes": axes, "points": pts, "best": best_point(pts, axes)}
    data = figdata.sweep_map_data(doc)
    for i in range(2):
        for j in range(3):
            assert data["values"][j][i] == vals[i * 3 + j]
    assert (data["vmin"], data["vmax"]) == (0.1, 0.5)
    assert all(0.1 < t < 0.5 for t in data["levels"])
    assert data["best"]["x"] == 2.0 and data["best"]["y"] == 10.0          # δ = 0.5
    assert data["y_edges"][1] == pytest.approx(math.sqrt(10.0))          # geometric midpoints on a log axis
    assert data["x_edges"] == [0.5, 1.5, 2.5]


def test_rankings_disagree_when_certificate_and_counterexample_order_differ():
    """The issue's example: K = [4, 2] certified 0.090, falsified at 0.42; K = [10, 5] certified
    0.135, falsified at 0.21 — the proof favours [10, 5], the attack [4, 2]."""
    rows = [_row("K=[4,2]", 0.090, 0.42), _row("K=[10,5]", 0.135, 0.21)]
    r = rankings(rows, [x["label"] for x in rows])
    assert r["certified"] == ["K=[10,5]", "K=[4,2]"] and r["falsified"] == ["K=[4,2]", "K=[10,5]"]
    assert r["agree"] is False and "disagree" in r["text"][-1]
    same = rankings([_row("a", 0.1, 0.2), _row("b", 0.2, 0.3)], ["a", "b"])
    assert same["agree"] is True


def test_bracket_text_keeps_both_ends_of_a_tight_bracket():
    from stlc.report.comparison import bracket_text

    doc = {"rows": [_row("tight", 0.5126, 0.5254), _row("wide", 0.8535, 0.9235)]}
    lines = bracket_text(doc)
    assert "[" in lines[0] and "]" in lines[0]
    assert lines[0].index("[") < lines[0].index("]")


def test_row_equality_ignores_time():
    a = Row.from_json(_row("a", 0.1, 0.2) | {"spec_file": "s", "model": "m", "controller": {}, "cap": None,
                                            "ratio": 0.5, "method_key": "", "reason": None, "monte_carlo": None,
                                            "meets_requirement": None, "time_s": 1.0})
    b = Row.from_json(a.to_json() | {"time_s": 2.0})
    c = Row.from_json(a.to_json() | {"delta": 0.11})
    assert a == b and a != c


def test_sweep_axis_values_and_grid():
    res = Sweep(spec_file="s", model="m", axes=(SweepAxis("a", (1.0, 2.0)), SweepAxis("b", (3.0, 4.0, 5.0))),
                points=tuple(Row.from_json(_row(str(i), float(i), None) | {"spec_file": "s", "model": "m",
                             "controller": {}, "cap": None, "ratio": None, "method_key": "", "reason": None,
                             "monte_carlo": None, "meets_requirement": None}) for i in range(6)),
                best=None, settings={})
    assert res.grid("delta") == [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]


# ------------------------------------------------------------------------------------ the pages


def test_comparison_page_shows_the_table(compared, files):
    cmp, _ = compared
    html = (files / "cmp.html").read_text(encoding="utf-8")
    assert "<svg" in html and "<script" not in html
    for r in cmp["rows"]:
        assert r["label"] in html
    from stlc.report.notation import num

    for r in cmp["rows"]:
        assert num(r["delta"]) in html and num(r["delta_upper"]) in html
    # a pure function of the document
    from stlc.report.html import comparison_html

    assert comparison_html(cmp) == html


@pytest.mark.slow  # a real browser (chromium) per page
@pytest.mark.skipif(__import__("shutil").which("chromium") is None, reason="chromium is not installed")
@pytest.mark.parametrize("page", ["cmp.html", "sweep.html"])
def test_pages_render_in_chromium_without_console_errors(compared, swept, files, tmp_path, page):
    from test_figures_browser import assert_fits, browse

    html = (files / page).read_text(encoding="utf-8")
    png, measured, console = browse(html, tmp_path, page.split(".")[0], 1000, 1400)
    assert not console, console
    assert_fits(measured, 1000)
    from PIL import Image, ImageStat

    assert ImageStat.Stat(Image.open(png).convert("L")).stddev[0] > 20, "the screenshot is blank"


@pytest.mark.slow
def test_a_two_parameter_sweep_maps_the_grid(files):
    """Gain k × actuator gain a (``x' = a u``): the heat map's cells are the points' certified δ,
    (x, y) = (k, a), and the best point is the largest."""
    import matplotlib.figure

    d = files
    model = d / "gain_a.yaml"
    model.write_text(plant("gain_ka", "k", parameters="parameters: {k: 2, a: 1}\n").replace("  x: u\n", "  x: a*u\n"))
    res = stlc.sweep(d / "task.stl", model, params={"k": [1.0, 3.0], "a": [0.5, 1.0, 2.0]}, falsify=False,
                     cells=8, resolution=11)
    assert [p.parameters for p in res.points] == [{"k": k, "a": a} for k in (1.0, 3.0) for a in (0.5, 1.0, 2.0)]
    doc = res.to_json()
    data = figdata.sweep_map_data(doc)
    for i, k in enumerate((1.0, 3.0)):
        for j, a in enumerate((0.5, 1.0, 2.0)):
            assert data["values"][j][i] == res.grid("delta")[i][j]
            assert res.grid("delta")[i][j] == next(p.delta for p in res.points if p.parameters == {"k": k, "a": a})
    best = max(res.points, key=lambda p: p.delta)
    assert (data["best"]["x"], data["best"]["y"]) == (best.parameters["k"], best.parameters["a"])
    # more loop gain a·k certifies more
    assert res.grid("delta")[1][2] > res.grid("delta")[0][0]
    assert isinstance(res.plot(), matplotlib.figure.Figure)
    from stlc.report.html import sweep_html

    assert "<svg" in sweep_html(doc)
