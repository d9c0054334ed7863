"""Reports: HTML (structure, sections, figures, escaping, determinism, a real browser), PDF,
JUnit XML (strict parse, schema shape, counts, names, reasons), the terminal summary and the
`stlc report` command, all rendered from the hand-made certificates in tests/data/certificates
(regenerate them with make_certificates.py there)."""

from __future__ import annotations

import copy
import io
import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import pytest

from stlc import cli
from stlc.errors import UsageError
from stlc.report import html as report_html
from stlc.report import explain, junit, terminal, view

DATA = Path(__file__).parent / "data" / "certificates"
NAMES = ["certified", "not_certified", "unsound", "minimal"]
SECTIONS = ["verdict", "task", "conjuncts", "figures", "reproducibility"]
SVG = "{http://www.w3.org/2000/svg}"
XHTML = "{http://www.w3.org/1999/xhtml}"
XSS = "<script>alert(1)</script>"
ROOT = Path(__file__).resolve().parent.parent


def load(name: str) -> dict:
    return json.loads((DATA / f"{name}.json").read_text(encoding="utf-8"))


_HTML: dict[str, str] = {}


def rendered(name: str) -> str:
    """Each certificate is rendered once per test session (figures cost ~1 s each)."""
    if name not in _HTML:
        _HTML[name] = report_html.render_html(load(name), source_name=f"{name}.json")
    return _HTML[name]


class _Strict(HTMLParser):
    """Tag balance, and the text / start tags seen (for the escaping checks)."""

    VOID = {"meta", "link", "br", "hr", "img", "input", "col", "area", "base", "wbr", "source"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.tags.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
        else:
            self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def strict_parse(text: str) -> _Strict:
    p = _Strict()
    p.feed(text)
    p.close()
    return p


def as_xml(text: str) -> ET.Element:
    """The report is also well-formed XML (XHTML + inline SVG): the strictest parser we have."""
    return ET.fromstring(text.split("\n", 1)[1] if text.startswith("<!DOCTYPE html>") else text)


# ---------------------------------------------------------------------------------------------
# HTML


@pytest.mark.parametrize("name", NAMES)
def test_html_is_well_formed_and_has_every_section(name):
    text = rendered(name)
    assert text.startswith("<!DOCTYPE html>\n")
    p = strict_parse(text)
    assert not p.errors and not p.stack, (p.errors, p.stack)
    root = as_xml(text)
    sections = {s.get("id"): s for s in root.iter(f"{XHTML}section")}
    assert list(sections) == SECTIONS
    for i, sid in enumerate(SECTIONS, 1):
        h2 = sections[sid].find(f"{XHTML}h2")
        assert h2 is not None and h2.text.startswith(f"{i} ")
    ids = [e.get("id") for e in root.iter() if e.get("id")]
    dup = {i for i in ids if ids.count(i) > 1}
    assert not dup, f"duplicate ids (inline SVGs must not collide): {sorted(dup)[:5]}"
    # self-contained: no scripts, no external resources
    assert "script" not in p.tags
    assert not re.search(r'(src|href)="(https?:)?//', text)
    assert "<link" not in text


def _figures(text: str) -> dict[str, ET.Element]:
    return {f.get("id"): f for f in as_xml(text).iter(f"{XHTML}figure")}


def test_certified_report_has_every_figure_as_inline_svg():
    figs = _figures(rendered("certified"))
    expected = ["fig-interval", "fig-histogram", "fig-trajectories", "fig-landscape-1", "fig-delta0-gamma-1",
                "fig-robustness-map-0", "fig-counterexample"]
    # the hand-made certificate has no paving, certified region or phase-plane data: notes, not charts
    assert sorted(figs) == sorted(expected + ["fig-region", "fig-phase-plane"])
    for fid in ("fig-region", "fig-phase-plane"):
        assert not list(figs[fid].iter(f"{SVG}svg")) and "not available" in "".join(figs[fid].itertext())
    for fid in expected:
        svgs = list(figs[fid].iter(f"{SVG}svg"))
        assert len(svgs) == 1, fid
        assert len(list(svgs[0].iter(f"{SVG}path"))) > 20, f"{fid} looks empty"
    text = rendered("certified")
    assert "not available: the figure data is malformed" not in text
    for needle in ["Monte Carlo robustness", "Nominal and disturbed trajectories", "δ⁰ landscape", "δ⁰(γ)",
                   "Nominal robustness", "Falsification counterexample"]:
        assert needle in text


def _with_tube(doc: dict, tube: dict) -> dict:
    doc = copy.deepcopy(doc)
    c = doc["conjuncts"][1]
    c["method"] = "theorem 2: linearised"
    c.setdefault("details", {}).setdefault("theorem2", {}).setdefault("details", {})["linearised"] = {"tube": tube}
    return doc


def test_linearised_certificate_shows_its_tube():
    t = [0.0, 0.5, 1.0, 1.5]
    tube = {"t": t, "step": 0.5, "centre": {"x": 0.0, "v": 0.0},
            "lower": {"x": [-0.1, -0.2, -0.3, -0.35], "v": [-0.1, -0.15, -0.2, -0.22]},
            "upper": {"x": [0.1, 0.25, 0.3, 0.4], "v": [0.1, 0.15, 0.2, 0.22]},
            "domain": {"x": [-1.0, 1.0], "v": [-1.0, 1.0]}}
    text = report_html.render_html(_with_tube(load("certified"), tube), source_name="t.json")
    figs = _figures(text)
    assert "fig-tube-1" in figs
    svgs = list(figs["fig-tube-1"].iter(f"{SVG}svg"))
    assert len(svgs) == 1 and len(list(svgs[0].iter(f"{SVG}path"))) > 10
    assert "Reach tube of conjunct 1" in text
    # a certificate whose tube is malformed gets a note, not a crash
    bad = _with_tube(load("certified"), {"t": [0.0], "lower": {"x": "oops"}, "upper": {"x": "oops"}})
    text = report_html.render_html(bad, source_name="t.json")
    assert "fig-tube-1" in _figures(text) and "not available" in text


def test_report_content_of_each_section():
    text = rendered("certified")
    plain = "".join(strict_parse(text).text)
    # 1 verdict: δᵀ next to the paper value and the falsified bound
    assert "CERTIFIED" in plain and "0.00214" in plain and "0.5158" in plain and "0.01" in plain
    # 2 task: canonical spec, math notation, model, controller, sets
    assert "spec = F[0, 2] mu1 & G[0, 2] mu2" in plain
    assert "ψ = F[0, 2] μ1 ∧ G[0, 2] μ2" in plain  # sub/superscripts flattened by the text join
    assert "−13.825" in plain and "−2.203 ± 0.4225i" in plain and "7.4356" in plain
    assert "[−0.025, 0.025]" in plain and "[−1.5, 1.5]" in plain
    # 3 conjuncts: theorem, every bound variant, assumptions
    assert "Theorem 2" in plain and "Theorem 1" in plain
    for variant in ["gronwall", "lognorm", "contraction", "estimate"]:
        assert variant in plain
    assert "3.17 × 10⁻⁵²" in plain and plain.count("verified") >= 6
    # 5 reproducibility
    assert "stlc check examples/segway.stl --report segway.html --seed 7" in plain
    assert "5d1c3f0e9a7b2c4d" in plain and "def f_cl(X):" in plain
    root = as_xml(text)
    details = list(root.iter(f"{XHTML}details"))
    assert len(details) == 1 and "def f_cl" in "".join(details[0].itertext())


def test_not_certified_report_colours_violated_and_assumed():
    root = as_xml(rendered("not_certified"))
    rows = {("".join(tr.find(f"{XHTML}td").itertext())): tr.get("class")
            for tbl in root.iter(f"{XHTML}table") if tbl.get("class") == "assumptions"
            for tr in tbl.iter(f"{XHTML}tr") if tr.find(f"{XHTML}td") is not None}
    assert rows["lipschitz L_f"] == "bad"
    assert rows["Δ > 0 on the initial set"] == "warn"
    assert rows["robustness Lipschitz L_ρ"] == "ok"
    plain = "".join(strict_parse(rendered("not_certified")).text)
    assert "NOT CERTIFIED" in plain and "monitor only" in plain
    assert "not available: falsification was not run" in plain
    assert "UNSOUND" not in plain


def test_unsound_verdict_is_impossible_to_miss():
    text = rendered("unsound")
    root = as_xml(text)
    body = root.find(f"{XHTML}body")
    first = list(body)[0]
    assert first.get("class") == "unsound-banner" and first.get("role") == "alert"
    banner = "".join(first.itertext())
    assert "UNSOUND" in banner and "0.07002" in banner and "x = 0.025" in banner
    assert first.find(f".//{XHTML}a").get("href") == "#fig-counterexample"
    assert "fig-counterexample" in _figures(text)
    css = view.build_view(load("unsound"))["verdict"]["css"]
    assert css == "bad" and re.search(r"\.unsound-banner \{[^}]*background: var\(--bad\)", text)


def test_minimal_certificate_renders_notes_for_everything_missing():
    text = rendered("minimal")
    figs = _figures(text)
    for fid, fig in figs.items():
        if fid == "fig-interval":
            assert len(list(fig.iter(f"{SVG}svg"))) == 1
            continue
        assert not list(fig.iter(f"{SVG}svg")), fid
        assert "not available:" in "".join(fig.itertext()), fid
    plain = "".join(strict_parse(text).text)
    for note in ["Monte Carlo validation was not run", "falsification was not run", "no controller",
                 "no kernel", "no timings recorded", "no assumptions recorded"]:
        assert note in plain


def test_user_text_is_escaped():
    doc = load("minimal")
    doc["model"]["description"] = XSS
    doc["model"]["name"] = XSS
    doc["command"] = f"stlc check '{XSS}.stl'"
    doc["settings"] = {"spec_file": f"{XSS}.stl", XSS: XSS}
    doc["conjuncts"][0]["assumptions"] = [{"name": XSS, "status": "assumed", "detail": XSS}]
    doc["reason"] = XSS
    text = report_html.render_html(doc, source_name=f"{XSS}.json")
    p = strict_parse(text)
    assert "script" not in p.tags
    assert not p.errors
    plain = "".join(p.text)
    assert plain.count(XSS) >= 8  # shown as text, every time
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    as_xml(text)  # still well-formed


@pytest.mark.slow  # a fresh interpreter imports matplotlib and draws every figure again (~2 s idle)
def test_same_certificate_renders_byte_identical_html(tmp_path):
    """Twice, the second time in a fresh interpreter with another hash seed (no shared caches)."""
    first = rendered("certified")
    out = tmp_path / "again.html"
    code = ("import json, sys; from stlc.report.html import render_html; "
            "render_html(json.load(open(sys.argv[1], encoding='utf-8')), sys.argv[2], source_name='certified.json')")
    env = {**os.environ, "PYTHONHASHSEED": "12345", "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", code, str(DATA / "certified.json"), str(out)], capture_output=True,
                       text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == first.encode("utf-8")


def test_figures_saved_beside_the_html(tmp_path):
    written = report_html.save_figures(load("minimal"), tmp_path / "figs", formats=("svg", "png"))
    assert sorted(p.name for p in written) == ["interval.png", "interval.svg"]
    assert (tmp_path / "figs" / "interval.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert ET.parse(tmp_path / "figs" / "interval.svg").getroot().tag == f"{SVG}svg"
    with pytest.raises(UsageError, match="unknown figure format"):
        report_html.save_figures(load("minimal"), tmp_path, formats=("gif",))


def test_malformed_figure_data_becomes_a_note_not_a_crash():
    doc = load("minimal")
    doc["validation"] = {"trials": 3, "satisfied": 3, "histogram": {"edges": [0, 1], "counts": [1, 2, 3]},
                         "trajectories": [{"label": "worst", "times": [0, 1], "states": "oops"}]}
    text = report_html.render_html(doc)
    assert text.count("not available: the figure data is malformed") == 2


def test_report_modules_never_touch_pyplot_and_commands_stay_light():
    code = ("import sys, json; import stlc.commands.report; "
            "assert not {'matplotlib', 'jinja2', 'weasyprint'} & set(sys.modules), 'heavy import'; "
            "from stlc.report.html import render_html; "
            f"render_html(json.load(open({str(DATA / 'minimal.json')!r}))); "
            "assert 'matplotlib.pyplot' not in sys.modules; assert 'matplotlib' in sys.modules; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_templates_use_strict_undefined_and_autoescape():
    env = report_html.environment()
    assert env.autoescape is True
    import jinja2

    assert env.undefined is jinja2.StrictUndefined
    with pytest.raises(jinja2.UndefinedError, match="nope"):
        env.from_string("{{ v.nope }}").render(v={})
    assert set(env.loader.list_templates()) >= {"report.html.j2", "report.css", "_macros.html.j2"}


# ---------------------------------------------------------------------------------------------
# view model: formatting and certificate checks


def test_number_and_math_formatting():
    assert view.num(0.00214) == "0.00214"
    assert view.num(3.17e-52) == "3.17 × 10⁻⁵²"
    assert view.num(3.17e-52, plain=True) == "3.17e-52"
    assert view.num(-0.5) == "−0.5" and view.num(None) == "—" and view.num(7) == "7"
    assert view.seconds(0.0123) == "12 ms" and view.seconds(3.84) == "3.84 s" and view.seconds(125) == "2 min 05 s"
    assert view.math_plain("F[0, 2] mu1 & !G[0.5, 1] p | q") == "F_[0, 2] μ₁ ∧ ¬G_[0.5, 1] p ∨ q"
    assert view.math_plain("10 * (0.3 ^ 2 - theta ^ 2) - 2 * theta * dtheta >= 0") == \
        "10 · (0.3² − θ²) − 2 · θ · dθ ≥ 0"
    assert view.eigenvalues_text([[-4.89294, 0], [-2.20308, -0.422475], [-2.20308, 0.422475]]) == \
        ["−4.893", "−2.203 ± 0.4225i"]


@pytest.mark.parametrize("mutate, where", [
    (lambda d: d.update(schema="stlc.certificate/0"), "schema"),
    (lambda d: d.update(verdict="maybe"), "verdict"),
    (lambda d: d.update(delta="big"), "delta"),
    (lambda d: d.pop("spec"), "spec"),
    (lambda d: d.update(conjuncts={}), "conjuncts"),
    (lambda d: d["conjuncts"][0].pop("formula"), "conjuncts[0].formula"),
    (lambda d: d["conjuncts"][0].update(assumptions=[{"name": "a", "status": "perhaps"}]),
     "conjuncts[0].assumptions[0].status"),
])
def test_bad_certificates_name_the_key(mutate, where):
    doc = load("minimal")
    mutate(doc)
    with pytest.raises(UsageError) as err:
        view.check_certificate(doc, source="x.json")
    assert err.value.where == f"x.json: {where}"
    assert err.value.exit_code == 2


# ---------------------------------------------------------------------------------------------
# JUnit


def _check_junit_shape(text: str) -> ET.Element:
    """The common JUnit schema shape: testsuites > testsuite > testcase > failure|skipped|system-out,
    with the required attributes and consistent counts."""
    root = ET.fromstring(text.encode("utf-8"))
    assert root.tag == "testsuites"
    suites = list(root)
    assert [s.tag for s in suites] == ["testsuite"]
    (suite,) = suites
    for el in (root, suite):
        for attr in ("name", "tests", "failures", "errors", "skipped", "time"):
            assert el.get(attr) is not None, (el.tag, attr)
        float(el.get("time"))
    cases = suite.findall("testcase")
    assert [c.tag for c in suite if c.tag != "properties"] == ["testcase"] * len(cases)
    for c in cases:
        assert c.get("name") and c.get("classname")
        float(c.get("time"))
        kids = [k.tag for k in c]
        assert set(kids) <= {"failure", "skipped", "system-out", "error"}
        assert kids.count("failure") + kids.count("skipped") <= 1
        for f in c.findall("failure"):
            assert f.get("message") and f.get("type") and f.text == f.get("message")
    n_fail = sum(1 for c in cases if c.find("failure") is not None)
    n_skip = sum(1 for c in cases if c.find("skipped") is not None)
    for el in (root, suite):
        assert (int(el.get("tests")), int(el.get("failures")), int(el.get("errors")), int(el.get("skipped"))) == \
            (len(cases), n_fail, 0, n_skip)
    names = [c.get("name") for c in cases]
    assert len(set(names)) == len(names)
    return suite


def _outcomes(suite: ET.Element) -> dict[str, str]:
    out = {}
    for c in suite.findall("testcase"):
        f = c.find("failure")
        out[c.get("name")] = f.get("type") if f is not None else ("skipped" if c.find("skipped") is not None else "pass")
    return out


def test_junit_certified():
    suite = _check_junit_shape(junit.render_junit(load("certified")))
    assert _outcomes(suite) == {"stlc.segway.conjunct[0] F[0, 2] mu1": "pass",
                                "stlc.segway.conjunct[1] G[0, 2] mu2": "pass",
                                "stlc.segway.validation": "pass", "stlc.segway.falsification": "pass"}
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props["verdict"] == "certified" and props["delta"] == "0.00214"


def test_junit_not_certified_carries_the_reasons():
    suite = _check_junit_shape(junit.render_junit(load("not_certified")))
    assert _outcomes(suite) == {"stlc.segway_paper.conjunct[0] F[0, 2] mu1": "assumption_violated",
                                "stlc.segway_paper.conjunct[1] G[0, 2] mu2": "pass",
                                "stlc.segway_paper.conjunct[2] F[0, 5] G[0, 1] mu1": "not_certifiable",
                                "stlc.segway_paper.validation": "pass",
                                "stlc.segway_paper.falsification": "skipped"}
    msgs = [f.get("message") for f in suite.iter("failure")]
    assert any("lipschitz L_f" in m and "58.93" in m for m in msgs)
    assert any("nested temporal operator" in m for m in msgs)


def test_junit_unsound_fails_validation_and_falsification():
    suite = _check_junit_shape(junit.render_junit(load("unsound")))
    out = _outcomes(suite)
    assert out["stlc.segway_tight.validation"] == "violated"
    assert out["stlc.segway_tight.falsification"] == "counterexample"
    msg = suite.find("testcase[@name='stlc.segway_tight.falsification']/failure").get("message")
    assert "0.07002" in msg and "0.09" in msg and "unsound" in msg


def test_junit_minimal_and_unattributed_failures():
    suite = _check_junit_shape(junit.render_junit(load("minimal")))
    assert _outcomes(suite) == {"stlc.single_integrator.conjunct[0] G[0, 1] safe": "pass",
                                "stlc.single_integrator.validation": "skipped",
                                "stlc.single_integrator.falsification": "skipped"}
    doc = load("minimal")
    doc.update(verdict="not_certified", reason="the certified set C_ψ is empty")
    out = _outcomes(_check_junit_shape(junit.render_junit(doc)))
    assert out["stlc.single_integrator.conjunct[0] G[0, 1] safe"] == "not_certified"
    doc.update(verdict="unsound", reason="a bug")
    suite = _check_junit_shape(junit.render_junit(doc))
    assert _outcomes(suite)["stlc.single_integrator.falsification"] == "unsound"
    # the bar
    doc = load("certified")
    doc.update(require=0.01, meets_requirement=False, verdict="not_certified")
    out = _outcomes(_check_junit_shape(junit.render_junit(doc)))
    assert out["stlc.segway.conjunct[0] F[0, 2] mu1"] == "below_requirement"
    assert out["stlc.segway.conjunct[1] G[0, 2] mu2"] == "pass"


def test_junit_names_are_stable(tmp_path):
    a = junit.render_junit(load("unsound"), tmp_path / "a.xml")
    assert a == junit.render_junit(copy.deepcopy(load("unsound")))
    assert (tmp_path / "a.xml").read_text(encoding="utf-8") == a
    doc = load("certified")
    del doc["settings"]["spec_file"]
    assert junit.suite_stem(doc) == "segway"  # from the command line's .stl
    doc["command"] = None
    assert junit.suite_stem(doc) == "segway"  # the model name
    assert junit.suite_stem(doc, "my suite/x") == "x"
    assert junit.suite_stem({"settings": {"spec_file": "C:\\specs\\pend ulum.stl"}}) == "pend_ulum"


# ---------------------------------------------------------------------------------------------
# terminal summary


def test_terminal_summary():
    text = terminal.format_summary(load("not_certified"))
    lines = text.splitlines()
    assert lines[0].startswith("stlc: NOT CERTIFIED") and "require δ ≥ 0.005: NOT met" in lines[0]
    header = next(ln for ln in lines if "binding assumption" in ln)
    assert all(w in header for w in ("conjunct", "fragment", "paper", "certified"))
    row0 = next(ln for ln in lines if ln.strip().startswith("0  F[0, 2] mu1"))
    assert "delta1" in row0 and "0.01" in row0 and "not certified" in row0 and "lipschitz L_f (violated)" in row0
    assert any(ln.startswith("validation:") and "200/200" in ln for ln in lines)
    assert "falsification: not run" in lines
    assert any(ln.startswith("time:") and "bounds 3.84 s" in ln and "total 19.4 s" in ln for ln in lines)
    assert "\033[" not in text
    cert = terminal.format_summary(load("certified"))
    assert cert.startswith("stlc: CERTIFIED  δᵀ = 0.00214  (paper 0.01)")
    assert "falsification: a violating disturbance exists at ‖d‖ = 0.5158" in cert
    assert "falsified ≤" not in cert and "smallest violating" not in cert
    buf = io.StringIO()  # not a TTY: no colour
    terminal.print_summary(load("unsound"), buf)
    assert buf.getvalue().startswith("stlc: UNSOUND") and "\033[" not in buf.getvalue()
    assert "\033[1;31mUNSOUND" in terminal.format_summary(load("unsound"), color=True)


# ---------------------------------------------------------------------------------------------
# the verdict: method, paper values, the certified set, the falsifier, reasons, limits


def segway_like() -> dict:
    """The certified test certificate shaped like the Segway run of `stlc check examples/segway.stl`:
    F by a time-resolved contraction tube (unbounded), G by the linearised tube after a negative δ⁰."""
    doc = load("certified")
    f, g = doc["conjuncts"]
    f.update(method="contraction_tr", theorem="Theorem 2 (delta1)", paper=2.7635614155547164e-35, L_f=38.6357,
             b=2.0, certified=None, unbounded=True)
    g.update(method="theorem 2: linearised", theorem="Theorem 2 (linearised tube, sound)", paper=-0.7544,
             certified=0.2057)
    for c in (f, g):
        c["assumptions"] = [{"name": "initial set covered", "status": "verified", "detail": "the tube starts from X₀"},
                            {"name": "Delta >= 0", "status": "verified", "detail": "nominal robustness 0.89"}]
    g["details"]["theorem2"] = {"details": {"dt": 0.01, "cells": 4096, "cells_per_dim": 8, "linearised": {
        "equilibrium": {"x": 0.0, "v": 0.0, "theta": 0.0, "dtheta": 0.0}, "delta": 0.2057, "fails_at": 0.20574,
        "fails_because": "pessimistic robustness -0.0001523 < 0",
        "tube_max_half_width": {"x": 0.7706, "v": 0.51, "theta": 0.248, "dtheta": 0.574}}}}
    g["details"]["resolution"] = 23
    doc.update(delta=0.2057, paper_delta=-0.7544, require=None, meets_requirement=None)
    doc["certified_set"]["description"] = "X₀ (the initial set)"
    doc["settings"].update(resolution=None, cells=None, dt_certification=None)
    doc["falsification"].update(delta_upper=0.3632)
    doc["falsification"]["counterexample"]["delta"] = 0.3632
    return doc


def paper_like() -> dict:
    """Not certified the way `stlc check examples/segway_paper.stl` is: a false `assume lipschitz 1`."""
    doc = load("not_certified")
    doc["conjuncts"] = doc["conjuncts"][:2]
    f, g = doc["conjuncts"]
    f.update(certified=None, unbounded=False, method=None,
             reason="not certified: paper: Δ_certified = -1.85 (must be >= 0); linearised: the tube leaves the "
                    "domain X at t = 0")
    f["assumptions"] = [
        {"name": "invariance", "status": "violated", "detail": "no region keeps the disturbed tube"},
        {"name": "lipschitz", "status": "violated", "detail": "`assume lipschitz 1` is false: ‖Df_cl(x)‖₂ = 38.64 "
         "at (x=-1, v=-1, theta=0.4, dtheta=-1.5), so no Lipschitz constant below 38.64 exists on X (the paper's "
         "value below takes the assumption at face value)"},
        {"name": "Delta >= 0", "status": "violated", "detail": "nominal robustness over X₀: estimate -1.539"}]
    g.update(certified=None, unbounded=False, reason="not certified: no invariance region could be verified")
    g["assumptions"] = [{"name": "delta0 >= 0", "status": "violated",
                         "detail": "the paper's δ⁰ is negative (-0.7544) on C_ω over the domain"}]
    doc.update(verdict="not_certified", delta=None, require=None, meets_requirement=None,
               reason="conjunct 0 `F[0, 2] mu1`: not certified; conjunct 1 `G[0, 2] mu2`: not certified")
    doc["falsification"] = {"delta_upper": 0.0, "cap": 498.2, "evaluations": 83, "budget_s": 10.0,
                            "counterexample": {"x0": {"x": -1.0, "v": -1.0, "theta": -0.4, "dtheta": -1.5},
                                               "delta": 0.0, "robustness": -5.86, "method": "nominal"}}
    return doc


def test_method_column_names_the_theorem_or_tube():
    text = terminal.format_summary(segway_like())
    header = next(ln for ln in text.splitlines() if "binding assumption" in ln)
    assert "method" in header.split()
    row1 = next(ln for ln in text.splitlines() if ln.strip().startswith("1  G[0, 2] mu2"))
    assert "linearised tube (Thm 2)" in row1 and "0.2057" in row1
    row0 = next(ln for ln in text.splitlines() if ln.strip().startswith("0  F[0, 2] mu1"))
    assert "contraction tube, time-resolved (Thm 2)" in row0 and "unbounded (every δ)" in row0
    c = {"fragment": "delta0", "theorem": "Theorem 1 (delta0)", "method": "lyapunov", "certified": 0.1}
    assert explain.method_label(c) == "CBF on C_ω ∩ a Lyapunov ellipsoid (Thm 1)"
    c["evidence"] = {"kind": "faces"}     # a typed evidence wins over the method string
    assert explain.method_label(c) == "CBF with the domain's faces as barriers (Thm 1)"
    assert explain.method_label({"fragment": "delta1", "method": None, "certified": None}) == "none verified"
    html = "".join(strict_parse(report_html.render_html(segway_like())).text)
    assert "linearised tube (Thm 2) (theorem 2: linearised)" in html


def test_tiny_paper_values_are_explained():
    text = terminal.format_summary(segway_like())
    row0 = next(ln for ln in text.splitlines() if ln.strip().startswith("0  F[0, 2] mu1"))
    assert "2.764e-35 ≈ 0 (e^{L_f b} = e^{77})" in row0
    assert explain.paper_text({"paper": 0.0135, "L_f": 1.0, "b": 2.0}, plain=True) == "0.0135"


def test_certified_set_is_printed_with_its_relation_to_x0():
    text = terminal.format_summary(segway_like())
    line = next(ln for ln in text.splitlines() if "certified set:" in ln)
    assert line.strip() == ("certified set: all of X₀ = {x ∈ [-0.025, 0.025], v ∈ [-0.025, 0.025], "
                            "θ ∈ [-0.025, 0.025], dθ ∈ [-0.025, 0.025]}")
    assert "certified set: none" in terminal.format_summary(paper_like())
    doc = segway_like()
    doc["conjuncts"][1]["assumptions"][0].update(status="violated", detail="X₀ leaves C_ω")
    assert explain.certified_set_relation(doc).startswith("part of X₀ only")
    plain = "".join(strict_parse(report_html.render_html(segway_like())).text)
    assert "certified set: all of X₀ = {x ∈ [−0.025, 0.025]" in plain


def test_falsifier_result_is_stated_as_a_fact():
    text = terminal.format_summary(segway_like())
    assert "falsification: a violating disturbance exists at ‖d‖ = 0.3632" in text
    text = terminal.format_summary(paper_like())
    assert ("falsification: the task fails with no disturbance, from x₀ = (x = -1, v = -1, θ = -0.4, dθ = -1.5)"
            in text)
    assert explain.falsification_statement({"cap": 498.2}, plain=True) == \
        "no violating disturbance found with ‖d‖ ≤ 498.2"


def test_not_certified_reasons_are_structured_binding_cause_first():
    doc = paper_like()
    text = terminal.format_summary(doc)
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip().startswith("why not certified"))
    assert "--verbose for all" in lines[k]
    assert lines[k + 1].strip() == ("conjunct 0 `F[0, 2] mu1`: your `assume lipschitz 1` is false: ‖Df_cl(x)‖₂ = "
                                    "38.64 at (x=-1, v=-1, theta=0.4, dtheta=-1.5)")
    assert lines[k + 2].strip().startswith("conjunct 1 `G[0, 2] mu2`: the paper's δ⁰ is negative")
    assert "no region keeps the disturbed tube" not in text          # only in --verbose
    assert "conjunct 0: blocked by a false `assume lipschitz 1` line; try: remove or correct it" in text
    row0 = next(ln for ln in lines if ln.strip().startswith("0  F[0, 2] mu1"))
    assert "lipschitz (violated)" in row0                            # the same binding cause as the reasons
    verbose = terminal.format_summary(doc, verbose=True)
    assert "--verbose" not in verbose
    for needle in ("no region keeps the disturbed tube", "the task fails without disturbance: nominal robustness",
                   "method linearised: the tube leaves the domain X at t = 0", "so no Lipschitz constant below"):
        assert needle in verbose, needle
    assert "so no Lipschitz constant below" not in text
    # the HTML carries the full list, binding cause first
    root = as_xml(report_html.render_html(doc))
    items = [li for ol in root.iter(f"{XHTML}ol") for li in ol if li.tag == f"{XHTML}li"]
    first = "".join(items[0].itertext())
    assert first.startswith("conjunct 0 F[0, 2] mu1: your `assume lipschitz 1` is false")
    assert "no region keeps the disturbed tube" in first and "method linearised" in first


def test_what_limits_delta_and_what_to_try():
    text = terminal.format_summary(segway_like())
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("δᵀ from conjunct 1"))
    assert "limited by the task's margin" in line and "widest state is x (half-width 0.771 of the domain's 1)" in line
    assert "try: a smaller X₀" in line
    doc = segway_like()
    lin = doc["conjuncts"][1]["details"]["theorem2"]["details"]["linearised"]
    lin["fails_because"] = "the tube leaves the domain X at t = 2"
    lim = explain.limits(doc)[1]
    assert lim["binds"] and lim["limit"].startswith("the domain X: at δ = 0.2057 the linearised tube leaves it at t = 2")
    assert lim["try"].startswith("a larger domain for x")
    # a tube method whose RK4 defect is a large part of δ: a smaller dt
    single = {"verdict": "certified", "certified_set": {}, "conjuncts": [{
        "formula": "F[0, 2] reach", "fragment": "delta1", "theorem": "Theorem 2 (delta1)", "method": "lognorm_tr",
        "certified": 0.0318, "b": 2.0, "details": {"dt": 0.01, "defect_max": 0.014,
                                                   "rates": {"X": {"mu2": {"bound": 0.0}}}}}]}
    lim = explain.limits(single)[0]
    assert "RK4 integration defect (≤ 0.014 per step, 44 % of δ)" in lim["limit"]
    assert lim["try"] == "a smaller --dt (now 0.01)"
    plain = "".join(strict_parse(report_html.render_html(segway_like())).text)
    assert "what limits δ, and what to try" in plain.lower() and "limited by the task's margin" in plain


def test_below_requirement_is_not_called_certified(tmp_path, capsys):
    doc = segway_like()
    doc.update(require=0.5, meets_requirement=False, reason="certified δ = 0.2057 is below the requirement 0.5")
    text = terminal.format_summary(doc)
    assert text.startswith("stlc: BELOW REQUIREMENT (certified 0.2057 < 0.5)") and "require δ ≥ 0.5: NOT met" in text
    assert "CERTIFIED" not in text.splitlines()[0].replace("BELOW REQUIREMENT", "")
    v = view.build_view(doc)["verdict"]
    assert v["label"] == "BELOW REQUIREMENT (certified 0.2057 < 0.5)" and v["css"] == "warn"
    msgs = [f.get("message") for f in ET.fromstring(junit.render_junit(doc).encode()).iter("failure")]
    assert msgs and msgs[0].startswith("BELOW REQUIREMENT (certified 0.2057 < 0.5)")


def test_reproducibility_shows_effective_settings():
    rows = {r["name"]: r["value"] for r in view.build_view(segway_like())["repro"]["settings"]}
    assert rows["resolution"] == "23 (automatic)"
    assert rows["cells"] == "4096, 8 per dimension (automatic)"
    assert rows["dt_certification"] == "0.01 (automatic)"
    doc = load("minimal")
    doc["settings"] = {"resolution": None}
    assert {r["name"]: r["value"] for r in view.build_view(doc)["repro"]["settings"]}["resolution"] == \
        "automatic (not recorded)"


def test_monte_carlo_per_conjunct_and_out_of_domain_count():
    from test_figures import new_style

    doc = new_style()
    doc["validation"].update(trials=1000, satisfied=996)
    text = terminal.format_summary(doc)
    assert "2 left the domain X (not counted satisfied)" in text and "0 in-domain violations" in text
    assert "F[0, 2] mu1: 998/1000 satisfied, min ρ = 0.02" in text
    html = report_html.render_html(doc)
    plain = "".join(strict_parse(html).text)
    assert "2 trials left the domain X" in plain
    assert "violations inside the domain (these contradict a certificate)" in plain
    figs = _figures(html)
    assert len([g for g in figs["fig-histogram"].iter(f"{SVG}g") if (g.get("id") or "").endswith("axes_2")]) == 1
    # an old certificate: no per-conjunct lines, a note in the HTML; `left_domain` is the fraction of trials
    old = "".join(strict_parse(rendered("certified")).text)
    assert "records no per-conjunct results" in old
    assert view.left_domain_count({"left_domain": 0.012, "trials": 1000}) == 12
    assert view.left_domain_count({"left_domain": 0.0, "trials": 1000}) == 0
    assert view.left_domain_count({"left_domain_count": 3, "left_domain": 0.003, "trials": 1000}) == 3


def test_verbose_flag_on_the_commands(tmp_path, capsys):
    src = tmp_path / "cert.json"
    src.write_text(json.dumps(paper_like()), encoding="utf-8")
    assert cli.main(["report", str(src)]) == 0
    short = capsys.readouterr().out
    assert cli.main(["report", str(src), "--verbose"]) == 0
    full = capsys.readouterr().out
    assert "no region keeps the disturbed tube" in full and "no region keeps the disturbed tube" not in short
    from stlc.commands import certify, check

    for mod in (check, certify):
        import argparse

        p = argparse.ArgumentParser()
        mod.add_arguments(p)
        assert p.parse_args(["x.stl", "--verbose"]).verbose is True


def test_a_certificate_object_renders_like_its_json():
    from stlc.results import SCHEMA, Certificate

    doc = load("not_certified")
    obj = Certificate.from_json(doc)        # a /1 document read into the current schema
    doc = {**doc, "schema": SCHEMA}
    assert terminal.format_summary(obj) == terminal.format_summary(doc)
    assert junit.render_junit(obj) == junit.render_junit(doc)


# ---------------------------------------------------------------------------------------------
# the command


def test_stlc_report_command(tmp_path, capsys):
    src = tmp_path / "a<b>&c.json"
    shutil.copy(DATA / "minimal.json", src)
    out, xml, figs = tmp_path / "r.html", tmp_path / "r.xml", tmp_path / "figs"
    rc = cli.main(["report", str(src), "--report", str(out), "--junit", str(xml), "--figures", str(figs)])
    assert rc == 0, capsys.readouterr().err
    assert capsys.readouterr().out.startswith("stlc: CERTIFIED")
    html = out.read_text(encoding="utf-8")
    assert "a&lt;b&gt;&amp;c.json" in html and "<b>" not in html
    _check_junit_shape(xml.read_text(encoding="utf-8"))
    assert (figs / "interval.svg").is_file()
    # re-rendering the same JSON gives the same file
    rc = cli.main(["report", str(src), "--report", str(tmp_path / "r2.html"), "--quiet"])
    assert rc == 0 and capsys.readouterr().out == ""
    assert (tmp_path / "r2.html").read_text(encoding="utf-8") == html


@pytest.mark.parametrize("content, needle", [
    ("{", "is not valid JSON"),
    ('{"schema": "something/else"}', "not a stlc certificate"),
    ("[1, 2]", "expected a JSON object"),
    (None, "does not exist"),
])
def test_stlc_report_bad_input_is_exit_2_naming_the_file(tmp_path, capsys, content, needle):
    src = tmp_path / "cert.json"
    if content is not None:
        src.write_text(content, encoding="utf-8")
    rc = cli.main(["report", str(src), "--report", str(tmp_path / "x.html")])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and str(src) in err
    assert "Traceback" not in err and not (tmp_path / "x.html").exists()


def test_stlc_report_refuses_to_overwrite_its_input(tmp_path, capsys):
    src = tmp_path / "cert.json"
    shutil.copy(DATA / "minimal.json", src)
    assert cli.main(["report", str(src), "--junit", str(src)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert json.loads(src.read_text())["schema"] == "stlc.certificate/1"


# ---------------------------------------------------------------------------------------------
# PDF


def test_pdf_without_weasyprint_is_exit_2_with_the_install_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "weasyprint", None)  # import weasyprint -> ImportError
    src = tmp_path / "cert.json"
    shutil.copy(DATA / "minimal.json", src)
    rc = cli.main(["report", str(src), "--pdf", str(tmp_path / "x.pdf"), "--report", str(tmp_path / "x.html")])
    err = capsys.readouterr().err
    assert rc == 2 and 'pip install "stlc[pdf]"' in err
    assert not (tmp_path / "x.html").exists()  # nothing written before the failure


@pytest.mark.slow  # WeasyPrint renders the whole PDF, poppler reads it back (~3 s idle)
def test_pdf_has_pages_and_shows_the_verdict(tmp_path):
    try:
        import weasyprint  # noqa: F401
    except (ImportError, OSError) as exc:
        pytest.skip(f"WeasyPrint cannot be imported ({exc}); install it with: pip install \"stlc[pdf]\"")
    if not (shutil.which("pdftotext") and shutil.which("pdfinfo")):
        pytest.skip("pdftotext/pdfinfo missing (Debian: apt-get install poppler-utils)")
    from stlc.report.pdf import render_pdf

    out = tmp_path / "r.pdf"
    data = render_pdf(load("not_certified"), out, source_name="not_certified.json")
    assert data[:5] == b"%PDF-" and out.read_bytes() == data
    info = subprocess.run(["pdfinfo", str(out)], capture_output=True, text=True, check=True).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))
    assert pages >= 1
    text = subprocess.run(["pdftotext", "-layout", str(out), "-"], capture_output=True, text=True, check=True).stdout
    assert "NOT CERTIFIED" in text and "1 Verdict" in text and "5 Reproducibility" in text
    # the kernel source is left out of the PDF, its hash is kept
    doc = load("not_certified")
    assert "def f_cl(X):" in doc["kernel"]["source"] and "def f_cl(X):" not in text
    assert doc["kernel"]["sha256"] in text.replace("\n", "") and "left out of the PDF" in text
    # no near-blank page: on every page but the last, ink reaches at least half-way down
    import numpy as np
    from PIL import Image

    subprocess.run(["pdftoppm", "-r", "30", "-gray", "-png", str(out), str(tmp_path / "p")], check=True)
    fills = []
    for png in sorted(tmp_path.glob("p-*.png")):
        ink = np.where(np.asarray(Image.open(png).convert("L")).min(axis=1) < 200)[0]
        fills.append((ink.max() + 1) / Image.open(png).height if ink.size else 0.0)
    assert len(fills) == pages and all(f >= 0.5 for f in fills[:-1]), fills


# ---------------------------------------------------------------------------------------------
# a real browser

_CONSOLE = re.compile(r"Uncaught|:CONSOLE[:(]")


def _chromium_screenshot(html_path: Path, tmp_path: Path, tag: str) -> tuple[Path, str]:
    png = tmp_path / f"{tag}.png"
    cmd = [shutil.which("chromium"), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / ('ud-' + tag)}",
           f"--screenshot={png}", "--window-size=1200,2000", "--enable-logging=stderr", "--v=0",
           html_path.resolve().as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return png, r.stderr


@pytest.mark.slow
def test_chromium_renders_the_report_without_console_errors(tmp_path):
    if not shutil.which("chromium"):
        pytest.skip("chromium is not installed (Debian: apt-get install chromium)")
    from PIL import Image, ImageStat

    page = tmp_path / "unsound.html"
    page.write_text(rendered("unsound"), encoding="utf-8")
    png, log = _chromium_screenshot(page, tmp_path, "report")
    bad = [ln for ln in log.splitlines() if _CONSOLE.search(ln)]
    assert not bad, bad
    im = Image.open(png).convert("RGB")
    assert im.size == (1200, 2000)
    stat = ImageStat.Stat(im.convert("L"))
    assert stat.stddev[0] > 20, "the screenshot is blank"
    # the red banner is at the top: mostly red pixels in the first rows
    r, g, b = im.getpixel((600, 10))
    assert r > 150 and g < 80 and b < 80, (r, g, b)
    # the detector itself works: a page with a script error is caught
    probe = tmp_path / "probe.html"
    probe.write_text("<!DOCTYPE html><html><body><script>undefinedFunction();</script>x</body></html>")
    _, log = _chromium_screenshot(probe, tmp_path, "probe")
    assert any(_CONSOLE.search(ln) for ln in log.splitlines())
