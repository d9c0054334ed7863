"""Certificate → JUnit XML for CI dashboards (stdlib :mod:`xml.etree` only).

One ``<testcase>`` per conjunct, one for the Monte Carlo validation and one for the
falsification, in one ``<testsuite>`` inside ``<testsuites>``.  Names are stable across runs and
unique: ``stlc.<spec-stem>.conjunct[<i>] <formula>``, ``stlc.<spec-stem>.validation`` and
``stlc.<spec-stem>.falsification`` (the class name is ``stlc.<spec-stem>``).

* A conjunct fails when it is monitor-only, an assumption is violated, it has no certified
  value, or its value is below the requirement.
* Validation fails when a trial violated the spec; it is ``<skipped>`` when it was not run.
* Falsification fails when it found a violating disturbance inside the certified bound
  (‖d‖ ≤ δᵀ: the certificate is unsound); it is ``<skipped>`` when it was not run.
* The suite never passes when the certificate does not: a certificate-level reason with no
  testcase to carry it is attached to the first conjunct (or, for ``unsound``, to the
  falsification testcase).

No timestamps or host names: the same certificate gives the same bytes.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import PurePosixPath, PureWindowsPath
from typing import Any, Iterable, Mapping

from ..io import write_atomic
from . import explain
from . import view as _v


def suite_stem(doc: Mapping, override: str | None = None) -> str:
    """The ``<spec-stem>`` of the names: ``override``, else the spec file's stem
    (``settings.spec_file``), else the first ``*.stl`` word of the command, else the model name."""
    name = override
    if not name:
        settings = doc.get("settings") if isinstance(doc.get("settings"), Mapping) else {}
        for key in ("spec_file", "spec_path"):
            if isinstance(settings.get(key), str) and settings[key]:
                name = settings[key]
                break
    if not name and isinstance(doc.get("command"), str):
        for word in doc["command"].split():
            if word.endswith(".stl"):
                name = word
                break
    if not name:
        model = doc.get("model") if isinstance(doc.get("model"), Mapping) else {}
        name = str(model.get("name") or "spec")
    stem = PureWindowsPath(PurePosixPath(name).name).name
    stem = stem[:-4] if stem.endswith(".stl") else stem
    return re.sub(r"[^A-Za-z0-9_-]+", "_", stem).strip("_") or "spec"


def _timing(doc: Mapping, *keys: str) -> float:
    t = doc.get("timings") if isinstance(doc.get("timings"), Mapping) else {}
    for k in keys:
        if _v.is_number(t.get(k)):
            return float(t[k])
    return 0.0


def _exact(x: Any) -> str:
    """A number exactly as JSON would write it (shortest round-trip repr), or ``null``."""
    return repr(float(x)) if _v.is_number(x) else "null"


def _case(cls: str, name: str, time: float) -> dict:
    return {"classname": cls, "name": name, "time": time, "failure": None, "skipped": None, "out": []}


def _conjunct_case(cls: str, i: int, c: Mapping, doc: Mapping) -> dict:
    case = _case(cls, f"{cls}.conjunct[{i}] {c.get('formula')}", 0.0)
    frag = c.get("fragment")
    certified, unbounded = c.get("certified"), bool(c.get("unbounded"))
    case["out"] = [f"fragment: {frag}", f"theorem: {c.get('theorem') or '-'}",
                   f"paper: {explain.paper_text(c, plain=True)}",
                   f"certified: {_v.conjunct_value(c, plain=True)}",
                   f"method: {explain.method_label(c)}" + (f" ({c['method']})" if c.get("method") else "")]
    for a in c.get("assumptions") or []:
        if isinstance(a, Mapping):
            case["out"].append(f"assumption {a.get('status')}: {a.get('name')}: {a.get('detail') or ''}")
    violated = sorted((a for a in c.get("assumptions") or [] if isinstance(a, Mapping) and a.get("status") == "violated"),
                      key=explain.cause_rank)  # the binding cause first, as in the terminal and the HTML
    req = doc.get("require")
    if frag == "monitor-only":
        case["failure"] = ("not_certifiable", f"monitor-only conjunct: {c.get('reason') or 'no theorem applies'}")
    elif violated:
        a = violated[0]
        more = f" (and {len(violated) - 1} more)" if len(violated) > 1 else ""
        case["failure"] = ("assumption_violated", f"assumption '{a.get('name')}' violated: {a.get('detail') or ''}{more}")
    elif not unbounded and not _v.is_number(certified):
        case["failure"] = ("not_certified", f"not certified: {explain.conjunct_reasons(c, full=True)[0]}")
    elif not unbounded and _v.is_number(req) and certified < req:
        case["failure"] = ("below_requirement", f"BELOW REQUIREMENT (certified {_v.num(certified, plain=True)} < "
                                                f"{_v.num(req, plain=True)}): the certified δ is below the "
                                                f"requirement δ ≥ {_v.num(req, plain=True)}")
    return case


def _validation_case(cls: str, doc: Mapping) -> dict:
    case = _case(cls, f"{cls}.validation", _timing(doc, "validation", "montecarlo", "monte_carlo"))
    val = doc.get("validation")
    if not isinstance(val, Mapping):
        case["skipped"] = "Monte Carlo validation was not run"
        return case
    case["out"] = [_v.validation_line(val, plain=True)]
    trials, sat = val.get("trials"), val.get("satisfied")
    if isinstance(trials, int) and isinstance(sat, int) and sat < trials:
        case["failure"] = ("violated", f"{trials - sat} of {trials} Monte Carlo trials violated the spec at "
                                       f"δ = {_v.num(val.get('delta'), plain=True)} (min robustness "
                                       f"{_v.num(val.get('min_robustness'), plain=True)})")
    return case


def _falsification_case(cls: str, doc: Mapping) -> dict:
    case = _case(cls, f"{cls}.falsification", _timing(doc, "falsification", "falsify"))
    fals = doc.get("falsification")
    if not isinstance(fals, Mapping):
        case["skipped"] = "falsification was not run"
        return case
    case["out"] = [_v.falsification_line(fals, plain=True)]
    ce = fals.get("counterexample")
    delta = doc.get("delta")
    if isinstance(ce, Mapping):
        d = ce.get("delta", fals.get("delta_upper"))
        if _v.is_number(d) and _v.is_number(delta) and d <= delta:
            case["failure"] = ("counterexample", f"a disturbance with ‖d‖ = {_v.num(d, plain=True)} ≤ certified "
                                                 f"δᵀ = {_v.num(delta, plain=True)} violates the spec "
                                                 f"(robustness {_v.num(ce.get('robustness'), plain=True)}): "
                                                 "the certificate is unsound")
    return case


def junit_tree(cert: Any, *, suite: str | None = None) -> ET.ElementTree:
    """The JUnit document as an ElementTree (every string made :func:`printable`: control
    characters are not allowed in XML 1.0)."""
    from ..errors import printable_doc

    doc = printable_doc(_v.as_document(cert))
    stem = suite_stem(doc, suite)
    cls = f"stlc.{stem}"
    cases = [_conjunct_case(cls, i, c, doc) for i, c in enumerate(doc["conjuncts"])]
    cases.append(_validation_case(cls, doc))
    cases.append(_falsification_case(cls, doc))
    verdict = doc["verdict"]
    passed = verdict == "certified" and doc.get("meets_requirement") is not False
    if not passed and not any(c["failure"] for c in cases):
        reason = doc.get("reason") or f"verdict: {verdict}"
        target = cases[-1] if verdict == "unsound" or not doc["conjuncts"] else cases[0]
        target["skipped"] = None
        target["failure"] = (verdict, str(reason))
    failures = sum(1 for c in cases if c["failure"])
    skipped = sum(1 for c in cases if c["skipped"] and not c["failure"])
    total_time = sum(float(v) for v in (doc.get("timings") or {}).values() if _v.is_number(v)) \
        if isinstance(doc.get("timings"), Mapping) else 0.0
    counts = {"tests": str(len(cases)), "failures": str(failures), "errors": "0", "skipped": str(skipped),
              "time": f"{total_time:.3f}"}
    root = ET.Element("testsuites", {"name": "stlc", **counts})
    ts = ET.SubElement(root, "testsuite", {"name": cls, **counts})
    props = ET.SubElement(ts, "properties")
    for k, val in (("verdict", verdict), ("delta", _exact(doc.get("delta"))),
                   ("paper_delta", _exact(doc.get("paper_delta"))), ("require", _exact(doc.get("require"))),
                   ("schema", str(doc.get("schema"))), ("spec", stem)):
        ET.SubElement(props, "property", {"name": k, "value": val})
    for c in cases:
        el = ET.SubElement(ts, "testcase", {"classname": c["classname"], "name": c["name"], "time": f"{c['time']:.3f}"})
        if c["failure"]:
            typ, msg = c["failure"]
            f = ET.SubElement(el, "failure", {"message": msg, "type": typ})
            f.text = msg
        elif c["skipped"]:
            ET.SubElement(el, "skipped", {"message": c["skipped"]})
        if c["out"]:
            out = ET.SubElement(el, "system-out")
            out.text = "\n".join(c["out"])
    ET.indent(root, space="  ")
    return ET.ElementTree(root)


def render_junit(cert: Any, path: str | os.PathLike | None = None, *, suite: str | None = None,
                 inputs: Iterable[str | os.PathLike] = ()) -> str:
    """The JUnit XML text; written atomically to ``path`` when given.  ``suite`` overrides
    the ``<spec-stem>`` of the test names."""
    tree = junit_tree(cert, suite=suite)
    text = '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(tree.getroot(), encoding="unicode") + "\n"
    if path is not None:
        write_atomic(path, text, inputs=inputs)
    return text


__all__ = ["render_junit", "junit_tree", "suite_stem"]
