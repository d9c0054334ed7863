"""stlc diff, the regression gate: exit 1 when the certified δ dropped by more than --max-drop or
the verdict got worse, 0 otherwise, 2 on bad input; the JUnit output parses and counts the
failures the gate found.

The certificates are real (``stlc check`` of the module's integrator ``x' = u``, ``u = -k x``
with k = 2 and k = 5, and an unstable k = -1 that is not certified), not edited documents.
"""

from __future__ import annotations

import json
import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from stlc.cli import main
from stlc.errors import UsageError
from stlc.report.diff import diff_certificates, relative_drop, task_text

from test_compare import SPEC, SPEC_TIGHT, plant

FAST = ["--trials", "20", "--falsify-evaluations", "100", "--cells", "8", "--resolution", "11"]


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("diff")
    (d / "task.stl").write_text(SPEC)
    (d / "bar.stl").write_text(SPEC + "require delta >= 2\n")
    (d / "tight.stl").write_text(SPEC_TIGHT)
    for name, k in (("k2", 2), ("k5", 5), ("unstable", -1)):
        (d / f"{name}.yaml").write_text(plant(f"gain_{name}", k))
    runs = {"k2": ("task.stl", "k2"), "k5": ("task.stl", "k5"), "unstable": ("task.stl", "unstable"),
            "k2_bar": ("bar.stl", "k2"), "k5_bar": ("bar.stl", "k5"), "k2_tight": ("tight.stl", "k2")}
    for out, (spec, model) in runs.items():
        rc = main(["check", str(d / spec), "--model", str(d / f"{model}.yaml"), "--json", str(d / f"{out}.json"),
                   "--quiet", *FAST])
        assert rc in (0, 1)
    shutil.copy(d / "k5.json", d / "k5_again.json")
    return d


def _doc(d: Path, name: str) -> dict:
    return json.loads((d / f"{name}.json").read_text())


def _diff(d: Path, old: str, new: str, *extra: str) -> tuple[int, ET.Element]:
    xml = d / f"{old}-{new}.xml"
    rc = main(["diff", str(d / f"{old}.json"), str(d / f"{new}.json"), "--junit", str(xml), "--quiet", *extra])
    return rc, ET.fromstring(xml.read_text(encoding="utf-8"))


def _failures(root: ET.Element) -> list[str]:
    return [tc.get("name").rsplit(".", 1)[-1] for tc in root.iter("testcase") if tc.find("failure") is not None]


def test_the_certificates_are_what_the_tests_assume(certs):
    k2, k5, un = _doc(certs, "k2"), _doc(certs, "k5"), _doc(certs, "unstable")
    assert k2["verdict"] == k5["verdict"] == "certified" and un["verdict"] == "not_certified"
    assert 0.2 < k2["delta"] / k5["delta"] < 0.9         # a drop of 10 … 80 % from k5 to k2
    assert _doc(certs, "k5_bar")["meets_requirement"] is True
    assert _doc(certs, "k2_bar")["meets_requirement"] is False


def test_equal_certificates_pass(certs, capsys):
    rc, root = _diff(certs, "k5", "k5_again")
    assert rc == 0
    assert _failures(root) == []
    assert root.get("failures") == "0" and root.find("testsuite").get("failures") == "0"
    assert int(root.get("tests")) == 2 + len(_doc(certs, "k5")["conjuncts"])
    rc = main(["diff", str(certs / "k5.json"), str(certs / "k5_again.json")])
    out = capsys.readouterr().out
    assert rc == 0 and "result: ok" in out


def test_a_drop_beyond_max_drop_fails_and_within_passes(certs, capsys):
    old, new = _doc(certs, "k5"), _doc(certs, "k2")
    drop = (old["delta"] - new["delta"]) / old["delta"]
    rc, root = _diff(certs, "k5", "k2", "--max-drop", f"{100 * drop - 1:.3f}%")
    assert rc == 1 and _failures(root) == ["delta"] and root.get("failures") == "1"
    failure = next(tc for tc in root.iter("testcase") if tc.find("failure") is not None).find("failure")
    assert failure.get("type") == "delta_dropped" and "dropped" in failure.get("message")
    rc, root = _diff(certs, "k5", "k2", "--max-drop", f"{drop + 0.01:.4f}")
    assert rc == 0 and _failures(root) == []
    # the default allows no drop at all; a rise always passes
    assert main(["diff", str(certs / "k5.json"), str(certs / "k2.json"), "--quiet"]) == 1
    assert main(["diff", str(certs / "k2.json"), str(certs / "k5.json"), "--quiet"]) == 0
    # the JSON document says the same
    main(["diff", str(certs / "k5.json"), str(certs / "k2.json"), "--json", str(certs / "d.json"), "--quiet"])
    d = json.loads((certs / "d.json").read_text())
    assert d["schema"] == "stlc.diff/1" and d["failed"] and d["delta"]["drop"] == pytest.approx(drop)


def test_a_worse_verdict_fails_even_within_max_drop(certs):
    rc, root = _diff(certs, "k2", "unstable", "--max-drop", "100%")
    assert rc == 1 and _failures(root) == ["verdict"] and root.get("failures") == "1"
    rc, root = _diff(certs, "k2", "unstable")
    assert rc == 1 and _failures(root) == ["delta", "verdict"] and root.get("failures") == "2"
    # the way back is better, not worse
    rc, root = _diff(certs, "unstable", "k2")
    assert rc == 0 and _failures(root) == []


def test_losing_the_bar_is_a_worse_verdict(certs):
    rc, root = _diff(certs, "k5_bar", "k2_bar", "--max-drop", "90%")
    assert rc == 1 and _failures(root) == ["verdict"]
    d = diff_certificates(_doc(certs, "k5_bar"), _doc(certs, "k2_bar"), max_drop=0.9)
    assert d["verdict"]["requirement_lost"] and d["verdict"]["worse"]


def test_per_conjunct_changes_are_listed(certs):
    old, new = _doc(certs, "k5"), _doc(certs, "k2")
    d = diff_certificates(old, new)
    assert [c["formula"] for c in d["conjuncts"]] == [c["formula"] for c in old["conjuncts"]]
    for c, a, b in zip(d["conjuncts"], old["conjuncts"], new["conjuncts"]):
        assert c["status"] == "both"
        assert c["old"]["certified"] == a["certified"] and c["new"]["certified"] == b["certified"]
        assert c["drop"] == pytest.approx((a["certified"] - b["certified"]) / a["certified"])
    assert d["model_changed"]                # gain_k5 → gain_k2


def test_bad_input_is_exit_2_naming_the_file(certs, tmp_path, capsys):
    ok = str(certs / "k5.json")
    missing = tmp_path / "missing.json"
    assert main(["diff", str(missing), ok]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{missing}: error: ") and "does not exist" in err and "Traceback" not in err

    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "stlc.certificate/2",\n  "verdict": nope}\n')
    assert main(["diff", ok, str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{bad}:2:14: error: ") and "not valid JSON" in err
    assert '"verdict": nope}' in err and "^" in err                  # the line and a caret

    other = tmp_path / "other.json"
    other.write_text('{"schema": "something/else"}')
    assert main(["diff", ok, str(other)]) == 2
    assert "not a stlc certificate" in capsys.readouterr().err

    # two certificates of different specs do not compare
    tight = str(certs / "k2_tight.json")
    assert main(["diff", ok, tight]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{tight}: error: the two certificates are of different specs")
    assert "0.3 - abs(x)" in err

    assert main(["diff", ok, ok, "--max-drop", "150%"]) == 2
    assert "between 0 and 1" in capsys.readouterr().err
    # an output may not replace an input
    assert main(["diff", ok, str(certs / "k2.json"), "--junit", ok]) == 2
    capsys.readouterr()
    assert json.loads(Path(ok).read_text())["schema"].startswith("stlc.certificate/")


def test_task_text_ignores_the_model_and_require_lines():
    a = "model a.yaml\npredicate p = 1 - x >= 0\nrequire delta >= 1\nspec = G[0, 1] p\n"
    b = "model b.yaml\npredicate p = 1 - x >= 0\nspec = G[0, 1] p\n"
    assert task_text(a) == task_text(b)
    assert task_text(a) != task_text(b.replace("G[0, 1]", "G[0, 2]"))


def test_relative_drop():
    assert relative_drop(2.0, 1.0) == 0.5
    assert relative_drop(1.0, 2.0) == -1.0
    assert relative_drop(1.0, 1.0) == 0.0
    assert relative_drop(math.inf, 3.0) == 1.0          # every δ → a number: all of it lost
    assert relative_drop(0.0, 0.0) == 0.0               # nothing certified before, nothing now
    assert relative_drop(1.0, 0.0) == 1.0
    with pytest.raises(ValueError):
        diff_certificates({}, {}, max_drop=2.0)
    with pytest.raises(UsageError):
        diff_certificates({"spec": "spec = G[0, 1] p"}, {"spec": "spec = G[0, 2] p"})


def test_compare_exits_1_when_a_row_is_not_certified(certs):
    """The comparison's own exit code, with a row that is not certified: it equals its check."""
    out = certs / "cmp_unstable.json"
    rc = main(["compare", str(certs / "task.stl"), "--model", str(certs / "k2.yaml"), "--model",
               str(certs / "unstable.yaml"), "--json", str(out), "--quiet", *FAST])
    assert rc == 1
    rows = json.loads(out.read_text())["rows"]
    for row, name in zip(rows, ("k2", "unstable")):
        cert = _doc(certs, name)
        assert (row["verdict"], row["delta"], row["passed"]) == (cert["verdict"], cert["delta"],
                                                                 cert["verdict"] == "certified")
    assert rows[1]["binding"]["kind"] == "blocked"
