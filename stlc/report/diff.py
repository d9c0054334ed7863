"""Two certificates of one task compared: the regression gate of ``stlc diff OLD.json NEW.json``
(stdlib only, a pure function of the two documents).

The gate fails when

* the certified δ dropped by more than the allowed fraction: with δ_old > 0,
  ``drop = (δ_old − δ_new) / δ_old > max_drop`` (a certificate that is no longer certified has
  δ_new = 0, a drop of 100 %; "every δ" to a number is a drop of 100 % too), or
* the verdict got worse: ``certified`` > ``not_certified`` > ``unsound``, and a certified
  result that stops meeting its bar (``meets_requirement`` true → false) is worse as well.

Besides the gate it lists what changed per conjunct (matched by their canonical formula): the
certified value, the method whose value was kept, and every assumption whose status changed
(or that appears in one certificate only); and the falsifier's δ_upper and whether the spec or
the model changed.  ``/1`` and ``/2`` certificates compare alike (``method`` is in both).
Certificates of different tasks are refused (exit 2): a δ of another task is no regression.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any, Mapping

from ..errors import UsageError
from . import explain
from .junit import suite_stem
from .notation import is_number, num

DIFF_SCHEMA = "stlc.diff/1"
VERDICT_RANK = {"unsound": 0, "not_certified": 1, "certified": 2}


def _map(x: Any) -> Mapping:
    return x if isinstance(x, Mapping) else {}


def certified_delta(doc: Mapping) -> float:
    """The δ a certificate certifies: +∞ for every δ, 0 when it certifies nothing (not
    certified, or unsound: a contradicted certificate certifies nothing)."""
    if doc.get("verdict") != "certified":
        return 0.0
    if doc.get("unbounded"):
        return math.inf
    return float(doc["delta"]) if is_number(doc.get("delta")) else 0.0


def relative_drop(old: float, new: float) -> float:
    """``(old − new) / old`` (negative when δ grew); 0 when nothing was certified before;
    1 when "every δ" became a number."""
    if old == new:
        return 0.0
    if old == math.inf:
        return 1.0
    if old <= 0:
        return 0.0 if new >= old else 1.0
    if new == math.inf:
        return -math.inf
    return (old - new) / old


def _value_text(v: float) -> str:
    return "every δ" if v == math.inf else "nothing" if v == 0 else num(v)


def _pct(drop: float) -> str:
    """A relative drop as a change of δ: a drop of 0.1 is ``−10 %``, a rise ``+…``."""
    if not drop:
        return "0 %"
    return f"{'−' if drop > 0 else '+'}{abs(100 * drop):.3g} %"


def _conjunct_value(c: Mapping) -> float | None:
    if c.get("unbounded"):
        return math.inf
    return float(c["certified"]) if is_number(c.get("certified")) else None


def _keyed(items: list, key) -> dict:
    """``{(key, k-th occurrence): item}``: duplicates are matched in order."""
    out: dict = {}
    seen: dict = {}
    for it in items:
        k = key(it)
        seen[k] = seen.get(k, 0) + 1
        out[(k, seen[k])] = it
    return out


def _assumption_changes(old: Mapping, new: Mapping) -> list[dict]:
    a = _keyed([x for x in old.get("assumptions") or [] if isinstance(x, Mapping)], lambda x: str(x.get("name")))
    b = _keyed([x for x in new.get("assumptions") or [] if isinstance(x, Mapping)], lambda x: str(x.get("name")))
    out = []
    for k in list(a) + [k for k in b if k not in a]:
        sa, sb = _map(a.get(k)).get("status"), _map(b.get(k)).get("status")
        if sa != sb:
            out.append({"name": k[0], "old": sa, "new": sb,
                        "detail": str(_map(b.get(k) or a.get(k)).get("detail") or "")})
    return out


def _side(c: Mapping) -> dict:
    v = _conjunct_value(c)
    return {"certified": None if v is None or v == math.inf else v, "unbounded": v == math.inf,
            "method": str(c.get("method") or ""), "method_label": explain.method_label(c)}


def _conjuncts(old: Mapping, new: Mapping) -> list[dict]:
    a = _keyed([c for c in old.get("conjuncts") or [] if isinstance(c, Mapping)], lambda c: str(c.get("formula")))
    b = _keyed([c for c in new.get("conjuncts") or [] if isinstance(c, Mapping)], lambda c: str(c.get("formula")))
    out = []
    for k in list(a) + [k for k in b if k not in a]:
        ca, cb = a.get(k), b.get(k)
        entry: dict[str, Any] = {"formula": k[0], "status": "both" if ca and cb else "removed" if ca else "added",
                                 "old": _side(ca) if ca else None, "new": _side(cb) if cb else None}
        if ca and cb:
            va, vb = _conjunct_value(ca), _conjunct_value(cb)
            entry["drop"] = relative_drop(va if va is not None else 0.0, vb if vb is not None else 0.0)
            entry["method_changed"] = entry["old"]["method"] != entry["new"]["method"]
            entry["assumptions"] = _assumption_changes(ca, cb)
        else:
            entry["drop"], entry["method_changed"], entry["assumptions"] = None, False, []
        out.append(entry)
    return out


def _summary(doc: Mapping, name: str) -> dict:
    fals = _map(doc.get("falsification"))
    return {"file": name, "verdict": doc.get("verdict"), "delta": doc.get("delta"),
            "unbounded": bool(doc.get("unbounded")), "meets_requirement": doc.get("meets_requirement"),
            "require": doc.get("require"), "label": explain.verdict_label(doc, plain=True),
            "delta_upper": fals.get("delta_upper") if is_number(fals.get("delta_upper")) else None,
            "schema": doc.get("schema"), "model": str(_map(doc.get("model")).get("name") or ""),
            "kernel": str(_map(doc.get("kernel")).get("sha256") or "")}


def task_text(spec: Any) -> str:
    """The part of a canonical spec text that defines the task: every line but ``model`` (the
    model is compared on its own) and ``require`` (a changed bar is a verdict change)."""
    lines = str(spec or "").splitlines()
    return "\n".join(ln for ln in lines if not ln.startswith(("model ", "require ")))


def diff_certificates(old: Mapping, new: Mapping, *, max_drop: float = 0.0, old_name: str = "OLD",
                      new_name: str = "NEW") -> dict:
    """The comparison of two certificate documents (see the module docstring) as a
    ``stlc.diff/1`` document; ``failed`` is the gate's decision and ``reasons`` say why.

    Two certificates of different tasks (predicates, initial set, domain or formula differ:
    :func:`task_text`) do not compare: a :class:`~stlc.errors.UsageError` (exit 2) naming the
    first line that differs."""
    if not (isinstance(max_drop, (int, float)) and not isinstance(max_drop, bool) and 0 <= max_drop <= 1):
        raise ValueError(f"max_drop must be a fraction in [0, 1], got {max_drop!r}")
    t_old, t_new = task_text(old.get("spec")), task_text(new.get("spec"))
    if t_old != t_new:
        a, b = t_old.splitlines(), t_new.splitlines()
        k = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        la = a[k] if k < len(a) else "(nothing)"
        lb = b[k] if k < len(b) else "(nothing)"
        raise UsageError(f"the two certificates are of different specs: `{la}` in {old_name}, `{lb}` here",
                         where=new_name, hint="stlc diff compares two certificates of one spec (same predicates, "
                                              "initial set and formula); certify both with the same spec file")
    d_old, d_new = certified_delta(old), certified_delta(new)
    drop = relative_drop(d_old, d_new)
    delta_fails = drop > max_drop
    r_old, r_new = VERDICT_RANK.get(str(old.get("verdict")), -1), VERDICT_RANK.get(str(new.get("verdict")), -1)
    bar_lost = (old.get("verdict") == new.get("verdict") == "certified"
                and old.get("meets_requirement") is not False and new.get("meets_requirement") is False)
    worse = r_new < r_old or bar_lost
    reasons = []
    if delta_fails:
        reasons.append(f"the certified δ dropped from {_value_text(d_old)} to {_value_text(d_new)} "
                       f"({100 * drop:.3g} %, more than the allowed {100 * max_drop:.3g} %)")
    if worse:
        reasons.append(f"the verdict got worse: {explain.verdict_label(old, plain=True)} → "
                       f"{explain.verdict_label(new, plain=True)}")
    spec_changed = old.get("spec") != new.get("spec")
    so, sn = _summary(old, old_name), _summary(new, new_name)
    return {
        "schema": DIFF_SCHEMA, "old": so, "new": sn, "max_drop": float(max_drop),
        "delta": {"old": None if d_old == math.inf else d_old, "new": None if d_new == math.inf else d_new,
                  "old_every": d_old == math.inf, "new_every": d_new == math.inf,
                  "drop": None if math.isinf(drop) else drop, "fails": delta_fails},
        "verdict": {"old": old.get("verdict"), "new": new.get("verdict"), "worse": worse, "better": r_new > r_old,
                    "requirement_lost": bar_lost},
        "spec_changed": spec_changed, "spec": {"old": old.get("spec"), "new": new.get("spec")} if spec_changed else None,
        "model_changed": so["model"] != sn["model"] or (so["kernel"] != sn["kernel"] and bool(so["kernel"])
                                                         and bool(sn["kernel"])),
        "conjuncts": _conjuncts(old, new), "failed": delta_fails or worse, "reasons": reasons,
    }


# ---------------------------------------------------------------------------------------------
# text and JUnit


def _conjunct_lines(c: Mapping) -> list[str]:
    def val(side):
        if side is None:
            return "absent"
        return "every δ" if side["unbounded"] else num(side["certified"]) if side["certified"] is not None \
            else "not certified"

    if c["status"] != "both":
        return [f"{c['status']}: {val(c['old'] or c['new'])}"]
    line = f"{val(c['old'])} → {val(c['new'])}"
    if c.get("drop"):
        line += f" ({_pct(c['drop'])})"
    if c["method_changed"]:
        line += f"; method {c['old']['method_label']} → {c['new']['method_label']}"
    out = [line]
    for a in c["assumptions"]:
        out.append(f"assumption '{a['name']}': {a['old'] or 'absent'} → {a['new'] or 'absent'}"
                   + (f" ({a['detail']})" if a["detail"] and a["new"] == "violated" else ""))
    return out


def _delta_line(d: Mapping) -> str:
    dd = d["delta"]

    def dv(v, every):
        return "every δ" if every else _value_text(v)

    line = f"certified δ: {dv(dd['old'], dd['old_every'])} → {dv(dd['new'], dd['new_every'])}"
    if dd["drop"] is None:
        line += " (grew to every δ)"
    elif dd["drop"]:
        line += f" ({_pct(dd['drop'])}; allowed drop {100 * d['max_drop']:.3g} %)"
    return line + (": DROPPED TOO FAR" if dd["fails"] else "")


def _verdict_line(d: Mapping) -> str:
    v = d["verdict"]
    return (f"verdict: {d['old']['label']} → {d['new']['label']}"
            + (": WORSE" if v["worse"] else " (better)" if v["better"] else ""))


def format_diff(d: Mapping) -> str:
    """The diff as terminal text: the gate's two checks, what changed per conjunct, the result."""
    o, n = d["old"], d["new"]
    out = [f"stlc diff: {o['file']} → {n['file']}"]
    if d["spec_changed"]:
        out.append("  note: the spec's model or require line differs between the two certificates")
    if d["model_changed"]:
        out.append("  note: the model differs (" + (f"{o['model']} → {n['model']}" if o["model"] != n["model"]
                                                    else "same name, other kernels") + ")")
    out.append(f"  {_verdict_line(d)}")
    out.append(f"  {_delta_line(d)}")
    out.append(f"  falsified δ_upper: {num(o['delta_upper'])} → {num(n['delta_upper'])}")
    for i, c in enumerate(d["conjuncts"]):
        lines = _conjunct_lines(c)
        out.append(f"  conjunct {i} {c['formula']}: {lines[0]}")
        out += [f"      {x}" for x in lines[1:]]
    out.append("  result: " + ("FAIL (" + "; ".join(d["reasons"]) + ")" if d["failed"] else "ok"))
    return "\n".join(out)


def diff_junit(d: Mapping, new_doc: Mapping | None = None) -> str:
    """The diff as JUnit XML: a ``delta`` and a ``verdict`` test case that fail as the gate
    does, and one passing case per conjunct that lists what changed (no timestamps)."""
    stem = suite_stem(new_doc or {}) if new_doc is not None else "spec"
    cls = f"stlc.diff.{stem}"
    cases = []
    dd = d["delta"]
    delta_msg = d["reasons"][0] if dd["fails"] else None
    cases.append((f"{cls}.delta", delta_msg, "delta_dropped",
                  [_delta_line(d), f"falsified δ_upper: {num(d['old']['delta_upper'])} → {num(d['new']['delta_upper'])}"]))
    verdict_msg = next((r for r in d["reasons"] if r.startswith("the verdict")), None)
    cases.append((f"{cls}.verdict", verdict_msg, "verdict_worse", [_verdict_line(d)]))
    for i, c in enumerate(d["conjuncts"]):
        cases.append((f"{cls}.conjunct[{i}] {c['formula']}", None, "", _conjunct_lines(c)))
    failures = sum(1 for c in cases if c[1])
    counts = {"tests": str(len(cases)), "failures": str(failures), "errors": "0", "skipped": "0", "time": "0.000"}
    root = ET.Element("testsuites", {"name": "stlc diff", **counts})
    ts = ET.SubElement(root, "testsuite", {"name": cls, **counts})
    props = ET.SubElement(ts, "properties")
    for k, v in (("old", d["old"]["file"]), ("new", d["new"]["file"]), ("max_drop", repr(float(d["max_drop"]))),
                 ("old_delta", repr(dd["old"]) if dd["old"] is not None else "every"),
                 ("new_delta", repr(dd["new"]) if dd["new"] is not None else "every")):
        ET.SubElement(props, "property", {"name": k, "value": str(v)})
    for name, failure, kind, lines in cases:
        el = ET.SubElement(ts, "testcase", {"classname": cls, "name": name, "time": "0.000"})
        if failure:
            f = ET.SubElement(el, "failure", {"message": failure, "type": kind})
            f.text = failure
        out = ET.SubElement(el, "system-out")
        out.text = "\n".join(lines)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


__all__ = ["DIFF_SCHEMA", "VERDICT_RANK", "certified_delta", "relative_drop", "diff_certificates", "format_diff",
           "diff_junit", "task_text"]
