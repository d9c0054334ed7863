"""`stlc monitor` through stlc.cli.main, and the stlc.monitor API."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from stlc.cli import main
from stlc.errors import SpecError, TraceError
from stlc.monitor import monitor
from stlc.spec import Signature, parse_spec
from stlc.trace import load_trace

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "segway.stl"
NOMINAL = ROOT / "examples" / "traces" / "segway_nominal.csv"
PUSH = ROOT / "examples" / "traces" / "segway_push.csv"


def cli(capsys, *argv):
    code = main(["monitor", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def segway_by_hand(path) -> float:
    """ρ(F[0,2] mu1 & G[0,2] mu2, 0) straight from the numbers (independent of stlc)."""
    tr = load_trace(path)
    x, v, th, dth = (tr.columns[n] for n in ("x", "v", "theta", "dtheta"))
    mu1 = 0.25 - np.sqrt(x ** 2 + v ** 2 + th ** 2 + dth ** 2)
    mu2 = 10 * (0.3 ** 2 - th ** 2) - 2 * th * dth
    w = tr.times <= tr.times[0] + 2 + 1e-9
    return min(mu1[w].max(), mu2[w].min())


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- the command


def test_satisfied_trace_exits_0(capsys):
    code, out, err = cli(capsys, SPEC, NOMINAL)
    assert code == 0, err
    line, = out.strip().splitlines()
    assert str(NOMINAL) in line and "satisfied" in line and "binding at t = " in line
    rho = float(line.split("robustness")[1].split()[0])
    assert rho == pytest.approx(segway_by_hand(NOMINAL), rel=1e-5)


def test_violated_trace_exits_1_and_one_line_per_trace(capsys):
    code, out, _ = cli(capsys, SPEC, NOMINAL, PUSH)
    assert code == 1
    lines = out.strip().splitlines()
    assert len(lines) == 2
    assert "satisfied" in lines[0] and "violated" in lines[1] and "(mu2)" in lines[1]


def test_json_single_trace(capsys):
    code, out, _ = cli(capsys, SPEC, PUSH, "--json", "-")
    assert code == 1
    doc = json.loads(out)
    assert doc["satisfied"] is False
    assert doc["horizon"] == 2.0
    assert doc["robustness"] == pytest.approx(segway_by_hand(PUSH), abs=1e-12)
    assert "times" not in doc and "signal" not in doc
    r = monitor(SPEC, PUSH)
    assert doc["robustness"] == r.robustness and doc["binding_time"] == r.binding_time


def test_json_signal(capsys):
    code, out, _ = cli(capsys, SPEC, NOMINAL, "--json", "-", "--signal")
    doc = json.loads(out)
    tr = load_trace(NOMINAL)
    assert len(doc["times"]) == len(doc["signal"]) == len(tr)
    assert doc["times"] == list(tr.times)
    assert doc["signal"][0] == doc["robustness"]


def test_json_several_traces_to_file(capsys, tmp_path):
    dest = tmp_path / "out.json"
    code, out, _ = cli(capsys, SPEC, NOMINAL, PUSH, "--json", dest, "--signal")
    assert code == 1
    doc = json.loads(dest.read_text())
    files = [t["file"] for t in doc["traces"]]
    assert files == [str(NOMINAL), str(PUSH)]
    assert [t["satisfied"] for t in doc["traces"]] == [True, False]
    assert all("signal" in t for t in doc["traces"])
    assert len(out.strip().splitlines()) > 2  # text output too, with the signal


def test_text_signal(capsys, tmp_path):
    tr = write(tmp_path, "t.csv", "time,x\n0,1\n0.5,-1\n1,2\n")
    spec = write(tmp_path, "s.stl", "predicate p = x >= 0\nspec = F[0, 0.5] p\n")
    code, out, _ = cli(capsys, spec, tr, "--signal")
    assert code == 0
    rows = [ln.split() for ln in out.splitlines()[2:]]
    assert [float(r[0]) for r in rows] == [0, 0.5, 1]
    assert [float(r[1]) for r in rows] == [1, 2, 2]


@pytest.mark.parametrize(
    "text, where, message",
    [
        ("time,x,v,thta,dtheta\n0,0,0,0,0\n", "s.stl:", "'theta' is not a column"),
        ("time,x,v,theta,dtheta\n0,0,0,0,0\n0,0,0,0,0\n", "t.csv:3", "does not strictly increase"),
        ("time,x,v,theta,dtheta\n0,0,0,nan,0\n", "t.csv:2", "NaN"),
        ("", "t.csv", "empty"),
        ("time,x,v,theta,dtheta\n0,0,0,0\n", "t.csv:2", "ragged row"),
        ("time,x,v,theta,dtheta\n0,0,zero,0,0\n", "t.csv:2", "non-numeric cell 'zero'"),
    ],
)
def test_input_errors_exit_2_with_file_and_row(capsys, tmp_path, text, where, message):
    spec = write(tmp_path, "s.stl", SPEC.read_text())
    tr = write(tmp_path, "t.csv", text)
    code, out, err = cli(capsys, spec, tr)
    assert code == 2
    assert message in err
    assert err.startswith(str(tmp_path / where))
    assert "Traceback" not in err and out == ""


def test_missing_column_says_did_you_mean(capsys, tmp_path):
    spec = write(tmp_path, "s.stl", SPEC.read_text())
    tr = write(tmp_path, "t.csv", "time,x,v,thta,dtheta\n0,0,0,0,0\n")
    _, _, err = cli(capsys, spec, tr)
    assert "did you mean" in err and "'thta'" in err.split("hint:")[1]
    assert "^" in err  # a caret under the name in the spec


def test_horizon_warning_names_operator_and_missing_seconds(capsys, tmp_path):
    lines = NOMINAL.read_text().splitlines()
    short = [ln for ln in lines if ln.startswith("#") or ln.startswith("time")
             or float(ln.split(",")[0]) <= 1.5]
    tr = write(tmp_path, "short.csv", "\n".join(short) + "\n")
    code, out, err = cli(capsys, SPEC, tr)
    assert "warning" in err
    assert "0.5 s past the end" in err
    assert "G[0, 2] mu2" in err or "F[0, 2] mu1" in err
    assert code in (0, 1) and out.strip()


def test_refuses_to_overwrite_an_input(capsys, tmp_path):
    tr = write(tmp_path, "t.csv", NOMINAL.read_text())
    code, _, err = cli(capsys, SPEC, tr, "--json", tr)
    assert code == 2 and "refusing" in err
    assert tr.read_text() == NOMINAL.read_text()


def test_missing_spec_and_trace_files(capsys, tmp_path):
    code, _, err = cli(capsys, tmp_path / "none.stl", NOMINAL)
    assert code == 2 and "does not exist" in err
    code, _, err = cli(capsys, SPEC, tmp_path / "none.csv")
    assert code == 2 and "does not exist" in err


def test_help_lists_monitor(capsys):
    assert main(["monitor", "--help"]) == 0
    assert "TRACE" in capsys.readouterr().out


# --------------------------------------------------------------------------- the API


def test_api_accepts_text_dicts_traces_and_parsed_specs():
    t = np.arange(0, 2.001, 0.5)
    arrays = {"time": t, "x": np.array([1.0, 0.5, -0.25, 0.75, 2.0])}
    text = "predicate p = x >= 0\nspec = G[0, 1] p\n"
    r = monitor(text, arrays)
    assert r.robustness == -0.25 and not r.satisfied
    assert r.binding_time == 1.0 and r.binding_predicate == "p"
    assert r.signal.shape == (5,) and r.times.shape == (5,)
    np.testing.assert_array_equal(r.signal, [-0.25, -0.25, -0.25, 0.75, 2.0])
    spec = parse_spec(text, Signature({"x": "column"}))
    r2 = monitor(spec, load_trace_from(arrays))
    assert r2.robustness == r.robustness and r2.warnings == r.warnings == ()


def load_trace_from(arrays):
    from stlc.trace import Trace

    return Trace.from_arrays(arrays)


def test_zero_robustness_uses_the_boolean_verdict():
    arrays = {"time": [0.0, 1.0], "x": [0.0, 1.0]}
    assert monitor("predicate p = x >= 0\nspec = G[0,1] p\n", arrays).satisfied is True
    assert monitor("predicate p = x > 0\nspec = G[0,1] p\n", arrays).satisfied is False
    assert monitor("predicate p = x > 0\nspec = !G[0,1] p\n", arrays).satisfied is True


def test_empty_window_value_and_json(capsys, tmp_path):
    arrays = {"time": [0.0, 0.5, 1.0], "x": [1.0, 1.0, 1.0]}
    r = monitor("predicate p = x >= 0\nspec = F[5, 6] p\n", arrays)
    assert r.robustness == -math.inf and not r.satisfied and r.binding_time is None
    assert r.to_json()["robustness"] == "-inf"
    assert "5 s past the end" in r.warnings[0] or "6 s" in r.warnings[0]
    tr = write(tmp_path, "t.csv", "time,x\n0,1\n0.5,1\n1,1\n")
    spec = write(tmp_path, "s.stl", "predicate p = x >= 0\nspec = F[5, 6] p\n")
    code, out, err = cli(capsys, spec, tr, "--json", "-")
    assert code == 1 and json.loads(out)["robustness"] == "-inf"


def test_api_errors():
    with pytest.raises(TraceError, match="not a column"):
        monitor("predicate p = y >= 0\nspec = G[0,1] p\n", {"time": [0.0, 1.0], "x": [0.0, 1.0]})
    with pytest.raises(SpecError):
        monitor("predicate p = x >= \nspec = G[0,1] p\n", {"time": [0.0, 1.0], "x": [0.0, 1.0]})
    with pytest.raises(TraceError, match="NaN"):
        monitor("predicate p = sqrt(x) >= 0\nspec = G[0,1] p\n", {"time": [0.0, 1.0], "x": [-1.0, 1.0]})
    with pytest.raises(TraceError, match="cannot read a trace"):
        monitor("predicate p = x >= 0\nspec = p\n", 42)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- time models and streaming


def test_interpolation_option(capsys, tmp_path):
    tr = write(tmp_path, "t.csv", "time,x\n0,0\n1,2\n")
    spec = write(tmp_path, "s.stl", "predicate p = x >= 0\npredicate q = 1 - x >= 0\nspec = F[0, 1] (p & q)\n")
    code, out, _ = cli(capsys, spec, tr, "--interpolation", "linear", "--json", "-")
    assert code == 0 and json.loads(out)["robustness"] == pytest.approx(0.5)
    assert json.loads(out)["binding_time"] is None
    code, out, _ = cli(capsys, spec, tr, "--interpolation", "hold")
    assert "robustness +0" in out and "continuous time (hold)" in out
    code, _, err = cli(capsys, spec, tr, "--interpolation", "cubic")
    assert code == 2 and "invalid choice" in err


def test_follow_stdin_prints_verdicts_as_they_become_final(capsys, tmp_path, monkeypatch):
    import io

    spec = write(tmp_path, "s.stl", "predicate p = x >= 0\nspec = F[0, 1] p\n")
    monkeypatch.setattr("sys.stdin", io.StringIO("time,x\n0,-1\n0.5,-0.5\n1,2\n1.5,-3\n2,-1\n"))
    code, out, _ = cli(capsys, spec, "--follow", "-")
    lines = out.strip().splitlines()
    assert code == 0
    assert [ln.split()[2] for ln in lines[:-1]] == ["0", "0.5", "1", "1.5", "2"]
    assert [float(ln.split()[4]) for ln in lines[:-1]] == [2, 2, 2, -1, -1]
    assert lines[-1].startswith("<stdin>") and "satisfied" in lines[-1]
    # the same values as the offline monitor
    r = monitor("predicate p = x >= 0\nspec = F[0, 1] p\n",
                {"time": [0, 0.5, 1, 1.5, 2], "x": [-1, -0.5, 2, -3, -1]})
    assert list(r.signal) == [2, 2, 2, -1, -1]


def test_follow_file_and_its_errors(capsys, tmp_path):
    spec = write(tmp_path, "s.stl", "predicate p = x >= 0\nspec = G[0, 1] p\n")
    tr = write(tmp_path, "t.csv", "time,x\n0,1\n0.5,-2\n1,3\n")
    code, out, _ = cli(capsys, spec, "--follow", tr)
    assert code == 1 and out.strip().splitlines()[-1].endswith("violated")
    bad = write(tmp_path, "b.csv", "time,x\n0,1\n0.5,abc\n")
    code, _, err = cli(capsys, spec, "--follow", bad)
    assert code == 2 and f"{bad}:3" in err and "non-numeric" in err
    back = write(tmp_path, "c.csv", "time,x\n0,1\n0,2\n")
    code, _, err = cli(capsys, spec, "--follow", back)
    assert code == 2 and f"{back}:3" in err and "strictly increase" in err
    code, _, err = cli(capsys, spec, "--follow", tmp_path / "none.csv")
    assert code == 2 and "does not exist" in err
    code, _, err = cli(capsys, spec, tr, "--follow", tr)
    assert code == 2 and "--follow streams one trace" in err
    code, _, err = cli(capsys, spec)
    assert code == 2 and "at least one TRACE" in err


def test_unbounded_operators_run_to_the_end_without_a_warning():
    arrays = {"time": [0.0, 1.0, 2.0], "x": [1.0, 2.0, -1.0]}
    r = monitor("predicate p = x >= 0\nspec = G p\n", arrays)
    assert r.robustness == -1.0 and r.warnings == ()
    assert r.to_json()["horizon"] == "inf"
    r = monitor("predicate p = x >= 0\nspec = F[0, 5] G p\n", arrays)
    assert "3 s past the end" in r.warnings[0]


def test_past_operators_and_equality_through_the_monitor():
    arrays = {"time": [0.0, 1.0, 2.0, 3.0], "mode": [0.0, 1.0, 1.0, 2.0]}
    r = monitor("predicate on = mode == 1\nspec = F[0, 3] (rise(on) & O[0, 1] (mode != 2))\n", arrays)
    assert r.satisfied and r.robustness == 0.0 and r.binding_predicate is not None
    r = monitor("spec = G[0, 3] (mode == 2 -> prev (mode == 1))\n", arrays)
    assert r.satisfied


def test_follow_the_segway_trace_gives_the_offline_values(capsys):
    """The Segway spec (with its domain and initial lines) streamed through --follow: every
    printed value equals the offline monitor's signal, and the verdict its verdict."""
    code, out, _ = cli(capsys, SPEC, "--follow", PUSH)
    lines = out.strip().splitlines()
    offline = monitor(SPEC, PUSH)
    values = [float(ln.split()[4]) for ln in lines[:-1]]
    assert len(values) == len(offline.signal)
    np.testing.assert_allclose(values, offline.signal, rtol=1e-5, atol=1e-6)   # printed with 6 digits
    assert code == 1 and lines[-1].endswith("violated") and not offline.satisfied


def test_equality_and_a_strict_disequality_at_zero():
    """ρ(x == 1) = −|x − 1| and ρ(x != 1) = |x − 1|: at x = 1 both are 0, and the verdict is
    the Boolean one: == holds, the strict != does not."""
    arrays = {"time": [0.0, 1.0], "x": [1.0, 3.0]}
    eq = monitor("spec = x == 1\n", arrays)
    ne = monitor("spec = x != 1\n", arrays)
    assert eq.robustness == 0 and eq.satisfied is True
    assert ne.robustness == 0 and ne.satisfied is False
    np.testing.assert_array_equal(monitor("spec = G[0, 1] (x != 1)\n", arrays).signal, [0, 2])
    np.testing.assert_array_equal(monitor("spec = F[0, 1] (x == 3)\n", arrays).signal, [0, 0])
    assert monitor("spec = F[0, 1] (x == 3)\n", arrays).satisfied
