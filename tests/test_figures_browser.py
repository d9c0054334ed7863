"""Figures and the report in a real browser (headless Chromium): no console errors, no horizontal
overflow, and no drawn content outside any figure's SVG box (a clipped label or legend), at the
report's two reference widths, 1400 and 800 px.

A copy of the page gets a small script that measures every inline SVG (``getBBox`` of its content
against its ``viewBox``) and logs the result to the console; the report itself has no scripts.
The whole-report check at 800 px is fast; the per-figure screenshots at both widths are slow."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from stlc.report import html as report_html
from stlc.report import view

from test_figures import load, new_style

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium)")

_MEASURE = """<script>
window.addEventListener('load', function () {
  var out = {scrollWidth: document.scrollingElement.scrollWidth, innerWidth: window.innerWidth, svgs: []};
  document.querySelectorAll('figure').forEach(function (f) {
    var svg = f.querySelector('svg');
    if (!svg) return;
    var vb = svg.viewBox.baseVal, b = svg.getBBox(), r = svg.getBoundingClientRect();
    out.svgs.push({id: f.id, vb: [vb.x, vb.y, vb.width, vb.height], bbox: [b.x, b.y, b.width, b.height],
                   left: r.left, right: r.right, top: r.top, bottom: r.bottom});
  });
  // content wider than its own grid cell or table cell runs into its neighbour
  out.overflows = [];
  document.querySelectorAll('.two > *, .three > *, td, th, pre, figcaption').forEach(function (el) {
    if (el.scrollWidth > el.clientWidth + 1 && getComputedStyle(el).overflowX === 'visible')
      out.overflows.push(el.tagName + '.' + el.className + ': ' + el.textContent.slice(0, 60));
  });
  console.log('STLC-CHECK ' + JSON.stringify(out));
});
</script>
"""
_CONSOLE = re.compile(r"Uncaught|:CONSOLE[:(]")
_CHECK = re.compile(r"STLC-CHECK (\{.*\})\", source")


def browse(html: str, tmp_path: Path, tag: str, width: int, height: int) -> tuple[Path, dict, list[str]]:
    """Open ``html`` (with the measuring script) at ``width`` px; returns the screenshot, the
    measurements and the page's own console messages."""
    page = tmp_path / f"{tag}.html"
    page.write_text(html.replace("</body>", _MEASURE + "</body>"), encoding="utf-8")
    png = tmp_path / f"{tag}.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
           f"--user-data-dir={tmp_path / ('ud-' + tag)}", f"--screenshot={png}", f"--window-size={width},{height}",
           "--enable-logging=stderr", "--v=0", page.resolve().as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    found = _CHECK.search(r.stderr)
    assert found, "the measuring script did not report: " + r.stderr[-2000:]
    console = [ln for ln in r.stderr.splitlines() if _CONSOLE.search(ln) and "STLC-CHECK" not in ln]
    return png, json.loads(found.group(1)), console


def assert_fits(m: dict, width: int) -> None:
    assert m["innerWidth"] == width
    assert m["scrollWidth"] <= width, f"the page overflows horizontally at {width} px: {m['scrollWidth']}"
    assert not m["overflows"], f"content overflows its box at {width} px: {m['overflows'][:5]}"
    assert m["svgs"], "no figure was measured"
    for s in m["svgs"]:
        x, y, w, h = s["vb"]
        bx, by, bw, bh = s["bbox"]
        tol = 1.0
        assert bx >= x - tol and by >= y - tol and bx + bw <= x + w + tol and by + bh <= y + h + tol, \
            f"{s['id']}: content {s['bbox']} exceeds its box {s['vb']} at {width} px"
        assert s["left"] >= 0 and s["right"] <= width + 0.5, f"{s['id']} is cut at {width} px"


def assert_not_blank(png: Path, box: dict | None = None) -> None:
    """Ink (pixels darker than 200 of 255) covers more than 1 % of the image, or of ``box``."""
    import numpy as np
    from PIL import Image

    im = Image.open(png).convert("L")
    if box is not None:
        im = im.crop((int(box["left"]), int(box["top"]), int(box["right"]), min(im.height, int(box["bottom"]))))
    ink = float((np.asarray(im) < 200).mean())
    assert ink > 0.01, f"{png.name} is blank (ink {ink:.4f})"


@pytest.mark.slow  # a real browser (chromium) measures the whole report
@pytest.mark.parametrize("width", [800, 1400])
def test_whole_report_no_console_errors_nothing_clipped(tmp_path, width):
    doc = new_style()
    doc["settings"]["spec_file"] = "/home/someone/projects/controllers/specs/segway_with_a_long_file_name.stl"
    png, m, console = browse(report_html.render_html(doc), tmp_path, f"report-{width}", width, 3000)
    assert not console, console
    assert_fits(m, width)
    ids = {s["id"] for s in m["svgs"]}
    assert {"fig-interval", "fig-histogram", "fig-trajectories", "fig-counterexample"} <= ids
    assert_not_blank(png)


_DOCS = {"new_style": new_style, "unsound": lambda: load("unsound"), "not_certified": lambda: load("not_certified"),
         "region": lambda: load("region")}
_VIEWS: dict[str, dict] = {}


def _figure(name: str, key: str) -> dict:
    """The drawn figure ``key`` of certificate ``name`` (each view drawn once per session)."""
    if name not in _VIEWS:
        _VIEWS[name] = report_html.render_view(_DOCS[name]())
    v = _VIEWS[name]
    figs = {f["key"]: f for f in v["figures"]}
    return v["verdict"]["chart"] if key == "interval" else figs[key]


@pytest.mark.slow  # a real browser (chromium)
def test_the_measurement_catches_a_clipped_label_and_an_overflow(tmp_path):
    """The detector itself works: content beyond a figure's viewBox, and a page wider than the window."""
    html = ("<!DOCTYPE html><html><body><figure id=\"probe\"><svg xmlns=\"http://www.w3.org/2000/svg\" "
            "width=\"200\" height=\"100\" viewBox=\"0 0 200 100\"><rect width=\"200\" height=\"100\" "
            "fill=\"white\"/><path d=\"M 150 50 L 230 50\" stroke=\"black\"/></svg></figure>"
            "<div class=\"two\" style=\"display: grid; grid-template-columns: 80px 80px\">"
            "<div>/a/very/long/unbroken/path/to/a/spec.stl</div><div>next</div></div>"
            "<div style=\"width: 1000px\">wide</div></body></html>")
    _, m, _ = browse(html, tmp_path, "probe", 800, 400)
    assert m["scrollWidth"] > 800
    m["scrollWidth"] = 800
    assert any("/a/very/long" in o for o in m["overflows"]), m["overflows"]
    with pytest.raises(AssertionError, match="overflows its box"):
        assert_fits(m, 800)
    m["overflows"] = []
    with pytest.raises(AssertionError, match="exceeds its box"):
        assert_fits(m, 800)


def _figure_keys():
    for name, make in _DOCS.items():
        doc = make()
        keys = [f["key"] for f in view.figure_requests(doc) if not f["why"]]
        if view.build_view(doc)["verdict"]["interval"]:
            keys.append("interval")
        for key in keys:
            yield pytest.param(name, key, id=f"{name}-{key}")


@pytest.mark.slow
@pytest.mark.parametrize("width", [1400, 800])
@pytest.mark.parametrize("name, key", list(_figure_keys()))
def test_each_figure_screenshot_at_1400_and_800_px(tmp_path, name, key, width):
    """Each figure alone, in the report's own CSS and figure grid, at both widths."""
    fig = _figure(name, key)
    assert fig["svg"], fig["why"]
    env = report_html.environment()
    css = env.get_template("report.css").render()
    html = ("<!DOCTYPE html><html><head><meta charset=\"utf-8\"/><style>" + css + "</style></head><body><main>"
            "<div class=\"figgrid\"><figure id=\"" + fig["anchor"] + "\" class=\"" + fig["css"] + "\">"
            "<div class=\"svg\">" + str(fig["svg"]) + "</div></figure></div></main></body></html>")
    png, m, console = browse(html, tmp_path, f"{fig['key']}-{width}", width, 1600)
    assert not console, console
    assert_fits(m, width)
    assert [s["id"] for s in m["svgs"]] == [fig["anchor"]]
    assert_not_blank(png, m["svgs"][0])


def test_report_views_list_the_figures_the_browser_tests_see():
    """The per-figure test covers every figure the view requests for a new-style certificate."""
    keys = {f["key"] for f in view.figure_requests(new_style()) if not f["why"]}
    assert {"histogram", "trajectories", "landscape-1", "delta0-gamma-1", "robustness-map-0",
            "counterexample"} <= keys


_ALT = """<script>
window.addEventListener('load', function () {
  var out = [];
  document.querySelectorAll('figure').forEach(function (f) {
    var d = f.querySelector('[role=img]');
    out.push({id: f.id, role: d ? d.getAttribute('role') : null, label: d ? d.getAttribute('aria-label') : null,
              svg: d ? !!d.querySelector('svg') : false});
  });
  console.log('STLC-ALT ' + JSON.stringify(out));
});
</script>
"""


@pytest.mark.slow
def test_region_and_phase_plane_figures_in_chromium_with_alt_text(tmp_path):
    """The certified-region and phase-plane figures of a real certificate, in the report's figure
    macro and CSS: both drawn, each with a text alternative the browser exposes, nothing clipped
    at 800 px, no console errors, ink on the page."""
    from test_region_figures import figure_page, region_doc

    html = figure_page(region_doc()).replace("</body>", _ALT + "</body>")
    png, m, console = browse(html, tmp_path, "region-800", 800, 2400)
    alt = [ln for ln in console if "STLC-ALT" in ln]
    assert len(alt) == 1 and not [ln for ln in console if "STLC-ALT" not in ln], console
    figs = {f["id"]: f for f in json.loads(re.search(r"STLC-ALT (\[.*\])\", source", alt[0]).group(1))}
    for fid in ("fig-region", "fig-phase-plane"):
        assert figs[fid]["role"] == "img" and figs[fid]["svg"] and len(figs[fid]["label"] or "") > 40, figs[fid]
    assert_fits(m, 800)
    assert sorted(s["id"] for s in m["svgs"]) == ["fig-phase-plane", "fig-region"]
    for s in m["svgs"]:
        assert_not_blank(png, s)
